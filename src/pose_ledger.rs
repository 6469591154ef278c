//! The pose ledger: for every bone an IK feature writes (a chain's joints,
//! a foot-planting rig's pelvis and legs, a retarget's target bones), the
//! bone's pre-IK pose and what IK wrote, and the one way those writes are
//! queued and made.
//!
//! Every bone IK ever wrote carries a [`PreIkPose`]: its pose before IK
//! and what IK left in it. At the start of each frame
//! ([`restore_pre_ik_poses`], in `First`, so the app's own systems see
//! and turn the pose before IK), a bone that nothing rewrote since IK did
//! goes back to its pre-IK pose, and a bone the user rewrote after IK
//! takes that as its new pre-IK pose; at the start of the IK systems
//! ([`note_pre_ik_poses`]), what the animation (or the user) wrote since
//! is noted as the pre-IK pose. So every feature solves
//! from the animated pose, IK never builds up on bones without curves,
//! chains of any kind that share a bone solve it from the same pose, and
//! a bone that no feature writes any more (its chain removed, disabled or
//! failing) is back in its pre-IK pose the same frame. The features then
//! run in their order ([`IkSystems`](crate::schedule::IkSystems)), each
//! from the pose the ones before it left, and at the end
//! ([`seal_pre_ik_poses`]) each record notes what IK left in its bone.
//!
//! A feature keeps the bones it writes in a [`PoseLedger`] (with each
//! bone's pose as it found it this frame, to blend with), queues its
//! result into a write buffer ([`PoseLedger::queue_with`]: all of it or,
//! when any value is not finite, none of it), and one write pass
//! ([`PoseWriter::write`]) puts the buffers into the `Transform`s (and
//! gives a bone written for the first time its [`PreIkPose`]).

use bevy::app::{AnimationSystems, App, First, Plugin, PostUpdate};
use bevy::ecs::batching::BatchingStrategy;
use bevy::ecs::change_detection::Tick;
use bevy::ecs::change_detection::{DetectChangesMut, Mut};
use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::ecs::lifecycle::HookContext;
use bevy::ecs::query::{ArchetypeQueryData, IterQueryData, With};
use bevy::ecs::resource::Resource;
use bevy::ecs::schedule::{IntoScheduleConfigs, SystemSet};
use bevy::ecs::system::{Commands, Local, Query, Res, ResMut, SystemChangeTick, SystemParam};
use bevy::ecs::world::DeferredWorld;
use bevy::math::{Quat, Vec3};
use bevy::prelude::ReflectComponent;
use bevy::reflect::Reflect;
use bevy::tasks::ComputeTaskPool;
use bevy::transform::TransformSystems;
use bevy::transform::components::Transform;
use core::sync::atomic::{AtomicU64, Ordering};

use crate::hierarchy::IkHierarchy;
use crate::problem::IkProblem;
use crate::schedule::{IkSystems, configure_ik_sets};
use crate::timings::{FrameStartBookkeeping, IkPhase, IkTimings, record_ik_time};
use bevy::platform::time::Instant;

/// Which parts of a bone's local transform a feature writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Reflect)]
pub(crate) enum Channels {
    /// The rotation (chain joints, leg bones).
    Rotation,
    /// The translation (a foot-planting rig's pelvis).
    Translation,
    /// Both (a retarget's bones).
    Both,
}

impl Channels {
    #[inline]
    fn rotation(self) -> bool {
        self != Self::Translation
    }

    #[inline]
    fn translation(self) -> bool {
        self != Self::Rotation
    }
}

/// The parts of a local transform IK writes (scale it never does).
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub(crate) struct LocalPose {
    pub rotation: Quat,
    pub translation: Vec3,
}

impl LocalPose {
    #[inline]
    pub(crate) fn of(transform: &Transform) -> Self {
        Self {
            rotation: transform.rotation,
            translation: transform.translation,
        }
    }

    /// A pose for a [`Channels::Rotation`] bone (its translation unused).
    #[inline]
    pub fn rotation(rotation: Quat) -> Self {
        Self {
            rotation,
            translation: Vec3::ZERO,
        }
    }

    /// A pose for a [`Channels::Translation`] bone (its rotation unused).
    #[inline]
    pub fn translation(translation: Vec3) -> Self {
        Self {
            rotation: Quat::IDENTITY,
            translation,
        }
    }
}

