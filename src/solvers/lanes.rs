//! Structure-of-arrays lanes: one `f32` per chain, [`LANES`] chains side by
//! side, for solvers that work several chains at once.
//!
//! [`Lanes`] and [`Mask`] are the portable lane types: every operation is
//! a plain loop over the lanes, written so the compiler turns it into SIMD
//! instructions (two SSE registers per value on a baseline x86-64 build,
//! partly one AVX register where AVX is enabled). [`avx2`] has the same
//! lanes in one AVX register each, for code compiled for AVX2. The vector
//! and quaternion types ([`LaneVec3`], [`LaneQuat`]) work on either,
//! through [`LaneFloat`] and [`LaneMask`].
//!
//! There are no branches per lane: both sides of a choice are computed and
//! one is kept with [`LaneMask::select`]. Quaternion products, rotations
//! and lengths are summed in the order of glam's SSE2 `Quat` code, so a
//! lane rounds exactly as the one-chain solvers do on x86, whichever lane
//! type holds it.

use bevy::math::{Quat, Vec3};
use core::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;

/// Chains per batch.
pub(crate) const LANES: usize = 8;

/// One `f32` per lane: what [`LaneVec3`] and [`LaneQuat`] are built of.
/// Each operation rounds every lane as the same `f32` operation does.
pub(crate) trait LaneFloat:
    Copy
    + core::fmt::Debug
    + Add<Output = Self>
    + Add<f32, Output = Self>
    + Sub<Output = Self>
    + Sub<f32, Output = Self>
    + Mul<Output = Self>
    + Mul<f32, Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// One yes or no per lane, from comparisons of these lanes.
    type Mask: LaneMask<Self>;
    const ZERO: Self;
    const ONE: Self;
    fn splat(value: f32) -> Self;
    fn sqrt(self) -> Self;
    fn lt(self, other: Self) -> Self::Mask;
    fn le(self, other: Self) -> Self::Mask;
    fn gt(self, other: Self) -> Self::Mask;
    fn ge(self, other: Self) -> Self::Mask;
    /// The value in lane `lane`. (By reference: a copy of the lanes,
    /// indexed by a lane known only at run time, stays a copy in memory;
    /// reading a batch's results that way cost 40 instructions a two-bone
    /// chain.)
    fn lane(&self, lane: usize) -> f32;
    /// Sets lane `lane` to `value`.
    fn set_lane(&mut self, lane: usize, value: f32);
    fn abs(self) -> Self;
    /// `f32::max` per lane.
    fn max(self, other: Self) -> Self;
    /// `f32::clamp` per lane, without its panic when `min > max` (or NaN):
    /// a lane holding garbage must not stop the others.
    fn clamp(self, min: Self, max: Self) -> Self;
    fn equal_to(self, other: Self) -> Self::Mask;
    /// Lanes whose sign bit is set (negative numbers and `-0.0`), as
    /// `f32::signum` tells them apart.
    fn sign_bit(self) -> Self::Mask;
}

/// One yes or no per lane of `L` (all bits set or none, as SIMD compares
/// give).
pub(crate) trait LaneMask<L: LaneFloat>:
    Copy + BitAnd<Output = Self> + BitOr<Output = Self> + Not<Output = Self>
{
    /// No lane set.
    const NONE: Self;
    /// `yes` in the lanes that are set, `no` in the others.
    fn select(self, yes: L, no: L) -> L;
    /// Whether any lane is set.
    fn any(self) -> bool;
    /// Whether lane `lane` is set.
    fn lane(self, lane: usize) -> bool;
    /// Sets lane `lane`.
    fn set(&mut self, lane: usize);
    /// Clears lane `lane`.
    fn clear(&mut self, lane: usize);
    /// `yes` in the lanes that are set, `no` in the others.
    fn select_mask(self, yes: Self, no: Self) -> Self;
    /// Equal masks lane by lane.
    fn equals(self, other: Self) -> Self;

    /// [`select`](Self::select) per component.
    #[inline(always)]
    fn select_vec(self, yes: LaneVec3<L>, no: LaneVec3<L>) -> LaneVec3<L> {
        LaneVec3 {
            x: self.select(yes.x, no.x),
            y: self.select(yes.y, no.y),
            z: self.select(yes.z, no.z),
        }
    }

    /// [`select`](Self::select) per component.
    #[inline(always)]
    fn select_quat(self, yes: LaneQuat<L>, no: LaneQuat<L>) -> LaneQuat<L> {
        LaneQuat {
            x: self.select(yes.x, no.x),
            y: self.select(yes.y, no.y),
            z: self.select(yes.z, no.z),
            w: self.select(yes.w, no.w),
        }
    }
}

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

