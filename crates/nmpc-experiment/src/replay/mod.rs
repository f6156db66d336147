//! Per-decision recordings of chosen runs (`record: pds:0-4,det:0`), the data an HTML replay
//! is drawn from (the page itself is an output of the layer above).
//!
//! # Recording format
//! One compact JSON file per recorded run, `OUT/replays/<method>-<run>.json` (next to
//! `runs.jsonl`, which keeps the truth and the estimate): a [`Replay`] with one
//! [`ReplayStep`] per decision. Weighted point sets ([`Cloud`]) hold `x, y` only, flattened
//! (`xy = [x0, y0, x1, y1, ...]`, mm rounded to 0.01 mm) with weights rounded to 4
//! significant digits and left out when uniform. The particle filter's particles are stored
//! once per distinct position (resampling copies particles; the copies' weights are summed),
//! so the number of points drawn is the number of distinct particles. Values and times keep
//! 6 significant digits. A 40-step record of 500 particles is about 0.5 MB (the size test
//! asserts the HTML stays under 2 MB).
//!
//! Recording runs `nmpc_tree::Controller::explain_with` after each timed decision (so
//! `decision_ms` is unchanged), which costs about one more search per decision; runs that
//! are not recorded do not call it, and a recorded run's `runs.jsonl` line is identical to
//! an unrecorded one's apart from the timings.
//!
//! # The HTML
//! The layer above draws one self-contained page per recorded run from these files (the map,
//! the trajectories, and per step the particle cloud or the EKF's ellipse, the reduced root
//! mixture, the plan with each depth's mixture and the value of every first input).

mod spec;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{ExperimentError, Result};
use crate::system::RecordSchema;

pub use spec::RecordSpec;

/// Directory of the recordings inside an output directory.
pub const REPLAYS_DIR: &str = "replays";

/// Rounds to `decimals` decimal places (what the file stores).
pub fn round_to(v: f64, decimals: i32) -> f64 {
    let f = 10f64.powi(decimals);
    (v * f).round() / f
}

/// Rounds to `digits` significant digits.
pub fn round_sig(v: f64, digits: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let magnitude = v.abs().log10().floor() as i32;
    round_to(v, digits - 1 - magnitude)
}

/// Weighted points in the plane, compact: `xy` flattened, `w` absent when uniform.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Cloud {
    /// `[x0, y0, x1, y1, ...]` in the map's unit (0.01 mm; 10 micrometres in m).
    pub xy: Vec<f64>,
    /// Weights (4 significant digits), or `None` when all are equal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w: Option<Vec<f64>>,
}

impl Cloud {
    /// From weighted points projected to the plane by `plane`, merging points at the same
    /// rounded position.
    pub fn from_points<const N: usize>(
        points: &nmpc_tree::explain::WeightedPoints<N>,
        merge: bool,
        plane: &Plane,
    ) -> Cloud {
        let mut xy = Vec::with_capacity(points.len() * 2);
        let mut w: Vec<f64> = Vec::with_capacity(points.len());
        let mut seen: std::collections::HashMap<(i64, i64), usize> = std::collections::HashMap::new();
        let scale = 10f64.powi(plane.decimals);
        for (p, &wi) in points.points.iter().zip(&points.weights) {
            let [x, y] = plane.xy(p);
            if merge {
                let key = ((x * scale).round() as i64, (y * scale).round() as i64);
                if let Some(&i) = seen.get(&key) {
                    w[i] += wi;
                    continue;
                }
                seen.insert(key, w.len());
            }
            xy.extend([x, y]);
            w.push(wi);
        }
        let uniform = w.windows(2).all(|p| (p[0] - p[1]).abs() <= 1e-12 * p[0].abs().max(1e-300));
        Cloud { xy, w: (!uniform).then(|| w.iter().map(|&v| round_sig(v, 4)).collect()) }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.xy.len() / 2
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.xy.is_empty()
    }
}

/// How a state is drawn in the plane: where its position is and to how many decimals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Plane {
    /// Indices of `x`, `y` in the state.
    pub position: [usize; 2],
    /// Decimals kept (2 for mm, 5 for m).
    pub decimals: i32,
}

impl Plane {
    /// The plane of `schema`'s states in `unit` (`mm`: 0.01; otherwise 1e-5 of the unit).
    pub fn new(schema: &RecordSchema, unit: &str) -> Plane {
        Plane { position: schema.position, decimals: if unit == "mm" { 2 } else { 5 } }
    }