/// On a bone IK has written: the bone's local rotation and translation
/// before IK (the animated pose, or the pose it was given), and what IK
/// left in it last. Added by the IK plugins to the bones of their chains
/// and rigs when they first write them (a two-bone or CCD chain's end
/// joint too, which is written only to take the target's rotation), and
/// kept after (a bone nothing writes is merely left as it is); read it to
/// know a bone's pose before IK after the IK systems ran.
///
/// Removing it takes the bone back to its pose before IK (as removing its
/// chain does); the bone is recorded again when IK next writes it.
#[derive(Component, Clone, Copy, Debug, Reflect)]
#[reflect(Component, Debug)]
#[component(on_remove = forget_pre_ik_pose)]
pub struct PreIkPose {
    base: LocalPose,
    written: LocalPose,
}

impl PreIkPose {
    /// The bone's local rotation before IK, this frame.
    pub fn rotation(&self) -> Quat {
        self.base.rotation
    }

    /// The bone's local translation before IK, this frame.
    pub fn translation(&self) -> Vec3 {
        self.base.translation
    }

    /// The rotation to start the frame from, given the bone's one now:
    /// `None` to keep `current` (nothing rewrote it since IK did and it is
    /// the pre-IK one, or something did and it becomes the pre-IK one),
    /// else the pre-IK one. Either way it is what the bone holds now.
    #[inline]
    fn restore_rotation(&mut self, current: Quat) -> Option<Quat> {
        restore_channel(&mut self.base.rotation, &mut self.written.rotation, current)
    }

    /// [`restore_rotation`](Self::restore_rotation), for the translation.
    #[inline]
    fn restore_translation(&mut self, current: Vec3) -> Option<Vec3> {
        restore_channel(
            &mut self.base.translation,
            &mut self.written.translation,
            current,
        )
    }

    /// Notes, after the restore, what rewrote the bone since (the
    /// animation, the user) as its pre-IK pose, channel by channel. (Since
    /// the restore the bone holds its pre-IK pose or that: nothing to write
    /// back.)
    #[inline]
    fn note_rewrite(&mut self, current: &Transform) {
        if current.rotation != self.written.rotation {
            self.base.rotation = current.rotation;
        }
        if current.translation != self.written.translation {
            self.base.translation = current.translation;
        }
    }
}

/// One channel of [`PreIkPose::restore_rotation`]: its pre-IK value
/// (`base`) and what IK left in it (`written`), given its value now.
#[inline]
fn restore_channel<T: PartialEq + Copy>(base: &mut T, written: &mut T, current: T) -> Option<T> {
    if current != *written {
        *base = current;
        *written = current;
        return None;
    }
    *written = *base;
    (current != *base).then_some(*base)
}

/// Puts `transform` back to its pre-IK pose where nothing rewrote it since
/// IK did (see [`PreIkPose::restore_rotation`]), touching its change
/// detection only where a channel changes.
#[inline]
fn restore_bone(record: &mut PreIkPose, mut transform: Mut<Transform>) {
    if let Some(rotation) = record.restore_rotation(transform.rotation) {
        transform.rotation = rotation;
    }
    if let Some(translation) = record.restore_translation(transform.translation) {
        transform.translation = translation;
    }
}

/// At the start of the IK systems: what rewrote a bone since the restore
/// in `First` (the animation, the user) is its pre-IK pose (see the
/// [module](self) docs). Reads the `Transform`s only: since the restore
/// every bone holds its pre-IK pose or such a rewrite.
pub(crate) fn note_pre_ik_poses(
    mut bones: Query<(&Transform, &mut PreIkPose)>,
    mut sealed: ResMut<PosesSealed>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    sealed.0 = false;
    for_each_bone(&mut bones, |(transform, mut record)| {
        record.bypass_change_detection().note_rewrite(transform);
    });
    record_ik_time(timings, IkPhase::Bookkeeping, started);
}

/// At the start of the frame (in `First`): every bone IK wrote goes back
/// to its pre-IK pose, unless something rewrote it since (the user after
/// the IK systems), which is then its pre-IK pose. So the app's own
/// systems see and edit the pose before IK: a bone turned by a delta in
/// `Update` (`rotate_local`) turns from its pose before IK, and the turn
/// is kept, while last frame's IK is not (turned from the IK result, a
/// bone without an animation curve took IK into its pre-IK pose frame
/// after frame).
pub(crate) fn restore_pre_ik_poses(
    mut bones: Query<(&mut Transform, &mut PreIkPose)>,
    spent: Option<ResMut<FrameStartBookkeeping>>,
) {
    let started = Instant::now();
    for_each_bone(&mut bones, |(transform, mut record)| {
        restore_bone(record.bypass_change_detection(), transform);
    });
    if let Some(mut spent) = spent {
        // (Added to the frame's `IkTimings` when the IK systems start it.)
        spent.0 += started.elapsed();
    }
}