impl LaneFloat for Lanes {
    type Mask = Mask;
    const ZERO: Self = Lanes([0.0; LANES]);
    const ONE: Self = Lanes([1.0; LANES]);

    #[inline(always)]
    fn splat(value: f32) -> Self {
        Self([value; LANES])
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        map(self, f32::sqrt)
    }

    #[inline(always)]
    fn lt(self, other: Self) -> Mask {
        compare(self, other, |a, b| a < b)
    }

    #[inline(always)]
    fn le(self, other: Self) -> Mask {
        compare(self, other, |a, b| a <= b)
    }

    #[inline(always)]
    fn gt(self, other: Self) -> Mask {
        compare(self, other, |a, b| a > b)
    }

    #[inline(always)]
    fn ge(self, other: Self) -> Mask {
        compare(self, other, |a, b| a >= b)
    }

    #[inline(always)]
    fn lane(&self, lane: usize) -> f32 {
        self.0[lane]
    }

    #[inline(always)]
    fn set_lane(&mut self, lane: usize, value: f32) {
        self.0[lane] = value;
    }

    #[inline(always)]
    fn abs(self) -> Self {
        map(self, f32::abs)
    }

    #[inline(always)]
    fn max(self, other: Self) -> Self {
        zip(self, other, f32::max)
    }

    #[inline(always)]
    fn clamp(self, min: Self, max: Self) -> Self {
        let low = zip(self, min, |a, min| if a < min { min } else { a });
        zip(low, max, |a, max| if a > max { max } else { a })
    }

    #[inline(always)]
    fn equal_to(self, other: Self) -> Mask {
        compare(self, other, |a, b| a == b)
    }

    #[inline(always)]
    fn sign_bit(self) -> Mask {
        let mut out = [0; LANES];
        for (out, a) in out.iter_mut().zip(self.0) {
            *out = ((a.to_bits() as i32) >> 31) as u32;
        }
        Mask(out)
    }
}

impl LaneMask<Lanes> for Mask {
    const NONE: Self = Mask([0; LANES]);

    #[inline(always)]
    fn select(self, yes: Lanes, no: Lanes) -> Lanes {
        let mut out = [0.0; LANES];
        for (((out, mask), yes), no) in out.iter_mut().zip(self.0).zip(yes.0).zip(no.0) {
            *out = f32::from_bits((yes.to_bits() & mask) | (no.to_bits() & !mask));
        }
        Lanes(out)
    }

    #[inline(always)]
    fn any(self) -> bool {
        let mut any = 0;
        for lane in self.0 {
            any |= lane;
        }
        any != 0
    }

    #[inline(always)]
    fn lane(self, lane: usize) -> bool {
        self.0[lane] != 0
    }

    #[inline(always)]
    fn set(&mut self, lane: usize) {
        self.0[lane] = u32::MAX;
    }

    #[inline(always)]
    fn clear(&mut self, lane: usize) {
        self.0[lane] = 0;
    }

    #[inline(always)]
    fn select_mask(self, yes: Mask, no: Mask) -> Mask {
        (self & yes) | (!self & no)
    }

    #[inline(always)]
    fn equals(self, other: Mask) -> Mask {
        !combine(self, other, |a, b| a ^ b)
    }
}

/// A `Vec3` per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LaneVec3<L = Lanes> {
    pub x: L,
    pub y: L,
    pub z: L,
}

impl<L: LaneFloat> LaneVec3<L> {
    pub const ZERO: Self = Self {
        x: L::ZERO,
        y: L::ZERO,
        z: L::ZERO,
    };

    #[inline(always)]
    pub fn set(&mut self, lane: usize, v: Vec3) {
        self.x.set_lane(lane, v.x);
        self.y.set_lane(lane, v.y);
        self.z.set_lane(lane, v.z);
    }

    #[inline(always)]
    pub fn lane(&self, lane: usize) -> Vec3 {
        Vec3::new(self.x.lane(lane), self.y.lane(lane), self.z.lane(lane))
    }

