//! Baking a live retarget into an `AnimationClip` for the target, to be
//! played by an ordinary `AnimationPlayer` afterwards.

use bevy::animation::{AnimationClip, AnimationTargetId};
use bevy::ecs::component::Component;
use bevy::prelude::{ReflectComponent, ReflectDefault};
use bevy::reflect::Reflect;
use bevy::transform::components::Transform;

use crate::bone_keys::add_bone_keys;

/// Put next to a [`Retarget`](super::Retarget): every frame the retarget
/// writes, the target's local transforms are recorded with the time since
/// the first recorded frame. [`RetargetRecorder::bake`] turns them into a
/// clip.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component, Default)]
pub struct RetargetRecorder {
    pub(crate) start: Option<f32>,
    pub(crate) times: Vec<f32>,
    pub(crate) frames: Vec<Vec<Transform>>,
    /// The animation target id of each target bone (none: the bone has no
    /// `AnimationTargetId`), and whether it is a mapped humanoid bone.
    pub(crate) targets: Vec<(Option<AnimationTargetId>, bool)>,
    pub(crate) hips: Option<usize>,
}

/// Why a recording could not be baked.
#[derive(Clone, Debug, PartialEq)]
pub enum BakeError {
    /// Fewer than two frames were recorded.
    TooShort,
    /// A mapped bone of the target has no `AnimationTargetId` (names
    /// listed by index): give the target animation targets, as Bevy's glTF
    /// loader does for files with clips.
    NoTargetId(Vec<usize>),
    /// The recorded pose never changed: the source's clip has no channels
    /// for the mapped bones, or was not playing.
    NoMotion,
}

impl core::fmt::Display for BakeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::TooShort => write!(f, "fewer than two frames were recorded"),
            Self::NoTargetId(bones) => write!(
                f,
                "target bones {bones:?} (in skeleton order) have no AnimationTargetId"
            ),
            Self::NoMotion => write!(
                f,
                "the recorded pose never changed: does the source's clip animate the mapped bones, and was it playing?"
            ),
        }
    }
}

impl std::error::Error for BakeError {}

impl RetargetRecorder {
    /// The recorded times, seconds from the first recorded frame.
    pub fn times(&self) -> &[f32] {
        &self.times
    }

    /// Frames recorded so far.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// `true` before the first recorded frame.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Forgets the recording.
    pub fn clear(&mut self) {
        *self = Self::default();
    }

    pub(crate) fn record(&mut self, now: f32, locals: &[Transform]) {
        let start = *self.start.get_or_insert(now);
        let time = now - start;
        if self.times.last().is_some_and(|last| time <= *last) {
            return;
        }
        self.times.push(time);
        self.frames.push(locals.to_vec());
    }

    /// The recording as a clip: a rotation curve for every mapped target
    /// bone and a translation curve for the hips, keyed at the recorded
    /// times.
    pub fn bake(&self) -> Result<AnimationClip, BakeError> {
        if self.frames.len() < 2 {
            return Err(BakeError::TooShort);
        }
        let missing: Vec<usize> = self
            .targets
            .iter()
            .enumerate()
            .filter(|(_, (id, mapped))| *mapped && id.is_none())
            .map(|(index, _)| index)
            .collect();
        if !missing.is_empty() {
            return Err(BakeError::NoTargetId(missing));
        }
        if self.frames.windows(2).all(|pair| pair[0] == pair[1]) {
            return Err(BakeError::NoMotion);
        }
        let mut clip = AnimationClip::default();
        for (index, (id, mapped)) in self.targets.iter().enumerate() {
            let (Some(id), true) = (id, mapped) else {
                continue;
            };
            let keys = self
                .times
                .iter()
                .zip(&self.frames)
                .map(|(t, frame)| (*t, frame[index]));
            add_bone_keys(&mut clip, *id, keys, Some(index) == self.hips);
        }
        Ok(clip)
    }

    pub(crate) fn set_targets(
        &mut self,
        targets: Vec<(Option<AnimationTargetId>, bool)>,
        hips: Option<usize>,
    ) {
        self.targets = targets;
        self.hips = hips;
    }
}
