//! The systems that solve IK chains, and the steps they share.
//!
//! Every frame, for each chain:
//! 1. resolve its joints (the end and its ancestors);
//! 2. take each joint's rotation: its pre-IK one (the
//!    [pose ledger](crate::pose_ledger) restored it before the IK systems
//!    ran, so IK never builds up on bones without curves), or what a
//!    feature earlier in the frame made of it;
//! 3. rebuild world poses from that pose (`GlobalTransform` is stale here);
//! 4. solve, blend with the pre-IK pose by `weight`, and queue the local
//!    rotations, but only finite ones (a two-bone or CCD chain's end
//!    joint's only when it takes the target's rotation: the solve carries
//!    it with its parent).
//!
//! Steps 2 and 4 are the pose ledger's, shared with foot planting and
//! retargeting.
//!
//! The chains are handed out in batches of 64 to one task per compute
//! thread, each task taking the next batch as it finishes one; they read
//! the hierarchy only. In each batch, steps 1 to 3 run chain by chain, the
//! batch's chains are solved together in SIMD lanes
//! ([`solve_two_bone_many`], [`solve_ccd_many`]; the CCD chains the lanes
//! do not cover are solved one by one in the same call), then step 4 runs
//! chain by chain, the batch's rotations queued into a buffer of its own.
//! What a chain needs between the passes (its world poses, its pending
//! solve) is a [`ChainFrame`] in the system's scratch, not in the chain's
//! component. A sequential pass then writes the buffers into the
//! `Transform`s, in chain order. Batches, not one share per thread: each
//! batch's states are still in the cache when its results are applied,
//! and a thread slowed down takes fewer batches.

use bevy::ecs::change_detection::{DetectChanges, Ref};
use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::ecs::lifecycle::RemovedComponents;
use bevy::ecs::query::{Changed, Has};
use bevy::ecs::system::{Local, Query, ResMut, SystemParam};
use bevy::math::{Affine3A, Mat3A, Quat, Vec3, Vec3A};
use bevy::platform::time::Instant;
use core::any::TypeId;
use core::cell::Cell;

use super::aim_ik::AimIk;
use super::ccd_ik::CcdIk;
use super::ik_chain_state::{AimMemory, IkChainState};
use super::ik_joint_limit::IkJointLimit;
use super::ik_target::{IkPole, IkTarget};
use super::moved::ChainOverlaps;
use super::two_bone_ik::TwoBoneIk;
use crate::batches::{CacheLine, drain_in_order, frames_for, reuse_vec, solve_in_batches};
use crate::hierarchy::{
    ForwardKinematics, FrameAxes, HierarchyReader, MAX_DEPTH, UniformPose, WorldPose,
    carried_local, carried_local_affine, conformal, mirrors, uniform_scale,
};
use crate::pose_ledger::{
    BoneEntry, BoneWrite, Channels, LocalPose, PoseWriter, blend_rotation, blend_weight,
};
use crate::problem::{IkProblem, ProblemChange, ProblemChanges};
use crate::scaled::{ScaledStart, scaled_ancestor};
use crate::solvers::{
    CcdChain, CcdReport, CcdSettings, CcdSolver, JointConstraint, JointLimit, JointPose,
    TwoBoneChain, TwoBoneSettings, chain_reach, chain_span, end_with_locals, knee_kept_back,
    knee_off_line, shortest_bone, soft_reach_distance, solve_ccd_many, solve_two_bone,
    solve_two_bone_many, straighten_locked_knee,
};
use crate::timings::{IkPhase, IkTimings, record_ik_time};
use bevy::transform::components::Transform;

/// Solves every [`CcdIk`] chain. The chains are handed out in batches to
/// one task per compute thread; in each batch, every chain is set up, all
/// of them are solved in one [`solve_ccd_many`] call (free joints without
/// a step cap in SIMD lanes, the others one by one on the way), and the
/// results applied.
#[allow(clippy::too_many_arguments)] // a system: its queries and resources
pub(crate) fn solve_ccd_chains(
    mut chains: Query<ChainData<CcdIk>>,
    mut limits: JointLimitQueries,
    mut writer: PoseWriter,
    mut scratch: Local<ChainScratch<CcdIk, CcdBatch, CcdSettings>>,
    mut overlaps: ResMut<ChainOverlaps>,
    mut changes: ResMut<ProblemChanges>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let limits = limits.read(LimitsRead::Honoured);
    overlaps.stale |= solve_chains_in_batches(
        &mut chains,
        &mut scratch,
        &mut writer,
        &mut changes,
        |_| true,
        |chains, batch, writes, hierarchy| {
            solve_ccd_batch(chains, batch, writes, limits, hierarchy)
        },
    );
    record_ik_time(timings, IkPhase::Solve, started);
}

/// Hands the chains that `keep` keeps out in batches to one task per
/// compute thread and solves each batch with `solve_batch` (which queues
/// the batch's writes), then writes the queued rotations, in chain order.
/// True when a chain's joints changed (see [`ChainOverlaps`]).
pub(super) fn solve_chains_in_batches<
    C: ChainComponent,
    B: Default + Send + TaskScratch,
    S: Send,
>(
    chains: &mut Query<ChainData<C>>,
    scratch: &mut ChainScratch<C, B, S>,
    writer: &mut PoseWriter,
    changes: &mut ProblemChanges,
    keep: impl Fn(&IkChainState) -> bool,
    solve_batch: impl Fn(&mut [ChainItem<'_, C, S>], &mut B, &mut Vec<BoneWrite>, &HierarchyReader)
    + Sync,
) -> bool {
    let ChainScratch {
        items,
        frames,
        tasks,
        writes,
    } = scratch;
    let mut list: Vec<ChainItem<'_, C, S>> = reuse_vec(core::mem::take(items));
    let frames = frames_for(frames, chains.iter().len());
    list.extend(
        chains
            .iter_mut()
            .filter(|(_, _, state, _)| keep(state))
            .zip(frames)
            .map(|((end, ik, state, kinds), frame)| {
                let state = state.into_inner();
                check_settings(&ik, state);
                ChainItem {
                    end,
                    ik: ik.into_inner(),
                    state,
                    frame,
                    shares_bone: kinds.0 as u8 + kinds.1 as u8 + kinds.2 as u8 > 1,
                }
            }),
    );
    let reader = writer.hierarchy.reader();
    solve_in_batches(&mut list, writes, tasks, |chains, writes, batch| {
        solve_batch(chains, batch, writes, &reader);
    });
    *items = reuse_vec(list);
    writer.write(drain_in_order(writes));
    tasks.iter_mut().fold(false, |rebuilt, task| {
        let set_up = task.0.set_up();
        changes.pending.append(&mut set_up.changes);
        rebuilt | core::mem::take(&mut set_up.rebuilt)
    })
}

/// Checks a chain's settings where its component changed (or another
/// kind of chain last checked them), not every frame: an `AimIk`'s check
/// normalises its axes, about a twentieth of its frame.
#[inline]
fn check_settings<C: ChainComponent>(ik: &Ref<C>, state: &mut IkChainState) {
    let kind = TypeId::of::<C>();
    if ik.is_changed()
        || state
            .settings_check
            .is_none_or(|(checked_by, _)| checked_by != kind)
    {
        state.settings_check = Some((kind, ik.invalid_setting()));
    }
}

/// What every solve task's scratch has: the set-up scratch.
pub(super) trait TaskScratch {
    fn set_up(&mut self) -> &mut SetUpScratch;
}

impl TaskScratch for CcdBatch {
    fn set_up(&mut self) -> &mut SetUpScratch {
        &mut self.set_up
    }
}

impl TaskScratch for TwoBoneBatch {
    fn set_up(&mut self) -> &mut SetUpScratch {
        &mut self.set_up
    }
}

/// What the chain systems query: a chain's end joint, its component (to
/// tell when it changed), its state, and which chain components its end
/// carries (more than one share the state: see
/// [`IkProblem::SeveralChainsOnOneBone`]).
pub(super) type ChainData<C> = (
    Entity,
    Ref<'static, C>,
    &'static mut IkChainState,
    (Has<TwoBoneIk>, Has<CcdIk>, Has<AimIk>),
);

/// A chain as the solve systems hand it around: its end joint, its
/// component, its state and its frame's scratch.
pub(crate) struct ChainItem<'a, C, S> {
    end: Entity,
    pub(super) ik: &'a C,
    pub(super) state: &'a mut IkChainState,
    pub(super) frame: &'a mut ChainFrame<S>,
    /// The end joint carries another kind of chain as well.
    shares_bone: bool,
}

/// What a chain needs between the passes of one frame (`S`: the solver's
/// settings): its world poses, rebuilt from the pre-IK pose and solved in
/// place, and its problem while it waits for the batched solve.
pub(crate) struct ChainFrame<S> {
    poses: Vec<JointPose>,
    pending: Option<PendingSolve<S>>,
    /// The entity whose non-uniform or mirroring scale puts a transform
    /// above or in the chain beyond a rotation and a uniform scale, if
    /// one does: the solvers' rotations then do not land where they say,
    /// so the result is measured, and corrected, with the full transforms
    /// (its [`ScaledStart`] is the task's `scaled[slot]`).
    scaled: Option<(Entity, usize)>,
    /// The follower bone (see `TwoBoneIk::follower`) as found: its local
    /// transform, its parent's world pose, and the end joint's pre-IK pose
    /// it keeps its offset from.
    follower: Option<FollowerFrame>,
    /// The follower is not carried this frame, though the chain is
    /// solved: it hangs below this entity, scaled to zero
    /// ([`IkProblem::FollowerScaledToZero`]).
    follower_flattened: Option<Entity>,
    /// The end joint's pre-IK pose, when `poses` start from last frame's
    /// turns (`CcdIk::warm_start`) and a follower needs it.
    pre_ik_end: Option<JointPose>,
    /// The end joint's frame is mirrored (see
    /// [`ForwardKinematics::mirrored`]): its axes are not its rotation's.
    end_mirrored: bool,
    /// The frame of the target whose rotation the end takes (a
    /// `match_target_rotation` chain's target entity).
    target_frame: FrameShape,
    /// The axes of the root's parent's frame, which `IkPole::Local` is
    /// given in.
    root_parent_axes: FrameAxes,
}

/// A chain's follower bone as found this frame.
#[derive(Clone, Copy)]
pub(super) struct FollowerFrame {
    local: Transform,
    parent: WorldPose,
    /// The follower's parent's frame is mirrored (by a scale above it that
    /// is not uniform, its axes still square): its rotation's axes are not
    /// the frame's, so the follower is carried with the full transforms.
    parent_mirrored: bool,
    end: JointPose,
}

impl SetUpScratch {
    /// Starts a batch: no chain of it is under a non-uniform scale yet.
    pub(super) fn clear_scaled(&mut self) {
        self.scaled_len = 0;
    }
}

/// A task's scratch for setting chains up, batch after batch.
#[derive(Default)]
pub(crate) struct SetUpScratch {
    /// The joints of the chain being set up.
    entities: Vec<Entity>,
    /// The batch's chains under a non-uniform or mirroring scale (rare),
    /// the first `scaled_len` in use.
    scaled: Vec<ScaledStart>,
    scaled_len: usize,
    /// A chain's joints were (re)found since the system last looked.
    rebuilt: bool,
    /// The chains whose problem changed, since the system last looked.
    pub(super) changes: Vec<ProblemChange>,
}

impl<S> Default for ChainFrame<S> {
    fn default() -> Self {
        Self {
            poses: Vec::new(),
            pending: None,
            scaled: None,
            follower: None,
            follower_flattened: None,
            pre_ik_end: None,
            end_mirrored: false,
            target_frame: FrameShape::default(),
            root_parent_axes: FrameAxes::default(),
        }
    }
}

impl<C, S> ChainItem<'_, C, S> {
    /// The chain's end joint (the entity with the component).
    pub(super) fn end(&self) -> Entity {
        self.end
    }
}

