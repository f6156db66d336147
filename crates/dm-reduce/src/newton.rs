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
            project_matrix::<D>(&mut self.hess, n, l);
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
                self.factor.copy_from_slice(&self.hess);
                for i in 0..n {
                    self.factor[i * n + i] += mu;
                }
                let a = MatMut::from_column_major_slice_mut(&mut self.factor, n, n);
                let stack = MemStack::new(&mut self.stack);
                if llt::factor::cholesky_in_place(a, Default::default(), Par::Seq, stack, Default::default())
                    .is_ok()
                {
                    factored = true;
                    break;
                }
                mu = if mu == 0.0 { 1e-8 * diag_scale } else { mu * 100.0 };
            }
            if !factored {
                break false;
            }
            for (s, g) in self.step.iter_mut().zip(&self.grad) {
                *s = -g;
            }
            {
                let lfac = MatRef::from_column_major_slice(&self.factor, n, n);
                let rhs = MatMut::from_column_major_slice_mut(&mut self.step, n, 1);
                let stack = MemStack::new(&mut self.stack);
                llt::solve::solve_in_place_with_conj(lfac, Conj::No, rhs, Par::Seq, stack);
            }
            project::<D>(&mut self.step);
            let slope: f64 = self.step.iter().zip(&self.grad).map(|(s, g)| s * g).sum();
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
fn project_matrix<const D: usize>(h: &mut [f64], n: usize, _l: usize) {
    for c in 0..n {
        project::<D>(&mut h[c * n..(c + 1) * n]);
    }
    // Rows: the matrix is symmetric, so projecting rows equals projecting columns of the
    // transpose; do it in place over row vectors with stride n.
    let l = n / D;
    for r in 0..n {
        let mut m = [0.0; D];
        for i in 0..l {
            for k in 0..D {
                m[k] += h[(i * D + k) * n + r];
            }
        }
        for k in 0..D {
            let mk = m[k] / l as f64;
            for i in 0..l {
                h[(i * D + k) * n + r] -= mk;
            }
        }
    }
}
