//! The standard mannequin's walk played on the stocky one (other bone
//! names, other proportions) by `Retarget`; with `-- --kaykit`, when
//! `../shared/assets` is there, the KayKit mannequin's walk (clips from a
//! separate file, root turned 90 degrees) on the GDQuest mannequin.
//!
//! `cargo run --example retarget --features demo`
//! (`-- --screenshot out.png` renders 90 frames, saves a PNG and exits)

#[path = "support/mod.rs"]
mod support;

use bevy::gltf::GltfAssetLabel;
use bevy::prelude::*;
use bevy::world_serialization::{WorldAssetRoot, WorldInstanceReady};
use bevy_ik_rig::panel::IkPanelPlugin;
use bevy_ik_rig::prelude::*;
use bevy_ik_rig::retarget::{Retarget, RetargetState};
use support::{
    ExampleSupportPlugin, OrbitCamera, StatusText, default_plugins, play_below,
    spawn_camera_and_lights, spawn_help, spawn_status_line,
};

/// The pair shown: files and the source's walk.
#[derive(Resource, Clone)]
struct Pair {
    source: String,
    target: String,
    /// The source's walk: a file and its animation index.
    walk: (String, usize),
    /// For sources whose own file has no clips: the node to animate.
    rig_without_clips: Option<&'static str>,
}

impl Pair {
    fn choose() -> Self {
        let shared = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/assets");
        let kaykit = support::ExampleArgs::from_env()
            .flags
            .iter()
            .any(|f| f == "--kaykit");
        if kaykit && shared.join("kaykit_mannequin/mannequin.glb").exists() {
            Self {
                source: "shared://kaykit_mannequin/mannequin.glb".into(),
                target: "shared://gdquest_mannequin/mannequiny.glb".into(),
                // `Rig_Medium|Walking_A`.
                walk: ("shared://kaykit_mannequin/Med_MovementBasic.glb".into(), 8),
                rig_without_clips: Some("Rig_Medium"),
            }
        } else {
            if kaykit {
                eprintln!("--kaykit needs ../shared/assets; showing the project's own pair");
            }
            Self {
                source: "mannequin.glb".into(),
                target: "stocky.glb".into(),
                walk: ("mannequin.glb".into(), 0),
                rig_without_clips: None,
            }
        }
    }
}

fn main() {
    let mut app = App::new();
    // Third-party characters for `--kaykit` (never copied into assets/).
    app.register_asset_source(
        "shared",
        bevy::asset::io::AssetSourceBuilder::platform_default("../shared/assets", None),
    );
    app.insert_resource(Pair::choose())
        .add_plugins((
            default_plugins("bevy_ik_rig: retarget"),
            IkPlugin,
            IkPanelPlugin,
            ExampleSupportPlugin,
        ))
        .add_systems(Startup, setup)
        .add_systems(
            Update,
            (start_when_ready, toggle_compensation, update_status),
        )
        .run();
}

/// Which character a scene holder is.
#[derive(Component, Clone, Copy, PartialEq, Eq)]
enum Role {
    Source,
    Target,
}

/// Set by the scenes' ready observers.
#[derive(Component)]
struct Ready;

fn setup(
    mut commands: Commands,
    asset_server: Res<AssetServer>,
    pair: Res<Pair>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    spawn_camera_and_lights(
        &mut commands,
        OrbitCamera {
            focus: Vec3::new(0.0, 0.85, 0.0),
            distance: 3.6,
            yaw: 0.5,
            pitch: -0.15,
        },
    );
    spawn_help(
        &mut commands,
        "drag: orbit   wheel: zoom   C: raw transfer / full retarget   G: gizmos   P: panel",
    );
    spawn_status_line(&mut commands);
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(30.0, 30.0))),
        MeshMaterial3d(materials.add(Color::srgb(0.45, 0.5, 0.45))),
    ));
    for (role, file, x) in [
        (Role::Source, &pair.source, -0.7),
        (Role::Target, &pair.target, 0.7),
    ] {
        let scene = asset_server.load(GltfAssetLabel::Scene(0).from_asset(file.clone()));
        commands
            .spawn((
                Name::new(file.clone()),
                WorldAssetRoot(scene),
                Transform::from_xyz(x, 0.0, 0.0),
                role,
            ))
            .observe(|ready: On<WorldInstanceReady>, mut commands: Commands| {
                commands.entity(ready.entity).insert(Ready);
            });
    }
}

/// What `start_when_ready` reads of the spawned scenes.
#[derive(bevy::ecs::system::SystemParam)]
struct SceneQueries<'w, 's> {
    players: Query<'w, 's, (Entity, &'static mut AnimationPlayer)>,
    children: Query<'w, 's, &'static Children>,
    names: Query<'w, 's, &'static Name>,
}

/// Once both characters are in the world: the source walks, the target
/// follows it.
fn start_when_ready(
    mut commands: Commands,
    holders: Query<(Entity, &Role), With<Ready>>,
    started: Query<(), With<Retarget>>,
    asset_server: Res<AssetServer>,
    pair: Res<Pair>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
    mut scene: SceneQueries,
) {
    let SceneQueries {
        players,
        children,
        names,
    } = &mut scene;
    if !started.is_empty() || holders.iter().count() < 2 {
        return;
    }
    let find = |role| {
        holders
            .iter()
            .find(|(_, r)| **r == role)
            .map(|(e, _)| e)
            .unwrap()
    };
    let (source, target) = (find(Role::Source), find(Role::Target));
    // The rest poses are taken now, before the source moves.
    commands.entity(target).insert(Retarget::from(source));
    let walk =
        asset_server.load(GltfAssetLabel::Animation(pair.walk.1).from_asset(pair.walk.0.clone()));
    let Some(rig_name) = pair.rig_without_clips else {
        play_below(&mut commands, source, walk, &mut graphs, players, children);
        return;
    };
    // KayKit's character file has no clips: give its rig animation targets
    // and a player, then play the walk from the clips file.
    let Some(rig) = children
        .iter_descendants(source)
        .find(|e| names.get(*e).is_ok_and(|n| n.as_str() == rig_name))
    else {
        warn!("no {rig_name} node under the source");
        return;
    };
    let (graph, node) = AnimationGraph::from_clip(walk);
    let graph = graphs.add(graph);
    commands.queue(move |world: &mut World| {
        bevy_ik_rig::retarget::add_animation_targets(world, rig);
        let mut player = AnimationPlayer::default();
        player.play(node).repeat();
        world
            .entity_mut(rig)
            .insert((player, AnimationGraphHandle(graph)));
    });
}

fn toggle_compensation(keys: Res<ButtonInput<KeyCode>>, mut retargets: Query<&mut Retarget>) {
    if keys.just_pressed(KeyCode::KeyC) {
        for mut retarget in &mut retargets {
            retarget.settings.compensate = !retarget.settings.compensate;
        }
    }
}

fn update_status(
    retargets: Query<(&Retarget, &RetargetState)>,
    mut text: Query<&mut Text, With<StatusText>>,
) {
    let Ok(mut text) = text.single_mut() else {
        return;
    };
    text.0 = match retargets.single() {
        Ok((retarget, state)) => format!(
            "{}   problem: {}",
            if retarget.settings.compensate {
                "full retarget: rest-pose compensation, limb directions, scaled hips"
            } else {
                "raw transfer: local rotations copied"
            },
            state.problem().map_or("none".into(), |p| format!("{p:?}"))
        ),
        Err(_) => "loading the characters ...".into(),
    };
}