    fn xy(&self, p: &[f64]) -> [f64; 2] {
        let at = |i: usize| round_to(p.get(i).copied().unwrap_or(f64::NAN), self.decimals);
        [at(self.position[0]), at(self.position[1])]
    }
}

impl Default for Plane {
    /// `x`, `y` first, in mm.
    fn default() -> Self {
        Plane { position: [0, 1], decimals: 2 }
    }
}

/// The EKF's Gaussian, in the plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneGaussian {
    /// Mean `[x, y]`.
    pub mean: [f64; 2],
    /// Covariance `[xx, xy, yy]` (6 significant digits).
    pub cov: [f64; 3],
}

/// The plan's prediction at one depth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayDepth {
    /// Index of the input that led here.
    pub input: usize,
    /// The prediction expected values are taken over.
    pub predicted: Cloud,
    /// The reduced mixture propagated further (absent at the last depth).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reduced: Option<Cloud>,
    /// The expected stage value here (terminal value at the last depth).
    pub value: f64,
}

/// One recorded decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayStep {
    /// Step index (0 = first decision).
    pub k: usize,
    /// Chosen input index.
    pub input: usize,
    /// The plan (input indices).
    pub plan: Vec<usize>,
    /// Its expected value.
    pub value: f64,
    /// Whether the search completed (no anytime budget cut it).
    pub complete: bool,
    /// Wall-clock decision time (ms).
    pub ms: f64,
    /// Search statistics `[expanded, pruned, leaves, propagations, reductions]`.
    pub stats: [u64; 5],
    /// The particle filter's particles (distinct positions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particles: Option<Cloud>,
    /// The EKF's Gaussian.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gaussian: Option<PlaneGaussian>,
    /// The root belief the search propagated (the reduced mixture for pds/dm).
    pub root: Cloud,
    /// Expected stage value at depth 0.
    pub root_value: f64,
    /// The plan's predictions, depths 1..=H.
    pub depths: Vec<ReplayDepth>,
    /// Per input: the exact best expected value of the sequences starting with it.
    pub input_values: Vec<f64>,
    /// A planner that plans to look: the measurement branches at each branching depth of the
    /// plan's path (absent for an open-loop planner).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub branches: Vec<ReplayBranching>,
}

/// The measurement branches of the plan's prediction at one branching depth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayBranching {
    /// Depth `1 ..= K`.
    pub depth: usize,
    /// Index of the branch the plan follows (the most probable).
    pub followed: usize,
    /// The branches.
    pub branches: Vec<ReplayBranch>,
}

/// One measurement branch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayBranch {
    /// Probability (4 significant digits).
    pub p: f64,
    /// The representative measurement (6 significant digits).
    pub z: Vec<f64>,
    /// The best expected value from its posterior on.
    pub value: f64,
    /// The best input after it.
    pub input: usize,
    /// Its posterior belief (reduced).
    pub posterior: Cloud,
}

impl ReplayStep {
    /// The record of decision `k` from the controller's decision and its explanation.
    pub fn new<I, const N: usize>(
        k: usize,
        decision: &nmpc_tree::Decision<I>,
        explanation: &nmpc_tree::Explanation<N>,
        ms: f64,
        plane: &Plane,
    ) -> ReplayStep {
        let s = decision.stats;
        let [i, j] = plane.position;
        let (particles, gaussian) = match &explanation.prior {
            Some(nmpc_tree::explain::PriorBelief::Particles(p)) => {
                (Some(Cloud::from_points(p, true, plane)), None)
            }
            Some(nmpc_tree::explain::PriorBelief::Gaussian { mean, covariance: c }) if i < N && j < N => (
                None,
                Some(PlaneGaussian {
                    mean: plane.xy(mean),
                    cov: [round_sig(c[i][i], 6), round_sig(c[i][j], 6), round_sig(c[j][j], 6)],
                }),
            ),
            _ => (None, None),
        };
        ReplayStep {
            k,
            input: decision.index,
            plan: decision.plan.clone(),
            value: round_sig(decision.value, 6),
            complete: decision.complete,
            ms: round_sig(ms, 4),
            stats: [s.nodes_expanded, s.nodes_pruned, s.leaves_evaluated, s.propagations, s.reductions],
            particles,
            gaussian,
            root: Cloud::from_points(&explanation.root, false, plane),
            root_value: round_sig(explanation.root_value, 6),
            depths: explanation
                .plan
                .iter()
                .map(|d| ReplayDepth {
                    input: d.input,
                    predicted: Cloud::from_points(&d.predicted, false, plane),
                    reduced: d.propagated.as_ref().map(|p| Cloud::from_points(p, false, plane)),
                    value: round_sig(d.expected_value, 6),
                })
                .collect(),
            input_values: explanation.input_values.iter().map(|&v| round_sig(v, 6)).collect(),
            branches: explanation
                .branches
                .iter()
                .map(|b| ReplayBranching {
                    depth: b.depth,
                    followed: b.followed,
                    branches: b
                        .branches
                        .iter()
                        .map(|x| ReplayBranch {
                            p: round_sig(x.probability, 4),
                            z: x.measurement.iter().map(|&v| round_sig(v, 6)).collect(),
                            value: round_sig(x.value, 6),
                            input: x.input,
                            posterior: Cloud::from_points(&x.posterior, false, plane),
                        })
                        .collect(),
                })
                .collect(),
        }
    }
}

