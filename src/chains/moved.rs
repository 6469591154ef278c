//! Chains that another chain moves after they were solved.
//!
//! Each chain is solved from the pose the IK systems found it in. When
//! another chain writes one of its joints, an ancestor of its root or an
//! ancestor of its target (nested chains, a `CcdIk` and a `TwoBoneIk` that
//! share bones, a hand reaching for a grip on the other arm), the written
//! pose is not the one the chain solved: its end lands somewhere else.
//! Such chains are found when the chains' joints change (not every
//! frame), and after every chain has been written their end is measured
//! again from the `Transform`s, so `error()` says where it really is and
//! `problem()` says which chain moved it. Aim chains ([`AimIk`]) are
//! solved before the others, in waves (an aim chain below another one is
//! aimed after it): a reaching chain can move any chain, an aim chain the
//! aim chains of its own wave and of the waves before (an aim nested in
//! another's joints, a target on an aimed head, two aims sharing a chest).
//! What is measured for an aim chain is the target's distance from its
//! ray. A chain's `follower` counts among the bones it writes.

use bevy::ecs::entity::{Entity, EntityHashMap};
use bevy::ecs::hierarchy::ChildOf;
use bevy::ecs::lifecycle::{Insert, Remove, RemovedComponents};
use bevy::ecs::observer::On;
use bevy::ecs::query::{Added, Changed, Or};
use bevy::ecs::resource::Resource;
use bevy::ecs::system::{Local, Query, ResMut};
use bevy::math::Vec3;

use super::aim_ik::AimIk;
use super::ccd_ik::CcdIk;
use super::ik_chain_state::IkChainState;
use super::ik_target::IkTarget;
use super::two_bone_ik::TwoBoneIk;
use crate::hierarchy::{HierarchyReader, IkHierarchy, MAX_DEPTH, conformal};
use crate::problem::{IkProblem, ProblemChanges};
use crate::solvers::{distance_to_ray, rotation_angle_between};
use crate::timings::{IkPhase, IkTimings, record_ik_time};
use bevy::platform::time::Instant;

/// The chains some other chain moves, found again when the chains' joints
/// or the hierarchy change.
#[derive(Resource, Default)]
pub(crate) struct ChainOverlaps {
    /// A chain's joints changed since the chains were last looked at (set
    /// by the solve systems, also for a new chain's first solve).
    pub stale: bool,
    /// Each moved chain, and a chain that moves it.
    moved: Vec<(Entity, Entity)>,
    /// The entity target of each chain, as last looked at.
    targets: EntityHashMap<Entity>,
    /// The hierarchy changed since the aim chains' waves were numbered
    /// (`IkChainState::aim_wave`); cleared by the aim system.
    pub aim_stale: bool,
    /// The chains were looked at again (their joints, or the hierarchy,
    /// changed) since the legs they move were: cleared by the legs' check
    /// (`legs_moved`).
    pub legs_stale: bool,
}

/// A re-parenting (`ChildOf` inserted or removed) may put one chain under
/// another: look again.
pub(crate) fn reparented(_: On<Insert, ChildOf>, mut overlaps: ResMut<ChainOverlaps>) {
    overlaps.stale = true;
    overlaps.aim_stale = true;
}

/// A chain's end enabled again (Bevy's `Disabled` taken off): while it was
/// left out of every query, the edits of its limits and settings, and the
/// re-parentings that had chains looked at again, were read without it,
/// so its limits and settings are read afresh, its warm start forgotten
/// and the chains looked at again.
pub(crate) fn enabled_again(
    enabled: On<Remove, bevy::ecs::entity_disabling::Disabled>,
    mut chains: Query<
        &mut IkChainState,
        bevy::ecs::query::With<bevy::ecs::entity_disabling::Disabled>,
    >,
    mut overlaps: ResMut<ChainOverlaps>,
) {
    if let Ok(mut state) = chains.get_mut(enabled.entity) {
        state.read_afresh();
        overlaps.stale = true;
        overlaps.aim_stale = true;
    }
}

/// See [`reparented`].
pub(crate) fn unparented(_: On<Remove, ChildOf>, mut overlaps: ResMut<ChainOverlaps>) {
    overlaps.stale = true;
    overlaps.aim_stale = true;
}

/// A chain's component as the measuring pass reads it.
type ChainItem<'a> = (
    Entity,
    &'a mut IkChainState,
    Option<&'a TwoBoneIk>,
    Option<&'a CcdIk>,
    Option<&'a AimIk>,
);

/// A chain's components, as read to see whether its target changed.
type EditedChain<'a> = (
    Entity,
    Option<&'a TwoBoneIk>,
    Option<&'a CcdIk>,
    Option<&'a AimIk>,
);

