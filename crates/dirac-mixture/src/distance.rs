//! Localized cumulative distributions and the modified Cramér-von Mises distance.
//!
//! With the Gaussian kernel `K(x - m, b) = exp(-||x - m||^2 / (2 b^2))` the LCD of a Dirac
//! mixture is `F(m, b) = sum_j w_j K(x_j - m, b)`, and the distance of two mixtures with weighting
//! `b^(1-N)` on `[0, b_max]` is
//!
//! `D = pi^(N/2) [ sum_xx w_i w_j I(T_ij) - 2 sum_xy w_i v_j I(T_ij) + sum_yy v_i v_j I(T_ij) ]`
//!
//! with `T` the squared distance of a pair and `I(T) = int_0^B b exp(-T / (4 b^2)) db`
//! (closed forms at [`Form`]; the derivations are in the project's docs/math.md in the
//! repository). [`Form`] selects how `I` is evaluated.

use crate::special::{EULER_GAMMA, expint_e1};
use crate::{DiracMixture, Error, Result, Vector};

/// How the kernel-width integral of the distance is evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Form {
    /// Exact for a finite `b_max`: `I(T) = (B^2/2) e^(-T/(4B^2)) - (T/8) E1(T/(4B^2))`.
    Exact {
        /// Upper end of the kernel widths, `> 0`.
        b_max: f64,
    },
    /// The large-`b_max` expansion `I(T) ~ (1/8)[4B^2 - C_b T + T ln T]` with
    /// `C_b = ln(4B^2) - gamma + 1` (the paper prints it without the `+1`, an erratum).
    LargeB {
        /// Upper end of the kernel widths, `> 0`.
        b_max: f64,
    },
    /// The `b_max`-free part `I(T) = (1/8) T ln T`. Equal to the `LargeB` distance exactly when
    /// both mixtures have the same mean (the `B^2` and `C_b T` terms cancel then); in general
    /// `LargeB = MeanMatched + pi^(N/2) C_b ||mean_x - mean_y||^2 / 4`.
    MeanMatched,
}

impl Form {
    fn check(self) -> Result<Self> {
        match self {
            Form::Exact { b_max } | Form::LargeB { b_max } if !(b_max.is_finite() && b_max > 0.0) => {
                Err(Error::InvalidParameter {
                    name: "b_max",
                    reason: format!("must be finite and > 0, got {b_max}"),
                })
            }
            f => Ok(f),
        }
    }

    /// `I(T)` of this form.
    #[inline]
    pub fn pair_integral(self, t: f64) -> f64 {
        match self {
            Form::Exact { b_max } => pair_integral(t, b_max),
            Form::LargeB { b_max } => pair_integral_large_b(t, b_max),
            Form::MeanMatched => 0.125 * t_ln_t(t),
        }
    }

    /// `dI/dT` of this form (finite for `T > 0`; callers skip `T = 0`, where `dT/dx = 0`).
    #[inline]
    pub fn pair_integral_derivative(self, t: f64) -> f64 {
        match self {
            Form::Exact { b_max } => -0.125 * expint_e1(t / (4.0 * b_max * b_max)),
            Form::LargeB { b_max } => 0.125 * (t.ln() + 1.0 - large_b_constant(b_max)),
            Form::MeanMatched => 0.125 * (t.ln() + 1.0),
        }
    }
}

/// `C_b = ln(4 b_max^2) - gamma + 1`, the constant of the large-`b_max` form.
pub fn large_b_constant(b_max: f64) -> f64 {
    (4.0 * b_max * b_max).ln() - EULER_GAMMA + 1.0
}

#[inline]
fn t_ln_t(t: f64) -> f64 {
    if t > 0.0 { t * t.ln() } else { 0.0 }
}

/// Exact pair integral `I(T) = int_0^B b exp(-T/(4b^2)) db` for `T >= 0`.
///
/// ```
/// use dirac_mixture::distance::pair_integral;
/// assert!((pair_integral(0.0, 3.0) - 4.5).abs() < 1e-15);
/// ```
pub fn pair_integral(t: f64, b_max: f64) -> f64 {
    let b2 = b_max * b_max;
    if t <= 0.0 {
        return 0.5 * b2;
    }
    let z = t / (4.0 * b2);
    0.5 * b2 * (-z).exp() - 0.125 * t * expint_e1(z)
}