impl<S> ChainFrame<S> {
    /// The chain's world poses: as set up (pre-IK), or as solved.
    pub(super) fn poses(&self) -> &[JointPose] {
        &self.poses
    }

    pub(super) fn poses_mut(&mut self) -> &mut [JointPose] {
        &mut self.poses
    }

    /// The entity whose non-uniform or mirroring scale is on or above the
    /// chain, if one is.
    pub(super) fn scaled_entity(&self) -> Option<Entity> {
        self.scaled.map(|(entity, _)| entity)
    }

    /// The end joint's frame is mirrored, by a negative scale on or above
    /// it (uniform ones included, which leave positions right).
    pub(super) fn end_mirrored(&self) -> bool {
        self.end_mirrored
    }
}

/// A chain's problem between the pass that sets it up and the one that
/// applies its solution, for the batched solves.
#[derive(Clone, Copy, Debug)]
struct PendingSolve<S> {
    /// The solve's input besides the pose (which is in the frame's poses).
    target: Vec3,
    settings: S,
    /// The end joint's world rotation to take (the target's), if any.
    end_rotation: Option<Quat>,
    /// Where the chain sits in the frame's batch.
    slot: usize,
}

/// A solve system's buffers, kept across frames so a frame allocates
/// nothing: the frame's chains (empty between frames: the borrows end
/// with the frame, the allocation stays), each chain's frame scratch, each
/// task's batch and each batch's queued writes.
pub(crate) struct ChainScratch<C: 'static, B, S: 'static> {
    items: Vec<ChainItem<'static, C, S>>,
    frames: Vec<ChainFrame<S>>,
    tasks: Vec<CacheLine<B>>,
    writes: Vec<CacheLine<Vec<BoneWrite>>>,
}

impl<C, B, S> Default for ChainScratch<C, B, S> {
    fn default() -> Self {
        Self {
            items: Vec::new(),
            frames: Vec::new(),
            tasks: Vec::new(),
            writes: Vec::new(),
        }
    }
}

/// What a chain system reads of the joints' [`IkJointLimit`]s.
#[derive(SystemParam)]
pub(crate) struct JointLimitQueries<'w, 's> {
    limits: Query<'w, 's, Ref<'static, IkJointLimit>>,
    changed: Query<'w, 's, (), Changed<IkJointLimit>>,
    removed: RemovedComponents<'w, 's, IkJointLimit>,
}

impl<'w, 's> JointLimitQueries<'w, 's> {
    /// The frame's limits, for chains whose solver reads them as `read`.
    pub(super) fn read(&mut self, read: LimitsRead) -> JointLimits<'_, 'w, 's> {
        JointLimits {
            any_changed: self.any_changed(),
            limits: &self.limits,
            read,
        }
    }

    /// Whether a limit was added, edited or taken off since the system
    /// last looked (call it every frame, so a removal is seen once).
    pub(crate) fn any_changed(&mut self) -> bool {
        let removed = self.removed.read().count() > 0;
        removed || !self.changed.is_empty()
    }

    /// Whether `joint` carries a limit that limits (not `Free`).
    pub(crate) fn on(&self, joint: Entity) -> bool {
        limited(&self.limits, joint)
    }
}

/// Whether a chain kind's solver keeps its joints within their
/// [`IkJointLimit`]s.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum LimitsRead {
    /// CCD: every joint turns within its limit (the end joint where it
    /// takes the target's rotation; otherwise it is carried).
    Honoured,
    /// Two-bone: the solve ignores limits; one on the root or middle joint
    /// is reported ([`IkProblem::JointLimitIgnored`]).
    IgnoredBelowEnd,
    /// Aim, and two-bone chains that take the target's rotation: the solve
    /// ignores limits; one on any joint (the end turns too) is reported.
    Ignored,
}

/// The joint limits a chain system reads, and whether any was added,
/// changed or removed since the system last ran: when none was (the
/// usual frame), the chains' constraints are not checked joint by joint.
#[derive(Clone, Copy)]
pub(super) struct JointLimits<'a, 'w, 's> {
    limits: &'a Query<'w, 's, Ref<'static, IkJointLimit>>,
    any_changed: bool,
    read: LimitsRead,
}

/// A task's CCD scratch, for one batch after another.
#[derive(Default)]
pub(crate) struct CcdBatch {
    /// The batch's chains; empty between batches.
    chains: Vec<CcdChain<'static>>,
    reports: Vec<CcdReport>,
    /// For the chains the lanes do not take (limits, a step cap).
    solver: CcdSolver,
    set_up: SetUpScratch,
}

