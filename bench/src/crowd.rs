//! The crowd: N of the project's mannequins, each walking in place with an
//! `AnimationPlayer`, both feet planted on hilly height-field ground and a
//! CCD arm reaching for a moving target (and, in [`crowd_run_with`] with
//! `heads`, chest, neck and head looking at a target flying over the
//! crowd). Measures, per frame, the time in the IK systems against the
//! time Bevy spends sampling the animation of the same characters, and
//! heap allocations inside the IK systems.

use bevy::animation::{AnimationPlayer, graph::AnimationGraph, graph::AnimationGraphHandle};
use bevy::app::{
    AnimationSystems, TaskPoolOptions, TaskPoolPlugin, TaskPoolThreadAssignmentPolicy,
};
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy::transform::TransformSystems;
use bevy_ik_rig::IkTimings;
use bevy_ik_rig::foot_planting::{FootPlantingPlugin, HeightField, HeightFieldGround};
use bevy_ik_rig::mannequin::{Bone, MannequinSpec, spawn_mannequin};
use bevy_ik_rig::prelude::*;
use std::time::{Duration, Instant};

use crate::Rng;
use crate::alloc::allocations;

/// What a crowd run measured, per frame (means over the measured frames).
#[derive(Clone, Copy, Debug, Default)]
pub struct CrowdFigures {
    pub characters: usize,
    pub threads: usize,
    /// Span of Bevy's `AnimationSystems`, ms.
    pub animation_ms: f64,
    /// Time in the IK systems (`IkTimings::total`), ms.
    pub ik_ms: f64,
    /// Of which foot planting (`IkTimings::foot_planting`) and the arms'
    /// chains (`IkTimings::solve`), ms.
    pub foot_planting_ms: f64,
    pub arm_ms: f64,
    /// Of which the heads' aim chains (`IkTimings::aim`), ms.
    pub aim_ms: f64,
    /// Whole `App::update`, ms.
    pub frame_ms: f64,
    /// Heap allocations between the end of animation and the end of the
    /// IK systems.
    pub ik_allocations: f64,
    /// Heap allocations in the whole frame.
    pub frame_allocations: f64,
    /// Worst planted-ankle and arm errors in the last frame, m.
    pub worst_leg_error: f32,
    pub worst_arm_error: f32,
    /// CCD sweeps the arms used in the last frame, on average.
    pub mean_arm_sweeps: f64,
    /// Heads: the worst aim miss in the last frame of those on target
    /// (not clamped), m, and the share on target.
    pub worst_aim_error: f32,
    pub aims_on_target: f64,
}

/// The target the heads look at: it flies a circle over the crowd.
#[derive(Component)]
struct HeadTarget {
    centre: Vec3,
    radius: f32,
}

#[derive(Resource, Default)]
struct Clocks {
    animation_started: Option<Instant>,
    animation: Duration,
    allocations_after_animation: u64,
    ik_allocations: u64,
}

#[derive(Component)]
struct ArmTarget {
    around: Vec3,
    phase: f32,
}

/// Task pools with exactly `threads` compute threads (Bevy's own split of
/// a thread count gives one each to I/O and async compute first, which on
/// two threads leaves compute, and so every `par_iter`, a single thread).
pub fn compute_threads(threads: usize) -> TaskPoolOptions {
    let one = |policy: TaskPoolThreadAssignmentPolicy| TaskPoolThreadAssignmentPolicy {
        min_threads: 1,
        max_threads: 1,
        ..policy
    };
    let defaults = TaskPoolOptions::default();
    TaskPoolOptions {
        min_total_threads: threads + 2,
        max_total_threads: threads + 2,
        io: one(defaults.io),
        async_compute: one(defaults.async_compute),
        compute: TaskPoolThreadAssignmentPolicy {
            min_threads: threads,
            max_threads: threads,
            ..defaults.compute
        },
    }
}

/// Rolling hills, up to about 20 cm.
fn hills(p: Vec2) -> f32 {
    0.15 * (0.7 * p.x).sin() * (0.6 * p.y).cos() + 0.05 * (2.3 * p.x + 1.1 * p.y).sin()
}

