//! The default reducer: whitening, exact mean, trust-region Newton (or L-BFGS variants), optional
//! multi-start race, reusable workspace.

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
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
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
    /// Trust-region Newton (Levenberg-Marquardt form) with the exact Hessian on the fixed-mean
    /// subspace, from the start to convergence; at most `newton_iterations` iterations. The
    /// default: fewest evaluations, each computing value, gradient and Hessian in one pass.
    TrustRegion,
}

/// Settings of a [`Reducer`]. Build with struct-update syntax from [`Default`] and pass to
/// [`Reducer::new`], which validates them.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct ReducerOptions {
    /// Initialisation strategy for [`Reduce::reduce`] (ignored by [`Reduce::reduce_from`]).
    pub init: Init,
    /// Optimiser.
    pub solver: Solver,
    /// L-BFGS settings (used by [`Solver::Lbfgs`], [`Solver::LbfgsThenNewton`] and
    /// [`Solver::Hybrid`]; `relative_tolerance` also stops the Newton solvers).
    pub lbfgs: LbfgsOptions,
    /// Maximum Newton iterations (per Newton phase of [`Solver::Hybrid`]; in total for
    /// [`Solver::TrustRegion`], [`Solver::Newton`] and [`Solver::LbfgsThenNewton`]).
    pub newton_iterations: usize,
    /// Newton stops when the largest projected-gradient entry is below this.
    pub newton_gradient_tolerance: f64,
    /// [`Solver::TrustRegion`]: the farthest one point may move in one iteration, in the
    /// input's whitened coordinates (longer steps are scaled down); `f64::INFINITY` (default)
    /// for no limit. Far from a minimum the Newton model is poor where the Hessian is
    /// indefinite, and long steps there are often rejected; `0.3` took 10 % fewer evaluations
    /// on the held-out benchmark inputs at the same distance overall and made the controller's
    /// decisions ~12 % faster, but changes which local minima are found, and with them the
    /// closed-loop results (one PDS collision more on the paper scenario's reference seed), so
    /// it is not the default (figures in the project's docs/benchmarks.md in the repository).
    pub max_step: f64,
    /// Coarse-to-fine: when the input has more than `2 * coarse_factor * L` components, the
    /// solver first runs against the input compressed to `coarse_factor * L` weighted clusters
    /// and then polishes against the full input. `0` disables the coarse phase.
    pub coarse_factor: usize,
    /// Further initialisations tried by [`Reduce::reduce`] after [`init`](Self::init): every
    /// start is optimised to convergence by the configured solver, and the result with the
    /// lowest final distance wins (the earliest start on ties). The problem has many local
    /// minima a fraction of a percent to a few percent apart, and no single start finds the
    /// lowest one on every input (see [`ReducerOptions::thorough`]); the cost is one full
    /// optimisation per start. A start whose initialisation fails is skipped. Empty: a single
    /// start (fastest). Ignored by [`Reduce::reduce_from`] (a warm start is already in a good
    /// basin).
    pub race_starts: Vec<Init>,
    /// Iteration budget of every start in the race (the solver's iteration limit: Newton
    /// iterations, hybrid rounds or L-BFGS iterations); the winner then runs on to convergence.
    /// `0`: every start runs to convergence.
    pub race_iterations: usize,
}

impl Default for ReducerOptions {
    fn default() -> Self {
        Self {
            init: Init::default(),
            solver: Solver::TrustRegion,
            lbfgs: LbfgsOptions {
                memory: 10,
                max_iterations: 1000,
                gradient_tolerance: 1e-8,
                relative_tolerance: 1e-12,
            },
            newton_iterations: 100,
            newton_gradient_tolerance: 1e-10,
            max_step: f64::INFINITY,
            coarse_factor: 0,
            race_starts: Vec::new(),
            race_iterations: 0,
        }
    }
}

