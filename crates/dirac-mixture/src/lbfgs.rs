//! A small allocation-free L-BFGS minimiser over flat `f64` slices.
//!
//! Used by the Gaussian sampler here and by the reducer in `dm-reduce`. All buffers live in an
//! [`Lbfgs`] workspace allocated once for a problem size and reused across solves (the pattern of
//! OpEn's solver cache), so repeated reductions in a tree search allocate nothing. argmin's
//! L-BFGS was the alternative; its `vec` backend allocates every iteration and its nalgebra
//! backend lags the nalgebra version we use.
//!
//! Constraints: the minimiser works on whatever gradient the objective returns. For a linear
//! equality constraint (e.g. a fixed mean) start feasible and return the gradient projected onto
//! the constraint's null space: every step then stays feasible.

/// Stopping and memory settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct LbfgsOptions {
    /// Number of correction pairs kept.
    pub memory: usize,
    /// Maximum number of iterations.
    pub max_iterations: usize,
    /// Stop when the largest gradient entry is below this.
    pub gradient_tolerance: f64,
    /// Stop when the relative decrease of the objective over one iteration is below this.
    pub relative_tolerance: f64,
}

impl Default for LbfgsOptions {
    fn default() -> Self {
        Self { memory: 10, max_iterations: 500, gradient_tolerance: 1e-9, relative_tolerance: 1e-13 }
    }
}

/// Why a solve stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// Gradient below tolerance.
    GradientTolerance,
    /// Objective stopped decreasing by more than the relative tolerance.
    RelativeTolerance,
    /// The line search found no decrease along a descent direction (numerically converged).
    LineSearchStalled,
    /// Iteration limit reached.
    MaxIterations,
    /// The objective returned a non-finite value at the start.
    NonFiniteStart,
    /// The caller's `stop` callback of [`Lbfgs::minimize_with`] asked to stop.
    Stopped,
}

impl Termination {
    /// Whether this counts as convergence (everything but the iteration limit, a bad start and
    /// a stop by the caller).
    pub fn converged(self) -> bool {
        !matches!(self, Termination::MaxIterations | Termination::NonFiniteStart | Termination::Stopped)
    }
}

/// Outcome of a solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LbfgsReport {
    /// Final objective value.
    pub value: f64,
    /// Iterations performed.
    pub iterations: usize,
    /// Objective evaluations performed.
    pub evaluations: usize,
    /// Why it stopped.
    pub termination: Termination,
}

/// Reusable L-BFGS workspace for problems of one size.
#[derive(Debug, Clone)]
pub struct Lbfgs {
    n: usize,
    s: Vec<Vec<f64>>,
    y: Vec<Vec<f64>>,
    rho: Vec<f64>,
    alpha: Vec<f64>,
    g: Vec<f64>,
    d: Vec<f64>,
    x_trial: Vec<f64>,
    g_trial: Vec<f64>,
}

impl Lbfgs {
    /// Allocates a workspace for `n` unknowns with the given memory.
    pub fn new(n: usize, memory: usize) -> Self {
        let m = memory.max(1);
        Self {
            n,
            s: vec![vec![0.0; n]; m],
            y: vec![vec![0.0; n]; m],
            rho: vec![0.0; m],
            alpha: vec![0.0; m],
            g: vec![0.0; n],
            d: vec![0.0; n],
            x_trial: vec![0.0; n],
            g_trial: vec![0.0; n],
        }
    }

    /// Problem size this workspace serves.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the workspace is for zero unknowns.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Minimises `f` from `x` in place. `f(x, g)` returns the value and writes the gradient.
    /// If `x.len()` differs from the workspace size the workspace is resized (allocating).
    ///
    /// ```
    /// use dirac_mixture::lbfgs::{Lbfgs, LbfgsOptions};
    /// let mut x = vec![3.0, -2.0];
    /// let mut ws = Lbfgs::new(2, 5);
    /// let r = ws.minimize(&mut x, LbfgsOptions::default(), |x, g| {
    ///     g[0] = 2.0 * (x[0] - 1.0);
    ///     g[1] = 20.0 * (x[1] + 0.5);
    ///     (x[0] - 1.0).powi(2) + 10.0 * (x[1] + 0.5).powi(2)
    /// });
    /// assert!(r.termination.converged());
    /// assert!((x[0] - 1.0).abs() < 1e-8 && (x[1] + 0.5).abs() < 1e-8);
    /// ```
    pub fn minimize(
        &mut self,
        x: &mut [f64],
        opts: LbfgsOptions,
        f: impl FnMut(&[f64], &mut [f64]) -> f64,
    ) -> LbfgsReport {
        self.minimize_with(x, opts, f, |_, _| false)
    }

