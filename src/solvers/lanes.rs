//! Structure-of-arrays lanes: one `f32` per chain, [`LANES`] chains side by
//! side, for solvers that work several chains at once.
//!
//! Every operation is a plain loop over the lanes, written so the compiler
//! turns it into SIMD instructions (two SSE registers per value on a
//! baseline x86-64 build, one AVX register where AVX is enabled). There are
//! no branches per lane: both sides of a choice are computed and one is
//! kept with [`Mask::select`]. Quaternion products, rotations and lengths
//! are summed in the order of glam's SSE2 `Quat` code, so a lane rounds
//! exactly as the one-chain solvers do on x86.

use bevy::math::{Quat, Vec3};
use core::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// Chains per batch.
pub(crate) const LANES: usize = 8;

/// One `f32` per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Lanes(pub [f32; LANES]);

/// One yes or no per lane (all bits set or none, as SIMD compares give).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Mask([u32; LANES]);

#[inline(always)]
fn map(a: Lanes, f: impl Fn(f32) -> f32) -> Lanes {
    let mut out = [0.0; LANES];
    for (out, a) in out.iter_mut().zip(a.0) {
        *out = f(a);
    }
    Lanes(out)
}

#[inline(always)]
fn zip(a: Lanes, b: Lanes, f: impl Fn(f32, f32) -> f32) -> Lanes {
    let mut out = [0.0; LANES];
    for ((out, a), b) in out.iter_mut().zip(a.0).zip(b.0) {
        *out = f(a, b);
    }
    Lanes(out)
}

#[inline(always)]
fn compare(a: Lanes, b: Lanes, f: impl Fn(f32, f32) -> bool) -> Mask {
    let mut out = [0; LANES];
    for ((out, a), b) in out.iter_mut().zip(a.0).zip(b.0) {
        *out = if f(a, b) { u32::MAX } else { 0 };
    }
    Mask(out)
}

impl Lanes {
    #[inline(always)]
    pub fn splat(value: f32) -> Self {
        Self([value; LANES])
    }

    #[inline(always)]
    pub fn sqrt(self) -> Self {
        map(self, f32::sqrt)
    }

    #[inline(always)]
    pub fn abs(self) -> Self {
        map(self, f32::abs)
    }

    /// `f32::max` per lane.
    #[inline(always)]
    pub fn max(self, other: Self) -> Self {
        zip(self, other, f32::max)
    }

    /// `f32::clamp` per lane, without its panic when `min > max` (or NaN):
    /// a lane holding garbage must not stop the others.
    #[inline(always)]
    pub fn clamp(self, min: Self, max: Self) -> Self {
        let low = zip(self, min, |a, min| if a < min { min } else { a });
        zip(low, max, |a, max| if a > max { max } else { a })
    }

    #[inline(always)]
    pub fn lt(self, other: Self) -> Mask {
        compare(self, other, |a, b| a < b)
    }

    #[inline(always)]
    pub fn le(self, other: Self) -> Mask {
        compare(self, other, |a, b| a <= b)
    }

    #[inline(always)]
    pub fn gt(self, other: Self) -> Mask {
        compare(self, other, |a, b| a > b)
    }

    #[inline(always)]
    pub fn ge(self, other: Self) -> Mask {
        compare(self, other, |a, b| a >= b)
    }

    #[inline(always)]
    pub fn equal_to(self, other: Self) -> Mask {
        compare(self, other, |a, b| a == b)
    }

    /// Lanes whose sign bit is set (negative numbers and `-0.0`), as
    /// `f32::signum` tells them apart.
    #[inline(always)]
    pub fn sign_bit(self) -> Mask {
        let mut out = [0; LANES];
        for (out, a) in out.iter_mut().zip(self.0) {
            *out = ((a.to_bits() as i32) >> 31) as u32;
        }
        Mask(out)
    }
}

