//! The lanes in one AVX register each, for code compiled for AVX2.
//!
//! The portable [`Lanes`](super::Lanes) leave the packing to the compiler,
//! which in a long batch loop packs part of the arithmetic across a
//! quaternion's components, four lanes wide, with shuffles and spills
//! between. Here each operation is one AVX instruction on all eight
//! lanes, and nothing can be repacked.
//!
//! Only for code that runs after `is_x86_feature_detected!("avx2")` and
//! is inlined into a `#[target_feature(enable = "avx2")]` function, as the
//! batches of [`solve_ccd_many`](crate::solvers::solve_ccd_many),
//! [`solve_two_bone_many`](crate::solvers::solve_two_bone_many) and
//! [`solve_aim_many`](crate::solvers::solve_aim_many) are: on another CPU
//! the instructions would fault, and code left out of line (a closure the
//! compiler does not inline, a debug build) makes each operation a call.

use core::arch::x86_64::{
    __m256, _CMP_EQ_OQ, _CMP_GE_OQ, _CMP_GT_OQ, _CMP_LE_OQ, _CMP_LT_OQ, _mm256_add_ps,
    _mm256_and_ps, _mm256_andnot_ps, _mm256_castps_si256, _mm256_castsi256_ps, _mm256_cmp_ps,
    _mm256_div_ps, _mm256_movemask_ps, _mm256_mul_ps, _mm256_or_ps, _mm256_set1_epi32,
    _mm256_set1_ps, _mm256_sqrt_ps, _mm256_srai_epi32, _mm256_sub_ps, _mm256_xor_ps,
};
use core::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use super::{LANES, LaneFloat, LaneMask};

/// One `f32` per lane, in one AVX register.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2Lanes(__m256);

/// One yes or no per lane of [`Avx2Lanes`] (all bits set or none).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2Mask(__m256);

// SAFETY (every `unsafe` block below): the intrinsics need AVX, which the
// module's only callers have checked for (see the module docs).
macro_rules! avx {
    ($body:expr) => {
        unsafe { $body }
    };
}

impl Avx2Lanes {
    #[inline(always)]
    const fn from_array(lanes: [f32; LANES]) -> Self {
        // SAFETY: `__m256` is eight `f32`s.
        Self(unsafe { core::mem::transmute::<[f32; LANES], __m256>(lanes) })
    }

    #[inline(always)]
    fn to_array(self) -> [f32; LANES] {
        // SAFETY: `__m256` is eight `f32`s.
        unsafe { core::mem::transmute::<__m256, [f32; LANES]>(self.0) }
    }
}

impl LaneFloat for Avx2Lanes {
    type Mask = Avx2Mask;
    const ZERO: Self = Self::from_array([0.0; LANES]);
    const ONE: Self = Self::from_array([1.0; LANES]);

    #[inline(always)]
    fn splat(value: f32) -> Self {
        Self(avx!(_mm256_set1_ps(value)))
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        Self(avx!(_mm256_sqrt_ps(self.0)))
    }

    // Ordered, quiet compares: false where a lane is NaN, as `<` is.
    #[inline(always)]
    fn lt(self, other: Self) -> Avx2Mask {
        Avx2Mask(avx!(_mm256_cmp_ps::<_CMP_LT_OQ>(self.0, other.0)))
    }

    #[inline(always)]
    fn le(self, other: Self) -> Avx2Mask {
        Avx2Mask(avx!(_mm256_cmp_ps::<_CMP_LE_OQ>(self.0, other.0)))
    }

    #[inline(always)]
    fn gt(self, other: Self) -> Avx2Mask {
        Avx2Mask(avx!(_mm256_cmp_ps::<_CMP_GT_OQ>(self.0, other.0)))
    }

    #[inline(always)]
    fn ge(self, other: Self) -> Avx2Mask {
        Avx2Mask(avx!(_mm256_cmp_ps::<_CMP_GE_OQ>(self.0, other.0)))
    }

    #[inline(always)]
    fn lane(&self, lane: usize) -> f32 {
        // SAFETY: `__m256` is eight `f32`s.
        let lanes = unsafe { &*(&self.0 as *const __m256 as *const [f32; LANES]) };
        lanes[lane]
    }