/// A chain's component edited this frame (its target may be another).
type ChainEdited = Or<(Changed<TwoBoneIk>, Changed<CcdIk>, Changed<AimIk>)>;

/// A chain component added, or put back on joints it had before (whose
/// ledger is not rebuilt).
type ChainAdded = Or<(Added<TwoBoneIk>, Added<CcdIk>, Added<AimIk>)>;

/// The target of the chain on an entity (the two-bone chain's when it has
/// more kinds: it solves last; the aim's, which solves first, last).
fn chain_target(
    two_bone: Option<&TwoBoneIk>,
    ccd: Option<&CcdIk>,
    aim: Option<&AimIk>,
) -> Option<IkTarget> {
    two_bone
        .map(|ik| ik.target)
        .or(ccd.map(|ik| ik.target))
        .or(aim.map(|ik| ik.target))
}

/// After both chain systems (their writes made): finds the chains that
/// another chain moves when anything changed, then measures those chains'
/// end against their target from the written `Transform`s.
#[allow(clippy::too_many_arguments)] // a system: its queries and resources
pub(crate) fn measure_moved_chains(
    mut overlaps: ResMut<ChainOverlaps>,
    mut chains: Query<ChainItem>,
    edited: Query<EditedChain, ChainEdited>,
    added: Query<(), ChainAdded>,
    mut removed_two_bone: RemovedComponents<TwoBoneIk>,
    mut removed_ccd: RemovedComponents<CcdIk>,
    mut removed_aim: RemovedComponents<AimIk>,
    hierarchy: IkHierarchy,
    mut writers: Local<EntityHashMap<Writers>>,
    mut changes: ResMut<ProblemChanges>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let removed =
        removed_two_bone.read().count() + removed_ccd.read().count() + removed_aim.read().count()
            > 0;
    let target_changed =
        edited.iter().any(
            |(chain, two_bone, ccd, aim)| match chain_target(two_bone, ccd, aim) {
                Some(IkTarget::Entity(entity)) => overlaps.targets.get(&chain) != Some(&entity),
                _ => false,
            },
        );
    let reader = hierarchy.reader();
    if overlaps.stale || removed || target_changed || !added.is_empty() {
        overlaps.stale = false;
        overlaps.legs_stale = true;
        find_moved_chains(&mut overlaps, &chains, &mut writers, &reader);
    }
    for &(chain, other) in &overlaps.moved {
        let Ok((end, mut state, two_bone, ccd, aim)) = chains.get_mut(chain) else {
            continue;
        };
        // (`aimed`: an aim chain's, measured along its ray. A chain that
        // is off, weight 0 here, is measured too: its `error()` says where
        // its pre-IK pose ends, which another chain moved.)
        // (`takes_rotation`: the end joint was given the target's rotation.)
        let (target, weight, name, aimed, takes_rotation) = match (two_bone, ccd, aim) {
            (Some(ik), _, _) if ik.enabled => (
                ik.target,
                ik.weight,
                "TwoBoneIk",
                None,
                ik.match_target_rotation,
            ),
            (_, Some(ik), _) if ik.enabled => (
                ik.target,
                ik.weight,
                "CcdIk",
                None,
                ik.match_target_rotation,
            ),
            (None, None, Some(ik)) if ik.enabled => {
                (ik.target, ik.weight, "AimIk", Some(ik), false)
            }
            (Some(ik), _, _) => (ik.target, 0.0, "TwoBoneIk", None, false),
            (_, Some(ik), _) => (ik.target, 0.0, "CcdIk", None, false),
            (None, None, Some(ik)) => (ik.target, 0.0, "AimIk", Some(ik), false),
            _ => continue,
        };
        // A chain stopped by a problem wrote nothing, and its error is
        // infinite (see `conclude`): not measured. Chains sharing their
        // end's state are measured (the first kind's target) but keep
        // saying they share it.
        let shared = matches!(state.problem(), Some(IkProblem::SeveralChainsOnOneBone(_)));
        if !shared && !state.error().is_finite() {
            continue;
        }
        let measured = match aimed {
            Some(aim) => measure_aim(end, aim, target, &reader),
            None => measure_end(&state, target, &reader),
        };
        let Some((distance, reach)) = measured else {
            continue;
        };
        // An end given its target's rotation in full (not held from it by
        // a limit) that another chain turned off it: where it is may be
        // right, how it is turned is not.
        let turned_off = takes_rotation
            && weight >= 1.0
            && !state.end_held
            && rotation_off(end, target, &reader).is_some_and(|angle| angle > 1e-3);
        let solved = state.error();
        let iterations = state.iterations();
        state.set_result(distance, iterations);
        // (A chain that is off was not solved, so nothing moved it after.)
        if (distance > solved + 1e-4 * reach || turned_off) && !shared && weight > 0.0 {
            state.log.record(
                Some(IkProblem::MovedByChain(other)),
                name,
                end,
                &|entity| reader.label(entity),
                None,
                &mut changes.pending,
            );
        }
    }
    record_ik_time(timings, IkPhase::Bookkeeping, started);
}

