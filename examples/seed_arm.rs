//! The worked example of the two-bone notes (see `solvers::two_bone`'s
//! module docs) as a scene: a two-link arm, `l1 = 3`, `l2 = 2`, both links along +x at rest,
//! reaching `p_d = (-3, sqrt 7, 0)` with the notes' Euler yaw/pitch aim.
//! The panel shows the notes' angles next to the ones read off the solved
//! joints.
//!
//! `cargo run --example seed_arm --features demo`
//! (`-- --screenshot out.png` renders 90 frames, saves a PNG and exits)

#[path = "support/mod.rs"]
mod support;

use bevy::color::palettes::css;
use bevy::prelude::*;
use bevy_ik_rig::inspector::IkInspector;
use bevy_ik_rig::panel::IkPanelPlugin;
use bevy_ik_rig::prelude::*;
use bevy_ik_rig::solvers::TwoBoneAngles;
use support::{
    ExampleSupportPlugin, OrbitCamera, StatusText, attach_bone_mesh, default_plugins,
    spawn_camera_and_lights, spawn_help, spawn_status_line,
};

const UPPER: f32 = 3.0;
const FORE: f32 = 2.0;

fn notes_target() -> Vec3 {
    Vec3::new(-3.0, 7f32.sqrt(), 0.0)
}

fn main() {
    App::new()
        .add_plugins((
            default_plugins("bevy_ik_rig: the seed notes' worked example"),
            IkPlugin,
            IkPanelPlugin,
            ExampleSupportPlugin,
        ))
        .add_systems(Startup, setup)
        .add_systems(Update, (move_target, draw_frame))
        // The solved joints, read the frame they are solved: after the IK
        // systems (in `Update` a bone's `Transform` is its pose before IK).
        .add_systems(
            PostUpdate,
            show_angles
                .after(IkSystems::Solve)
                .before(TransformSystems::Propagate),
        )
        .run();
}

#[derive(Component)]
struct Target;

#[derive(Resource)]
struct Arm {
    shoulder: Entity,
    elbow: Entity,
}

/// `true` while the target circles around the notes' point.
#[derive(Resource, Default)]
struct Moving(bool);

fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    spawn_camera_and_lights(
        &mut commands,
        OrbitCamera {
            focus: Vec3::new(-0.8, 1.2, 0.0),
            distance: 11.0,
            yaw: 0.25,
            pitch: -0.2,
        },
    );
    spawn_help(
        &mut commands,
        "drag: orbit   wheel: zoom   M: move the target / back to the notes' point   G: gizmos   P: panel",
    );
    spawn_status_line(&mut commands);
    commands.init_resource::<Moving>();
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(20.0, 20.0))),
        MeshMaterial3d(materials.add(Color::srgb(0.3, 0.33, 0.36))),
        Transform::from_xyz(0.0, -2.5, 0.0),
    ));
    let target = commands
        .spawn((
            Name::new("target p_d"),
            Target,
            Mesh3d(meshes.add(Sphere::new(0.12))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: css::GOLD.into(),
                emissive: (css::GOLD * 2.0).into(),
                ..default()
            })),
            Transform::from_translation(notes_target()),
        ))
        .id();

    let material = materials.add(Color::srgb(0.85, 0.62, 0.45));
    let shoulder = commands
        .spawn((
            Name::new("shoulder p1"),
            Transform::default(),
            Visibility::default(),
        ))
        .id();
    let elbow = commands
        .spawn((
            Name::new("elbow p2"),
            Transform::from_xyz(UPPER, 0.0, 0.0),
            Visibility::default(),
            ChildOf(shoulder),
        ))
        .id();
    commands.spawn((
        Name::new("hand p3"),
        Transform::from_xyz(FORE, 0.0, 0.0),
        Visibility::default(),
        ChildOf(elbow),
        TwoBoneIk {
            target: target.into(),
            // The notes: the hinge is z, the aim a yaw about y, then a pitch
            // about z.
            hinge_axis: Some(Vec3::Z),
            aim: AimMethod::EulerYawPitch,
            ..default()
        },
    ));
    attach_bone_mesh(
        &mut commands,
        shoulder,
        Vec3::X * UPPER,
        0.14,
        &mut meshes,
        material.clone(),
    );
    attach_bone_mesh(
        &mut commands,
        elbow,
        Vec3::X * FORE,
        0.12,
        &mut meshes,
        material,
    );
    commands.insert_resource(Arm { shoulder, elbow });
}