impl ReducerOptions {
    /// The default solver with a race of three starts: strided, then weighted k-means++ seeds
    /// (seed 1) with three Lloyd steps, then the same seeds without Lloyd steps; the lowest of
    /// the three converged distances wins. About three times the cost of the default single
    /// start for a lower distance: on 96 held-out benchmark cases of the project (six
    /// sizes, 16 input sets of four kinds, not used to choose the starts) its distance was no
    /// larger than that of KIT's library on 90 (worst 9 % above), the single start's on 66
    /// (worst 24 % above, both on two-mode inputs): the problem has many local minima and which
    /// one a start reaches depends on the solver's path. For offline use or where the distance
    /// matters more than time; the controller uses the default (in its closed loop the race
    /// tripled decision times without a measurable gain; the project's docs/benchmarks.md in the
    /// repository has the figures).
    ///
    /// ```
    /// use dirac_mixture::Vector;
    /// use dm_reduce::{DiracMixture, Reduce, Reducer, ReducerOptions};
    /// // Two clusters of unequal mass, 100 points in 3-D.
    /// let points = (1..=100)
    ///     .map(|i| {
    ///         let (a, b, c) = ((0.8192 * i as f64).fract(), (0.6710 * i as f64).fract(), (0.5497 * i as f64).fract());
    ///         Vector::<3>::new(a + if i % 3 == 0 { 4.0 } else { 0.0 }, b, c)
    ///     })
    ///     .collect();
    /// let input = DiracMixture::uniform(points)?;
    /// let single = Reducer::<3>::default().reduce(&input, 14)?;
    /// let thorough = Reducer::<3>::new(ReducerOptions::thorough())?.reduce(&input, 14)?;
    /// assert!(thorough.report.distance <= single.report.distance);
    /// # Ok::<(), dm_reduce::Error>(())
    /// ```
    pub fn thorough() -> Self {
        Self {
            race_starts: vec![
                Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 3 },
                Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 0 },
            ],
            ..Self::default()
        }
    }

    /// The default solver stopped after [`PLANNING_ITERATIONS`](crate::PLANNING_ITERATIONS)
    /// trust-region iterations: what the controllers reduce with (an approximate minimiser at
    /// about a third of the cost of a converged reduction; see that constant).
    ///
    /// ```
    /// use dm_reduce::{ReducerOptions, PLANNING_ITERATIONS};
    /// let o = ReducerOptions::planning();
    /// assert_eq!(o.newton_iterations, PLANNING_ITERATIONS);
    /// assert_eq!(ReducerOptions { newton_iterations: 100, ..o }, ReducerOptions::default());
    /// ```
    pub fn planning() -> Self {
        Self { newton_iterations: crate::PLANNING_ITERATIONS, ..Self::default() }
    }

    /// These options with the solver's iteration limit set to `budget`.
    fn truncated(&self, budget: usize) -> Self {
        let mut o = self.clone();
        match o.solver {
            Solver::Lbfgs => o.lbfgs.max_iterations = budget,
            Solver::Hybrid { lbfgs_iterations, .. } => {
                o.solver = Solver::Hybrid { lbfgs_iterations, rounds: budget }
            }
            Solver::Newton | Solver::TrustRegion => o.newton_iterations = budget,
            Solver::LbfgsThenNewton => {
                o.lbfgs.max_iterations = budget;
                o.newton_iterations = budget;
            }
        }
        o
    }

    fn validate(&self) -> Result<()> {
        let bad = |name, reason: String| Err(Error::InvalidOption { name, reason });
        if self.lbfgs.memory == 0 {
            return bad("lbfgs.memory", "must be at least 1".into());
        }
        if !(self.lbfgs.gradient_tolerance >= 0.0 && self.lbfgs.gradient_tolerance.is_finite()) {
            return bad(
                "lbfgs.gradient_tolerance",
                format!("must be finite and >= 0, got {}", self.lbfgs.gradient_tolerance),
            );
        }
        if !(self.lbfgs.relative_tolerance >= 0.0 && self.lbfgs.relative_tolerance.is_finite()) {
            return bad(
                "lbfgs.relative_tolerance",
                format!("must be finite and >= 0, got {}", self.lbfgs.relative_tolerance),
            );
        }
        if !(self.newton_gradient_tolerance >= 0.0 && self.newton_gradient_tolerance.is_finite()) {
            return bad(
                "newton_gradient_tolerance",
                format!("must be finite and >= 0, got {}", self.newton_gradient_tolerance),
            );
        }
        if self.max_step.is_nan() || self.max_step <= 0.0 {
            return bad(
                "max_step",
                format!("must be > 0 (f64::INFINITY for no limit), got {}", self.max_step),
            );
        }
        if let Solver::Hybrid { lbfgs_iterations, rounds } = self.solver
            && (lbfgs_iterations == 0 || rounds == 0)
        {
            return bad("solver", "Hybrid needs lbfgs_iterations >= 1 and rounds >= 1".into());
        }
        let needs_lbfgs = matches!(self.solver, Solver::Lbfgs | Solver::LbfgsThenNewton);
        if needs_lbfgs && self.lbfgs.max_iterations == 0 {
            return bad("lbfgs.max_iterations", "must be at least 1 for an L-BFGS solver".into());
        }
        let needs_newton = matches!(
            self.solver,
            Solver::Newton | Solver::LbfgsThenNewton | Solver::Hybrid { .. } | Solver::TrustRegion
        );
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
    coarse: Objective<D>,
    clusters: Vec<Vector<D>>,
    cluster_weights: Vec<f64>,
    white: Vec<Vector<D>>,
    order: Vec<usize>,
    merged_weight: Vec<f64>,
    target_points: Vec<Vector<D>>,
    target_weights: Vec<f64>,
    x: Vec<f64>,
    best_x: Vec<f64>,
    scratch: Vec<f64>,
    lbfgs: Vec<Lbfgs>,
    newton: Vec<Newton>,
    cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// A clone is a reducer with the same options and a fresh workspace: the workspace carries no
/// state from one reduction to the next, so both give the same results (the parallel tree
/// search clones its propagator, reducer included, per subtree).
impl<const D: usize> Clone for Reducer<D> {
    fn clone(&self) -> Self {
        let mut clone = Self::with_valid_options(self.options.clone());
        clone.set_cancel(self.cancel.clone());
        clone
    }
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
            coarse: Objective::new(),
            clusters: Vec::new(),
            cluster_weights: Vec::new(),
            white: Vec::new(),
            order: Vec::new(),
            merged_weight: Vec::new(),
            target_points: Vec::new(),
            target_weights: Vec::new(),
            x: Vec::new(),
            best_x: Vec::new(),
            scratch: Vec::new(),
            lbfgs: Vec::new(),
            newton: Vec::new(),
            cancel: None,
        }
    }

    /// A flag that cancels a running reduction: once it is set (from another thread, e.g. a
    /// signal handler's), the objective's evaluations return at once and
    /// [`reduce`](Reduce::reduce) returns [`Error::Cancelled`]. `None` (the default): never.
    /// The flag stays with the reducer (and its clones) until replaced.
    ///
    /// ```
    /// use std::sync::Arc;
    /// use std::sync::atomic::AtomicBool;
    /// use dirac_mixture::Vector;
    /// use dm_reduce::{DiracMixture, Error, Reduce, Reducer};
    /// let input = DiracMixture::uniform((0..50).map(|i| Vector::<2>::new(i as f64, (i * i % 7) as f64)).collect())?;
    /// let mut reducer = Reducer::<2>::default();
    /// reducer.set_cancel(Some(Arc::new(AtomicBool::new(true))));
    /// assert_eq!(reducer.reduce(&input, 5).unwrap_err(), Error::Cancelled);
    /// reducer.set_cancel(None);
    /// assert_eq!(reducer.reduce(&input, 5)?.mixture.len(), 5);
    /// # Ok::<(), Error>(())
    /// ```
    pub fn set_cancel(&mut self, flag: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>) {
        self.objective.set_cancel(flag.clone());
        self.coarse.set_cancel(flag.clone());
        self.cancel = flag;
    }

    fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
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
        // `Whitening::new` rather than `Whitening::of`: an input whose covariance overflows
        // (coordinates beyond ~1e154) must be an error, not a silent fall-back.
        let whitening = Whitening::new(&input.mean(), &input.covariance())?;
        self.white.clear();
        self.white.extend(input.points().iter().map(|p| whitening.to_white(p)));
        if count >= input.len() {
            let report = ReductionReport { distance: 0.0, iterations: 0, evaluations: 0, converged: true };
            return Ok(Prepared::Done(Reduction { mixture: input.clone(), report }));
        }
        // Coinciding input components (left by resampling) are merged into one target point
        // with the summed weight: the same objective, with fewer pairs to evaluate.
        merge_duplicates(
            input.points(),
            &self.white,
            input.weights(),
            &mut self.order,
            &mut self.merged_weight,
            &mut self.target_points,
            &mut self.target_weights,
        );
        self.objective.set_target_points(self.target_points.iter().copied(), &self.target_weights);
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

    fn run_lbfgs(&mut self, coarse: bool, options: LbfgsOptions) -> dirac_mixture::lbfgs::LbfgsReport {
        let slot = self.lbfgs_for(self.x.len());
        let objective = if coarse { &self.coarse } else { &self.objective };
        self.lbfgs[slot].minimize(&mut self.x, options, |x, g| {
            let f = objective.value_gradient(x, g);
            project::<D>(g);
            f
        })
    }

    /// Newton from `self.x`; `shift_attempts == 1` stops at the first indefinite Hessian.
    fn run_newton(&mut self, coarse: bool, shift_attempts: usize) -> crate::newton::NewtonReport {
        let slot = self.newton_for(self.x.len());
        let objective = if coarse { &self.coarse } else { &self.objective };
        self.newton[slot].minimize(
            objective,
            &mut self.x,
            self.options.newton_iterations,
            self.options.newton_gradient_tolerance,
            self.options.lbfgs.relative_tolerance,
            shift_attempts,
        )
    }

    /// Runs the configured solver on the full (or the coarse) objective from `self.x`.
    /// `polish`: the start is already near a minimum, so a hybrid solver tries Newton first.
    fn optimise(&mut self, coarse: bool, polish: bool) -> Stats {
        let mut stats = Stats { value: f64::NAN, iterations: 0, evaluations: 0, converged: true };
        match self.options.solver {
            Solver::Lbfgs | Solver::LbfgsThenNewton => {
                let r = self.run_lbfgs(coarse, self.options.lbfgs);
                stats.add(r.value, r.iterations, r.evaluations);
                stats.converged = r.termination.converged();
                if self.options.solver == Solver::LbfgsThenNewton {
                    let r = self.run_newton(coarse, 40);
                    stats.add(r.value, r.iterations, r.evaluations);
                    // Newton only polishes here: the L-BFGS verdict stands unless Newton converged.
                    stats.converged |= r.converged;
                }
            }
            Solver::TrustRegion => {
                let slot = self.newton_for(self.x.len());
                let objective = if coarse { &self.coarse } else { &self.objective };
                let r = self.newton[slot].minimize_trust_region(
                    objective,
                    &mut self.x,
                    self.options.newton_iterations,
                    self.options.newton_gradient_tolerance,
                    self.options.lbfgs.relative_tolerance,
                    self.options.max_step,
                );
                stats.add(r.value, r.iterations, r.evaluations);
                stats.converged = r.converged;
            }
            Solver::Newton => {
                let r = self.run_newton(coarse, 40);
                stats.add(r.value, r.iterations, r.evaluations);
                stats.converged = r.converged;
            }
            Solver::Hybrid { lbfgs_iterations, rounds } => {
                stats.converged = false;
                if polish {
                    let r = self.run_newton(coarse, HYBRID_SHIFT_ATTEMPTS);
                    stats.add(r.value, r.iterations, r.evaluations);
                    if r.converged {
                        stats.converged = true;
                        return stats;
                    }
                }
                let mut lbfgs_total = 0;
                for _ in 0..rounds {
                    let budget =
                        lbfgs_iterations.min(self.options.lbfgs.max_iterations.saturating_sub(lbfgs_total));
                    let mut lbfgs_converged = false;
                    if budget > 0 {
                        let r = self
                            .run_lbfgs(coarse, LbfgsOptions { max_iterations: budget, ..self.options.lbfgs });
                        lbfgs_total += r.iterations;
                        stats.add(r.value, r.iterations, r.evaluations);
                        lbfgs_converged = r.termination.converged();
                    }
                    let r = self.run_newton(coarse, HYBRID_SHIFT_ATTEMPTS);
                    stats.add(r.value, r.iterations, r.evaluations);
                    // L-BFGS converging on its own ends the search too: Newton then only polished
                    // (or found the Hessian singular there, which does not make the point worse).
                    if r.converged || lbfgs_converged {
                        stats.converged = true;
                        break;
                    }
                    if budget == 0 {
                        break;
                    }
                }
            }
        }
        stats
    }

    /// Optimises `self.x` (whitened) in place with the mean fixed to the target's.
    fn optimise_start(&mut self, input: &DiracMixture<D>) -> Stats {
        let mut target_mean = [0.0; D];
        target_mean.copy_from_slice(self.objective.target_mean().as_slice());
        separate_duplicates::<D>(&mut self.x, 1e-3);
        let l = self.x.len() / D;
        let (mut iterations, mut evaluations) = (0, 0);
        let factor = self.options.coarse_factor;
        let use_coarse = factor > 0 && input.len() > 2 * factor * l;
        if use_coarse {
            // Coarse phase: the same problem against a compressed target of `factor * L`
            // weighted clusters (several times cheaper per evaluation); it does the long
            // walk from the initial set, the full problem then only needs polishing.
            compress(
                &self.white,
                input.weights(),
                factor * l,
                &mut self.clusters,
                &mut self.cluster_weights,
                &mut self.scratch,
            );
            self.coarse.set_target_points(self.clusters.iter().copied(), &self.cluster_weights);
            let mut coarse_mean = [0.0; D];
            coarse_mean.copy_from_slice(self.coarse.target_mean().as_slice());
            recentre::<D>(&mut self.x, &coarse_mean);
            let stats = self.optimise(true, false);
            iterations += stats.iterations;
            evaluations += stats.evaluations;
        }
        recentre::<D>(&mut self.x, &target_mean);
        let stats = self.optimise(false, use_coarse);
        iterations += stats.iterations;
        evaluations += stats.evaluations;
        let converged = stats.converged && stats.value.is_finite();
        Stats { value: stats.value, iterations, evaluations, converged }
    }

    /// Maps the optimised `self.x` back to the input's coordinates.
    fn finish(
        &self,
        input: &DiracMixture<D>,
        whitening: &Whitening<D>,
        stats: Stats,
    ) -> Result<Reduction<D>> {
        let l = self.x.len() / D;
        // Map back and pin the mean in the original coordinates (rounding of the map).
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
        let report = ReductionReport {
            distance: stats.value,
            iterations: stats.iterations,
            evaluations: stats.evaluations,
            converged: stats.converged,
        };
        // Validates the positions: a non-finite result is an error, never a returned mixture.
        Ok(Reduction { mixture: DiracMixture::uniform(points)?, report })
    }
}

