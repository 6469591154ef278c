//! A two-bone arm and a CCD tentacle reaching for targets that move.
//!
//! `cargo run --example reach --features demo`
//! (`-- --screenshot out.png` renders 90 frames, saves a PNG and exits)

#[path = "support/mod.rs"]
mod support;

use bevy::color::palettes::css;
use bevy::prelude::*;
use bevy_ik_rig::panel::IkPanelPlugin;
use bevy_ik_rig::prelude::*;
use support::{
    ExampleSupportPlugin, OrbitCamera, attach_bone_mesh, default_plugins, spawn_camera_and_lights,
    spawn_help,
};

fn main() {
    App::new()
        .add_plugins((
            default_plugins("bevy_ik_rig: reach"),
            IkPlugin,
            // The tuning panel; it adds the gizmo drawing too.
            IkPanelPlugin,
            ExampleSupportPlugin,
        ))
        .add_systems(Startup, setup)
        .add_systems(Update, (move_targets, toggle_ik))
        .run();
}

/// A target that moves along a Lissajous curve around `center`.
#[derive(Component)]
struct Wander {
    center: Vec3,
    extent: Vec3,
    speed: f32,
}

#[derive(Resource, Default)]
struct Paused(bool);

fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    spawn_camera_and_lights(
        &mut commands,
        OrbitCamera {
            focus: Vec3::new(0.9, 1.2, 0.0),
            distance: 7.0,
            yaw: 0.35,
            pitch: -0.3,
        },
    );
    spawn_help(
        &mut commands,
        "drag: orbit   wheel: zoom   I: toggle IK   space: pause targets   G: gizmos   P: panel",
    );
    commands.init_resource::<Paused>();
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(40.0, 40.0))),
        MeshMaterial3d(materials.add(Color::srgb(0.32, 0.36, 0.3))),
    ));
    let target_mesh = meshes.add(Sphere::new(0.07));
    let mut target = |commands: &mut Commands, color: Srgba, wander: Wander| {
        commands
            .spawn((
                Mesh3d(target_mesh.clone()),
                MeshMaterial3d(materials.add(StandardMaterial {
                    base_color: color.into(),
                    emissive: (color * 2.0).into(),
                    ..default()
                })),
                Transform::from_translation(wander.center),
                wander,
            ))
            .id()
    };
    let arm_target = target(
        &mut commands,
        css::ORANGE,
        Wander {
            center: Vec3::new(-1.0, 1.5, 0.6),
            extent: Vec3::new(0.6, 0.5, 0.5),
            speed: 0.9,
        },
    );
    let tentacle_target = target(
        &mut commands,
        css::DEEP_SKY_BLUE,
        Wander {
            center: Vec3::new(1.3, 1.4, 0.0),
            extent: Vec3::new(0.8, 0.7, 0.8),
            speed: 0.6,
        },
    );

    // The arm: a pedestal with a shoulder, upper arm 0.9 m, forearm 0.8 m.
    let arm_material = materials.add(Color::srgb(0.85, 0.62, 0.45));
    commands.spawn((
        Mesh3d(meshes.add(Cylinder::new(0.12, 1.6))),
        MeshMaterial3d(materials.add(Color::srgb(0.4, 0.4, 0.45))),
        Transform::from_xyz(-2.0, 0.8, 0.0),
    ));
    let shoulder = commands
        .spawn((
            Name::new("shoulder"),
            Transform::from_xyz(-2.0, 1.6, 0.0),
            Visibility::default(),
        ))
        .id();
    let elbow = commands
        .spawn((
            Name::new("elbow"),
            Transform::from_xyz(0.9, 0.0, 0.0),
            Visibility::default(),
            ChildOf(shoulder),
        ))
        .id();
    let hand = commands
        .spawn((
            Name::new("hand"),
            Transform::from_xyz(0.8, 0.0, 0.0),
            Visibility::default(),
            ChildOf(elbow),
            TwoBoneIk {
                target: arm_target.into(),
                // The elbow points down and back, like an arm resting on a desk.
                pole: Some(IkPole::Direction(Vec3::new(0.0, -1.0, -0.6))),
                soft_reach: 0.03,
                ..default()
            },
        ))
        .id();
    attach_bone_mesh(
        &mut commands,
        shoulder,
        Vec3::new(0.9, 0.0, 0.0),
        0.07,
        &mut meshes,
        arm_material.clone(),
    );
    attach_bone_mesh(
        &mut commands,
        elbow,
        Vec3::new(0.8, 0.0, 0.0),
        0.06,
        &mut meshes,
        arm_material.clone(),
    );
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(0.16, 0.05, 0.12))),
        MeshMaterial3d(arm_material),
        ChildOf(hand),
    ));

    // The tentacle: ten segments rising from the ground, each joint limited
    // to a 30 degree cone and 10 degrees of twist.
    let segment = 0.28;
    let tentacle_material = materials.add(Color::srgb(0.45, 0.7, 0.55));
    let mut joints = Vec::new();
    let mut parent: Option<Entity> = None;
    for index in 0..=10 {
        let offset = if index == 0 {
            Vec3::new(1.3, 0.0, 0.0)
        } else {
            Vec3::Y * segment
        };
        let mut joint = commands.spawn((
            Name::new(format!("tentacle{index}")),
            Transform::from_translation(offset),
            Visibility::default(),
        ));
        if let Some(parent) = parent {
            joint.insert(ChildOf(parent));
        }
        if index < 10 {
            joint.insert(IkJointLimit::new(JointLimit::cone(
                Vec3::Y,
                30f32.to_radians(),
                10f32.to_radians(),
            )));
        }
        let id = joint.id();
        if index < 10 {
            let radius = 0.09 * (1.0 - index as f32 / 12.0);
            attach_bone_mesh(
                &mut commands,
                id,
                Vec3::Y * segment,
                radius,
                &mut meshes,
                tentacle_material.clone(),
            );
        }
        joints.push(id);
        parent = Some(id);
    }
    commands.entity(*joints.last().unwrap()).insert(CcdIk {
        target: tentacle_target.into(),
        chain_length: 10,
        iterations: 24,
        tolerance: 1e-3,
        // Small steps spread the bend along the tentacle instead of
        // curling only its tip.
        max_step_angle: Some(4f32.to_radians()),
        ..default()
    });
}

fn move_targets(
    mut targets: Query<(&mut Transform, &Wander)>,
    time: Res<Time>,
    keys: Res<ButtonInput<KeyCode>>,
    mut paused: ResMut<Paused>,
    mut clock: Local<f32>,
) {
    if keys.just_pressed(KeyCode::Space) {
        paused.0 = !paused.0;
    }
    if !paused.0 {
        *clock += time.delta_secs();
    }
    let t = *clock;
    for (mut transform, wander) in &mut targets {
        let s = t * wander.speed;
        transform.translation = wander.center
            + wander.extent
                * Vec3::new(
                    (1.3 * s).sin(),
                    (1.7 * s + 0.5).sin(),
                    (0.9 * s + 1.0).cos(),
                );
    }
}

fn toggle_ik(
    keys: Res<ButtonInput<KeyCode>>,
    mut arms: Query<&mut TwoBoneIk>,
    mut tentacles: Query<&mut CcdIk>,
) {
    if keys.just_pressed(KeyCode::KeyI) {
        for mut ik in &mut arms {
            ik.enabled = !ik.enabled;
        }
        for mut ik in &mut tentacles {
            ik.enabled = !ik.enabled;
        }
    }
}
