//! LCD-optimal deterministic samples of Gaussian densities.
//!
//! A set of `L` equally weighted points for the standard normal `N(0, I_N)` is found once by
//! minimising the modified Cramér-von Mises distance between the Gaussian and the Dirac
//! mixture, then cached per (dimension, size, kind). A Gaussian `N(m, C)` is sampled by mapping
//! the cached set through the Cholesky factor of `C` (as KIT's toolbox does).
//!
//! Gaussian-vs-Dirac distance (weighting `b^(1-N)` on `[0, b_max]`):
//! `D = pi^(N/2) int_0^B b [ (b^2/(1+b^2))^(N/2) - 2 sum_j w_j (2b^2/(1+2b^2))^(N/2)
//!       exp(-r_j / (2 (1+2b^2))) + sum_ij w_i w_j exp(-T_ij/(4b^2)) ] db`, `r_j = ||y_j||^2`.
//! The Gaussian-Gaussian (D1) and Gaussian-Dirac (D2) parts have no general closed form and are
//! integrated by Gauss-Legendre quadrature in `b` (after removing their `B^2/2` parts, which
//! cancel); the Dirac-Dirac part (D3) is exact ([`crate::distance::pair_integral`]).
//!
//! Kinds ([`SampleKind`]):
//! - [`SampleKind::Optimal`]: the distance-optimal set with mean exactly 0 (its covariance is a
//!   little smaller than `I`, about `0.95 I` for 25 points in 3-D).
//! - [`SampleKind::MomentMatched`] (default): the distance minimised *subject to* mean 0 and
//!   covariance exactly `I` (the points are parametrised through a symmetric whitening, so the
//!   constraint holds to rounding). This is closer to the Gaussian than correcting the optimal
//!   set's covariance afterwards.
//!
//! Initialisation is deterministic (a Halton sequence through Box-Muller), so every call, thread
//! and machine gives the same set.
//!
//! Two solvers, both L-BFGS: below [`LARGE_SET_MIN`] points three starts with tight
//! tolerances and the scalar kernel (the planners' sets, 5 to 25 points, are bit for bit what
//! they always were); from [`LARGE_SET_MIN`] on a vectorised kernel (the pair integral as a
//! short series, branch-free `ln`/`exp`, AVX2 where present), three starts of L-BFGS up to 200
//! points, beyond them one start of L-BFGS preconditioned (except point-symmetric sets) by the
//! inverses of each point's
//! `D x D` Hessian block (refreshed every 20 to 70 iterations) with 100 memory pairs, and a stop
//! once the distance fell by less than 0.02 % over 200 iterations. Each iteration costs
//! `O(L^2)`. Long computations can be stopped through
//! [`standard_normal_set_cancellable`]; counts above [`MAX_SET_COUNT`] are refused up front
//! ([`Error::CountTooLarge`], with [`estimated_seconds`]). A set computed once can be stored
//! and given back ([`StandardNormalSet::from_coordinates`], [`cache_set`]).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

mod kernel;

use crate::distance::{pair_integral_reduced, pi_factor};
use crate::lbfgs::{Lbfgs, LbfgsOptions, Preconditioner};
use crate::quadrature::gauss_legendre;
use crate::special::expint_e1;
use crate::{DiracMixture, Error, Matrix, Result, Vector};
use kernel::SetKernel;

/// The `b_max` used to compute the cached sets.
pub const SET_B_MAX: f64 = 100.0;

/// Deterministic starts per set (the problem is non-convex; three Halton offsets were enough to
/// match or beat KIT's sets at every size we compared: D = 3 with L = 5, 10, 20, 25 and D = 2
/// with L = 12, each measured with our exact distance at `b_max = 100`).
const STARTS: usize = 3;

/// Sets of at least this many points are computed by the large-set solver (a vectorised
/// kernel, three starts up to 200 points and one preconditioned start beyond, a stop on stalled
/// progress); smaller ones by the original three-start solver, whose results the planners' sets
/// (5 to 25 points) keep bit for bit.
pub const LARGE_SET_MIN: usize = 65;

/// Most points of a standard-normal set that [`standard_normal_set`] computes; larger
/// requests fail up front with [`Error::CountTooLarge`] and an estimate of the time.
pub const MAX_SET_COUNT: usize = 2_000;

/// L-BFGS memory of the large-set solver's preconditioned solves. With the block-Jacobi `H0`
/// the pairs only correct the coupling between points, and a long memory keeps converging
/// where 20 pairs stall (3-D, 500 points: 20 pairs ended +0.24 % above the three-start value
/// after 2 200 iterations, 100 pairs +0.01 % after 1 400); the two-loop recursion costs
/// `4 m L D` per iteration, a few per cent of the gradient's `L^2 D`.
const LARGE_MEMORY: usize = 100;
/// L-BFGS memory of [`SetSolver::LargePlain`] (the large-set solver before the preconditioner).
const LARGE_PLAIN_MEMORY: usize = 20;
/// Eigenvalues of a point's Hessian block are raised to at least this fraction of the mean
/// eigenvalue over all points before inverting (away from an optimum a block can be
/// indefinite: the pair part is concave).
const BLOCK_FLOOR: f64 = 1e-2;
/// Iteration cap of the large-set solver (a safety net: the stall rule ends it long before).
const LARGE_MAX_ITERATIONS: usize = 20_000;
/// The large-set solver stops when the distance fell by at most `STALL_TOLERANCE` (relative)
/// over the last `STALL_WINDOW` iterations. Measured on 250 and 500 points in 2-D and 3-D, this
/// stops within 0.01-0.4 % of the value reached by running on until no step decreases it, at a
/// quarter to a half of the iterations (the last 0.4 % in 3-D takes thousands of iterations).
const STALL_WINDOW: usize = 200;
const STALL_TOLERANCE: f64 = 2e-4;
/// Up to this count the large-set solver still runs the three starts (each costs well under a
/// second there) and keeps the best; beyond it one start.
const LARGE_SET_THREE_STARTS_MAX: usize = 200;

/// Estimated CPU seconds to compute a `count`-point set in `dim` dimensions on one core of the
/// project's reference machine (a 2.0 GHz Xeon), from a fit of measured first computations
/// (docs/benchmarks.md): `c(D) (L / 1000)^2.3` with `c(2) = 13.5 s`, growing linearly with the
/// cost of a pair, `(D + 1)` (measured at 1000 points: 13.5 s, 18.4 s and 29.4 s for D = 2, 3,
/// 6; from 250 to 1000 points the time grew as `L^1.8` to `L^2.3`). A rough guide (the
/// iteration count varies with the size by +-50 %), for refusing requests that would run for
/// hours, not a promise.
pub fn estimated_seconds(dim: usize, count: usize) -> f64 {
    let c = 13.5 * (dim as f64 + 1.0) / 3.0;
    c * (count as f64 / 1000.0).powf(2.3)
}

