use bevy::ecs::component::Component;
use bevy::math::Quat;
use bevy::prelude::{ReflectComponent, ReflectDefault};
use bevy::reflect::Reflect;

use crate::solvers::JointLimit;

/// Limits how far a joint of a [`CcdIk`](crate::CcdIk) chain may turn from
/// its rest orientation. Put it on the joint's entity; adding, editing or
/// removing it takes effect the same frame.
///
/// Only `CcdIk` reads it: on a joint that a `TwoBoneIk`, an `AimIk` or foot
/// planting turns, the chain (or rig) reports
/// [`IkProblem::JointLimitIgnored`](crate::IkProblem::JointLimitIgnored)
/// and turns the joint as if it were not there. (A chain's end joint,
/// which a two-bone or CCD chain carries rather than turns, may carry a
/// limit for another chain that starts there; a `CcdIk` with
/// `match_target_rotation` turns its end joint toward the target's
/// rotation within that limit, a `TwoBoneIk` past it, and says so.)
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::prelude::*;
/// // An elbow-like joint: bends 0 to 150 degrees about its local X.
/// let limit = IkJointLimit::new(JointLimit::hinge(Vec3::X, 0.0, 150f32.to_radians()));
/// ```
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq)]
#[reflect(Component, Default)]
pub struct IkJointLimit {
    /// The limit, in the joint's rest frame.
    pub limit: JointLimit,
    /// The local rotation the limit is measured from (normalised; one of
    /// no length, or NaN, is refused: `IkProblem::InvalidJointLimit`).
    /// `None` takes the joint's local rotation when its chain finds its
    /// joints: the first time it is solved, and again when they change
    /// (the chain's length edited, a joint re-parented). For an animated joint,
    /// give the rest here so the range does not move with the pose it is
    /// found in.
    pub rest: Option<Quat>,
}

impl IkJointLimit {
    /// A limit measured from the joint's pose when its chain is first solved.
    pub fn new(limit: JointLimit) -> Self {
        Self { limit, rest: None }
    }
}
