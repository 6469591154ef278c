//! Foot-planting legs that a chain, or another rig, moves after they
//! were planted.
//!
//! Foot planting runs before the chains ([`IkSystems`]), so a
//! `TwoBoneIk`, `CcdIk` or `AimIk` that writes one of a leg's bones (a
//! kick on the ankle, a chain reaching down into the leg), or an ancestor
//! of its hip, moves the ankle after it was planted: the rig's report
//! would say where foot planting put it, not where it is. Two rigs that
//! write the same bones (two `FootPlanting`s naming one character's legs,
//! or a rider's legs under a horse's lowered pelvis) plant from the same
//! pose, and the one written last moves the other's ankles. The legs some
//! chain or other rig writes are found when the chains, the rigs or the
//! hierarchy change (not every frame); after every chain has been
//! written, those legs' ankles are measured again from the `Transform`s,
//! so [`LegReport::error`](crate::foot_planting::LegReport::error) says
//! where the ankle really is and the rig's problem says what moved it.
//! This room sits above both features: it reads the chains' joints and
//! the rigs' bones. For the same reason it tells a rig whose leg bone
//! carries an [`IkJointLimit`](crate::chains::IkJointLimit), which foot
//! planting does not read.

use bevy::app::{App, Plugin, PostUpdate};
use bevy::ecs::entity::{Entity, EntityHashMap};
use bevy::ecs::lifecycle::RemovedComponents;
use bevy::ecs::query::{Changed, Or, With};
use bevy::ecs::schedule::IntoScheduleConfigs;
use bevy::ecs::system::{Local, Query, ResMut};
use bevy::transform::TransformSystems;

use crate::chains::systems::JointLimitQueries;
use crate::chains::{AimIk, CcdIk, ChainOverlaps, IkChainState, TwoBoneIk};
use crate::foot_planting::{FootPlanting, FootPlantingState};
use crate::hierarchy::{HierarchyReader, IkHierarchy, MAX_DEPTH};
use crate::problem::{IkProblem, ProblemChanges, add_problem_changes, announce_problem_changes};
use crate::schedule::IkSystems;
use crate::timings::{IkPhase, IkTimings, record_ik_time};
use bevy::platform::time::Instant;

/// Adds [`measure_moved_legs`], after the chains and before the frame's
/// problem changes are announced.
pub(crate) struct MovedLegsPlugin;

impl Plugin for MovedLegsPlugin {
    fn build(&self, app: &mut App) {
        add_problem_changes(app, |added| added.moved_legs = true);
        app.add_systems(
            PostUpdate,
            measure_moved_legs
                .after(IkSystems::Solve)
                .before(announce_problem_changes)
                .before(TransformSystems::Propagate),
        );
    }
}

/// The legs a chain or another rig writes, as last found.
#[derive(Default)]
pub(crate) struct MovedLegs {
    /// The hierarchy's epoch they were found at (`None`: find them).
    epoch: Option<u64>,
    /// The rigs' [`FootPlantingState::bones_found`], summed, when they
    /// were found: a rig that found its bones again (after letting go of
    /// them, say for a bone without a `Transform`) is looked at again.
    bones_found: u64,
    /// Each leg something else moves: the rig's root, the leg's index,
    /// what writes it.
    legs: Vec<(Entity, usize, Writer)>,
    /// Scratch: the bones the chains and the rigs write, and who writes
    /// each.
    writers: EntityHashMap<BoneWriters>,
    /// Each rig with a leg bone that carries a joint limit: its root, the
    /// first such bone.
    limited: Vec<(Entity, Entity)>,
}

/// What writes a bone of a planted leg, or an ancestor of its hip.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Writer {
    /// A chain (the entity it is on).
    Chain(Entity),
    /// A foot-planting rig (its root).
    Rig(Entity),
}

