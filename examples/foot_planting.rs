//! The project's mannequin walking a circuit over stairs, a slope and
//! hills, its feet planted by `FootPlanting` and held where they touch
//! down (foot locking; try the root at 0.6x or 1.4x the clip's speed).
//!
//! `cargo run --example foot_planting --features demo`
//! (`-- --screenshot out.png` renders 90 frames, saves a PNG and exits).
//! With `--features demo,avian` and `-- --avian`, the feet stand on an
//! avian3d heightfield collider of the same terrain (`AvianGround`)
//! instead of the height function (`HeightFieldGround`).

#[path = "support/mod.rs"]
mod support;

use bevy::asset::RenderAssetUsages;
use bevy::gltf::GltfAssetLabel;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::world_serialization::{WorldAssetRoot, WorldInstanceReady};
use bevy_ik_rig::foot_planting::{
    FootLocking, FootPlanting, FootPlantingPlugin, FootPlantingState, HeightField,
    HeightFieldGround, LockState,
};
use bevy_ik_rig::mannequin::MannequinSpec;
use bevy_ik_rig::panel::IkPanelPlugin;
use bevy_ik_rig::prelude::*;
use core::f32::consts::TAU;
use support::{
    ExampleSupportPlugin, OrbitCamera, StatusText, default_plugins, play_below,
    spawn_camera_and_lights, spawn_help, spawn_status_line,
};

/// Radius of the circuit the mannequin walks.
const CIRCUIT: f32 = 4.0;

fn main() {
    let mut app = App::new();
    app.add_plugins((
        default_plugins("bevy_ik_rig: foot planting"),
        IkPlugin,
        IkPanelPlugin,
        ExampleSupportPlugin,
    ));
    let avian = support::ExampleArgs::from_env()
        .flags
        .iter()
        .any(|flag| flag == "--avian");
    let ground = if avian && stand_on_avian(&mut app) {
        GroundKind("avian heightfield collider (AvianGround)")
    } else {
        app.add_plugins(FootPlantingPlugin::<HeightFieldGround>::default());
        GroundKind("height function (HeightFieldGround)")
    };
    // The walker's height follows the height function either way.
    app.insert_resource(HeightField::new(terrain_height))
        .insert_resource(ground)
        .add_systems(Startup, setup)
        .add_systems(Update, (walk_the_circuit, toggle_ik, update_status))
        .run();
}

/// What the feet stand on, for the status line.
#[derive(Resource)]
struct GroundKind(&'static str);

/// Feet on avian3d: its physics, `AvianGround`, and a heightfield collider
/// of the terrain (the mesh's grid, 4 cm cells).
#[cfg(feature = "avian")]
fn stand_on_avian(app: &mut App) -> bool {
    use avian3d::prelude::{Collider, PhysicsPlugins, RigidBody};
    app.add_plugins((
        PhysicsPlugins::default(),
        FootPlantingPlugin::<bevy_ik_rig::foot_planting::AvianGround>::default(),
    ))
    .add_systems(Startup, |mut commands: Commands| {
        let size = 16.0;
        let heights = HeightField::new(terrain_height).grid(size, 400);
        commands.spawn((
            Name::new("terrain collider"),
            RigidBody::Static,
            Collider::heightfield(heights, Vec3::new(size, 1.0, size)),
        ));
    });
    true
}

#[cfg(not(feature = "avian"))]
fn stand_on_avian(_app: &mut App) -> bool {
    eprintln!(
        "--avian needs the avian feature: cargo run --example foot_planting --features demo,avian -- --avian; standing on the height function"
    );
    false
}

/// Height of the arena: the circuit climbs four 12 cm steps, crosses a
/// plateau, goes down a 19 degree slope and over rolling hills.
fn terrain_height(p: Vec2) -> f32 {
    let degrees = p.y.atan2(p.x).rem_euclid(TAU).to_degrees();
    let top = 0.48;
    match degrees {
        d if d < 50.0 => 0.12 * (d / 10.0).floor(),
        d if d < 110.0 => top,
        d if d < 130.0 => top * (130.0 - d) / 20.0,
        d => 0.18 * (core::f32::consts::PI * (d - 130.0) / 57.5).sin().powi(2),
    }
}

/// The walking character (the scene holder, whose origin is the floor).
#[derive(Component)]
struct Walker {
    angle: f32,
    speed: f32,
}

fn setup(
    mut commands: Commands,
    asset_server: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let spec = MannequinSpec::standard();
    spawn_camera_and_lights(
        &mut commands,
        OrbitCamera {
            focus: Vec3::new(CIRCUIT, 1.0, 0.0),
            distance: 3.8,
            yaw: 1.45,
            pitch: -0.18,
        },
    );
    spawn_help(
        &mut commands,
        "drag: orbit   wheel: zoom   F: foot planting on/off   L: foot locking on/off   1 2 3: walk 0.6x 1x 1.4x   space: pause   G: gizmos   P: panel",
    );
    spawn_status_line(&mut commands);
    commands.spawn((
        Mesh3d(meshes.add(terrain_mesh(16.0, 400))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::WHITE,
            perceptual_roughness: 0.9,
            ..default()
        })),
    ));
    let scene = asset_server.load(GltfAssetLabel::Scene(0).from_asset("mannequin.glb"));
    commands
        .spawn((
            Name::new("walker"),
            WorldAssetRoot(scene),
            Transform::default(),
            Walker {
                angle: 0.05,
                speed: spec.walk_speed() / CIRCUIT,
            },
        ))
        .observe(start_walking);
}