/// `I(T) - B^2/2`, evaluated without cancellation (the `B^2/2` parts cancel in every distance
/// because the weights of each mixture sum to one).
pub fn pair_integral_reduced(t: f64, b_max: f64) -> f64 {
    let b2 = b_max * b_max;
    if t <= 0.0 {
        return 0.0;
    }
    let z = t / (4.0 * b2);
    0.5 * b2 * (-z).exp_m1() - 0.125 * t * expint_e1(z)
}

/// Large-`b_max` pair integral `(1/8)[4B^2 - C_b T + T ln T]`.
pub fn pair_integral_large_b(t: f64, b_max: f64) -> f64 {
    0.125 * (4.0 * b_max * b_max - large_b_constant(b_max) * t + t_ln_t(t))
}

/// `(I(T) - B^2/2, I'(T))` with one logarithm or exponential integral per pair (the hot loop).
/// `T` must be positive.
#[inline(always)]
fn reduced_and_derivative(form: Form, t: f64) -> (f64, f64) {
    match form {
        Form::Exact { b_max } => {
            let b2 = b_max * b_max;
            let z = t / (4.0 * b2);
            let e1 = expint_e1(z);
            (0.5 * b2 * (-z).exp_m1() - 0.125 * t * e1, -0.125 * e1)
        }
        Form::LargeB { b_max } => {
            let c = large_b_constant(b_max);
            let l = t.ln();
            (0.125 * t * (l - c), 0.125 * (l + 1.0 - c))
        }
        Form::MeanMatched => {
            let l = t.ln();
            (0.125 * t * l, 0.125 * (l + 1.0))
        }
    }
}

/// Like [`Form::pair_integral`] but with the `B^2/2` part removed (it cancels in distances).
#[inline]
fn reduced(form: Form, t: f64) -> f64 {
    match form {
        Form::Exact { b_max } => pair_integral_reduced(t, b_max),
        Form::LargeB { b_max } => 0.125 * (t_ln_t(t) - large_b_constant(b_max) * t),
        Form::MeanMatched => 0.125 * t_ln_t(t),
    }
}

/// The LCD `F(m, b) = sum_j w_j exp(-||x_j - m||^2 / (2 b^2))` of a mixture.
///
/// ```
/// use dirac_mixture::{distance::lcd, DiracMixture, Vector};
/// let dm = DiracMixture::point(Vector::<2>::new(0.0, 0.0))?;
/// assert!((lcd(&dm, &Vector::<2>::new(1.0, 0.0), 1.0) - (-0.5f64).exp()).abs() < 1e-15);
/// # Ok::<(), dirac_mixture::Error>(())
/// ```
pub fn lcd<const D: usize>(dm: &DiracMixture<D>, m: &Vector<D>, b: f64) -> f64 {
    let s = -0.5 / (b * b);
    dm.iter().map(|(x, w)| w * (s * (x - m).norm_squared()).exp()).sum()
}

/// `sum_ij w_i v_j I(T_ij)` with the `B^2/2` part removed.
fn cross_sum<const D: usize>(x: &DiracMixture<D>, y: &DiracMixture<D>, form: Form) -> f64 {
    let mut s = 0.0;
    for (xi, wi) in x.iter() {
        let mut row = 0.0;
        for (yj, vj) in y.iter() {
            row += vj * reduced(form, (xi - yj).norm_squared());
        }
        s += wi * row;
    }
    s
}

/// `sum_ij w_i w_j I(T_ij)` of one mixture with itself, with the `B^2/2` part removed
/// (uses the symmetry: each unordered pair once).
fn self_sum<const D: usize>(x: &DiracMixture<D>, form: Form) -> f64 {
    let p = x.points();
    let w = x.weights();
    let mut s = 0.0;
    for i in 0..p.len() {
        let mut row = 0.0;
        for j in (i + 1)..p.len() {
            row += w[j] * reduced(form, (p[i] - p[j]).norm_squared());
        }
        s += w[i] * row;
    }
    2.0 * s
}

/// `pi^(N/2)`, the factor of every pair term.
#[inline]
pub fn pi_factor(n: usize) -> f64 {
    std::f64::consts::PI.powf(0.5 * n as f64)
}

/// The self term `pi^(N/2) sum_ij v_i v_j I(T_ij)` (without its `B^2/2` part) of a mixture:
/// constant when that mixture is the fixed target of a reduction, so callers cache it and pass
/// it to [`distance_with_gradient_cached`].
pub fn self_term<const D: usize>(y: &DiracMixture<D>, form: Form) -> Result<f64> {
    let form = form.check()?;
    Ok(pi_factor(D) * self_sum(y, form))
}