/// `"about 3 minutes"`-style text for a duration in seconds.
fn describe_seconds(s: f64) -> String {
    if s < 1.0 {
        "under a second".into()
    } else if s < 120.0 {
        format!("about {s:.0} seconds")
    } else if s < 7200.0 {
        format!("about {:.0} minutes", s / 60.0)
    } else if s < 2.0 * 86_400.0 {
        format!("about {:.0} hours", s / 3600.0)
    } else if s < 730.0 * 86_400.0 {
        format!("about {:.0} days", s / 86_400.0)
    } else {
        format!("about {:.1e} years", s / (365.25 * 86_400.0))
    }
}

/// Which standard-normal set to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum SampleKind {
    /// Distance-optimal with mean exactly 0 and covariance exactly `I`.
    #[default]
    MomentMatched,
    /// Distance-optimal with mean exactly 0 (covariance slightly below `I`).
    Optimal,
}

/// Options of a standard-normal set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct SetOptions {
    /// Which set.
    pub kind: SampleKind,
    /// Point-symmetric set: points come in pairs `±s` (an odd count adds the origin).
    pub symmetric: bool,
}

/// A cached standard-normal Dirac set.
#[derive(Debug, Clone, PartialEq)]
pub struct StandardNormalSet {
    dim: usize,
    points: Vec<f64>,
    distance: f64,
    options: SetOptions,
}

impl StandardNormalSet {
    /// Dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Number of points.
    pub fn count(&self) -> usize {
        self.points.len() / self.dim
    }
    /// Point `j` as a slice of `dim` coordinates.
    pub fn point(&self, j: usize) -> &[f64] {
        &self.points[j * self.dim..(j + 1) * self.dim]
    }
    /// All coordinates, point-major.
    pub fn coordinates(&self) -> &[f64] {
        &self.points
    }
    /// Distance of the set to `N(0, I)` at `b_max = SET_B_MAX`.
    pub fn distance(&self) -> f64 {
        self.distance
    }
    /// Options it was computed with.
    pub fn options(&self) -> SetOptions {
        self.options
    }
    /// The set as a mixture of statically known dimension.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `D` differs from the set's dimension.
    pub fn to_mixture<const D: usize>(&self) -> Result<DiracMixture<D>> {
        if D != self.dim {
            return Err(Error::InvalidParameter {
                name: "dimension",
                reason: format!("set has dimension {}, requested {D}", self.dim),
            });
        }
        let points = self.points.chunks_exact(D).map(Vector::<D>::from_column_slice).collect();
        DiracMixture::uniform(points)
    }

    /// A set from given coordinates (point-major), e.g. read back from a file: checked to be
    /// one that [`standard_normal_set`] could have returned for `options` — finite, mean 0, and
    /// for [`SampleKind::MomentMatched`] covariance `I` (both to `1e-9`), point-symmetric if
    /// `options.symmetric` — and its distance recomputed.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming what is wrong (`dimension`, `count`, `coordinates`,
    /// `mean`, `covariance`, `symmetry`).
    ///
    /// ```
    /// use dirac_mixture::gaussian::{standard_normal_set, SetOptions, StandardNormalSet};
    /// let set = standard_normal_set(2, 7, SetOptions::default())?;
    /// let back = StandardNormalSet::from_coordinates(2, set.coordinates().to_vec(), SetOptions::default())?;
    /// assert_eq!(back, *set);
    /// let mut shifted = set.coordinates().to_vec();
    /// shifted[0] += 0.1;
    /// assert!(StandardNormalSet::from_coordinates(2, shifted, SetOptions::default()).is_err());
    /// # Ok::<(), dirac_mixture::Error>(())
    /// ```
    pub fn from_coordinates(dim: usize, coordinates: Vec<f64>, options: SetOptions) -> Result<Self> {
        let invalid = |name: &'static str, reason: String| Err(Error::InvalidParameter { name, reason });
        if dim == 0 {
            return invalid("dimension", "must be at least 1".into());
        }
        if coordinates.is_empty() || !coordinates.len().is_multiple_of(dim) {
            return invalid(
                "count",
                format!(
                    "{} coordinates are not a positive multiple of the dimension {dim}",
                    coordinates.len()
                ),
            );
        }
        if let Some(i) = coordinates.iter().position(|v| !v.is_finite()) {
            return invalid(
                "coordinates",
                format!("point {}, coordinate {} is {}", i / dim, i % dim, coordinates[i]),
            );
        }
        let count = coordinates.len() / dim;
        let lf = count as f64;
        let mean: Vec<f64> =
            (0..dim).map(|k| (0..count).map(|j| coordinates[j * dim + k]).sum::<f64>() / lf).collect();
        let worst_mean = mean.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if worst_mean > MOMENT_TOLERANCE {
            return invalid(
                "mean",
                format!("largest mean coordinate is {worst_mean:e}; a standard-normal set has mean 0"),
            );
        }
        if options.kind == SampleKind::MomentMatched && count > 1 {
            let mut worst = 0.0f64;
            for a in 0..dim {
                for b in 0..dim {
                    let c =
                        (0..count).map(|j| coordinates[j * dim + a] * coordinates[j * dim + b]).sum::<f64>()
                            / lf
                            - mean[a] * mean[b];
                    worst = worst.max((c - if a == b { 1.0 } else { 0.0 }).abs());
                }
            }
            if worst > MOMENT_TOLERANCE {
                return invalid(
                    "covariance",
                    format!(
                        "differs from the identity by up to {worst:e}; a moment-matched set has covariance I"
                    ),
                );
            }
        }
        if options.symmetric {
            let half = count / 2;
            let broken = (0..half * dim)
                .find(|&i| (coordinates[i] + coordinates[i + half * dim]).abs() > 1e-12)
                .or_else(|| {
                    (count % 2 == 1)
                        .then(|| (2 * half * dim..count * dim).find(|&i| coordinates[i] != 0.0))
                        .flatten()
                });
            if let Some(i) = broken {
                return invalid(
                    "symmetry",
                    format!(
                        "point {} is not the mirror image its position in a symmetric set requires",
                        i / dim
                    ),
                );
            }
        }
        let quad = BQuadrature::new(dim, SET_B_MAX);
        let distance = if count >= LARGE_SET_MIN {
            let mut kernel = SetKernel::new(dim, count);
            let mut g = vec![0.0; coordinates.len()];
            kernel.distance(&quad, &coordinates, &mut g)
        } else {
            quad.distance(&coordinates, &vec![1.0 / lf; count], None)
        };
        Ok(Self { dim, points: coordinates, distance, options })
    }
}

