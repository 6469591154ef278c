//! The [`AimIk`] system: the chains' set-up, batching, blend and write
//! pass (`systems.rs`), with [`solve_aim_many`] as the solve of one-joint
//! chains (heads, eyes, turrets: eight in the lanes of one SIMD
//! instruction) and [`solve_aim`] as that of longer ones.

use bevy::ecs::change_detection::{DetectChanges, Ref};
use bevy::ecs::entity::{Entity, EntityHashMap};
use bevy::ecs::lifecycle::RemovedComponents;
use bevy::ecs::query::Changed;
use bevy::ecs::system::{Local, Query, Res, ResMut};
use bevy::math::Vec3;
use bevy::platform::time::Instant;
use bevy::time::Time;

use super::aim_ik::AimIk;
use super::ik_chain_state::AimMemory;
use super::moved::ChainOverlaps;
use super::moved::measure_aim;
use super::systems::{
    ChainComponent, ChainData, ChainItem, ChainScratch, EndJoint, JointLimitQueries, JointLimits,
    LimitsRead, SetUpScratch, TaskScratch, begin_set_up, conclude, mirroring_entity,
    solve_chains_in_batches, write_blended,
};
use crate::hierarchy::{HierarchyReader, MAX_DEPTH};
use crate::pose_ledger::{BoneWrite, PoseWriter, blend_rotation, blend_weight};
use crate::problem::{IkProblem, ProblemChanges};
use crate::solvers::{
    AimJoint, AimReport, AimSettings, JointPose, distance_to_ray, end_with_locals, solve_aim,
    solve_aim_many,
};
use crate::timings::{IkPhase, IkTimings, record_ik_time};

/// Aims every [`AimIk`] chain: in batches on the compute threads like the
/// other chains; in each batch every chain is set up from its pre-IK pose,
/// the one-joint chains are aimed in one [`solve_aim_many`] call, and then,
/// in chain order, the longer chains are aimed and every chain is blended
/// by its weight and queued, to be written in one pass. A chain below
/// another one's joints (eyes in an aimed head) is aimed in a later wave,
/// from the pose the earlier waves wrote; the waves are numbered again
/// when an `AimIk` is added or removed or its `chain_length` changes, or
/// the hierarchy changes (not when only a target or a setting does).
#[allow(clippy::too_many_arguments)] // a system: its queries and resources
pub(crate) fn solve_aim_chains(
    mut chains: Query<ChainData<AimIk>>,
    edited: Query<(Entity, Ref<AimIk>), Changed<AimIk>>,
    mut removed: RemovedComponents<AimIk>,
    mut overlaps: ResMut<ChainOverlaps>,
    mut waves: Local<AimWaves>,
    time: Res<Time>,
    mut writer: PoseWriter,
    mut scratch: Local<ChainScratch<AimIk, AimBatch, ()>>,
    mut changes: ResMut<ProblemChanges>,
    mut limits: JointLimitQueries,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let dt = time.delta_secs();
    let limits = limits.read(LimitsRead::Ignored);
    // A chain added (or put back: it starts afresh, see
    // `forget_removed_chain`), or one whose length is not the one its wave
    // was numbered with.
    let renumber = edited.iter().any(|(end, ik)| {
        ik.is_added()
            || chains
                .get(end)
                .is_ok_and(|(_, _, state, _)| state.aim_numbered_length != ik.chain_length.max(1))
    });
    if overlaps.aim_stale || renumber || removed.read().count() > 0 {
        overlaps.aim_stale = false;
        let reader = writer.hierarchy.reader();
        let (count, moved) = number_aim_waves(&mut chains, &mut waves, &reader);
        waves.count = count;
        // Which chain writes after which changed: the moved-chain pass
        // looks again.
        overlaps.stale |= moved;
    }
    let last = waves.count.max(1) - 1;
    for wave in 0..=last {
        // A chain whose joints changed: the moved-chain pass looks again.
        overlaps.stale |= solve_chains_in_batches(
            &mut chains,
            &mut scratch,
            &mut writer,
            &mut changes,
            // (The last wave takes any chain numbered deeper: none is left.)
            |state| state.aim_wave == wave || (wave == last && state.aim_wave > last),
            |chains, batch, writes, hierarchy| {
                aim_batch(chains, batch, writes, limits, hierarchy, dt)
            },
        );
    }
    record_ik_time(timings, IkPhase::Aim, started);
}

