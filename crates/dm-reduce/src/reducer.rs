//! The default reducer: whitening, exact mean, L-BFGS and/or Newton, reusable workspace.

use crate::init::{Init, initial_points, recentre, separate_duplicates};
use crate::newton::{Newton, project};
use crate::objective::Objective;
use crate::{Error, Reduce, Reduction, ReductionReport, Result};
use dirac_mixture::lbfgs::{Lbfgs, LbfgsOptions};
use dirac_mixture::{DiracMixture, Vector, Whitening};

/// Levenberg shifts tried per Newton step inside [`Solver::Hybrid`] before handing back to
/// L-BFGS: zero, then two small ones, so a Hessian that is only numerically singular at a
/// minimum still gives a step while a clearly indefinite one (far from a minimum) does not.
const HYBRID_SHIFT_ATTEMPTS: usize = 3;

/// Which optimiser runs from the initial set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// L-BFGS on the projected gradient ([`dirac_mixture::lbfgs`]).
    Lbfgs,
    /// Newton's method with the exact Hessian on the fixed-mean subspace (dense Cholesky).
    Newton,
    /// L-BFGS, then Newton steps to polish the local minimum.
    LbfgsThenNewton,
    /// Rounds of a few L-BFGS iterations followed by Newton steps that are only taken while
    /// the Hessian is positive definite on the subspace: L-BFGS brings the iterate into the
    /// locally convex region cheaply, Newton then converges in a handful of steps.
    Hybrid {
        /// L-BFGS iterations per round.
        lbfgs_iterations: usize,
        /// Maximum rounds.
        rounds: usize,
    },
}

/// Settings of a [`Reducer`]. Build with struct-update syntax from [`Default`] and pass to
/// [`Reducer::new`], which validates them.
#[derive(Debug, Clone, PartialEq)]
pub struct ReducerOptions {
    /// Initialisation strategy for [`Reduce::reduce`] (ignored by [`Reduce::reduce_from`]).
    pub init: Init,
    /// Optimiser.
    pub solver: Solver,
    /// L-BFGS settings (used by [`Solver::Lbfgs`] and [`Solver::LbfgsThenNewton`]).
    pub lbfgs: LbfgsOptions,
    /// Maximum Newton iterations (used by [`Solver::Newton`] and [`Solver::LbfgsThenNewton`]).
    pub newton_iterations: usize,
    /// Newton stops when the largest projected-gradient entry is below this.
    pub newton_gradient_tolerance: f64,
}

impl Default for ReducerOptions {
    fn default() -> Self {
        Self {
            init: Init::default(),
            solver: Solver::Hybrid { lbfgs_iterations: 15, rounds: 40 },
            lbfgs: LbfgsOptions {
                memory: 10,
                max_iterations: 1000,
                gradient_tolerance: 1e-8,
                relative_tolerance: 1e-12,
            },
            newton_iterations: 20,
            newton_gradient_tolerance: 1e-10,
        }
    }
}

impl ReducerOptions {
    fn validate(&self) -> Result<()> {
        let bad = |name, reason: String| Err(Error::InvalidOption { name, reason });
        if self.lbfgs.memory == 0 {
            return bad("lbfgs.memory", "must be at least 1".into());
        }
        if !(self.lbfgs.gradient_tolerance >= 0.0 && self.lbfgs.gradient_tolerance.is_finite()) {
            return bad("lbfgs.gradient_tolerance", format!("must be finite and >= 0, got {}", self.lbfgs.gradient_tolerance));
        }
        if !(self.lbfgs.relative_tolerance >= 0.0 && self.lbfgs.relative_tolerance.is_finite()) {
            return bad("lbfgs.relative_tolerance", format!("must be finite and >= 0, got {}", self.lbfgs.relative_tolerance));
        }
        if !(self.newton_gradient_tolerance >= 0.0 && self.newton_gradient_tolerance.is_finite()) {
            return bad(
                "newton_gradient_tolerance",
                format!("must be finite and >= 0, got {}", self.newton_gradient_tolerance),
            );
        }
        if let Solver::Hybrid { lbfgs_iterations, rounds } = self.solver {
            if lbfgs_iterations == 0 || rounds == 0 {
                return bad("solver", "Hybrid needs lbfgs_iterations >= 1 and rounds >= 1".into());
            }
        }
        let needs_lbfgs = matches!(self.solver, Solver::Lbfgs | Solver::LbfgsThenNewton);
        if needs_lbfgs && self.lbfgs.max_iterations == 0 {
            return bad("lbfgs.max_iterations", "must be at least 1 for an L-BFGS solver".into());
        }
        let needs_newton = matches!(self.solver, Solver::Newton | Solver::LbfgsThenNewton | Solver::Hybrid { .. });
        if needs_newton && self.newton_iterations == 0 {
            return bad("newton_iterations", "must be at least 1 for a Newton solver".into());
        }
        Ok(())
    }
}

