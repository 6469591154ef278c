use bevy::math::{Quat, Vec3};
use bevy::reflect::Reflect;
use core::f32::consts::{PI, TAU};

use super::{clamp_rotation_angle, direction, rotation_angle_between};

/// How far a joint may turn away from its rest orientation.
///
/// Axes are in the joint's rest frame (its local frame when its rotation is
/// the rest rotation); angles are radians. A limit with a zero or non-finite
/// axis acts as [`JointLimit::Free`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Reflect)]
pub enum JointLimit {
    /// No limit: a ball joint.
    #[default]
    Free,
    /// One degree of freedom about `axis` (a knee, an elbow, a finger joint),
    /// between `min_angle` and `max_angle` from the rest orientation.
    Hinge {
        /// The hinge axis, in the rest frame.
        axis: Vec3,
        /// Smallest allowed angle about `axis`, radians (>= -pi).
        min_angle: f32,
        /// Largest allowed angle about `axis`, radians (<= pi).
        max_angle: f32,
    },
    /// A swing cone around `twist_axis` (usually the bone's direction) plus a
    /// twist range about it (a shoulder, a hip, a spine joint).
    SwingTwist {
        /// The axis the bone points along, in the rest frame.
        twist_axis: Vec3,
        /// Largest angle the bone may swing away from `twist_axis`, radians.
        max_swing: f32,
        /// Smallest twist about `twist_axis`, radians.
        min_twist: f32,
        /// Largest twist about `twist_axis`, radians.
        max_twist: f32,
    },
}

/// Wraps an angle into (-pi, pi].
#[inline]
fn wrap_angle(angle: f32) -> f32 {
    let wrapped = (angle + PI).rem_euclid(TAU) - PI;
    if wrapped <= -PI {
        wrapped + TAU
    } else {
        wrapped
    }
}

/// The part of `q` that turns about `axis` (unit), and its signed angle.
#[inline]
fn twist_about(q: Quat, axis: Vec3) -> (Quat, f32) {
    let along = axis * Vec3::new(q.x, q.y, q.z).dot(axis);
    let twist = Quat::from_xyzw(along.x, along.y, along.z, q.w);
    let length_squared = twist.length_squared();
    // `|twist| = |cos(swing / 2)|`: within 6e-4 rad of a half-turn swing
    // (`|twist|^2 < 1e-7`) one rounding of `q` moves the twist angle by
    // more than 2e-4 rad, and at the half turn the twist is undefined (any
    // twist is the same rotation as a half-turn about another axis): call
    // it none.
    if length_squared < 1e-7 {
        return (Quat::IDENTITY, 0.0);
    }
    let twist = twist / length_squared.sqrt();
    let angle = wrap_angle(
        2.0 * Vec3::new(twist.x, twist.y, twist.z)
            .dot(axis)
            .atan2(twist.w),
    );
    (twist, angle)
}

impl JointLimit {
    /// A hinge about `axis` from `min_angle` to `max_angle` radians.
    pub fn hinge(axis: Vec3, min_angle: f32, max_angle: f32) -> Self {
        Self::Hinge {
            axis,
            min_angle,
            max_angle,
        }
    }

    /// A swing cone of half-angle `max_swing` around `twist_axis`, with twist
    /// limited to `[-max_twist, max_twist]`.
    pub fn cone(twist_axis: Vec3, max_swing: f32, max_twist: f32) -> Self {
        Self::SwingTwist {
            twist_axis,
            max_swing,
            min_twist: -max_twist,
            max_twist,
        }
    }

    /// The name of the first field that is NaN or infinite, if any: such a
    /// limit cannot be honoured (the solvers leave a chain with one alone).
    pub fn non_finite_field(&self) -> Option<&'static str> {
        let fields: &[(&'static str, bool)] = match *self {
            Self::Free => &[],
            Self::Hinge {
                axis,
                min_angle,
                max_angle,
            } => &[
                ("axis", axis.is_finite()),
                ("min_angle", min_angle.is_finite()),
                ("max_angle", max_angle.is_finite()),
            ],
            Self::SwingTwist {
                twist_axis,
                max_swing,
                min_twist,
                max_twist,
            } => &[
                ("twist_axis", twist_axis.is_finite()),
                ("max_swing", max_swing.is_finite()),
                ("min_twist", min_twist.is_finite()),
                ("max_twist", max_twist.is_finite()),
            ],
        };
        fields
            .iter()
            .find(|(_, finite)| !finite)
            .map(|(name, _)| *name)
    }

