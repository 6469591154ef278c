//! Pure IK math: glam types in, rotations out, no ECS.
//!
//! The solvers work on a [`JointPose`] slice: the world-space pose of each
//! joint of a chain, root first, end effector last. They rotate joints in
//! place, carrying every joint below a rotated one along, exactly as forward
//! kinematics would. The ECS layer ([`crate::chains`]) fills the slice from
//! `Transform` + `ChildOf`, runs a solver and turns the result back into
//! local rotations with [`JointPose::local_rotation`].
//!
//! Every function here is total: degenerate input (zero-length bones, a target
//! on the root, NaN) gives a finite, defined result and a flag, never a panic.

mod aim;
mod aim_many;
mod bend_ratio;
mod ccd;
mod ccd_many;
mod joint_limit;
mod lanes;
mod locked_knee;
mod look;
mod pose;
mod quarter_turn;
mod two_bone;
mod two_bone_many;

pub(crate) use aim::distance_to_ray;
pub use aim::{AimAxis, AimClamp, AimReport, AimSettings, HOLD_BAND, default_aim_share, solve_aim};
pub use aim_many::{AimJoint, solve_aim_many};
pub use bend_ratio::{BendRatioReport, solve_keeping_bend_ratio};
pub use ccd::{CcdReport, CcdSettings, CcdSolver, solve_ccd};
pub use ccd_many::{CcdChain, MAX_BATCHED_JOINTS, solve_ccd_many};
pub use joint_limit::{JointConstraint, JointLimit};
pub(crate) use locked_knee::{
    STRAIGHT_LEG, knee_kept_back, knee_off_line, straighten_knee, straighten_locked_knee,
    straighten_nearly_straight_leg,
};
pub use pose::{JointPose, chain_fold, chain_reach, rotate_joint};
pub(crate) use pose::{chain_span, end_with_locals, link, span_of};
pub(crate) use two_bone::root_drop_within;
pub use two_bone::{
    AimMethod, TwoBoneAngles, TwoBoneReport, TwoBoneSettings, root_drop_to_reach,
    soft_reach_distance, solve_two_bone,
};
pub use two_bone_many::{TwoBoneChain, solve_two_bone_many};

use bevy::math::{Quat, Vec3, Vec3A, Vec4};

/// Lengths below this are treated as zero (metres, or whatever unit the
/// chain uses; it is far below any bone that exists).
pub(crate) const LENGTH_EPSILON: f32 = 1e-6;

/// A chain whose first bone is shorter than this is solved scaled up about
/// its root to a reach of 1 ([`UnitScale`]), then scaled back: the
/// solvers' length threshold ([`LENGTH_EPSILON`]) is absolute, and would
/// take a chain this small for bones of no length. So the threshold is, in
/// effect, relative to the chain's size for small chains (the batched
/// solvers hand these to the one-chain ones, which do the scaling).
pub(crate) const SMALL_BONE: f32 = 1e-3;

/// Scaling positions about a chain's root to a reach of 1, and back (see
/// [`SMALL_BONE`]). Rotations do not change with it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct UnitScale {
    root: Vec3,
    factor: f32,
}

impl UnitScale {
    /// The scaling for `joints` when their first bone is shorter than
    /// [`SMALL_BONE`] and the chain has a finite, non-zero reach.
    #[inline]
    pub fn for_chain(joints: &[JointPose]) -> Option<Self> {
        let [first, second, ..] = joints else {
            return None;
        };
        if first.position.distance_squared(second.position) >= SMALL_BONE * SMALL_BONE {
            return None;
        }
        let factor = chain_reach(joints).recip();
        (factor.is_finite() && factor > 0.0).then_some(Self {
            root: first.position,
            factor,
        })
    }

    /// `point` in the scaled chain's space.
    pub fn to_unit(self, point: Vec3) -> Vec3 {
        self.root + (point - self.root) * self.factor
    }

    /// A pole (a point whose direction from the root alone counts) in the
    /// scaled chain's space: one whose scaled offset would overflow is
    /// scaled down first, exactly, by its offset's largest component.
    pub fn pole_to_unit(self, pole: Vec3) -> Vec3 {
        let scaled = self.to_unit(pole);
        if scaled.is_finite() {
            return scaled;
        }
        let offset = pole - self.root;
        self.root + offset / offset.abs().max_element()
    }

    /// `true` when `target` is far ([`is_far_target`]) from the chain's
    /// root (`root`) in the scaled chain's space, where the solve moves it
    /// in, though it may not be at the chain's own scale.
    pub fn far_in_unit(self, root: Vec3, target: Vec3) -> bool {
        is_far_target(self.to_unit(root), self.to_unit(target))
    }

