//! `pds-bench dm ...`: the Dirac-mixture core as JSON tools for non-Rust users.
//!
//! Schema (input and output): `{"points": [[x1, x2, ...], ...], "weights": [w1, ...]}`;
//! `weights` is optional (uniform when absent) and is normalised on input. The dimension is the
//! length of the points, read at run time and dispatched to the const-generic core for
//! `1 <= D <= 6` ([`MAX_DIM`]).
//!
//! A standard-normal set file (`dm sample --set-file`, `pds_nmpc`'s `set_file=`) is the same
//! schema with a `"standard_normal_set"` header recording what the points are
//! ([`SetHeader`]); it is checked on reading against the requested dimension, count and kind,
//! and the points against the header (see [`load_set`]).

use std::path::Path;

use std::sync::Arc;

use dirac_mixture::distance::{Form, distance};
use dirac_mixture::gaussian::{
    SampleKind, SetOptions, StandardNormalSet, cache_set, sample_from_set, standard_normal_set_cancellable,
};
use dirac_mixture::{DiracMixture, Matrix, Vector};
use serde::{Deserialize, Serialize};

use crate::error::{HarnessError, Result};

/// Largest dimension the JSON tools dispatch to.
pub const MAX_DIM: usize = dirac_mixture::MAX_DIM;

/// A Dirac mixture of run-time dimension, in the JSON schema.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MixtureJson {
    /// Positions, one array of `D` coordinates per component.
    pub points: Vec<Vec<f64>>,
    /// Weights (optional on input: uniform when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<Vec<f64>>,
    /// Present in standard-normal set files only: what the points are.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub standard_normal_set: Option<SetHeader>,
}

/// The header of a standard-normal set file: what [`load_set`] checks before using the points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetHeader {
    /// Dimension.
    pub dim: usize,
    /// Number of points.
    pub count: usize,
    /// `moment-matched` or `optimal`.
    pub kind: String,
    /// Point-symmetric set.
    pub symmetric: bool,
    /// The `b_max` of the distance the set minimises.
    pub b_max: f64,
    /// The set's distance to `N(0, I)` at that `b_max`.
    pub distance: f64,
}

impl MixtureJson {
    /// Parses the schema from JSON text; `origin` names the source in errors.
    ///
    /// # Errors
    /// [`HarnessError::InvalidInput`] with line/column for syntax errors, and for an empty
    /// point list, ragged points or a dimension outside `1..=6`.
    ///
    /// ```
    /// use bench_harness::dmtools::MixtureJson;
    /// let m = MixtureJson::parse(r#"{"points": [[0.0, 1.0], [2.0, 3.0]]}"#, "inline")?;
    /// assert_eq!(m.dim()?, 2);
    /// # Ok::<(), bench_harness::HarnessError>(())
    /// ```
    pub fn parse(text: &str, origin: impl AsRef<Path>) -> Result<Self> {
        let origin = origin.as_ref();
        let m: MixtureJson = serde_json::from_str(text).map_err(|e| {
            HarnessError::input(
                origin,
                format!(
                    "line {}, column {}: {}; expected {{\"points\": [[x1, ..., xD], ...], \"weights\": [w1, ...]}}",
                    e.line(),
                    e.column(),
                    crate::limits::json_message(&e)
                ),
            )
        })?;
        m.check_shape(origin)?;
        Ok(m)
    }

    /// Reads and parses a file (`-` reads standard input).
    ///
    /// # Errors
    /// As [`MixtureJson::parse`], plus [`HarnessError::Io`].
    pub fn read(path: &Path) -> Result<Self> {
        use crate::limits::{MAX_DM_FILE_BYTES, read_stream, read_text, text};
        let text = if path.as_os_str() == "-" {
            text(read_stream(std::io::stdin().lock(), path, MAX_DM_FILE_BYTES)?, path)?
        } else {
            read_text(path, MAX_DM_FILE_BYTES)?
        };
        Self::parse(&text, path)
    }

