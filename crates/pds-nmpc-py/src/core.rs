//! The computations behind the Python functions, free of Python types.
//!
//! Each function makes the same library calls as the matching `pds-bench dm` tool
//! (`bench_harness::dmtools`): the same mixture constructors, the same default reducer, the same
//! choice of distance form, so the results are bit for bit those of the CLI. Inputs and outputs
//! are flat row-major buffers; errors are the library error's own text (`Display`), which the
//! binding raises as `ValueError`.

use std::any::Any;
use std::cell::RefCell;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use dirac_mixture::distance::{Form, distance as mixture_distance};
use dirac_mixture::gaussian::{
    SampleKind, SetOptions, StandardNormalSet, check_request, sample_from_set,
    standard_normal_set_cancellable,
};
use dirac_mixture::{DiracMixture, Matrix, Vector};
use dm_reduce::{Reduce, Reducer, ReducerOptions};

/// Largest dimension, as the CLI's `dm` tools.
pub const MAX_DIM: usize = bench_harness::dmtools::MAX_DIM;

/// An error message for `ValueError`.
pub type Result<T> = std::result::Result<T, String>;

/// Row-major `(count, dim)` coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Points {
    /// `count * dim` coordinates, point after point.
    pub data: Vec<f64>,
    /// Number of points.
    pub count: usize,
    /// Coordinates per point.
    pub dim: usize,
}

impl Points {
    fn of<const D: usize>(dm: &DiracMixture<D>) -> Points {
        Points { data: dm.points().iter().flat_map(|p| p.iter().copied()).collect(), count: dm.len(), dim: D }
    }

    /// The mixture these points (and `weights`, uniform when `None`) describe, as the CLI's
    /// `MixtureJson::to_mixture` builds it.
    fn to_mixture<const D: usize>(&self, weights: Option<&[f64]>) -> Result<DiracMixture<D>> {
        let points: Vec<Vector<D>> = self.data.chunks_exact(D).map(Vector::<D>::from_column_slice).collect();
        match weights {
            Some(w) => DiracMixture::new(points, w.to_vec()),
            None => DiracMixture::uniform(points),
        }
        .map_err(|e| e.to_string())
    }
}

/// Checks the dimension of an array argument (`what` names it) against the supported range.
pub fn check_dim(what: &str, dim: usize) -> Result<usize> {
    if (1..=MAX_DIM).contains(&dim) {
        Ok(dim)
    } else {
        Err(format!("{what} have dimension {dim}; supported dimensions are 1..={MAX_DIM}"))
    }
}

/// Calls `$body` with a const `D` equal to the run-time dimension `$dim` (1..=6), as the CLI's
/// `with_dim!` does.
macro_rules! with_dim {
    ($dim:expr, $D:ident => $body:expr) => {
        dirac_mixture::with_dim!($dim, $D => $body, d => Err(format!("dimension {d} is not supported; supported dimensions are 1..={MAX_DIM}")))
    };
}

/// Covariance argument of [`sample_gaussian`].
#[derive(Debug, Clone, PartialEq)]
pub enum Covariance {
    /// `dim` variances.
    Diagonal(Vec<f64>),
    /// `dim * dim` entries, row-major.
    Full(Vec<f64>),
}

/// The standard-normal set of `(dim, count, kind)`, as `dm sample --set-file` gets it: from
/// `set_file` if given and present (checked by `bench_harness::dmtools::load_set`), else from
/// the cache or computed (`cancel` polled every iteration) and then written to `set_file` if
/// given.
///
/// # Errors
/// The library's errors (count limit with estimate, cancellation, ...) and those of reading or
/// writing the file, as text.
fn normal_set(
    dim: usize,
    count: usize,
    kind: SampleKind,
    set_file: Option<&Path>,
    cancel: &dyn Fn() -> bool,
) -> Result<Arc<StandardNormalSet>> {
    let options = SetOptions { kind, ..SetOptions::default() };
    if let Some(path) = set_file
        && path.exists()
    {
        check_request(dim, count, options).map_err(|e| e.to_string())?;
        return bench_harness::dmtools::load_set(path, dim, count, kind).map_err(|e| e.to_string());
    }
    let set = standard_normal_set_cancellable(dim, count, options, cancel).map_err(|e| e.to_string())?;
    if let Some(path) = set_file {
        bench_harness::dmtools::save_set(path, &set).map_err(|e| e.to_string())?;
    }
    Ok(set)
}