/// The recording of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    /// Format version (1).
    pub version: u32,
    /// The planner.
    pub method: String,
    /// Run index.
    pub run: u64,
    /// The run's fingerprint (as in `runs.jsonl`).
    pub config: String,
    /// The input set as numbers ([`crate::system::System::input_coordinates`]).
    pub inputs: Vec<Vec<f64>>,
    /// What each of those numbers is ([`crate::system::System::input_axes`]); empty: bare
    /// numbers.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub input_axes: Vec<crate::system::Measure>,
    /// One entry per decision.
    pub steps: Vec<ReplayStep>,
}

impl Replay {
    /// The file of `method`'s run `run` in the output directory `dir`.
    pub fn path(dir: &Path, method: &str, run: u64) -> PathBuf {
        dir.join(REPLAYS_DIR).join(format!("{method}-{run}.json"))
    }

    /// Writes it (compact JSON) to [`Replay::path`].
    ///
    /// # Errors
    /// [`ExperimentError::Io`].
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        let path = Replay::path(dir, &self.method, self.run);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| ExperimentError::io(parent, e))?;
        }
        let text =
            serde_json::to_string(self).map_err(|e| ExperimentError::io(&path, std::io::Error::other(e)))?;
        std::fs::write(&path, text).map_err(|e| ExperimentError::io(&path, e))?;
        Ok(path)
    }

    /// Reads one.
    ///
    /// # Errors
    /// [`ExperimentError::Io`] if missing, [`ExperimentError::InvalidInput`] if unparsable.
    pub fn read(path: &Path) -> Result<Replay> {
        let text = std::fs::read_to_string(path).map_err(|e| ExperimentError::io(path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| ExperimentError::input(path, format!("not a replay recording: {e}")))
    }
}

/// The recorded runs of an output directory, as (method, run), sorted.
///
/// # Errors
/// [`ExperimentError::Io`] if the directory exists but cannot be listed.
pub fn recorded_runs(dir: &Path) -> Result<Vec<(String, u64)>> {
    let replays = dir.join(REPLAYS_DIR);
    let entries = match std::fs::read_dir(&replays) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(ExperimentError::io(&replays, e)),
    };
    let mut found: Vec<(String, u64)> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let stem = name.strip_suffix(".json")?;
            let (m, r) = stem.rsplit_once('-')?;
            Some((m.to_string(), r.parse().ok()?))
        })
        .collect();
    found.sort();
    Ok(found)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    // The file stores exactly these numbers.
    #![allow(clippy::float_cmp)]
    use super::*;

    #[test]
    fn rounding() {
        assert_eq!(round_to(1234.5678, 2), 1234.57);
        assert_eq!(round_sig(0.00123456, 4), 0.001235);
        assert_eq!(round_sig(-3.99999999, 6), -4.0);
    }

    #[test]
    fn cloud_merges_copies_and_drops_uniform_weights() {
        use nmpc_tree::explain::WeightedPoints;
        let pts = WeightedPoints {
            points: vec![[1.0, 2.0, 0.0], [1.0, 2.0, 0.0], [3.0, 4.0, 0.0]],
            weights: vec![1.0 / 3.0; 3],
        };
        let merged = Cloud::from_points(&pts, true, &Plane::default());
        assert_eq!(merged.xy, vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(merged.w, Some(vec![0.6667, 0.3333]));
        let kept = Cloud::from_points(&pts, false, &Plane::default());
        assert_eq!((kept.len(), kept.w), (3, None));
        // Another plane: y, x of a 4-D state, in metres (five decimals).
        let pts = WeightedPoints { points: vec![[9.0, 0.123456, 0.5, 0.0]], weights: vec![1.0] };
        let plane = Plane { position: [2, 1], decimals: 5 };
        assert_eq!(Cloud::from_points(&pts, false, &plane).xy, vec![0.5, 0.12346]);
    }
}