fn move_target(
    keys: Res<ButtonInput<KeyCode>>,
    time: Res<Time>,
    mut moving: ResMut<Moving>,
    mut targets: Query<&mut Transform, With<Target>>,
    mut clock: Local<f32>,
) {
    if keys.just_pressed(KeyCode::KeyM) {
        moving.0 = !moving.0;
        *clock = 0.0;
    }
    for mut transform in &mut targets {
        transform.translation = if moving.0 {
            *clock += time.delta_secs();
            let t = *clock * 0.7;
            notes_target() + Vec3::new(t.sin() * 1.2, (1.3 * t).sin() * 0.8, (0.8 * t).sin() * 1.5)
        } else {
            notes_target()
        };
    }
}

/// The notes' closed-form angles for the target, and the same angles read
/// off the solved joints: the elbow's rotation about z is theta_2; the
/// shoulder's is `Ry(beta) * Rz(gamma + theta_1)`.
fn show_angles(
    arm: Res<Arm>,
    transforms: Query<&Transform>,
    targets: Query<&Transform, With<Target>>,
    mut inspector: ResMut<IkInspector>,
    mut status: Query<&mut Text, With<StatusText>>,
) {
    let (Ok(shoulder), Ok(elbow), Ok(target)) = (
        transforms.get(arm.shoulder),
        transforms.get(arm.elbow),
        targets.single(),
    ) else {
        return;
    };
    let p_d = target.translation;
    let (beta, pitch, roll) = shoulder.rotation.to_euler(EulerRot::YZX);
    // Into (-180, 180] degrees, as the notes give beta: `to_euler` may say
    // -180 for the same yaw.
    let beta = if beta <= -core::f32::consts::PI + 1e-6 {
        beta + core::f32::consts::TAU
    } else {
        beta
    };
    let (_, _, theta_2) = elbow.rotation.to_euler(EulerRot::XYZ);
    let mut notes = vec![format!(
        "p_d = ({:.4}, {:.4}, {:.4}), r = {:.4}",
        p_d.x,
        p_d.y,
        p_d.z,
        p_d.length()
    )];
    match TwoBoneAngles::solve(UPPER, FORE, p_d) {
        Some(angles) => {
            let deg = f32::to_degrees;
            notes.push(format!(
                "notes:  theta_2 {:9.4}  theta_1 {:8.4}  gamma {:8.4}  beta {:9.4}",
                deg(angles.theta_2),
                deg(angles.theta_1),
                deg(angles.gamma),
                deg(angles.beta)
            ));
            notes.push(format!(
                "joints: theta_2 {:9.4}  gamma+theta_1 {:8.4} (notes {:8.4})  beta {:9.4}  roll {:.4}",
                deg(theta_2),
                deg(pitch),
                deg(angles.gamma + angles.theta_1),
                deg(beta),
                deg(roll)
            ));
        }
        None => notes.push("out of reach: the arm points at the target".into()),
    }
    if let Ok(mut text) = status.single_mut() {
        text.0 = notes.join("\n");
    }
    inspector.notes = notes;
}

/// The notes' axes at the shoulder: x red, y green, z blue.
fn draw_frame(mut gizmos: Gizmos) {
    gizmos.axes(Transform::default(), 1.0);
    gizmos.line(Vec3::ZERO, notes_target(), Color::srgba(1.0, 1.0, 1.0, 0.3));
}