macro_rules! lane_operator {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for Lanes {
            type Output = Lanes;
            #[inline(always)]
            fn $method(self, other: Lanes) -> Lanes {
                zip(self, other, |a, b| a $op b)
            }
        }
        impl $trait<f32> for Lanes {
            type Output = Lanes;
            #[inline(always)]
            fn $method(self, other: f32) -> Lanes {
                map(self, |a| a $op other)
            }
        }
    };
}
lane_operator!(Add, add, +);
lane_operator!(Sub, sub, -);
lane_operator!(Mul, mul, *);
lane_operator!(Div, div, /);

impl Neg for Lanes {
    type Output = Lanes;
    #[inline(always)]
    fn neg(self) -> Lanes {
        map(self, |a| -a)
    }
}

impl Mask {
    pub const NONE: Mask = Mask([0; LANES]);

    /// Sets lane `lane`.
    #[inline(always)]
    pub fn set(&mut self, lane: usize) {
        self.0[lane] = u32::MAX;
    }

    /// Clears lane `lane`.
    #[inline(always)]
    pub fn clear(&mut self, lane: usize) {
        self.0[lane] = 0;
    }

    /// `yes` in the lanes that are set, `no` in the others.
    #[inline(always)]
    pub fn select_mask(self, yes: Mask, no: Mask) -> Mask {
        (self & yes) | (!self & no)
    }

    /// `yes` in the lanes that are set, `no` in the others.
    #[inline(always)]
    pub fn select(self, yes: Lanes, no: Lanes) -> Lanes {
        let mut out = [0.0; LANES];
        for (((out, mask), yes), no) in out.iter_mut().zip(self.0).zip(yes.0).zip(no.0) {
            *out = f32::from_bits((yes.to_bits() & mask) | (no.to_bits() & !mask));
        }
        Lanes(out)
    }

    #[inline(always)]
    pub fn select_vec(self, yes: LaneVec3, no: LaneVec3) -> LaneVec3 {
        LaneVec3 {
            x: self.select(yes.x, no.x),
            y: self.select(yes.y, no.y),
            z: self.select(yes.z, no.z),
        }
    }

    #[inline(always)]
    pub fn select_quat(self, yes: LaneQuat, no: LaneQuat) -> LaneQuat {
        LaneQuat {
            x: self.select(yes.x, no.x),
            y: self.select(yes.y, no.y),
            z: self.select(yes.z, no.z),
            w: self.select(yes.w, no.w),
        }
    }

    #[inline(always)]
    pub fn any(self) -> bool {
        let mut any = 0;
        for lane in self.0 {
            any |= lane;
        }
        any != 0
    }

    #[inline(always)]
    pub fn lane(self, lane: usize) -> bool {
        self.0[lane] != 0
    }

    /// Equal masks lane by lane.
    #[inline(always)]
    pub fn equals(self, other: Mask) -> Mask {
        !combine(self, other, |a, b| a ^ b)
    }
}

#[inline(always)]
fn combine(a: Mask, b: Mask, f: impl Fn(u32, u32) -> u32) -> Mask {
    let mut out = [0; LANES];
    for ((out, a), b) in out.iter_mut().zip(a.0).zip(b.0) {
        *out = f(a, b);
    }
    Mask(out)
}

impl BitAnd for Mask {
    type Output = Mask;
    #[inline(always)]
    fn bitand(self, other: Mask) -> Mask {
        combine(self, other, |a, b| a & b)
    }
}

impl BitOr for Mask {
    type Output = Mask;
    #[inline(always)]
    fn bitor(self, other: Mask) -> Mask {
        combine(self, other, |a, b| a | b)
    }
}

impl Not for Mask {
    type Output = Mask;
    #[inline(always)]
    fn not(self) -> Mask {
        combine(self, self, |a, _| !a)
    }
}

/// A `Vec3` per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LaneVec3 {
    pub x: Lanes,
    pub y: Lanes,
    pub z: Lanes,
}

