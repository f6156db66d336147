//! Per-decision recordings of chosen runs (`compare --record pds:0-4,det:0`) and the
//! self-contained HTML replay drawn from them (`pds-bench replay`).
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
//! One file, no external resources: the map (obstacles, path, landmarks), each method's true
//! trajectory and estimate as inline SVG drawn here, the recordings as JSON in a
//! `<script type="application/json">`, and [`REPLAY_JS`] (plain JavaScript) drawing the step
//! shown by the slider: the particle cloud (or the EKF's 2-sigma ellipse), the reduced root
//! mixture, the planned trajectory with each depth's mixture (circle area proportional to
//! weight) and the value of every first input. Opened with `#selftest` the page steps
//! through every step by itself and writes the counts it drew into `<pre id="selftest">` and
//! the document title (what the browser test reads); `#step=K` opens at step `K`, `#zoom=Z` zoomed `Z` times around the estimate.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::compare::{RUNS_FILE, load_dir, map_view};
use crate::config::{Method, ScenarioFile};
use crate::error::{HarnessError, Result};
use crate::plot::{MapView, method_colour};
use crate::records::RunRecord;

/// Directory of the recordings inside an output directory.
pub const REPLAYS_DIR: &str = "replays";

/// The JavaScript of the replay page.
pub const REPLAY_JS: &str = include_str!("replay.js");
const REPLAY_CSS: &str = include_str!("replay.css");

/// Which runs to record: `--record pds:0-4,det:0` (a method, a colon, run indices or ranges
/// `a-b` or `*`; an item without a method continues the previous one: `pds:0,3,7-9`).
///
/// ```
/// use bench_harness::replay::RecordSpec;
/// use bench_harness::config::Method;
/// let spec: RecordSpec = "pds:0-4,7,det:0".parse()?;
/// assert!(spec.contains(Method::Pds, 4) && spec.contains(Method::Pds, 7) && !spec.contains(Method::Pds, 5));
/// assert!(spec.contains(Method::Det, 0) && !spec.contains(Method::Ekf, 0));
/// assert!("0-4".parse::<RecordSpec>().is_err() && "pds:4-1".parse::<RecordSpec>().is_err());
/// # Ok::<(), String>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordSpec {
    /// Per method: inclusive run ranges.
    ranges: BTreeMap<Method, Vec<(u64, u64)>>,
}

impl RecordSpec {
    /// Whether run `run` of `method` is recorded.
    pub fn contains(&self, method: Method, run: u64) -> bool {
        self.ranges.get(&method).is_some_and(|r| r.iter().any(|&(a, b)| (a..=b).contains(&run)))
    }

    /// Whether nothing is recorded.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }
}

impl FromStr for RecordSpec {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let mut spec = RecordSpec::default();
        let mut current: Option<Method> = None;
        for item in s.split(',').map(str::trim).filter(|t| !t.is_empty()) {
            let runs = match item.split_once(':') {
                Some((m, runs)) => {
                    current = Some(m.trim().parse().map_err(|e: nmpc_tree::Error| e.to_string())?);
                    runs.trim()
                }
                None => item,
            };
            let method = match current {
                Some(m) => m,
                None if item.parse::<Method>().is_ok() => {
                    return Err(format!("'{item}': give its runs, e.g. {item}:0-4 or {item}:*"));
                }
                None => return Err(format!("'{item}': name the method first, e.g. pds:{item}")),
            };
            let number = |t: &str| {
                t.trim().parse::<u64>().map_err(|_| format!("'{t}' in '{item}' is not a run index"))
            };
            let range = match runs.split_once('-') {
                _ if runs == "*" => (0, u64::MAX),
                Some((a, b)) => (number(a)?, number(b)?),
                None => (number(runs)?, number(runs)?),
            };
            if range.0 > range.1 {
                return Err(format!("'{item}': the range is empty"));
            }
            spec.ranges.entry(method).or_default().push(range);
        }
        if spec.is_empty() {
            return Err(format!("'{s}' names no runs (e.g. pds:0-4,det:0)"));
        }
        Ok(spec)
    }
}

/// Rounds to `decimals` decimal places (what the file stores).
fn round_to(v: f64, decimals: i32) -> f64 {
    let f = 10f64.powi(decimals);
    (v * f).round() / f
}