/// At the end of the IK systems: what IK left in each recorded bone, for
/// the next frame's [`restore_pre_ik_poses`] to recognise. (One pass over
/// the records here, rather than a record looked up per write.)
pub(crate) fn seal_pre_ik_poses(
    mut bones: Query<(&Transform, &mut PreIkPose)>,
    mut sealed: ResMut<PosesSealed>,
    timings: Option<ResMut<IkTimings>>,
) {
    let started = Instant::now();
    sealed.0 = true;
    for_each_bone(&mut bones, |(transform, mut record)| {
        record.bypass_change_detection().written = LocalPose::of(transform);
    });
    record_ik_time(timings, IkPhase::Bookkeeping, started);
}

/// Runs `visit` on every item of `bones` (the bones IK wrote): on all the
/// compute threads where there are enough of them to pay for the tasks (a
/// crowd's tens of thousands), in place otherwise. Each bone's record is
/// its own, so the order does not matter.
fn for_each_bone<'w, 's, D>(
    bones: &'w mut Query<'_, 's, D>,
    visit: impl Fn(D::Item<'w, 's>) + Send + Sync + Clone,
) where
    D: IterQueryData,
    D::ReadOnly: ArchetypeQueryData,
{
    /// Fewest bones per task: a pass spends a few nanoseconds on each.
    const MIN_PART: usize = 4096;
    let threads = ComputeTaskPool::try_get().map_or(1, |pool| pool.thread_num());
    if threads > 1 && bones.iter().len() >= 2 * MIN_PART {
        bones
            .par_iter_mut()
            .batching_strategy(BatchingStrategy::new().min_batch_size(MIN_PART))
            .for_each(visit);
    } else {
        bones.iter_mut().for_each(visit);
    }
}

/// Whether this frame's IK poses were sealed ([`seal_pre_ik_poses`]):
/// cleared by the restore, set by the seal. The seal is part of
/// [`IkSystems::Solve`], so a run condition an app puts on that set stops
/// it; the poses are then sealed after the set instead, or the writes of
/// the sets before it (foot planting, aims) would be taken for the
/// animation's next frame and build up.
#[derive(Resource, Default)]
pub(crate) struct PosesSealed(bool);

/// The seal did not run in [`IkSystems::Solve`] this frame.
fn not_sealed(sealed: Res<PosesSealed>) -> bool {
    !sealed.0
}

/// The last system of [`IkSystems::Solve`]: [`seal_pre_ik_poses`]. The
/// chain systems run before it; a system of yours ordered after
/// `IkSystems::Solve` runs after it, so what it writes into a bone counts
/// as the animation's, not IK's.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) struct SealPreIkPoses;

/// The set of [`note_pre_ik_poses`], first in [`IkSystems::Retarget`]: the
/// retargets write after it.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) struct NotePreIkPoses;

/// Adds the pre-IK pose restore ([`restore_pre_ik_poses`]), note
/// ([`note_pre_ik_poses`]) and seal
/// ([`seal_pre_ik_poses`]) around the IK sets, and orders them; every IK
/// feature's plugin adds it, so any of them works alone.
pub(crate) struct PoseLedgerPlugin;

impl Plugin for PoseLedgerPlugin {
    fn build(&self, app: &mut App) {
        configure_ik_sets(app);
        app.register_type::<PreIkPose>()
            .init_resource::<PosesSealed>()
            .add_systems(First, restore_pre_ik_poses)
            .add_systems(
                PostUpdate,
                (
                    // (In the first set, before its systems: a system
                    // ordered before the IK sets edits the pose IK starts
                    // from.)
                    note_pre_ik_poses
                        .after(AnimationSystems)
                        .in_set(IkSystems::Retarget)
                        .in_set(NotePreIkPoses),
                    seal_pre_ik_poses
                        .in_set(IkSystems::Solve)
                        .in_set(SealPreIkPoses),
                    seal_pre_ik_poses
                        .run_if(not_sealed)
                        .after(IkSystems::Solve)
                        .before(TransformSystems::Propagate),
                ),
            );
    }
}