/// The reducer of this crate: minimises the modified Cramér-von Mises distance in the input's
/// whitened coordinates with the mean fixed exactly, then maps back.
///
/// Holds its workspace (target buffers, solver memories per problem size), so reusing one
/// reducer for many reductions allocates only the returned mixture once it has warmed up.
///
/// ```
/// use dm_reduce::{Reduce, Reducer};
/// use dirac_mixture::{DiracMixture, Vector};
/// let points: Vec<Vector<2>> = (0..100)
///     .map(|i| { let t = i as f64 * 0.1; Vector::<2>::new(t.sin() * 3.0, t.cos() * 0.01) })
///     .collect();
/// let input = DiracMixture::uniform(points)?;
/// let mut reducer = Reducer::default();
/// let reduced = reducer.reduce(&input, 10)?;
/// assert_eq!(reduced.mixture.len(), 10);
/// assert!((reduced.mixture.mean() - input.mean()).norm() < 1e-12);
/// assert!(reduced.report.converged);
/// # Ok::<(), dm_reduce::Error>(())
/// ```
#[derive(Debug)]
pub struct Reducer<const D: usize> {
    options: ReducerOptions,
    objective: Objective<D>,
    white: Vec<Vector<D>>,
    x: Vec<f64>,
    scratch: Vec<f64>,
    lbfgs: Vec<Lbfgs>,
    newton: Vec<Newton>,
}

impl<const D: usize> Default for Reducer<D> {
    fn default() -> Self {
        Self::with_valid_options(ReducerOptions::default())
    }
}

impl<const D: usize> Reducer<D> {
    /// A reducer with the given options.
    ///
    /// # Errors
    /// [`Error::InvalidOption`] naming the first invalid field.
    ///
    /// ```
    /// use dm_reduce::{Reducer, ReducerOptions, Solver};
    /// let reducer = Reducer::<3>::new(ReducerOptions { solver: Solver::LbfgsThenNewton, ..Default::default() })?;
    /// assert_eq!(reducer.options().solver, Solver::LbfgsThenNewton);
    /// # Ok::<(), dm_reduce::Error>(())
    /// ```
    pub fn new(options: ReducerOptions) -> Result<Self> {
        options.validate()?;
        Ok(Self::with_valid_options(options))
    }

    fn with_valid_options(options: ReducerOptions) -> Self {
        Self {
            options,
            objective: Objective::new(),
            white: Vec::new(),
            x: Vec::new(),
            scratch: Vec::new(),
            lbfgs: Vec::new(),
            newton: Vec::new(),
        }
    }

    /// The options this reducer runs with.
    pub fn options(&self) -> &ReducerOptions {
        &self.options
    }

    /// Shared front part: trivial cases, whitening and the target of the objective.
    fn prepare(&mut self, input: &DiracMixture<D>, count: usize) -> Result<Prepared<D>> {
        if count == 0 {
            return Err(Error::ZeroCount);
        }
        let whitening = Whitening::of(input);
        self.white.clear();
        self.white.extend(input.points().iter().map(|p| whitening.to_white(p)));
        if count >= input.len() {
            let report = ReductionReport { distance: 0.0, iterations: 0, evaluations: 0, converged: true };
            return Ok(Prepared::Done(Reduction { mixture: input.clone(), report }));
        }
        self.objective.set_target_points(self.white.iter().copied(), input.weights());
        if count == 1 {
            let mean = input.mean();
            let mut z = [0.0; D];
            z.copy_from_slice(self.objective.target_mean().as_slice());
            self.scratch.clear();
            self.scratch.resize(D, 0.0);
            let distance = self.objective.value(&z, &mut self.scratch);
            let mixture = DiracMixture::from_parts_unchecked(vec![mean], vec![1.0]);
            let report = ReductionReport { distance, iterations: 0, evaluations: 1, converged: true };
            return Ok(Prepared::Done(Reduction { mixture, report }));
        }
        Ok(Prepared::Ready(whitening))
    }

    fn lbfgs_for(&mut self, n: usize) -> usize {
        if let Some(i) = self.lbfgs.iter().position(|w| w.len() == n) {
            return i;
        }
        self.lbfgs.push(Lbfgs::new(n, self.options.lbfgs.memory));
        self.lbfgs.len() - 1
    }

    fn newton_for(&mut self, n: usize) -> usize {
        if let Some(i) = self.newton.iter().position(|w| w.len() == n) {
            return i;
        }
        self.newton.push(Newton::new(n));
        self.newton.len() - 1
    }

    fn run_lbfgs(&mut self, options: LbfgsOptions) -> dirac_mixture::lbfgs::LbfgsReport {
        let slot = self.lbfgs_for(self.x.len());
        let objective = &self.objective;
        self.lbfgs[slot].minimize(&mut self.x, options, |x, g| {
            let f = objective.value_gradient(x, g);
            project::<D>(g);
            f
        })
    }