/// Who writes one bone: a chain, and the first two rigs (a rig is not
/// moved by its own writes, so one other is all a rig needs to be told).
#[derive(Clone, Copy, Debug, Default)]
struct BoneWriters {
    chain: Option<Entity>,
    rigs: [Option<Entity>; 2],
}

impl BoneWriters {
    fn add_rig(&mut self, rig: Entity) {
        match self.rigs {
            [None, _] => self.rigs[0] = Some(rig),
            [Some(first), None] if first != rig => self.rigs[1] = Some(rig),
            _ => {}
        }
    }

    /// What moves `rig`'s leg through this bone: a chain (chains solve
    /// after every rig), else another rig.
    fn moving(&self, rig: Entity) -> Option<Writer> {
        self.chain.map(Writer::Chain).or_else(|| {
            self.rigs
                .into_iter()
                .flatten()
                .find(|&other| other != rig)
                .map(Writer::Rig)
        })
    }
}

impl Writer {
    /// The rig's problem when this moved its leg `leg`.
    fn problem(self, leg: usize) -> IkProblem {
        match self {
            Self::Chain(chain) => IkProblem::LegMovedByChain { leg, chain },
            Self::Rig(rig) => IkProblem::LegMovedByRig { leg, rig },
        }
    }
}

type ChainKind = Or<(With<TwoBoneIk>, With<CcdIk>, With<AimIk>)>;

/// Finds the legs some chain or other rig writes (and the rigs with a
/// limited leg bone) when anything they depend on changed, then measures
/// those legs' ankles against their targets from the written
/// `Transform`s.
#[allow(clippy::too_many_arguments)] // a system: its queries and resources
pub(crate) fn measure_moved_legs(
    mut rigs: Query<(Entity, &FootPlanting, &mut FootPlantingState)>,
    rigs_edited: Query<(), Changed<FootPlanting>>,
    chains: Query<(Entity, &IkChainState), ChainKind>,
    mut overlaps: ResMut<ChainOverlaps>,
    mut removed_rigs: RemovedComponents<FootPlanting>,
    hierarchy: IkHierarchy,
    mut found: Local<MovedLegs>,
    mut changes: ResMut<ProblemChanges>,
    mut limits: JointLimitQueries,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    let reader = hierarchy.reader();
    // The chains' joints changed (the chains' own pass says when: a chain
    // added, removed or lengthened, the hierarchy changed), or the rigs
    // did: a rig's bones are found in the frame its component is added or
    // edited, or once the hierarchy under it changes.
    let rigs_removed = removed_rigs.read().count() > 0;
    let limits_changed = limits.any_changed();
    let bones_found = rigs
        .iter()
        .map(|(_, _, state)| u64::from(state.bones_found))
        .sum();
    if core::mem::take(&mut overlaps.legs_stale)
        || found.epoch.is_none()
        || !reader.unchanged_since(found.epoch)
        || rigs_removed
        || !rigs_edited.is_empty()
        || limits_changed
        || bones_found != found.bones_found
    {
        find_moved_legs(&mut found, &rigs, &chains, &limits, &reader);
        found.bones_found = bones_found;
    }
    // A limit the legs' solve does not read, said where nothing else is
    // (a leg moved after, below, says that instead).
    for &(root, joint) in &found.limited {
        let Ok((_, _, mut state)) = rigs.get_mut(root) else {
            continue;
        };
        // (Foot planting recorded the rig's own problem this frame; a rig
        // that is off planted no leg.)
        if !state.legs.is_empty() && state.problem().is_none() {
            state.log.record(
                Some(IkProblem::JointLimitIgnored(joint)),
                "FootPlanting",
                root,
                &|entity| reader.label(entity),
                None,
                &mut changes.pending,
            );
        }
    }
    // The rig last reported here (a rig's legs are listed together): its
    // other legs are measured too, its problem names the first.
    let mut reported = None;
    for &(root, leg, writer) in &found.legs {
        let Ok((_, _, mut state)) = rigs.get_mut(root) else {
            continue;
        };
        let ours = reported == Some(root);
        // A rig that planted nothing this frame (off, or stopped by a
        // problem: foot planting cleared its legs) is not measured; one
        // that planted is, whatever it warned of.
        if state.legs.is_empty() {
            continue;
        }
        let Some(moved) = measure_leg(&state, leg, &reader) else {
            continue;
        };
        // The leg's error is where its ankle is, however little the
        // writer moved it; the rig names the writer where it moved it
        // more than rounding.
        let report = &mut state.legs[leg];
        let planted = core::mem::replace(&mut report.error, moved.distance);
        if moved.distance > planted + 1e-4 * moved.reach {
            if ours {
                continue;
            }
            reported = Some(root);
            state.log.record(
                Some(writer.problem(leg)),
                "FootPlanting",
                root,
                &|entity| reader.label(entity),
                None,
                &mut changes.pending,
            );
        }
    }
    record_ik_time(timings, IkPhase::Bookkeeping, started);
}