/// Adds [`PoseLedgerPlugin`] unless it is there.
pub(crate) fn add_pose_ledger(app: &mut App) {
    if !app.is_plugin_added::<PoseLedgerPlugin>() {
        app.add_plugins(PoseLedgerPlugin);
    }
}

/// One bone a feature writes, and its pose as the feature found it this
/// frame (the pre-IK pose, or what the features before this one left).
#[derive(Clone, Copy, Debug, Reflect)]
pub(crate) struct BoneEntry {
    pub entity: Entity,
    channels: Channels,
    /// The bone's local pose as found this frame, in `channels`.
    found: LocalPose,
}

impl BoneEntry {
    /// The bone's rotation as found this frame (see [`take`](Self::take)).
    #[inline]
    pub fn base_rotation(&self) -> Quat {
        self.found.rotation
    }

    /// The bone's translation as found this frame.
    #[inline]
    pub fn base_translation(&self) -> Vec3 {
        self.found.translation
    }

    /// Takes the bone's `Transform` as found this frame: the pose to solve
    /// from and blend with (the pre-IK pose is restored before the IK
    /// systems run).
    #[inline]
    pub fn take(&mut self, current: &Transform) -> Transform {
        self.found = LocalPose::of(current);
        *current
    }

    /// Queues `pose` into the bone's channels: a write per channel.
    #[inline]
    fn queue(&self, pose: LocalPose, writes: &mut Vec<BoneWrite>) {
        if self.channels.rotation() {
            writes.push(BoneWrite::Rotation(self.entity, pose.rotation));
        }
        if self.channels.translation() {
            writes.push(BoneWrite::Translation(self.entity, pose.translation));
        }
    }

    /// `true` when `pose` is finite in the bone's channels.
    #[inline]
    fn is_finite(&self, pose: &LocalPose) -> bool {
        (!self.channels.rotation() || pose.rotation.is_finite())
            && (!self.channels.translation() || pose.translation.is_finite())
    }
}

/// What the write pass puts into a bone's `Transform` (one channel: 32
/// bytes, so the batches' write buffers stay small).
#[derive(Clone, Copy, Debug)]
pub(crate) enum BoneWrite {
    Rotation(Entity, Quat),
    Translation(Entity, Vec3),
    /// A feature's first write to the bone follows: give it a
    /// [`PreIkPose`] (its pose now) if it has none.
    Claim(Entity),
}

/// The bones one rig (a chain, a foot-planting rig, a retarget) writes, in
/// the order it solves them.
#[derive(Clone, Debug, Default, Reflect)]
pub(crate) struct PoseLedger {
    entries: Vec<BoneEntry>,
    /// The bones were claimed ([`BoneWrite::Claim`]) since last pushed,
    /// when [`RECORDS_REMOVED`] was this: claimed again after a record is
    /// removed (its bone would otherwise go unrecorded for good, where the
    /// rig wrote nothing on the frame of the removal).
    claimed: Option<u64>,
}

impl PoseLedger {
    #[inline]
    pub fn entries(&self) -> &[BoneEntry] {
        &self.entries
    }

    #[inline]
    pub fn entries_mut(&mut self) -> &mut [BoneEntry] {
        &mut self.entries
    }