/// [`solve_ccd_chains`] for one batch of the chains.
fn solve_ccd_batch(
    chains: &mut [ChainItem<'_, CcdIk, CcdSettings>],
    batch: &mut CcdBatch,
    writes: &mut Vec<BoneWrite>,
    limits: JointLimits,
    hierarchy: &HierarchyReader,
) {
    batch.set_up.scaled_len = 0;
    for chain in chains.iter_mut() {
        let outcome = set_up_ccd_chain(chain, &mut batch.set_up, limits, hierarchy);
        set_up_done(chain, outcome, &mut batch.set_up, hierarchy);
    }
    let mut solving: Vec<CcdChain<'_>> = reuse_vec(core::mem::take(&mut batch.chains));
    for chain in chains.iter_mut() {
        let ChainFrame { poses, pending, .. } = &mut *chain.frame;
        if let Some(pending) = pending {
            pending.slot = solving.len();
            let joints = chain.state.ledger.len() - 1;
            let constraints = &chain.state.constraints[..joints];
            // The set-up's forward kinematics built the poses.
            solving.push(
                CcdChain::new(poses, constraints, pending.target, pending.settings)
                    .built_by_forward_kinematics(),
            );
        }
    }
    solve_ccd_many(&mut solving, &mut batch.solver);
    batch.reports.clear();
    batch
        .reports
        .extend(solving.iter().map(|chain| chain.report));
    batch.chains = reuse_vec(solving);
    for chain in chains.iter_mut() {
        if let Some(pending) = chain.frame.pending.take() {
            let report = batch.reports[pending.slot];
            let outcome = apply_ccd_solution(
                chain,
                report,
                pending,
                &mut batch.solver,
                &batch.set_up.scaled,
                writes,
            );
            conclude(chain, outcome, &mut batch.set_up.changes, hierarchy);
        }
    }
}

/// After set-up: a chain set up for the batched solve waits for it; one
/// that is done this frame (off, or stopped by a problem) concludes.
fn set_up_done<C: ChainComponent, S>(
    chain: &mut ChainItem<'_, C, S>,
    outcome: Result<Option<PendingSolve<S>>, IkProblem>,
    set_up: &mut SetUpScratch,
    hierarchy: &HierarchyReader,
) {
    match outcome {
        Ok(Some(pending)) => chain.frame.pending = Some(pending),
        Ok(None) => conclude(chain, Ok(None), &mut set_up.changes, hierarchy),
        Err(problem) => conclude(chain, Err(problem), &mut set_up.changes, hierarchy),
    }
}

/// Steps 1 to 3 and the solve's input; `None` when the chain is off (its
/// pre-IK pose stays).
fn set_up_ccd_chain(
    chain: &mut ChainItem<'_, CcdIk, CcdSettings>,
    set_up: &mut SetUpScratch,
    limits: JointLimits,
    hierarchy: &HierarchyReader,
) -> Result<Option<PendingSolve<CcdSettings>>, IkProblem> {
    let Some((target, end_rotation)) = begin_set_up(chain, set_up, hierarchy, limits)? else {
        return Ok(None);
    };
    Ok(Some(PendingSolve {
        target,
        settings: chain.ik.settings(),
        end_rotation,
        slot: 0,
    }))
}

/// Step 4 for a solved CCD chain (its solved poses in its frame).
fn apply_ccd_solution(
    chain: &mut ChainItem<'_, CcdIk, CcdSettings>,
    report: CcdReport,
    pending: PendingSolve<CcdSettings>,
    solver: &mut CcdSolver,
    scaled_starts: &[ScaledStart],
    writes: &mut Vec<BoneWrite>,
) -> Result<Option<IkProblem>, IkProblem> {
    chain.state.set_result(report.error, report.iterations);
    if report.non_finite_input {
        return Err(IkProblem::NonFiniteResult);
    }
    let mut scale_warning = None;
    if let Some((scaled, slot)) = chain.frame.scaled {
        let frame = &mut *chain.frame;
        let joints = chain.state.ledger.len() - 1;
        let constraints = &chain.state.constraints[..joints];
        let settings = pending.settings;
        let error = scaled_starts[slot].correct(
            &mut frame.poses,
            pending.target,
            settings.tolerance,
            |poses, aim| {
                solver.solve(poses, constraints, aim, &settings);
            },
        );
        chain.state.set_result(error, report.iterations);
        let start = &scaled_starts[slot];
        scale_warning = (error > settings.tolerance).then(|| {
            let (target, tolerance) = (pending.target, settings.tolerance);
            // (Held short by a limit, as it would be unscaled: the limit
            // is what to look at, not the scale.)
            let otherwise = if placing_joints_limited(chain.state) {
                IkProblem::TargetNotReached {
                    sweeps: report.iterations,
                    limited: true,
                }
            } else {
                IkProblem::ScaledJoint(scaled)
            };
            scaled_or_out_of_reach(
                chain.state,
                otherwise,
                start,
                &frame.poses,
                target,
                tolerance,
            )
        });
    }
    let end_rotation = pending.end_rotation;
    let poses = &chain.frame.poses;
    let shortest = shortest_bone(poses);
    let tolerance = pending.settings.tolerance;
    let warning = scale_warning.or_else(|| {
        chain.state.limit_problem.clone().or_else(|| {
            // A chain that stopped short says why, as a two-bone chain
            // does: out of its reach, or else a bone of no length (its
            // joint turns nothing of it; one that reached, through its
            // other joints, has nothing to tell).
            let root = chain.state.ledger.entries()[0].entity;
            let state = &*chain.state;
            let (error, sweeps) = (state.error(), report.iterations);
            let short = ccd_stopped_short(
                root,
                poses,
                pending.target,
                (error, tolerance),
                sweeps,
                state,
            )?;
            let zero_bone = poses.windows(2).any(|pair| {
                pair[0].position.distance_squared(pair[1].position) <= shortest * shortest
            });
            let within_reach = matches!(short, IkProblem::TargetNotReached { .. });
            Some(if zero_bone && within_reach {
                IkProblem::ZeroLengthBone
            } else {
                short
            })
        })
    });
    let scaled = chain.frame.scaled.map(|(_, slot)| &scaled_starts[slot]);
    let end_held = write_blended(
        chain.state,
        poses,
        chain.ik.weight,
        EndJoint::Carried,
        end_rotation,
        chain.frame.follower.as_ref(),
        scaled,
        writes,
    )?;
    let reached = warning.is_none();
    let warning = warning.or_else(|| end_held.then_some(IkProblem::EndRotationHeld(chain.end)));
    let solved_error = chain.state.error();
    if chain.ik.weight < 1.0 {
        measure_written(chain.state, poses, chain.ik.weight, scaled, pending.target);
    }
    let state = &mut *chain.state;
    if chain.ik.warm_start && reached && solved_error <= pending.settings.tolerance {
        // Next frame's start: each joint's turn over its pre-IK rotation.
        state.warm.extend(
            state
                .ledger
                .entries()
                .iter()
                .zip(poses)
                .map(|(entry, pose)| {
                    (entry.base_rotation().inverse() * pose.local_rotation()).normalize()
                }),
        );
    }
    Ok(warning)
}

/// Solves every [`TwoBoneIk`] chain. The chains are handed out in batches
/// to one task per compute thread; in each batch, every chain is set up,
/// all of them are solved in one [`solve_two_bone_many`] call (several
/// chains per SIMD instruction), and the results applied.
pub(crate) fn solve_two_bone_chains(
    mut chains: Query<ChainData<TwoBoneIk>>,
    mut limits: JointLimitQueries,
    mut writer: PoseWriter,
    mut scratch: Local<ChainScratch<TwoBoneIk, TwoBoneBatch, TwoBoneSettings>>,
    mut overlaps: ResMut<ChainOverlaps>,
    mut changes: ResMut<ProblemChanges>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let limits = limits.read(LimitsRead::IgnoredBelowEnd);
    overlaps.stale |= solve_chains_in_batches(
        &mut chains,
        &mut scratch,
        &mut writer,
        &mut changes,
        |_| true,
        |chains, batch, writes, hierarchy| {
            solve_two_bone_batch(chains, batch, writes, limits, hierarchy)
        },
    );
    record_ik_time(timings, IkPhase::Solve, started);
}

/// A task's two-bone scratch, for one batch after another.
#[derive(Default)]
pub(crate) struct TwoBoneBatch {
    /// The batch's chains, solved in place.
    chains: Vec<TwoBoneChain>,
    set_up: SetUpScratch,
}

/// [`solve_two_bone_chains`] for one batch of the chains.
fn solve_two_bone_batch(
    chains: &mut [ChainItem<'_, TwoBoneIk, TwoBoneSettings>],
    batch: &mut TwoBoneBatch,
    writes: &mut Vec<BoneWrite>,
    limits: JointLimits,
    hierarchy: &HierarchyReader,
) {
    batch.chains.clear();
    batch.set_up.scaled_len = 0;
    for chain in chains.iter_mut() {
        // A chain that turns its end joint to the target's rotation turns
        // it past its limit too: said as the other joints' are.
        let limits = if chain.ik.match_target_rotation {
            JointLimits {
                read: LimitsRead::Ignored,
                ..limits
            }
        } else {
            limits
        };
        let mut outcome = set_up_two_bone_chain(chain, &mut batch.set_up, limits, hierarchy);
        if let Ok(Some(pending)) = &mut outcome {
            pending.slot = batch.chains.len();
            let poses = &chain.frame.poses;
            let joints = [poses[0], poses[1], poses[2]];
            batch
                .chains
                .push(TwoBoneChain::new(joints, pending.target, pending.settings));
        }
        set_up_done(chain, outcome, &mut batch.set_up, hierarchy);
    }
    solve_two_bone_many(&mut batch.chains);
    for chain in chains.iter_mut() {
        if let Some(pending) = chain.frame.pending.take() {
            let solved = &batch.chains[pending.slot];
            let outcome =
                apply_two_bone_solution(chain, solved, pending, &batch.set_up.scaled, writes);
            conclude(chain, outcome, &mut batch.set_up.changes, hierarchy);
        }
    }
}

/// Steps 1 to 3 and the solve's input; `None` when the chain is off (its
/// pre-IK pose stays).
fn set_up_two_bone_chain(
    chain: &mut ChainItem<'_, TwoBoneIk, TwoBoneSettings>,
    set_up: &mut SetUpScratch,
    limits: JointLimits,
    hierarchy: &HierarchyReader,
) -> Result<Option<PendingSolve<TwoBoneSettings>>, IkProblem> {
    let Some((target, end_rotation)) = begin_set_up(chain, set_up, hierarchy, limits)? else {
        return Ok(None);
    };
    let ik = chain.ik;
    let poses = &chain.frame.poses;
    let root = poses[0];
    let pole = match ik.pole {
        None => None,
        Some(IkPole::Entity(entity))
            if chain.state.ledger.entities().any(|joint| joint == entity) =>
        {
            return Err(IkProblem::InvalidSetting(
                "`pole` is one of the chain's own joints, which points to no side of it: give an entity beside the limb (in front of the knee), or `IkPole::Local`",
            ));
        }
        Some(IkPole::Entity(entity)) => Some(
            hierarchy
                .world_pose(entity)
                .ok_or(IkProblem::PoleMissing(entity))?
                .translation(),
        ),
        Some(IkPole::Position(position)) => Some(position),
        Some(IkPole::Direction(direction)) => Some(root.position + direction),
        Some(IkPole::Local(direction)) => Some(
            root.position
                + chain
                    .frame
                    .root_parent_axes
                    .direction(root.parent_rotation, direction),
        ),
    };
    if pole.is_some_and(|pole| !pole.is_finite()) {
        return Err(IkProblem::NonFiniteTarget);
    }
    // A knee a little behind its line, away from the pole (locked,
    // over-straightened), bends toward the pole as a straight one does:
    // kept bent back, the pole would turn the chain half a turn about the
    // line. (Not under a scale, whose correction solves from the start.)
    if let (Some(pole), None, Ok(three)) = (
        pole,
        chain.frame.scaled,
        <&mut [JointPose; 3]>::try_from(&mut chain.frame.poses[..]),
    ) {
        let toward = pole - root.position;
        let kept_back = knee_kept_back(knee_off_line(three), toward, chain.state.knee_kept_back);
        chain.state.knee_kept_back = kept_back;
        straighten_locked_knee(three, toward, kept_back);
    }
    let poses = &chain.frame.poses;
    let settings = TwoBoneSettings {
        hinge_axis: ik.hinge_axis.map(|axis| poses[1].rotation * axis),
        pole,
        aim: ik.aim,
        aim_frame: root.parent_rotation,
        soft_reach: ik.soft_reach,
    };
    Ok(Some(PendingSolve {
        target,
        settings,
        end_rotation,
        slot: 0,
    }))
}

/// Step 4 for a solved two-bone chain.
fn apply_two_bone_solution(
    chain: &mut ChainItem<'_, TwoBoneIk, TwoBoneSettings>,
    solved: &TwoBoneChain,
    pending: PendingSolve<TwoBoneSettings>,
    scaled_starts: &[ScaledStart],
    writes: &mut Vec<BoneWrite>,
) -> Result<Option<IkProblem>, IkProblem> {
    let report = solved.report;
    chain.state.set_result(report.error, 0);
    if report.non_finite_input {
        // (Its joints and target were found finite: bones so long that
        // their squares overflow.)
        return Err(IkProblem::NonFiniteResult);
    }
    let mut joints = solved.joints;
    let mut scale_warning = None;
    if let Some((scaled, slot)) = chain.frame.scaled {
        let start = &scaled_starts[slot];
        let reach = chain_reach(&start.poses);
        let tolerance = 1e-4 * reach;
        // Soft reach stops short on purpose: the correction for the scale
        // aims the end where the easing puts it (by the bones' lengths as
        // posed) and the solves it makes do not ease again; else it would
        // take the easing for the scale's error and undo it.
        let settings = solved.settings;
        let root = start.poses[0].position;
        let aim_at = if settings.soft_reach > 0.0 {
            let distance = root.distance(pending.target);
            let eased = soft_reach_distance(distance, reach, settings.soft_reach);
            root + (pending.target - root) * (eased / distance.max(f32::MIN_POSITIVE))
        } else {
            pending.target
        };
        // Under a mirroring parent the pole is handed to the solve through
        // the mirror (see `pole_through_mirror`), and solved anew from the
        // start (the batch's solve bent the knee the mirror's way).
        let mirrored_pole = settings
            .pole
            .and_then(|pole| start.pole_through_mirror(pole));
        let unsoftened = TwoBoneSettings {
            soft_reach: 0.0,
            pole: mirrored_pole.or(settings.pole),
            ..settings
        };
        let solve = |three: &mut [JointPose; 3], aim: Vec3, settings: &TwoBoneSettings| {
            solve_two_bone(three, aim, settings);
        };
        if mirrored_pole.is_some() {
            joints = [start.poses[0], start.poses[1], start.poses[2]];
            solve(&mut joints, aim_at, &unsoftened);
        }
        // Where the knee, measured as written, is still across the line
        // from the pole (a mirror inside the chain), solved again with the
        // pole across it, as foot planting's legs are.
        let mut error = start.correct_two_bone(
            &mut joints,
            aim_at,
            tolerance,
            (unsoftened, settings.pole),
            solve,
        );
        // (`error` is from where the correction aimed; the report is of
        // the target itself.)
        let missed = error;
        if aim_at != pending.target {
            error = start.landed(&joints).distance(pending.target);
        }
        chain.state.set_result(error, 0);
        scale_warning = (missed > tolerance).then(|| {
            let target = pending.target;
            // The hinge given could not make the length, before the scale
            // had any say: the hinge is what to mend.
            let otherwise = match report.hinge_reach {
                Some((nearest, farthest)) if !report.out_of_reach => IkProblem::HingeCannotReach {
                    distance: start.poses[0].position.distance(target),
                    nearest,
                    farthest,
                },
                _ => IkProblem::ScaledJoint(scaled),
            };
            scaled_or_out_of_reach(chain.state, otherwise, start, &joints, target, tolerance)
        });
    }
    let end_rotation = pending.end_rotation;
    let warning = if scale_warning.is_some() {
        scale_warning
    } else if report.zero_length_bone {
        Some(IkProblem::ZeroLengthBone)
    } else if report.target_at_root {
        Some(IkProblem::TargetAtRoot)
    } else if let Some(ignored) = &chain.state.limit_problem {
        Some(ignored.clone())
    } else if let Some((nearest, farthest)) = report.hinge_reach
        && chain.frame.scaled.is_none()
        && !report.out_of_reach
        && report.error > 1e-4 * farthest
    {
        // Within the bones' reach, but not about the hinge given.
        Some(IkProblem::HingeCannotReach {
            distance: joints[0].position.distance(pending.target),
            nearest,
            farthest,
        })
    } else if chain.frame.scaled.is_some() || !report.out_of_reach {
        // The solve found the target within reach, so `out_of_reach`'s
        // test (beyond the reach by 1e-4 of it) cannot hold: not measured.
        // (A scaled chain that ended off its target said why above; one
        // that got there reached farther than its posed bones do.)
        None
    } else {
        out_of_reach(
            chain.state.ledger.entries()[0].entity,
            &joints,
            pending.target,
            0.0,
        )
    };
    let scaled = chain.frame.scaled.map(|(_, slot)| &scaled_starts[slot]);
    write_blended(
        chain.state,
        &joints,
        chain.ik.weight,
        EndJoint::Carried,
        end_rotation,
        chain.frame.follower.as_ref(),
        scaled,
        writes,
    )?;
    if chain.ik.weight < 1.0 {
        measure_written(
            chain.state,
            &joints,
            chain.ik.weight,
            scaled,
            pending.target,
        );
    }
    Ok(warning)
}

/// Why a chain under a non-uniform or mirroring scale (its measuring start
/// `start`, its corrected solution `solved`) ended farther than
/// `tolerance` from `target`: out of its bones' reach (or inside their
/// fold, against [`ScaledStart::span`]), or else `otherwise` (the scale
/// bent it so that the corrected solve could not get there, or the hinge
/// could not).
fn scaled_or_out_of_reach(
    state: &IkChainState,
    otherwise: IkProblem,
    start: &ScaledStart,
    solved: &[JointPose],
    target: Vec3,
    tolerance: f32,
) -> IkProblem {
    let root = state.ledger.entries()[0].entity;
    let root_position = start.poses.first().map_or(Vec3::ZERO, |pose| pose.position);
    outside_span(root, root_position, start.span(solved), target, tolerance).unwrap_or(otherwise)
}

/// Why a CCD chain (its root joint `root`, posed `poses`, root first) ended
/// `error` from `target`, farther than `tolerance`: out of its bones' span
/// ([`out_of_reach`]), or else, where it missed by more than the span
/// makes it (and by more than 1e-5 of its reach: a tolerance of 0 asks for
/// what f32 allows), its limits or its `sweeps` ran out
/// ([`IkProblem::TargetNotReached`]).
fn ccd_stopped_short(
    root: Entity,
    poses: &[JointPose],
    target: Vec3,
    (error, tolerance): (f32, f32),
    sweeps: u32,
    state: &IkChainState,
) -> Option<IkProblem> {
    if error <= tolerance {
        return None;
    }
    let root_position = poses.first()?.position;
    let (fold, reach) = chain_span(poses);
    if let Some(outside) = outside_span(root, root_position, (fold, reach), target, tolerance) {
        return Some(outside);
    }
    let distance = root_position.distance(target);
    let made = (distance - reach).max(fold - distance).max(0.0);
    (error - made > tolerance.max(1e-5 * reach)).then(|| IkProblem::TargetNotReached {
        sweeps,
        limited: placing_joints_limited(state),
    })
}

/// A joint that places the chain's end (all but the end joint, which only
/// turns) has a limit: a limit may be what holds the end short.
fn placing_joints_limited(state: &IkChainState) -> bool {
    let placing = state.constraints.len().saturating_sub(1);
    state.constraints[..placing]
        .iter()
        .any(|constraint| constraint.limit != JointLimit::Free)
}

/// [`IkProblem::TargetOutOfReach`] when `target` is farther from the root
/// joint (`root`, posed `poses[0]`; the chain's poses root first) than its
/// bones reach, and [`IkProblem::TargetTooNear`] when it is nearer than
/// they fold, by more than `tolerance` and 1e-4 of the reach: the end
/// cannot get there whatever the solver does.
fn out_of_reach(
    root: Entity,
    poses: &[JointPose],
    target: Vec3,
    tolerance: f32,
) -> Option<IkProblem> {
    outside_span(
        root,
        poses.first()?.position,
        chain_span(poses),
        target,
        tolerance,
    )
}

/// [`IkProblem::TargetOutOfReach`] when `target` is farther than `reach`
/// from the root joint `root` (at `root_position`), and
/// [`IkProblem::TargetTooNear`] when nearer than `nearest`, by more than
/// `tolerance` and 1e-4 of the reach.
fn outside_span(
    root: Entity,
    root_position: Vec3,
    (nearest, reach): (f32, f32),
    target: Vec3,
    tolerance: f32,
) -> Option<IkProblem> {
    let distance = root_position.distance(target);
    let margin = tolerance.max(1e-4 * reach);
    if distance - reach > margin {
        Some(IkProblem::TargetOutOfReach {
            root,
            distance,
            reach,
        })
    } else if nearest - distance > margin {
        Some(IkProblem::TargetTooNear {
            root,
            distance,
            nearest,
        })
    } else {
        None
    }
}

/// What the solve systems read of a chain's component, whichever its
/// solver.
pub(super) trait ChainComponent: Component {
    /// The component's name, for messages.
    const NAME: &'static str;
    /// Bones between the end joint and the chain's root joint.
    fn bones(&self) -> usize;
    fn invalid_setting(&self) -> Option<&'static str>;
    /// Enabled, with a weight above 0.
    fn is_on(&self) -> bool;
    fn target(&self) -> IkTarget;
    fn match_target_rotation(&self) -> bool;
    fn follower(&self) -> Option<Entity>;
    /// Starts from last frame's solution (`CcdIk::warm_start`).
    fn warm_start(&self) -> bool {
        false
    }
    /// How far the chain posed `poses` (world, root first) misses
    /// `target`: what `error()` measures (the end joint's distance).
    fn miss(&self, poses: &[JointPose], target: Vec3) -> f32 {
        poses
            .last()
            .map_or(f32::INFINITY, |end| end.position.distance(target))
    }
}

/// [`ChainComponent`] for a component with the chains' common fields.
macro_rules! chain_component {
    ($component:ty, $bones:expr $(, $warm:expr)?) => {
        impl ChainComponent for $component {
            const NAME: &'static str = stringify!($component);
            fn bones(&self) -> usize {
                $bones(self)
            }
            fn invalid_setting(&self) -> Option<&'static str> {
                <$component>::invalid_setting(self)
            }
            fn is_on(&self) -> bool {
                self.enabled && self.weight > 0.0
            }
            fn target(&self) -> IkTarget {
                self.target
            }
            fn match_target_rotation(&self) -> bool {
                self.match_target_rotation
            }
            fn follower(&self) -> Option<Entity> {
                self.follower
            }
            $(fn warm_start(&self) -> bool {
                $warm(self)
            })?
        }
    };
}

chain_component!(TwoBoneIk, |_: &TwoBoneIk| 2);
chain_component!(
    CcdIk,
    |ik: &CcdIk| ik.chain_length.clamp(1, MAX_DEPTH),
    |ik: &CcdIk| { ik.warm_start }
);

/// Steps 1 to 3, the settings checked, and where the target is (and the
/// end joint's world rotation to take, if any); `None` when the chain is
/// off (its pre-IK pose stays).
pub(super) fn begin_set_up<C: ChainComponent, S>(
    chain: &mut ChainItem<'_, C, S>,
    set_up: &mut SetUpScratch,
    hierarchy: &HierarchyReader,
    limits: JointLimits,
) -> Result<Option<(Vec3, Option<Quat>)>, IkProblem> {
    let ik = chain.ik;
    // A chain that is off is posed as the animation left it (and starts
    // afresh when it is on again).
    let warm = ik.warm_start() && ik.is_on();
    let follower = ik.follower().is_some();
    begin_chain(chain, ik.bones(), warm, follower, set_up, hierarchy, limits)?;
    take_follower(chain, set_up, hierarchy)?;
    if let Some((_, Some(what))) = chain.state.settings_check {
        return Err(IkProblem::InvalidSetting(what));
    }
    let target = resolve_target(
        ik.target(),
        ik.match_target_rotation(),
        chain.state,
        hierarchy,
    )
    .map(|(position, rotation, frame)| {
        chain.frame.target_frame = frame;
        (position, rotation)
    });
    if !ik.is_on() {
        // Nothing to write: the joints are in their pre-IK pose, and
        // `error()` says where that leaves the end (and a follower hidden
        // by a zero scale is nothing to tell of: a holstered prop).
        chain.frame.follower_flattened = None;
        let miss = target.map_or(f32::INFINITY, |(target, _)| {
            ik.miss(&chain.frame.poses, target)
        });
        chain.state.set_result(miss, 0);
        return Ok(None);
    }
    target.map(Some)
}

/// What a solved chain with no warning of its own says of a scale: its
/// follower hidden under a zero scale, or its end's taken rotation under a
/// mirror.
#[cold]
fn scale_problem(flattened: Option<Entity>, mirrored: Option<Entity>) -> Option<IkProblem> {
    flattened
        .map(IkProblem::FollowerScaledToZero)
        .or(mirrored.map(IkProblem::ScaledJoint))
}

/// Whether a chain's end's frame is skewed by a non-uniform scale above
/// it (its axes not square; a mirror alone leaves them square), from its
/// parent's pose as found (only for a chain found scaled above its end).
fn end_skewed<S>(end: Entity, frame: &ChainFrame<S>, hierarchy: &HierarchyReader) -> bool {
    frame.scaled_entity().is_some_and(|scaled| scaled != end)
        && hierarchy
            .parent(end)
            .and_then(|parent| hierarchy.world_pose(parent))
            .is_some_and(|pose| !conformal(pose.affine.matrix3))
}

/// The entity whose scale sets a chain's end's frame apart from its
/// target's, whose rotation it takes: a non-uniform scale above the end
/// (the chain's, found as it was set up), or the mirror of the one of
/// the two that is mirrored, or a non-uniform scale above the target.
#[cold]
fn scale_apart<S>(
    end: Entity,
    frame: &ChainFrame<S>,
    target: IkTarget,
    hierarchy: &HierarchyReader,
) -> Entity {
    if end_skewed(end, frame, hierarchy)
        && let Some(scaled) = frame.scaled_entity()
    {
        return scaled;
    }
    let IkTarget::Entity(target) = target else {
        return end;
    };
    if frame.end_mirrored != frame.target_frame.mirrored {
        let mirrored = if frame.end_mirrored { end } else { target };
        return mirroring_entity(mirrored, hierarchy);
    }
    hierarchy
        .parent(target)
        .and_then(|parent| {
            hierarchy.nearest_up(parent, |transform| !uniform_scale(transform.scale))
        })
        .unwrap_or(target)
}

/// The entity on or above `end` whose negative scale mirrors it: the first
/// found walking up (`end` itself when none is found).
#[cold]
pub(super) fn mirroring_entity(end: Entity, hierarchy: &HierarchyReader) -> Entity {
    hierarchy
        .nearest_up(end, |transform| mirrors(transform.scale))
        .unwrap_or(end)
}

/// Records the frame's outcome and warns once per problem. A problem that
/// stopped the solve queued nothing: the chain keeps its pre-IK pose.
pub(super) fn conclude<C: ChainComponent, S>(
    chain: &mut ChainItem<'_, C, S>,
    outcome: Result<Option<IkProblem>, IkProblem>,
    changes: &mut Vec<ProblemChange>,
    hierarchy: &HierarchyReader,
) {
    if outcome.is_err() {
        // Nothing written: no distance to speak of (the end is wherever
        // the pre-IK pose left it), no clamp held, and the next aim
        // starts from the animation.
        chain.state.set_result(f32::INFINITY, 0);
        chain.state.aim = AimMemory::default();
    }
    // One report for two chains would tell of one only: the sharing is
    // the problem, whatever else is.
    let problem = if chain.shares_bone {
        Some(IkProblem::SeveralChainsOnOneBone(chain.end))
    } else {
        // (The solve's own warning first: it tells of the chain's end.)
        // (An end that takes its target's rotation under a mirror cannot
        // be turned to it: no rotation turns a mirrored frame onto the
        // target's.)
        let flattened = chain.frame.follower_flattened;
        let frame = &chain.frame;
        let taken = chain.ik.match_target_rotation() && chain.ik.is_on();
        let frames_apart = taken
            && (frame.end_mirrored != frame.target_frame.mirrored
                || frame.target_frame.skewed
                || end_skewed(chain.end, frame, hierarchy));
        match outcome {
            Ok(None) if flattened.is_some() || frames_apart => scale_problem(
                flattened,
                frames_apart.then(|| scale_apart(chain.end, frame, chain.ik.target(), hierarchy)),
            ),
            Ok(warning) => warning,
            Err(problem) => Some(problem),
        }
    };
    chain.state.log.record(
        problem,
        C::NAME,
        chain.end,
        &|entity| hierarchy.label(entity),
        None,
        changes,
    );
}

/// Finds the chain ending at `end` (`bones` bones), its joints into the
/// ledger (afresh when they changed: their pre-IK rotations and limits
/// taken again) and the root's ancestors into `state.topology.above`.
fn find_joints(
    end: Entity,
    bones: usize,
    set_up: &mut SetUpScratch,
    state: &mut IkChainState,
    hierarchy: &HierarchyReader,
    limits: JointLimits,
) -> Result<(), IkProblem> {
    let entities = &mut set_up.entities;
    entities.clear();
    entities.push(end);
    let mut joint = end;
    for _ in 0..bones {
        match hierarchy.parent(joint) {
            Some(parent) => {
                entities.push(parent);
                joint = parent;
            }
            None => {
                return Err(IkProblem::ChainTooLong {
                    wanted: bones + 1,
                    found: entities.len(),
                });
            }
        }
    }
    entities.reverse();

    if !state.ledger.holds(entities) {
        // The chain changed (first frame, or re-parenting): start afresh
        // (the old joints are back in their pre-IK pose). An aim's memory
        // is of its end bone: kept while that is the same (a chain made
        // longer or shorter goes on from where it looked).
        let same_end = state.ledger.entities().last() == Some(end);
        state.ledger.clear();
        if let Some(joint) = hierarchy.first_non_bone(entities) {
            // Checked again next frame: the ledger holds nothing.
            return Err(IkProblem::NotABone(joint));
        }
        state.constraints.clear();
        state.found_rotations.clear();
        state.limit_problem = None;
        set_up.rebuilt = true;
        // The follower is checked against the new joints.
        state.topology.follower_epoch = None;
        if !same_end {
            state.aim = Default::default();
        }
        state.warm.clear();
        for &entity in entities.iter() {
            let transform = hierarchy
                .transforms
                .get(entity)
                .map_err(|_| IkProblem::BadJoint(entity))?;
            let limit = match limits.read {
                LimitsRead::Honoured => limits.limits.get(entity).ok(),
                _ => None,
            };
            let (constraint, problem) =
                joint_constraint(entity, limit.as_deref(), transform.rotation);
            state.ledger.push(entity, Channels::Rotation, transform);
            state.constraints.push(constraint);
            state.found_rotations.push(transform.rotation);
            state.limit_problem = state.limit_problem.take().or(problem);
        }
        if limits.read != LimitsRead::Honoured {
            state.limit_problem = ignored_limit(state, limits);
        }
    } else if state.topology.limits_read != Some(limits.read) {
        // The same joints, found by another kind of chain (the tuning
        // panel's solver switch): every limit read this kind's way.
        update_limits(state, limits, true);
    } else if limits.any_changed {
        update_limits(state, limits, false);
    }
    // The root's parent and up, whose world pose the forward kinematics
    // start from.
    if hierarchy.path_up(hierarchy.parent(joint), &mut state.topology.above) {
        Ok(())
    } else {
        Err(IkProblem::BadAncestor(joint))
    }
}

/// A limit added, edited (a tuning panel) or taken off since (`all`:
/// every limit, for a chain of another kind than the one that found its
/// joints): measured from the same rest; a joint whose limit is gone turns
/// freely.
fn update_limits(state: &mut IkChainState, limits: JointLimits, all: bool) {
    if limits.read != LimitsRead::Honoured {
        if all {
            for constraint in &mut state.constraints {
                constraint.limit = JointLimit::Free;
            }
        }
        state.limit_problem = ignored_limit(state, limits);
        return;
    }
    state.limit_problem = None;
    let joints = state.ledger.entities().zip(&state.found_rotations);
    for (constraint, (entity, &found)) in state.constraints.iter_mut().zip(joints) {
        let Ok(limit) = limits.limits.get(entity) else {
            constraint.limit = JointLimit::Free;
            continue;
        };
        // (From the limit's own rest, or else from the joint's rotation
        // when found: a rest taken off goes back to that.)
        let (edited, problem) = joint_constraint(entity, Some(&*limit), found);
        if all || limit.is_changed() {
            *constraint = edited;
        }
        state.limit_problem = state.limit_problem.take().or(problem);
    }
}

/// For a chain whose solver ignores limits: the first joint it turns
/// that carries an [`IkJointLimit`], reported as ignored.
fn ignored_limit(state: &IkChainState, limits: JointLimits) -> Option<IkProblem> {
    let turned = match limits.read {
        LimitsRead::IgnoredBelowEnd => state.ledger.len().saturating_sub(1),
        _ => state.ledger.len(),
    };
    state
        .ledger
        .entities()
        .take(turned)
        .find(|&joint| limited(limits.limits, joint))
        .map(IkProblem::JointLimitIgnored)
}

/// Whether `joint` carries a limit that limits: a `Free` one (as the
/// tuning panel leaves a cleared one) is no limit to ignore.
fn limited(limits: &Query<Ref<'static, IkJointLimit>>, joint: Entity) -> bool {
    limits
        .get(joint)
        .is_ok_and(|limit| limit.limit != JointLimit::Free)
}

/// Steps 1 to 3: finds the chain's joints (looked up again only when the
/// hierarchy changed: see `ChainTopology`), takes their pre-IK rotations
/// and rebuilds their world poses into the frame;
/// with `warm`, each joint turned by its last warm turn (see
/// `IkChainState::warm`), if the chain has them, and for a chain with a
/// `follower` the end joint's pre-IK pose kept beside.
fn begin_chain<C, S>(
    chain: &mut ChainItem<'_, C, S>,
    bones: usize,
    warm: bool,
    follower: bool,
    set_up: &mut SetUpScratch,
    hierarchy: &HierarchyReader,
    limits: JointLimits,
) -> Result<(), IkProblem> {
    let state = &mut *chain.state;
    let found = hierarchy.unchanged_since(state.topology.epoch)
        && state.ledger.len() == bones + 1
        && state.ledger.entries().last().map(|entry| entry.entity) == Some(chain.end)
        && state.topology.limits_read == Some(limits.read);
    if !found {
        // Looked up joint by joint: the first frame, the hierarchy changed
        // somewhere since (see `ChainTopology`), or another kind found them.
        state.topology.epoch = None;
        state.topology.root_target = None;
        // (Marked unread when they cannot be found: a limit edited
        // meanwhile is read in full once they are found again.)
        find_joints(chain.end, bones, set_up, state, hierarchy, limits)
            .inspect_err(|_| state.topology.limits_read = None)?;
        state.topology.epoch = hierarchy.epoch();
        state.topology.limits_read = Some(limits.read);
    } else if limits.any_changed {
        update_limits(state, limits, false);
    }

    // The chain's joints form a parent path, so the root's kept ancestors
    // and forward kinematics down the chain give every world pose: without
    // matrices while every scale is uniform, else with the full affines (at
    // once when last frame's scales were not uniform, so a scaled chain
    // does not walk its ancestors twice a frame).
    let root = state.ledger.entries()[0].entity;
    if !state.topology.non_uniform {
        let (parent, uniform_above) = hierarchy
            .pose_along::<UniformPose>(&state.topology.above)
            .ok_or(IkProblem::BadAncestor(root))?;
        if uniform_above {
            let warm = warm && state.warm.len() == state.ledger.len();
            if let ChainPoses::Posed { .. } = chain_poses(parent, warm, follower, chain, hierarchy)?
            {
                chain.state.warm.clear();
                chain.frame.scaled = None;
                return Ok(());
            }
        }
    }
    let state = &mut *chain.state;
    let (start, uniform_above) = hierarchy
        .pose_along::<WorldPose>(&state.topology.above)
        .ok_or(IkProblem::BadAncestor(root))?;
    let scaled_above = (!uniform_above).then(|| scaled_ancestor(root, hierarchy));
    // Used once: a solve that does not reach its target leaves none.
    let warm = warm && scaled_above.is_none() && state.warm.len() == state.ledger.len();
    let ChainPoses::Posed { scaled } = chain_poses(start, warm, follower, chain, hierarchy)? else {
        unreachable!("the affine poses hold under any scale");
    };
    let scaled = scaled_above.or(scaled);
    let (state, frame) = (&mut *chain.state, &mut *chain.frame);
    state.topology.non_uniform = scaled.is_some();
    state.warm.clear();
    if warm && scaled.is_some() {
        // A scale found inside the chain: its result is measured from the
        // pre-IK pose, so it starts there.
        return begin_chain(chain, bones, false, follower, set_up, hierarchy, limits);
    }
    frame.scaled = None;
    if let Some(scaled_entity) = scaled {
        // The rare chain under a non-uniform or mirroring scale: what
        // measuring and correcting its result takes.
        let slot = set_up.scaled_len;
        set_up.scaled_len += 1;
        if set_up.scaled.len() < set_up.scaled_len {
            set_up.scaled.push(ScaledStart::default());
        }
        frame.scaled = Some((scaled_entity, slot));
        let scaled = &mut set_up.scaled[slot];
        scaled.parent = start;
        scaled.locals.clear();
        for entry in state.ledger.entries() {
            let transform = hierarchy
                .transforms
                .get(entry.entity)
                .map_err(|_| IkProblem::BadJoint(entry.entity))?;
            scaled.locals.push(*transform);
        }
        scaled.poses.clear();
        scaled.poses.extend_from_slice(&frame.poses);
    }
    Ok(())
}

/// How forward kinematics down a chain went.
enum ChainPoses {
    /// Every joint posed; `scaled`: the first joint whose own scale is not
    /// uniform (the affine form only).
    Posed { scaled: Option<Entity> },
    /// A joint's scale is not uniform, which the form does not hold: set
    /// up again with [`WorldPose`].
    NotUniform,
}

/// Step 3 of [`begin_chain`]: takes each joint's pre-IK transform and
/// rebuilds its world pose under `start` (the root's parent) into the
/// frame, each joint turned by its last warm turn with `warm`, and with a
/// `follower` the end joint's pre-IK pose kept beside when `warm`.
fn chain_poses<P: ForwardKinematics, C, S>(
    start: P,
    warm: bool,
    follower: bool,
    chain: &mut ChainItem<'_, C, S>,
    hierarchy: &HierarchyReader,
) -> Result<ChainPoses, IkProblem> {
    let (state, frame) = (&mut *chain.state, &mut *chain.frame);
    let root = state.ledger.entries()[0].entity;
    let mut parent = start;
    let mut scaled = None;
    // The pre-IK forward kinematics beside the warm one, for a follower.
    let mut pre_ik = (warm && follower).then_some(start);
    frame.pre_ik_end = None;
    frame.root_parent_axes = start.axes();
    frame.poses.clear();
    // The end joint's world pose is not needed: nothing below it is FK'd.
    let last = state.ledger.len().saturating_sub(1);
    for (index, entry) in state.ledger.entries_mut().iter_mut().enumerate() {
        let transform = hierarchy
            .transforms
            .get(entry.entity)
            .map_err(|_| IkProblem::BadJoint(entry.entity))?;
        if scaled.is_none() && !uniform_scale(transform.scale) {
            if P::UNIFORM_ONLY {
                return Ok(ChainPoses::NotUniform);
            }
            scaled = Some(entry.entity);
        }
        let mut local = entry.take(transform);
        // (A pre-IK pose that is not finite makes the warm one not finite
        // either, which is reported below.)
        if let Some(pre_ik_parent) = &mut pre_ik
            && let Some((world, pose)) = pre_ik_parent.joint(&local)
        {
            *pre_ik_parent = world;
            frame.pre_ik_end = Some(pose);
        }
        if warm {
            local.rotation = (local.rotation * state.warm[index]).normalize();
        }
        let pose = if index == last {
            frame.end_mirrored = parent.mirrored() != mirrors(local.scale);
            parent.end_joint(&local)
        } else {
            parent.joint(&local).map(|(world, pose)| {
                parent = world;
                pose
            })
        };
        let pose = pose.ok_or_else(|| {
            // The root's own transform is fine: the NaN is above it.
            if index == 0 && transform.is_finite() {
                IkProblem::BadAncestor(root)
            } else {
                IkProblem::BadJoint(entry.entity)
            }
        })?;
        frame.poses.push(pose);
    }
    Ok(ChainPoses::Posed { scaled })
}

/// A joint's constraint from its `IkJointLimit` (none: free), measured
/// from the limit's `rest` or else `rotation`; a limit with a NaN or
/// infinite field leaves the joint free, and says which field.
fn joint_constraint(
    joint: Entity,
    limit: Option<&IkJointLimit>,
    rotation: Quat,
) -> (JointConstraint, Option<IkProblem>) {
    let limit = limit.copied().unwrap_or_default();
    let field = limit
        .limit
        .non_finite_field()
        .or_else(|| limit.limit.axis_without_direction())
        .or_else(|| {
            // (A rest of no length is no rotation, nor one whose squared
            // length overflows, which normalises to none; any other is
            // taken as the rotation it is a multiple of.)
            limit
                .rest
                .is_some_and(|rest| {
                    let length_squared = rest.length_squared();
                    !(rest.is_finite() && length_squared.is_finite() && length_squared > 1e-12)
                })
                .then_some("rest")
        });
    match field {
        None => (
            JointConstraint::new(
                limit.rest.map_or(rotation, |rest| {
                    if rest.is_normalized() {
                        rest
                    } else {
                        rest.normalize()
                    }
                }),
                limit.limit,
            ),
            None,
        ),
        Some(field) => (
            JointConstraint::new(rotation, JointLimit::Free),
            Some(IkProblem::InvalidJointLimit { joint, field }),
        ),
    }
}

/// Where the target is this frame, and its world rotation when it is an
/// entity and the chain `takes_rotation`. An entity target that is one of
/// the chain's joints or its follower, or hangs below one, is refused (the
/// chain would chase itself): the walk up that gives its pose looks for
/// them on the way.
fn resolve_target(
    target: IkTarget,
    takes_rotation: bool,
    state: &mut IkChainState,
    hierarchy: &HierarchyReader,
) -> Result<(Vec3, Option<Quat>, FrameShape), IkProblem> {
    let mut frame = FrameShape::default();
    let (position, rotation) = match target {
        IkTarget::Entity(entity)
            if state.topology.root_target == Some(entity)
                && hierarchy.unchanged_since(state.topology.epoch)
                && !state.follower.entities().any(|follower| follower == entity) =>
        {
            // Found a root entity, outside the chain, with the joints; no
            // parent inserted or removed anywhere since.
            let transform = hierarchy
                .transforms
                .get(entity)
                .map_err(|_| IkProblem::TargetMissing(entity))?;
            frame.mirrored = mirrors(transform.scale);
            (transform.translation, Some(transform.rotation))
        }
        IkTarget::Entity(entity) => {
            state.topology.root_target = None;
            // (The follower moves with the chain as its joints do.)
            let (joints, follower) = (&state.ledger, &state.follower);
            let is_joint = |ancestor: Entity| {
                joints.entities().any(|joint| joint == ancestor)
                    || follower.entities().any(|bone| bone == ancestor)
            };
            let root = hierarchy.parent(entity).is_none();
            let (position, rotation, in_chain) = if root {
                // A root entity (the usual target): its transform is its
                // world pose, as the walk below would find it, without it.
                let transform = hierarchy
                    .transforms
                    .get(entity)
                    .map_err(|_| IkProblem::TargetMissing(entity))?;
                frame.mirrored = mirrors(transform.scale);
                (transform.translation, transform.rotation, is_joint(entity))
            } else {
                let in_chain = Cell::new(false);
                let pose = hierarchy
                    .world_pose_with(entity, |ancestor, transform| {
                        if is_joint(ancestor) {
                            in_chain.set(true);
                        }
                        *transform
                    })
                    .ok_or(IkProblem::TargetMissing(entity))?;
                if takes_rotation {
                    // (Its parent's axes, looked at only where its own are
                    // not its rotation's: the world's over its own.)
                    let parent = || {
                        let transform = hierarchy.transforms.get(entity).ok()?;
                        let local = Mat3A::from_quat(transform.rotation)
                            * Mat3A::from_diagonal(transform.scale);
                        (local.determinant() != 0.0).then(|| pose.affine.matrix3 * local.inverse())
                    };
                    frame = FrameShape::of(pose.affine.matrix3, pose.rotation, parent);
                }
                (pose.translation(), pose.rotation, in_chain.get())
            };
            if in_chain {
                return Err(IkProblem::TargetInChain(entity));
            }
            if root {
                state.topology.root_target = Some(entity);
            }
            (position, Some(rotation))
        }
        IkTarget::Position(position) => (position, None),
    };
    // The rotation only where the chain takes it (a target whose rotation
    // is NaN is still a place to reach), and only one that normalises (not
    // zero, its squared length not overflowing).
    let rotation = rotation.filter(|_| takes_rotation);
    let normalises = |rotation: Quat| {
        let length_squared = rotation.length_squared();
        length_squared.is_finite() && length_squared > 1e-12
    };
    if position.is_finite() && rotation.is_none_or(normalises) {
        Ok((position, rotation, frame))
    } else {
        Err(IkProblem::NonFiniteTarget)
    }
}

/// How a frame as shown (a target's whose rotation the end takes, an end's
/// parent's) stands to its rotation: mirrored (its axes are its
/// rotation's, one turned the other way) or skewed (by a non-uniform
/// scale above it: its axes are not square).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct FrameShape {
    mirrored: bool,
    skewed: bool,
}

