//! How long the IK systems took this frame, for tuning panels and
//! benchmarks: each IK system adds the time it ran to [`IkTimings`].

use bevy::ecs::resource::Resource;
use bevy::ecs::system::ResMut;
use bevy::platform::time::Instant;
use bevy::prelude::ReflectDefault;
use core::time::Duration;

use bevy::prelude::ReflectResource;
use bevy::reflect::Reflect;

#[cfg(doc)]
use crate::schedule::IkSystems;

/// Time spent in the systems of each [`IkSystems`] set in the last frame,
/// and in the bookkeeping around them.
#[derive(Resource, Reflect, Clone, Copy, Debug, Default, PartialEq)]
#[reflect(Resource, Default)]
pub struct IkTimings {
    /// [`IkSystems::Retarget`].
    pub retarget: Duration,
    /// [`IkSystems::FootPlanting`].
    pub foot_planting: Duration,
    /// [`IkSystems::Aim`] (every `AimIk` chain).
    pub aim: Duration,
    /// [`IkSystems::Solve`] (every `TwoBoneIk` and `CcdIk` chain).
    pub solve: Duration,
    /// The bookkeeping around the solves: the restores of the bones IK
    /// wrote to their pre-IK pose (at the start of the frame and of the IK
    /// systems), the seal that notes what IK wrote, and measuring again
    /// the chains and legs that another chain or rig moved.
    pub bookkeeping: Duration,
}

impl IkTimings {
    /// All IK work of the frame.
    pub fn total(&self) -> Duration {
        self.retarget + self.foot_planting + self.aim + self.solve + self.bookkeeping
    }
}

/// Which [`IkTimings`] field a system's time goes to.
#[derive(Clone, Copy, Debug)]
pub(crate) enum IkPhase {
    Retarget,
    FootPlanting,
    Aim,
    Solve,
    Bookkeeping,
}

/// Adds the time since `started` to `phase` (nothing without the resource).
pub(crate) fn record_ik_time(timings: Option<ResMut<IkTimings>>, phase: IkPhase, started: Instant) {
    let Some(mut timings) = timings else {
        return;
    };
    let spent = started.elapsed();
    match phase {
        IkPhase::Retarget => timings.retarget += spent,
        IkPhase::FootPlanting => timings.foot_planting += spent,
        IkPhase::Aim => timings.aim += spent,
        IkPhase::Solve => timings.solve += spent,
        IkPhase::Bookkeeping => timings.bookkeeping += spent,
    }
}

/// The time of this frame's restore of the pre-IK poses in `First`, kept
/// until the IK systems start the frame's [`IkTimings`] (so that until
/// then, in `Update`, they still hold the last frame's whole figures).
#[derive(Resource, Default)]
pub(crate) struct FrameStartBookkeeping(pub Duration);

/// Starts the frame's figures, before [`IkSystems::Retarget`]: from zero
/// but for the restore in `First` ([`FrameStartBookkeeping`]).
pub(crate) fn reset_ik_timings(
    mut timings: ResMut<IkTimings>,
    frame_start: Option<ResMut<FrameStartBookkeeping>>,
) {
    let bookkeeping = frame_start.map_or(Duration::ZERO, |mut spent| core::mem::take(&mut spent.0));
    *timings = IkTimings {
        bookkeeping,
        ..IkTimings::default()
    };
}