/// Tolerance on the mean and covariance of a set given to [`StandardNormalSet::from_coordinates`]
/// (computed sets meet theirs to about `1e-15`).
const MOMENT_TOLERANCE: f64 = 1e-9;

/// Puts a set (e.g. one read back with [`StandardNormalSet::from_coordinates`]) into the cache
/// under its dimension, count and options, so [`standard_normal_set`] and [`sample`] use it
/// instead of computing one. If the cache already holds a set for that key, that one stays and
/// is returned.
///
/// ```
/// use dirac_mixture::gaussian::{cache_set, standard_normal_set, SetOptions, StandardNormalSet};
/// let coordinates = vec![-1.0, 1.0]; // two points in 1-D: mean 0, variance 1
/// let set = StandardNormalSet::from_coordinates(1, coordinates, SetOptions::default())?;
/// let cached = cache_set(set);
/// assert_eq!(standard_normal_set(1, 2, SetOptions::default())?.coordinates(), cached.coordinates());
/// # Ok::<(), dirac_mixture::Error>(())
/// ```
pub fn cache_set(set: StandardNormalSet) -> Arc<StandardNormalSet> {
    let slot = cache_slot((set.dim, set.count(), set.options));
    let mut entry = slot.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    Arc::clone(entry.get_or_insert_with(|| Arc::new(set)))
}

type CacheKey = (usize, usize, SetOptions);
/// One cache entry: locked while its set is computed, so concurrent first requests of a key
/// compute it once, while requests of other keys go on.
type Slot = Arc<Mutex<Option<Arc<StandardNormalSet>>>>;

fn cache_slot(key: CacheKey) -> Slot {
    static CACHE: OnceLock<Mutex<HashMap<CacheKey, Slot>>> = OnceLock::new();
    let mut map = CACHE
        .get_or_init(|| Mutex::new(HashMap::new()))
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    Arc::clone(map.entry(key).or_default())
}

/// The LCD-optimal `count`-point set for `N(0, I_dim)`, computed on first use and cached
/// (thread-safe; concurrent first requests compute it once).
///
/// A single point (`count == 1`) is the origin for every kind.
///
/// # Errors
/// [`Error::InvalidParameter`] for `dim == 0`, `count == 0`, or a moment-matched set that cannot
/// have identity covariance (`2 <= count <= dim`, or fewer than `dim` pairs when symmetric).
///
/// ```
/// use dirac_mixture::gaussian::{standard_normal_set, SetOptions};
/// let set = standard_normal_set(2, 5, SetOptions::default())?;
/// assert_eq!(set.count(), 5);
/// let mean: f64 = (0..5).map(|j| set.point(j)[0]).sum::<f64>() / 5.0;
/// assert!(mean.abs() < 1e-12);
/// # Ok::<(), dirac_mixture::Error>(())
/// ```
pub fn standard_normal_set(dim: usize, count: usize, options: SetOptions) -> Result<Arc<StandardNormalSet>> {
    standard_normal_set_cancellable(dim, count, options, &|| false)
}

/// [`standard_normal_set`] with a cancellation hook: `cancel` is called between solver
/// iterations (at least every few milliseconds up to [`MAX_SET_COUNT`] points; the sets up to
/// [`LARGE_SET_MIN`]` - 1` points, which take well under a second, between their starts) and
/// the computation ends with [`Error::Cancelled`] as soon as it returns `true`. Nothing is
/// cached then; a later request computes the set afresh.
///
/// # Errors
/// As [`standard_normal_set`], and [`Error::Cancelled`].
///
/// ```
/// use dirac_mixture::{Error, gaussian::{standard_normal_set_cancellable, SetOptions}};
/// use std::sync::atomic::{AtomicBool, Ordering};
/// let stop = AtomicBool::new(true); // e.g. set by a Ctrl-C handler
/// let r = standard_normal_set_cancellable(3, 400, SetOptions::default(), &|| stop.load(Ordering::Relaxed));
/// assert_eq!(r.unwrap_err(), Error::Cancelled);
/// ```
pub fn standard_normal_set_cancellable(
    dim: usize,
    count: usize,
    options: SetOptions,
    cancel: &dyn Fn() -> bool,
) -> Result<Arc<StandardNormalSet>> {
    check_request(dim, count, options)?;
    let slot = cache_slot((dim, count, options));
    let mut entry = slot.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some(set) = entry.as_ref() {
        return Ok(Arc::clone(set));
    }
    let set = Arc::new(compute_set(dim, count, options, cancel)?);
    *entry = Some(Arc::clone(&set));
    Ok(set)
}

/// Checks a request of [`standard_normal_set`] without computing anything: the dimension, the
/// count, the covariance requirement of moment-matched sets and the size limit.
///
/// # Errors
/// As [`standard_normal_set`] (except [`Error::Cancelled`]).
pub fn check_request(dim: usize, count: usize, options: SetOptions) -> Result<()> {
    if dim == 0 {
        return Err(Error::InvalidParameter { name: "dimension", reason: "must be at least 1".into() });
    }
    if count == 0 {
        return Err(Error::InvalidParameter { name: "count", reason: "must be at least 1".into() });
    }
    let spread = if options.symmetric { count / 2 } else { count - 1 };
    if options.kind == SampleKind::MomentMatched && count > 1 && spread < dim {
        return Err(Error::InvalidParameter {
            name: "count",
            reason: format!(
                "{count} {}points cannot have identity covariance in {dim} dimensions (need at least {}); \
                 use SampleKind::Optimal",
                if options.symmetric { "symmetric " } else { "" },
                if options.symmetric { 2 * dim } else { dim + 1 }
            ),
        });
    }
    if count > MAX_SET_COUNT {
        return Err(Error::CountTooLarge {
            count,
            dim,
            limit: MAX_SET_COUNT,
            estimate: describe_seconds(estimated_seconds(dim, count)),
        });
    }
    Ok(())
}

/// Computes a set without the cache (for benchmarks of the first computation).
///
/// # Errors
/// As [`standard_normal_set`].
#[doc(hidden)]
pub fn compute_uncached(dim: usize, count: usize, options: SetOptions) -> Result<StandardNormalSet> {
    check_request(dim, count, options)?;
    compute_set(dim, count, options, &|| false)
}