/// Lists every leg one of whose bones, or an ancestor of whose hip, a
/// chain or another rig writes, and per rig the first bone it turns (a
/// hip, knee, hock or ankle) that carries a joint limit.
fn find_moved_legs(
    found: &mut MovedLegs,
    rigs: &Query<(Entity, &FootPlanting, &mut FootPlantingState)>,
    chains: &Query<(Entity, &IkChainState), ChainKind>,
    limits: &JointLimitQueries,
    reader: &HierarchyReader,
) {
    found.epoch = reader.epoch();
    found.legs.clear();
    found.writers.clear();
    found.limited.clear();
    for (chain, state) in chains {
        for joint in state.written() {
            let writers = found.writers.entry(joint).or_default();
            writers.chain = writers.chain.or(Some(chain));
        }
    }
    for (root, _, state) in rigs {
        for bone in state
            .bones()
            .chain(state.hocks())
            .chain(state.foot_controls())
        {
            found.writers.entry(bone).or_default().add_rig(root);
        }
    }
    for (root, _, state) in rigs {
        let mut turned = state.bones().skip(1).chain(state.hocks());
        if let Some(joint) = turned.find(|&bone| limits.on(bone)) {
            found.limited.push((root, joint));
        }
        // The pelvis, then hip, knee and ankle per leg: from the ankle up.
        for (leg, ankle) in state.bones().skip(3).step_by(3).enumerate() {
            let mut current = Some(ankle);
            for _ in 0..MAX_DEPTH {
                let Some(bone) = current else { break };
                let writer = found.writers.get(&bone).and_then(|w| w.moving(root));
                if let Some(writer) = writer {
                    found.legs.push((root, leg, writer));
                    break;
                }
                current = reader.parent(bone);
            }
        }
    }
}

/// Where a leg's ankle is now, measured.
struct MovedAnkle {
    /// From the ankle to its target.
    distance: f32,
    /// The leg's bones added up (for the tolerance).
    reach: f32,
}

/// Leg `leg`'s ankle and bone lengths, from the `Transform`s as written:
/// one walk up from the hip's parent, then down the leg (hip, knee, the
/// hock if the leg has one, ankle: a parent path, checked by foot
/// planting before it wrote).
fn measure_leg(
    state: &FootPlantingState,
    leg: usize,
    reader: &HierarchyReader,
) -> Option<MovedAnkle> {
    let mut bones = state.bones().skip(1 + 3 * leg);
    let [hip, knee, ankle] = [bones.next()?, bones.next()?, bones.next()?];
    let hock = state.hock_of_leg.get(leg).copied().flatten();
    let hock = hock.and_then(|slot| state.hocks().nth(slot));
    let path = [Some(hip), Some(knee), hock, Some(ankle)]
        .into_iter()
        .flatten();
    let (ankle, reach) = reader.end_and_reach(path)?;
    let target = state.legs.get(leg)?.ankle_target;
    Some(MovedAnkle {
        distance: ankle.distance(target),
        reach,
    })
}