/// Rounds to `digits` significant digits.
fn round_sig(v: f64, digits: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let magnitude = v.abs().log10().floor() as i32;
    round_to(v, digits - 1 - magnitude)
}

/// Weighted points in the plane, compact: `xy` flattened, `w` absent when uniform.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Cloud {
    /// `[x0, y0, x1, y1, ...]` in mm (0.01 mm).
    pub xy: Vec<f64>,
    /// Weights (4 significant digits), or `None` when all are equal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w: Option<Vec<f64>>,
}

impl Cloud {
    /// From weighted 3-D points (x, y used), merging points at the same rounded position.
    pub fn from_points(points: &nmpc_tree::explain::WeightedPoints<3>, merge: bool) -> Cloud {
        let mut xy = Vec::with_capacity(points.len() * 2);
        let mut w: Vec<f64> = Vec::with_capacity(points.len());
        let mut seen: std::collections::HashMap<(i64, i64), usize> = std::collections::HashMap::new();
        for (p, &wi) in points.points.iter().zip(&points.weights) {
            let (x, y) = (round_to(p[0], 2), round_to(p[1], 2));
            if merge {
                let key = ((x * 100.0).round() as i64, (y * 100.0).round() as i64);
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

/// The EKF's Gaussian, in the plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneGaussian {
    /// Mean `[x, y]` (mm).
    pub mean: [f64; 2],
    /// Covariance `[xx, xy, yy]` (mm^2, 6 significant digits).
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
}

impl ReplayStep {
    /// The record of decision `k` from the controller's decision and its explanation.
    pub fn new<I>(
        k: usize,
        decision: &nmpc_tree::Decision<I>,
        explanation: &nmpc_tree::Explanation<3>,
        ms: f64,
    ) -> ReplayStep {
        let s = decision.stats;
        let (particles, gaussian) = match &explanation.prior {
            Some(nmpc_tree::explain::PriorBelief::Particles(p)) => (Some(Cloud::from_points(p, true)), None),
            Some(nmpc_tree::explain::PriorBelief::Gaussian { mean, covariance: c }) => (
                None,
                Some(PlaneGaussian {
                    mean: [round_to(mean[0], 2), round_to(mean[1], 2)],
                    cov: [round_sig(c[0][0], 6), round_sig(c[0][1], 6), round_sig(c[1][1], 6)],
                }),
            ),
            None => (None, None),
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
            root: Cloud::from_points(&explanation.root, false),
            root_value: round_sig(explanation.root_value, 6),
            depths: explanation
                .plan
                .iter()
                .map(|d| ReplayDepth {
                    input: d.input,
                    predicted: Cloud::from_points(&d.predicted, false),
                    reduced: d.propagated.as_ref().map(|p| Cloud::from_points(p, false)),
                    value: round_sig(d.expected_value, 6),
                })
                .collect(),
            input_values: explanation.input_values.iter().map(|&v| round_sig(v, 6)).collect(),
        }
    }
}

/// The recording of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    /// Format version (1).
    pub version: u32,
    /// The method.
    pub method: Method,
    /// Run index.
    pub run: u64,
    /// The run's fingerprint (as in `runs.jsonl`).
    pub config: String,
    /// The input set `[step mm, turn rad]`.
    pub inputs: Vec<[f64; 2]>,
    /// One entry per decision.
    pub steps: Vec<ReplayStep>,
}

impl Replay {
    /// The file of `method`'s run `run` in the output directory `dir`.
    pub fn path(dir: &Path, method: Method, run: u64) -> PathBuf {
        dir.join(REPLAYS_DIR).join(format!("{method}-{run}.json"))
    }

    /// Writes it (compact JSON) to [`Replay::path`].
    ///
    /// # Errors
    /// [`HarnessError::Io`].
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        let path = Replay::path(dir, self.method, self.run);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| HarnessError::io(parent, e))?;
        }
        let text =
            serde_json::to_string(self).map_err(|e| HarnessError::io(&path, std::io::Error::other(e)))?;
        std::fs::write(&path, text).map_err(|e| HarnessError::io(&path, e))?;
        Ok(path)
    }

    /// Reads one.
    ///
    /// # Errors
    /// [`HarnessError::Io`] if missing, [`HarnessError::InvalidInput`] if unparsable.
    pub fn read(path: &Path) -> Result<Replay> {
        let text = std::fs::read_to_string(path).map_err(|e| HarnessError::io(path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| HarnessError::input(path, format!("not a replay recording: {e}")))
    }
}