/// Runs `characters` mannequins on `threads` threads.
pub fn crowd_run(characters: usize, threads: usize, warmup: usize, frames: usize) -> CrowdFigures {
    crowd_run_with(characters, threads, warmup, frames, false)
}

/// [`crowd_run`], with every character's chest, neck and head looking at
/// one target flying over the crowd when `heads`.
pub fn crowd_run_with(
    characters: usize,
    threads: usize,
    warmup: usize,
    frames: usize,
    heads: bool,
) -> CrowdFigures {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins.set(TaskPoolPlugin {
            task_pool_options: compute_threads(threads),
        }),
        TransformPlugin,
        AssetPlugin::default(),
        bevy::animation::AnimationPlugin,
        IkPlugin,
        FootPlantingPlugin::<HeightFieldGround>::default(),
    ));
    if threads == 1 {
        crate::peer::single_threaded(&mut app);
    }
    app.insert_resource(HeightField::new(hills))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / 60.0,
        )))
        .init_resource::<Clocks>()
        .add_systems(Update, (move_arm_targets, move_head_target))
        .add_systems(
            PostUpdate,
            (
                start_animation_clock.before(AnimationSystems),
                stop_animation_clock
                    .after(AnimationSystems)
                    .before(IkSystems::Retarget),
                count_ik_allocations
                    .after(IkSystems::Solve)
                    .before(TransformSystems::Propagate),
            ),
        );

    let spec = MannequinSpec::standard();
    let walk = spec.animation_clip(&spec.sample_walk(48));
    let world = app.world_mut();
    let walk = world.resource_mut::<Assets<AnimationClip>>().add(walk);
    let (graph, node) = AnimationGraph::from_clip(walk);
    let graph = world.resource_mut::<Assets<AnimationGraph>>().add(graph);
    let mut rng = Rng::new(7);
    let columns = (characters as f32).sqrt().ceil() as usize;
    let side = columns as f32 * 1.2;
    let head_target = heads.then(|| {
        world
            .spawn((
                Transform::from_xyz(0.5 * side, 2.5, 0.5 * side),
                HeadTarget {
                    centre: Vec3::new(0.5 * side, 2.5, 0.5 * side),
                    radius: 0.3 * side + 1.0,
                },
            ))
            .id()
    });
    for index in 0..characters {
        let (x, z) = (
            (index % columns) as f32 * 1.2,
            (index / columns) as f32 * 1.2,
        );
        let at = Transform::from_xyz(x, hills(Vec2::new(x, z)), z);
        let mannequin = spawn_mannequin(world, &spec, at, &[]);
        let root = mannequin.root;
        world
            .entity_mut(root)
            .insert((AnimationGraphHandle(graph.clone()), spec.foot_planting()));
        world
            .get_mut::<AnimationPlayer>(root)
            .unwrap()
            .play(node)
            .repeat()
            .seek_to(rng.range(0.0, 1.0));
        let around = Vec3::new(-0.35, 1.25, 0.3);
        let target = world
            .spawn((
                Transform::from_translation(around),
                ArmTarget {
                    around,
                    phase: rng.range(0.0, 6.0),
                },
                ChildOf(root),
            ))
            .id();
        world.entity_mut(mannequin.get(Bone::HandR)).insert(CcdIk {
            target: target.into(),
            chain_length: 3,
            iterations: 10,
            tolerance: 1e-3,
            ..default()
        });
        if let Some(head_target) = head_target {
            world.entity_mut(mannequin.get(Bone::Head)).insert(AimIk {
                target: head_target.into(),
                chain_length: 3,
                axis: AimAxis {
                    forward: Vec3::Z,
                    up: Vec3::Y,
                    offset: Vec3::new(0.0, 0.09, 0.1),
                },
                clamp: AimClamp::cone(80f32.to_radians()),
                world_up: Some(Vec3::Y),
                max_speed: 300f32.to_radians(),
                ..default()
            });
        }
    }
    app.finish();
    app.cleanup();

    let mut figures = CrowdFigures {
        characters,
        threads,
        ..default()
    };
    for frame in 0..warmup + frames {
        let allocations_before = allocations();
        let started = Instant::now();
        app.update();
        let spent = started.elapsed();
        if frame >= warmup {
            figures.frame_ms += spent.as_secs_f64() * 1e3;
            figures.frame_allocations += (allocations() - allocations_before) as f64;
            let world = app.world_mut();
            let ik = *world.resource::<IkTimings>();
            figures.ik_ms += ik.total().as_secs_f64() * 1e3;
            figures.foot_planting_ms += ik.foot_planting.as_secs_f64() * 1e3;
            figures.arm_ms += ik.solve.as_secs_f64() * 1e3;
            figures.aim_ms += ik.aim.as_secs_f64() * 1e3;
            let mut clocks = world.resource_mut::<Clocks>();
            figures.animation_ms += clocks.animation.as_secs_f64() * 1e3;
            figures.ik_allocations += clocks.ik_allocations as f64;
            clocks.animation = Duration::ZERO;
        }
    }
    let frames = frames as f64;
    figures.frame_ms /= frames;
    figures.frame_allocations /= frames;
    figures.ik_ms /= frames;
    figures.foot_planting_ms /= frames;
    figures.arm_ms /= frames;
    figures.aim_ms /= frames;
    figures.animation_ms /= frames;
    figures.ik_allocations /= frames;

    let world = app.world_mut();
    let mut legs = world.query::<&bevy_ik_rig::foot_planting::FootPlantingState>();
    figures.worst_leg_error = legs
        .iter(world)
        .flat_map(|state| state.legs().iter().map(|leg| leg.error))
        .fold(0.0, f32::max);
    let mut arms = world.query_filtered::<&IkChainState, With<CcdIk>>();
    figures.worst_arm_error = arms
        .iter(world)
        .map(IkChainState::error)
        .fold(0.0, f32::max);
    figures.mean_arm_sweeps = arms
        .iter(world)
        .map(|arm| arm.iterations() as f64)
        .sum::<f64>()
        / characters.max(1) as f64;
    let mut aims = world.query_filtered::<&IkChainState, With<AimIk>>();
    let on_target: Vec<f32> = aims
        .iter(world)
        .filter(|aim| !aim.aim_clamped())
        .map(IkChainState::error)
        .collect();
    figures.worst_aim_error = on_target.iter().copied().fold(0.0, f32::max);
    figures.aims_on_target = on_target.len() as f64 / characters.max(1) as f64;
    figures
}