/// Once the character's scene is in the world: play its walk and plant its
/// feet.
fn start_walking(
    ready: On<WorldInstanceReady>,
    mut commands: Commands,
    asset_server: Res<AssetServer>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
    mut players: Query<(Entity, &mut AnimationPlayer)>,
    children: Query<&Children>,
) {
    let spec = MannequinSpec::standard();
    let walk = asset_server.load(GltfAssetLabel::Animation(0).from_asset("mannequin.glb"));
    play_below(
        &mut commands,
        ready.entity,
        walk,
        &mut graphs,
        &mut players,
        &children,
    );
    // The root walks the circuit at the clip's speed (and faster or
    // slower with 1, 2, 3): stance feet are held where they touch down.
    let mut rig = spec.foot_planting();
    rig.locking = FootLocking::on(spec.leg_length());
    commands.entity(ready.entity).insert(rig);
}

/// Moves the character around the circuit at walking speed, facing where
/// it goes; its height follows the ground like a character controller's.
/// Space pauses the walk and its animation together (the feet stay put).
fn walk_the_circuit(
    time: Res<Time>,
    keys: Res<ButtonInput<KeyCode>>,
    ground: Res<HeightField>,
    mut paused: Local<bool>,
    mut walkers: Query<(&mut Transform, &mut Walker)>,
    mut cameras: Query<&mut OrbitCamera>,
    mut players: Query<&mut AnimationPlayer>,
) {
    if keys.just_pressed(KeyCode::Space) {
        *paused = !*paused;
        for mut player in &mut players {
            if *paused {
                player.pause_all();
            } else {
                player.resume_all();
            }
        }
    }
    let walk = MannequinSpec::standard().walk_speed() / CIRCUIT;
    for (key, factor) in [
        (KeyCode::Digit1, 0.6),
        (KeyCode::Digit2, 1.0),
        (KeyCode::Digit3, 1.4),
    ] {
        if keys.just_pressed(key) {
            for (_, mut walker) in &mut walkers {
                walker.speed = walk * factor;
            }
        }
    }
    let dt = if *paused { 0.0 } else { time.delta_secs() };
    for (mut transform, mut walker) in &mut walkers {
        walker.angle += walker.speed * dt;
        let (sin, cos) = walker.angle.sin_cos();
        let position = Vec2::new(cos, sin) * CIRCUIT;
        let height = ground.height(position.x, position.y);
        let y = if transform.translation == Vec3::ZERO {
            height
        } else {
            transform.translation.y
                + (height - transform.translation.y) * (1.0 - (-12.0 * dt).exp())
        };
        transform.translation = Vec3::new(position.x, y, position.y);
        // Local +Z forward along the circle's tangent.
        transform.rotation = Quat::from_rotation_y((-sin).atan2(cos));
        for mut camera in &mut cameras {
            camera.focus = transform.translation + Vec3::Y * 0.9;
        }
    }
}