/// The two solvers of [`compute_uncached_with`].
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetSolver {
    /// Three starts, tight tolerances, scalar kernel (the one below [`LARGE_SET_MIN`]).
    ThreeStarts,
    /// Vectorised kernel, three starts up to 200 points, beyond them one start with block-Jacobi
    /// preconditioned L-BFGS, stall rule (the one from [`LARGE_SET_MIN`] on).
    Large,
    /// [`SetSolver::Large`] without the preconditioner: plain L-BFGS with 20 pairs (the solver
    /// of these sizes before the preconditioner, for comparisons).
    LargePlain,
}

/// Work done by one computation of [`compute_uncached_stats`].
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SolveStats {
    /// L-BFGS iterations, summed over the starts.
    pub iterations: usize,
    /// Objective (distance and gradient) evaluations, summed over the starts.
    pub evaluations: usize,
    /// Starts run.
    pub starts: usize,
}

/// [`compute_uncached_with`] that also reports the iterations (for the solver comparisons).
///
/// # Errors
/// As [`standard_normal_set`].
#[doc(hidden)]
pub fn compute_uncached_stats(
    dim: usize,
    count: usize,
    options: SetOptions,
    solver: SetSolver,
) -> Result<(StandardNormalSet, SolveStats)> {
    check_request(dim, count, options)?;
    match solver {
        SetSolver::ThreeStarts => compute_set_small(dim, count, options, &|| false),
        SetSolver::Large => compute_set_large(dim, count, options, &|| false, preconditioned(count, options)),
        SetSolver::LargePlain => compute_set_large(dim, count, options, &|| false, false),
    }
}

/// Computes a set without the cache with the given solver, whatever the count (for the
/// comparisons of the two solvers and the tests pinning the small sets' results).
///
/// # Errors
/// As [`standard_normal_set`].
#[doc(hidden)]
pub fn compute_uncached_with(
    dim: usize,
    count: usize,
    options: SetOptions,
    solver: SetSolver,
) -> Result<StandardNormalSet> {
    compute_uncached_stats(dim, count, options, solver).map(|(set, _)| set)
}

/// The standard-normal set as a mixture of static dimension `D`.
///
/// # Errors
/// As [`standard_normal_set`].
pub fn standard_normal<const D: usize>(count: usize, options: SetOptions) -> Result<DiracMixture<D>> {
    standard_normal_set(D, count, options)?.to_mixture()
}

/// `count` deterministic samples of `N(mean, cov)` (default kind: moment-matched, so the sample
/// mean and covariance equal `mean` and `cov` to rounding).
///
/// # Errors
/// [`Error::NotPositiveDefinite`] if `cov` has no Cholesky factor; [`Error::NonFiniteArgument`];
/// [`Error::InvalidParameter`] for `count == 0`.
///
/// ```
/// use dirac_mixture::{gaussian::sample, Matrix, Vector};
/// let cov = Matrix::<2>::new(4.0, 1.0, 1.0, 2.0);
/// let dm = sample(&Vector::<2>::new(1.0, -1.0), &cov, 10)?;
/// assert!((dm.mean() - Vector::<2>::new(1.0, -1.0)).norm() < 1e-12);
/// assert!((dm.covariance() - cov).norm() < 1e-12);
/// # Ok::<(), dirac_mixture::Error>(())
/// ```
pub fn sample<const D: usize>(mean: &Vector<D>, cov: &Matrix<D>, count: usize) -> Result<DiracMixture<D>> {
    sample_with(mean, cov, count, SetOptions::default())
}

/// [`sample`] with explicit [`SetOptions`].
///
/// # Errors
/// As [`sample`].
pub fn sample_with<const D: usize>(
    mean: &Vector<D>,
    cov: &Matrix<D>,
    count: usize,
    options: SetOptions,
) -> Result<DiracMixture<D>> {
    if mean.iter().chain(cov.iter()).any(|v| !v.is_finite()) {
        return Err(Error::NonFiniteArgument { what: "mean or covariance" });
    }
    let chol = nalgebra::Cholesky::new(*cov).ok_or(Error::NotPositiveDefinite)?;
    let set = standard_normal_set(D, count, options)?;
    map_set(mean, &chol.l(), &set)
}

/// Samples of `N(mean, cov)` from a given standard-normal set (e.g. one read from a file):
/// the set mapped through the Cholesky factor of `cov`, as [`sample_with`] does.
///
/// # Errors
/// [`Error::InvalidParameter`] if the set's dimension is not `D`; otherwise as [`sample`].
///
/// ```
/// use dirac_mixture::{gaussian::{sample_from_set, standard_normal_set, SetOptions}, Matrix, Vector};
/// let set = standard_normal_set(2, 6, SetOptions::default())?;
/// let dm = sample_from_set(&Vector::<2>::new(1.0, 2.0), &Matrix::<2>::identity(), &set)?;
/// assert!((dm.mean() - Vector::<2>::new(1.0, 2.0)).norm() < 1e-12);
/// # Ok::<(), dirac_mixture::Error>(())
/// ```
pub fn sample_from_set<const D: usize>(
    mean: &Vector<D>,
    cov: &Matrix<D>,
    set: &StandardNormalSet,
) -> Result<DiracMixture<D>> {
    if mean.iter().chain(cov.iter()).any(|v| !v.is_finite()) {
        return Err(Error::NonFiniteArgument { what: "mean or covariance" });
    }
    if set.dim != D {
        return Err(Error::InvalidParameter {
            name: "dimension",
            reason: format!("set has dimension {}, the Gaussian {D}", set.dim),
        });
    }
    let chol = nalgebra::Cholesky::new(*cov).ok_or(Error::NotPositiveDefinite)?;
    map_set(mean, &chol.l(), set)
}

fn map_set<const D: usize>(
    mean: &Vector<D>,
    l: &Matrix<D>,
    set: &StandardNormalSet,
) -> Result<DiracMixture<D>> {
    let points =
        set.coordinates().chunks_exact(D).map(|z| mean + l * Vector::<D>::from_column_slice(z)).collect();
    DiracMixture::uniform(points)
}

/// Distance of a Dirac mixture to `N(0, I)` with `b_max` (D1, D2 by quadrature, D3 exact).
///
/// # Errors
/// [`Error::InvalidParameter`] for a non-positive or non-finite `b_max`.
///
/// ```
/// use dirac_mixture::{gaussian::{distance_to_standard_normal, standard_normal, SetOptions}};
/// let good = standard_normal::<2>(12, SetOptions::default())?;
/// let d = distance_to_standard_normal(&good, 100.0)?;
/// assert!(d > 0.0 && d < 0.05);
/// # Ok::<(), dirac_mixture::Error>(())
/// ```
pub fn distance_to_standard_normal<const D: usize>(dm: &DiracMixture<D>, b_max: f64) -> Result<f64> {
    if !(b_max.is_finite() && b_max > 0.0) {
        return Err(Error::InvalidParameter {
            name: "b_max",
            reason: format!("must be finite and > 0, got {b_max}"),
        });
    }
    let q = BQuadrature::new(D, b_max);
    let pts: Vec<f64> = dm.points().iter().flat_map(|p| p.iter().copied()).collect();
    Ok(q.distance(&pts, dm.weights(), None))
}

