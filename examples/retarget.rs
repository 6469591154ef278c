//! The standard mannequin's walk played on the stocky one (other bone
//! names, other proportions) by `Retarget`; with `-- --kaykit`, when
//! `../shared/assets` is there, the KayKit mannequin's walk (clips from a
//! separate file, root turned 90 degrees) on the GDQuest mannequin.
//!
//! Baking: a `RetargetRecorder` records one loop of the walk as the target
//! plays it; the baked clip then plays on a third copy of the target, on
//! the right, through an ordinary `AnimationPlayer` (no retarget). B
//! records and bakes again.
//!
//! `cargo run --example retarget --features demo`
//! (`-- --screenshot out.png --frames 240` renders 240 frames, saves a PNG
//! and exits)

#[path = "support/mod.rs"]
mod support;

use bevy::gltf::GltfAssetLabel;
use bevy::prelude::*;
use bevy::world_serialization::{WorldAssetRoot, WorldInstanceReady};
use bevy_ik_rig::panel::IkPanelPlugin;
use bevy_ik_rig::prelude::*;
use bevy_ik_rig::retarget::{Retarget, RetargetRecorder, RetargetState};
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
        .init_resource::<Bake>()
        .add_systems(
            Update,
            (
                start_when_ready,
                toggle_compensation,
                (record_one_loop, bake_when_recorded, play_baked_copy).chain(),
                update_status,
            ),
        )
        .run();
}

/// Which character a scene holder is.
#[derive(Component, Clone, Copy, PartialEq, Eq)]
enum Role {
    Source,
    Target,
    /// A copy of the target that plays the baked clip.
    Baked,
}

/// Where baking is: the walk being played, then one loop recorded, then
/// the baked clip playing on the copy.
#[derive(Resource, Default)]
struct Bake {
    /// Frames since the source's walk started (the recorder is added once
    /// the source's player samples it, so the loop closes on itself).
    frames_playing: u32,
    recording: bool,
    /// The baked clip, its keys and length, until the copy plays it.
    baked: Option<(Handle<AnimationClip>, usize, f32)>,
    playing: bool,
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
            focus: Vec3::new(0.7, 0.85, 0.0),
            distance: 4.6,
            yaw: 0.5,
            pitch: -0.15,
        },
    );
    spawn_help(
        &mut commands,
        "drag: orbit   wheel: zoom   C: raw transfer / full retarget   B: bake again   G: gizmos   P: panel",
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
        spawn_character(&mut commands, &asset_server, role, file, x);
    }
}

/// Spawns `file`'s scene at `x`, marked `Ready` once it is in the world.
fn spawn_character(
    commands: &mut Commands,
    asset_server: &AssetServer,
    role: Role,
    file: &str,
    x: f32,
) {
    let scene = asset_server.load(GltfAssetLabel::Scene(0).from_asset(file.to_string()));
    commands
        .spawn((
            Name::new(file.to_string()),
            WorldAssetRoot(scene),
            Transform::from_xyz(x, 0.0, 0.0),
            role,
        ))
        .observe(|ready: On<WorldInstanceReady>, mut commands: Commands| {
            commands.entity(ready.entity).insert(Ready);
        });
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
    let pair_ready = [Role::Source, Role::Target]
        .iter()
        .all(|role| holders.iter().any(|(_, r)| r == role));
    if !started.is_empty() || !pair_ready {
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

/// Once the source's walk has played a few frames (and its clip is in):
/// records one loop of it on the target; B starts again.
fn record_one_loop(
    mut commands: Commands,
    keys: Res<ButtonInput<KeyCode>>,
    targets: Query<(Entity, &Role), With<Retarget>>,
    (asset_server, pair, clips): (Res<AssetServer>, Res<Pair>, Res<Assets<AnimationClip>>),
    mut bake: ResMut<Bake>,
) {
    let Some((target, _)) = targets.iter().find(|(_, role)| **role == Role::Target) else {
        return;
    };
    // The source's walk (loading it again gives the same handle).
    let walk =
        asset_server.load(GltfAssetLabel::Animation(pair.walk.1).from_asset(pair.walk.0.clone()));
    let Some(walk) = clips.get(&walk) else {
        return;
    };
    let duration = walk.duration();
    bake.frames_playing += 1;
    if keys.just_pressed(KeyCode::KeyB) {
        bake.recording = false;
    }
    if !bake.recording && bake.frames_playing > 3 {
        commands
            .entity(target)
            .insert(RetargetRecorder::one_loop(duration));
        bake.recording = true;
    }
}

/// Bakes a finished recording into a clip.
fn bake_when_recorded(
    mut commands: Commands,
    recorders: Query<(Entity, &RetargetRecorder)>,
    mut clips: ResMut<Assets<AnimationClip>>,
    mut bake: ResMut<Bake>,
) {
    for (target, recorder) in recorders.iter().filter(|(_, r)| r.is_finished()) {
        commands.entity(target).remove::<RetargetRecorder>();
        match recorder.bake() {
            Ok(clip) => {
                let seconds = clip.duration();
                bake.baked = Some((clips.add(clip), recorder.len(), seconds));
                bake.playing = false;
            }
            Err(why) => warn!("nothing to bake: {why}"),
        }
    }
}

/// Spawns the copy of the target the first time, and plays the baked clip
/// on it once it is in the world.
fn play_baked_copy(
    mut commands: Commands,
    characters: Query<(Entity, &Role, Has<Ready>)>,
    asset_server: Res<AssetServer>,
    pair: Res<Pair>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
    mut scene: SceneQueries,
    mut bake: ResMut<Bake>,
) {
    let Some((clip, _, _)) = bake.baked.clone() else {
        return;
    };
    if bake.playing {
        return;
    }
    let copy = characters
        .iter()
        .find(|(_, role, _)| **role == Role::Baked)
        .map(|(copy, _, ready)| (copy, ready));
    match copy {
        None => spawn_character(&mut commands, &asset_server, Role::Baked, &pair.target, 2.1),
        Some((copy, true)) => {
            let SceneQueries {
                players, children, ..
            } = &mut scene;
            play_below(&mut commands, copy, clip, &mut graphs, players, children);
            bake.playing = true;
        }
        Some((_, false)) => {}
    }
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
    recorders: Query<&RetargetRecorder>,
    bake: Res<Bake>,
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
    let baking = match (recorders.single(), &bake.baked) {
        (Ok(recorder), _) => format!("recording one loop: {} frames", recorder.len()),
        (Err(_), Some((_, keys, seconds))) => format!(
            "baked: {keys} keys over {seconds:.2} s, playing on the right (an AnimationPlayer, no retarget)"
        ),
        (Err(_), None) => String::new(),
    };
    text.0 = format!("{}\n{baking}", text.0);
}