    #[inline]
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// The bones, in order.
    pub fn entities(&self) -> impl ExactSizeIterator<Item = Entity> + Clone + '_ {
        self.entries.iter().map(|entry| entry.entity)
    }

    /// `true` when the ledger holds exactly `entities`, in that order.
    #[inline]
    pub fn holds(&self, entities: &[Entity]) -> bool {
        self.entries.len() == entities.len() && self.entities().eq(entities.iter().copied())
    }

    /// Forgets every bone (they are found again; the ones no longer
    /// written are back in their pre-IK pose next frame).
    pub fn clear(&mut self) {
        self.entries.clear();
        self.claimed = None;
    }

    /// Starts keeping `entity`, whose `Transform` is `current`.
    pub fn push(&mut self, entity: Entity, channels: Channels, current: &Transform) {
        self.entries.push(BoneEntry {
            entity,
            channels,
            found: LocalPose::of(current),
        });
        self.claimed = None;
    }

    /// Queues each bone's pose from `pose_of` (given its index and entry)
    /// into `writes`, all of them or, when any is not finite, none
    /// (`NonFiniteResult`); the first time, after a claim of each bone.
    #[inline]
    pub fn queue_with(
        &mut self,
        writes: &mut Vec<BoneWrite>,
        mut pose_of: impl FnMut(usize, &BoneEntry) -> LocalPose,
    ) -> Result<(), IkProblem> {
        self.queue_where(writes, |index, entry| Some(pose_of(index, entry)))
    }

    /// [`queue_with`](Self::queue_with), where `pose_of` gives `None` for a
    /// bone to leave as it was found (nothing queued for it).
    #[inline]
    pub fn queue_where(
        &mut self,
        writes: &mut Vec<BoneWrite>,
        mut pose_of: impl FnMut(usize, &BoneEntry) -> Option<LocalPose>,
    ) -> Result<(), IkProblem> {
        let queued = writes.len();
        let removed = RECORDS_REMOVED.load(Ordering::Relaxed);
        if self.claimed != Some(removed) {
            writes.extend(self.entities().map(BoneWrite::Claim));
        }
        for (index, entry) in self.entries.iter().enumerate() {
            let Some(pose) = pose_of(index, entry) else {
                continue;
            };
            if !entry.is_finite(&pose) {
                writes.truncate(queued);
                return Err(IkProblem::NonFiniteResult);
            }
            entry.queue(pose, writes);
        }
        self.claimed = Some(removed);
        Ok(())
    }
}

/// Runs `queue`, which queues the poses of several ledgers of one rig
/// (`ledgers`) into `writes`, as one: when it fails, none of their poses
/// or claims stay queued, and each ledger claims its bones again next
/// time if it had not before.
pub(crate) fn queue_together<const N: usize>(
    mut ledgers: [&mut PoseLedger; N],
    writes: &mut Vec<BoneWrite>,
    queue: impl FnOnce(&mut [&mut PoseLedger; N], &mut Vec<BoneWrite>) -> Result<(), IkProblem>,
) -> Result<(), IkProblem> {
    let queued = writes.len();
    let claimed = ledgers.each_ref().map(|ledger| ledger.claimed);
    let result = queue(&mut ledgers, writes);
    if result.is_err() {
        writes.truncate(queued);
        for (ledger, claimed) in ledgers.iter_mut().zip(claimed) {
            ledger.claimed = claimed;
        }
    }
    result
}

