//! Ours against `bevy_mod_inverse_kinematics` 0.12 in the same kind of
//! headless app: the same chains, the same targets (a new one every frame,
//! the chains reset to their rest pose first, as an animation would), one
//! thread; time per frame in the IK systems and the accuracy reached.
//! Or targets that move smoothly, as in a game ([`Targets::Circling`]).

use bevy::app::{App, Last, PostUpdate, PreUpdate, TaskPoolPlugin, Update};
use bevy::ecs::schedule::{ScheduleLabel, SingleThreadedExecutor};
use bevy::math::{Quat, Vec3};
use bevy::prelude::*;
use bevy::transform::systems::{
    mark_dirty_trees, propagate_parent_transforms, sync_simple_transforms,
};
use bevy_ik_rig::IkTimings;
use bevy_ik_rig::prelude::*;
use bevy_mod_inverse_kinematics::{IKSolverSystemSet, IkConstraint, InverseKinematicsPlugin};
use std::time::{Duration, Instant};

use crate::solver::REACHED;
use crate::{Rng, TargetCircle, random_chain, reachable_target};

/// Which solver runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// bevy_ik_rig: `TwoBoneIk` for 2 joints, `CcdIk` otherwise.
    Ours,
    /// bevy_mod_inverse_kinematics' `IkConstraint`.
    Peer,
}

/// Where the targets go, frame after frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Targets {
    /// A new reachable target every frame.
    Jumping,
    /// Each target goes round a circle the chain reaches all round
    /// ([`TargetCircle`]) at one reach per second.
    Circling,
}

/// The pose each chain is put at before IK, every frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StartPose {
    /// Its rest pose (as an animation would put it).
    #[default]
    Rest,
    /// Where IK left it last frame: the peer's solver then starts from
    /// last frame's solution (a warm start). Ours would not (the pose
    /// ledger takes a bone left as IK wrote it for one nothing rewrote,
    /// and puts its pre-IK pose back before solving): its CCD chains get
    /// `CcdIk::warm_start` instead.
    LastSolution,
}

/// What a run measured.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameFigures {
    /// Time in the IK systems per frame, milliseconds (mean).
    pub ms_per_frame: f64,
    pub reached_share: f64,
    pub mean_error: f64,
    pub max_error: f64,
    /// Our CCD chains' sweeps per solve (mean); `None` for the peer and
    /// the two-bone solve.
    pub mean_sweeps: Option<f64>,
}

#[derive(Component)]
struct BenchChain {
    joints: Vec<Entity>,
    rest: Vec<Quat>,
    effector: Entity,
    target: Entity,
    targets: Vec<Vec3>,
    circle: Option<TargetCircle>,
    reach: f32,
    /// Last frame's solution ([`StartPose::LastSolution`]).
    solved: Vec<Quat>,
}

impl BenchChain {
    /// The chain's target on `frame` (`index`: the chain's place).
    fn target(&self, frame: usize, index: usize) -> Vec3 {
        match self.circle {
            Some(circle) => circle.at(frame, index as f32),
            None => self.targets[(frame + index) % self.targets.len()],
        }
    }
}

#[derive(Resource, Default)]
struct Run {
    frame: usize,
    warmup: usize,
    start: StartPose,
    ik_time: Duration,
    peer_started: Option<Instant>,
    errors: Vec<(f32, f32)>,
    sweeps: Vec<u32>,
}

/// One side-by-side run.
#[derive(Clone, Copy, Debug)]
pub struct PeerRun {
    pub side: Side,
    pub joints: usize,
    pub chains: usize,
    pub iterations: u32,
    /// Where our CCD stops (default 1e-3 x reach).
    pub tolerance: Option<f32>,
    pub warmup: usize,
    pub frames: usize,
    pub seed: u64,
    pub targets: Targets,
    pub start: StartPose,
}