/// Quadrature of the Gaussian parts of the distance in `b`, for one dimension and `b_max`.
struct BQuadrature {
    dim: usize,
    b_max: f64,
    /// `sum_k omega_k b_k ((b_k^2/(1+b_k^2))^(N/2) - 1)`: the reduced D1 integral.
    gg: f64,
    /// Per node: `omega_k b_k`, `ln (2b^2/(1+2b^2))^(N/2)`, `1/(2(1+2b^2))`.
    nodes: Vec<(f64, f64, f64)>,
}

impl BQuadrature {
    fn new(dim: usize, b_max: f64) -> Self {
        // [0, min(1, B)] in b directly; [1, B] in s = ln b, where the integrand tends to a
        // constant. Both integrands are smooth (analytic) on these pieces.
        let mut raw: Vec<(f64, f64)> = Vec::new(); // (b, omega * db)
        let b1 = b_max.min(1.0);
        let (x, w) = gauss_legendre(16, 0.0, b1);
        raw.extend(x.into_iter().zip(w));
        if b_max > 1.0 {
            let (s, w) = gauss_legendre(32, 0.0, b_max.ln());
            raw.extend(s.into_iter().zip(w).map(|(s, w)| (s.exp(), w * s.exp())));
        }
        let n = dim as f64;
        let mut gg = 0.0;
        let mut nodes = Vec::with_capacity(raw.len());
        for (b, w) in raw {
            let b2 = b * b;
            let wb = w * b;
            // (b^2/(1+b^2))^(N/2) - 1 and (2b^2/(1+2b^2))^(N/2) e^(-r t/2) - 1 with t = 1/(1+2b^2)
            // are evaluated as expm1 of their logarithms: both tend to 0 as b grows and would
            // otherwise lose all digits to cancellation against B^2/2.
            gg += wb * (0.5 * n * (-1.0 / (1.0 + b2)).ln_1p()).exp_m1();
            let t = 1.0 / (1.0 + 2.0 * b2);
            nodes.push((wb, 0.5 * n * (-t).ln_1p(), 0.5 * t));
        }
        Self { dim, b_max, gg, nodes }
    }

    /// Distance of points `pts` (point-major) with weights `w` to `N(0, I)`; writes the gradient
    /// with respect to the coordinates if `grad` is given.
    fn distance(&self, pts: &[f64], w: &[f64], mut grad: Option<&mut [f64]>) -> f64 {
        let n = self.dim;
        let l = w.len();
        if let Some(g) = grad.as_deref_mut() {
            g.iter_mut().for_each(|v| *v = 0.0);
        }
        // D2 (reduced): sum_j w_j sum_k wb_k (a_k exp(-r_j c_k) - 1)
        let mut d2 = 0.0;
        for j in 0..l {
            let y = &pts[j * n..(j + 1) * n];
            let r: f64 = y.iter().map(|v| v * v).sum();
            let mut val = 0.0;
            let mut dr = 0.0;
            for &(wb, phi, c) in &self.nodes {
                let arg = phi - r * c;
                val += wb * arg.exp_m1();
                dr -= wb * c * arg.exp();
            }
            d2 += w[j] * val;
            if let Some(g) = grad.as_deref_mut() {
                // d/dy_j of -2 w_j val(r_j) = -2 w_j dval/dr 2 y_j
                for k in 0..n {
                    g[j * n + k] -= 4.0 * w[j] * dr * y[k];
                }
            }
        }
        // D3 (reduced, exact)
        let mut d3 = 0.0;
        let inv4b2 = 0.25 / (self.b_max * self.b_max);
        for i in 0..l {
            for j in (i + 1)..l {
                let mut t = 0.0;
                for k in 0..n {
                    let d = pts[i * n + k] - pts[j * n + k];
                    t += d * d;
                }
                let ww = w[i] * w[j];
                d3 += 2.0 * ww * pair_integral_reduced(t, self.b_max);
                if t > 0.0
                    && let Some(g) = grad.as_deref_mut()
                {
                    let f = 4.0 * ww * (-0.125 * expint_e1(t * inv4b2));
                    for k in 0..n {
                        let d = pts[i * n + k] - pts[j * n + k];
                        g[i * n + k] += f * d;
                        g[j * n + k] -= f * d;
                    }
                }
            }
        }
        let k = pi_factor(n);
        if let Some(g) = grad {
            g.iter_mut().for_each(|v| *v *= k);
        }
        k * (self.gg - 2.0 * d2 + d3)
    }
}

/// Deterministic start: Halton points through Box-Muller (pairs of Halton coordinates give two
/// normal coordinates each).
fn halton_start(dim: usize, count: usize, offset: usize) -> Vec<f64> {
    const PRIMES: [usize; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];
    let pairs = dim.div_ceil(2);
    let mut out = vec![0.0; dim * count];
    for j in 0..count {
        let idx = j + 1 + offset;
        for p in 0..pairs {
            let u1 = radical_inverse(idx, PRIMES[(2 * p) % PRIMES.len()]);
            let u2 = radical_inverse(idx, PRIMES[(2 * p + 1) % PRIMES.len()]);
            let r = (-2.0 * u1.max(1e-300).ln()).sqrt();
            let th = 2.0 * std::f64::consts::PI * u2;
            out[j * dim + 2 * p] = r * th.cos();
            if 2 * p + 1 < dim {
                out[j * dim + 2 * p + 1] = r * th.sin();
            }
        }
    }
    out
}

fn radical_inverse(mut i: usize, base: usize) -> f64 {
    let mut f = 1.0;
    let mut r = 0.0;
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}

/// Expands free parameters into a full point set (identity, or `±s` pairs plus origin).
fn expand(params: &[f64], dim: usize, count: usize, symmetric: bool, out: &mut [f64]) {
    if !symmetric {
        out.copy_from_slice(params);
        return;
    }
    let half = count / 2;
    for j in 0..half {
        for k in 0..dim {
            out[j * dim + k] = params[j * dim + k];
            out[(j + half) * dim + k] = -params[j * dim + k];
        }
    }
    if count % 2 == 1 {
        out[2 * half * dim..].iter_mut().for_each(|v| *v = 0.0);
    }
}

