//! Arctangent, sine and cosine of angles within a quarter turn, inline:
//! the half angles of rotation quaternions taken the short way round
//! (`w >= 0`), which is all the aim's shares of a turn and its clamp
//! need. libm's `atan2f` reduces any argument through two calls (about
//! 130 instructions a call, callgrind); these are a dozen multiplies
//! inline (about 30), within 2.5e-7 rad and 1e-7 of the exact values (the
//! tests below). The sine and cosine cost what `sincosf` does; they are
//! here so that a clamp's angle gives both in one step.
//!
//! The polynomials are Cephes' `atanf` (reduced to `[0, tan(pi/8)]`) and
//! `sinf`/`cosf` (on `[0, pi/4]`), the coefficients of S. L. Moshier's
//! library that musl and many engines carry.

use core::f32::consts::{FRAC_PI_2, FRAC_PI_4};

/// `atan(t)` for `t` in `[0, 1]`.
#[inline(always)]
fn atan_unit(t: f32) -> f32 {
    // Above tan(pi/8), atan(t) = pi/4 + atan((t - 1) / (t + 1)).
    let (base, x) = if t > 0.414_213_57 {
        (FRAC_PI_4, (t - 1.0) / (t + 1.0))
    } else {
        (0.0, t)
    };
    let z = x * x;
    base + ((((8.053_744_5e-2 * z - 1.387_768_6e-1) * z + 1.997_771_1e-1) * z - 3.333_295e-1)
        * z
        * x
        + x)
}

/// The angle (radians, `0` to `pi/2`) whose sine and cosine are in the
/// ratio `sin : cos`, both `>= 0` and not both zero (`atan2(sin, cos)`).
#[inline(always)]
pub(crate) fn quarter_atan2(sin: f32, cos: f32) -> f32 {
    if sin <= cos {
        atan_unit(sin / cos)
    } else {
        FRAC_PI_2 - atan_unit(cos / sin)
    }
}

/// `(sin, cos)` of `x` on `[0, pi/4]`.
#[inline(always)]
fn sin_cos_eighth(x: f32) -> (f32, f32) {
    let z = x * x;
    let sin = ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1) * z * x + x;
    let cos = ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2) * z * z - 0.5 * z + 1.0;
    (sin, cos)
}

/// `(sin, cos)` of an angle `x` in `[0, pi/2]`.
#[inline(always)]
pub(crate) fn quarter_sin_cos(x: f32) -> (f32, f32) {
    if x <= FRAC_PI_4 {
        sin_cos_eighth(x)
    } else {
        let (sin, cos) = sin_cos_eighth(FRAC_PI_2 - x);
        (cos, sin)
    }
}

/// `(sin, cos)` of an angle `x` in `[0, pi]`, from its half angle's
/// (twice its sine and cosine's product, the difference of their squares).
#[inline(always)]
pub(crate) fn half_turn_sin_cos(x: f32) -> (f32, f32) {
    let (sin, cos) = quarter_sin_cos(0.5 * x);
    (2.0 * sin * cos, (cos - sin) * (cos + sin))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Angles across the range, the ends included.
    fn angles(to: f64) -> impl Iterator<Item = f64> {
        let steps = 200_000;
        (0..=steps).map(move |step| step as f64 / steps as f64 * to)
    }

    #[test]
    fn the_arctangent_is_within_2_5e_7_rad() {
        for angle in angles(core::f64::consts::FRAC_PI_2) {
            let (sin, cos) = (angle.sin() as f32, angle.cos() as f32);
            let exact = (sin as f64).atan2(cos as f64);
            let error = (quarter_atan2(sin, cos) as f64 - exact).abs();
            assert!(error <= 2.5e-7, "atan2({sin}, {cos}): off by {error:e}");
        }
        // Tiny angles keep their digits; a zero sine is a zero angle.
        assert_eq!(quarter_atan2(1e-30, 1.0), 1e-30);
        assert_eq!(quarter_atan2(0.0, 1.0), 0.0);
        assert_eq!(quarter_atan2(1.0, 0.0), FRAC_PI_2);
    }

    /// `sin_cos` within `tolerance` of the exact sine and cosine on `[0, to]`.
    fn assert_sin_cos_within(sin_cos: fn(f32) -> (f32, f32), to: f64, tolerance: f64) {
        for angle in angles(to) {
            let x = angle as f32;
            let (sin, cos) = sin_cos(x);
            let x = x as f64;
            assert!((sin as f64 - x.sin()).abs() <= tolerance, "sin {x}");
            assert!((cos as f64 - x.cos()).abs() <= tolerance, "cos {x}");
        }
    }

    #[test]
    fn sine_and_cosine_are_within_1e_7() {
        assert_sin_cos_within(quarter_sin_cos, core::f64::consts::FRAC_PI_2, 1e-7);
        assert_sin_cos_within(half_turn_sin_cos, core::f64::consts::PI, 2.5e-7);
        assert_eq!(quarter_sin_cos(0.0), (0.0, 1.0));
    }
}