impl LaneVec3 {
    pub const ZERO: Self = Self {
        x: Lanes([0.0; LANES]),
        y: Lanes([0.0; LANES]),
        z: Lanes([0.0; LANES]),
    };

    #[inline(always)]
    pub fn set(&mut self, lane: usize, v: Vec3) {
        self.x.0[lane] = v.x;
        self.y.0[lane] = v.y;
        self.z.0[lane] = v.z;
    }

    #[inline(always)]
    pub fn lane(&self, lane: usize) -> Vec3 {
        Vec3::new(self.x.0[lane], self.y.0[lane], self.z.0[lane])
    }

    #[inline(always)]
    pub fn dot(self, other: Self) -> Lanes {
        self.x * other.x + self.y * other.y + self.z * other.z
    }

    #[inline(always)]
    pub fn cross(self, other: Self) -> Self {
        Self {
            x: self.y * other.z - self.z * other.y,
            y: self.z * other.x - self.x * other.z,
            z: self.x * other.y - self.y * other.x,
        }
    }

    #[inline(always)]
    pub fn length_squared(self) -> Lanes {
        self.dot(self)
    }

    #[inline(always)]
    pub fn length(self) -> Lanes {
        self.length_squared().sqrt()
    }

    #[inline(always)]
    pub fn scale(self, by: Lanes) -> Self {
        Self {
            x: self.x * by,
            y: self.y * by,
            z: self.z * by,
        }
    }

    #[inline(always)]
    pub fn divide(self, by: Lanes) -> Self {
        Self {
            x: self.x / by,
            y: self.y / by,
            z: self.z / by,
        }
    }

    /// `0` where every component is finite, NaN where one is not.
    #[inline(always)]
    pub fn non_finite_marker(self) -> Lanes {
        self.x * 0.0 + self.y * 0.0 + self.z * 0.0
    }
}

impl Add for LaneVec3 {
    type Output = Self;
    #[inline(always)]
    fn add(self, other: Self) -> Self {
        Self {
            x: self.x + other.x,
            y: self.y + other.y,
            z: self.z + other.z,
        }
    }
}

impl Sub for LaneVec3 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, other: Self) -> Self {
        Self {
            x: self.x - other.x,
            y: self.y - other.y,
            z: self.z - other.z,
        }
    }
}

/// A `Quat` per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LaneQuat {
    pub x: Lanes,
    pub y: Lanes,
    pub z: Lanes,
    pub w: Lanes,
}

impl LaneQuat {
    pub const IDENTITY: Self = Self {
        x: Lanes([0.0; LANES]),
        y: Lanes([0.0; LANES]),
        z: Lanes([0.0; LANES]),
        w: Lanes([1.0; LANES]),
    };

    #[inline(always)]
    pub fn set(&mut self, lane: usize, q: Quat) {
        self.x.0[lane] = q.x;
        self.y.0[lane] = q.y;
        self.z.0[lane] = q.z;
        self.w.0[lane] = q.w;
    }

    #[inline(always)]
    pub fn lane(&self, lane: usize) -> Quat {
        Quat::from_xyzw(
            self.x.0[lane],
            self.y.0[lane],
            self.z.0[lane],
            self.w.0[lane],
        )
    }

    /// `(v, w)` scaled to unit length, as `Quat::normalize` does it.
    #[inline(always)]
    pub fn normalized(v: LaneVec3, w: Lanes) -> Self {
        Self {
            x: v.x,
            y: v.y,
            z: v.z,
            w,
        }
        .normalize()
    }

    #[inline(always)]
    pub fn normalize(self) -> Self {
        let length = self.length_squared().sqrt();
        Self {
            x: self.x / length,
            y: self.y / length,
            z: self.z / length,
            w: self.w / length,
        }
    }