/// The recorded runs of an output directory, as (method, run), sorted.
///
/// # Errors
/// [`HarnessError::Io`] if the directory exists but cannot be listed.
pub fn recorded_runs(dir: &Path) -> Result<Vec<(Method, u64)>> {
    let replays = dir.join(REPLAYS_DIR);
    let entries = match std::fs::read_dir(&replays) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(HarnessError::io(&replays, e)),
    };
    let mut found: Vec<(Method, u64)> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let stem = name.strip_suffix(".json")?;
            let (m, r) = stem.split_once('-')?;
            Some((m.parse().ok()?, r.parse().ok()?))
        })
        .collect();
    found.sort();
    Ok(found)
}

/// One panel of the page: a method's run with its recording.
#[derive(Debug, Serialize)]
struct Panel<'a> {
    method: Method,
    title: &'static str,
    colour: String,
    truth: Vec<[f64; 3]>,
    estimate: Vec<[f64; 3]>,
    collision: Option<[f64; 2]>,
    stop: crate::records::StopReason,
    distance_mm: f64,
    inputs: &'a [[f64; 2]],
    steps: &'a [ReplayStep],
}

/// Screen mapping of the map (shared by the SVG drawn here and the script).
#[derive(Debug, Clone, Copy, Serialize)]
struct Frame {
    x0: f64,
    y1: f64,
    s: f64,
    w: f64,
    h: f64,
}