/// How many waves the aim chains are aimed in, and the map that numbers
/// them (kept, so numbering them again allocates nothing).
#[derive(Default)]
pub(crate) struct AimWaves {
    count: u8,
    /// Each aim chain's joint: the latest wave of the chains holding it.
    wave_of_joint: EntityHashMap<u8>,
    /// The chains (their ends) by how deep their roots are, shallowest first.
    by_depth: Vec<(usize, Entity)>,
}

/// Numbers each aim chain's wave (`IkChainState::aim_wave`): one after the
/// latest wave of the aim chains with joints among the ancestors of its
/// root (so a chain below a joint two aims share follows both). Such a
/// chain's root is above this one's, so the chains are numbered from the
/// shallowest root down. Returns the number of waves, and whether a
/// chain's wave changed.
fn number_aim_waves(
    chains: &mut Query<ChainData<AimIk>>,
    waves: &mut AimWaves,
    hierarchy: &HierarchyReader,
) -> (u8, bool) {
    let AimWaves {
        wave_of_joint,
        by_depth,
        ..
    } = waves;
    // The chain's root's parent: `chain_length` joints up from its end.
    let above_root = |end: Entity, ik: &AimIk| {
        (0..ik.chain_length.max(1)).try_fold(end, |joint, _| hierarchy.parent(joint))
    };
    let ancestors = |from: Option<Entity>| {
        core::iter::successors(from, |&joint| hierarchy.parent(joint)).take(MAX_DEPTH)
    };
    by_depth.clear();
    by_depth.extend(
        chains
            .iter()
            .map(|(end, ik, _, _)| (ancestors(above_root(end, &ik)).count(), end)),
    );
    by_depth.sort_unstable();
    wave_of_joint.clear();
    let mut deepest = 0u8;
    let mut moved = false;
    for &(_, end) in by_depth.iter() {
        let Ok((_, ik, mut state, _)) = chains.get_mut(end) else {
            continue;
        };
        let wave = ancestors(above_root(end, &ik))
            .filter_map(|joint| wave_of_joint.get(&joint))
            .map(|wave| wave.saturating_add(1))
            .max()
            .unwrap_or(0);
        let mut joint = Some(end);
        for _ in 0..ik.chain_length.max(1) {
            let Some(found) = joint else { break };
            let held = wave_of_joint.entry(found).or_insert(wave);
            *held = (*held).max(wave);
            joint = hierarchy.parent(found);
        }
        if state.aim_wave != wave {
            state.aim_wave = wave;
            moved = true;
        }
        let length = ik.chain_length.max(1);
        if state.aim_numbered_length != length {
            state.aim_numbered_length = length;
        }
        deepest = deepest.max(wave);
    }
    (deepest.saturating_add(1), moved)
}

/// A task's aim scratch, for one batch after another.
#[derive(Default)]
pub(crate) struct AimBatch {
    set_up: SetUpScratch,
    /// The batch's chains that are set up, in chain order.
    waiting: Vec<WaitingAim>,
    /// The one-joint chains among them, for the batched solve.
    heads: Vec<AimJoint>,
    /// The chain's pre-IK world poses, for a chain blended with them (what
    /// its `error()` is measured on).
    animated: Vec<JointPose>,
}

impl TaskScratch for AimBatch {
    fn set_up(&mut self) -> &mut SetUpScratch {
        &mut self.set_up
    }
}

/// A chain set up, waiting for its aim.
struct WaitingAim {
    /// The chain's place in the batch.
    index: usize,
    target: Vec3,
    settings: AimSettings,
    weight: f32,
    /// Its place in [`AimBatch::heads`], for a one-joint chain.
    head: Option<usize>,
}