    #[inline(always)]
    fn abs(self) -> Self {
        Self(avx!(_mm256_and_ps(
            self.0,
            _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff))
        )))
    }

    /// One lane at a time, as the portable lanes do it (the other lane
    /// where one is NaN): it is rare in the solvers.
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        let (a, b) = (self.to_array(), other.to_array());
        Self::from_array(core::array::from_fn(|lane| a[lane].max(b[lane])))
    }

    /// As the portable lanes: a lane below `min` takes `min`, then one
    /// above `max` takes `max` (NaN stays).
    #[inline(always)]
    fn clamp(self, min: Self, max: Self) -> Self {
        let low = self.lt(min).select(min, self);
        low.gt(max).select(max, low)
    }

    #[inline(always)]
    fn equal_to(self, other: Self) -> Avx2Mask {
        Avx2Mask(avx!(_mm256_cmp_ps::<_CMP_EQ_OQ>(self.0, other.0)))
    }

    #[inline(always)]
    fn sign_bit(self) -> Avx2Mask {
        Avx2Mask(avx!(_mm256_castsi256_ps(_mm256_srai_epi32::<31>(
            _mm256_castps_si256(self.0)
        ))))
    }

    /// Writes the one lane in place (a whole-register blend would make
    /// filling a batch lane by lane a chain of dependent blends).
    #[inline(always)]
    fn set_lane(&mut self, lane: usize, value: f32) {
        assert!(lane < LANES);
        // SAFETY: `lane` is within the register's eight `f32`s.
        unsafe { *(&mut self.0 as *mut __m256 as *mut f32).add(lane) = value };
    }
}

macro_rules! lane_operator {
    ($trait:ident, $method:ident, $intrinsic:ident) => {
        impl $trait for Avx2Lanes {
            type Output = Avx2Lanes;
            #[inline(always)]
            fn $method(self, other: Avx2Lanes) -> Avx2Lanes {
                Avx2Lanes(avx!($intrinsic(self.0, other.0)))
            }
        }
        impl $trait<f32> for Avx2Lanes {
            type Output = Avx2Lanes;
            #[inline(always)]
            fn $method(self, other: f32) -> Avx2Lanes {
                self.$method(Avx2Lanes::splat(other))
            }
        }
    };
}
lane_operator!(Add, add, _mm256_add_ps);
lane_operator!(Sub, sub, _mm256_sub_ps);
lane_operator!(Mul, mul, _mm256_mul_ps);
lane_operator!(Div, div, _mm256_div_ps);

impl Neg for Avx2Lanes {
    type Output = Avx2Lanes;
    /// Flips the sign bit, as `-x` does.
    #[inline(always)]
    fn neg(self) -> Avx2Lanes {
        Avx2Lanes(avx!(_mm256_xor_ps(self.0, _mm256_set1_ps(-0.0))))
    }
}

impl Avx2Mask {
    #[cfg(test)]
    fn bits(self) -> [u32; LANES] {
        // SAFETY: `__m256` is eight 32-bit lanes.
        unsafe { core::mem::transmute::<__m256, [u32; LANES]>(self.0) }
    }

    #[inline(always)]
    fn set_bits(&mut self, lane: usize, bits: u32) {
        assert!(lane < LANES);
        // SAFETY: `lane` is within the register's eight 32-bit lanes.
        unsafe { *(&mut self.0 as *mut __m256 as *mut u32).add(lane) = bits };
    }
}

impl LaneMask<Avx2Lanes> for Avx2Mask {
    // SAFETY: `__m256` is eight 32-bit lanes.
    const NONE: Self =
        Avx2Mask(unsafe { core::mem::transmute::<[u32; LANES], __m256>([0; LANES]) });

    /// Bitwise, as the portable mask selects. Not `vblendvps`: LLVM turns
    /// a blend stored back where its `no` came from into a masked store
    /// (`vmaskmovps`), which AMD CPUs run as slow microcode (the batched
    /// CCD took a third longer that way).
    #[inline(always)]
    fn select(self, yes: Avx2Lanes, no: Avx2Lanes) -> Avx2Lanes {
        Avx2Lanes(avx!(_mm256_or_ps(
            _mm256_and_ps(self.0, yes.0),
            _mm256_andnot_ps(self.0, no.0)
        )))
    }

    #[inline(always)]
    fn any(self) -> bool {
        avx!(_mm256_movemask_ps(self.0)) != 0
    }

    #[inline(always)]
    fn lane(self, lane: usize) -> bool {
        (avx!(_mm256_movemask_ps(self.0)) >> lane) & 1 != 0
    }

    #[inline(always)]
    fn set(&mut self, lane: usize) {
        self.set_bits(lane, u32::MAX);
    }

    #[inline(always)]
    fn clear(&mut self, lane: usize) {
        self.set_bits(lane, 0);
    }

    #[inline(always)]
    fn select_mask(self, yes: Self, no: Self) -> Self {
        (self & yes) | (!self & no)
    }

    #[inline(always)]
    fn equals(self, other: Self) -> Self {
        !Avx2Mask(avx!(_mm256_xor_ps(self.0, other.0)))
    }
}

impl BitAnd for Avx2Mask {
    type Output = Avx2Mask;
    #[inline(always)]
    fn bitand(self, other: Avx2Mask) -> Avx2Mask {
        Avx2Mask(avx!(_mm256_and_ps(self.0, other.0)))
    }
}

impl BitOr for Avx2Mask {
    type Output = Avx2Mask;
    #[inline(always)]
    fn bitor(self, other: Avx2Mask) -> Avx2Mask {
        Avx2Mask(avx!(_mm256_or_ps(self.0, other.0)))
    }
}