/// `count` deterministic samples of `N(mean, cov)`: `dm sample` with `--mean` and `--cov` (and
/// `--set-file`).
///
/// # Errors
/// A dimension outside `1..=6`, a covariance of the wrong size or not symmetric, and the errors
/// of `dirac_mixture::gaussian::sample_with` (not positive definite, non-finite, count 0, count
/// beyond the limit, cancelled, ...) and of the set file.
pub fn sample_gaussian(
    mean: &[f64],
    cov: &Covariance,
    count: usize,
    kind: SampleKind,
    set_file: Option<&Path>,
    cancel: &dyn Fn() -> bool,
) -> Result<Points> {
    let dim = check_dim("mean and cov", mean.len())?;
    with_dim!(dim, D => {
        let mean_v = Vector::<D>::from_column_slice(mean);
        let cov_m = match cov {
            Covariance::Diagonal(c) if c.len() == D => Matrix::<D>::from_diagonal(&Vector::<D>::from_column_slice(c)),
            Covariance::Full(c) if c.len() == D * D => {
                let m = Matrix::<D>::from_row_slice(c);
                // The CLI's symmetry test, with its tolerance.
                if (m - m.transpose()).abs().max() > 1e-12 * m.abs().max().max(1.0) {
                    return Err("cov is not symmetric".into());
                }
                m
            }
            Covariance::Diagonal(c) | Covariance::Full(c) => {
                return Err(format!("cov has {} entries: give {D} variances or a {D} x {D} matrix", c.len()));
            }
        };
        if mean.iter().chain(cov_m.iter()).any(|v| !v.is_finite()) {
            return Err(dirac_mixture::Error::NonFiniteArgument { what: "mean or covariance" }.to_string());
        }
        // Checked before the (possibly long) set computation, as `sample_with` does.
        if nalgebra::Cholesky::new(cov_m).is_none() {
            return Err(dirac_mixture::Error::NotPositiveDefinite.to_string());
        }
        let set = normal_set(D, count, kind, set_file, cancel)?;
        let dm = sample_from_set(&mean_v, &cov_m, &set).map_err(|e| e.to_string())?;
        Ok(Points::of(&dm))
    })
}

/// The cached standard-normal set (`dm sample` without `--mean`/`--cov`, which maps it through
/// the identity).
///
/// # Errors
/// A dimension outside `1..=6`; the errors of `dirac_mixture::gaussian::standard_normal_set`
/// and of the set file.
pub fn standard_normal_set(
    dim: usize,
    count: usize,
    kind: SampleKind,
    set_file: Option<&Path>,
    cancel: &dyn Fn() -> bool,
) -> Result<Points> {
    if !(1..=MAX_DIM).contains(&dim) {
        return Err(format!("dimension {dim} is not supported; supported dimensions are 1..={MAX_DIM}"));
    }
    let set = normal_set(dim, count, kind, set_file, cancel)?;
    Ok(Points { data: set.coordinates().to_vec(), count: set.count(), dim })
}

/// Result of [`reduce`].
#[derive(Debug, Clone, PartialEq)]
pub struct Reduced {
    /// The reduced positions.
    pub points: Points,
    /// Their weights (equal, unless `count` was at least the number of input components and
    /// the input came back unchanged).
    pub weights: Vec<f64>,
    /// Number of input components.
    pub input_components: usize,
    /// The reducer's report.
    pub report: dm_reduce::ReductionReport,
    /// Seconds spent in `Reducer::reduce` (the Rust in-process time of this call).
    pub seconds: f64,
}

thread_local! {
    /// One reducer per (dimension, thorough) and thread: its workspace is reused across calls,
    /// which changes no result (the workspace holds buffers, no state of earlier solves).
    static REDUCERS: RefCell<HashMap<(usize, bool), Box<dyn Any>>> = RefCell::new(HashMap::new());
}

fn new_reducer<const D: usize>(thorough: bool) -> Result<Reducer<D>> {
    if thorough {
        Reducer::new(ReducerOptions::thorough()).map_err(|e| e.to_string())
    } else {
        Ok(Reducer::default())
    }
}