    fn check_shape(&self, origin: &Path) -> Result<()> {
        use crate::limits::{MAX_DM_POINTS, MAX_DM_VALUE};
        let Some(first) = self.points.first() else {
            return Err(HarnessError::input(
                origin,
                "\"points\" is empty: a mixture needs at least one point",
            ));
        };
        if self.points.len() > MAX_DM_POINTS {
            return Err(HarnessError::input(
                origin,
                format!("{} points; at most {MAX_DM_POINTS} are accepted", self.points.len()),
            ));
        }
        for (i, p) in self.points.iter().enumerate() {
            if let Some((j, v)) =
                p.iter().enumerate().find(|(_, v)| !(v.is_finite() && v.abs() <= MAX_DM_VALUE))
            {
                return Err(HarnessError::input(
                    origin,
                    format!(
                        "point {i}, coordinate {j} is {v}; expected a finite number of magnitude at most {MAX_DM_VALUE:e}"
                    ),
                ));
            }
        }
        if let Some(w) = &self.weights {
            if let Some((i, v)) =
                w.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v >= 0.0 && **v <= MAX_DM_VALUE))
            {
                return Err(HarnessError::input(
                    origin,
                    format!("weight {i} is {v}; expected a finite, non-negative number"),
                ));
            }
            if w.iter().sum::<f64>() <= 0.0 {
                return Err(HarnessError::input(origin, "the weights sum to 0; expected a positive sum"));
            }
        }
        let d = first.len();
        if d == 0 || d > MAX_DIM {
            return Err(HarnessError::input(
                origin,
                format!("points have dimension {d}; supported dimensions are 1..={MAX_DIM}"),
            ));
        }
        if let Some((i, p)) = self.points.iter().enumerate().find(|(_, p)| p.len() != d) {
            return Err(HarnessError::input(
                origin,
                format!("point {i} has {} coordinates, point 0 has {d}", p.len()),
            ));
        }
        if let Some(w) = &self.weights
            && w.len() != self.points.len()
        {
            return Err(HarnessError::input(
                origin,
                format!("{} points but {} weights", self.points.len(), w.len()),
            ));
        }
        Ok(())
    }

    /// Dimension of the points.
    ///
    /// # Errors
    /// [`HarnessError::InvalidInput`] for an empty mixture.
    pub fn dim(&self) -> Result<usize> {
        self.points.first().map(Vec::len).ok_or_else(|| HarnessError::input("<mixture>", "no points"))
    }

    /// Converts into the core type (validated, weights normalised).
    ///
    /// # Errors
    /// [`HarnessError::Mixture`] for non-finite positions or invalid weights;
    /// [`HarnessError::InvalidInput`] if the dimension is not `D`.
    pub fn to_mixture<const D: usize>(&self) -> Result<DiracMixture<D>> {
        if self.dim()? != D {
            return Err(HarnessError::input(
                "<mixture>",
                format!("dimension {} where {D} is needed", self.dim()?),
            ));
        }
        let points: Vec<Vector<D>> = self.points.iter().map(|p| Vector::<D>::from_column_slice(p)).collect();
        Ok(match &self.weights {
            Some(w) => DiracMixture::new(points, w.clone())?,
            None => DiracMixture::uniform(points)?,
        })
    }

    /// Converts from the core type. Weights are written only if they are not all equal.
    pub fn from_mixture<const D: usize>(dm: &DiracMixture<D>) -> Self {
        MixtureJson {
            points: dm.points().iter().map(|p| p.iter().copied().collect()).collect(),
            weights: (!dm.is_uniform()).then(|| dm.weights().to_vec()),
            standard_normal_set: None,
        }
    }

    /// Pretty JSON text with a trailing newline.
    pub fn to_json(&self) -> String {
        // Serialising plain vectors of finite floats cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }
}

/// Calls `$body` with a const `D` equal to the run-time dimension `$dim` (1..=6).
macro_rules! with_dim {
    ($dim:expr, $D:ident => $body:expr) => {
        dirac_mixture::with_dim!($dim, $D => $body, d => Err(HarnessError::Usage {
            flag: "dimension",
            reason: format!("{d} is not supported; supported dimensions are 1..={MAX_DIM}"),
        }))
    };
}
#[allow(unused_imports)]
pub(crate) use with_dim;

/// Which standard-normal set `dm sample` maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum KindArg {
    /// Sample mean and covariance equal the requested ones exactly.
    #[default]
    MomentMatched,
    /// The distance-optimal set (covariance slightly below the requested one).
    Optimal,
}