/// Pulls a gradient on the full set back to the free parameters of [`expand`].
fn expand_gradient(g_full: &[f64], dim: usize, count: usize, symmetric: bool, g_params: &mut [f64]) {
    if !symmetric {
        g_params.copy_from_slice(g_full);
        return;
    }
    let half = count / 2;
    for j in 0..half {
        for k in 0..dim {
            g_params[j * dim + k] = g_full[j * dim + k] - g_full[(j + half) * dim + k];
        }
    }
}

/// Centres `z` and whitens it with the symmetric inverse square root of its covariance, so the
/// result has mean 0 and covariance `I`. Returns `None` if the covariance is singular.
struct MomentMatch {
    w: nalgebra::DMatrix<f64>,
    v: nalgebra::DMatrix<f64>,
    lambda: nalgebra::DVector<f64>,
    mean: nalgebra::DVector<f64>,
}

impl MomentMatch {
    fn new(z: &[f64], dim: usize, count: usize) -> Option<Self> {
        let lf = count as f64;
        let mut mean = nalgebra::DVector::<f64>::zeros(dim);
        for j in 0..count {
            for k in 0..dim {
                mean[k] += z[j * dim + k] / lf;
            }
        }
        let mut c = nalgebra::DMatrix::<f64>::zeros(dim, dim);
        for j in 0..count {
            for a in 0..dim {
                for b in 0..dim {
                    c[(a, b)] += (z[j * dim + a] - mean[a]) * (z[j * dim + b] - mean[b]) / lf;
                }
            }
        }
        let eig = c.symmetric_eigen();
        if eig.eigenvalues.iter().any(|&l| l.is_nan() || l <= 1e-300) {
            return None;
        }
        let v = eig.eigenvectors;
        let lambda = eig.eigenvalues;
        let s = nalgebra::DMatrix::from_diagonal(&lambda.map(|l| 1.0 / l.sqrt()));
        let w = &v * s * v.transpose();
        Some(Self { w, v, lambda, mean })
    }

    fn apply(&self, z: &[f64], dim: usize, out: &mut [f64]) {
        for (zj, oj) in z.chunks_exact(dim).zip(out.chunks_exact_mut(dim)) {
            for a in 0..dim {
                oj[a] = (0..dim).map(|b| self.w[(a, b)] * (zj[b] - self.mean[b])).sum();
            }
        }
    }

    /// Gradient with respect to `z` from the gradient `g` with respect to the whitened points.
    fn pull_back(&self, z: &[f64], g: &[f64], dim: usize, count: usize, out: &mut [f64]) {
        let lf = count as f64;
        // M = sum_i u_i g_i^T
        let mut m = nalgebra::DMatrix::<f64>::zeros(dim, dim);
        for j in 0..count {
            for a in 0..dim {
                for b in 0..dim {
                    m[(a, b)] += (z[j * dim + a] - self.mean[a]) * g[j * dim + b];
                }
            }
        }
        // dW = V (dC~ o F) V^T with F the divided differences of lambda^(-1/2).
        let mt = self.v.transpose() * m.transpose() * &self.v;
        let mut p = nalgebra::DMatrix::<f64>::zeros(dim, dim);
        for a in 0..dim {
            for b in 0..dim {
                let (sa, sb) = (self.lambda[a].sqrt(), self.lambda[b].sqrt());
                let f = -1.0 / (sa * sb * (sa + sb));
                p[(a, b)] = f * mt[(a, b)];
            }
        }
        let p = &self.v * p * self.v.transpose();
        let ps = (&p + p.transpose()) * 0.5;
        // d/du_i = W g_i + (2/L) P_s u_i; then remove the mean (u_i = z_i - mean(z)).
        let mut gbar = vec![0.0; dim];
        for j in 0..count {
            for a in 0..dim {
                let mut v = 0.0;
                for b in 0..dim {
                    v += self.w[(a, b)] * g[j * dim + b]
                        + 2.0 / lf * ps[(a, b)] * (z[j * dim + b] - self.mean[b]);
                }
                out[j * dim + a] = v;
                gbar[a] += v / lf;
            }
        }
        for j in 0..count {
            for a in 0..dim {
                out[j * dim + a] -= gbar[a];
            }
        }
    }
}

/// Objective of the set optimisation over free parameters; writes the gradient.
struct SetProblem {
    dim: usize,
    count: usize,
    options: SetOptions,
    quad: BQuadrature,
    weights: Vec<f64>,
    full: Vec<f64>,
    matched: Vec<f64>,
    g_full: Vec<f64>,
    g_matched: Vec<f64>,
    /// The vectorised kernel of the large-set solver (`None`: the scalar `BQuadrature::distance`).
    kernel: Option<SetKernel>,
}

impl SetProblem {
    fn new(dim: usize, count: usize, options: SetOptions) -> Self {
        let n = dim * count;
        Self {
            dim,
            count,
            options,
            quad: BQuadrature::new(dim, SET_B_MAX),
            weights: vec![1.0 / count as f64; count],
            full: vec![0.0; n],
            matched: vec![0.0; n],
            g_full: vec![0.0; n],
            g_matched: vec![0.0; n],
            kernel: None,
        }
    }

    fn n_params(&self) -> usize {
        if self.options.symmetric { self.dim * (self.count / 2) } else { self.dim * self.count }
    }

    /// Maps parameters to the final point set (into `self.full` or `self.matched`).
    fn points(&mut self, params: &[f64]) -> Option<Vec<f64>> {
        expand(params, self.dim, self.count, self.options.symmetric, &mut self.full);
        match self.options.kind {
            SampleKind::Optimal => {
                let mut p = self.full.clone();
                if !self.options.symmetric {
                    center(&mut p, self.dim);
                }
                Some(p)
            }
            SampleKind::MomentMatched => {
                let mm = MomentMatch::new(&self.full, self.dim, self.count)?;
                let mut out = vec![0.0; self.full.len()];
                mm.apply(&self.full, self.dim, &mut out);
                Some(out)
            }
        }
    }