/// Runs `f` with this thread's cached reducer (a fresh one if the cache is in use).
fn with_reducer<const D: usize, T>(thorough: bool, f: impl FnOnce(&mut Reducer<D>) -> T) -> Result<T> {
    REDUCERS.with(|cell| {
        let Ok(mut map) = cell.try_borrow_mut() else {
            return Ok(f(&mut new_reducer::<D>(thorough)?));
        };
        let slot = match map.entry((D, thorough)) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => e.insert(Box::new(new_reducer::<D>(thorough)?)),
        };
        match slot.downcast_mut::<Reducer<D>>() {
            Some(reducer) => Ok(f(reducer)),
            None => Ok(f(&mut new_reducer::<D>(thorough)?)),
        }
    })
}

/// Drops this thread's cached reducers (after a panic inside one, so none is reused).
pub fn reset_reducers() {
    REDUCERS.with(|cell| {
        if let Ok(mut map) = cell.try_borrow_mut() {
            map.clear();
        }
    });
}

/// Reduces the mixture to `count` equally weighted Diracs: `dm reduce` (default reducer), or
/// `ReducerOptions::thorough()` with `thorough`.
///
/// # Errors
/// A dimension outside `1..=6`; the mixture's errors (NaN, negative weights, ...) and the
/// reducer's (count 0, degenerate input, ...).
pub fn reduce(points: &Points, weights: Option<&[f64]>, count: usize, thorough: bool) -> Result<Reduced> {
    check_dim("points", points.dim)?;
    with_dim!(points.dim, D => {
        let dm = points.to_mixture::<D>(weights)?;
        let (result, seconds) = with_reducer::<D, _>(thorough, |reducer| {
            let t = Instant::now();
            let r = reducer.reduce(&dm, count);
            (r, t.elapsed().as_secs_f64())
        })?;
        let r = result.map_err(|e| e.to_string())?;
        Ok(Reduced {
            points: Points::of(&r.mixture),
            weights: r.mixture.weights().to_vec(),
            input_components: dm.len(),
            report: r.report,
            seconds,
        })
    })
}

/// One mixture argument of [`distance`].
#[derive(Debug, Clone, Copy)]
pub struct MixtureArg<'a> {
    /// Positions.
    pub points: &'a Points,
    /// Weights (uniform when `None`).
    pub weights: Option<&'a [f64]>,
}

/// The modified Cramér-von Mises distance: `dm distance A B [--b-max B]`. With `b_max` the
/// exact form; without, the `b_max`-free form, only for equal means (relative gap `<= 1e-9`).
///
/// # Errors
/// Dimensions outside `1..=6` or unequal, a bad `b_max`, unequal means without `b_max`, and the
/// mixtures' errors.
pub fn distance(a: MixtureArg<'_>, b: MixtureArg<'_>, b_max: Option<f64>) -> Result<f64> {
    let da = check_dim("points of a", a.points.dim)?;
    let db = check_dim("points of b", b.points.dim)?;
    if da != db {
        return Err(format!("dimensions differ: {da} and {db}"));
    }
    if let Some(b) = b_max
        && !(b.is_finite() && b > 0.0)
    {
        return Err(format!("b_max = {b} must be finite and > 0"));
    }
    with_dim!(da, D => {
        let x = a.points.to_mixture::<D>(a.weights)?;
        let y = b.points.to_mixture::<D>(b.weights)?;
        // The CLI's choice of form, with its scale of the mean gap.
        let gap = (x.mean() - y.mean()).norm();
        let scale = x
            .covariance()
            .trace()
            .sqrt()
            .max(y.covariance().trace().sqrt())
            .max(x.mean().norm())
            .max(f64::MIN_POSITIVE);
        let form = match b_max {
            Some(b_max) => Form::Exact { b_max },
            None if gap <= 1e-9 * scale => Form::MeanMatched,
            None => {
                return Err(format!(
                    "the means differ by {gap:e}; the b_max-free distance is only defined for equal means: pass b_max"
                ));
            }
        };
        mixture_distance(&x, &y, form).map_err(|e| e.to_string())
    })
}
