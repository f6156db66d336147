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

/// An initial inverse-Hessian approximation `H0` for [`Lbfgs::minimize_preconditioned`]: the
/// two-loop recursion applies it where plain L-BFGS scales by `s'y / y'y`. A good `H0` (e.g.
/// the inverses of the Hessian's diagonal blocks) lets the memory pairs correct only what it
/// misses, which can save iterations where the variables have very different curvatures.
pub trait Preconditioner {
    /// Called before every iteration with the iterations done so far and the current iterate;
    /// the place to refresh the approximation (every iteration, or every few).
    fn update(&mut self, iterations: usize, x: &[f64]);
    /// `v <- H0 v`. `H0` must be symmetric positive definite (on the subspace the gradients
    /// live in, for a constrained problem), or the directions may not descend.
    fn apply(&mut self, v: &mut [f64]);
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
    /// `H0 y` of the newest pair (preconditioned solves only).
    h0y: Vec<f64>,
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
            h0y: vec![0.0; n],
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
        f: impl FnMut(&[f64], &mut [f64]) -> f64,
        stop: impl FnMut(usize, f64) -> bool,
    ) -> LbfgsReport {
        self.run(x, opts, f, stop, None)
    }

    /// [`Lbfgs::minimize_with`] with an initial inverse Hessian `H0` ([`Preconditioner`]):
    /// the two-loop recursion applies `gamma H0` with `gamma = s'y / y' H0 y` of the newest
    /// pair (the plain solver's `s'y / y'y` for `H0 = I`), and the first step, or a restart
    /// after a non-descent direction, is `-H0 g`.
    ///
    /// ```
    /// use dirac_mixture::lbfgs::{Lbfgs, LbfgsOptions, Preconditioner};
    /// // f = (x0 - 1)^2 + 1e4 (x1 + 0.5)^2, preconditioned by its exact inverse Hessian.
    /// struct Diagonal;
    /// impl Preconditioner for Diagonal {
    ///     fn update(&mut self, _: usize, _: &[f64]) {}
    ///     fn apply(&mut self, v: &mut [f64]) {
    ///         v[0] /= 2.0;
    ///         v[1] /= 2e4;
    ///     }
    /// }
    /// let mut x = vec![3.0, -2.0];
    /// let r = Lbfgs::new(2, 5).minimize_preconditioned(&mut x, LbfgsOptions::default(), |x, g| {
    ///     g[0] = 2.0 * (x[0] - 1.0);
    ///     g[1] = 2e4 * (x[1] + 0.5);
    ///     (x[0] - 1.0).powi(2) + 1e4 * (x[1] + 0.5).powi(2)
    /// }, &mut Diagonal, |_, _| false);
    /// assert!(r.termination.converged() && r.iterations <= 2);
    /// assert!((x[0] - 1.0).abs() < 1e-8 && (x[1] + 0.5).abs() < 1e-8);
    /// ```
    pub fn minimize_preconditioned(
        &mut self,
        x: &mut [f64],
        opts: LbfgsOptions,
        f: impl FnMut(&[f64], &mut [f64]) -> f64,
        preconditioner: &mut dyn Preconditioner,
        stop: impl FnMut(usize, f64) -> bool,
    ) -> LbfgsReport {
        // Compiled for the machine's instruction set (the memory pairs' dot products and
        // updates are a good part of an iteration at large memories).
        pulp::Arch::new().dispatch(Run { ws: self, x, opts, f, stop, pre: preconditioner })
    }

    /// The solver; `pre == None` is plain L-BFGS, whose arithmetic (and so its results, which
    /// the reducer's callers rely on bit for bit) does not depend on the preconditioned path.
    #[inline(always)]
    fn run(
        &mut self,
        x: &mut [f64],
        opts: LbfgsOptions,
        mut f: impl FnMut(&[f64], &mut [f64]) -> f64,
        mut stop: impl FnMut(usize, f64) -> bool,
        mut pre: Option<&mut dyn Preconditioner>,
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
            if let Some(p) = pre.as_deref_mut() {
                p.update(iterations, x);
            }
            iterations += 1;
            // Two-loop recursion: d = -H g.
            self.d.copy_from_slice(&self.g);
            // The preconditioned path takes a lane-blocked dot product (with 100 pairs the serial
            // sum took a fifth of an iteration of the Gaussian sets' solver); the plain path
            // keeps the serial sum, whose results callers rely on bit for bit.
            let blocked = pre.is_some();
            // (A function, not a closure: closures do not inherit the dispatched instruction set.)
            let dot = DotProduct { blocked };
            for k in 0..stored {
                let idx = (head + m - 1 - k) % m;
                let a = self.rho[idx] * dot.of(&self.s[idx], &self.d);
                self.alpha[idx] = a;
                axpy(-a, &self.y[idx], &mut self.d);
            }
            let gamma = match pre.as_deref_mut() {
                None => {
                    let gamma = if stored > 0 {
                        let idx = (head + m - 1) % m;
                        dot.of(&self.s[idx], &self.y[idx]) / dot.of(&self.y[idx], &self.y[idx])
                    } else {
                        1.0 / inf_norm(&self.g).max(1.0)
                    };
                    self.d.iter_mut().for_each(|v| *v *= gamma);
                    gamma
                }
                Some(p) => {
                    let gamma = if stored > 0 {
                        let idx = (head + m - 1) % m;
                        self.h0y.copy_from_slice(&self.y[idx]);
                        p.apply(&mut self.h0y);
                        let yhy = dot.of(&self.y[idx], &self.h0y);
                        if yhy > 0.0 && yhy.is_finite() {
                            dot.of(&self.s[idx], &self.y[idx]) / yhy
                        } else {
                            1.0
                        }
                    } else {
                        1.0
                    };
                    p.apply(&mut self.d);
                    self.d.iter_mut().for_each(|v| *v *= gamma);
                    gamma
                }
            };
            for k in (0..stored).rev() {
                let idx = (head + m - 1 - k) % m;
                let b = self.rho[idx] * dot.of(&self.y[idx], &self.d);
                axpy(self.alpha[idx] - b, &self.s[idx], &mut self.d);
            }
            self.d.iter_mut().for_each(|v| *v = -*v);
            let mut slope = dot.of(&self.g, &self.d);
            if slope.is_nan() || slope >= 0.0 {
                // Not a descent direction (bad curvature information): restart with steepest descent.
                stored = 0;
                match pre.as_deref_mut() {
                    None => {
                        for (d, g) in self.d.iter_mut().zip(&self.g) {
                            *d = -g * gamma.abs().max(1e-12);
                        }
                    }
                    Some(p) => {
                        for (d, g) in self.d.iter_mut().zip(&self.g) {
                            *d = -g;
                        }
                        p.apply(&mut self.d);
                    }
                }
                slope = dot.of(&self.g, &self.d);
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
            let sy = dot.of(&self.s[slot], &self.y[slot]);
            if sy > 1e-16 * dot.of(&self.y[slot], &self.y[slot]).max(f64::MIN_POSITIVE) && sy > 0.0 {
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

struct Run<'a, F, S> {
    ws: &'a mut Lbfgs,
    x: &'a mut [f64],
    opts: LbfgsOptions,
    f: F,
    stop: S,
    pre: &'a mut dyn Preconditioner,
}

impl<F, S> pulp::WithSimd for Run<'_, F, S>
where
    F: FnMut(&[f64], &mut [f64]) -> f64,
    S: FnMut(usize, f64) -> bool,
{
    type Output = LbfgsReport;
    #[inline(always)]
    fn with_simd<Simd: pulp::Simd>(self, _simd: Simd) -> LbfgsReport {
        self.ws.run(self.x, self.opts, self.f, self.stop, Some(self.pre))
    }
}

#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The dot product of one solve: serial (plain solves) or lane-blocked (preconditioned ones).
#[derive(Clone, Copy)]
struct DotProduct {
    blocked: bool,
}

impl DotProduct {
    #[inline(always)]
    fn of(self, a: &[f64], b: &[f64]) -> f64 {
        if self.blocked { dot_blocked(a, b) } else { dot(a, b) }
    }
}

/// `dot` with eight partial sums added in a fixed order (vectorisable, deterministic).
#[inline(always)]
fn dot_blocked(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let (a_blocks, a_rest) = a.as_chunks::<8>();
    let (b_blocks, b_rest) = b.as_chunks::<8>();
    for (x, y) in a_blocks.iter().zip(b_blocks) {
        for q in 0..8 {
            acc[q] += x[q] * y[q];
        }
    }
    let rest: f64 = a_rest.iter().zip(b_rest).map(|(x, y)| x * y).sum();
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + rest
}

#[inline(always)]
fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

#[inline]
fn inf_norm(a: &[f64]) -> f64 {
    a.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}
