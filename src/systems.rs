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
//! Steps 1 to 4 run in parallel over chains (`par_iter_mut`, reading the
//! hierarchy only); a sequential pass then writes every chain's queued
//! rotations into the `Transform`s. Two-bone chains split step 4: their
//! problems are gathered and solved together in one batched call (SIMD
//! lanes), between two parallel passes.

use bevy::ecs::change_detection::{DetectChanges, DetectChangesMut, Mut, Ref};
use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::ecs::lifecycle::Remove;
use bevy::ecs::observer::On;
use bevy::ecs::system::{Local, Query, ResMut};
use bevy::log::warn;
use bevy::math::{Quat, Vec3};
use bevy::platform::time::Instant;

use crate::components::{
    CcdIk, IkChainState, IkJointLimit, IkPole, IkProblem, IkTarget, JointRecord, PendingTwoBone,
    TwoBoneIk,
};
use crate::hierarchy::{HierarchyReader, IkHierarchy};
use crate::solvers::{
    JointConstraint, JointPose, TwoBoneChain, TwoBoneSettings, solve_two_bone_many,
};
use crate::timings::{IkPhase, IkTimings, record_ik_time};

/// Solves every [`CcdIk`] chain.
pub fn solve_ccd_chains(
    mut chains: Query<(Entity, &CcdIk, &mut IkChainState)>,
    limits: Query<Ref<IkJointLimit>>,
    mut hierarchy: IkHierarchy,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let reader = hierarchy.reader();
    chains.par_iter_mut().for_each(|(end, ik, mut state)| {
        let state = &mut *state;
        let outcome = solve_ccd_chain(end, ik, state, &limits, &reader);
        conclude(end, "CcdIk", outcome, state, &reader);
    });
    write_solved_rotations(chains.iter_mut().map(|(_, _, state)| state), &mut hierarchy);
    record_ik_time(timings, IkPhase::Solve, started);
}

fn solve_ccd_chain(
    end: Entity,
    ik: &CcdIk,
    state: &mut IkChainState,
    limits: &Query<Ref<IkJointLimit>>,
    hierarchy: &HierarchyReader,
) -> Result<Option<IkProblem>, IkProblem> {
    begin_chain(end, ik.chain_length.max(1), state, hierarchy, Some(limits))?;
    if let Some(what) = ik.invalid_setting() {
        return Err(IkProblem::InvalidSetting(what));
    }
    if !ik.enabled || ik.weight <= 0.0 {
        return write_blended(state, 0.0, None).map(|()| None);
    }
    let (target, target_rotation) = resolve_target(ik.target, hierarchy)?;
    let joint_count = state.records.len() - 1;
    let report = state.ccd.solve(
        &mut state.poses,
        &state.constraints[..joint_count],
        target,
        &ik.settings(),
    );
    state.error = report.error;
    state.iterations = report.iterations;
    let warning = state
        .poses
        .windows(2)
        .any(|pair| pair[0].position.distance_squared(pair[1].position) == 0.0)
        .then_some(IkProblem::ZeroLengthBone);
    let end_rotation = target_rotation.filter(|_| ik.match_target_rotation);
    write_blended(state, ik.weight, end_rotation)?;
    Ok(warning)
}

/// Solves every [`TwoBoneIk`] chain: each chain's problem is set up in
/// parallel, all of them are solved in one [`solve_two_bone_many`] call
/// (several chains per SIMD instruction), and the solutions are applied in
/// parallel again.
pub fn solve_two_bone_chains(
    mut chains: Query<(Entity, &TwoBoneIk, &mut IkChainState)>,
    mut hierarchy: IkHierarchy,
    mut batch: Local<Vec<TwoBoneChain>>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let reader = hierarchy.reader();
    chains.par_iter_mut().for_each(|(end, ik, mut state)| {
        let state = &mut *state;
        match set_up_two_bone_chain(end, ik, state, &reader) {
            Ok(Some(pending)) => state.two_bone = Some(pending),
            outcome => conclude(end, "TwoBoneIk", outcome.map(|_| None), state, &reader),
        }
    });
    batch.clear();
    for (_, _, mut state) in &mut chains {
        let state = state.bypass_change_detection();
        if let Some(pending) = &mut state.two_bone {
            pending.slot = batch.len();
            let joints = [state.poses[0], state.poses[1], state.poses[2]];
            batch.push(TwoBoneChain::new(joints, pending.target, pending.settings));
        }
    }
    if !batch.is_empty() {
        solve_two_bone_many(&mut batch);
        let solved = &*batch;
        chains.par_iter_mut().for_each(|(end, ik, mut state)| {
            let state = &mut *state;
            if let Some(pending) = state.two_bone.take() {
                let outcome = apply_two_bone_solution(ik, state, &solved[pending.slot], pending);
                conclude(end, "TwoBoneIk", outcome, state, &reader);
            }
        });
    }
    write_solved_rotations(chains.iter_mut().map(|(_, _, state)| state), &mut hierarchy);
    record_ik_time(timings, IkPhase::Solve, started);
}

/// Steps 1 to 3 and the solve's input; `None` when the chain is off (its
/// pre-IK pose is then already queued).
fn set_up_two_bone_chain(
    end: Entity,
    ik: &TwoBoneIk,
    state: &mut IkChainState,
    hierarchy: &HierarchyReader,
) -> Result<Option<PendingTwoBone>, IkProblem> {
    begin_chain(end, 2, state, hierarchy, None)?;
    if let Some(what) = ik.invalid_setting() {
        return Err(IkProblem::InvalidSetting(what));
    }
    if !ik.enabled || ik.weight <= 0.0 {
        return write_blended(state, 0.0, None).map(|()| None);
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
    Ok(Some(PendingTwoBone {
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
    pending: PendingTwoBone,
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
        write_solved_rotations(core::iter::once(state), &mut hierarchy);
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
    limits: Option<&Query<Ref<IkJointLimit>>>,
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
                .and_then(|limits| limits.get(entity).ok())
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
    } else if let Some(limits) = limits {
        // A limit edited since (a tuning panel): measured from the same rest.
        for (constraint, record) in state.constraints.iter_mut().zip(&state.records) {
            if let Ok(limit) = limits.get(record.entity)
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
/// hierarchy only), each chain's queued rotations go into the `Transform`s,
/// one chain after another.
fn write_solved_rotations<'a>(
    states: impl Iterator<Item = Mut<'a, IkChainState>>,
    hierarchy: &mut IkHierarchy,
) {
    for mut state in states {
        if state.writes.is_empty() {
            continue;
        }
        for (entity, rotation) in state.bypass_change_detection().writes.drain(..) {
            write_rotation(hierarchy, entity, rotation);
        }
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