/// Modified Cramér-von Mises distance between two mixtures.
///
/// # Errors
/// [`Error::InvalidParameter`] for a non-positive or non-finite `b_max`.
///
/// ```
/// use dirac_mixture::{distance::{distance, Form}, DiracMixture, Vector};
/// let x = DiracMixture::uniform(vec![Vector::<2>::new(-1.0, 0.0), Vector::<2>::new(1.0, 0.0)])?;
/// let y = DiracMixture::point(Vector::<2>::new(0.0, 0.0))?;
/// let d = distance(&x, &y, Form::Exact { b_max: 10.0 })?;
/// assert!(d > 0.0);
/// assert!(distance(&x, &x, Form::Exact { b_max: 10.0 })?.abs() < 1e-12);
/// # Ok::<(), dirac_mixture::Error>(())
/// ```
pub fn distance<const D: usize>(x: &DiracMixture<D>, y: &DiracMixture<D>, form: Form) -> Result<f64> {
    let form = form.check()?;
    let d = self_sum(x, form) - 2.0 * cross_sum(x, y, form) + self_sum(y, form);
    Ok(pi_factor(D) * d)
}

/// Distance and its gradient with respect to the positions of `x` (written into `grad`, one
/// vector per component of `x`).
///
/// # Errors
/// [`Error::InvalidParameter`] for a bad `b_max` or a `grad` of the wrong length.
///
/// ```
/// use dirac_mixture::{distance::{distance_with_gradient, Form}, DiracMixture, Vector};
/// let x = DiracMixture::uniform(vec![Vector::<1>::new(-1.0), Vector::<1>::new(1.0)])?;
/// let y = DiracMixture::uniform(vec![Vector::<1>::new(-0.5), Vector::<1>::new(0.5)])?;
/// let mut g = vec![Vector::<1>::zeros(); 2];
/// let d = distance_with_gradient(&x, &y, Form::MeanMatched, &mut g)?;
/// assert!(d > 0.0);
/// assert!(g[0][0] < 0.0 && g[1][0] > 0.0); // moving inwards lowers the distance
/// # Ok::<(), dirac_mixture::Error>(())
/// ```
pub fn distance_with_gradient<const D: usize>(
    x: &DiracMixture<D>,
    y: &DiracMixture<D>,
    form: Form,
    grad: &mut [Vector<D>],
) -> Result<f64> {
    let c = self_term(y, form)?;
    distance_with_gradient_cached(x, y, form, c, grad)
}

/// [`distance_with_gradient`] with the target's self term precomputed by [`self_term`].
///
/// # Errors
/// As [`distance_with_gradient`].
pub fn distance_with_gradient_cached<const D: usize>(
    x: &DiracMixture<D>,
    y: &DiracMixture<D>,
    form: Form,
    y_self_term: f64,
    grad: &mut [Vector<D>],
) -> Result<f64> {
    let form = form.check()?;
    if grad.len() != x.len() {
        return Err(Error::InvalidParameter {
            name: "grad",
            reason: format!("has {} entries for {} components", grad.len(), x.len()),
        });
    }
    let p = x.points();
    let w = x.weights();
    grad.iter_mut().for_each(|g| *g = Vector::<D>::zeros());
    let mut xx = 0.0;
    for i in 0..p.len() {
        for j in (i + 1)..p.len() {
            let d = p[i] - p[j];
            let t = d.norm_squared();
            if t > 0.0 {
                let ww = w[i] * w[j];
                let (v, dv) = reduced_and_derivative(form, t);
                xx += ww * v;
                // d/dx_i of 2 w_i w_j I(T_ij) = 2 w_i w_j I'(T) 2 (x_i - x_j)
                let g = d * (4.0 * ww * dv);
                grad[i] += g;
                grad[j] -= g;
            }
        }
    }
    let mut xy = 0.0;
    for (i, pi) in p.iter().enumerate() {
        let mut gi = Vector::<D>::zeros();
        let mut row = 0.0;
        for (yj, vj) in y.iter() {
            let d = pi - yj;
            let t = d.norm_squared();
            if t > 0.0 {
                let (v, dv) = reduced_and_derivative(form, t);
                row += vj * v;
                gi += d * (vj * dv);
            }
        }
        xy += w[i] * row;
        // d/dx_i of -2 w_i v_j I(T_ij) = -2 w_i v_j I'(T) 2 (x_i - y_j)
        grad[i] -= gi * (4.0 * w[i]);
    }
    let k = pi_factor(D);
    grad.iter_mut().for_each(|g| *g *= k);
    Ok(k * (2.0 * xx - 2.0 * xy) + y_self_term)
}
