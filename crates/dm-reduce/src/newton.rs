//! Newton's method with the exact Hessian on the fixed-mean subspace, dense Cholesky by `faer`.
//!
//! The unknowns are the `n = D L` coordinates; the constraint `sum_i x_i = const` leaves the
//! subspace `range(P)` with `P = I - (1/L) (1 1^T (x) I_D)`. The step solves
//! `(P H P + alpha (I - P) + mu I) s = -P g`: the `alpha (I - P)` part makes the matrix regular
//! without touching the subspace (so `s` stays in it), and `mu` (Levenberg-style) is raised
//! from zero until the Cholesky factorisation succeeds, which makes the step a descent direction
//! where the problem is not locally convex. Armijo backtracking along `s` follows.

use crate::objective::Objective;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{Conj, MatMut, MatRef, Par};

/// Reusable buffers of the Newton solver for one problem size.
pub(crate) struct Newton {
    n: usize,
    hess: Vec<f64>,
    hess_trial: Vec<f64>,
    row_means: Vec<f64>,
    factor: Vec<f64>,
    grad: Vec<f64>,
    step: Vec<f64>,
    x_trial: Vec<f64>,
    g_trial: Vec<f64>,
    stack: MemBuffer,
}

/// Outcome of a Newton run.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NewtonReport {
    pub value: f64,
    pub iterations: usize,
    pub evaluations: usize,
    /// `false` also when the Hessian was not positive definite on the subspace within the
    /// allowed shifts (the iterate is not yet in a locally convex region).
    pub converged: bool,
}

impl std::fmt::Debug for Newton {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Newton").field("n", &self.n).finish_non_exhaustive()
    }
}