    /// The name of its axis field when that axis has no direction (zero,
    /// or too short to normalise): such a limit acts as
    /// [`JointLimit::Free`], which is not what it says.
    pub fn axis_without_direction(&self) -> Option<&'static str> {
        match *self {
            Self::Free => None,
            Self::Hinge { axis, .. } => direction(axis).is_none().then_some("axis"),
            Self::SwingTwist { twist_axis, .. } => {
                direction(twist_axis).is_none().then_some("twist_axis")
            }
        }
    }

    /// The unit hinge axis in the rest frame, when this is a usable hinge.
    pub fn hinge_axis(&self) -> Option<Vec3> {
        match *self {
            Self::Hinge { axis, .. } => direction(axis),
            _ => None,
        }
    }

    /// The allowed rotation nearest to `deviation`, a rotation relative to
    /// the rest orientation (`rest.inverse() * local`).
    pub fn clamp(&self, deviation: Quat) -> Quat {
        match *self {
            Self::Free => deviation,
            Self::Hinge {
                axis,
                min_angle,
                max_angle,
            } => {
                let Some(axis) = direction(axis) else {
                    return deviation;
                };
                let (_, angle) = twist_about(deviation, axis);
                Quat::from_axis_angle(axis, clamp_range(angle, min_angle, max_angle))
            }
            Self::SwingTwist {
                twist_axis,
                max_swing,
                min_twist,
                max_twist,
            } => {
                let Some(axis) = direction(twist_axis) else {
                    return deviation;
                };
                let clamp_once = |deviation: Quat| {
                    let (twist, twist_angle) = twist_about(deviation, axis);
                    let swing = deviation * twist.inverse();
                    let swing = clamp_rotation_angle(swing, max_swing.max(0.0));
                    let twist =
                        Quat::from_axis_angle(axis, clamp_range(twist_angle, min_twist, max_twist));
                    (swing * twist).normalize()
                };
                // Near a half-turn swing the twist is ill-conditioned and one
                // pass can land where the next reads a different twist;
                // a second pass settles it.
                clamp_once(clamp_once(deviation))
            }
        }
    }

    /// How far (radians) `deviation` lies outside this limit; zero inside.
    pub fn violation(&self, deviation: Quat) -> f32 {
        rotation_angle_between(self.clamp(deviation), deviation)
    }
}

/// Clamps the angle `value` (in (-pi, pi]) into `[min, max]`, tolerating a
/// reversed range. Angles live on a circle: outside the range, the bound
/// nearer *around the circle* wins (an angle just below -pi is next to a
/// bound at pi), so clamping a clamped angle changes nothing.
#[inline]
fn clamp_range(value: f32, min: f32, max: f32) -> f32 {
    let (low, high) = if min <= max { (min, max) } else { (max, min) };
    let inside = |angle: f32| angle >= low && angle <= high;
    if inside(value) || inside(value + TAU) || inside(value - TAU) || high - low >= TAU {
        return value;
    }
    let to_low = wrap_angle(low - value).abs();
    let to_high = wrap_angle(value - high).abs();
    if to_low <= to_high { low } else { high }
}

/// A joint's rest orientation together with its limit: what a solver needs
/// to keep the joint's local rotation legal.
#[derive(Clone, Copy, Debug, PartialEq, Default, Reflect)]
pub struct JointConstraint {
    /// The local rotation the limit is measured from.
    pub rest: Quat,
    /// The limit itself.
    pub limit: JointLimit,
}

impl JointConstraint {
    /// A constraint measured from `rest`.
    pub fn new(rest: Quat, limit: JointLimit) -> Self {
        Self { rest, limit }
    }

    /// The legal local rotation nearest to `local`.
    #[inline]
    pub fn clamp_local(&self, local: Quat) -> Quat {
        match self.limit {
            JointLimit::Free => local,
            limit => (self.rest * limit.clamp(self.rest.inverse() * local)).normalize(),
        }
    }

    /// How far (radians) the local rotation `local` lies outside the limit.
    pub fn violation(&self, local: Quat) -> f32 {
        self.limit.violation(self.rest.inverse() * local)
    }

    /// The hinge axis in world space for a joint whose parent frame has world
    /// rotation `parent_rotation`, when the limit is a hinge.
    #[inline]
    pub fn world_hinge_axis(&self, parent_rotation: Quat) -> Option<Vec3> {
        self.limit
            .hinge_axis()
            .map(|axis| (parent_rotation * self.rest * axis).normalize())
    }
}
