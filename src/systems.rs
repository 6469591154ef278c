//! The systems that solve IK chains, and the steps they share.
//!
//! Every frame, for each chain:
//! 1. resolve its joints (the end and its ancestors);
//! 2. take each joint's pre-IK rotation: the `Transform` as the animation
//!    left it, or, when nothing rewrote it since IK did, the pose before
//!    that write (so IK never builds up on bones without curves);
//! 3. rebuild world poses from that pose (`GlobalTransform` is stale here);
//! 4. solve, blend with the pre-IK pose by `weight`, and queue the local
//!    rotations, but only finite ones.
//!
//! The chains are handed out in batches of 64 to one task per compute
//! thread, each task taking the next batch as it finishes one; they read
//! the hierarchy only. In each batch, steps 1 to 3 run chain by chain, the
//! batch's chains are solved together in SIMD lanes
//! ([`solve_two_bone_many`], [`solve_ccd_many`]; the CCD chains the lanes
//! do not cover are solved one by one in the same call), then step 4 runs
//! chain by chain and the batch's rotations are queued into a buffer of
//! its own. A sequential pass then writes the buffers into the
//! `Transform`s, in chain order. Batches, not one share per thread: each
//! batch's states are still in the cache when its results are applied,
//! and a thread slowed down takes fewer batches.

use bevy::ecs::change_detection::{DetectChanges, Ref};
use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::ecs::lifecycle::Remove;
use bevy::ecs::observer::On;
use bevy::ecs::query::Changed;
use bevy::ecs::system::{Local, Query, ResMut};
use bevy::log::warn;
use bevy::math::{Quat, Vec3};
use bevy::platform::time::Instant;

use crate::batches::{CacheLine, drain_in_order, reuse_vec, solve_in_batches};
use crate::components::{
    CcdIk, IkChainState, IkJointLimit, IkPole, IkProblem, IkTarget, JointRecord, PendingSolve,
    TwoBoneIk,
};
use crate::hierarchy::{HierarchyReader, IkHierarchy};
use crate::solvers::{
    CcdChain, CcdReport, CcdSettings, CcdSolver, JointConstraint, JointPose, TwoBoneChain,
    TwoBoneSettings, solve_ccd_many, solve_two_bone_many,
};
use crate::timings::{IkPhase, IkTimings, record_ik_time};

/// Solves every [`CcdIk`] chain. The chains are handed out in batches to
/// one task per compute thread; in each batch, every chain is set up, all
/// of them are solved in one [`solve_ccd_many`] call (free joints without
/// a step cap in SIMD lanes, the others one by one on the way), and the
/// results applied.
pub fn solve_ccd_chains(
    mut chains: Query<(Entity, &CcdIk, &mut IkChainState)>,
    limits: Query<Ref<'static, IkJointLimit>>,
    changed_limits: Query<(), Changed<IkJointLimit>>,
    mut hierarchy: IkHierarchy,
    mut scratch: Local<ChainScratch<CcdIk, CcdBatch>>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let limits = JointLimits {
        limits: &limits,
        any_changed: !changed_limits.is_empty(),
    };
    solve_chains_in_batches(
        &mut chains,
        &mut scratch,
        &mut hierarchy,
        |chains, scratch, hierarchy| solve_ccd_batch(chains, scratch, limits, hierarchy),
    );
    record_ik_time(timings, IkPhase::Solve, started);
}