impl FrameShape {
    /// The frame of an entity whose world axes are `linear`, its rotation
    /// (the product of its and its ancestors') `rotation`, hanging in a
    /// frame of world axes `parent()` (`None`: not known): mirrored by a
    /// negative scale, its own or above; skewed where the axes as shown are
    /// not its rotation's and `parent()` is not a rotation times a uniform
    /// scale (a stretch along its own axes leaves them so; its own scale
    /// only lengthens them).
    fn of(linear: Mat3A, rotation: Quat, parent: impl FnOnce() -> Option<Mat3A>) -> Self {
        let rotated = Mat3A::from_quat(rotation);
        let along =
            |shown: Vec3A, axis: Vec3A| shown.normalize_or_zero().dot(axis).abs() >= 1.0 - 1e-6;
        let axes_rotated = along(linear.x_axis, rotated.x_axis)
            && along(linear.y_axis, rotated.y_axis)
            && along(linear.z_axis, rotated.z_axis);
        Self {
            mirrored: linear.determinant() < 0.0,
            skewed: !axes_rotated && parent().is_some_and(|parent| !conformal(parent)),
        }
    }
}

/// How a chain's solve moves its end joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum EndJoint {
    /// Carried by its parent (two-bone, CCD: the solve turns the joints
    /// above it): its local rotation is the one it was found with, and it
    /// is written only to take the target's rotation. Writing it anyway
    /// would write that rotation back with the rounding of the world
    /// rotations it was measured through.
    Carried,
    /// Turned by the solve (an aimed bone): written.
    Turned,
}