    /// Newton from `self.x`; `shift_attempts == 1` stops at the first indefinite Hessian.
    fn run_newton(&mut self, shift_attempts: usize) -> crate::newton::NewtonReport {
        let slot = self.newton_for(self.x.len());
        self.newton[slot].minimize(
            &self.objective,
            &mut self.x,
            self.options.newton_iterations,
            self.options.newton_gradient_tolerance,
            self.options.lbfgs.relative_tolerance,
            shift_attempts,
        )
    }

    /// Optimises `self.x` (whitened, feasible) and maps the result back.
    fn solve(&mut self, input: &DiracMixture<D>, whitening: &Whitening<D>) -> Reduction<D> {
        let mut target_mean = [0.0; D];
        target_mean.copy_from_slice(self.objective.target_mean().as_slice());
        separate_duplicates::<D>(&mut self.x, 1e-3);
        recentre::<D>(&mut self.x, &target_mean);
        let n = self.x.len();
        let (mut iterations, mut evaluations) = (0, 0);
        let mut converged = true;
        let mut value = f64::NAN;
        match self.options.solver {
            Solver::Lbfgs | Solver::LbfgsThenNewton => {
                let r = self.run_lbfgs(self.options.lbfgs);
                iterations += r.iterations;
                evaluations += r.evaluations;
                converged = r.termination.converged();
                value = r.value;
                if self.options.solver == Solver::LbfgsThenNewton {
                    let r = self.run_newton(40);
                    iterations += r.iterations;
                    evaluations += r.evaluations;
                    // Newton only polishes here: the L-BFGS verdict stands unless Newton converged.
                    converged |= r.converged;
                    value = r.value;
                }
            }
            Solver::Newton => {
                let r = self.run_newton(40);
                iterations += r.iterations;
                evaluations += r.evaluations;
                converged = r.converged;
                value = r.value;
            }
            Solver::Hybrid { lbfgs_iterations, rounds } => {
                converged = false;
                let mut lbfgs_total = 0;
                for _ in 0..rounds {
                    let budget = lbfgs_iterations.min(self.options.lbfgs.max_iterations.saturating_sub(lbfgs_total));
                    let mut lbfgs_converged = false;
                    if budget > 0 {
                        let r = self.run_lbfgs(LbfgsOptions { max_iterations: budget, ..self.options.lbfgs });
                        lbfgs_total += r.iterations;
                        iterations += r.iterations;
                        evaluations += r.evaluations;
                        value = r.value;
                        lbfgs_converged = r.termination.converged();
                    }
                    let r = self.run_newton(HYBRID_SHIFT_ATTEMPTS);
                    iterations += r.iterations;
                    evaluations += r.evaluations;
                    value = r.value;
                    // L-BFGS converging on its own ends the search too: Newton then only polished
                    // (or found the Hessian singular there, which does not make the point worse).
                    if r.converged || lbfgs_converged {
                        converged = true;
                        break;
                    }
                    if budget == 0 {
                        break;
                    }
                }
            }
        }
        if !value.is_finite() {
            converged = false;
        }
        // Map back and pin the mean in the original coordinates (rounding of the map).
        let l = n / D;
        let mut points: Vec<Vector<D>> = Vec::with_capacity(l);
        let w = 1.0 / l as f64;
        let mut mean = Vector::<D>::zeros();
        for i in 0..l {
            let z = Vector::<D>::from_column_slice(&self.x[i * D..(i + 1) * D]);
            let p = whitening.from_white(&z);
            mean += p * w;
            points.push(p);
        }
        let shift = input.mean() - mean;
        points.iter_mut().for_each(|p| *p += shift);
        let report = ReductionReport { distance: value, iterations, evaluations, converged };
        Reduction { mixture: DiracMixture::from_parts_unchecked(points, vec![w; l]), report }
    }
}

enum Prepared<const D: usize> {
    Done(Reduction<D>),
    Ready(Whitening<D>),
}

impl<const D: usize> Reduce<D> for Reducer<D> {
    fn reduce(&mut self, input: &DiracMixture<D>, count: usize) -> Result<Reduction<D>> {
        let whitening = match self.prepare(input, count)? {
            Prepared::Done(done) => return Ok(done),
            Prepared::Ready(whitening) => whitening,
        };
        initial_points(self.options.init, &self.white, input.weights(), count, &mut self.x, &mut self.scratch);
        Ok(self.solve(input, &whitening))
    }

    fn reduce_from(&mut self, input: &DiracMixture<D>, init: &DiracMixture<D>) -> Result<Reduction<D>> {
        let whitening = match self.prepare(input, init.len())? {
            Prepared::Done(done) => return Ok(done),
            Prepared::Ready(whitening) => whitening,
        };
        self.x.clear();
        for p in init.points() {
            self.x.extend_from_slice(whitening.to_white(p).as_slice());
        }
        Ok(self.solve(input, &whitening))
    }
}