/// A chain's `weight` as its blend uses it: clamped to 0 to 1, and 0 (the
/// animation) when not finite.
#[inline]
pub(crate) fn blend_weight(weight: f32) -> f32 {
    if weight.is_finite() {
        weight.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// A joint's solved local rotation blended with its pre-IK one by `weight`
/// (in 0 to 1): `base` at 0, `solved` at 1.
#[inline]
pub(crate) fn blend_rotation(base: Quat, solved: Quat, weight: f32) -> Quat {
    if weight <= 0.0 {
        base
    } else if weight >= 1.0 {
        solved
    } else {
        base.slerp(solved, weight).normalize()
    }
}

/// The hierarchy, and the write pass into it: what an IK system that
/// writes bones takes.
#[derive(SystemParam)]
pub(crate) struct PoseWriter<'w, 's> {
    pub hierarchy: IkHierarchy<'w, 's>,
    /// Which bones have a record.
    records: Query<'w, 's, (), With<PreIkPose>>,
    /// To give a bone claimed for the first time its record.
    commands: Commands<'w, 's>,
    /// [`RECORDS_REMOVED`] as this system last saw it, and the run in
    /// which it saw it change (whose write passes claim every bone).
    seen_removed: Local<'s, (u64, Option<Tick>)>,
    ticks: SystemChangeTick,
}

impl PoseWriter<'_, '_> {
    /// The write pass: the queued writes go into the `Transform`s, in
    /// order (change detection is touched only where a value changes); a
    /// bone claimed that has no [`PreIkPose`] gets one, its pose before
    /// the feature's first write being its pre-IK pose. (In a run after
    /// records were removed, every bone written is claimed: its ledger
    /// claimed it long ago.)
    pub fn write(&mut self, writes: impl Iterator<Item = BoneWrite>) {
        let reclaim = self.reclaim_this_run();
        for write in writes {
            match write {
                BoneWrite::Rotation(entity, rotation) => {
                    if reclaim {
                        self.claim(entity);
                    }
                    if let Ok(mut transform) = self.hierarchy.transforms.get_mut(entity)
                        && transform.rotation != rotation
                    {
                        transform.rotation = rotation;
                    }
                }
                BoneWrite::Translation(entity, translation) => {
                    if reclaim {
                        self.claim(entity);
                    }
                    if let Ok(mut transform) = self.hierarchy.transforms.get_mut(entity)
                        && transform.translation != translation
                    {
                        transform.translation = translation;
                    }
                }
                BoneWrite::Claim(entity) => self.claim(entity),
            }
        }
    }

    /// Gives `entity` a record unless it has one: its pose now is its
    /// pre-IK pose.
    fn claim(&mut self, entity: Entity) {
        if !self.records.contains(entity)
            && let Ok(transform) = self.hierarchy.transforms.get(entity)
        {
            let pose = LocalPose::of(transform);
            // `if_new`: another feature, or another rig in this pass, may
            // have claimed it first; its record holds.
            self.commands.entity(entity).try_insert_if_new(PreIkPose {
                base: pose,
                written: pose,
            });
        }
    }

    /// Whether records were removed (or their bones despawned) since this
    /// system last looked, in this run or before: then every write pass
    /// of this run claims the bones it writes.
    fn reclaim_this_run(&mut self) -> bool {
        let removed = RECORDS_REMOVED.load(Ordering::Relaxed);
        let (seen, run) = &mut *self.seen_removed;
        if removed != *seen {
            *seen = removed;
            *run = Some(self.ticks.this_run());
        }
        *run == Some(self.ticks.this_run())
    }
}

/// The `on_remove` hook of [`PreIkPose`]: the bone goes back to its pose
/// before IK (nothing else would: it has no record), and the write passes
/// are told to claim their bones again (their ledgers claimed them long
/// ago), so the bone is recorded again when IK next writes it.
fn forget_pre_ik_pose(mut world: DeferredWorld, context: HookContext) {
    let Some(mut record) = world.get::<PreIkPose>(context.entity).copied() else {
        return;
    };
    if let Some(transform) = world.get_mut::<Transform>(context.entity) {
        restore_bone(&mut record, transform);
    }
    RECORDS_REMOVED.fetch_add(1, Ordering::Relaxed);
}

/// How many [`PreIkPose`] records were removed (counted by their
/// `on_remove` hook), in any world of the process: a ledger that claimed
/// its bones before the latest removal claims them again when it next
/// writes, and in the run that sees a removal every write pass claims the
/// bones it writes (a removal may fall between a ledger's queue and the
/// write). A claim of a bone that has its record does nothing, so another
/// world's removals cost a lookup a bone, once.
static RECORDS_REMOVED: AtomicU64 = AtomicU64::new(0);

#[cfg(test)]
mod tests {
    use super::*;

    fn ledger_of(index: u32) -> PoseLedger {
        let mut ledger = PoseLedger::default();
        let entity = Entity::from_raw_u32(index).expect("a valid index");
        ledger.push(entity, Channels::Rotation, &Transform::IDENTITY);
        ledger
    }

    #[test]
    fn ledgers_queued_together_queue_nothing_when_the_last_is_not_finite() {
        let (mut legs, mut hocks) = (ledger_of(1), ledger_of(2));
        let mut writes = vec![BoneWrite::Claim(Entity::PLACEHOLDER)];
        let result = queue_together(
            [&mut legs, &mut hocks],
            &mut writes,
            |[legs, hocks], writes| {
                legs.queue_with(writes, |_, _| {
                    LocalPose::rotation(Quat::from_rotation_x(0.5))
                })?;
                hocks.queue_with(writes, |_, _| {
                    LocalPose::rotation(Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0))
                })
            },
        );
        assert_eq!(result, Err(IkProblem::NonFiniteResult));
        // Only what was queued before (another rig's) is left.
        assert!(
            matches!(writes.as_slice(), [BoneWrite::Claim(other)] if *other == Entity::PLACEHOLDER)
        );
        // The bones that were not written are claimed when they first are.
        assert!(legs.claimed.is_none() && hocks.claimed.is_none());

        let result = queue_together(
            [&mut legs, &mut hocks],
            &mut writes,
            |[legs, hocks], writes| {
                legs.queue_with(writes, |_, _| LocalPose::rotation(Quat::IDENTITY))?;
                hocks.queue_with(writes, |_, _| LocalPose::rotation(Quat::IDENTITY))
            },
        );
        assert_eq!(result, Ok(()));
        let claims = writes
            .iter()
            .filter(|write| matches!(write, BoneWrite::Claim(_)))
            .count();
        assert_eq!((writes.len(), claims), (5, 3));
    }

    fn turned(angle: f32) -> Transform {
        Transform::from_rotation(Quat::from_rotation_x(angle))
    }

    /// A crowd's bones, as many as the passes share out over the compute
    /// threads: the restore, the note and the seal reach every one.
    #[test]
    fn the_passes_reach_every_bone_of_a_crowd_on_two_threads() {
        use bevy::ecs::system::RunSystemOnce;
        use bevy::ecs::world::World;
        use bevy::tasks::TaskPoolBuilder;
        let pool = ComputeTaskPool::get_or_init(|| TaskPoolBuilder::new().num_threads(2).build());
        assert!(pool.thread_num() >= 2);
        let mut world = World::new();
        world.init_resource::<PosesSealed>();
        // IK left 0.5 in every bone; its pose before IK is 0.1.
        let count = 20_000;
        world.spawn_batch((0..count).map(|_| {
            (
                turned(0.5),
                PreIkPose {
                    base: LocalPose::of(&turned(0.1)),
                    written: LocalPose::of(&turned(0.5)),
                },
            )
        }));
        let all_hold = |world: &mut World, angle: f32| {
            let mut bones = world.query::<&Transform>();
            bones
                .iter(world)
                .filter(|bone| bone.rotation == turned(angle).rotation)
                .count()
        };
        world.run_system_once(restore_pre_ik_poses).unwrap();
        assert_eq!(all_hold(&mut world, 0.1), count, "restored");
        // The animation turns every bone to 0.2, then IK to 0.7.
        for mut bone in world.query::<&mut Transform>().iter_mut(&mut world) {
            *bone = turned(0.2);
        }
        world.run_system_once(note_pre_ik_poses).unwrap();
        for mut bone in world.query::<&mut Transform>().iter_mut(&mut world) {
            *bone = turned(0.7);
        }
        world.run_system_once(seal_pre_ik_poses).unwrap();
        let mut records = world.query::<&PreIkPose>();
        let sealed = records
            .iter(&world)
            .filter(|record| {
                record.rotation() == turned(0.2).rotation
                    && record.written.rotation == turned(0.7).rotation
            })
            .count();
        assert_eq!(sealed, count, "noted and sealed");
    }

    /// A bone without an animation curve, frame after frame: restored in
    /// `First`, noted, written by IK and sealed.
    #[test]
    fn a_bone_nothing_else_writes_goes_back_to_its_pose_before_ik() {
        let mut record = PreIkPose {
            base: LocalPose::of(&turned(0.1)),
            written: LocalPose::of(&turned(0.1)),
        };
        let mut bone = turned(0.1);
        for frame in 0..3 {
            if let Some(rotation) = record.restore_rotation(bone.rotation) {
                bone.rotation = rotation;
            }
            assert_eq!(record.restore_translation(bone.translation), None);
            assert_eq!(bone.rotation, turned(0.1).rotation, "frame {frame}");
            record.note_rewrite(&bone);
            bone.rotation = turned(0.5).rotation;
            record.written = LocalPose::of(&bone);
            assert_eq!(record.rotation(), turned(0.1).rotation, "frame {frame}");
        }
    }

    /// What the animation writes before IK, or the user after it, is the
    /// pre-IK pose.
    #[test]
    fn a_bone_rewritten_before_or_after_ik_takes_that_as_its_pose_before_ik() {
        let mut record = PreIkPose {
            base: LocalPose::of(&turned(0.1)),
            written: LocalPose::of(&turned(0.5)),
        };
        // The user wrote 0.3 after IK's 0.5: kept, as the pre-IK pose.
        let mut bone = turned(0.3);
        assert_eq!(record.restore_rotation(bone.rotation), None);
        assert_eq!(record.rotation(), turned(0.3).rotation);
        // The animation writes 0.2 (and a translation) before IK.
        bone.rotation = turned(0.2).rotation;
        bone.translation = Vec3::X;
        record.note_rewrite(&bone);
        assert_eq!(
            (record.rotation(), record.translation()),
            (turned(0.2).rotation, Vec3::X)
        );
    }
}
