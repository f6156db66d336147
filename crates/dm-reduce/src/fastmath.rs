//! A branch-free natural logarithm that the compiler can vectorise.
//!
//! The reduction objective needs `ln T` for every (reduced, input) pair; libm's `ln` is an opaque
//! call per element, which blocks vectorisation and dominates the cost. This one is a handful of
//! integer and floating-point operations without branches or table look-ups, accurate to a few
//! ulp for every positive normal `x`, and deterministic: it uses fused multiply-adds
//! (`f64::mul_add`, exactly rounded on every platform, a single instruction where FMA exists),
//! so every code path gives the same bits.

/// Bit pattern of `sqrt(1/2)`: shifting by it moves the mantissa into `[sqrt(1/2), sqrt(2))`,
/// where the atanh series below converges fastest.
const SQRT_HALF_BITS: u64 = 0x3fe6_a09e_667f_3bcd;
const ONE_BITS: u64 = 0x3ff0_0000_0000_0000;
const MANTISSA_MASK: u64 = 0x000f_ffff_ffff_ffff;
/// `2^52` as bits: OR-ing a small integer into its mantissa converts it to `f64` exactly
/// without an int-to-float instruction (none exists for packed 64-bit integers on SSE2).
const TWO_POW_52_BITS: u64 = 0x4330_0000_0000_0000;
const TWO_POW_52: f64 = 4_503_599_627_370_496.0;

/// `ln(m) = 2 atanh(s) = s * sum_k 2/(2k+1) s^(2k)` with `s = (m-1)/(m+1)`, `|s| <= 0.1716`:
/// ten terms leave a truncation error below `3e-17` relative.
const C: [f64; 10] = [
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
pub(crate) fn ln_positive(x: f64) -> f64 {
    let u = x.to_bits().wrapping_add(ONE_BITS - SQRT_HALF_BITS);
    let exponent = f64::from_bits(TWO_POW_52_BITS | (u >> 52)) - (TWO_POW_52 + 1023.0);
    let m = f64::from_bits((u & MANTISSA_MASK) + SQRT_HALF_BITS);
    let f = m - 1.0;
    let s = f / (2.0 + f);
    let z = s * s;
    let mut p = C[9];
    p = p.mul_add(z, C[8]);
    p = p.mul_add(z, C[7]);
    p = p.mul_add(z, C[6]);
    p = p.mul_add(z, C[5]);
    p = p.mul_add(z, C[4]);
    p = p.mul_add(z, C[3]);
    p = p.mul_add(z, C[2]);
    p = p.mul_add(z, C[1]);
    p = p.mul_add(z, C[0]);
    exponent.mul_add(std::f64::consts::LN_2, s * p)
}

#[cfg(test)]
mod tests {
    use super::ln_positive;

    fn check(x: f64) {
        let exact = x.ln();
        let got = ln_positive(x);
        let tol = 4.0 * f64::EPSILON * exact.abs().max(1e-300) + 1e-300;
        assert!((got - exact).abs() <= tol.max(4.0 * f64::EPSILON), "ln({x}): {got} vs {exact}");
    }

    #[test]
    fn matches_std_ln_over_the_normal_range() {
        let mut x = f64::MIN_POSITIVE;
        while x < 1e300 {
            check(x);
            check(x * 1.234_567);
            x *= 1.7;
        }
        for k in 0..20_000 {
            let x = 0.5 + k as f64 * 1e-4; // dense around 1, where cancellation would show
            check(x);
        }
        check(1.0);
        check(f64::MAX);
        assert!(ln_positive(1.0).abs() < 1e-300);
    }
}