    /// `point` back from the scaled chain's space.
    pub fn back_from_unit(self, point: Vec3) -> Vec3 {
        self.root + (point - self.root) / self.factor
    }

    /// A length back from the scaled chain's space.
    pub fn length_from_unit(self, length: f32) -> f32 {
        length / self.factor
    }

    /// Runs `solve` on `joints` and `target` (a far one tamed first) in the
    /// scaled chain's space, and puts the joints back; the caller scales
    /// back what `solve` returns in lengths ([`length_from_unit`](Self::length_from_unit)).
    pub fn solve_in<J: AsMut<[JointPose]> + ?Sized, R>(
        self,
        joints: &mut J,
        target: Vec3,
        solve: impl FnOnce(&mut J, Vec3) -> R,
    ) -> R {
        let slice = joints.as_mut();
        let target = tame_far_target(slice[0].position, target, chain_reach(slice));
        for joint in slice.iter_mut() {
            joint.position = self.to_unit(joint.position);
        }
        let result = solve(joints, self.to_unit(target));
        for joint in joints.as_mut() {
            joint.position = self.back_from_unit(joint.position);
        }
        result
    }
}

/// The length (world units) below which the solvers take a bone of
/// `joints` for a bone of no length: [`LENGTH_EPSILON`], or that much of
/// the chain's reach for a small chain (see [`SMALL_BONE`]).
pub(crate) fn shortest_bone(joints: &[JointPose]) -> f32 {
    UnitScale::for_chain(joints)
        .map_or(LENGTH_EPSILON, |unit| unit.length_from_unit(LENGTH_EPSILON))
}

/// `v` normalised, or `None` when it is too short (or not finite) to have a
/// direction.
#[inline]
pub(crate) fn direction(v: Vec3) -> Option<Vec3> {
    direction_a(wide(v)).map(Vec3::from)
}

/// Every value of `vectors` (their three lanes) and of `rotations` is
/// finite: what testing each in turn says, in one branch. A finite value
/// times zero is zero and a NaN or an infinity times zero is NaN, so the
/// sum of the products is zero exactly when all are finite (zeros add up
/// to no more than zero).
#[inline(always)]
pub(crate) fn all_finite<const N: usize, const M: usize>(
    vectors: [Vec3A; N],
    rotations: [Quat; M],
) -> bool {
    let vectors = vectors.iter().fold(Vec3A::ZERO, |sum, &v| sum + v * 0.0);
    let rotations = rotations
        .iter()
        .fold(Vec4::ZERO, |sum, &q| sum + Vec4::from(q) * 0.0);
    vectors.cmpeq(Vec3A::ZERO).all() && rotations.cmpeq(Vec4::ZERO).all()
}

/// `v` as glam's SIMD `Vec3A`, its unused fourth lane zero. `Vec3A`'s
/// arithmetic is `Vec3`'s, lane by lane and summed in the same order, so
/// it gives the same bits in fewer instructions. The zero matters:
/// `Vec3A::from` copies `z` into that lane, where products of small
/// coordinates (a leg in the YZ plane) underflowed into subnormals and
/// made the two-bone solve 1.5x slower (BENCHMARKS.md, twentieth session).
#[inline]
pub(crate) fn wide(v: Vec3) -> Vec3A {
    Vec3A::from_vec4(v.extend(0.0))
}

/// [`direction`] on `Vec3A`.
#[inline]
pub(crate) fn direction_a(v: Vec3A) -> Option<Vec3A> {
    let length_squared = v.length_squared();
    if length_squared > LENGTH_EPSILON * LENGTH_EPSILON && length_squared.is_finite() {
        Some(v / length_squared.sqrt())
    } else {
        None
    }
}

/// The shortest-arc rotation that turns direction `from` into direction `to`
/// (both unit length). Antiparallel vectors turn half a turn about a
/// deterministic perpendicular axis.
///
/// `Quat::from_rotation_arc` snaps turns below about 7e-4 rad to the
/// identity, which stalls iterative solvers a millimetre short of the target;
/// this keeps small turns exact.
#[inline]
pub(crate) fn shortest_arc(from: Vec3, to: Vec3) -> Quat {
    shortest_arc_a(wide(from), wide(to))
}