/// Hands the chains out in batches to one task per compute thread and
/// solves each batch with `solve_batch` (which queues rotations), then
/// writes the queued rotations, in chain order.
fn solve_chains_in_batches<C: Component, B: Default + Send>(
    chains: &mut Query<(Entity, &C, &mut IkChainState)>,
    scratch: &mut ChainScratch<C, B>,
    hierarchy: &mut IkHierarchy,
    solve_batch: impl Fn(&mut [ChainItem<'_, C>], &mut B, &HierarchyReader) + Sync,
) {
    let mut items: Vec<ChainItem<'_, C>> = reuse_vec(core::mem::take(&mut scratch.items));
    items.extend(
        chains
            .iter_mut()
            .map(|(end, ik, state)| (end, ik, state.into_inner())),
    );
    let reader = hierarchy.reader();
    solve_in_batches(
        &mut items,
        &mut scratch.writes,
        &mut scratch.tasks,
        |chains, writes, batch| {
            solve_batch(chains, batch, &reader);
            // Into one buffer per batch while the states are in the cache;
            // the write pass then reads the buffers, not every state again.
            for (_, _, state) in chains {
                writes.append(&mut state.writes);
            }
        },
    );
    write_rotations(drain_in_order(&mut scratch.writes), hierarchy);
    scratch.items = reuse_vec(items);
}

/// A chain as the solve systems hand it around: its end joint, its
/// component and its state.
type ChainItem<'a, C> = (Entity, &'a C, &'a mut IkChainState);

/// A solve system's buffers, kept across frames so a frame allocates
/// nothing: the frame's chains (empty between frames: the borrows end
/// with the frame, the allocation stays), each task's batch and each
/// batch's queued rotations.
pub struct ChainScratch<C: 'static, B> {
    items: Vec<ChainItem<'static, C>>,
    tasks: Vec<CacheLine<B>>,
    writes: Vec<CacheLine<Vec<(Entity, Quat)>>>,
}

impl<C, B> Default for ChainScratch<C, B> {
    fn default() -> Self {
        Self {
            items: Vec::new(),
            tasks: Vec::new(),
            writes: Vec::new(),
        }
    }
}

/// The joint limits the CCD chains read, and whether any was added or
/// changed since the system last ran: when none was (the usual frame), the
/// chains' constraints are not checked joint by joint.
#[derive(Clone, Copy)]
struct JointLimits<'a, 'w, 's> {
    limits: &'a Query<'w, 's, Ref<'static, IkJointLimit>>,
    any_changed: bool,
}

/// A task's CCD scratch, for one batch after another.
#[derive(Default)]
pub struct CcdBatch {
    /// The batch's chains; empty between batches.
    chains: Vec<CcdChain<'static>>,
    reports: Vec<CcdReport>,
    /// For the chains the lanes do not take (limits, a step cap).
    solver: CcdSolver,
}

