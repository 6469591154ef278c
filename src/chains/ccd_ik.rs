use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::prelude::{ReflectComponent, ReflectDefault};
use bevy::reflect::Reflect;

use super::ik_chain_state::IkChainState;
use super::ik_target::IkTarget;
use crate::solvers::CcdSettings;

/// CCD IK for a chain of any length (a tentacle, a tail, a spine). Put it
/// on the **end** joint; the chain is that joint and its `chain_length`
/// ancestors, each of which is rotated. Limit a joint by giving it an
/// [`IkJointLimit`](crate::IkJointLimit).
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::prelude::*;
/// # let mut world = World::new();
/// # let tip = world.spawn(Transform::default()).id();
/// world.entity_mut(tip).insert(CcdIk {
///     target: IkTarget::Position(Vec3::new(1.0, 2.0, 0.0)),
///     chain_length: 6,
///     ..default()
/// });
/// ```
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default)]
#[require(IkChainState)]
#[component(
    on_add = super::plugin::warn_without_chains_plugin::<CcdIk>,
    on_remove = super::plugin::forget_removed_chain
)]
pub struct CcdIk {
    /// Where the end joint should go.
    pub target: IkTarget,
    /// How many ancestors of this entity are rotated (at least 1: 0 is an
    /// `InvalidSetting`); this entity, the end, is carried, not turned:
    /// `chain_length: 2` on a hand turns the forearm and the upper arm (an
    /// [`AimIk`](super::AimIk)'s `chain_length` counts its own bone).
    pub chain_length: usize,
    /// Most sweeps per frame (1 to [`MAX_ITERATIONS`]).
    pub iterations: u32,
    /// Stop once the end is this close to the target (world units).
    pub tolerance: f32,
    /// Largest turn of one joint per step, radians; `None` for no cap.
    pub max_step_angle: Option<f32>,
    /// Extrapolate each sweep (much faster convergence near full reach).
    /// On by default; a `max_step_angle` turns it off (capped steps are
    /// not extrapolated).
    pub accelerate: bool,
    /// Also turn the end joint to the target entity's world rotation
    /// (as near as its [`IkJointLimit`](crate::IkJointLimit) allows, where
    /// it has one: `IkProblem::EndRotationHeld` says when it holds it).
    /// Needs an [`IkTarget::Entity`].
    pub match_target_rotation: bool,
    /// Start each frame's solve from the turns IK gave the joints last
    /// frame, applied on this frame's animated pose, instead of from the
    /// animated pose alone (while the last solve reached the target). For
    /// targets and animation that move smoothly this takes fewer sweeps
    /// (BENCHMARKS.md, "Targets moving smoothly"). But the chain keeps the
    /// shape it found, which can drift from the one a solve from the
    /// animated pose finds (two solutions that reach the same target), so
    /// it is off by default.
    pub warm_start: bool,
    /// Blend with the animated pose, per joint: `slerp(animated, ik, weight)`.
    pub weight: f32,
    /// `false` leaves the animated pose untouched.
    pub enabled: bool,
    /// A bone outside the chain that moves with its end joint: the control
    /// bone a Blender IK rig animates the visible foot or hand on (not a
    /// child of the end joint). It keeps the offset from the end joint the
    /// animation gave it this frame, in position and rotation, and follows
    /// the solve rigidly. It must not be one of the chain's joints, above
    /// them or below them (`IkProblem::FollowerInChain`).
    pub follower: Option<Entity>,
}

impl Default for CcdIk {
    fn default() -> Self {
        let solver = CcdSettings::default();
        Self {
            target: IkTarget::default(),
            chain_length: 2,
            iterations: solver.iterations,
            tolerance: solver.tolerance,
            max_step_angle: solver.max_step_angle,
            accelerate: solver.accelerate,
            match_target_rotation: false,
            warm_start: false,
            weight: 1.0,
            enabled: true,
            follower: None,
        }
    }
}

/// Most sweeps a frame a [`CcdIk`] may ask for.
pub const MAX_ITERATIONS: u32 = 10_000;

impl CcdIk {
    /// The solver settings this component asks for.
    pub fn settings(&self) -> CcdSettings {
        CcdSettings {
            iterations: self.iterations,
            tolerance: self.tolerance,
            max_step_angle: self.max_step_angle,
            accelerate: self.accelerate,
        }
    }
}

impl CcdIk {
    /// Why the settings cannot be used, if they cannot.
    pub fn invalid_setting(&self) -> Option<&'static str> {
        let rotation_missing = self.target.rotation_missing(self.match_target_rotation);
        if !self.weight.is_finite() {
            Some("`weight` is not finite (use 0 to 1)")
        } else if rotation_missing.is_some() {
            rotation_missing
        } else if !(self.tolerance >= 0.0 && self.tolerance.is_finite()) {
            // (Infinite, nothing is solved and nothing is out of reach;
            // negative, no solve ever counts as reaching the target.)
            Some("`tolerance` must be a finite distance, 0 or more")
        } else if self.chain_length == 0 {
            Some(
                "`chain_length` is 0: it counts the joints above the end that turn (use 1 or more)",
            )
        } else if self.iterations == 0 {
            Some("`iterations` is 0: the chain is never solved (use 1 or more)")
        } else if self.iterations > MAX_ITERATIONS {
            // (A target the chain cannot reach runs every sweep.)
            Some(
                "`iterations` is above 10,000 sweeps a frame: a target the chain cannot reach would stall the frame (10 to 100 is usual)",
            )
        } else if self
            .max_step_angle
            .is_some_and(|angle| angle.is_nan() || angle <= 0.0)
        {
            Some("`max_step_angle` must be a positive angle in radians (or None)")
        } else {
            None
        }
    }
}