    #[inline(always)]
    pub fn dot(self, other: Self) -> L {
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
    pub fn length_squared(self) -> L {
        self.dot(self)
    }

    #[inline(always)]
    pub fn length(self) -> L {
        self.length_squared().sqrt()
    }

    #[inline(always)]
    pub fn scale(self, by: L) -> Self {
        Self {
            x: self.x * by,
            y: self.y * by,
            z: self.z * by,
        }
    }

    #[inline(always)]
    pub fn divide(self, by: L) -> Self {
        Self {
            x: self.x / by,
            y: self.y / by,
            z: self.z / by,
        }
    }

    /// `0` where every component is finite, NaN where one is not.
    #[inline(always)]
    pub fn non_finite_marker(self) -> L {
        self.x * 0.0 + self.y * 0.0 + self.z * 0.0
    }
}

impl<L: LaneFloat> Add for LaneVec3<L> {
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

impl<L: LaneFloat> Sub for LaneVec3<L> {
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
pub(crate) struct LaneQuat<L = Lanes> {
    pub x: L,
    pub y: L,
    pub z: L,
    pub w: L,
}

impl<L: LaneFloat> LaneQuat<L> {
    pub const IDENTITY: Self = Self {
        x: L::ZERO,
        y: L::ZERO,
        z: L::ZERO,
        w: L::ONE,
    };

    #[inline(always)]
    pub fn set(&mut self, lane: usize, q: Quat) {
        self.x.set_lane(lane, q.x);
        self.y.set_lane(lane, q.y);
        self.z.set_lane(lane, q.z);
        self.w.set_lane(lane, q.w);
    }

    #[inline(always)]
    pub fn lane(&self, lane: usize) -> Quat {
        Quat::from_xyzw(
            self.x.lane(lane),
            self.y.lane(lane),
            self.z.lane(lane),
            self.w.lane(lane),
        )
    }

    /// `(v, w)` scaled to unit length, as `Quat::normalize` does it.
    #[inline(always)]
    pub fn normalized(v: LaneVec3<L>, w: L) -> Self {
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
    pub fn length_squared(self) -> L {
        (self.x * self.x + self.z * self.z) + (self.y * self.y + self.w * self.w)
    }

    #[inline(always)]
    pub fn scale(self, by: L) -> Self {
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
    fn vector(self) -> LaneVec3<L> {
        LaneVec3 {
            x: self.x,
            y: self.y,
            z: self.z,
        }
    }

    /// `self * v`, in the order of glam's SSE2 `Quat::mul_vec3`.
    #[inline(always)]
    pub fn rotate(self, v: LaneVec3<L>) -> LaneVec3<L> {
        let b = self.vector();
        let w = self.w;
        let scaled = v.scale(w * w - b.length_squared());
        let along = b.scale(v.dot(b) * 2.0);
        let across = b.cross(v).scale(w * 2.0);
        (scaled + along) + across
    }

    /// `0` where every component is finite, NaN where one is not.
    #[inline(always)]
    pub fn non_finite_marker(self) -> L {
        self.vector().non_finite_marker() + self.w * 0.0
    }
}

/// The Hamilton product, summed in the order of glam's SSE2 `Quat * Quat`
/// (so lanes and the one-chain solvers round alike on x86).
impl<L: LaneFloat> Mul for LaneQuat<L> {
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
pub(crate) fn rotation_from_cos_sin<L: LaneFloat>(
    axis: LaneVec3<L>,
    cos: L,
    sin: L,
    scale: L,
) -> LaneQuat<L> {
    let positive = cos.ge(L::ZERO);
    let w = positive.select(scale + cos, sin);
    let along = positive.select(sin, scale - cos);
    LaneQuat::normalized(axis.scale(along), w)
}

/// [`super::shortest_arc`] per lane, and the lanes it cannot do (an exact
/// half turn, where the axis is arbitrary).
#[inline(always)]
pub(crate) fn shortest_arc<L: LaneFloat>(
    from: LaneVec3<L>,
    to: LaneVec3<L>,
) -> (LaneQuat<L>, L::Mask) {
    let cross = from.cross(to);
    let dot = from.dot(to);
    let w = dot + 1.0;
    let acute = LaneQuat::normalized(cross, w);
    let obtuse = w.lt(L::splat(0.5));
    if !obtuse.any() {
        return (acute, L::Mask::NONE);
    }
    let sin = cross.length();
    let axis = cross - from.scale(from.dot(cross));
    let reciprocal = L::ONE / axis.length();
    let no_axis = obtuse & !(reciprocal.gt(L::ZERO) & reciprocal.lt(L::splat(f32::INFINITY)));
    let turn = rotation_from_cos_sin(axis.scale(reciprocal), dot, sin, L::ONE);
    (obtuse.select_quat(turn, acute), no_axis)
}