/// [`shortest_arc`] on `Vec3A`.
#[inline]
pub(crate) fn shortest_arc_a(from: Vec3A, to: Vec3A) -> Quat {
    let cross = from.cross(to);
    let dot = from.dot(to);
    let w = 1.0 + dot;
    if w < 0.5 {
        // Obtuse: `1 + dot` cancels (near a half turn it keeps no digits),
        // so the turn comes from `dot` and `|cross|` directly.
        // Near a half turn the cross product is tiny and its rounding can
        // tilt it toward `from`, which would swing `from` off course: keep
        // only its part across `from` (within that plane any axis is as good
        // to rounding).
        let sin = cross.length();
        let axis = (cross - from * from.dot(cross))
            .try_normalize()
            .unwrap_or_else(|| from.any_orthonormal_vector());
        return rotation_from_cos_sin_a(axis, dot, sin, 1.0);
    }
    Quat::from_vec4(cross.extend(w)).normalize()
}

/// `q` scaled back to unit length, for a `q` within rounding of it (a
/// product of unit quaternions): one Newton step of `1 / sqrt`, with no
/// square root or division. The result is unit to f32 rounding.
#[inline]
pub(crate) fn renormalize(q: Quat) -> Quat {
    q * (1.5 - 0.5 * q.length_squared())
}

/// The shortest-arc rotation that turns the direction of `from` into the
/// direction of `to` (any lengths); `None` when either is too short (or not
/// finite) to have one. Same result as [`shortest_arc`] of the two
/// directions, with one square root for both lengths instead of two
/// normalisations.
#[inline]
pub(crate) fn shortest_arc_between(from: Vec3, to: Vec3) -> Option<Quat> {
    let from_squared = from.length_squared();
    let to_squared = to.length_squared();
    let shortest_squared = LENGTH_EPSILON * LENGTH_EPSILON;
    let lengths_squared = from_squared * to_squared;
    // The unnormalised quaternion's squared length is up to 5x
    // `lengths_squared`: past 1e36 it could overflow, so far targets take
    // the unit-vector form.
    if !(from_squared > shortest_squared
        && to_squared > shortest_squared
        && lengths_squared <= 1e36)
    {
        return Some(shortest_arc(direction(from)?, direction(to)?));
    }
    let lengths = lengths_squared.sqrt();
    let dot = from.dot(to);
    if dot < -0.5 * lengths {
        // Obtuse: the unit-vector form keeps the digits.
        return Some(shortest_arc(
            from / from_squared.sqrt(),
            to / to_squared.sqrt(),
        ));
    }
    let cross = from.cross(to);
    Some(Quat::from_xyzw(cross.x, cross.y, cross.z, lengths + dot).normalize())
}

/// The rotation by the angle whose cosine and sine are `cos / scale` and
/// `sin / scale` (`scale = sqrt(cos^2 + sin^2)`, or `1` for unit values)
/// about `axis` (unit), without trigonometry: the half-angle quaternion is
/// `(sin, scale - cos)` or `(scale + cos, sin)` scaled, whichever does not
/// cancel.
#[inline]
pub(crate) fn rotation_from_cos_sin(axis: Vec3, cos: f32, sin: f32, scale: f32) -> Quat {
    rotation_from_cos_sin_a(wide(axis), cos, sin, scale)
}

/// [`rotation_from_cos_sin`] on `Vec3A`.
#[inline]
pub(crate) fn rotation_from_cos_sin_a(axis: Vec3A, cos: f32, sin: f32, scale: f32) -> Quat {
    let (w, v) = if cos >= 0.0 {
        (scale + cos, axis * sin)
    } else {
        (sin, axis * (scale - cos))
    };
    Quat::from_vec4(v.extend(w)).normalize()
}

/// The turn about `axis` (unit) that carries `a` onto `b` once both are
/// projected onto the plane perpendicular to `axis`; none when either
/// projection vanishes.
#[inline]
pub(crate) fn turn_about(axis: Vec3, a: Vec3, b: Vec3) -> Quat {
    let a = a - axis * axis.dot(a);
    let b = b - axis * axis.dot(b);
    let sin = axis.dot(a.cross(b));
    let cos = a.dot(b);
    // Not `hypot` (slow in libm); the projections are bone-sized.
    let length = (sin * sin + cos * cos).sqrt();
    if length == 0.0 || !length.is_finite() {
        return Quat::IDENTITY;
    }
    rotation_from_cos_sin(axis, cos, sin, length)
}

/// The angle (radians, 0 to pi) of the rotation between `a` and `b`.
///
/// Unlike `Quat::angle_between` (an `acos` of the dot product), this stays
/// accurate for tiny angles, where f32 `acos` loses everything below 1e-3.
#[inline]
pub fn rotation_angle_between(a: Quat, b: Quat) -> f32 {
    let d = a.inverse() * b;
    2.0 * Vec3::new(d.x, d.y, d.z).length().atan2(d.w.abs())
}