    fn eval(&mut self, params: &[f64], g: &mut [f64]) -> f64 {
        let (dim, count, sym) = (self.dim, self.count, self.options.symmetric);
        expand(params, dim, count, sym, &mut self.full);
        let value = match self.options.kind {
            SampleKind::Optimal => {
                // Mean 0: symmetric sets have it by construction; otherwise the gradient is
                // projected onto sum_j dy_j = 0 and the start is centred.
                let v = match self.kernel.as_mut() {
                    None => self.quad.distance(&self.full, &self.weights, Some(&mut self.g_full)),
                    Some(kernel) => kernel.distance(&self.quad, &self.full, &mut self.g_full),
                };
                if !sym {
                    center(&mut self.g_full, dim);
                }
                v
            }
            SampleKind::MomentMatched => {
                let Some(mm) = MomentMatch::new(&self.full, dim, count) else {
                    g.iter_mut().for_each(|v| *v = 0.0);
                    return f64::INFINITY;
                };
                mm.apply(&self.full, dim, &mut self.matched);
                let v = match self.kernel.as_mut() {
                    None => self.quad.distance(&self.matched, &self.weights, Some(&mut self.g_matched)),
                    Some(kernel) => kernel.distance(&self.quad, &self.matched, &mut self.g_matched),
                };
                mm.pull_back(&self.full, &self.g_matched, dim, count, &mut self.g_full);
                v
            }
        };
        expand_gradient(&self.g_full, dim, count, sym, g);
        value
    }
}

fn center(p: &mut [f64], dim: usize) {
    let count = p.len() / dim;
    for k in 0..dim {
        let m: f64 = (0..count).map(|j| p[j * dim + k]).sum::<f64>() / count as f64;
        (0..count).for_each(|j| p[j * dim + k] -= m);
    }
}

fn compute_set(
    dim: usize,
    count: usize,
    options: SetOptions,
    cancel: &dyn Fn() -> bool,
) -> Result<StandardNormalSet> {
    let (set, _) = if count >= LARGE_SET_MIN {
        compute_set_large(dim, count, options, cancel, preconditioned(count, options))?
    } else {
        compute_set_small(dim, count, options, cancel)?
    };
    Ok(set)
}

/// The solver of sets below [`LARGE_SET_MIN`] points: three starts, tight tolerances, the scalar
/// kernel. (The sets the planners use; their results must not change.)
fn compute_set_small(
    dim: usize,
    count: usize,
    options: SetOptions,
    cancel: &dyn Fn() -> bool,
) -> Result<(StandardNormalSet, SolveStats)> {
    let mut problem = SetProblem::new(dim, count, options);
    let n = problem.n_params();
    let mut stats = SolveStats::default();
    let finish = |problem: &mut SetProblem, points: Vec<f64>| {
        let w = problem.weights.clone();
        let distance = problem.quad.distance(&points, &w, None);
        StandardNormalSet { dim, points, distance, options }
    };
    if count == 1 {
        // A single point: the mean (every kind; the covariance requirement is waived).
        return Ok((finish(&mut problem, vec![0.0; dim]), stats));
    }
    let opts = LbfgsOptions {
        memory: 12,
        max_iterations: 3000,
        gradient_tolerance: 1e-11,
        relative_tolerance: 1e-15,
    };
    let mut ws = Lbfgs::new(n, opts.memory);
    let mut best: Option<(f64, Vec<f64>)> = None;
    // A few deterministic starts; the problem is non-convex and sets are computed once.
    for start in 0..STARTS {
        if cancel() {
            return Err(Error::Cancelled);
        }
        let full = halton_start(dim, count, start * 7919);
        let mut params: Vec<f64> = if options.symmetric {
            full[..n].to_vec()
        } else {
            let mut p = full;
            center(&mut p, dim);
            p
        };
        // Start from roughly unit spread (Box-Muller points already are).
        let report = ws.minimize(&mut params, opts, |x, g| problem.eval(x, g));
        stats.iterations += report.iterations;
        stats.evaluations += report.evaluations;
        stats.starts += 1;
        if best.as_ref().is_none_or(|(v, _)| report.value < *v) {
            best = Some((report.value, params));
        }
    }
    let params = best.map(|(_, p)| p).unwrap_or_else(|| vec![0.0; n]);
    let points = problem.points(&params).unwrap_or_else(|| vec![0.0; dim * count]);
    Ok((finish(&mut problem, points), stats))
}

/// The solver of sets from [`LARGE_SET_MIN`] points on: the vectorised kernel, L-BFGS with the
/// block-Jacobi `H0` ([`BlockJacobi`]; `preconditioned == false`: plain L-BFGS with 20 pairs, the
/// solver before it), and a stop once the distance has stopped improving measurably.
fn compute_set_large(
    dim: usize,
    count: usize,
    options: SetOptions,
    cancel: &dyn Fn() -> bool,
    preconditioned: bool,
) -> Result<(StandardNormalSet, SolveStats)> {
    let mut stats = SolveStats::default();
    let mut preconditioner = preconditioned.then(|| BlockJacobi::new(dim, count, options));
    let mut problem = SetProblem::new(dim, count, options);
    problem.kernel = Some(SetKernel::new(dim, count));
    let n = problem.n_params();
    let opts = LbfgsOptions {
        memory: if preconditioned { LARGE_MEMORY } else { LARGE_PLAIN_MEMORY },
        max_iterations: LARGE_MAX_ITERATIONS,
        gradient_tolerance: 1e-11,
        // Progress is judged over a window instead (single steps can be tiny on plateaus).
        relative_tolerance: 0.0,
    };
    let mut ws = Lbfgs::new(n, opts.memory);
    let mut history: Vec<f64> = Vec::new();
    let mut best: Option<(f64, Vec<f64>)> = None;
    let starts = if count <= LARGE_SET_THREE_STARTS_MAX { STARTS } else { 1 };
    for start in 0..starts {
        let full = halton_start(dim, count, start * 7919);
        let mut params: Vec<f64> = if options.symmetric {
            full[..n].to_vec()
        } else {
            let mut p = full;
            center(&mut p, dim);
            p
        };
        history.clear();
        let mut cancelled = false;
        let stop = |iterations: usize, value: f64| {
            if cancel() {
                cancelled = true;
                return true;
            }
            history.push(value);
            iterations >= STALL_WINDOW
                && history[iterations - STALL_WINDOW] - value <= STALL_TOLERANCE * value
        };
        let report = match preconditioner.as_mut() {
            None => ws.minimize_with(&mut params, opts, |x, g| problem.eval(x, g), stop),
            Some(p) => {
                p.reset();
                ws.minimize_preconditioned(&mut params, opts, |x, g| problem.eval(x, g), p, stop)
            }
        };
        if cancelled {
            return Err(Error::Cancelled);
        }
        stats.iterations += report.iterations;
        stats.evaluations += report.evaluations;
        stats.starts += 1;
        if best.as_ref().is_none_or(|(v, _)| report.value < *v) {
            best = Some((report.value, params));
        }
    }
    let params = best.map(|(_, p)| p).unwrap_or_else(|| vec![0.0; n]);
    let points = problem.points(&params).unwrap_or_else(|| vec![0.0; dim * count]);
    let distance = problem.quad.distance(&points, &problem.weights, None);
    Ok((StandardNormalSet { dim, points, distance, options }, stats))
}

