//! bevy-inspector-egui 0.37's world inspector beside the IK panel, on one
//! egui (bevy_egui 0.40): the project's `mannequin.glb` walking in place,
//! set up the first-hour way (`PlantHumanoidFeet`, and `ChainsByName`
//! putting a `TwoBoneIk` on its left hand), a target to reach. Every IK
//! component and resource shows, and edits, in the inspector too.
//!
//! `cargo run --example inspector --features inspector`
//! (`-- --screenshot out.png` renders 90 frames, saves a PNG and exits)

#[path = "support/mod.rs"]
mod support;

use bevy::color::palettes::css;
use bevy::prelude::*;
use bevy::world_serialization::{WorldAssetRoot, WorldInstanceReady};
use bevy_ik_rig::panel::IkPanelPlugin;
use bevy_ik_rig::prelude::*;
use bevy_inspector_egui::quick::WorldInspectorPlugin;
use support::{
    ExampleSupportPlugin, OrbitCamera, default_plugins, play_below, spawn_camera_and_lights,
    spawn_help,
};

fn main() {
    App::new()
        .add_plugins((
            default_plugins("bevy_ik_rig: the IK panel beside bevy-inspector-egui"),
            IkPlugin,
            FootPlantingPlugin::<MeshGround>::default(),
            IkPanelPlugin,
            WorldInspectorPlugin::new(),
            ExampleSupportPlugin,
        ))
        .add_systems(Startup, setup)
        .add_systems(Update, swing_target)
        .run();
}

#[derive(Component)]
struct HandTarget;

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    spawn_camera_and_lights(
        &mut commands,
        OrbitCamera {
            focus: Vec3::new(0.0, 0.9, 0.0),
            distance: 4.2,
            yaw: 0.5,
            pitch: -0.15,
        },
    );
    spawn_help(
        &mut commands,
        "drag: orbit   wheel: zoom   G: gizmos   P: panel   (the world inspector is the window on the left)",
    );
    commands.spawn((
        Name::new("ground"),
        Ground,
        Mesh3d(meshes.add(Plane3d::default().mesh().size(12.0, 12.0))),
        MeshMaterial3d(materials.add(Color::srgb(0.3, 0.33, 0.36))),
    ));
    let target = commands
        .spawn((
            Name::new("hand target"),
            HandTarget,
            Mesh3d(meshes.add(Sphere::new(0.05))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: css::GOLD.into(),
                emissive: (css::GOLD * 2.0).into(),
                ..default()
            })),
            Transform::from_xyz(0.45, 1.3, 0.3),
        ))
        .id();
    let scene = assets.load(GltfAssetLabel::Scene(0).from_asset("mannequin.glb"));
    commands
        .spawn((
            Name::new("mannequin"),
            WorldAssetRoot(scene),
            PlantHumanoidFeet::default(),
            ChainsByName::default().with(
                "hand.L",
                TwoBoneIk {
                    target: IkTarget::Entity(target),
                    pole: Some(IkPole::Local(Vec3::NEG_Z)), // elbow back
                    ..default()
                },
            ),
        ))
        .observe(play_walk);
}

/// Once the scene's bones exist: the file's walk on its player.
fn play_walk(
    ready: On<WorldInstanceReady>,
    mut commands: Commands,
    assets: Res<AssetServer>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
    mut players: Query<(Entity, &mut AnimationPlayer)>,
    children: Query<&Children>,
) {
    let walk = assets.load(GltfAssetLabel::Animation(0).from_asset("mannequin.glb"));
    play_below(
        &mut commands,
        ready.entity,
        walk,
        &mut graphs,
        &mut players,
        &children,
    );
}

/// The target swings in front of the character, in and out of the arm's
/// reach.
fn swing_target(time: Res<Time>, mut target: Single<&mut Transform, With<HandTarget>>) {
    let t = time.elapsed_secs();
    target.translation = Vec3::new(
        0.35 + 0.15 * (0.7 * t).sin(),
        1.25 + 0.2 * (1.1 * t).sin(),
        0.35,
    );
}
