//! Baking a live retarget into an `AnimationClip` for the target, to be
//! played by an ordinary `AnimationPlayer` afterwards.

use bevy::animation::{AnimationClip, AnimationTargetId};
use bevy::ecs::component::Component;
use bevy::log::warn;
use bevy::prelude::{ReflectComponent, ReflectDefault};
use bevy::reflect::Reflect;
use bevy::transform::components::Transform;

use crate::bone_keys::add_bone_keys;

/// Put next to a [`Retarget`](super::Retarget): every frame the retarget
/// writes, the target's local transforms are recorded with the time since
/// the first recorded frame. [`RetargetRecorder::bake`] turns them into a
/// clip. By default it records until it is removed (baking reads what
/// it has so far and does not stop it); a frame the retarget writes
/// nothing (off, or stopped by a problem) has the recording start again
/// at the next it writes, with a warning;
/// [`RetargetRecorder::one_loop`] records exactly one loop of the source's
/// clip, so the baked clip loops without a jump.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::retarget::RetargetRecorder;
/// # let walk = AnimationClip::default();
/// // The source plays `walk` on repeat: bake one cycle of it.
/// let recorder = RetargetRecorder::one_loop(walk.duration());
/// # assert!(!recorder.is_finished());
/// ```
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component, Default)]
pub struct RetargetRecorder {
    /// How long it records.
    pub length: RecordLength,
    pub(crate) finished: bool,
    pub(crate) start: Option<f32>,
    pub(crate) times: Vec<f32>,
    pub(crate) frames: Vec<Vec<Transform>>,
    /// The animation target id of each target bone (none: the bone has no
    /// `AnimationTargetId`), and what the retarget writes of it.
    pub(crate) targets: Vec<(Option<AnimationTargetId>, Keyed)>,
    /// Which reading of the target's bones `targets` and the frames are of
    /// (see `RetargetState`).
    pub(crate) reading: u32,
    /// The retarget wrote nothing on a frame since the recording began
    /// (off, or stopped by a problem): what follows does not continue it.
    pub(crate) interrupted: bool,
}

/// What the retarget writes of a target bone, and so what a baked clip
/// keys of it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
pub(crate) enum Keyed {
    /// Nothing: the bone keeps its own pose.
    #[default]
    Nothing,
    /// Its rotation: a mapped humanoid bone.
    Rotation,
    /// Its rotation and translation: the hips, and a bone carried along
    /// with a limb's end (a Blender rig's foot control bone).
    RotationAndTranslation,
}

/// How long a [`RetargetRecorder`] records.
#[derive(Clone, Copy, Debug, Default, PartialEq, Reflect)]
pub enum RecordLength {
    /// Until it is removed (a [`bake`](RetargetRecorder::bake) does not
    /// stop it).
    #[default]
    Unbounded,
    /// Frames up to this many seconds after the first (the last at or
    /// after it), then no more.
    Duration(f32),
    /// One loop of a clip of this many seconds, played on repeat by the
    /// source: the frames before it, then a last key at exactly this time
    /// with the first frame's pose (where the loop is again), so the baked
    /// clip loops without a jump.
    Loop(f32),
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
    /// The recorder's length (seconds) is no time to record for: zero,
    /// negative or not a number (nothing was recorded).
    BadLength(f32),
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
            Self::BadLength(seconds) => write!(
                f,
                "the recorder's length, {seconds} s, is no time to record for (a clip's duration read before the clip loaded is 0)"
            ),
        }
    }
}

impl std::error::Error for BakeError {}

impl RetargetRecorder {
    /// Records for `seconds` (see [`RecordLength::Duration`]).
    pub fn for_duration(seconds: f32) -> Self {
        Self {
            length: RecordLength::Duration(seconds),
            ..Self::default()
        }
    }

    /// Records one loop of a clip of `period` seconds that the source plays
    /// on repeat (see [`RecordLength::Loop`]).
    pub fn one_loop(period: f32) -> Self {
        Self {
            length: RecordLength::Loop(period),
            ..Self::default()
        }
    }

    /// `true` once a recording of a set length is complete.
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// Each recorded frame: the target's local transforms, in skeleton
    /// order.
    pub fn frames(&self) -> &[Vec<Transform>] {
        &self.frames
    }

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

    /// Forgets the recording (its length stays).
    pub fn clear(&mut self) {
        *self = Self {
            length: self.length,
            ..Self::default()
        };
    }

    /// A frame went by since the last one recorded (`now` and this frame's
    /// `dt`, seconds) with nothing recorded: the retarget was taken off and
    /// put back, or its systems did not run.
    pub(crate) fn missed_a_frame(&self, now: f32, dt: f32) -> bool {
        match (self.start, self.times.last()) {
            (Some(start), Some(last)) => dt > 0.0 && now - (start + last) > 1.5 * dt,
            _ => false,
        }
    }