/// Accumulated solver figures of one phase.
struct Stats {
    value: f64,
    iterations: usize,
    evaluations: usize,
    converged: bool,
}

impl Stats {
    fn add(&mut self, value: f64, iterations: usize, evaluations: usize) {
        self.value = value;
        self.iterations += iterations;
        self.evaluations += evaluations;
    }
}

/// Compresses a weighted point set into `count` weighted clusters: strided seeds, then weighted
/// Lloyd steps. Cluster weights are the summed member weights and the centres are the members'
/// weighted means, so the compressed set keeps the weighted mean.
fn compress<const D: usize>(
    points: &[Vector<D>],
    weights: &[f64],
    count: usize,
    centres: &mut Vec<Vector<D>>,
    cluster_weights: &mut Vec<f64>,
    acc: &mut Vec<f64>,
) {
    let m = points.len();
    centres.clear();
    centres.extend((0..count).map(|c| points[c * m / count]));
    for _ in 0..COMPRESS_LLOYD_STEPS {
        acc.clear();
        acc.resize(count * (D + 1), 0.0);
        for (p, &w) in points.iter().zip(weights) {
            let mut best = 0;
            let mut best_d = f64::INFINITY;
            for (c, centre) in centres.iter().enumerate() {
                let d = (p - centre).norm_squared();
                if d < best_d {
                    best_d = d;
                    best = c;
                }
            }
            let a = &mut acc[best * (D + 1)..(best + 1) * (D + 1)];
            for k in 0..D {
                a[k] += w * p[k];
            }
            a[D] += w;
        }
        cluster_weights.clear();
        for (c, centre) in centres.iter_mut().enumerate() {
            let a = &acc[c * (D + 1)..(c + 1) * (D + 1)];
            if a[D] > 0.0 {
                for k in 0..D {
                    centre[k] = a[k] / a[D];
                }
            }
            cluster_weights.push(a[D]);
        }
    }
    let total: f64 = cluster_weights.iter().sum();
    cluster_weights.iter_mut().for_each(|w| *w /= total);
}