impl Frame {
    fn fit(points: impl Iterator<Item = [f64; 2]>, width: f64) -> Frame {
        let (mut x0, mut y0, mut x1, mut y1) =
            (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for [x, y] in points.filter(|p| p[0].is_finite() && p[1].is_finite()) {
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
        if !x0.is_finite() {
            (x0, y0, x1, y1) = (0.0, 0.0, 1.0, 1.0);
        }
        let pad = 0.04 * (x1 - x0).max(y1 - y0).max(1.0);
        let (x0, y0, x1, y1) = (x0 - pad, y0 - pad, x1 + pad, y1 + pad);
        let s = width / (x1 - x0);
        let h = ((y1 - y0) * s).clamp(200.0, 1.6 * width);
        Frame { x0, y1, s, w: width, h }
    }

    fn px(&self, p: [f64; 2]) -> (f64, f64) {
        (round_to((p[0] - self.x0) * self.s, 1), round_to((self.y1 - p[1]) * self.s, 1))
    }

    fn polyline(&self, pts: impl Iterator<Item = [f64; 2]>) -> String {
        let mut s = String::new();
        for p in pts {
            let (x, y) = self.px(p);
            let _ = write!(s, "{x},{y} ");
        }
        s.trim_end().to_string()
    }
}

fn colour_hex(method: Method) -> String {
    let c = method_colour(method);
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The static layer of one panel: map, the whole true trajectory and the estimate.
fn static_svg(frame: &Frame, map: &MapView, panel: &Panel<'_>) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg class="map" data-method="{}" viewBox="0 0 {} {}" width="{}" height="{}" xmlns="http://www.w3.org/2000/svg">"#,
        panel.method,
        frame.w,
        frame.h.round(),
        frame.w,
        frame.h.round()
    );
    let _ = write!(s, r#"<rect width="100%" height="100%" fill="white"/><g class="static">"#);
    for poly in &map.obstacles {
        let _ = write!(s, r#"<polygon class="obstacle" points="{}"/>"#, frame.polyline(poly.iter().copied()));
    }
    let _ = write!(s, r#"<polyline class="path" points="{}"/>"#, frame.polyline(map.path.iter().copied()));
    for &l in &map.landmarks {
        let (x, y) = frame.px(l);
        let _ = write!(
            s,
            r#"<path class="landmark" d="M{x},{} l-6,11 h12 z"><title>landmark ({:.0}, {:.0}) mm</title></path>"#,
            y - 7.0,
            l[0],
            l[1]
        );
    }
    let _ = write!(
        s,
        r#"<polyline class="truth" points="{}"/>"#,
        frame.polyline(panel.truth.iter().map(|p| [p[0], p[1]]))
    );
    let _ = write!(
        s,
        r#"<polyline class="estimate" points="{}"/>"#,
        frame.polyline(panel.estimate.iter().map(|p| [p[0], p[1]]))
    );
    if let Some(c) = panel.collision {
        let (x, y) = frame.px(c);
        let _ = write!(
            s,
            r#"<path class="collision" d="M{},{} l10,10 m0,-10 l-10,10"><title>collision at ({:.1}, {:.1}) mm</title></path>"#,
            x - 5.0,
            y - 5.0,
            c[0],
            c[1]
        );
    }
    s.push_str(r#"</g><g class="dyn"></g></svg>"#);
    s
}

/// The replay page for the given runs (one panel per record, side by side, one slider).
///
/// # Errors
/// [`HarnessError::Usage`] when a record and its recording disagree (another run or
/// configuration).
pub fn replay_html(map: &MapView, runs: &[(&RunRecord, &Replay)]) -> Result<String> {
    for (record, replay) in runs {
        if record.method != replay.method || record.run != replay.run || record.config != replay.config {
            return Err(HarnessError::Usage {
                flag: "--run",
                reason: format!(
                    "the recording of {} run {} was made with another configuration than runs.jsonl's",
                    replay.method, replay.run
                ),
            });
        }
    }
    let panels: Vec<Panel<'_>> = runs
        .iter()
        .map(|(r, rep)| Panel {
            method: r.method,
            title: r.method.title(),
            colour: colour_hex(r.method),
            truth: r
                .truth
                .iter()
                .map(|p| [round_to(p[0], 2), round_to(p[1], 2), round_to(p[2], 5)])
                .collect(),
            estimate: r
                .estimate
                .iter()
                .map(|p| [round_to(p[0], 2), round_to(p[1], 2), round_to(p[2], 5)])
                .collect(),
            collision: r.collision_at.map(|c| [round_to(c[0], 2), round_to(c[1], 2)]),
            stop: r.stop,
            distance_mm: round_to(r.distance_mm, 1),
            inputs: &rep.inputs,
            steps: &rep.steps,
        })
        .collect();
    let width = if panels.len() > 1 { 620.0 } else { 900.0 };
    let frame = Frame::fit(
        map.obstacles
            .iter()
            .flatten()
            .copied()
            .chain(map.path.iter().copied())
            .chain(map.landmarks.iter().copied())
            .chain(panels.iter().flat_map(|p| p.truth.iter().map(|t| [t[0], t[1]]))),
        width,
    );
    let run = runs.first().map_or(0, |(r, _)| r.run);
    let names: Vec<&str> = panels.iter().map(|p| p.method.name()).collect();
    let data = serde_json::json!({ "frame": frame, "map": map.name, "run": run, "panels": panels });
    // `</` must not end the script element early.
    let data = data.to_string().replace("</", "<\\/");
    let mut h = String::new();
    let title = format!("replay: {} run {run} ({})", map.name, names.join(", "));
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\n<style>{REPLAY_CSS}</style></head>\n<body>\n",
        escape(&title)
    );
    let _ = write!(
        h,
        "<header><h1>{}</h1><div class=\"controls\"><button id=\"play\" type=\"button\">play</button> \
         <input id=\"step\" type=\"range\" min=\"0\" max=\"0\" value=\"0\" aria-label=\"step\"> \
         <span id=\"stepno\"></span> <label>zoom <select id=\"zoom\"><option value=\"1\">1x</option>\
         <option value=\"2\">2x</option><option value=\"4\">4x</option><option value=\"8\">8x</option>\
         <option value=\"16\">16x</option></select></label> <span class=\"keys\">keys: left/right step, space play/pause, home/end</span></div>\
         <div id=\"info\">hover a point for its coordinates and weight</div></header>\n<main>\n",
        escape(&title)
    );
    for p in &panels {
        let _ = writeln!(
            h,
            "<section class=\"panel\" data-method=\"{}\"><h2 style=\"color:{}\">{}</h2>{}<div class=\"status\"></div>\
             <div class=\"values\"></div></section>",
            p.method,
            p.colour,
            escape(p.title),
            static_svg(&frame, map, p)
        );
    }
    h.push_str(
        "</main>\n<footer><b>legend</b>: grey dots = particles (area ~ weight after merging resampled copies; EKF: \
         2-sigma ellipse); blue = the reduced root mixture the search started from; coloured circles = the \
         chosen plan's mixture at each depth (area ~ weight; the reduced mixture where the search reduced, the \
         prediction at the last depth), joined by the planned mean trajectory; black ring = truth, cross = \
         estimate. Input values: the exact best expected value of the sequences starting with each input \
         (one search per input below the root).</footer>\n<pre id=\"selftest\" hidden></pre>\n",
    );
    let _ = writeln!(h, "<script type=\"application/json\" id=\"replay-data\">{data}</script>");
    let _ = write!(h, "<script>\n{REPLAY_JS}\n</script>\n</body></html>\n");
    Ok(h)
}

/// `replay`: the page for `methods`' run `run` of the output directory `dir`, written to `out`
/// (the map from `scenario`, default the scenario path in `meta.json`).
///
/// # Errors
/// [`HarnessError::Usage`] for a run that was not recorded; the errors of reading the
/// directory, its scenario and the recordings; I/O errors writing `out`.
pub fn write_replay(
    dir: &Path,
    methods: &[Method],
    run: u64,
    scenario: Option<&Path>,
    out: &Path,
) -> Result<PathBuf> {
    let (meta, records) = load_dir(dir)?;
    let file = ScenarioFile::load(scenario.unwrap_or(Path::new(&meta.scenario_path)))?;
    let map = map_view(&file.scenario);
    let mut pairs = Vec::new();
    for &m in methods {
        let record =
            records.iter().find(|r| r.method == m && r.run == run).ok_or_else(|| HarnessError::Usage {
                flag: "--run",
                reason: format!("{} holds no run {run} of method {m}", dir.join(RUNS_FILE).display()),
            })?;
        let path = Replay::path(dir, m, run);
        if !path.exists() {
            return Err(HarnessError::Usage {
                flag: "--run",
                reason: format!(
                    "run {run} of {m} was not recorded (no {}); record it with compare --record {m}:{run}",
                    path.display()
                ),
            });
        }
        pairs.push((record, Replay::read(&path)?));
    }
    let refs: Vec<(&RunRecord, &Replay)> = pairs.iter().map(|(r, p)| (*r, p)).collect();
    let html = replay_html(&map, &refs)?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| HarnessError::io(parent, e))?;
    }
    std::fs::write(out, html).map_err(|e| HarnessError::io(out, e))?;
    Ok(out.to_path_buf())
}

/// For `report`: one page per recorded run index of `dir` (every method recorded for it side
/// by side), written into `figures` as `replay-<run>.html`. Returns (run, methods, path).
///
/// # Errors
/// As [`write_replay`].
pub fn write_recorded_replays(
    dir: &Path,
    figures: &Path,
    prefix: &str,
) -> Result<Vec<(u64, Vec<Method>, PathBuf)>> {
    let mut by_run: BTreeMap<u64, Vec<Method>> = BTreeMap::new();
    for (m, r) in recorded_runs(dir)? {
        by_run.entry(r).or_default().push(m);
    }
    let mut written = Vec::new();
    for (run, mut methods) in by_run {
        methods.sort();
        let out = figures.join(format!("{prefix}replay-{run}.html"));
        write_replay(dir, &methods, run, None, &out)?;
        written.push((run, methods, out));
    }
    Ok(written)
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
        let merged = Cloud::from_points(&pts, true);
        assert_eq!(merged.xy, vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(merged.w, Some(vec![0.6667, 0.3333]));
        let kept = Cloud::from_points(&pts, false);
        assert_eq!((kept.len(), kept.w), (3, None));
    }

    #[test]
    fn record_spec_errors() {
        for bad in ["", "pds", "pds:x", "mpc:0", "pds:3-1", "0"] {
            assert!(bad.parse::<RecordSpec>().is_err(), "{bad}");
        }
        let all: RecordSpec = "dm:*".parse().unwrap();
        assert!(all.contains(Method::Dm, 99) && !all.contains(Method::Pds, 0));
    }
}