/// [`solve_aim_chains`] for one batch of the chains.
fn aim_batch(
    chains: &mut [ChainItem<'_, AimIk, ()>],
    batch: &mut AimBatch,
    writes: &mut Vec<BoneWrite>,
    limits: JointLimits,
    hierarchy: &HierarchyReader,
    dt: f32,
) {
    batch.set_up.clear_scaled();
    batch.waiting.clear();
    batch.heads.clear();
    for (index, chain) in chains.iter_mut().enumerate() {
        match set_up_aim(chain, &mut batch.set_up, limits, hierarchy, dt) {
            Ok(Some((target, settings, weight))) => {
                let head = match chain.frame.poses() {
                    [joint] => {
                        let mut head = AimJoint::new(*joint, chain.ik.axis, target, settings);
                        head.previous = chain.state.aim.previous(chain.ik.axis.unit_forward());
                        batch.heads.push(head);
                        Some(batch.heads.len() - 1)
                    }
                    _ => None,
                };
                batch.waiting.push(WaitingAim {
                    index,
                    target,
                    settings,
                    weight,
                    head,
                });
            }
            Ok(None) => conclude(chain, Ok(None), &mut batch.set_up.changes, hierarchy),
            Err(problem) => conclude(chain, Err(problem), &mut batch.set_up.changes, hierarchy),
        }
    }
    solve_aim_many(&mut batch.heads);
    for waiting in &batch.waiting {
        let chain = &mut chains[waiting.index];
        let outcome = finish_aim(chain, waiting, &batch.heads, &mut batch.animated, writes);
        conclude(chain, outcome, &mut batch.set_up.changes, hierarchy);
    }
}

/// Sets one chain up: its target, its aim settings and its weight; `None`
/// when it is off.
fn set_up_aim(
    chain: &mut ChainItem<'_, AimIk, ()>,
    set_up: &mut SetUpScratch,
    limits: JointLimits,
    hierarchy: &HierarchyReader,
    dt: f32,
) -> Result<Option<(Vec3, AimSettings, f32)>, IkProblem> {
    let Some((target, _)) = begin_set_up(chain, set_up, hierarchy, limits)? else {
        // Off: the next aim starts from the animation.
        chain.state.aim = AimMemory::default();
        if chain.frame.scaled_entity().is_some() || chain.frame.end_mirrored() {
            // The miss along the rotation is not the ray shown.
            let ik = chain.ik;
            let shown = measure_aim(chain.end(), ik, ik.target, hierarchy);
            chain
                .state
                .set_result(shown.map_or(f32::INFINITY, |(miss, _)| miss), 0);
        }
        return Ok(None);
    };
    if let Some(scaled) = chain.frame.scaled_entity() {
        // Under a non-uniform scale the bone's axes are skewed: not aimed.
        return Err(IkProblem::ScaledJoint(scaled));
    }
    if chain.frame.end_mirrored() {
        // Mirrored (a negative scale, uniform too): the bone's axes point
        // the other way from its rotation's, so an aim would face away
        // while its ray, measured by the rotation, said it was on target.
        return Err(IkProblem::ScaledJoint(mirroring_entity(
            chain.end(),
            hierarchy,
        )));
    }
    if chain.frame.poses().is_empty() {
        return Err(IkProblem::BadJoint(chain.end()));
    }
    let ik = chain.ik;
    let settings = AimSettings {
        clamp: ik.clamp,
        up: ik.world_up,
        max_step: if ik.max_speed.is_finite() {
            ik.max_speed * dt
        } else {
            f32::INFINITY
        },
    };
    let weight = blend_weight(ik.weight);
    Ok(Some((target, settings, weight)))
}

/// Aims one set-up chain (a one-joint chain takes its batched solve),
/// records what the aim did and queues the blend; its warning, if any.
fn finish_aim(
    chain: &mut ChainItem<'_, AimIk, ()>,
    waiting: &WaitingAim,
    heads: &[AimJoint],
    animated: &mut Vec<JointPose>,
    writes: &mut Vec<BoneWrite>,
) -> Result<Option<IkProblem>, IkProblem> {
    let ik = chain.ik;
    let (target, weight) = (waiting.target, waiting.weight);
    let poses = chain.frame.poses_mut();
    let poses_len = poses.len();
    let end = poses[poses_len - 1];
    // The whole pre-IK pose only where `error()` must be measured on a
    // blend of it.
    animated.clear();
    if weight < 1.0 {
        animated.extend_from_slice(poses);
    }
    let report: AimReport = match waiting.head {
        Some(slot) => {
            poses[0] = heads[slot].joint;
            heads[slot].report
        }
        None => solve_aim(
            poses,
            &ik.axis,
            target,
            &ik.shares,
            &waiting.settings,
            chain.state.aim.previous(ik.axis.unit_forward()),
        ),
    };
    if report.non_finite_input {
        return Err(IkProblem::NonFiniteTarget);
    }
    if report.target_at_eye {
        return Err(IkProblem::TargetAtRoot);
    }
    let forward = ik.axis.unit_forward();
    let solved = chain.frame.poses()[poses_len - 1].rotation;
    chain.state.aim = AimMemory {
        direction: report.direction,
        forward: forward.unwrap_or(Vec3::ZERO),
        turn: end.rotation.inverse() * solved,
        clamped: report.clamped,
        animated_ray: forward.map(|forward| {
            (
                end.position + end.rotation * ik.axis.offset,
                end.rotation * forward,
            )
        }),
    };
    let miss = if weight >= 1.0 {
        report.miss
    } else {
        written_miss(animated, chain.frame.poses(), ik, target, weight)
    };
    chain.state.set_result(miss, 0);
    write_blended(
        chain.state,
        chain.frame.poses(),
        weight,
        EndJoint::Turned,
        None,
        None,
        None,
        writes,
    )?;
    let warning = report.unreachable.then_some(IkProblem::AimTargetTooClose);
    Ok(warning.or_else(|| chain.state.limit_problem.clone()))
}

/// The target's distance from the aim ray of the chain as written: each
/// joint's pre-IK local rotation (`animated`) blended toward the aimed one
/// (`aimed`) by `weight`, forward kinematics from the root's parent.
fn written_miss(
    animated: &[JointPose],
    aimed: &[JointPose],
    ik: &AimIk,
    target: Vec3,
    weight: f32,
) -> f32 {
    let written = animated.iter().zip(aimed).map(|(before, after)| {
        blend_rotation(before.local_rotation(), after.local_rotation(), weight)
    });
    let (position, rotation) = end_with_locals(animated, written);
    let Some(forward) = ik.axis.unit_forward() else {
        return f32::INFINITY;
    };
    distance_to_ray(
        target,
        position + rotation * ik.axis.offset,
        rotation * forward,
    )
}

impl ChainComponent for AimIk {
    const NAME: &'static str = "AimIk";
    fn bones(&self) -> usize {
        // (A hierarchy is no deeper: longer is `ChainTooLong` as it is.)
        self.chain_length.clamp(1, MAX_DEPTH) - 1
    }
    fn invalid_setting(&self) -> Option<&'static str> {
        AimIk::invalid_setting(self)
    }
    fn is_on(&self) -> bool {
        self.enabled && self.weight > 0.0
    }
    fn target(&self) -> super::ik_target::IkTarget {
        self.target
    }
    fn match_target_rotation(&self) -> bool {
        false
    }
    fn follower(&self) -> Option<Entity> {
        None
    }
    /// The target's distance from the end joint's aim ray.
    fn miss(&self, poses: &[JointPose], target: Vec3) -> f32 {
        let (Some(end), Some(forward)) = (poses.last(), self.axis.unit_forward()) else {
            return f32::INFINITY;
        };
        let origin = end.position + end.rotation * self.axis.offset;
        distance_to_ray(target, origin, end.rotation * forward)
    }
}