/// Merges components at bit-identical positions: writes the whitened position of each distinct
/// component (in the order of first occurrence) with the summed weight of its copies. Sorting
/// indices by position bits finds the copies in `O(M log M)`; buffers are reused.
#[allow(clippy::too_many_arguments)]
fn merge_duplicates<const D: usize>(
    points: &[Vector<D>],
    white: &[Vector<D>],
    weights: &[f64],
    order: &mut Vec<usize>,
    merged_weight: &mut Vec<f64>,
    out_points: &mut Vec<Vector<D>>,
    out_weights: &mut Vec<f64>,
) {
    let m = points.len();
    order.clear();
    order.extend(0..m);
    let key = |i: usize| -> [u64; D] { std::array::from_fn(|k| points[i][k].to_bits()) };
    // Index as the last key: a total order, so the result does not depend on the sort algorithm.
    order.sort_unstable_by(|&a, &b| key(a).cmp(&key(b)).then(a.cmp(&b)));
    merged_weight.clear();
    merged_weight.resize(m, 0.0);
    let mut run_start = 0;
    for r in 0..m {
        let same = r > 0 && key(order[r]) == key(order[run_start]);
        if !same {
            run_start = r;
        }
        // The run's first entry is its smallest index; copies add in index order.
        merged_weight[order[run_start]] += weights[order[r]];
    }
    out_points.clear();
    out_weights.clear();
    for i in 0..m {
        if merged_weight[i] > 0.0 {
            out_points.push(white[i]);
            out_weights.push(merged_weight[i]);
        }
    }
}