/// Runs `chains` chains of `joints` joints for `warmup + frames` frames.
pub fn peer_run(run: PeerRun) -> FrameFigures {
    let PeerRun {
        side,
        joints,
        chains,
        iterations,
        tolerance,
        warmup,
        frames,
        seed,
        targets: target_motion,
        start,
    } = run;
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins.set(TaskPoolPlugin {
            task_pool_options: crate::crowd::compute_threads(1),
        }),
        TransformPlugin,
    ));
    single_threaded(&mut app);
    match side {
        Side::Ours => {
            app.add_plugins(IkPlugin);
        }
        Side::Peer => {
            app.add_plugins(InverseKinematicsPlugin).add_systems(
                Update,
                (
                    start_peer_clock.before(IKSolverSystemSet),
                    stop_peer_clock.after(IKSolverSystemSet),
                ),
            );
        }
    }
    app.insert_resource(Run {
        warmup,
        start,
        ..default()
    })
    // The peer reads `GlobalTransform`: propagate the reset pose first.
    .add_systems(
        PreUpdate,
        (
            reset_chains,
            mark_dirty_trees,
            propagate_parent_transforms,
            sync_simple_transforms,
        )
            .chain(),
    )
    .add_systems(Last, measure);

    let mut rng = Rng::new(seed);
    let world = app.world_mut();
    for _ in 0..chains {
        let chain = random_chain(&mut rng, joints);
        let targets: Vec<Vec3> = (0..16)
            .map(|_| reachable_target(&chain, &mut rng))
            .collect();
        let reach = chain.reach();
        let circle = (target_motion == Targets::Circling)
            .then(|| TargetCircle::new(&chain, &mut rng, targets[0]));
        let base = world
            .spawn(
                Transform::from_translation(chain.base_position).with_rotation(chain.base_rotation),
            )
            .id();
        let mut parent = base;
        let mut entities = Vec::new();
        for index in 0..joints {
            let offset = if index == 0 {
                Vec3::ZERO
            } else {
                chain.offsets[index - 1]
            };
            parent = world
                .spawn((
                    Transform::from_translation(offset).with_rotation(chain.locals[index]),
                    ChildOf(parent),
                ))
                .id();
            entities.push(parent);
        }
        let target = world.spawn(Transform::default()).id();
        let effector = world
            .spawn((
                Transform::from_translation(chain.offsets[joints - 1]),
                ChildOf(parent),
            ))
            .id();
        match (side, joints) {
            (Side::Ours, 2) => {
                world.entity_mut(effector).insert(TwoBoneIk {
                    target: target.into(),
                    ..default()
                });
            }
            (Side::Ours, _) => {
                world.entity_mut(effector).insert(CcdIk {
                    target: target.into(),
                    chain_length: joints,
                    iterations,
                    tolerance: tolerance.unwrap_or(REACHED * reach),
                    warm_start: start == StartPose::LastSolution,
                    ..default()
                });
            }
            (Side::Peer, _) => {
                world.entity_mut(effector).insert(IkConstraint {
                    chain_length: joints,
                    iterations: iterations as usize,
                    target,
                    pole_target: None,
                    pole_angle: 0.0,
                    enabled: true,
                });
            }
        }
        world.spawn(BenchChain {
            joints: entities,
            rest: chain.locals.clone(),
            effector,
            target,
            targets,
            circle,
            reach,
            solved: Vec::new(),
        });
    }
    app.finish();
    app.cleanup();
    for _ in 0..warmup + frames {
        app.update();
    }
    let run = app.world().resource::<Run>();
    let count = run.errors.len() as f64;
    FrameFigures {
        ms_per_frame: run.ik_time.as_secs_f64() * 1e3 / frames as f64,
        reached_share: run
            .errors
            .iter()
            .filter(|(error, reach)| *error <= REACHED * reach)
            .count() as f64
            / count,
        mean_error: run
            .errors
            .iter()
            .map(|(error, _)| *error as f64)
            .sum::<f64>()
            / count,
        max_error: run
            .errors
            .iter()
            .map(|(error, _)| *error as f64)
            .fold(0.0, f64::max),
        mean_sweeps: (!run.sweeps.is_empty()).then(|| {
            run.sweeps.iter().map(|&sweeps| sweeps as f64).sum::<f64>() / run.sweeps.len() as f64
        }),
    }
}

/// One thread, and executors that run one system at a time.
pub fn single_threaded(app: &mut App) {
    for label in [
        PreUpdate.intern(),
        Update.intern(),
        PostUpdate.intern(),
        Last.intern(),
    ] {
        app.edit_schedule(label, |schedule| {
            schedule.set_executor(SingleThreadedExecutor::new());
        });
    }
}

/// The "animation": every chain back at rest (or at last frame's
/// solution), a new target.
fn reset_chains(chains: Query<&BenchChain>, mut transforms: Query<&mut Transform>, run: Res<Run>) {
    for (index, chain) in chains.iter().enumerate() {
        let start = match run.start {
            StartPose::LastSolution if !chain.solved.is_empty() => &chain.solved,
            _ => &chain.rest,
        };
        for (joint, rotation) in chain.joints.iter().zip(start) {
            transforms.get_mut(*joint).unwrap().rotation = *rotation;
        }
        let target = chain.target(run.frame, index);
        transforms.get_mut(chain.target).unwrap().translation = target;
    }
}

fn start_peer_clock(mut run: ResMut<Run>) {
    run.peer_started = Some(Instant::now());
}

fn stop_peer_clock(mut run: ResMut<Run>) {
    if let Some(started) = run.peer_started.take()
        && run.frame >= run.warmup
    {
        run.ik_time += started.elapsed();
    }
}

/// After propagation: where each effector ended, against its target (and
/// our CCD chains' sweeps); each chain's solution, for a warm start.
fn measure(
    mut chains: Query<&mut BenchChain>,
    globals: Query<&GlobalTransform>,
    transforms: Query<&Transform>,
    states: Query<&IkChainState, With<CcdIk>>,
    timings: Option<Res<IkTimings>>,
    mut run: ResMut<Run>,
) {
    if run.frame >= run.warmup {
        if let Some(timings) = timings {
            run.ik_time += timings.total();
        }
        for (index, chain) in chains.iter().enumerate() {
            let target = chain.target(run.frame, index);
            let effector = globals.get(chain.effector).unwrap().translation();
            run.errors.push((effector.distance(target), chain.reach));
            if let Ok(state) = states.get(chain.effector) {
                run.sweeps.push(state.iterations());
            }
        }
    }
    if run.start == StartPose::LastSolution {
        for mut chain in &mut chains {
            let solved: Vec<Quat> = chain
                .joints
                .iter()
                .map(|joint| transforms.get(*joint).unwrap().rotation)
                .collect();
            chain.solved = solved;
        }
    }
    run.frame += 1;
}