    /// Summed as glam's SSE2 `Quat` sums it, `(x^2 + z^2) + (y^2 + w^2)`.
    #[inline(always)]
    pub fn length_squared(self) -> Lanes {
        (self.x * self.x + self.z * self.z) + (self.y * self.y + self.w * self.w)
    }

    #[inline(always)]
    pub fn scale(self, by: Lanes) -> Self {
        Self {
            x: self.x * by,
            y: self.y * by,
            z: self.z * by,
            w: self.w * by,
        }
    }

    /// The inverse of a unit quaternion.
    #[inline(always)]
    pub fn conjugate(self) -> Self {
        Self {
            x: -self.x,
            y: -self.y,
            z: -self.z,
            w: self.w,
        }
    }

    #[inline(always)]
    fn vector(self) -> LaneVec3 {
        LaneVec3 {
            x: self.x,
            y: self.y,
            z: self.z,
        }
    }

    /// `self * v`, in the order of glam's SSE2 `Quat::mul_vec3`.
    #[inline(always)]
    pub fn rotate(self, v: LaneVec3) -> LaneVec3 {
        let b = self.vector();
        let w = self.w;
        let scaled = v.scale(w * w - b.length_squared());
        let along = b.scale(v.dot(b) * 2.0);
        let across = b.cross(v).scale(w * 2.0);
        (scaled + along) + across
    }

    /// `0` where every component is finite, NaN where one is not.
    #[inline(always)]
    pub fn non_finite_marker(self) -> Lanes {
        self.vector().non_finite_marker() + self.w * 0.0
    }
}

/// The Hamilton product, summed in the order of glam's SSE2 `Quat * Quat`
/// (so lanes and the one-chain solvers round alike on x86).
impl Mul for LaneQuat {
    type Output = Self;
    #[inline(always)]
    fn mul(self, b: Self) -> Self {
        let a = self;
        Self {
            x: (a.w * b.x + a.x * b.w) + (a.y * b.z - a.z * b.y),
            y: (a.w * b.y - a.x * b.z) + (a.y * b.w + a.z * b.x),
            z: (a.w * b.z + a.x * b.y) + (a.z * b.w - a.y * b.x),
            // Negated products added, not subtracted sums: the two differ
            // in the sign of a zero result.
            w: (a.w * b.w - a.x * b.x) + (-(a.y * b.y) + -(a.z * b.z)),
        }
    }
}

/// [`super::rotation_from_cos_sin`] per lane.
#[inline(always)]
pub(crate) fn rotation_from_cos_sin(
    axis: LaneVec3,
    cos: Lanes,
    sin: Lanes,
    scale: Lanes,
) -> LaneQuat {
    let positive = cos.ge(Lanes::splat(0.0));
    let w = positive.select(scale + cos, sin);
    let along = positive.select(sin, scale - cos);
    LaneQuat::normalized(axis.scale(along), w)
}

/// [`super::shortest_arc`] per lane, and the lanes it cannot do (an exact
/// half turn, where the axis is arbitrary).
#[inline(always)]
pub(crate) fn shortest_arc(from: LaneVec3, to: LaneVec3) -> (LaneQuat, Mask) {
    let cross = from.cross(to);
    let dot = from.dot(to);
    let w = dot + 1.0;
    let acute = LaneQuat::normalized(cross, w);
    let obtuse = w.lt(Lanes::splat(0.5));
    if !obtuse.any() {
        return (acute, Mask::NONE);
    }
    let sin = cross.length();
    let axis = cross - from.scale(from.dot(cross));
    let reciprocal = Lanes::splat(1.0) / axis.length();
    let no_axis =
        obtuse & !(reciprocal.gt(Lanes::splat(0.0)) & reciprocal.lt(Lanes::splat(f32::INFINITY)));
    let turn = rotation_from_cos_sin(axis.scale(reciprocal), dot, sin, Lanes::splat(1.0));
    (obtuse.select_quat(turn, acute), no_axis)
}
