//! The pose ledger: for every bone an IK feature writes (a chain's joints,
//! a foot-planting rig's pelvis and legs, a retarget's target bones), the
//! bone's pre-IK value and what IK wrote, and the one way those writes are
//! queued and made.
//!
//! Every frame a feature takes each bone's pre-IK local transform
//! ([`BoneEntry::pre_ik`]): the `Transform` as the animation left it, or,
//! when nothing rewrote it since IK did, the value before that write, so IK
//! never builds up on bones without curves. It solves from that, then
//! queues its result into a write buffer ([`PoseLedger::queue_with`]: all
//! of it or, when any value is not finite, none of it), its pre-IK pose
//! ([`PoseLedger::queue_base`]: disabled, weight 0, a failed solve) or, for
//! bones it lets go of, the pose it found them in
//! ([`PoseLedger::queue_restore`]). One write pass ([`write_bones`]) puts
//! the buffers into the `Transform`s.

use bevy::ecs::component::{Component, Mutable};
use bevy::ecs::entity::Entity;
use bevy::ecs::lifecycle::Remove;
use bevy::ecs::observer::On;
use bevy::ecs::system::Query;
use bevy::math::{Quat, Vec3};
use bevy::reflect::Reflect;
use bevy::transform::components::Transform;

use crate::hierarchy::IkHierarchy;
use crate::problem::IkProblem;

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
    fn of(transform: &Transform) -> Self {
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

/// One bone a feature writes: what its pose was before IK and what IK
/// wrote last, so the next frame can tell an animation update from IK's own
/// write.
#[derive(Clone, Copy, Debug, Reflect)]
pub(crate) struct BoneEntry {
    pub entity: Entity,
    channels: Channels,
    /// The bone's local pose before IK (the animated pose), in `channels`.
    base: LocalPose,
    /// What IK wrote last, in `channels`.
    written: LocalPose,
}

impl BoneEntry {
    /// The bone's pre-IK rotation (see [`pre_ik`](Self::pre_ik)).
    #[inline]
    pub fn base_rotation(&self) -> Quat {
        self.base.rotation
    }

    /// The bone's pre-IK translation.
    #[inline]
    pub fn base_translation(&self) -> Vec3 {
        self.base.translation
    }

    /// The bone's pre-IK local transform, given its `Transform` now: in
    /// each channel IK writes, `current` when something else (the
    /// animation, the user) wrote it since IK did, which then becomes the
    /// new base; else the base, the value before IK's last write. The
    /// channels IK does not write are `current`'s.
    #[inline]
    pub fn pre_ik(&mut self, current: &Transform) -> Transform {
        let mut local = *current;
        if self.channels.rotation() {
            local.rotation = pre_ik_value(
                current.rotation,
                &mut self.base.rotation,
                self.written.rotation,
            );
        }
        if self.channels.translation() {
            local.translation = pre_ik_value(
                current.translation,
                &mut self.base.translation,
                self.written.translation,
            );
        }
        local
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

/// The pre-IK value of a property IK writes every frame: `current` when
/// something else wrote it since IK did (`current != written`), which then
/// becomes the new `base`; else `base`. Solving from this every frame is
/// what keeps IK from building up on bones without animation curves.
#[inline]
fn pre_ik_value<T: PartialEq + Copy>(current: T, base: &mut T, written: T) -> T {
    if current != written {
        *base = current;
    }
    *base
}

/// What the write pass puts into a bone's `Transform` (one channel: 32
/// bytes, so the batches' write buffers stay small).
#[derive(Clone, Copy, Debug)]
pub(crate) enum BoneWrite {
    Rotation(Entity, Quat),
    Translation(Entity, Vec3),
}

/// The bones one rig (a chain, a foot-planting rig, a retarget) writes, in
/// the order it solves them.
#[derive(Clone, Debug, Default, Reflect)]
pub(crate) struct PoseLedger {
    entries: Vec<BoneEntry>,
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

    /// Forgets every bone (after [`queue_restore`](Self::queue_restore),
    /// when they are let go of).
    pub fn clear(&mut self) {
        self.entries.clear();
    }

    /// Starts keeping `entity`, whose `Transform` is `current` (its pose
    /// now is its pre-IK pose).
    pub fn push(&mut self, entity: Entity, channels: Channels, current: &Transform) {
        let pose = LocalPose::of(current);
        self.entries.push(BoneEntry {
            entity,
            channels,
            base: pose,
            written: pose,
        });
    }

    /// Queues each bone's pose from `pose_of` (given its index and entry)
    /// into `writes`, all of them or, when any is not finite, none
    /// (`NonFiniteResult`).
    #[inline]
    pub fn queue_with(
        &mut self,
        writes: &mut Vec<BoneWrite>,
        mut pose_of: impl FnMut(usize, &BoneEntry) -> LocalPose,
    ) -> Result<(), IkProblem> {
        let queued = writes.len();
        for (index, entry) in self.entries.iter().enumerate() {
            let pose = pose_of(index, entry);
            if !entry.is_finite(&pose) {
                writes.truncate(queued);
                return Err(IkProblem::NonFiniteResult);
            }
            entry.queue(pose, writes);
        }
        // All of it is queued: remember it as written (read back from the
        // writes, a channel each, in order).
        let mut queued = writes[queued..].iter();
        for entry in &mut self.entries {
            let mut pose = entry.written;
            if entry.channels.rotation()
                && let Some(BoneWrite::Rotation(_, rotation)) = queued.next()
            {
                pose.rotation = *rotation;
            }
            if entry.channels.translation()
                && let Some(BoneWrite::Translation(_, translation)) = queued.next()
            {
                pose.translation = *translation;
            }
            entry.written = pose;
        }
        Ok(())
    }

    /// Queues every bone's pre-IK pose (a rig that is off, or whose solve
    /// failed), as last taken by [`BoneEntry::pre_ik`].
    pub fn queue_base(&mut self, writes: &mut Vec<BoneWrite>) {
        for entry in &mut self.entries {
            entry.queue(entry.base, writes);
            entry.written = entry.base;
        }
    }

    /// Queues the pre-IK pose of every bone IK wrote to and nothing else
    /// wrote since (a bone something else wrote keeps that): what a rig
    /// gives back when it lets go of its bones.
    pub fn queue_restore(&mut self, transforms: &Query<&Transform>, writes: &mut Vec<BoneWrite>) {
        for entry in &mut self.entries {
            let Ok(current) = transforms.get(entry.entity) else {
                continue;
            };
            let current = LocalPose::of(current);
            let mut restored = entry.written;
            if entry.channels.rotation() && current.rotation == entry.written.rotation {
                writes.push(BoneWrite::Rotation(entry.entity, entry.base.rotation));
                restored.rotation = entry.base.rotation;
            }
            if entry.channels.translation() && current.translation == entry.written.translation {
                writes.push(BoneWrite::Translation(entry.entity, entry.base.translation));
                restored.translation = entry.base.translation;
            }
            entry.written = restored;
        }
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

/// The write pass: the queued writes go into the `Transform`s, in order;
/// change detection is touched only where a value changes.
pub(crate) fn write_bones(writes: impl Iterator<Item = BoneWrite>, hierarchy: &mut IkHierarchy) {
    for write in writes {
        match write {
            BoneWrite::Rotation(entity, rotation) => {
                if let Ok(mut transform) = hierarchy.transforms.get_mut(entity)
                    && transform.rotation != rotation
                {
                    transform.rotation = rotation;
                }
            }
            BoneWrite::Translation(entity, translation) => {
                if let Ok(mut transform) = hierarchy.transforms.get_mut(entity)
                    && transform.translation != translation
                {
                    transform.translation = translation;
                }
            }
        }
    }
}

/// A component that keeps the ledger of the bones its rig writes (a
/// chain's, a foot-planting rig's or a retarget's state).
pub(crate) trait LedgerOwner: Component<Mutability = Mutable> {
    fn ledger_mut(&mut self) -> &mut PoseLedger;
}

/// When a rig's component `C` goes (removed, or its entity despawned),
/// gives its bones, as kept by its state `S`, back the pose IK found them
/// in, so nothing stays bent by a rig that no longer exists.
pub(crate) fn release_removed<C: Component, S: LedgerOwner>(
    remove: On<Remove, C>,
    mut states: Query<&mut S>,
    mut hierarchy: IkHierarchy,
) {
    if let Ok(mut state) = states.get_mut(remove.entity) {
        let ledger = state.ledger_mut();
        let mut writes = Vec::new();
        ledger.queue_restore(&hierarchy.reader().transforms, &mut writes);
        ledger.clear();
        write_bones(writes.into_iter(), &mut hierarchy);
    }
}
