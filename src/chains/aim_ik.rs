use bevy::ecs::component::Component;
use bevy::math::Vec3;
use bevy::prelude::ReflectComponent;
use bevy::prelude::ReflectDefault;
use bevy::reflect::Reflect;

use super::ik_chain_state::IkChainState;
use super::ik_target::IkTarget;
use crate::solvers::{AimAxis, AimClamp, direction};

/// Aim (look-at): turns this bone (a head, an eye, a hand holding a gun)
/// and its `chain_length - 1` nearest ancestors (neck, chest, spine) so
/// that the bone's aim ray ([`AimAxis`]: a local axis, from an eye or a
/// muzzle off the joint) passes through the target, each joint taking its
/// share of the turn. Measured from the animated pose of the frame, so the
/// animation keeps playing underneath; clamped, speed-limited and blended
/// like the other chains. Solved in [`IkSystems::Aim`](crate::IkSystems),
/// after foot planting and before the other chains (so arms reach from the
/// turned body); a chain below another aim chain's joints (eyes in an
/// aimed head) is aimed after it, from its turned pose. Only the joints'
/// `Transform::rotation` is written. How it
/// went is the [`IkChainState`]: `error()` is the target's distance from
/// the ray as written, [`IkChainState::aim_clamped`] whether the clamp,
/// the speed limit or the hold for a target about behind it held it back.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ik_rig::prelude::*;
/// # use bevy_ik_rig::solvers::{AimAxis, AimClamp};
/// # let mut world = World::new();
/// # let player = world.spawn(Transform::default()).id();
/// # let head = world.spawn(Transform::default()).id();
/// world.entity_mut(head).insert(AimIk {
///     target: IkTarget::Entity(player),
///     chain_length: 3, // chest, neck, head
///     axis: AimAxis { forward: Vec3::Z, up: Vec3::Y, offset: Vec3::new(0.0, 0.08, 0.1) },
///     clamp: AimClamp::cone(70f32.to_radians()),
///     max_speed: 240f32.to_radians(), // per second
///     ..default()
/// });
/// ```
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default)]
#[require(IkChainState)]
#[component(
    on_add = super::plugin::warn_without_chains_plugin::<AimIk>,
    on_remove = super::plugin::forget_removed_chain
)]
pub struct AimIk {
    /// What to aim at.
    pub target: IkTarget,
    /// Joints that turn, this bone included (1: only this bone).
    pub chain_length: usize,
    /// This bone's aim axis, up axis and the ray's origin.
    pub axis: AimAxis,
    /// Each joint's share of the turn, root first, one per joint; empty for
    /// shares rising toward this bone (1, 2, 3, ...: a spine turns less
    /// than the head). This bone always completes the turn.
    pub shares: Vec<f32>,
    /// How far the aim may turn from the animated direction.
    pub clamp: AimClamp,
    /// A world direction this bone's up axis is rolled toward (a head kept
    /// level), or `None` to keep the animation's roll.
    pub world_up: Option<Vec3>,
    /// The fastest the aim may turn, relative to the animation (radians
    /// per second); `f32::INFINITY` for no limit. It limits the aim's
    /// direction; the roll toward `world_up` is taken at once (turn
    /// `world_up` on, or a bone lying on its side, with `weight` eased in).
    pub max_speed: f32,
    /// Blend with the animated pose: each joint's local rotation is
    /// `slerp(animated, aimed, weight)`. `0` leaves the animation exactly.
    /// (A slerp takes the shorter way: a free one-joint aim below full
    /// weight whose target passes straight behind it swaps the side it
    /// turns to, as part of a half turn is part of either way round.)
    pub weight: f32,
    /// `false` leaves the animated pose untouched.
    pub enabled: bool,
}

impl Default for AimIk {
    fn default() -> Self {
        Self {
            target: IkTarget::default(),
            chain_length: 1,
            axis: AimAxis::default(),
            shares: Vec::new(),
            clamp: AimClamp::NONE,
            world_up: None,
            max_speed: f32::INFINITY,
            weight: 1.0,
            enabled: true,
        }
    }
}

impl AimIk {
    /// Why the settings cannot be used, if they cannot.
    pub fn invalid_setting(&self) -> Option<&'static str> {
        let finite = |v: Vec3| v.is_finite();
        if !self.weight.is_finite() {
            Some("`weight` is not finite (use 0 to 1)")
        } else if self.chain_length == 0 {
            Some(
                "`chain_length` is 0: it counts the joints that turn, this bone included (use 1 or more)",
            )
        } else if !(finite(self.axis.forward) && finite(self.axis.up) && finite(self.axis.offset)) {
            Some("`axis` has a NaN or infinite field")
        } else if self.axis.frame().is_none() {
            Some("`axis.forward` and `axis.up` must be non-zero and not parallel")
        } else if let Some(what) = self.clamp.invalid() {
            Some(what)
        } else if self
            .world_up
            // (The aim's own test: a vector so long its squared length
            // overflows, or so short it has no direction, is not used.)
            .is_some_and(|up| direction(up).is_none())
        {
            Some("`world_up` must be a finite, non-zero vector (or None)")
        } else if self.max_speed.is_nan() || self.max_speed < 0.0 {
            Some("`max_speed` must be >= 0 (radians per second; f32::INFINITY for no limit)")
        } else if !self.shares.is_empty() && self.shares.len() != self.chain_length.max(1) {
            Some("`shares` must be empty or hold one share per joint (`chain_length` of them)")
        } else if self
            .shares
            .iter()
            .any(|share| !(share.is_finite() && *share >= 0.0))
        {
            Some("`shares` must be finite and >= 0")
        } else {
            None
        }
    }
}