/// Lists every chain whose joints, root's ancestors or target's ancestors
/// another chain writes.
fn find_moved_chains(
    overlaps: &mut ChainOverlaps,
    chains: &Query<ChainItem>,
    writers: &mut EntityHashMap<Writers>,
    reader: &HierarchyReader,
) {
    writers.clear();
    for (chain, state, two_bone, ccd, aim) in chains {
        if two_bone.is_none() && ccd.is_none() && aim.is_none() {
            // A chain whose component went writes nothing.
            continue;
        }
        let wave = (two_bone.is_none() && ccd.is_none()).then_some(state.aim_wave);
        for bone in state.written() {
            writers.entry(bone).or_default().note(chain, wave);
        }
        // An entity with both kinds shares one ledger, which holds the
        // chain solved last (the two-bone one); the CCD chain's joints are
        // written too.
        if let (Some(_), Some(ccd)) = (two_bone, ccd) {
            let mut joint = chain;
            for _ in 0..ccd.chain_length.min(MAX_DEPTH) {
                let Some(parent) = reader.parent(joint) else {
                    break;
                };
                writers.entry(parent).or_default().note(chain, None);
                joint = parent;
            }
        }
    }
    // An aim chain's wave; `None` for a reaching chain (solved after
    // every aim chain).
    let aim_wave = |chain: Entity| match chains.get(chain) {
        Ok((_, state, None, None, Some(_))) => Some(state.aim_wave),
        _ => None,
    };
    // Another chain that writes `entity` or one of its ancestors after
    // `chain` was solved.
    let other_writer = |chain: Entity, entity: Entity| {
        let wave = aim_wave(chain);
        let mut current = Some(entity);
        for _ in 0..MAX_DEPTH {
            let bone = current?;
            if let Some(other) = writers.get(&bone).and_then(|slot| slot.after(chain, wave)) {
                return Some(other);
            }
            current = reader.parent(bone);
        }
        None
    };
    overlaps.moved.clear();
    overlaps.targets.clear();
    for (chain, _, two_bone, ccd, aim) in chains {
        if two_bone.is_none() && ccd.is_none() && aim.is_none() {
            continue;
        }
        let target = chain_target(two_bone, ccd, aim);
        let mut other = other_writer(chain, chain);
        if let Some(IkTarget::Entity(target)) = target {
            overlaps.targets.insert(chain, target);
            other = other.or_else(|| other_writer(chain, target));
        }
        if let Some(other) = other {
            overlaps.moved.push((chain, other));
        }
    }
}

/// The chains that write a bone, as far as telling a chain whether
/// another one writes it after it was solved: a reaching chain's writes
/// come after every aim's (and, solved in one pass, after the other
/// reaching chains'); an aim chain's after the aims of its wave and of the
/// waves before (an aim below it is aimed after it). So two reaching
/// writers and the two aim writers of the latest waves tell every chain,
/// however many write the bone.
#[derive(Default)]
pub(crate) struct Writers {
    reaching: [Option<Entity>; 2],
    /// Latest wave first.
    aims: [Option<(Entity, u8)>; 2],
}

impl Writers {
    /// Notes that `chain` writes the bone: an aim chain of wave `wave`, or
    /// a reaching chain (`None`).
    fn note(&mut self, chain: Entity, wave: Option<u8>) {
        match wave {
            None => {
                if !self.reaching.contains(&Some(chain))
                    && let Some(free) = self.reaching.iter_mut().find(|slot| slot.is_none())
                {
                    *free = Some(chain);
                }
            }
            Some(wave) => {
                if self.aims.iter().flatten().any(|&(aim, _)| aim == chain) {
                    return;
                }
                match self.aims {
                    [None, _] => self.aims[0] = Some((chain, wave)),
                    [Some((_, first)), _] if wave > first => {
                        self.aims = [Some((chain, wave)), self.aims[0]];
                    }
                    [_, None] => self.aims[1] = Some((chain, wave)),
                    [_, Some((_, second))] if wave > second => {
                        self.aims[1] = Some((chain, wave));
                    }
                    _ => {}
                }
            }
        }
    }

    /// A chain other than `chain` (an aim chain of wave `wave`, or a
    /// reaching chain) that writes the bone after `chain` was solved.
    fn after(&self, chain: Entity, wave: Option<u8>) -> Option<Entity> {
        let reaching = self
            .reaching
            .iter()
            .flatten()
            .find(|&&writer| writer != chain);
        let aim = wave.and_then(|wave| {
            self.aims
                .iter()
                .flatten()
                .find(|&&(writer, writer_wave)| writer != chain && writer_wave >= wave)
                .map(|&(writer, _)| writer)
        });
        reaching.copied().or(aim)
    }
}