impl KindArg {
    /// The library's kind.
    pub fn sample_kind(self) -> SampleKind {
        match self {
            KindArg::MomentMatched => SampleKind::MomentMatched,
            KindArg::Optimal => SampleKind::Optimal,
        }
    }

    /// The name used on the command line and in set files.
    pub fn name(self) -> &'static str {
        match self {
            KindArg::MomentMatched => "moment-matched",
            KindArg::Optimal => "optimal",
        }
    }
}

fn kind_name(kind: SampleKind) -> &'static str {
    match kind {
        SampleKind::MomentMatched => KindArg::MomentMatched.name(),
        SampleKind::Optimal => KindArg::Optimal.name(),
    }
}

/// A standard-normal set in the set-file schema (points and header).
pub fn set_to_json(set: &StandardNormalSet) -> MixtureJson {
    let options = set.options();
    MixtureJson {
        points: set.coordinates().chunks_exact(set.dim()).map(<[f64]>::to_vec).collect(),
        weights: None,
        standard_normal_set: Some(SetHeader {
            dim: set.dim(),
            count: set.count(),
            kind: kind_name(options.kind).to_string(),
            symmetric: options.symmetric,
            b_max: dirac_mixture::gaussian::SET_B_MAX,
            distance: set.distance(),
        }),
    }
}

/// Writes a standard-normal set file (atomically: a reader never sees half a file).
///
/// # Errors
/// [`HarnessError::Io`].
pub fn save_set(path: &Path, set: &StandardNormalSet) -> Result<()> {
    crate::limits::write_atomic(path, set_to_json(set).to_json().as_bytes())
}

/// Reads a standard-normal set file and checks it: the header must say `dim`, `count` and
/// `kind` (not symmetric, `b_max` = [`dirac_mixture::gaussian::SET_B_MAX`]), the points must
/// match the header (count, dimension, no weights), be a standard-normal set of that kind (mean
/// 0, covariance `I` for moment-matched) and have the distance the header records (relative
/// `1e-9`). The set is then put into the process's cache.
///
/// # Errors
/// [`HarnessError::InvalidInput`] naming the file and what is wrong; [`HarnessError::Io`].
pub fn load_set(path: &Path, dim: usize, count: usize, kind: SampleKind) -> Result<Arc<StandardNormalSet>> {
    let m = MixtureJson::read(path)?;
    let bad = |reason: String| HarnessError::input(path, reason);
    let Some(h) = &m.standard_normal_set else {
        return Err(bad("not a standard-normal set file: no \"standard_normal_set\" header".into()));
    };
    let want = kind_name(kind);
    if (h.dim, h.count, h.kind.as_str(), h.symmetric) != (dim, count, want, false) {
        return Err(bad(format!(
            "holds a {}{}-point {} set in {} dimensions; requested {count} points, {want}, in {dim} dimensions",
            if h.symmetric { "symmetric " } else { "" },
            h.count,
            h.kind,
            h.dim
        )));
    }
    #[allow(clippy::float_cmp)] // the header records the constant itself
    if h.b_max != dirac_mixture::gaussian::SET_B_MAX {
        return Err(bad(format!(
            "b_max is {}; sets are computed with b_max = {}",
            h.b_max,
            dirac_mixture::gaussian::SET_B_MAX
        )));
    }
    if m.weights.is_some() {
        return Err(bad("has weights; a standard-normal set is equally weighted".into()));
    }
    if m.points.len() != count || m.dim()? != dim {
        return Err(bad(format!(
            "has {} points of dimension {}; its header says {count} of dimension {dim}",
            m.points.len(),
            m.dim()?
        )));
    }
    let options = SetOptions { kind, symmetric: false };
    let set = StandardNormalSet::from_coordinates(dim, m.points.concat(), options)
        .map_err(|e| bad(format!("the points are not a {want} standard-normal set: {e}")))?;
    if (set.distance() - h.distance).abs() > 1e-9 * h.distance.abs() {
        return Err(bad(format!(
            "the points have distance {:e} to N(0, I), the header records {:e}: the file was changed",
            set.distance(),
            h.distance
        )));
    }
    Ok(cache_set(set))
}

