//! Branch-free `ln` and `exp` that the compiler can vectorise (for the large-set kernel of
//! [`crate::gaussian`], and for the reduction objective of `dm-reduce`, which needs `ln T` for
//! every (reduced, input) pair).
//!
//! libm's `ln`/`exp` are opaque calls per element, which block vectorisation. These are a
//! handful of integer and floating-point operations without branches or table look-ups,
//! accurate to a few ulp on their domains, and deterministic: they use fused multiply-adds
//! (`f64::mul_add`, exactly rounded on every platform), so every code path gives the same bits.

/// Bit pattern of `sqrt(1/2)`: shifting by it moves the mantissa into `[sqrt(1/2), sqrt(2))`,
/// where the atanh series below converges fastest.
const SQRT_HALF_BITS: u64 = 0x3fe6_a09e_667f_3bcd;
const ONE_BITS: u64 = 0x3ff0_0000_0000_0000;
const MANTISSA_MASK: u64 = 0x000f_ffff_ffff_ffff;
/// `2^52` as bits: OR-ing a small integer into its mantissa converts it to `f64` exactly
/// without an int-to-float instruction (none exists for packed 64-bit integers on AVX2).
const TWO_POW_52_BITS: u64 = 0x4330_0000_0000_0000;
const TWO_POW_52: f64 = 4_503_599_627_370_496.0;

/// `ln(m) = 2 atanh(s) = s * sum_k 2/(2k+1) s^(2k)` with `s = (m-1)/(m+1)`, `|s| <= 0.1716`:
/// ten terms leave a truncation error below `3e-17` relative.
const LN_C: [f64; 10] = [
    2.0,
    2.0 / 3.0,
    2.0 / 5.0,
    2.0 / 7.0,
    2.0 / 9.0,
    2.0 / 11.0,
    2.0 / 13.0,
    2.0 / 15.0,
    2.0 / 17.0,
    2.0 / 19.0,
];

/// Natural logarithm of a positive normal `x` (callers clamp to at least `f64::MIN_POSITIVE`).
#[inline(always)]
pub fn ln_positive(x: f64) -> f64 {
    let u = x.to_bits().wrapping_add(ONE_BITS - SQRT_HALF_BITS);
    let exponent = f64::from_bits(TWO_POW_52_BITS | (u >> 52)) - (TWO_POW_52 + 1023.0);
    let m = f64::from_bits((u & MANTISSA_MASK) + SQRT_HALF_BITS);
    let f = m - 1.0;
    let s = f / (2.0 + f);
    let z = s * s;
    let mut p = LN_C[9];
    for c in LN_C[..9].iter().rev() {
        p = p.mul_add(z, *c);
    }
    exponent.mul_add(std::f64::consts::LN_2, s * p)
}

/// `1.5 * 2^52`: adding it rounds a value of magnitude below `2^51` to an integer, which then
/// sits in the low mantissa bits.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// `ln 2` split so that `k * LN2_HI` is exact for the `|k| <= 1100` used here (Cody-Waite).
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// Taylor coefficients `1/k!`, `k = 0..=13`: on `|r| <= ln(2)/2` the truncation error is below
/// `5e-18` relative.
const EXP_C: [f64; 14] = [
    1.0,
    1.0,
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5_040.0,
    1.0 / 40_320.0,
    1.0 / 362_880.0,
    1.0 / 3_628_800.0,
    1.0 / 39_916_800.0,
    1.0 / 479_001_600.0,
    1.0 / 6_227_020_800.0,
];

/// `e^x` for `x <= 0`; arguments below `-708` are treated as `-708` (the result, ~3e-308, is
/// far below anything the callers add it to).
#[inline(always)]
pub fn exp_nonpositive(x: f64) -> f64 {
    let x = x.clamp(-708.0, 0.0);
    let shifted = x.mul_add(std::f64::consts::LOG2_E, ROUND_MAGIC);
    let k = shifted - ROUND_MAGIC;
    let r = k.mul_add(-LN2_LO, k.mul_add(-LN2_HI, x));
    let mut p = EXP_C[13];
    for c in EXP_C[..13].iter().rev() {
        p = p.mul_add(r, *c);
    }
    // 2^k from the integer in the low bits of `shifted` (k in [-1022, 0]).
    let scale =
        f64::from_bits(shifted.to_bits().wrapping_sub(ROUND_MAGIC.to_bits()).wrapping_add(1023) << 52);
    p * scale
}

#[cfg(test)]
mod tests {
    use super::{exp_nonpositive, ln_positive};

    #[test]
    fn ln_matches_std_over_the_normal_range() {
        let check = |x: f64| {
            let exact = x.ln();
            let got = ln_positive(x);
            let tol = (4.0 * f64::EPSILON * exact.abs()).max(4.0 * f64::EPSILON);
            assert!((got - exact).abs() <= tol, "ln({x}): {got} vs {exact}");
        };
        let mut x = f64::MIN_POSITIVE;
        while x < 1e300 {
            check(x);
            check(x * 1.234_567);
            x *= 1.7;
        }
        for k in 0..20_000 {
            check(0.5 + k as f64 * 1e-4);
        }
        check(f64::MAX);
    }

    #[test]
    fn exp_matches_std_on_the_non_positive_axis() {
        let mut worst = 0.0f64;
        for k in 0..200_000 {
            let x = -(k as f64) * 3.5e-3;
            let exact = x.exp();
            let got = exp_nonpositive(x);
            worst = worst.max((got - exact).abs() / exact);
        }
        assert!(worst <= 4.0 * f64::EPSILON, "worst relative error {worst:e}");
        for x in [0.0, -1e-300, -1e-12, -0.5 * std::f64::consts::LN_2, -700.0] {
            let (got, exact) = (exp_nonpositive(x), f64::exp(x));
            assert!((got - exact).abs() <= 4.0 * f64::EPSILON * exact, "exp({x}): {got} vs {exact}");
        }
        assert!(exp_nonpositive(-1e6) < 1e-300 && exp_nonpositive(-1e6) >= 0.0);
    }
}