/// Where `target` is, from the `Transform`s as they are now.
fn target_position(target: IkTarget, reader: &HierarchyReader) -> Option<Vec3> {
    match target {
        IkTarget::Entity(entity) => Some(reader.world_pose(entity)?.translation()),
        IkTarget::Position(position) => Some(position),
    }
}

/// The angle (radians) between `end`'s world rotation and its target
/// entity's, from the `Transform`s as they are now; `None` for a target
/// position (it has no rotation).
fn rotation_off(end: Entity, target: IkTarget, reader: &HierarchyReader) -> Option<f32> {
    let IkTarget::Entity(target) = target else {
        return None;
    };
    let angle = rotation_angle_between(
        reader.world_pose(end)?.rotation,
        reader.world_pose(target)?.rotation,
    );
    angle.is_finite().then_some(angle)
}

/// The target's distance from an aim chain's ray (its end joint's, `aim`'s
/// axis, as shown), and the target's distance from the ray's origin, from
/// the `Transform`s as they are now.
pub(super) fn measure_aim(
    end: Entity,
    aim: &AimIk,
    target: IkTarget,
    reader: &HierarchyReader,
) -> Option<(f32, f32)> {
    let target = target_position(target, reader)?;
    let pose = reader.world_pose(end)?;
    // The bone's axes as shown: its rotation's, but under a mirror or a
    // non-uniform scale above it the affine's own (made unit: the offset
    // is in world units), which the rotation does not turn out.
    let linear = pose.affine.matrix3;
    let rotation_shown = linear.determinant() > 0.0 && conformal(linear);
    let (offset, forward) = (aim.axis.offset, aim.axis.forward);
    let (origin, ray) = if rotation_shown {
        (pose.rotation * offset, pose.rotation * forward)
    } else {
        let axis = |column: bevy::math::Vec3A| Vec3::from(column.normalize_or_zero());
        let along_axes = axis(linear.x_axis) * offset.x
            + axis(linear.y_axis) * offset.y
            + axis(linear.z_axis) * offset.z;
        (
            along_axes,
            Vec3::from(linear * bevy::math::Vec3A::from(forward)),
        )
    };
    let origin = pose.translation() + origin;
    let ray = ray.try_normalize()?;
    let miss = distance_to_ray(target, origin, ray);
    miss.is_finite().then_some((miss, target.distance(origin)))
}

/// The distance from the chain's end joint to its target, and the chain's
/// reach, from the `Transform`s as they are now.
fn measure_end(
    state: &IkChainState,
    target: IkTarget,
    reader: &HierarchyReader,
) -> Option<(f32, f32)> {
    let target = target_position(target, reader)?;
    let (end, reach) = reader.end_and_reach(state.ledger.entities())?;
    let distance = end.distance(target);
    distance.is_finite().then_some((distance, reach))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// However many chains write a bone, each is told of one that writes
    /// it after it was solved (the first three were kept, so an aim of a
    /// later wave with two of an earlier one beside it missed the reaching
    /// chain noted fourth).
    #[test]
    fn every_writer_is_told_of_a_later_one() {
        let [eye, jaw, cheek, head, arm] = [1, 2, 3, 4, 5].map(Entity::from_raw_u32);
        let [eye, jaw, cheek, head, arm] = [eye, jaw, cheek, head, arm].map(Option::unwrap);
        let mut writers = Writers::default();
        // An eye aimed in wave 1, three aims of wave 0, then a reaching arm.
        writers.note(eye, Some(1));
        for aim in [jaw, cheek, head] {
            writers.note(aim, Some(0));
        }
        writers.note(arm, None);
        assert_eq!(writers.after(eye, Some(1)), Some(arm));
        for aim in [jaw, cheek, head] {
            assert!(
                writers
                    .after(aim, Some(0))
                    .is_some_and(|other| other != aim)
            );
        }
        // The reaching chain solved last of its pass: no other reaching
        // chain writes after it, and no aim does.
        assert_eq!(writers.after(arm, None), None);
        // A second reaching chain and the first are told of each other.
        writers.note(head, None);
        assert_eq!(writers.after(arm, None), Some(head));
        assert_eq!(writers.after(head, None), Some(arm));
        // Aims alone: the one of the latest wave is told of none, the
        // earlier one of the later.
        let mut aims_only = Writers::default();
        aims_only.note(eye, Some(2));
        aims_only.note(jaw, Some(1));
        assert_eq!(aims_only.after(eye, Some(2)), None);
        assert_eq!(aims_only.after(jaw, Some(1)), Some(eye));
    }
}