/// Limits the angle of rotation `q` to `max_angle` radians, keeping its axis.
#[inline]
pub(crate) fn clamp_rotation_angle(q: Quat, max_angle: f32) -> Quat {
    let (axis, angle) = q.to_axis_angle();
    // `to_axis_angle` returns an angle in [0, 2 pi]; take the short way round.
    let (axis, angle) = if angle > core::f32::consts::PI {
        (-axis, core::f32::consts::TAU - angle)
    } else {
        (axis, angle)
    };
    if angle <= max_angle {
        q
    } else {
        Quat::from_axis_angle(axis, max_angle)
    }
}

/// A finite `target` so far from `root` that squared distances overflow
/// f32, moved along the same direction to twice `reach` away: for a chain
/// that cannot reach either point, the same answer, without infinities.
#[inline]
pub(crate) fn tame_far_target(root: Vec3, target: Vec3, reach: f32) -> Vec3 {
    let offset = target - root;
    if offset.length_squared().is_finite() || !target.is_finite() {
        return target;
    }
    let largest = offset.abs().max_element();
    match (offset / largest).try_normalize() {
        Some(direction) => root + direction * (2.0 * reach),
        None => target,
    }
}

/// `true` when `target` is so far from `root` that their squared distance
/// overflows f32 (a target [`tame_far_target`] moves).
#[inline]
pub(crate) fn is_far_target(root: Vec3, target: Vec3) -> bool {
    target.is_finite() && !(target - root).length_squared().is_finite()
}

/// The distance from `a` to `b` where its square overflows f32 (a far
/// target's, which a report measures to the target itself, not to where
/// [`tame_far_target`] moved it).
#[cold]
pub(crate) fn far_distance(a: Vec3, b: Vec3) -> f32 {
    let offset = a - b;
    let largest = offset.abs().max_element();
    largest * (offset / largest).length()
}

/// The error a chain's report gives after a solve toward `target` (its
/// root and end at `root` and `end`) where the solve moved the target in
/// ([`tame_far_target`]: its squared distance overflows f32, at the
/// chain's scale or, `far_in_unit`, at the unit size a small chain is
/// solved at): the distance to `target` itself. `None` where the solve's
/// own measure stands.
#[inline]
pub(crate) fn far_target_error(
    root: Vec3,
    end: Vec3,
    target: Vec3,
    far_in_unit: bool,
) -> Option<f32> {
    (far_in_unit || is_far_target(root, target)).then(|| far_distance(end, target))
}

/// A pole's offset from the root, scaled down (exactly, by its largest
/// component) when its squared length overflows f32: only its direction
/// counts, and the products of a far pole's offset would be infinite.
#[inline]
pub(crate) fn tame_far_offset(offset: Vec3A) -> Vec3A {
    if offset.length_squared().is_finite() {
        return offset;
    }
    offset / offset.abs().max_element()
}

/// The solvers' unit tests' random numbers: xorshift32 from `seed`, each
/// call uniform in [-1, 1).
#[cfg(test)]
pub(crate) fn test_random(seed: u32) -> impl FnMut() -> f32 {
    let mut state = seed;
    move || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        (state >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_finite_is_every_value_finite() {
        let finite = [Vec3A::new(1.0, -2.0, 0.0), Vec3A::splat(f32::MAX)];
        let rotations = [Quat::from_rotation_y(1.0), Quat::IDENTITY];
        assert!(all_finite(finite, rotations));
        assert!(all_finite(
            [Vec3A::splat(-0.0)],
            [Quat::from_xyzw(-f32::MAX, 0.0, 0.0, 0.0)]
        ));
        // The unused fourth lane of a `Vec3A` is not looked at.
        assert!(all_finite(
            [Vec3A::from_vec4(Vec4::new(1.0, 2.0, 3.0, f32::NAN))],
            rotations
        ));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            for lane in 0..3 {
                for vector in 0..2 {
                    let mut vectors = finite;
                    vectors[vector][lane] = bad;
                    assert!(!all_finite(vectors, rotations), "{vectors:?}");
                }
            }
            for lane in 0..4 {
                for rotation in 0..2 {
                    let mut values = rotations.map(Quat::to_array);
                    values[rotation][lane] = bad;
                    let rotations = values.map(Quat::from_array);
                    assert!(!all_finite(finite, rotations), "{values:?}");
                }
            }
        }
    }
}
