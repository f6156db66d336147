//! Fast, mean-preserving reduction of Dirac mixtures.
//!
//! A reduction turns a [`DiracMixture`] of `M` weighted components into `L` equally weighted
//! components that minimise the modified Cramér-von Mises distance of
//! [`dirac_mixture::distance`] to it, with the mean preserved exactly.
//!
//! # Quick start
//! ```
//! use dirac_mixture::Vector;
//! use dm_reduce::{DiracMixture, Reduce, Reducer};
//!
//! // A weighted 3-D particle set (mm, mm, rad), curved in position, as a particle filter leaves
//! // it (here from a low-discrepancy sequence and a range likelihood).
//! let points: Vec<Vector<3>> = (1..=500)
//!     .map(|i| {
//!         let i = i as f64;
//!         let (a, b, c) = ((0.8192 * i).fract() - 0.5, (0.6710 * i).fract() - 0.5, (0.5497 * i).fract() - 0.5);
//!         Vector::<3>::new(400.0 + 40.0 * a, 150.0 + 20.0 * b + 40.0 * a * a, 0.3 + 0.07 * c + 0.005 * b)
//!     })
//!     .collect();
//! let weights = points.iter().map(|p| (-0.5 * ((p[0] - 410.0) / 15.0).powi(2)).exp() + 1e-3).collect();
//! let particles = DiracMixture::new(points, weights)?;
//!
//! let mut reducer = Reducer::default(); // keep it: its workspace is reused
//! let reduced = reducer.reduce(&particles, 25)?;
//! assert_eq!(reduced.mixture.len(), 25);
//! assert!((reduced.mixture.mean() - particles.mean()).norm() < 1e-9);
//! assert!(reduced.report.converged);
//!
//! // Next control step: warm-start from the previous result (propagated by the caller).
//! let again = reducer.reduce_from(&particles, &reduced.mixture)?;
//! assert!(again.report.evaluations < reduced.report.evaluations);
//! # Ok::<(), dm_reduce::Error>(())
//! ```
//!
//! # How
//! - The problem is solved in the input's own whitened coordinates
//!   ([`dirac_mixture::Whitening`]) and mapped back, so coordinates in different units
//!   (millimetres and radians) do not distort it; results are equivariant under affine maps.
//! - The mean is fixed exactly: the start is re-centred and the optimiser works on the gradient
//!   projected onto the fixed-mean subspace; the result is re-centred once more after mapping
//!   back. With equal means the distance does not depend on `b_max` (it is
//!   [`Form::MeanMatched`](dirac_mixture::distance::Form)).
//! - The objective kernel ([`objective`]) is specialised for this problem (cached target self
//!   term, folded equal weights, lane-blocked layout, branch-free logarithm) and compiled per
//!   instruction set with run-time dispatch.
//! - The default solver ([`Solver::TrustRegion`]) is Newton's method with the exact Hessian on
//!   the fixed-mean subspace (dense Cholesky by `faer`) inside a Levenberg-Marquardt trust
//!   region, evaluating value, gradient and Hessian in one fused pass over the pairs. It beat
//!   L-BFGS and the L-BFGS/Newton hybrid on time at about the same distance (500 -> 25 in
//!   3.1 ms against 4.7-9.2 ms, 20-45 iterations; the figures are in the project's
//!   docs/benchmarks.md in the repository).
//! - Bit-identical input components (copies left by resampling) are merged into one target
//!   point with the summed weight before optimising (the same objective, fewer pairs).
//! - The problem is non-convex with many local minima a fraction of a percent apart;
//!   [`ReducerOptions::race_starts`] optimises further starts and keeps the best, at the cost of
//!   one full optimisation per start (off by default).
//!
//! # Contract
//! The [`Reduce`] trait is what callers (the tree-search controller) take generically;
//! `count == 1` gives the weighted mean exactly, `count >= M` returns the input unchanged,
//! `count == 0` is an error.
//!
//! # Reproducibility
//! A reduction is a deterministic function of its arguments and the reducer's options, bit for
//! bit, independent of what the reducer computed before and of the instruction set the kernel
//! runs on (same operations in the same order on every path). [`Init::KMeansPlusPlus`] draws
//! from a `Xoshiro256PlusPlus` stream with the seed given in its options.
#![deny(missing_docs)]

mod error;
mod init;
mod newton;
pub mod objective;
mod reducer;
mod settings;
#[cfg(test)]
#[path = "../tests/support/synthetic.rs"]
mod synthetic;

pub use dirac_mixture::DiracMixture;
pub use error::{Error, Result};
pub use init::Init;
pub use reducer::{Reducer, ReducerOptions, Solver};
pub use settings::{MAX_ITERATIONS, PLANNING_ITERATIONS, ReducerSettings};

/// A Dirac-mixture reducer.
///
/// Contract shared by every implementation:
/// - `count == 0` is [`Error::ZeroCount`];
/// - `count == 1` returns the weighted mean of `input` exactly (a single Dirac);
/// - `count >= input.len()` returns `input` unchanged (weights included, which then need not be
///   equal), with a report of distance `0`, zero iterations and `converged == true`;
/// - otherwise the result has exactly `count` equally weighted components whose mean equals the
///   input mean to rounding;
/// - the result is a deterministic function of the arguments and the reducer's options (bit for
///   bit, independent of what the reducer computed before).
///
/// `&mut self` lets a reducer own a reusable workspace, so repeated reductions do not allocate
/// in the hot loop once it has grown to the problem size.
pub trait Reduce<const D: usize> {
    /// Reduces `input` to `count` equally weighted components (mean preserved exactly).
    ///
    /// # Errors
    /// [`Error::ZeroCount`] for `count == 0`; implementations may add their own.
    fn reduce(&mut self, input: &DiracMixture<D>, count: usize) -> Result<Reduction<D>>;

    /// Same as [`reduce`](Self::reduce) with `count = init.len()`, starting the optimisation
    /// from the positions of `init` (a warm start, e.g. the previous control step's reduced set
    /// propagated). The weights of `init` are ignored; its mean is moved onto the input's mean
    /// before optimising.
    ///
    /// # Errors
    /// As [`reduce`](Self::reduce).
    fn reduce_from(&mut self, input: &DiracMixture<D>, init: &DiracMixture<D>) -> Result<Reduction<D>>;
}

/// The result of a reduction: the reduced mixture and how it was obtained.
#[derive(Debug, Clone, PartialEq)]
pub struct Reduction<const D: usize> {
    /// The reduced mixture (equally weighted unless the input was returned unchanged).
    pub mixture: DiracMixture<D>,
    /// Solver figures.
    pub report: ReductionReport,
}

/// Solver figures of one reduction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReductionReport {
    /// Final distance between the reduced mixture and the input, measured in the input's
    /// whitened coordinates with the `b_max`-free [`Form::MeanMatched`](dirac_mixture::distance::Form)
    /// (equal to the large-`b_max` distance since the means match).
    pub distance: f64,
    /// Solver iterations (summed over all starts and phases).
    pub iterations: usize,
    /// Objective evaluations (summed over all starts and phases).
    pub evaluations: usize,
    /// Whether the solver stopped on a convergence criterion rather than an iteration limit.
    pub converged: bool,
}

/// The README's examples, compiled and run as doctests.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
