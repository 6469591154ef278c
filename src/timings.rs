//! How long the IK systems took this frame, for tuning panels and
//! benchmarks: four time stamps per frame around the [`IkSystems`] sets.

use bevy::ecs::resource::Resource;
use bevy::ecs::system::ResMut;
use bevy::platform::time::Instant;
use core::time::Duration;

#[cfg(doc)]
use crate::IkSystems;

/// Wall-clock time spent in each [`IkSystems`] set in the last frame
/// (from the first of its systems starting to the last one ending).
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct IkTimings {
    /// [`IkSystems::Retarget`].
    pub retarget: Duration,
    /// [`IkSystems::FootPlanting`].
    pub foot_planting: Duration,
    /// [`IkSystems::Solve`] (every `TwoBoneIk` and `CcdIk` chain).
    pub solve: Duration,
    last_stamp: Option<Instant>,
}

impl IkTimings {
    /// All IK work of the frame.
    pub fn total(&self) -> Duration {
        self.retarget + self.foot_planting + self.solve
    }
}

/// Before [`IkSystems::Retarget`].
pub(crate) fn start_ik_clock(mut timings: ResMut<IkTimings>) {
    timings.last_stamp = Some(Instant::now());
}

/// After each set: `PHASE` 0, 1, 2 for retarget, foot planting, solve.
pub(crate) fn stamp_ik_clock<const PHASE: usize>(mut timings: ResMut<IkTimings>) {
    let now = Instant::now();
    let spent = timings
        .last_stamp
        .map_or(Duration::ZERO, |start| now.saturating_duration_since(start));
    timings.last_stamp = Some(now);
    match PHASE {
        0 => timings.retarget = spent,
        1 => timings.foot_planting = spent,
        _ => timings.solve = spent,
    }
}