/// Whether the large-set solver preconditions a `count`-point set: beyond
/// [`LARGE_SET_THREE_STARTS_MAX`] (one start), and not for point-symmetric sets. Up to it plain
/// L-BFGS with three starts ends within 0.1 % of the three-start solver in less time than the
/// preconditioned one (whose refreshes cost more than they save there); for symmetric sets the
/// blocks miss the coupling of each point with its mirror image, and the preconditioned solve
/// stopped 0.8 % higher than the plain one (optimal kind, 2-D, 211 points).
fn preconditioned(count: usize, options: SetOptions) -> bool {
    count > LARGE_SET_THREE_STARTS_MAX && !options.symmetric
}

/// Block-Jacobi `H0` of the large-set solver (sets that are not point-symmetric, see
/// [`preconditioned`]): per point, the inverse of its diagonal `D x D` block of the distance's Hessian with respect to the parameters, refreshed every
/// few iterations. The Gaussian part of the distance gives each point its own curvature (a
/// point in the tails feels a far weaker pull than one near the mean), which a scalar `H0`
/// cannot follow; the blocks cost about one gradient to compute.
struct BlockJacobi {
    dim: usize,
    count: usize,
    options: SetOptions,
    quad: BQuadrature,
    kernel: SetKernel,
    full: Vec<f64>,
    matched: Vec<f64>,
    blocks: Vec<f64>,
    /// Per free point, the `D x D` inverse (row-major).
    inverse: Vec<f64>,
    scratch: Vec<f64>,
    refresh: usize,
    floor: f64,
    last: Option<usize>,
}

impl BlockJacobi {
    fn new(dim: usize, count: usize, options: SetOptions) -> Self {
        debug_assert!(!options.symmetric, "symmetric sets are solved without the preconditioner");
        let mut inverse = vec![0.0; count * dim * dim];
        for p in 0..count {
            for a in 0..dim {
                inverse[p * dim * dim + a * dim + a] = 1.0;
            }
        }
        Self {
            dim,
            count,
            options,
            quad: BQuadrature::new(dim, SET_B_MAX),
            kernel: SetKernel::new(dim, count),
            full: vec![0.0; dim * count],
            matched: vec![0.0; dim * count],
            blocks: vec![0.0; dim * dim * count],
            inverse,
            scratch: vec![0.0; dim],
            // A refresh costs a few gradients, growing with the D (D + 1) / 2 entries of a block.
            refresh: (20 * dim * (dim + 1) / 12).max(20),
            floor: BLOCK_FLOOR,
            last: None,
        }
    }

    /// Forget the last refresh (a new start).
    fn reset(&mut self) {
        self.last = None;
    }

    fn refresh_at(&mut self, params: &[f64]) {
        let (dim, count) = (self.dim, self.count);
        self.full.copy_from_slice(params);
        let whitening = match self.options.kind {
            SampleKind::Optimal => {
                self.kernel.hessian_blocks(&self.quad, &self.full, &mut self.blocks);
                None
            }
            SampleKind::MomentMatched => {
                let Some(mm) = MomentMatch::new(&self.full, dim, count) else { return };
                mm.apply(&self.full, dim, &mut self.matched);
                self.kernel.hessian_blocks(&self.quad, &self.matched, &mut self.blocks);
                Some(mm.w)
            }
        };
        let mut hz = Vec::with_capacity(count);
        for p in 0..count {
            let mut b =
                nalgebra::DMatrix::from_row_slice(dim, dim, &self.blocks[p * dim * dim..(p + 1) * dim * dim]);
            if let Some(w) = whitening.as_ref() {
                b = w * b * w;
            }
            hz.push(b.symmetric_eigen());
        }
        let mean_curvature =
            hz.iter().map(|e| e.eigenvalues.iter().sum::<f64>()).sum::<f64>() / (count * dim) as f64;
        let floor = (self.floor * mean_curvature.abs()).max(f64::MIN_POSITIVE);
        for (p, e) in hz.iter().enumerate() {
            let inv_l = e.eigenvalues.map(|l| 1.0 / l.max(floor));
            let inv = &e.eigenvectors * nalgebra::DMatrix::from_diagonal(&inv_l) * e.eigenvectors.transpose();
            for a in 0..dim {
                for b in 0..dim {
                    self.inverse[p * dim * dim + a * dim + b] = inv[(a, b)];
                }
            }
        }
    }
}

impl Preconditioner for BlockJacobi {
    fn update(&mut self, iterations: usize, x: &[f64]) {
        if self.last.is_some_and(|last| iterations < last + self.refresh) {
            return;
        }
        self.last = Some(iterations);
        self.refresh_at(x);
    }

    fn apply(&mut self, v: &mut [f64]) {
        let dim = self.dim;
        for (vp, inv) in v.chunks_exact_mut(dim).zip(self.inverse.chunks_exact(dim * dim)) {
            for a in 0..dim {
                self.scratch[a] = (0..dim).map(|b| inv[a * dim + b] * vp[b]).sum();
            }
            vp.copy_from_slice(&self.scratch);
        }
        // Mean-preserving moves only (the gradient has no mean component either).
        center(v, dim);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn check_set_gradient(kind: SampleKind, symmetric: bool) {
        let (dim, count) = (3, 7);
        let mut problem = SetProblem::new(dim, count, SetOptions { kind, symmetric });
        let x = halton_start(dim, count, 3)[..problem.n_params()].to_vec();
        let mut g = vec![0.0; x.len()];
        problem.eval(&x, &mut g);
        let mut gd = vec![0.0; x.len()];
        for i in 0..x.len() {
            let h = 1e-5;
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[i] += h;
            xm[i] -= h;
            gd[i] = (problem.eval(&xp, &mut vec![0.0; x.len()]) - problem.eval(&xm, &mut vec![0.0; x.len()]))
                / (2.0 * h);
        }
        if !symmetric {
            // The optimiser sees the gradient projected onto mean-preserving moves.
            center(&mut gd, dim);
        }
        for i in 0..x.len() {
            assert!(
                (g[i] - gd[i]).abs() < 1e-7 * (1.0 + gd[i].abs()),
                "{kind:?} {symmetric} {i}: {} vs {}",
                g[i],
                gd[i]
            );
        }
    }

    #[test]
    fn set_objective_gradients_match_central_differences() {
        check_set_gradient(SampleKind::Optimal, false);
        check_set_gradient(SampleKind::Optimal, true);
        check_set_gradient(SampleKind::MomentMatched, false);
        check_set_gradient(SampleKind::MomentMatched, true);
    }
}