/// Step 4: blends each joint's solved local rotation (from `poses`, the
/// solved world poses) with its pre-IK one and queues it, when every one
/// of them is finite (a [carried](EndJoint::Carried) end joint only when
/// it takes `end_rotation`). The follower is carried by the end joint as
/// written: where `scaled` (a chain under a non-uniform scale) measures
/// it with the full transforms. Returns whether the end joint's limit held
/// it from `end_rotation` (turned as near as the limit allows).
#[allow(clippy::too_many_arguments)] // the chain's result, and where it goes
pub(super) fn write_blended(
    state: &mut IkChainState,
    poses: &[JointPose],
    weight: f32,
    end: EndJoint,
    end_rotation: Option<Quat>,
    follower: Option<&FollowerFrame>,
    scaled: Option<&ScaledStart>,
    writes: &mut Vec<BoneWrite>,
) -> Result<bool, IkProblem> {
    let weight = blend_weight(weight);
    let last = state.ledger.len() - 1;
    let skip_end = end == EndJoint::Carried && end_rotation.is_none();
    // The end joint's local rotation that takes the target's, within its
    // limit where the chain honours one (CCD); whether the limit moved it
    // (by a rounding, where within it), and how far it held it (radians).
    let end_local = end_rotation.map(|rotation| {
        let local = (poses[last].parent_rotation.inverse() * rotation).normalize();
        let limit = state.constraints.get(last);
        match limit.filter(|constraint| constraint.limit != JointLimit::Free) {
            Some(constraint) => {
                let within = constraint.clamp_local(local);
                (within, within != local, constraint.violation(local))
            }
            None => (local, false, 0.0),
        }
    });
    // Each joint's local rotation as written (`None`: not written).
    let written = |index: usize, entry: &BoneEntry| -> Option<Quat> {
        if skip_end && index == last {
            return None;
        }
        let base = entry.base_rotation();
        Some(if weight == 0.0 {
            base
        } else {
            let pose = &poses[index];
            let solved = match end_local {
                Some((local, _, _)) if index == last => local,
                _ => pose.local_rotation(),
            };
            blend_rotation(base, solved, weight)
        })
    };
    // The follower, where the end joint takes it (checked before anything
    // is queued: all of the chain is written, or none of it).
    let followed = follower.map(|found| {
        // Under a non-uniform or mirroring scale the end's frame is not
        // its rotation's: the follower is carried by the end's whole
        // transform, as found and as landed.
        if let Some(start) = scaled {
            let locals = state.ledger.entries().iter().enumerate();
            let locals = locals.map(|(index, entry)| {
                written(index, entry).unwrap_or_else(|| entry.base_rotation())
            });
            let landed = start.landed_pose_with(locals);
            let before =
                start.landed_pose_with(state.ledger.entries().iter().map(BoneEntry::base_rotation));
            return carried_local_affine(&found.local, &found.parent, before.affine, landed.affine);
        }
        let (position, rotation) = if weight == 1.0 {
            // At full weight the solve's end is the written one.
            let end = poses[last];
            let rotation = match (end_rotation, end_local) {
                (_, Some((local, true, _))) => end.parent_rotation * local,
                (Some(rotation), _) => rotation,
                (None, _) => end.rotation,
            };
            (end.position, rotation)
        } else {
            let locals = state.ledger.entries().iter().enumerate();
            let locals = locals.map(|(index, entry)| {
                written(index, entry).unwrap_or_else(|| entry.base_rotation())
            });
            end_with_locals(poses, locals)
        };
        if found.parent_mirrored {
            // The follower's own frame is not its rotation's: carried by
            // the end's move as a transform. (The chain's uniform scale
            // cancels out of the move.)
            let from = Affine3A::from_rotation_translation(found.end.rotation, found.end.position);
            let to = Affine3A::from_rotation_translation(rotation, position);
            return carried_local_affine(&found.local, &found.parent, from, to);
        }
        follow_end(found, position, rotation, 1.0)
    });
    if followed.is_some_and(|pose| !(pose.rotation.is_finite() && pose.translation.is_finite())) {
        return Err(IkProblem::NonFiniteResult);
    }
    state.ledger.queue_where(writes, |index, entry| {
        written(index, entry).map(LocalPose::rotation)
    })?;
    if let Some(pose) = followed {
        state.follower.queue_with(writes, |_, _| pose)?;
    }
    // (Held by more than a rounding: 1e-4 rad.)
    let held = end_local.is_some_and(|(_, _, held_by)| held_by > 1e-4);
    state.end_held = held;
    Ok(held)
}