/// Lloyd steps of the coarse-target compression.
const COMPRESS_LLOYD_STEPS: usize = 2;

enum Prepared<const D: usize> {
    Done(Reduction<D>),
    Ready(Whitening<D>),
}

impl<const D: usize> Reduce<D> for Reducer<D> {
    fn reduce(&mut self, input: &DiracMixture<D>, count: usize) -> Result<Reduction<D>> {
        let result = self.reduce_uncancelled(input, count);
        if self.cancelled() {
            return Err(Error::Cancelled);
        }
        result
    }

    fn reduce_from(&mut self, input: &DiracMixture<D>, init: &DiracMixture<D>) -> Result<Reduction<D>> {
        let result = self.reduce_from_uncancelled(input, init);
        if self.cancelled() {
            return Err(Error::Cancelled);
        }
        result
    }
}

impl<const D: usize> Reducer<D> {
    fn reduce_uncancelled(&mut self, input: &DiracMixture<D>, count: usize) -> Result<Reduction<D>> {
        let whitening = match self.prepare(input, count)? {
            Prepared::Done(done) => return Ok(done),
            Prepared::Ready(whitening) => whitening,
        };
        initial_points(
            self.options.init,
            &self.white,
            input.weights(),
            count,
            &mut self.x,
            &mut self.scratch,
        )?;
        if self.options.race_starts.is_empty() {
            let stats = self.optimise_start(input);
            return self.finish(input, &whitening, stats);
        }
        // The race: every start gets the truncated budget (or the full one when
        // `race_iterations == 0`); the lowest value wins and, if truncated, runs on to convergence.
        let full = self.options.clone();
        let truncated = full.race_iterations > 0;
        if truncated {
            self.options = full.truncated(full.race_iterations);
        }
        let mut best = self.optimise_start(input);
        self.best_x.clone_from(&self.x);
        let (mut iterations, mut evaluations) = (best.iterations, best.evaluations);
        for k in 0..full.race_starts.len() {
            let init = full.race_starts[k];
            if initial_points(init, &self.white, input.weights(), count, &mut self.x, &mut self.scratch)
                .is_err()
            {
                continue;
            }
            let stats = self.optimise_start(input);
            iterations += stats.iterations;
            evaluations += stats.evaluations;
            // `<`: ties keep the earlier start, and a NaN never wins.
            if stats.value < best.value || !best.value.is_finite() && stats.value.is_finite() {
                best = stats;
                self.best_x.clone_from(&self.x);
            }
        }
        self.x.clone_from(&self.best_x);
        if truncated {
            self.options = full;
            if !best.converged {
                best = self.optimise_start(input);
                iterations += best.iterations;
                evaluations += best.evaluations;
            }
        }
        best.iterations = iterations;
        best.evaluations = evaluations;
        self.finish(input, &whitening, best)
    }

    fn reduce_from_uncancelled(
        &mut self,
        input: &DiracMixture<D>,
        init: &DiracMixture<D>,
    ) -> Result<Reduction<D>> {
        let whitening = match self.prepare(input, init.len())? {
            Prepared::Done(done) => return Ok(done),
            Prepared::Ready(whitening) => whitening,
        };
        self.x.clear();
        for p in init.points() {
            self.x.extend_from_slice(whitening.to_white(p).as_slice());
        }
        let stats = self.optimise_start(input);
        self.finish(input, &whitening, stats)
    }
}