fn toggle_ik(keys: Res<ButtonInput<KeyCode>>, mut rigs: Query<&mut FootPlanting>) {
    for mut rig in &mut rigs {
        if keys.just_pressed(KeyCode::KeyF) {
            rig.enabled = !rig.enabled;
        }
        if keys.just_pressed(KeyCode::KeyL) {
            rig.locking.enabled = !rig.locking.enabled;
        }
    }
}

fn update_status(
    rigs: Query<(&FootPlanting, &FootPlantingState)>,
    ground: Res<GroundKind>,
    mut text: Query<&mut Text, With<StatusText>>,
) {
    let Ok(mut text) = text.single_mut() else {
        return;
    };
    let Ok((rig, state)) = rigs.single() else {
        text.0 = "loading mannequin.glb ...".into();
        return;
    };
    let offsets: Vec<String> = state
        .legs()
        .iter()
        .map(|leg| format!("{:+.3}", leg.offset))
        .collect();
    let locks: Vec<String> = state
        .legs()
        .iter()
        .map(|leg| match leg.lock {
            LockState::Held => format!("held ({:.2} m)", leg.slide),
            LockState::Releasing => "letting go".into(),
            LockState::Free => "free".into(),
        })
        .collect();
    text.0 = format!(
        "foot planting {}   pelvis {:+.3} m   foot offsets {} m   locking {}: {}\nground: {}",
        if rig.enabled { "ON" } else { "OFF" },
        state.pelvis_offset(),
        offsets.join(" "),
        if rig.locking.enabled { "ON" } else { "OFF" },
        locks.join(", "),
        ground.0
    );
}

/// Stone steps in alternating shades, a sandy slope, grassy hills; steep
/// faces darker.
fn terrain_color(x: f32, z: f32, normal: Vec3) -> Color {
    let degrees = z.atan2(x).rem_euclid(TAU).to_degrees();
    let base = match degrees {
        d if d < 50.0 => {
            if (d / 10.0) as i32 % 2 == 0 {
                Color::srgb(0.62, 0.6, 0.56)
            } else {
                Color::srgb(0.5, 0.48, 0.45)
            }
        }
        d if d < 110.0 => Color::srgb(0.56, 0.55, 0.5),
        d if d < 130.0 => Color::srgb(0.72, 0.62, 0.45),
        _ => Color::srgb(0.45, 0.58, 0.38),
    };
    if normal.y < 0.7 {
        base.darker(0.25)
    } else {
        base
    }
}

/// A grid mesh of the height field, `size` metres across.
fn terrain_mesh(size: f32, cells: usize) -> Mesh {
    let field = HeightField::new(terrain_height);
    let step = size / cells as f32;
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut colors = Vec::new();
    for row in 0..=cells {
        for column in 0..=cells {
            let x = -size / 2.0 + column as f32 * step;
            let z = -size / 2.0 + row as f32 * step;
            let normal = field.normal(x, z);
            positions.push([x, field.height(x, z), z]);
            normals.push(normal.to_array());
            colors.push(terrain_color(x, z, normal).to_linear().to_f32_array());
        }
    }
    let mut indices = Vec::new();
    let width = cells as u32 + 1;
    for row in 0..cells as u32 {
        for column in 0..cells as u32 {
            let a = row * width + column;
            indices.extend([a, a + width, a + 1, a + 1, a + width, a + width + 1]);
        }
    }
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, normals)
    .with_inserted_attribute(Mesh::ATTRIBUTE_COLOR, colors)
    .with_inserted_indices(Indices::U32(indices))
}