/// For a chain below full weight, sets its `error()` to where its end
/// lands as written (each joint's pre-IK local rotation blended toward the
/// solved one, as [`write_blended`] queues them), not where the solve put
/// it: `scaled` measures that with the full transforms under a non-uniform
/// scale. (At full weight the solve's, or the scale correction's, measure
/// already is the written one.)
#[cold]
fn measure_written(
    state: &mut IkChainState,
    poses: &[JointPose],
    weight: f32,
    scaled: Option<&ScaledStart>,
    target: Vec3,
) {
    let weight = blend_weight(weight);
    let written = state
        .ledger
        .entries()
        .iter()
        .zip(poses)
        .map(|(entry, pose)| blend_rotation(entry.base_rotation(), pose.local_rotation(), weight));
    let end = match scaled {
        Some(start) => start.landed_with(written),
        None => end_with_locals(poses, written).0,
    };
    let iterations = state.iterations();
    state.set_result(end.distance(target), iterations);
}

/// The follower's local pose once the end joint moved from its pre-IK pose
/// (`found.end`) to `position` and `rotation` (world), carried rigidly,
/// blended with its pre-IK pose by `weight`.
fn follow_end(found: &FollowerFrame, position: Vec3, rotation: Quat, weight: f32) -> LocalPose {
    let from = (found.end.position, found.end.rotation);
    carried_local(
        &found.local,
        &found.parent,
        from,
        (position, rotation),
        weight,
    )
}