impl Newton {
    pub(crate) fn new(n: usize) -> Self {
        let req = llt::factor::cholesky_in_place_scratch::<f64>(n, Par::Seq, Default::default())
            .or(llt::solve::solve_in_place_scratch::<f64>(n, 1, Par::Seq));
        Self {
            n,
            hess: vec![0.0; n * n],
            hess_trial: vec![0.0; n * n],
            row_means: Vec::new(),
            factor: vec![0.0; n * n],
            grad: vec![0.0; n],
            step: vec![0.0; n],
            x_trial: vec![0.0; n],
            g_trial: vec![0.0; n],
            stack: MemBuffer::new(req),
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.n
    }

    /// Cholesky factor of `hess + shift I` into `factor`; `false` if not positive definite.
    fn factor_shifted(&mut self, shift: f64) -> bool {
        let n = self.n;
        self.factor.copy_from_slice(&self.hess);
        for i in 0..n {
            self.factor[i * n + i] += shift;
        }
        let a = MatMut::from_column_major_slice_mut(&mut self.factor, n, n);
        let stack = MemStack::new(&mut self.stack);
        llt::factor::cholesky_in_place(a, Default::default(), Par::Seq, stack, Default::default()).is_ok()
    }

    /// The step `s = -(factored matrix)^-1 g`, projected onto the fixed-mean subspace, into
    /// `step`; returns the slope `g^T s`.
    fn solve_step<const D: usize>(&mut self) -> f64 {
        let n = self.n;
        for (s, g) in self.step.iter_mut().zip(&self.grad) {
            *s = -g;
        }
        let lfac = MatRef::from_column_major_slice(&self.factor, n, n);
        let rhs = MatMut::from_column_major_slice_mut(&mut self.step, n, 1);
        let stack = MemStack::new(&mut self.stack);
        llt::solve::solve_in_place_with_conj(lfac, Conj::No, rhs, Par::Seq, stack);
        project::<D>(&mut self.step);
        self.step.iter().zip(&self.grad).map(|(s, g)| s * g).sum()
    }

    /// Minimises from `x` (feasible) in place; stops when the largest projected-gradient entry is
    /// below `gradient_tolerance`, when a step decreases the value by less than
    /// `relative_tolerance` relative (near a point where a reduced and an input component
    /// coincide the objective is not twice differentiable and Newton's convergence slows down
    /// to crawling), when no step decreases the value, or after `max_iterations`.
    pub(crate) fn minimize<const D: usize>(
        &mut self,
        objective: &Objective<D>,
        x: &mut [f64],
        max_iterations: usize,
        gradient_tolerance: f64,
        relative_tolerance: f64,
        shift_attempts: usize,
    ) -> NewtonReport {
        let n = self.n;
        debug_assert_eq!(x.len(), n);
        let l = n / D;
        let mut value = objective.value_gradient(x, &mut self.grad);
        project::<D>(&mut self.grad);
        let mut evaluations = 1;
        let mut iterations = 0;
        let converged = loop {
            let gnorm = self.grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
            if gnorm <= gradient_tolerance {
                break true;
            }
            if iterations >= max_iterations || !value.is_finite() {
                break false;
            }
            iterations += 1;
            objective.hessian(x, &mut self.hess);
            project_matrix::<D>(&mut self.hess, n, &mut self.row_means);
            let diag_scale =
                (0..n).map(|i| self.hess[i * n + i].abs()).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
            // alpha (I - P): (I - P) has entries 1/L on the D-diagonals of every block.
            for bi in 0..l {
                for bj in 0..l {
                    for r in 0..D {
                        self.hess[(bj * D + r) * n + bi * D + r] += diag_scale / l as f64;
                    }
                }
            }
            let mut mu = 0.0;
            let mut factored = false;
            for _ in 0..shift_attempts.max(1) {
                if self.factor_shifted(mu) {
                    factored = true;
                    break;
                }
                mu = if mu == 0.0 { 1e-8 * diag_scale } else { mu * 100.0 };
            }
            if !factored {
                break false;
            }
            let slope = self.solve_step::<D>();
            if slope.is_nan() || slope >= 0.0 {
                break true; // no descent direction left at this precision
            }
            let mut t = 1.0;
            let mut accepted = false;
            let mut decrease = 0.0;
            for _ in 0..30 {
                for i in 0..n {
                    self.x_trial[i] = x[i] + t * self.step[i];
                }
                let v = objective.value_gradient(&self.x_trial, &mut self.g_trial);
                evaluations += 1;
                if v.is_finite() && v <= value + 1e-4 * t * slope {
                    decrease = value - v;
                    value = v;
                    accepted = true;
                    break;
                }
                t *= 0.5;
            }
            if !accepted {
                break true; // stalled: numerically at a minimum along the Newton direction
            }
            x.copy_from_slice(&self.x_trial);
            self.grad.copy_from_slice(&self.g_trial);
            project::<D>(&mut self.grad);
            if decrease <= relative_tolerance * value.abs() {
                break true;
            }
        };
        NewtonReport { value, iterations, evaluations, converged }
    }
}

impl Newton {
    /// Trust-region Newton (Levenberg-Marquardt form) from `x` (feasible), in place: the step
    /// solves `(P H P + alpha (I - P) + lambda I) s = -P g`, and `lambda` adapts to how well the
    /// quadratic model predicted the actual decrease (shrunk after good steps, grown after poor
    /// or rejected ones, kept across iterations). Unlike a line search on the pure Newton step,
    /// this makes steady progress where the Hessian is indefinite, so no L-BFGS phase is needed
    /// to reach the locally convex region. A rejected step costs one evaluation and one
    /// factorisation of the same Hessian. No point moves farther than `max_step` in one step
    /// (a longer step is scaled down). Stops as [`minimize`](Self::minimize) does.
    pub(crate) fn minimize_trust_region<const D: usize>(
        &mut self,
        objective: &Objective<D>,
        x: &mut [f64],
        max_iterations: usize,
        gradient_tolerance: f64,
        relative_tolerance: f64,
        max_step: f64,
    ) -> NewtonReport {
        let n = self.n;
        debug_assert_eq!(x.len(), n);
        let l = n / D;
        // Every evaluation computes the Hessian too (one fused pass over the pairs, cheaper than
        // a separate Hessian after each accepted step); rejected steps waste only that surplus.
        let mut value = objective.value_gradient_hessian(x, &mut self.grad, &mut self.hess);
        project::<D>(&mut self.grad);
        let mut evaluations = 1;
        let mut iterations = 0;
        let mut lambda = f64::NAN; // set relative to the Hessian's scale at the first iteration
        let mut need_hessian = true;
        let mut diag_scale = 1.0;
        let converged = loop {
            let gnorm = self.grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
            if gnorm <= gradient_tolerance {
                break true;
            }
            if iterations >= max_iterations || !value.is_finite() {
                break false;
            }
            iterations += 1;
            if need_hessian {
                project_matrix::<D>(&mut self.hess, n, &mut self.row_means);
                diag_scale =
                    (0..n).map(|i| self.hess[i * n + i].abs()).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
                for bi in 0..l {
                    for bj in 0..l {
                        for r in 0..D {
                            self.hess[(bj * D + r) * n + bi * D + r] += diag_scale / l as f64;
                        }
                    }
                }
                if lambda.is_nan() {
                    lambda = TR_INITIAL_LAMBDA * diag_scale;
                }
                need_hessian = false;
            }
            // Factorise with the current lambda, raising it until the matrix is positive definite.
            let mut factored = false;
            for _ in 0..TR_MAX_FACTOR_ATTEMPTS {
                if self.factor_shifted(lambda) {
                    factored = true;
                    break;
                }
                lambda = (lambda * TR_GROW).max(TR_MIN_RAISE * diag_scale);
            }
            if !factored {
                break false;
            }
            let slope = self.solve_step::<D>();
            if slope.is_nan() || slope >= 0.0 {
                break true; // no descent direction left at this precision
            }
            let step_sq: f64 = self.step.iter().map(|s| s * s).sum();
            // Model decrease: -(g^T s + s^T H s / 2) with s^T (H + lambda I) s = -g^T s.
            let mut predicted = 0.5 * (-slope + lambda * step_sq);
            // No point moves farther than `max_step` in one iteration: the step is scaled down
            // (still a descent direction inside the subspace) and the model decrease with it.
            let longest = (0..l)
                .map(|i| self.step[i * D..(i + 1) * D].iter().map(|s| s * s).sum::<f64>())
                .fold(0.0, f64::max)
                .sqrt();
            if longest > max_step {
                let t = max_step / longest;
                self.step.iter_mut().for_each(|s| *s *= t);
                let curvature = -slope - lambda * step_sq; // s^T H s of the unscaled step
                predicted = -(t * slope + 0.5 * t * t * curvature);
            }
            for i in 0..n {
                self.x_trial[i] = x[i] + self.step[i];
            }
            let v = objective.value_gradient_hessian(&self.x_trial, &mut self.g_trial, &mut self.hess_trial);
            evaluations += 1;
            let actual = value - v;
            let rho = if v.is_finite() { actual / predicted } else { f64::NEG_INFINITY };
            if rho > TR_ACCEPT {
                x.copy_from_slice(&self.x_trial);
                self.grad.copy_from_slice(&self.g_trial);
                project::<D>(&mut self.grad);
                value = v;
                std::mem::swap(&mut self.hess, &mut self.hess_trial);
                need_hessian = true;
                if rho > TR_GOOD {
                    lambda *= TR_SHRINK;
                } else if rho < TR_POOR {
                    lambda *= TR_GROW;
                }
                if actual <= relative_tolerance * value.abs() {
                    break true;
                }
            } else {
                if predicted <= relative_tolerance * value.abs() {
                    break true; // the model promises nothing measurable: numerically at a minimum
                }
                lambda = (lambda * TR_GROW).max(TR_MIN_RAISE * diag_scale);
            }
        };
        NewtonReport { value, iterations, evaluations, converged }
    }
}

/// Initial Levenberg parameter of the trust-region Newton, relative to the Hessian's scale.
const TR_INITIAL_LAMBDA: f64 = 1e-3;
/// Smallest raise of the Levenberg parameter, relative to the Hessian's scale.
const TR_MIN_RAISE: f64 = 1e-6;
/// Factor by which the Levenberg parameter grows after a poor or rejected step.
const TR_GROW: f64 = 4.0;
/// Factor by which it shrinks after a step the model predicted well.
const TR_SHRINK: f64 = 0.25;
/// Steps with an actual/predicted decrease ratio above this are accepted.
const TR_ACCEPT: f64 = 1e-4;
/// Ratio above which the model counts as good (lambda shrinks).
const TR_GOOD: f64 = 0.75;
/// Ratio below which it counts as poor (lambda grows).
const TR_POOR: f64 = 0.25;
/// Factorisation attempts per iteration before giving up.
const TR_MAX_FACTOR_ATTEMPTS: usize = 60;

/// Projects a flat point-major vector onto the fixed-mean subspace (removes its mean point).
pub(crate) fn project<const D: usize>(g: &mut [f64]) {
    let l = g.len() / D;
    let mut m = [0.0; D];
    for i in 0..l {
        for k in 0..D {
            m[k] += g[i * D + k];
        }
    }
    for k in 0..D {
        let mk = m[k] / l as f64;
        for i in 0..l {
            g[i * D + k] -= mk;
        }
    }
}

/// `H <- P H P` for a column-major `n x n` matrix: project every column, then every row.
/// Both passes run down contiguous columns (`row_means` holds, per row and coordinate, the mean
/// over the blocks); the sums run over the blocks in the same order as a row-by-row pass would.
fn project_matrix<const D: usize>(h: &mut [f64], n: usize, row_means: &mut Vec<f64>) {
    for c in 0..n {
        project::<D>(&mut h[c * n..(c + 1) * n]);
    }
    let l = n / D;
    // row_means[k * n + r] = (1/L) sum_i h[r, i D + k].
    row_means.clear();
    row_means.resize(D * n, 0.0);
    for i in 0..l {
        for k in 0..D {
            let col = &h[(i * D + k) * n..(i * D + k + 1) * n];
            for (m, v) in row_means[k * n..(k + 1) * n].iter_mut().zip(col) {
                *m += v;
            }
        }
    }
    row_means.iter_mut().for_each(|m| *m /= l as f64);
    for i in 0..l {
        for k in 0..D {
            let col = &mut h[(i * D + k) * n..(i * D + k + 1) * n];
            for (v, m) in col.iter_mut().zip(&row_means[k * n..(k + 1) * n]) {
                *v -= m;
            }
        }
    }
}