    /// The length is no time to record for.
    pub(crate) fn has_bad_length(&self) -> bool {
        self.bad_length().is_some()
    }

    /// The length, where it is no time to record for.
    fn bad_length(&self) -> Option<f32> {
        match self.length {
            RecordLength::Loop(seconds) | RecordLength::Duration(seconds)
                if !(seconds > 0.0 && seconds.is_finite()) =>
            {
                Some(seconds)
            }
            _ => None,
        }
    }

    pub(crate) fn record(&mut self, now: f32, locals: &[Transform]) {
        if self.finished || self.bad_length().is_some() {
            return;
        }
        let start = *self.start.get_or_insert(now);
        let time = now - start;
        if self.times.last().is_some_and(|last| time <= *last) {
            return;
        }
        match self.length {
            RecordLength::Loop(period) if time >= period && !self.frames.is_empty() => {
                // The loop closes: at `period` the clip is where it started.
                self.warn_if_loop_is_open(period, time, locals);
                let first = self.frames[0].clone();
                self.times.push(period);
                self.frames.push(first);
                self.finished = true;
                return;
            }
            RecordLength::Duration(seconds) if time >= seconds => self.finished = true,
            _ => {}
        }
        self.times.push(time);
        self.frames.push(locals.to_vec());
    }

    /// Warns when the pose the loop comes back to at `period` (between the
    /// last frame and `locals`, recorded at `time`) is not the first
    /// frame's, by more than the last frame step: the recording did not
    /// start in the clip (the source's player had not sampled it yet).
    fn warn_if_loop_is_open(&self, period: f32, time: f32, locals: &[Transform]) {
        let (Some(last), Some(&last_time)) = (self.frames.last(), self.times.last()) else {
            return;
        };
        let share = ((period - last_time) / (time - last_time)).clamp(0.0, 1.0);
        let mut step = 0.0f32;
        let mut mismatch = 0.0f32;
        for ((before, after), first) in last.iter().zip(locals).zip(&self.frames[0]) {
            let at_period = before.translation.lerp(after.translation, share);
            let turned = before.rotation.slerp(after.rotation, share);
            step = step
                .max(before.translation.distance(after.translation))
                .max(before.rotation.angle_between(after.rotation));
            mismatch = mismatch
                .max(at_period.distance(first.translation))
                .max(turned.angle_between(first.rotation));
        }
        if mismatch > 2.0 * step + 1e-4 {
            warn!(
                "bevy_ik_rig: RetargetRecorder: after one loop ({period} s) the pose is {mismatch:.4} (m or rad) from the first recorded frame, so the baked clip will jump where it loops: add the recorder once the source's clip is playing (a frame after its AnimationPlayer starts), and give it the clip's own duration"
            );
        }
    }

    /// The recording as a clip: a rotation curve for every mapped target
    /// bone, and a translation curve too for the hips and for each bone
    /// carried along with a limb's end, keyed at the recorded times; both
    /// for a bone the retarget holds at its rest (bind) pose where that is
    /// not the bone's own pose, so the clip on a fresh copy of the
    /// character poses it as the live retarget did.
    pub fn bake(&self) -> Result<AnimationClip, BakeError> {
        if let Some(seconds) = self.bad_length() {
            return Err(BakeError::BadLength(seconds));
        }
        if self.frames.len() < 2 {
            return Err(BakeError::TooShort);
        }
        let missing: Vec<usize> = self
            .targets
            .iter()
            .enumerate()
            .filter(|(_, (id, keyed))| *keyed != Keyed::Nothing && id.is_none())
            .map(|(index, _)| index)
            .collect();
        if !missing.is_empty() {
            return Err(BakeError::NoTargetId(missing));
        }
        if self.frames.windows(2).all(|pair| pair[0] == pair[1]) {
            return Err(BakeError::NoMotion);
        }
        let mut clip = AnimationClip::default();
        for (index, (id, keyed)) in self.targets.iter().enumerate() {
            let Some(id) = id.filter(|_| *keyed != Keyed::Nothing) else {
                continue;
            };
            let keys = self
                .times
                .iter()
                .zip(&self.frames)
                // (Every frame has every bone: a recording follows one
                // reading of the target.)
                .filter_map(|(t, frame)| Some((*t, *frame.get(index)?)));
            add_bone_keys(&mut clip, id, keys, *keyed == Keyed::RotationAndTranslation);
        }
        Ok(clip)
    }

    pub(crate) fn set_targets(
        &mut self,
        targets: Vec<(Option<AnimationTargetId>, Keyed)>,
        reading: u32,
    ) {
        self.targets = targets;
        self.reading = reading;
    }

    /// The recording is of the target's bones as read at `reading`, or of
    /// nothing yet.
    pub(crate) fn follows(&self, reading: u32) -> bool {
        self.targets.is_empty() || self.reading == reading
    }
}