/// [`solve_ccd_chains`] for one batch of the chains.
fn solve_ccd_batch(
    chains: &mut [ChainItem<'_, CcdIk>],
    batch: &mut CcdBatch,
    limits: JointLimits,
    hierarchy: &HierarchyReader,
) {
    for (end, ik, state) in chains.iter_mut() {
        match set_up_ccd_chain(*end, ik, state, limits, hierarchy) {
            Ok(SetUp::Batched(pending)) => state.ccd_batched = Some(pending),
            Ok(SetUp::Done(warning)) => conclude(*end, "CcdIk", Ok(warning), state, hierarchy),
            Err(problem) => conclude(*end, "CcdIk", Err(problem), state, hierarchy),
        }
    }
    let mut solving: Vec<CcdChain<'_>> = reuse_vec(core::mem::take(&mut batch.chains));
    for (_, _, state) in chains.iter_mut() {
        let IkChainState {
            ccd_batched,
            poses,
            constraints,
            records,
            ..
        } = &mut **state;
        if let Some(pending) = ccd_batched {
            pending.slot = solving.len();
            let joints = records.len() - 1;
            let constraints = &constraints[..joints];
            solving.push(CcdChain::new(
                poses,
                constraints,
                pending.target,
                pending.settings,
            ));
        }
    }
    solve_ccd_many(&mut solving, &mut batch.solver);
    batch.reports.clear();
    batch
        .reports
        .extend(solving.iter().map(|chain| chain.report));
    batch.chains = reuse_vec(solving);
    for (end, ik, state) in chains.iter_mut() {
        if let Some(pending) = state.ccd_batched.take() {
            let report = batch.reports[pending.slot];
            let outcome = apply_ccd_solution(ik, state, report, pending.end_rotation);
            conclude(*end, "CcdIk", outcome, state, hierarchy);
        }
    }
}

/// What setting a chain up came to.
enum SetUp<S> {
    /// A problem for the batched solve.
    Batched(PendingSolve<S>),
    /// The chain is done this frame (off, or solved one by one; its
    /// rotations are queued), with a warning if any.
    Done(Option<IkProblem>),
}

/// Steps 1 to 3 and the solve's input (done already when the chain is
/// off: its pre-IK pose is queued).
fn set_up_ccd_chain(
    end: Entity,
    ik: &CcdIk,
    state: &mut IkChainState,
    limits: JointLimits,
    hierarchy: &HierarchyReader,
) -> Result<SetUp<CcdSettings>, IkProblem> {
    begin_chain(end, ik.chain_length.max(1), state, hierarchy, Some(limits))?;
    if let Some(what) = ik.invalid_setting() {
        return Err(IkProblem::InvalidSetting(what));
    }
    if !ik.enabled || ik.weight <= 0.0 {
        return write_blended(state, 0.0, None).map(|()| SetUp::Done(None));
    }
    let (target, target_rotation) = resolve_target(ik.target, hierarchy)?;
    Ok(SetUp::Batched(PendingSolve {
        target,
        settings: ik.settings(),
        end_rotation: target_rotation.filter(|_| ik.match_target_rotation),
        slot: 0,
    }))
}

/// Step 4 for a solved CCD chain (its solved poses in `state.poses`).
fn apply_ccd_solution(
    ik: &CcdIk,
    state: &mut IkChainState,
    report: CcdReport,
    end_rotation: Option<Quat>,
) -> Result<Option<IkProblem>, IkProblem> {
    state.error = report.error;
    state.iterations = report.iterations;
    let warning = state
        .poses
        .windows(2)
        .any(|pair| pair[0].position.distance_squared(pair[1].position) == 0.0)
        .then_some(IkProblem::ZeroLengthBone);
    write_blended(state, ik.weight, end_rotation)?;
    Ok(warning)
}

/// Solves every [`TwoBoneIk`] chain. The chains are handed out in batches
/// to one task per compute thread; in each batch, every chain is set up,
/// all of them are solved in one [`solve_two_bone_many`] call (several
/// chains per SIMD instruction), and the results applied.
pub fn solve_two_bone_chains(
    mut chains: Query<(Entity, &TwoBoneIk, &mut IkChainState)>,
    mut hierarchy: IkHierarchy,
    mut scratch: Local<ChainScratch<TwoBoneIk, Vec<TwoBoneChain>>>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    solve_chains_in_batches(
        &mut chains,
        &mut scratch,
        &mut hierarchy,
        solve_two_bone_batch,
    );
    record_ik_time(timings, IkPhase::Solve, started);
}

/// [`solve_two_bone_chains`] for one batch of the chains.
fn solve_two_bone_batch(
    chains: &mut [ChainItem<'_, TwoBoneIk>],
    batch: &mut Vec<TwoBoneChain>,
    hierarchy: &HierarchyReader,
) {
    for (end, ik, state) in chains.iter_mut() {
        match set_up_two_bone_chain(*end, ik, state, hierarchy) {
            Ok(SetUp::Batched(pending)) => state.two_bone = Some(pending),
            Ok(SetUp::Done(warning)) => conclude(*end, "TwoBoneIk", Ok(warning), state, hierarchy),
            Err(problem) => conclude(*end, "TwoBoneIk", Err(problem), state, hierarchy),
        }
    }
    batch.clear();
    for (_, _, state) in chains.iter_mut() {
        if let Some(pending) = &mut state.two_bone {
            pending.slot = batch.len();
            let joints = [state.poses[0], state.poses[1], state.poses[2]];
            batch.push(TwoBoneChain::new(joints, pending.target, pending.settings));
        }
    }
    solve_two_bone_many(batch);
    for (end, ik, state) in chains.iter_mut() {
        if let Some(pending) = state.two_bone.take() {
            let outcome = apply_two_bone_solution(ik, state, &batch[pending.slot], pending);
            conclude(*end, "TwoBoneIk", outcome, state, hierarchy);
        }
    }
}

/// Steps 1 to 3 and the solve's input (done already when the chain is
/// off: its pre-IK pose is queued).
fn set_up_two_bone_chain(
    end: Entity,
    ik: &TwoBoneIk,
    state: &mut IkChainState,
    hierarchy: &HierarchyReader,
) -> Result<SetUp<TwoBoneSettings>, IkProblem> {
    begin_chain(end, 2, state, hierarchy, None)?;
    if let Some(what) = ik.invalid_setting() {
        return Err(IkProblem::InvalidSetting(what));
    }
    if !ik.enabled || ik.weight <= 0.0 {
        return write_blended(state, 0.0, None).map(|()| SetUp::Done(None));
    }
    let (target, target_rotation) = resolve_target(ik.target, hierarchy)?;
    let root = state.poses[0];
    let pole = match ik.pole {
        None => None,
        Some(IkPole::Entity(entity)) => Some(
            hierarchy
                .world_pose(entity)
                .ok_or(IkProblem::PoleMissing(entity))?
                .translation(),
        ),
        Some(IkPole::Position(position)) => Some(position),
        Some(IkPole::Direction(direction)) => Some(root.position + direction),
    };
    if pole.is_some_and(|pole| !pole.is_finite()) {
        return Err(IkProblem::NonFiniteTarget);
    }
    let settings = TwoBoneSettings {
        hinge_axis: ik.hinge_axis.map(|axis| state.poses[1].rotation * axis),
        pole,
        aim: ik.aim,
        aim_frame: root.parent_rotation,
        soft_reach: ik.soft_reach,
    };
    Ok(SetUp::Batched(PendingSolve {
        target,
        settings,
        end_rotation: target_rotation.filter(|_| ik.match_target_rotation),
        slot: 0,
    }))
}

/// Step 4 for a solved two-bone chain.
fn apply_two_bone_solution(
    ik: &TwoBoneIk,
    state: &mut IkChainState,
    solved: &TwoBoneChain,
    pending: PendingSolve<TwoBoneSettings>,
) -> Result<Option<IkProblem>, IkProblem> {
    state.poses.clear();
    state.poses.extend_from_slice(&solved.joints);
    let report = solved.report;
    state.error = report.error;
    state.iterations = 0;
    let warning = if report.zero_length_bone {
        Some(IkProblem::ZeroLengthBone)
    } else if report.target_at_root {
        Some(IkProblem::TargetAtRoot)
    } else {
        None
    };
    write_blended(state, ik.weight, pending.end_rotation)?;
    Ok(warning)
}

/// When a chain's component goes (removed, or its entity despawned), gives
/// its joints back their pre-IK pose, so nothing stays bent by a chain that
/// no longer exists.
pub fn release_removed_chain<C: Component>(
    remove: On<Remove, C>,
    mut states: Query<&mut IkChainState>,
    mut hierarchy: IkHierarchy,
) {
    if let Ok(mut state) = states.get_mut(remove.entity) {
        queue_restore(&mut state, &hierarchy.reader());
        state.records.clear();
        write_rotations(state.writes.drain(..), &mut hierarchy);
    }
}

/// Records the frame's outcome and warns once per kind of problem. On a
/// problem that stopped the solve, the chain goes back to its pre-IK pose.
fn conclude(
    end: Entity,
    component: &str,
    outcome: Result<Option<IkProblem>, IkProblem>,
    state: &mut IkChainState,
    hierarchy: &HierarchyReader,
) {
    let problem = match outcome {
        Ok(warning) => warning,
        Err(problem) => {
            queue_restore(state, hierarchy);
            Some(problem)
        }
    };
    match problem {
        Some(problem) => {
            if state.report(problem) {
                warn!(
                    "bevy_ik_rig: {component} on {}: {}",
                    hierarchy.label(end),
                    problem.advice()
                );
            }
        }
        None => state.problem = None,
    }
}

/// Steps 1 to 3: resolves the chain's joints, takes their pre-IK rotations
/// and rebuilds their world poses into `state.poses`.
fn begin_chain(
    end: Entity,
    bones: usize,
    state: &mut IkChainState,
    hierarchy: &HierarchyReader,
    limits: Option<JointLimits>,
) -> Result<(), IkProblem> {
    state.entities.clear();
    state.entities.push(end);
    let mut joint = end;
    for _ in 0..bones {
        match hierarchy.parent(joint) {
            Some(parent) => {
                state.entities.push(parent);
                joint = parent;
            }
            None => {
                return Err(IkProblem::ChainTooLong {
                    wanted: bones + 1,
                    found: state.entities.len(),
                });
            }
        }
    }
    state.entities.reverse();

    let same_joints = state.records.len() == state.entities.len()
        && state
            .records
            .iter()
            .zip(&state.entities)
            .all(|(record, entity)| record.entity == *entity);
    if !same_joints {
        // The chain changed (first frame, or re-parenting): give the old
        // joints back their pre-IK pose and start afresh.
        queue_restore(state, hierarchy);
        state.records.clear();
        state.constraints.clear();
        for &entity in &state.entities {
            let rotation = hierarchy
                .transforms
                .get(entity)
                .map_err(|_| IkProblem::BadJoint(entity))?
                .rotation;
            let limit = limits
                .and_then(|limits| limits.limits.get(entity).ok())
                .map(|limit| *limit)
                .unwrap_or_default();
            state.records.push(JointRecord {
                entity,
                base: rotation,
                written: rotation,
            });
            state.constraints.push(JointConstraint::new(
                limit.rest.unwrap_or(rotation),
                limit.limit,
            ));
        }
    } else if let Some(limits) = limits.filter(|limits| limits.any_changed) {
        // A limit edited since (a tuning panel): measured from the same rest.
        for (constraint, record) in state.constraints.iter_mut().zip(&state.records) {
            if let Ok(limit) = limits.limits.get(record.entity)
                && limit.is_changed()
            {
                *constraint =
                    JointConstraint::new(limit.rest.unwrap_or(constraint.rest), limit.limit);
            }
        }
    }

    // The chain's joints form a parent path, so one walk up from the root's
    // parent and forward kinematics down the chain give every world pose.
    let mut parent = hierarchy
        .parent_world_pose(state.records[0].entity)
        .ok_or(IkProblem::BadJoint(state.records[0].entity))?;
    state.poses.clear();
    for record in &mut state.records {
        let transform = hierarchy
            .transforms
            .get(record.entity)
            .map_err(|_| IkProblem::BadJoint(record.entity))?;
        let mut local = *transform;
        local.rotation = record.pre_ik(transform.rotation);
        let world = parent.child(&local);
        if !(world.affine.is_finite() && world.rotation.is_finite()) {
            return Err(IkProblem::BadJoint(record.entity));
        }
        state.poses.push(JointPose::new(
            world.translation(),
            world.rotation,
            parent.rotation,
        ));
        parent = world;
    }
    Ok(())
}

/// Where the target is this frame, and its world rotation when it is an
/// entity.
fn resolve_target(
    target: IkTarget,
    hierarchy: &HierarchyReader,
) -> Result<(Vec3, Option<Quat>), IkProblem> {
    let (position, rotation) = match target {
        IkTarget::Entity(entity) => {
            let pose = hierarchy
                .world_pose(entity)
                .ok_or(IkProblem::TargetMissing(entity))?;
            (pose.translation(), Some(pose.rotation))
        }
        IkTarget::Position(position) => (position, None),
    };
    if position.is_finite() && rotation.is_none_or(Quat::is_finite) {
        Ok((position, rotation))
    } else {
        Err(IkProblem::NonFiniteTarget)
    }
}

/// Step 4: blends each joint's solved local rotation with its pre-IK one
/// and queues it, when every one of them is finite.
fn write_blended(
    state: &mut IkChainState,
    weight: f32,
    end_rotation: Option<Quat>,
) -> Result<(), IkProblem> {
    let weight = if weight.is_finite() {
        weight.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let last = state.records.len() - 1;
    let queued = state.writes.len();
    for (index, record) in state.records.iter().enumerate() {
        let rotation = if weight == 0.0 {
            record.base
        } else {
            let pose = &state.poses[index];
            let solved = match end_rotation {
                Some(rotation) if index == last => {
                    (pose.parent_rotation.inverse() * rotation).normalize()
                }
                _ => pose.local_rotation(),
            };
            if weight == 1.0 {
                solved
            } else {
                record.base.slerp(solved, weight).normalize()
            }
        };
        state.writes.push((record.entity, rotation));
    }
    // All or nothing: one non-finite rotation and none of them is queued.
    if !state.writes[queued..]
        .iter()
        .all(|(_, rotation)| rotation.is_finite())
    {
        state.writes.truncate(queued);
        return Err(IkProblem::NonFiniteResult);
    }
    for (record, (_, rotation)) in state.records.iter_mut().zip(&state.writes[queued..]) {
        record.written = *rotation;
    }
    Ok(())
}

/// Queues the pre-IK rotation of every joint IK wrote to (and nothing else
/// wrote since).
fn queue_restore(state: &mut IkChainState, hierarchy: &HierarchyReader) {
    for record in &mut state.records {
        if let Ok(transform) = hierarchy.transforms.get(record.entity)
            && transform.rotation == record.written
        {
            state.writes.push((record.entity, record.base));
            record.written = record.base;
        }
    }
}

/// The write pass: after the chains were solved in parallel (reading the
/// hierarchy only), their queued rotations go into the `Transform`s, in
/// chain order.
fn write_rotations(writes: impl Iterator<Item = (Entity, Quat)>, hierarchy: &mut IkHierarchy) {
    for (entity, rotation) in writes {
        write_rotation(hierarchy, entity, rotation);
    }
}

/// Sets a joint's local rotation, touching change detection only when it
/// changes.
pub(crate) fn write_rotation(hierarchy: &mut IkHierarchy, entity: Entity, rotation: Quat) {
    if let Ok(mut transform) = hierarchy.transforms.get_mut(entity)
        && transform.rotation != rotation
    {
        transform.rotation = rotation;
    }
}