    /// [`Lbfgs::minimize`] with a callback `stop(iterations, value)`, called before every
    /// iteration with the iterations done so far and the current objective value; returning
    /// `true` ends the solve with [`Termination::Stopped`] (`x` holds the current iterate). For
    /// cancellation from another thread and for the caller's own stopping rules.
    ///
    /// ```
    /// use dirac_mixture::lbfgs::{Lbfgs, LbfgsOptions, Termination};
    /// let mut x = vec![3.0];
    /// let r = Lbfgs::new(1, 5).minimize_with(&mut x, LbfgsOptions::default(), |x, g| {
    ///     g[0] = 2.0 * x[0];
    ///     x[0] * x[0]
    /// }, |iterations, _| iterations >= 1);
    /// assert_eq!((r.termination, r.iterations), (Termination::Stopped, 1));
    /// ```
    pub fn minimize_with(
        &mut self,
        x: &mut [f64],
        opts: LbfgsOptions,
        mut f: impl FnMut(&[f64], &mut [f64]) -> f64,
        mut stop: impl FnMut(usize, f64) -> bool,
    ) -> LbfgsReport {
        if x.len() != self.n || self.s.len() != opts.memory.max(1) {
            *self = Self::new(x.len(), opts.memory);
        }
        let m = self.s.len();
        let mut fx = f(x, &mut self.g);
        let mut evaluations = 1;
        if !fx.is_finite() || self.g.iter().any(|v| !v.is_finite()) {
            return LbfgsReport {
                value: fx,
                iterations: 0,
                evaluations,
                termination: Termination::NonFiniteStart,
            };
        }
        let mut stored = 0usize; // number of valid pairs
        let mut head = 0usize; // next slot to write
        let mut iterations = 0;
        let termination = loop {
            if inf_norm(&self.g) <= opts.gradient_tolerance {
                break Termination::GradientTolerance;
            }
            if iterations >= opts.max_iterations {
                break Termination::MaxIterations;
            }
            if stop(iterations, fx) {
                break Termination::Stopped;
            }
            iterations += 1;
            // Two-loop recursion: d = -H g.
            self.d.copy_from_slice(&self.g);
            for k in 0..stored {
                let idx = (head + m - 1 - k) % m;
                let a = self.rho[idx] * dot(&self.s[idx], &self.d);
                self.alpha[idx] = a;
                axpy(-a, &self.y[idx], &mut self.d);
            }
            let gamma = if stored > 0 {
                let idx = (head + m - 1) % m;
                dot(&self.s[idx], &self.y[idx]) / dot(&self.y[idx], &self.y[idx])
            } else {
                1.0 / inf_norm(&self.g).max(1.0)
            };
            self.d.iter_mut().for_each(|v| *v *= gamma);
            for k in (0..stored).rev() {
                let idx = (head + m - 1 - k) % m;
                let b = self.rho[idx] * dot(&self.y[idx], &self.d);
                axpy(self.alpha[idx] - b, &self.s[idx], &mut self.d);
            }
            self.d.iter_mut().for_each(|v| *v = -*v);
            let mut slope = dot(&self.g, &self.d);
            if slope.is_nan() || slope >= 0.0 {
                // Not a descent direction (bad curvature information): restart with steepest descent.
                stored = 0;
                for (d, g) in self.d.iter_mut().zip(&self.g) {
                    *d = -g * gamma.abs().max(1e-12);
                }
                slope = dot(&self.g, &self.d);
                if slope.is_nan() || slope >= 0.0 {
                    break Termination::GradientTolerance;
                }
            }
            // Backtracking line search with the Armijo condition and quadratic/cubic-safe steps.
            let mut step = 1.0;
            let mut accepted = false;
            let mut f_new = fx;
            for _ in 0..40 {
                for i in 0..self.n {
                    self.x_trial[i] = x[i] + step * self.d[i];
                }
                f_new = f(&self.x_trial, &mut self.g_trial);
                evaluations += 1;
                if f_new.is_finite() && f_new <= fx + 1e-4 * step * slope {
                    accepted = true;
                    break;
                }
                // Minimiser of the quadratic through f(0), f'(0), f(step), safeguarded.
                let q = if f_new.is_finite() {
                    -slope * step * step / (2.0 * (f_new - fx - slope * step))
                } else {
                    0.1 * step
                };
                step = q.clamp(0.1 * step, 0.5 * step);
            }
            if !accepted {
                break Termination::LineSearchStalled;
            }
            // Curvature pair.
            let slot = head;
            for i in 0..self.n {
                self.s[slot][i] = self.x_trial[i] - x[i];
                self.y[slot][i] = self.g_trial[i] - self.g[i];
            }
            let sy = dot(&self.s[slot], &self.y[slot]);
            if sy > 1e-16 * dot(&self.y[slot], &self.y[slot]).max(f64::MIN_POSITIVE) && sy > 0.0 {
                self.rho[slot] = 1.0 / sy;
                head = (head + 1) % m;
                stored = (stored + 1).min(m);
            }
            x.copy_from_slice(&self.x_trial);
            self.g.copy_from_slice(&self.g_trial);
            let decrease = fx - f_new;
            fx = f_new;
            if decrease <= opts.relative_tolerance * fx.abs().max(f64::MIN_POSITIVE) {
                break Termination::RelativeTolerance;
            }
        };
        LbfgsReport { value: fx, iterations, evaluations, termination }
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[inline]
fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

#[inline]
fn inf_norm(a: &[f64]) -> f64 {
    a.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}