impl Not for Avx2Mask {
    type Output = Avx2Mask;
    #[inline(always)]
    fn not(self) -> Avx2Mask {
        Avx2Mask(avx!(_mm256_xor_ps(
            self.0,
            _mm256_castsi256_ps(_mm256_set1_epi32(-1))
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Lanes, Mask};
    use super::*;

    /// Values where IEEE operations differ in their corner cases: zeros of
    /// both signs, infinities, NaN, tiny and huge numbers.
    const EDGES: [f32; 16] = [
        0.0,
        -0.0,
        1.0,
        -1.5,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE / 4.0,
        f32::MAX,
        -f32::MAX,
        1e-30,
        3.0e38,
        0.1,
        -7.25,
        2.0,
    ];

    fn both(values: [f32; LANES]) -> (Lanes, Avx2Lanes) {
        (Lanes(values), Avx2Lanes::from_array(values))
    }

    fn same_bits(portable: Lanes, avx: Avx2Lanes) -> bool {
        portable.0.map(f32::to_bits) == avx.to_array().map(f32::to_bits)
    }

    /// Every bit of every lane the same.
    fn same_mask(portable: Mask, avx: Avx2Mask) -> bool {
        portable.0 == avx.bits()
    }

    /// Every operation the lane types share, on every pair of edge values,
    /// gives the portable lanes' bits: the AVX2 path of a solver is then
    /// the portable path, bit for bit.
    #[test]
    fn operations_match_the_portable_lanes_bit_for_bit() {
        if !std::is_x86_feature_detected!("avx2") {
            println!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        for shift in 0..EDGES.len() {
            let a: [f32; LANES] = core::array::from_fn(|lane| EDGES[lane]);
            let b: [f32; LANES] = core::array::from_fn(|lane| EDGES[(lane + shift) % EDGES.len()]);
            let c: [f32; LANES] = core::array::from_fn(|lane| EDGES[LANES + lane]);
            for (a, b) in [(a, b), (c, b), (b, c)] {
                let ((pa, xa), (pb, xb)) = (both(a), both(b));
                assert!(same_bits(pa + pb, xa + xb));
                assert!(same_bits(pa - pb, xa - xb));
                assert!(same_bits(pa * pb, xa * xb));
                assert!(same_bits(pa / pb, xa / xb));
                assert!(same_bits(pa + 0.5, xa + 0.5));
                assert!(same_bits(pa - 0.5, xa - 0.5));
                assert!(same_bits(pa * -2.0, xa * -2.0));
                assert!(same_bits(-pa, -xa));
                assert!(same_bits(pa.sqrt(), LaneFloat::sqrt(xa)));
                assert!(same_mask(pa.lt(pb), LaneFloat::lt(xa, xb)));
                assert!(same_mask(pa.le(pb), LaneFloat::le(xa, xb)));
                assert!(same_mask(pa.gt(pb), LaneFloat::gt(xa, xb)));
                assert!(same_mask(pa.ge(pb), LaneFloat::ge(xa, xb)));
                assert!(same_mask(pa.equal_to(pb), xa.equal_to(xb)));
                assert!(same_bits(pa.max(pb), xa.max(xb)));
                assert!(same_bits(pa.abs(), xa.abs()));
                assert!(same_mask(pa.sign_bit(), xa.sign_bit()));
                let (pc, xc) = both(c);
                assert!(same_bits(pa.clamp(pc, pb), xa.clamp(xc, xb)));
                let (portable, avx) = (pa.lt(pb), LaneFloat::lt(xa, xb));
                assert!(same_bits(portable.select(pa, pb), avx.select(xa, xb)));
                assert!(same_mask(!portable, !avx));
                let (other, other_avx) = (pb.ge(pa), LaneFloat::ge(xb, xa));
                assert!(same_mask(portable & other, avx & other_avx));
                assert!(same_mask(portable | other, avx | other_avx));
                let (third, third_avx) = (pa.sign_bit(), xa.sign_bit());
                assert!(same_mask(
                    portable.select_mask(other, third),
                    avx.select_mask(other_avx, third_avx)
                ));
                assert!(same_mask(portable.equals(other), avx.equals(other_avx)));
                assert_eq!(portable.any(), avx.any());
            }
        }
    }

    #[test]
    fn lanes_are_read_and_written_one_at_a_time() {
        let mut lanes = Avx2Lanes::ZERO;
        let mut mask = Avx2Mask::NONE;
        for lane in 0..LANES {
            lanes.set_lane(lane, lane as f32 + 0.5);
            if lane % 3 == 0 {
                mask.set(lane);
            }
        }
        mask.clear(3);
        assert_eq!(lanes.to_array(), [0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5]);
        assert_eq!(lanes.lane(6), 6.5);
        if std::is_x86_feature_detected!("avx2") {
            let set: Vec<bool> = (0..LANES).map(|lane| mask.lane(lane)).collect();
            assert_eq!(set, [true, false, false, false, false, false, true, false]);
        }
    }
}