/// The standard-normal set of `(dim, count, kind)`: from `set_file` if given and present
/// (checked by [`load_set`]), else from the process's cache or computed (stopping with
/// [`HarnessError::Interrupted`] when `cancel` returns `true`) and then written to `set_file`
/// if given.
///
/// # Errors
/// [`HarnessError::Usage`] naming `--count` for a count beyond the limit (with the limit and a
/// time estimate); [`HarnessError::Mixture`] for other requests the library refuses; the errors
/// of [`load_set`] and [`save_set`]; [`HarnessError::Interrupted`].
pub fn standard_normal_set_with(
    dim: usize,
    count: usize,
    kind: SampleKind,
    set_file: Option<&Path>,
    cancel: &dyn Fn() -> bool,
) -> Result<Arc<StandardNormalSet>> {
    let options = SetOptions { kind, symmetric: false };
    let library = |e: dirac_mixture::Error| match e {
        dirac_mixture::Error::Cancelled => HarnessError::Interrupted { what: "the standard-normal set" },
        e @ dirac_mixture::Error::CountTooLarge { .. } => {
            HarnessError::Usage { flag: "--count", reason: e.to_string() }
        }
        // The library names its own API; on the command line that is the `--kind` flag.
        dirac_mixture::Error::InvalidParameter { name, reason } => {
            let reason = reason.replace("use SampleKind::Optimal", "use --kind optimal");
            HarnessError::Mixture(dirac_mixture::Error::InvalidParameter { name, reason })
        }
        // Otherwise the library's own message (exit code 3), which the Python package shares.
        other => HarnessError::Mixture(other),
    };
    if let Some(path) = set_file
        && path.exists()
    {
        // The request itself is checked first, so a bad --count is reported as such, not as the file's.
        dirac_mixture::gaussian::check_request(dim, count, options).map_err(library)?;
        return load_set(path, dim, count, kind);
    }
    let set = standard_normal_set_cancellable(dim, count, options, cancel).map_err(library)?;
    if let Some(path) = set_file {
        save_set(path, &set)?;
    }
    Ok(set)
}

/// `dm sample`: `count` deterministic LCD samples of `N(mean, cov)` in dimension `dim`.
/// `mean` defaults to 0; `cov` is `dim` variances (diagonal) or `dim * dim` entries (row-major,
/// symmetric positive definite), default identity.
///
/// # Errors
/// [`HarnessError::Usage`] for a bad dimension, count or vector length; [`HarnessError::Mixture`]
/// for a covariance that is not positive definite.
///
/// ```
/// use bench_harness::dmtools::{sample_json, KindArg};
/// let m = sample_json(2, 5, KindArg::MomentMatched, Some(&[1.0, 2.0]), Some(&[4.0, 1.0]))?;
/// assert_eq!(m.points.len(), 5);
/// let mean_x: f64 = m.points.iter().map(|p| p[0]).sum::<f64>() / 5.0;
/// assert!((mean_x - 1.0).abs() < 1e-12);
/// # Ok::<(), bench_harness::HarnessError>(())
/// ```
pub fn sample_json(
    dim: usize,
    count: usize,
    kind: KindArg,
    mean: Option<&[f64]>,
    cov: Option<&[f64]>,
) -> Result<MixtureJson> {
    sample_json_with(dim, count, kind, mean, cov, None, &|| false)
}