/// Finds the chain's follower bone (checked when it, the chain's joints
/// or the hierarchy change) and
/// takes its pre-IK pose and its parent's, with the end joint's, into the
/// frame. A follower that is one of the joints, above or below them, is
/// refused.
fn take_follower<C: ChainComponent, S>(
    chain: &mut ChainItem<'_, C, S>,
    set_up: &mut SetUpScratch,
    hierarchy: &HierarchyReader,
) -> Result<(), IkProblem> {
    chain.frame.follower = None;
    chain.frame.follower_flattened = None;
    let state = &mut *chain.state;
    let Some(follower) = chain.ik.follower() else {
        // (The bones the chain writes changed: see `ChainOverlaps`.)
        set_up.rebuilt |= state.follower.len() > 0;
        state.follower.clear();
        return Ok(());
    };
    let transform = hierarchy
        .transforms
        .get(follower)
        .map_err(|_| IkProblem::BadJoint(follower))?;
    let new_follower =
        state.follower.len() != 1 || state.follower.entities().next() != Some(follower);
    // Checked again when the hierarchy changed: re-parented into the chain.
    if new_follower || !hierarchy.unchanged_since(state.topology.follower_epoch) {
        let root = state.ledger.entities().next();
        let in_chain = hierarchy.is_self_or_ancestor(follower, chain.end)
            || root.is_some_and(|root| hierarchy.is_self_or_ancestor(root, follower));
        if in_chain {
            state.follower.clear();
            return Err(IkProblem::FollowerInChain(follower));
        }
        state.topology.follower_epoch = hierarchy.epoch();
    }
    if new_follower {
        set_up.rebuilt = true;
        state.follower.clear();
        state.follower.push(follower, Channels::Both, transform);
    }
    let local = state.follower.entries_mut()[0].take(transform);
    let (parent, parent_uniform) = hierarchy
        .parent_world_pose_and_scale(follower)
        .ok_or(IkProblem::BadJoint(follower))?;
    // (Under a squash no transform of the follower's keeps its offset as
    // the end turns: a skewed frame; it is turned as in its rotation's.)
    let parent_mirrored = !parent_uniform
        && parent.affine.matrix3.determinant() < 0.0
        && conformal(parent.affine.matrix3);
    if parent.flattened() {
        // A prop hidden by a zero scale: nowhere to carry it to. The chain
        // is solved without it.
        chain.frame.follower_flattened = Some(hierarchy.flattening_above(follower));
        return Ok(());
    }
    // The poses are pre-IK unless they start warm, which keeps it beside.
    let end = match chain.frame.pre_ik_end {
        Some(end) => end,
        None => *chain
            .frame
            .poses
            .last()
            .ok_or(IkProblem::BadJoint(chain.end))?,
    };
    chain.frame.follower = Some(FollowerFrame {
        local,
        parent,
        parent_mirrored,
        end,
    });
    Ok(())
}
