use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::math::Vec3;
use bevy::prelude::ReflectComponent;
use bevy::prelude::ReflectDefault;
use bevy::reflect::Reflect;

use super::ik_chain_state::IkChainState;
use super::ik_target::{IkPole, IkTarget};
use crate::solvers::{AimMethod, direction};

/// Analytic two-bone IK (a leg, an arm). Put it on the **end** joint (foot,
/// hand): its parent is the middle joint (knee, elbow) and its grandparent
/// the root (hip, shoulder). Solved every frame in
/// [`IkSystems`](crate::IkSystems), after animation, before transform
/// propagation; only the root's and middle joint's `Transform::rotation`
/// are written (and the end's, with
/// [`match_target_rotation`](Self::match_target_rotation); and the
/// [`follower`](Self::follower)'s rotation and translation).
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::prelude::*;
/// # let mut world = World::new();
/// # let target = world.spawn(Transform::default()).id();
/// # let foot = world.spawn(Transform::default()).id();
/// world.entity_mut(foot).insert(TwoBoneIk {
///     target: IkTarget::Entity(target),
///     pole: Some(IkPole::Local(Vec3::Z)),     // knee forward, turning with the hips
///     hinge_axis: Some(Vec3::X),              // in the knee's local frame
///     ..default()
/// });
/// ```
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default)]
#[require(IkChainState)]
#[component(
    on_add = super::plugin::warn_without_chains_plugin::<TwoBoneIk>,
    on_remove = super::plugin::forget_removed_chain
)]
pub struct TwoBoneIk {
    /// Where the end joint should go.
    pub target: IkTarget,
    /// Which way the middle joint points. `None` keeps the bend plane the
    /// animation gives, as does a pole on the line from the root joint to
    /// the target (it points to no side of it); a straight chain has none,
    /// and bends toward the side of its line the target is on (a limb the
    /// animation straightens needs a pole or `hinge_axis`, or its knee goes
    /// where the target is, backward too). A middle joint a little
    /// behind its line, away from the pole (within 2 % of the chain's
    /// length: a locked, over-straightened knee), bends toward the pole as
    /// a straight chain does; farther behind, it keeps its bend, the chain
    /// turned about the line to put it toward the pole.
    pub pole: Option<IkPole>,
    /// The middle joint's hinge axis in its own local frame. `None` bends
    /// in the plane the chain already bends in.
    pub hinge_axis: Option<Vec3>,
    /// Aim step: shortest arc (default, honours the pole) or the notes'
    /// Euler yaw/pitch (frame: the root's parent, +X forward, +Y up).
    pub aim: AimMethod,
    /// Soft reach, a fraction of the chain's reach (`0.05` is a good start);
    /// `0` is off. See [`soft_reach_distance`](crate::solvers::soft_reach_distance).
    /// Near full extension the end then stops short of the target on
    /// purpose (at most `soft_reach x reach / e` for a target at the
    /// reach): `error()` says by how much, and no problem is said.
    pub soft_reach: f32,
    /// Also turn the end joint to the target entity's world rotation.
    /// Needs an [`IkTarget::Entity`].
    pub match_target_rotation: bool,
    /// Blend with the animated pose: each solved joint's local rotation is
    /// `slerp(animated, ik, weight)`. `0` leaves the animation exactly.
    pub weight: f32,
    /// `false` leaves the animated pose untouched.
    pub enabled: bool,
    /// A bone outside the chain that moves with its end joint: the control
    /// bone a Blender IK rig animates the visible foot or hand on (not a
    /// child of the end joint). It keeps the offset from the end joint the
    /// animation gave it this frame, in position and rotation, and follows
    /// the solve rigidly (under a mirror above it too; under a squash, a
    /// non-uniform scale above it, its frame is skewed by any turn, which
    /// no `Transform` holds: it is turned as in its parent's rotation). It
    /// must not be one of the chain's joints, above them or below them
    /// (`IkProblem::FollowerInChain`).
    pub follower: Option<Entity>,
}

impl Default for TwoBoneIk {
    fn default() -> Self {
        Self {
            target: IkTarget::default(),
            pole: None,
            hinge_axis: None,
            aim: AimMethod::ShortestArc,
            soft_reach: 0.0,
            match_target_rotation: false,
            weight: 1.0,
            enabled: true,
            follower: None,
        }
    }
}

impl TwoBoneIk {
    /// Why the settings cannot be used, if they cannot.
    pub fn invalid_setting(&self) -> Option<&'static str> {
        let rotation_missing = self.target.rotation_missing(self.match_target_rotation);
        if !self.weight.is_finite() {
            Some("`weight` is not finite (use 0 to 1)")
        } else if rotation_missing.is_some() {
            rotation_missing
        } else if !(self.soft_reach.is_finite() && (0.0..=1.0).contains(&self.soft_reach)) {
            // (Above 1 it would be taken as 1: the whole reach eased.)
            Some("`soft_reach` must be a fraction of the reach, 0 to 1 (0.05 is a good start)")
        } else if self
            .hinge_axis
            .is_some_and(|axis| direction(axis).is_none())
        {
            // (Too long to normalise, an axis would be dropped: the knee
            // would bend in the bones' plane instead.)
            Some(
                "`hinge_axis` must be a finite, non-zero vector short enough to normalise (or None)",
            )
        } else if matches!(
            self.pole,
            Some(IkPole::Direction(direction) | IkPole::Local(direction))
                if direction.length_squared() < 1e-12
        ) {
            // (A NaN one is reported as a non-finite pole.)
            Some("a `pole` direction must be non-zero")
        } else if self.pole.is_some() && self.aim == AimMethod::EulerYawPitch {
            // (The Euler aim keeps the plane its yaw and pitch give.)
            Some(
                "`pole` is not used by `AimMethod::EulerYawPitch`: use `AimMethod::ShortestArc` or no pole",
            )
        } else {
            None
        }
    }
}