/// [`sample_json`] with a standard-normal set file (see [`standard_normal_set_with`]) and a
/// cancellation hook (the CLI's Ctrl-C).
///
/// # Errors
/// As [`sample_json`] and [`standard_normal_set_with`].
pub fn sample_json_with(
    dim: usize,
    count: usize,
    kind: KindArg,
    mean: Option<&[f64]>,
    cov: Option<&[f64]>,
    set_file: Option<&Path>,
    cancel: &dyn Fn() -> bool,
) -> Result<MixtureJson> {
    if count == 0 {
        return Err(HarnessError::Usage { flag: "--count", reason: "must be at least 1".into() });
    }
    for (flag, values) in [("--mean", mean), ("--cov", cov)] {
        if let Some(v) =
            values.and_then(|v| v.iter().find(|v| !(v.is_finite() && v.abs() <= crate::limits::MAX_DM_VALUE)))
        {
            return Err(HarnessError::Usage {
                flag,
                reason: format!(
                    "{v}: expected finite values of magnitude at most {:e}",
                    crate::limits::MAX_DM_VALUE
                ),
            });
        }
    }
    with_dim!(dim, D => {
        let mean_v = match mean {
            None => Vector::<D>::zeros(),
            Some(m) if m.len() == D => Vector::<D>::from_column_slice(m),
            Some(m) => {
                return Err(HarnessError::Usage {
                    flag: "--mean",
                    reason: format!("{} values for dimension {D}", m.len()),
                })
            }
        };
        let cov_m = match cov {
            None => Matrix::<D>::identity(),
            Some(c) if c.len() == D => Matrix::<D>::from_diagonal(&Vector::<D>::from_column_slice(c)),
            Some(c) if c.len() == D * D => {
                let m = Matrix::<D>::from_row_slice(c);
                if (m - m.transpose()).abs().max() > 1e-12 * m.abs().max().max(1.0) {
                    return Err(HarnessError::Usage { flag: "--cov", reason: "matrix is not symmetric".into() });
                }
                m
            }
            Some(c) => {
                return Err(HarnessError::Usage {
                    flag: "--cov",
                    reason: format!("{} values: give {D} variances or {} matrix entries", c.len(), D * D),
                })
            }
        };
        // The covariance is checked before the (possibly long) set computation.
        if nalgebra::Cholesky::new(cov_m).is_none() {
            return Err(HarnessError::Usage {
                flag: "--cov",
                reason: "the covariance is not symmetric positive definite; expected variances > 0 or an SPD matrix".into(),
            });
        }
        let set = standard_normal_set_with(D, count, kind.sample_kind(), set_file, cancel)?;
        let dm = sample_from_set(&mean_v, &cov_m, &set).map_err(|e| match e {
            // The covariance comes from the command line: a usage error naming the flag.
            dirac_mixture::Error::NotPositiveDefinite => HarnessError::Usage {
                flag: "--cov",
                reason: "the covariance is not symmetric positive definite; expected variances > 0 or an SPD matrix".into(),
            },
            other => HarnessError::Mixture(other),
        })?;
        Ok(MixtureJson::from_mixture(&dm))
    })
}

/// `dm reduce`: reduces `input` to `count` equally weighted Diracs with `dm-reduce`'s default
/// reducer (mean preserved exactly). Returns the result and a one-line JSON report (distance in
/// whitened coordinates, iterations, convergence).
///
/// # Errors
/// [`HarnessError::Usage`] for `count == 0`; errors of the mixture; [`HarnessError::InvalidInput`]
/// if the reducer rejects the input.
///
/// ```
/// use bench_harness::dmtools::{reduce_json, MixtureJson};
/// let m = MixtureJson::parse(r#"{"points": [[0.0], [1.0], [2.0], [3.0]]}"#, "inline")?;
/// let (r, _report) = reduce_json(&m, 2)?;
/// assert_eq!(r.points.len(), 2);
/// let mean = (r.points[0][0] + r.points[1][0]) / 2.0;
/// assert!((mean - 1.5).abs() < 1e-12);
/// # Ok::<(), bench_harness::HarnessError>(())
/// ```
pub fn reduce_json(input: &MixtureJson, count: usize) -> Result<(MixtureJson, String)> {
    use dm_reduce::Reduce;
    if count == 0 {
        return Err(HarnessError::Usage { flag: "--count", reason: "must be at least 1".into() });
    }
    crate::limits::flag_at_most("--count", count, crate::limits::MAX_DM_COUNT)?;
    with_dim!(input.dim()?, D => {
        let dm = input.to_mixture::<D>()?;
        let mut reducer = dm_reduce::Reducer::<D>::default();
        let r = reducer.reduce(&dm, count).map_err(|e| match e {
            dm_reduce::Error::Mixture(m) => HarnessError::Mixture(m),
            other => HarnessError::Usage { flag: "--count", reason: other.to_string() },
        })?;
        let report = serde_json::json!({
            "input_components": dm.len(), "count": r.mixture.len(), "distance": r.report.distance,
            "iterations": r.report.iterations, "converged": r.report.converged,
        });
        Ok((MixtureJson::from_mixture(&r.mixture), report.to_string()))
    })
}

