//! Helpers shared by the integration tests.
#![allow(dead_code)]

mod chain;
pub mod solver_check;
pub mod warnings;

#[allow(unused_imports)] // not every test binary uses both
pub use chain::{FkChain, Rng};

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_ik_rig::IkPlugin;
use std::time::Duration;

/// Frame length of the headless apps: 60 fps, fixed, so animation is
/// deterministic.
pub const FRAME: Duration = Duration::from_nanos(16_666_667);

/// The `TargetOutOfReach` a chain reports, as `(root, distance, reach)`;
/// panics on any other problem.
pub fn out_of_reach(problem: Option<bevy_ik_rig::prelude::IkProblem>) -> (Entity, f32, f32) {
    match problem {
        Some(bevy_ik_rig::prelude::IkProblem::TargetOutOfReach {
            root,
            distance,
            reach,
        }) => (root, distance, reach),
        other => panic!("not TargetOutOfReach: {other:?}"),
    }
}

/// A headless app: no window, no renderer, fixed time steps, animation on.
pub fn headless_app() -> App {
    headless_app_with(|_| {})
}

/// [`headless_app`] with more plugins or resources added by `extend`
/// before the app is finished.
pub fn headless_app_with(extend: impl FnOnce(&mut App)) -> App {
    headless_app_around(|_| {}, extend)
}

/// [`headless_app_with`], `before` given the app before `IkPlugin` is
/// added (systems added first run first among those of no order).
pub fn headless_app_around(before: impl FnOnce(&mut App), extend: impl FnOnce(&mut App)) -> App {
    two_compute_threads();
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        TransformPlugin,
        AssetPlugin::default(),
        bevy::animation::AnimationPlugin,
    ));
    before(&mut app);
    app.add_plugins(IkPlugin);
    finish_headless(app, extend)
}

/// At least two compute threads, whatever the machine, so the IK systems'
/// parallel paths (chains and rigs handed out in batches to two tasks) are
/// what the tests run. Bevy's task pools are set once per process: the
/// first app of a test binary sets them, later `TaskPoolPlugin`s keep them.
pub fn two_compute_threads() -> usize {
    use bevy::tasks::{ComputeTaskPool, TaskPoolBuilder};
    ComputeTaskPool::get_or_init(|| TaskPoolBuilder::new().num_threads(2).build()).thread_num()
}

/// Fixed time steps, the caller's additions, and the app finished: the
/// common tail of the headless apps.
fn finish_headless(mut app: App, extend: impl FnOnce(&mut App)) -> App {
    app.insert_resource(TimeUpdateStrategy::ManualDuration(FRAME));
    extend(&mut app);
    app.finish();
    app.cleanup();
    app
}

/// Spawns a chain of bones along `offsets` (each a child of the previous)
/// under `parent`; returns the bones, root first.
pub fn spawn_bones(world: &mut World, parent: Option<Entity>, offsets: &[Vec3]) -> Vec<Entity> {
    let mut bones = Vec::new();
    let mut parent = parent;
    for (index, offset) in offsets.iter().enumerate() {
        let mut bone = world.spawn((
            Transform::from_translation(*offset),
            Name::new(format!("bone{index}")),
        ));
        if let Some(parent) = parent {
            bone.insert(ChildOf(parent));
        }
        let id = bone.id();
        bones.push(id);
        parent = Some(id);
    }
    bones
}

/// The local rotations of `bones`.
pub fn local_rotations(app: &App, bones: &[Entity]) -> Vec<Quat> {
    bones
        .iter()
        .map(|bone| app.world().get::<Transform>(*bone).unwrap().rotation)
        .collect()
}

/// The largest angle between two poses of the same bones (radians):
/// `rotation_angle_between`, not `Quat::angle_between`, whose `acos`
/// reads 7e-4 rad into one rounding step.
pub fn largest_angle(a: &[Quat], b: &[Quat]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(a, b)| bevy_ik_rig::solvers::rotation_angle_between(*a, *b))
        .fold(0.0, f32::max)
}

pub fn global_translation(app: &App, entity: Entity) -> Vec3 {
    app.world()
        .get::<GlobalTransform>(entity)
        .unwrap()
        .translation()
}

/// Asserts that no `Transform` in the world holds a non-finite value.
pub fn assert_all_transforms_finite(app: &mut App) {
    let mut query = app.world_mut().query::<(Entity, &Transform)>();
    for (entity, transform) in query.iter(app.world()) {
        assert!(
            transform.translation.is_finite()
                && transform.rotation.is_finite()
                && transform.scale.is_finite(),
            "{entity} has a non-finite Transform: {transform:?}"
        );
    }
}

