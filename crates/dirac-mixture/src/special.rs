//! Special functions needed by the closed forms: the exponential integral `E1`.
//!
//! Written here rather than pulled in: it is ~30 lines (series below 1, Lentz continued
//! fraction above), tested against quadrature of its definition, and no maintained pure-Rust
//! crate offers it alongside what else we need.

/// Euler-Mascheroni constant.
pub const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;

/// Exponential integral `E1(x) = int_x^inf e^-t / t dt` for `x > 0` (relative error ~1e-15).
/// Returns `+inf` at `x = 0` and NaN for negative or NaN input.
///
/// ```
/// let e = dirac_mixture::special::expint_e1(1.0);
/// assert!((e - 0.219_383_934_395_520_3).abs() < 1e-15);
/// ```
pub fn expint_e1(x: f64) -> f64 {
    if x.is_nan() || x < 0.0 {
        return f64::NAN;
    }
    if x == 0.0 {
        return f64::INFINITY;
    }
    if x <= 1.0 {
        // E1(x) = -gamma - ln x - sum_{k>=1} (-x)^k / (k k!)
        let mut sum = 0.0;
        let mut term = 1.0;
        for k in 1..60 {
            let kf = k as f64;
            term *= -x / kf;
            let add = term / kf;
            sum += add;
            if add.abs() < 1e-17 * sum.abs() {
                break;
            }
        }
        -EULER_GAMMA - x.ln() - sum
    } else if x > 745.0 {
        0.0
    } else {
        // Modified Lentz evaluation of the continued fraction
        // E1(x) = e^-x / (x + 1 - 1/(x + 3 - 4/(x + 5 - ...)))
        let tiny = 1e-300;
        let mut b = x + 1.0;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..200 {
            let an = -((i * i) as f64);
            b += 2.0;
            d = 1.0 / (an * d + b);
            c = b + an / c;
            let del = c * d;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        h * (-x).exp()
    }
}