/// Result of `dm distance`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DistanceJson {
    /// The modified Cramér-von Mises distance.
    pub distance: f64,
    /// `exact` (with `b_max`) or `mean_matched` (b_max-free, only for equal means).
    pub form: String,
    /// The `b_max` used, if any.
    pub b_max: Option<f64>,
    /// Euclidean distance between the two means.
    pub mean_gap: f64,
}

/// `dm distance A B [--b-max B]`. With `b_max`, the exact distance; without, the `b_max`-free
/// form, which is only a distance when the means agree (relative gap below `1e-9`), so unequal
/// means without `b_max` are an error rather than a silently meaningless number.
///
/// # Errors
/// [`HarnessError::Usage`] for unequal dimensions, unequal means without `b_max`, or a bad
/// `b_max`; errors of the mixtures.
///
/// ```
/// use bench_harness::dmtools::{distance_json, MixtureJson};
/// let a = MixtureJson::parse(r#"{"points": [[-1.0], [1.0]]}"#, "a")?;
/// let b = MixtureJson::parse(r#"{"points": [[0.0]]}"#, "b")?;
/// let d = distance_json(&a, &b, None)?;
/// assert!(d.distance > 0.0);
/// assert!(distance_json(&a, &a, Some(10.0))?.distance.abs() < 1e-12);
/// # Ok::<(), bench_harness::HarnessError>(())
/// ```
pub fn distance_json(a: &MixtureJson, b: &MixtureJson, b_max: Option<f64>) -> Result<DistanceJson> {
    let (da, db) = (a.dim()?, b.dim()?);
    if da != db {
        return Err(HarnessError::Usage { flag: "A B", reason: format!("dimensions differ: {da} and {db}") });
    }
    if let Some(b) = b_max
        && !(b.is_finite() && b > 0.0)
    {
        return Err(HarnessError::Usage { flag: "--b-max", reason: format!("{b} must be finite and > 0") });
    }
    with_dim!(da, D => {
        let x = a.to_mixture::<D>()?;
        let y = b.to_mixture::<D>()?;
        let gap = (x.mean() - y.mean()).norm();
        let scale = x.covariance().trace().sqrt().max(y.covariance().trace().sqrt()).max(x.mean().norm()).max(f64::MIN_POSITIVE);
        let (form, name) = match b_max {
            Some(b_max) => (Form::Exact { b_max }, "exact"),
            None if gap <= 1e-9 * scale => (Form::MeanMatched, "mean_matched"),
            None => {
                return Err(HarnessError::Usage {
                    flag: "--b-max",
                    reason: format!(
                        "the means differ by {gap:e}; the b_max-free distance is only defined for equal means: pass --b-max"
                    ),
                })
            }
        };
        let d = distance(&x, &y, form)?;
        if !d.is_finite() {
            // A huge b_max overflows the kernel integral: say so rather than print `null`.
            return Err(HarnessError::Usage {
                flag: "--b-max",
                reason: format!("the distance is not finite ({d}) for this b_max; expected a b_max of the scale of the data"),
            });
        }
        Ok(DistanceJson { distance: d, form: name.to_string(), b_max, mean_gap: gap })
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn schema_errors_name_the_problem() {
        let e = MixtureJson::parse(r#"{"points": []}"#, "f.json").unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
        let e = MixtureJson::parse(r#"{"points": [[1.0], [1.0, 2.0]]}"#, "f.json").unwrap_err();
        assert!(e.to_string().contains("point 1 has 2"), "{e}");
        let e = MixtureJson::parse(r#"{"points": [[1,2,3,4,5,6,7]]}"#, "f.json").unwrap_err();
        assert!(e.to_string().contains("dimension 7"), "{e}");
        let e = MixtureJson::parse("{\"points\": [[1.0]],\n \"weight\": [1]}", "f.json").unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        let e = MixtureJson::parse(r#"{"points": [[1.0], [2.0]], "weights": [1.0]}"#, "f.json").unwrap_err();
        assert!(e.to_string().contains("2 points but 1 weights"), "{e}");
        // Values are checked while reading, so the message names the file.
        let e = MixtureJson::parse(r#"{"points": [[1.0], [2.0]], "weights": [1.0, -1.0]}"#, "f.json")
            .unwrap_err();
        assert_eq!(e.exit_code(), 3);
        assert!(e.to_string().starts_with("f.json: weight 1 is -1"), "{e}");
        // A mixture built in code is still checked on conversion.
        let m = MixtureJson {
            points: vec![vec![1.0], vec![2.0]],
            weights: Some(vec![1.0, -1.0]),
            standard_normal_set: None,
        };
        assert_eq!(m.to_mixture::<1>().unwrap_err().exit_code(), 3);
    }

    #[test]
    fn every_dimension_dispatches() {
        for d in 1..=MAX_DIM {
            let m = sample_json(d, d + 2, KindArg::MomentMatched, None, None).unwrap();
            assert_eq!(m.dim().unwrap(), d);
            let dist = distance_json(&m, &m, None).unwrap();
            assert!(dist.distance.abs() < 1e-9);
        }
        assert_eq!(sample_json(7, 3, KindArg::Optimal, None, None).unwrap_err().exit_code(), 2);
        assert_eq!(sample_json(0, 3, KindArg::Optimal, None, None).unwrap_err().exit_code(), 2);
    }

    #[test]
    fn sample_moments_and_errors() {
        let m = sample_json(2, 12, KindArg::MomentMatched, Some(&[3.0, -1.0]), Some(&[2.0, 0.5, 0.5, 1.0]))
            .unwrap();
        let dm = m.to_mixture::<2>().unwrap();
        assert!((dm.mean() - Vector::<2>::new(3.0, -1.0)).norm() < 1e-10);
        assert!((dm.covariance() - Matrix::<2>::new(2.0, 0.5, 0.5, 1.0)).norm() < 1e-10);
        assert!(sample_json(2, 4, KindArg::MomentMatched, Some(&[1.0]), None).is_err());
        assert!(sample_json(2, 4, KindArg::MomentMatched, None, Some(&[1.0, 2.0, 3.0])).is_err());
        assert!(sample_json(2, 4, KindArg::MomentMatched, None, Some(&[1.0, 2.0, 0.0, 1.0])).is_err());
        // The covariance is a flag value: a usage error naming the flag.
        assert_eq!(
            sample_json(2, 4, KindArg::MomentMatched, None, Some(&[-1.0, 1.0])).unwrap_err().exit_code(),
            2
        );
        assert!(sample_json(2, 0, KindArg::MomentMatched, None, None).is_err());
        // Too few points for identity covariance: the way out in the CLI's terms.
        let e = sample_json(3, 2, KindArg::MomentMatched, None, None).unwrap_err();
        assert_eq!(e.exit_code(), 3);
        assert!(e.to_string().contains("(need at least 4); use --kind optimal"), "{e}");
    }

    #[test]
    fn distance_matches_core_and_guards_means() {
        let a = MixtureJson {
            points: vec![vec![0.0, 0.0], vec![2.0, 0.0]],
            weights: None,
            standard_normal_set: None,
        };
        let b = MixtureJson { points: vec![vec![1.0, 0.0]], weights: None, standard_normal_set: None };
        let d = distance_json(&a, &b, Some(5.0)).unwrap();
        let core = distance(
            &a.to_mixture::<2>().unwrap(),
            &b.to_mixture::<2>().unwrap(),
            Form::Exact { b_max: 5.0 },
        )
        .unwrap();
        assert_eq!(d.distance.to_bits(), core.to_bits());
        let c = MixtureJson { points: vec![vec![5.0, 0.0]], weights: None, standard_normal_set: None };
        assert!(distance_json(&a, &c, None).unwrap_err().to_string().contains("--b-max"));
        assert!(distance_json(&a, &c, Some(-1.0)).is_err());
        let e = MixtureJson { points: vec![vec![5.0]], weights: None, standard_normal_set: None };
        assert!(distance_json(&a, &e, Some(1.0)).is_err());
    }

    #[test]
    fn json_round_trip() {
        let m = MixtureJson {
            points: vec![vec![0.5], vec![1.5]],
            weights: Some(vec![0.25, 0.75]),
            standard_normal_set: None,
        };
        let back = MixtureJson::parse(&m.to_json(), "x").unwrap();
        assert_eq!(back, m);
        let u = MixtureJson::from_mixture(&back.to_mixture::<1>().unwrap());
        assert_eq!(u.weights, Some(vec![0.25, 0.75]));
    }
}