/// A headless app that loads glTF files from `asset_dir` (no renderer),
/// with `extend` run before the app is finished.
pub fn gltf_app(asset_dir: &std::path::Path, extend: impl FnOnce(&mut App)) -> App {
    two_compute_threads();
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        TransformPlugin,
        AssetPlugin {
            file_path: asset_dir.to_string_lossy().into_owned(),
            ..default()
        },
        bevy::world_serialization::WorldSerializationPlugin,
        bevy::image::ImagePlugin::default(),
        bevy::mesh::MeshPlugin,
        bevy::animation::AnimationPlugin,
        bevy::gltf::GltfPlugin::default(),
        IkPlugin,
    ));
    finish_headless(app, extend)
}

/// Loads the glTF `file`, spawns its first scene and updates until the
/// scene is in the world; returns the entity holding it and the glTF.
pub fn spawn_gltf_scene(app: &mut App, file: &str) -> (Entity, Handle<bevy::gltf::Gltf>) {
    use bevy::gltf::Gltf;
    use bevy::world_serialization::WorldAssetRoot;
    let gltf: Handle<Gltf> = app.world().resource::<AssetServer>().load(file.to_string());
    for _ in 0..5000 {
        if app.world().resource::<Assets<Gltf>>().contains(&gltf) {
            break;
        }
        if let Some(bevy::asset::LoadState::Failed(error)) = app
            .world()
            .resource::<AssetServer>()
            .get_load_state(gltf.id())
        {
            panic!("{file} failed to load: {error}");
        }
        app.update();
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let scene = app
        .world()
        .resource::<Assets<Gltf>>()
        .get(&gltf)
        .expect("the glTF loads")
        .scenes[0]
        .clone();
    let holder = app
        .world_mut()
        .spawn((WorldAssetRoot(scene), Transform::default()))
        .id();
    for _ in 0..1000 {
        app.update();
        if app
            .world()
            .get::<Children>(holder)
            .is_some_and(|children| !children.is_empty())
        {
            return (holder, gltf);
        }
    }
    panic!("{file} did not spawn");
}

/// The first entity named `name` below `root`.
pub fn find_named(app: &mut App, root: Entity, name: &str) -> Option<Entity> {
    let mut stack = vec![root];
    while let Some(entity) = stack.pop() {
        if app
            .world()
            .get::<Name>(entity)
            .is_some_and(|n| n.as_str() == name)
        {
            return Some(entity);
        }
        if let Some(children) = app.world().get::<Children>(entity) {
            stack.extend(children.iter());
        }
    }
    None
}

/// Plays `clip` in a loop on a rig whose file has no clips (KayKit's
/// `mannequin.glb`): animation targets first, then a player.
pub fn play_on_unanimated_rig(app: &mut App, rig: Entity, clip: Handle<AnimationClip>) {
    use bevy::animation::{
        AnimationPlayer,
        graph::{AnimationGraph, AnimationGraphHandle},
    };
    let added = bevy_ik_rig::retarget::add_animation_targets(app.world_mut(), rig);
    assert!(added > 0, "no animation targets under {rig}");
    let (graph, node) = AnimationGraph::from_clip(clip);
    let graph = app
        .world_mut()
        .resource_mut::<Assets<AnimationGraph>>()
        .add(graph);
    let mut player = AnimationPlayer::default();
    player.play(node).repeat();
    app.world_mut()
        .entity_mut(rig)
        .insert((player, AnimationGraphHandle(graph)));
}

/// Plays `clip` in a loop on `player`, an entity with an `AnimationPlayer`
/// (a glTF scene's own), giving it a graph of that one clip.
pub fn play_on_player(app: &mut App, player: Entity, clip: Handle<AnimationClip>) {
    use bevy::animation::graph::{AnimationGraph, AnimationGraphHandle};
    let (graph, node) = AnimationGraph::from_clip(clip);
    let graph = app
        .world_mut()
        .resource_mut::<Assets<AnimationGraph>>()
        .add(graph);
    let mut entity = app.world_mut().entity_mut(player);
    entity.insert(AnimationGraphHandle(graph));
    entity
        .get_mut::<AnimationPlayer>()
        .expect("an AnimationPlayer")
        .play(node)
        .repeat();
}

/// The clip named `clip` of the loaded glTF `gltf` (a handle kept from
/// [`spawn_gltf_scene`]: loading the file again would respawn its scene).
pub fn gltf_clip(app: &App, gltf: &Handle<bevy::gltf::Gltf>, clip: &str) -> Handle<AnimationClip> {
    app.world()
        .resource::<Assets<bevy::gltf::Gltf>>()
        .get(gltf)
        .expect("the glTF is loaded")
        .named_animations
        .get(clip)
        .unwrap_or_else(|| panic!("the glTF has no clip {clip}"))
        .clone()
}

/// The first entity with an `AnimationPlayer` at or below `root`.
pub fn player_below(app: &mut App, root: Entity) -> Option<Entity> {
    let mut players = app
        .world_mut()
        .query_filtered::<Entity, With<AnimationPlayer>>();
    let players: Vec<Entity> = players.iter(app.world()).collect();
    players.into_iter().find(|&player| {
        let mut up = Some(player);
        while let Some(entity) = up {
            if entity == root {
                return true;
            }
            up = app.world().get::<ChildOf>(entity).map(ChildOf::parent);
        }
        false
    })
}

/// The clip named `clip` in the glTF `file`, once loaded.
pub fn named_clip(app: &mut App, file: &str, clip: &str) -> Handle<AnimationClip> {
    use bevy::gltf::Gltf;
    let gltf: Handle<Gltf> = app.world().resource::<AssetServer>().load(file.to_string());
    for _ in 0..5000 {
        if let Some(gltf) = app.world().resource::<Assets<Gltf>>().get(&gltf) {
            return gltf
                .named_animations
                .get(clip)
                .unwrap_or_else(|| panic!("{file} has no clip {clip}"))
                .clone();
        }
        app.update();
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    panic!("{file} did not load");
}

/// The leg-length scale the `Retarget` on `target` measured, once it
/// has read both sides.
pub fn retarget_scale(app: &App, target: Entity) -> f32 {
    app.world()
        .get::<bevy_ik_rig::retarget::RetargetState>(target)
        .expect("a RetargetState")
        .scale()
        .expect("both sides read")
}

/// One more frame of `app`, every `Transform` finite after it, and the
/// foot-planting state of the rig at `root` then.
pub fn next_rig_frame(
    app: &mut App,
    root: Entity,
) -> &bevy_ik_rig::foot_planting::FootPlantingState {
    app.update();
    assert_all_transforms_finite(app);
    app.world()
        .get::<bevy_ik_rig::foot_planting::FootPlantingState>(root)
        .expect("the rig has a FootPlantingState after a frame")
}

/// A generated mannequin at `at`, its `AnimationPlayer` playing the
/// generator's walk on repeat.
pub fn walking_mannequin(
    app: &mut App,
    spec: &bevy_ik_rig::mannequin::MannequinSpec,
    at: Vec3,
) -> bevy_ik_rig::mannequin::MannequinBones {
    mannequin_playing(
        app,
        spec,
        Transform::from_translation(at),
        spec.sample_walk(48),
    )
}

/// A generated mannequin at `at`, its `AnimationPlayer` playing `clip` on
/// repeat.
pub fn mannequin_playing(
    app: &mut App,
    spec: &bevy_ik_rig::mannequin::MannequinSpec,
    at: Transform,
    clip: bevy_ik_rig::mannequin::ClipSamples,
) -> bevy_ik_rig::mannequin::MannequinBones {
    let mannequin = bevy_ik_rig::mannequin::spawn_mannequin(app.world_mut(), spec, at, &[clip]);
    app.world_mut()
        .get_mut::<AnimationPlayer>(mannequin.root)
        .expect("spawn_mannequin gives the root an AnimationPlayer")
        .play(mannequin.clips[0])
        .repeat();
    mannequin
}

/// The mannequin playing its walk at the origin with its stance feet held
/// (`FootLocking::on`) and a teleport distance of ten legs, so a platform
/// carrying it is not taken for a teleport: its bones and its two feet.
pub fn mannequin_held_on_a_deck(
    app: &mut App,
    spec: &bevy_ik_rig::mannequin::MannequinSpec,
) -> (bevy_ik_rig::mannequin::MannequinBones, [Entity; 2]) {
    use bevy_ik_rig::foot_planting::FootLocking;
    use bevy_ik_rig::mannequin::Bone;
    let mannequin = mannequin_playing(app, spec, Transform::default(), spec.sample_walk(48));
    let mut rig = spec.foot_planting();
    rig.locking = FootLocking::on(spec.leg_length());
    rig.teleport_distance = 10.0 * spec.leg_length();
    app.world_mut().entity_mut(mannequin.root).insert(rig);
    let feet = [Bone::FootL, Bone::FootR].map(|bone| mannequin.get(bone));
    (mannequin, feet)
}