fn start_animation_clock(mut clocks: ResMut<Clocks>) {
    clocks.animation_started = Some(Instant::now());
}

fn stop_animation_clock(mut clocks: ResMut<Clocks>) {
    if let Some(started) = clocks.animation_started.take() {
        clocks.animation += started.elapsed();
    }
    clocks.allocations_after_animation = allocations();
}

fn count_ik_allocations(mut clocks: ResMut<Clocks>) {
    clocks.ik_allocations = allocations() - clocks.allocations_after_animation;
}

/// The arm targets circle in front of each character's chest.
fn move_arm_targets(time: Res<Time>, mut targets: Query<(&mut Transform, &ArmTarget)>) {
    let t = time.elapsed_secs();
    for (mut transform, target) in &mut targets {
        let angle = t * 1.7 + target.phase;
        transform.translation =
            target.around + Vec3::new(0.12 * angle.cos(), 0.1 * angle.sin(), 0.08 * angle.sin());
    }
}

/// The heads' target flies a circle over the crowd, bobbing.
fn move_head_target(time: Res<Time>, mut targets: Query<(&mut Transform, &HeadTarget)>) {
    let t = time.elapsed_secs() * 0.5;
    for (mut transform, target) in &mut targets {
        transform.translation = target.centre
            + Vec3::new(
                target.radius * t.cos(),
                0.8 * (1.3 * t).sin(),
                target.radius * t.sin(),
            );
    }
}
