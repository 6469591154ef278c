//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod solver_check;
pub mod warnings;

use bevy::math::{Quat, Vec3};
use bevy_ik_rig::solvers::JointPose;

/// A small seeded generator (SplitMix64): tests must be reproducible and
/// need nothing more.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    pub fn range(&mut self, low: f32, high: f32) -> f32 {
        low + (high - low) * self.unit()
    }

    /// Uniform on the unit sphere.
    pub fn direction(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let length = v.length();
            if length > 0.1 && length <= 1.0 {
                return v / length;
            }
        }
    }

    /// A uniformly random rotation.
    pub fn rotation(&mut self) -> Quat {
        let (u1, u2, u3) = (self.unit(), self.range(0.0, 1.0), self.unit());
        let (s1, s2) = ((1.0 - u1).sqrt(), u1.sqrt());
        let tau = core::f32::consts::TAU;
        Quat::from_xyzw(
            s1 * (tau * u2).sin(),
            s1 * (tau * u2).cos(),
            s2 * (tau * u3).sin(),
            s2 * (tau * u3).cos(),
        )
        .normalize()
    }
}

/// A chain in forward kinematics terms: each joint's local rotation and the
/// offset to the next joint in that joint's frame.
#[derive(Clone, Debug)]
pub struct FkChain {
    pub base_position: Vec3,
    pub base_rotation: Quat,
    pub locals: Vec<Quat>,
    pub offsets: Vec<Vec3>,
}

impl FkChain {
    /// World poses of every joint plus the effector (`locals.len() + 1`).
    pub fn poses(&self) -> Vec<JointPose> {
        self.poses_with(&self.locals)
    }

    pub fn poses_with(&self, locals: &[Quat]) -> Vec<JointPose> {
        let mut poses = Vec::with_capacity(locals.len() + 1);
        let mut parent = self.base_rotation;
        let mut position = self.base_position;
        for (local, offset) in locals.iter().zip(&self.offsets) {
            let rotation = parent * *local;
            poses.push(JointPose::new(position, rotation, parent));
            position += rotation * *offset;
            parent = rotation;
        }
        poses.push(JointPose::new(position, parent, parent));
        poses
    }

    pub fn reach(&self) -> f32 {
        self.offsets.iter().map(|o| o.length()).sum()
    }
}

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_ik_rig::IkPlugin;
use std::time::Duration;

/// Frame length of the headless apps: 60 fps, fixed, so animation is
/// deterministic.
pub const FRAME: Duration = Duration::from_nanos(16_666_667);

/// A headless app: no window, no renderer, fixed time steps, animation on.
pub fn headless_app() -> App {
    headless_app_with(|_| {})
}

/// [`headless_app`] with more plugins or resources added by `extend`
/// before the app is finished.
pub fn headless_app_with(extend: impl FnOnce(&mut App)) -> App {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        TransformPlugin,
        AssetPlugin::default(),
        bevy::animation::AnimationPlugin,
        IkPlugin,
    ));
    finish_headless(app, extend)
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
    bevy_ik_rig::retarget::add_animation_targets(app.world_mut(), rig);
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
