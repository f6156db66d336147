//! `compare`, `merge`, `plot` and `report`: the Monte-Carlo comparison and its outputs.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::{Method, MethodSettings, ScenarioFile, method_json, validate_settings};
use crate::error::{HarnessError, Result};
use crate::plot::{MapView, MethodRuns, draw_map};
use crate::progress::{Progress, ProgressMode};
use crate::records::{RunLog, RunRecord, index_records, load_runs};
use crate::seeds::fnv1a64;
use crate::sim::{RunSetup, TruthCollision, simulate};
use crate::table::{Table, summarise};

/// File names inside an output directory.
pub const RUNS_FILE: &str = "runs.jsonl";
/// Metadata of the comparison that produced a directory.
pub const META_FILE: &str = "meta.json";

/// `--shard i/n`: run only the runs with `run % n == i - 1` (1-based `i`, as Slurm array and GNU
/// parallel job numbers usually are). Deterministic and disjoint; the union over `i = 1..=n`
/// is every run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1-based shard number.
    pub index: u64,
    /// Number of shards.
    pub count: u64,
}

impl Shard {
    /// Whether run `run` belongs to this shard.
    pub fn contains(self, run: u64) -> bool {
        run % self.count == self.index - 1
    }
}

impl FromStr for Shard {
    type Err = String;
    /// ```
    /// use bench_harness::compare::Shard;
    /// let s: Shard = "2/3".parse()?;
    /// assert!(s.contains(1) && s.contains(4) && !s.contains(0));
    /// assert!("0/3".parse::<Shard>().is_err());
    /// assert!("4/3".parse::<Shard>().is_err());
    /// # Ok::<(), String>(())
    /// ```
    fn from_str(s: &str) -> std::result::Result<Shard, String> {
        let (i, n) = s.split_once('/').ok_or_else(|| format!("'{s}' is not of the form i/n (e.g. 1/4)"))?;
        let index: u64 = i.trim().parse().map_err(|_| format!("'{i}' in '{s}' is not a whole number"))?;
        let count: u64 = n.trim().parse().map_err(|_| format!("'{n}' in '{s}' is not a whole number"))?;
        if count == 0 {
            return Err(format!("'{s}': the number of shards must be at least 1"));
        }
        if index == 0 || index > count {
            return Err(format!("'{s}': the shard number must be in 1..={count}"));
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Everything `compare` takes.
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// Scenario file.
    pub scenario: PathBuf,
    /// Runs per method.
    pub runs: u64,
    /// Methods, in table order.
    pub methods: Vec<Method>,
    /// Base seed.
    pub seed: u64,
    /// Worker threads (0: all cores).
    pub threads: usize,
    /// Optional shard.
    pub shard: Option<Shard>,
    /// Output directory.
    pub out: PathBuf,
    /// Keep and skip the runs already in `runs.jsonl`.
    pub resume: bool,
    /// Draw the SVG plots.
    pub plots: bool,
    /// Progress display.
    pub progress: ProgressMode,
    /// Controller settings; `None`: the scenario file's (its `[controllers]` table, the
    /// paper's values where absent).
    pub settings: Option<MethodSettings>,
    /// Particle-filter size; `None`: the scenario file's.
    pub particles: Option<usize>,
    /// Anytime budget of every decision in node expansions; `None`: the exact search.
    pub max_expansions: Option<u64>,
    /// Anytime budget of every decision in wall-clock milliseconds; `None`: none.
    pub deadline_ms: Option<f64>,
    /// Collision rule of the truth simulation.
    pub collision: TruthCollision,
    /// Runs whose every decision is recorded into `OUT/replays/` (`--record`; not part of the
    /// fingerprints: recording changes no result).
    pub record: Option<crate::replay::RecordSpec>,
}

impl CompareOptions {
    /// The defaults of the `compare` command (paper scenario, 100 runs, four methods, `out/`).
    pub fn paper_defaults() -> Self {
        CompareOptions {
            scenario: PathBuf::from("scenarios/paper-fig2.toml"),
            runs: 100,
            methods: Method::ALL.to_vec(),
            seed: 1,
            threads: 0,
            shard: None,
            out: PathBuf::from("out"),
            resume: false,
            plots: true,
            progress: ProgressMode::Auto,
            settings: None,
            particles: None,
            max_expansions: None,
            deadline_ms: None,
            collision: TruthCollision::Segment,
            record: None,
        }
    }
}

/// What produced an output directory (`meta.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunMeta {
    /// Harness version.
    pub version: String,
    /// Scenario file as given.
    pub scenario_path: String,
    /// Scenario name.
    pub scenario_name: String,
    /// FNV-1a of the scenario file text.
    pub scenario_hash: String,
    /// Base seed.
    pub seed: u64,
    /// Runs per method requested.
    pub runs: u64,
    /// Methods requested.
    pub methods: Vec<Method>,
    /// Shard, if any.
    pub shard: Option<Shard>,
    /// Particle count.
    pub particles: usize,
    /// Controller settings used.
    pub controllers: MethodSettings,
    /// Fingerprint per method.
    pub configs: BTreeMap<Method, String>,
    /// Worker threads used by the last invocation.
    pub threads: usize,
    /// Wall-clock seconds of the last invocation.
    pub wall_seconds: f64,
    /// Runs simulated by the last invocation (fewer than the total after a resume).
    pub runs_simulated: usize,
    /// Collision rule of the truth simulation.
    #[serde(default)]
    pub collision: TruthCollision,
    /// Anytime budget of every decision in node expansions (`None`: the exact search).
    #[serde(default)]
    pub max_expansions: Option<u64>,
    /// Anytime budget of every decision in ms (`None`: none).
    #[serde(default)]
    pub deadline_ms: Option<f64>,
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text =
        serde_json::to_string_pretty(value).map_err(|e| HarnessError::io(path, std::io::Error::other(e)))?;
    crate::limits::write_atomic(path, (text + "\n").as_bytes())
}

/// Reads `meta.json` of an output directory.
///
/// # Errors
/// [`HarnessError::Io`] if missing; [`HarnessError::InvalidInput`] if unparsable.
pub fn read_meta(dir: &Path) -> Result<RunMeta> {
    let p = dir.join(META_FILE);
    let text = crate::limits::read_text(&p, crate::limits::MAX_META_FILE_BYTES)?;
    serde_json::from_str(&text).map_err(|e| {
        HarnessError::input(
            &p,
            format!(
                "line {}, column {}: {}; expected the meta.json that `pds-bench compare` writes",
                e.line(),
                e.column(),
                crate::limits::json_message(&e)
            ),
        )
    })
}

/// The map of a scenario as the plots need it.
pub fn map_view(scenario: &robot_walker::Scenario) -> MapView {
    let start = scenario.start();
    MapView {
        name: scenario.name().to_string(),
        obstacles: scenario
            .obstacles()
            .iter()
            .map(|p| p.vertices().iter().map(|v| [v.x, v.y]).collect())
            .collect(),
        path: scenario.path_points().iter().map(|p| [p.x, p.y]).collect(),
        start: [start[0], start[1], start[2]],
        landmarks: scenario.landmarks().iter().map(|p| [p.x, p.y]).collect(),
    }
}

fn fingerprints(
    file: &ScenarioFile,
    controllers: &MethodSettings,
    particles: usize,
    seed: u64,
    collision: TruthCollision,
    budget: (Option<u64>, Option<f64>),
) -> BTreeMap<Method, String> {
    Method::ALL
        .iter()
        .map(|&m| {
            let mut key = serde_json::json!({
                "scenario": file.text_hash, "seed": seed, "method": m.name(),
                "settings": method_json(controllers, m, particles),
            });
            // The default rule is left out of the key, so fingerprints of earlier outputs stay valid.
            if collision != TruthCollision::Segment {
                key["collision"] = serde_json::json!(collision);
            }
            // Likewise the anytime budgets, only when set.
            if let Some(n) = budget.0 {
                key["max_expansions"] = serde_json::json!(n);
            }
            if let Some(ms) = budget.1 {
                key["deadline_ms"] = serde_json::json!(ms);
            }
            (m, format!("{:016x}", fnv1a64(key.to_string().as_bytes())))
        })
        .collect()
}

/// The result of a comparison.
#[derive(Debug, Clone)]
pub struct CompareOutcome {
    /// The table over all runs of this configuration in the directory.
    pub table: Table,
    /// The metadata written.
    pub meta: RunMeta,
}

/// Runs (or resumes) a comparison and writes all its outputs into `opts.out`.
///
/// # Errors
/// Usage errors for inconsistent options, invalid scenario files, I/O errors, failed runs.
pub fn run_compare(opts: &CompareOptions) -> Result<CompareOutcome> {
    let started = Instant::now();
    if opts.runs == 0 {
        return Err(HarnessError::Usage { flag: "--runs", reason: "must be at least 1".into() });
    }
    if opts.methods.is_empty() {
        return Err(HarnessError::Usage { flag: "--methods", reason: "give at least one method".into() });
    }
    let mut methods = Vec::new();
    for m in &opts.methods {
        if !methods.contains(m) {
            methods.push(*m);
        }
    }
    crate::limits::check_compare_flags(opts.runs, opts.threads, opts.particles)?;
    let file = ScenarioFile::load(&opts.scenario)?;
    let controllers = match &opts.settings {
        Some(settings) => {
            crate::limits::check_flag_settings(settings, file.scenario.inputs().len())?;
            validate_settings(settings, Path::new("command line"))?;
            settings.clone()
        }
        None => file.controllers().clone(),
    };
    let particles = opts.particles.unwrap_or_else(|| file.scenario.particles());
    if particles == 0 {
        return Err(HarnessError::Usage { flag: "--particles", reason: "must be at least 1".into() });
    }
    if let Some(ms) = opts.deadline_ms
        && !(ms.is_finite() && ms > 0.0 && ms < 1e9)
    {
        return Err(HarnessError::Usage {
            flag: "--deadline-ms",
            reason: format!("{ms} is not a duration in ms (> 0)"),
        });
    }
    let budget = (opts.max_expansions, opts.deadline_ms);
    let configs = fingerprints(&file, &controllers, particles, opts.seed, opts.collision, budget);

    std::fs::create_dir_all(&opts.out).map_err(|e| HarnessError::io(&opts.out, e))?;
    let runs_path = opts.out.join(RUNS_FILE);
    let (log, existing) = RunLog::open(&runs_path, opts.resume)?;
    let in_scope = |r: &RunRecord| {
        methods.contains(&r.method) && r.run < opts.runs && opts.shard.is_none_or(|s| s.contains(r.run))
    };
    let mut done = BTreeSet::new();
    for r in existing.iter().filter(|r| in_scope(r)) {
        if configs.get(&r.method) != Some(&r.config) {
            return Err(HarnessError::input(
                &runs_path,
                format!(
                    "holds run {} of method {} made with another scenario, seed or setting (config {}, now {}); \
                     use a fresh --out or run without --resume",
                    r.run,
                    r.method,
                    r.config,
                    configs.get(&r.method).map_or("?", String::as_str)
                ),
            ));
        }
        done.insert((r.method, r.run));
    }
    // Run-major order, so every method progresses evenly and the ETA is representative.
    let tasks: Vec<(Method, u64)> = (0..opts.runs)
        .filter(|&r| opts.shard.is_none_or(|s| s.contains(r)))
        .flat_map(|r| methods.iter().map(move |&m| (m, r)))
        .filter(|(m, r)| !done.contains(&(*m, *r)))
        .collect();

    let threads = if opts.threads == 0 {
        std::thread::available_parallelism().map_or(1, usize::from)
    } else {
        opts.threads
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| HarnessError::Usage { flag: "--threads", reason: e.to_string() })?;
    let label = format!("{} x {} runs", file.scenario.name(), methods.len());
    let progress = Progress::new(opts.progress, tasks.len() as u64, &label);
    let setup = RunSetup {
        scenario: &file.scenario,
        controllers: &controllers,
        particles,
        seed: opts.seed,
        collision: opts.collision,
        max_expansions: opts.max_expansions,
        deadline: opts.deadline_ms.map(|ms| std::time::Duration::from_secs_f64(ms / 1e3)),
    };
    let result: Result<()> = pool.install(|| {
        tasks.par_iter().try_for_each(|&(method, run)| {
            let config = configs.get(&method).map_or("", String::as_str);
            let failed = |e: crate::sim::RunError| HarnessError::RunFailed {
                method: method.name().to_string(),
                run,
                reason: e.to_string(),
            };
            let record = if opts.record.as_ref().is_some_and(|r| r.contains(method, run)) {
                let (record, steps) =
                    crate::sim::simulate_recorded(&setup, method, run, config).map_err(failed)?;
                crate::replay::Replay {
                    version: 1,
                    method,
                    run,
                    config: record.config.clone(),
                    inputs: file.scenario.inputs().iter().map(|u| [u.step, u.turn]).collect(),
                    steps,
                }
                .write(&opts.out)?;
                record
            } else {
                simulate(&setup, method, run, config).map_err(failed)?
            };
            log.append(&record)?;
            progress.inc();
            Ok(())
        })
    });
    progress.finish();
    drop(log);
    result?;

    let meta = RunMeta {
        version: env!("CARGO_PKG_VERSION").to_string(),
        scenario_path: opts.scenario.display().to_string(),
        scenario_name: file.scenario.name().to_string(),
        scenario_hash: file.text_hash.clone(),
        seed: opts.seed,
        runs: opts.runs,
        methods: methods.clone(),
        shard: opts.shard,
        particles,
        controllers,
        configs,
        threads,
        wall_seconds: started.elapsed().as_secs_f64(),
        runs_simulated: tasks.len(),
        collision: opts.collision,
        max_expansions: opts.max_expansions,
        deadline_ms: opts.deadline_ms,
    };
    write_json(&opts.out.join(META_FILE), &meta)?;
    let records: Vec<RunRecord> = load_runs(&runs_path)?
        .records
        .into_iter()
        .filter(|r| in_scope(r) && meta.configs.get(&r.method) == Some(&r.config))
        .collect();
    let records: Vec<RunRecord> = index_records(records, &runs_path)?.into_values().collect();
    let table = write_outputs(&opts.out, &meta, &records, opts.plots.then_some(&file.scenario))?;
    Ok(CompareOutcome { table, meta })
}

fn write_outputs(
    dir: &Path,
    meta: &RunMeta,
    records: &[RunRecord],
    plots: Option<&robot_walker::Scenario>,
) -> Result<Table> {
    let table = summarise(&meta.scenario_name, meta.seed, &meta.methods, records);
    table.write_all(dir)?;
    if let Some(scenario) = plots {
        write_plots(dir, scenario, &meta.methods, records, 25)?;
    }
    Ok(table)
}

/// Writes `fig3-<method>.svg` per method (its first `count` runs by index) and `fig3-all.svg`.
///
/// # Errors
/// [`HarnessError::Plot`] if a file cannot be written.
pub fn write_plots(
    dir: &Path,
    scenario: &robot_walker::Scenario,
    methods: &[Method],
    records: &[RunRecord],
    count: usize,
) -> Result<Vec<PathBuf>> {
    let map = map_view(scenario);
    let mut groups = Vec::new();
    for m in methods {
        let mut all: Vec<&RunRecord> = records.iter().filter(|r| r.method == *m).collect();
        all.sort_by_key(|r| r.run);
        let mean =
            (!all.is_empty()).then(|| all.iter().map(|r| r.distance_mm).sum::<f64>() / all.len() as f64);
        all.truncate(count);
        groups.push(MethodRuns { method: *m, runs: all, mean_distance_mm: mean });
    }
    let mut written = Vec::new();
    for g in &groups {
        let p = dir.join(format!("fig3-{}.svg", g.method));
        let title = format!("{}: {} ({} runs shown)", map.name, g.method.title(), g.runs.len());
        draw_map(&p, &map, std::slice::from_ref(g), &title)?;
        written.push(p);
    }
    let p = dir.join("fig3-all.svg");
    draw_map(&p, &map, &groups, &format!("{}: all methods", map.name))?;
    written.push(p);
    Ok(written)
}

/// `merge DIR... --out OUT`: combines the runs of several output directories (shards) into one
/// `runs.jsonl`, table, `meta.json` and plots. The directories must come from the same scenario
/// file, seed and settings; duplicate runs must agree.
///
/// # Errors
/// [`HarnessError::InvalidInput`] for mixed configurations or conflicting runs; I/O errors.
pub fn run_merge(dirs: &[PathBuf], out: &Path, plots: bool) -> Result<(Table, Vec<(Method, u64)>)> {
    let Some(first_dir) = dirs.first() else {
        return Err(HarnessError::Usage { flag: "DIR", reason: "give at least one directory".into() });
    };
    let first = read_meta(first_dir)?;
    let mut methods = BTreeSet::new();
    let mut runs = 0;
    let mut records = Vec::new();
    let mut wall = 0.0;
    for d in dirs {
        let meta = read_meta(d)?;
        if meta.scenario_hash != first.scenario_hash
            || meta.seed != first.seed
            || meta.configs != first.configs
        {
            return Err(HarnessError::input(
                d.join(META_FILE),
                format!(
                    "was made with another scenario file, seed or settings than {} (seed {} vs {}, scenario {} vs {})",
                    first_dir.display(),
                    meta.seed,
                    first.seed,
                    meta.scenario_hash,
                    first.scenario_hash
                ),
            ));
        }
        methods.extend(meta.methods.iter().copied());
        runs = runs.max(meta.runs);
        wall += meta.wall_seconds;
        let runs_path = d.join(RUNS_FILE);
        let loaded = crate::records::load_shard_runs(&runs_path)?;
        records
            .extend(loaded.records.into_iter().filter(|r| first.configs.get(&r.method) == Some(&r.config)));
    }
    let merged: Vec<RunRecord> = index_records(records, out)?.into_values().collect();
    let methods: Vec<Method> = methods.into_iter().collect();
    let missing: Vec<(Method, u64)> = methods
        .iter()
        .flat_map(|m| (0..runs).map(move |r| (*m, r)))
        .filter(|(m, r)| !merged.iter().any(|x| x.method == *m && x.run == *r))
        .collect();
    std::fs::create_dir_all(out).map_err(|e| HarnessError::io(out, e))?;
    let runs_path = out.join(RUNS_FILE);
    let mut sorted = merged.clone();
    sorted.sort_by_key(|r| (r.method, r.run));
    let (log, _) = RunLog::open(&runs_path, false)?;
    for r in &sorted {
        log.append(r)?;
    }
    drop(log);
    let meta = RunMeta { methods, runs, shard: None, wall_seconds: wall, runs_simulated: 0, ..first };
    write_json(&out.join(META_FILE), &meta)?;
    let scenario = if plots { ScenarioFile::load(Path::new(&meta.scenario_path)).ok() } else { None };
    let table = write_outputs(out, &meta, &sorted, scenario.as_ref().map(|f| &f.scenario))?;
    Ok((table, missing))
}

/// Loads the records of an output directory that match its `meta.json`.
///
/// # Errors
/// As [`read_meta`] and [`load_runs`].
pub fn load_dir(dir: &Path) -> Result<(RunMeta, Vec<RunRecord>)> {
    let meta = read_meta(dir)?;
    let runs_path = dir.join(RUNS_FILE);
    let records = load_runs(&runs_path)?
        .records
        .into_iter()
        .filter(|r| {
            meta.configs.get(&r.method) == Some(&r.config)
                && meta.methods.contains(&r.method)
                && r.run < meta.runs
        })
        .collect::<Vec<_>>();
    let records = index_records(records, &runs_path)?.into_values().collect();
    Ok((meta, records))
}

/// One acceptance criterion of the comparison and whether the data meet it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// The criterion.
    pub criterion: String,
    /// What was measured.
    pub measured: String,
    /// Met or not; `None` when the data cannot decide (a method missing).
    pub pass: Option<bool>,
}

/// The acceptance criteria of the paper reproduction, evaluated on a table.
pub fn acceptance(table: &Table, meta: &RunMeta) -> Vec<Check> {
    let row = |m: Method| table.rows.iter().find(|r| r.method == m);
    let mut checks = Vec::new();
    let (pds, det, ekf, dm) = (row(Method::Pds), row(Method::Det), row(Method::Ekf), row(Method::Dm));
    let largest = pds.map(|p| {
        table.rows.iter().all(|r| r.method == Method::Pds || r.mean_distance_mm < p.mean_distance_mm)
    });
    checks.push(Check {
        criterion: "PDS has the largest mean distance of the methods".into(),
        measured: table
            .rows
            .iter()
            .map(|r| format!("{} {:.0} mm", r.method, r.mean_distance_mm))
            .collect::<Vec<_>>()
            .join(", "),
        pass: largest,
    });
    checks.push(Check {
        criterion: "PDS collisions <= 2".into(),
        measured: pds.map_or("-".into(), |p| format!("{} of {}", p.collisions, p.runs)),
        pass: pds.map(|p| p.collisions <= 2),
    });
    checks.push(Check {
        criterion: "det collisions >= 30".into(),
        measured: det.map_or("-".into(), |p| format!("{} of {}", p.collisions, p.runs)),
        pass: det.map(|p| p.collisions >= 30),
    });
    for (name, r) in [(Method::Ekf, ekf), (Method::Dm, dm)] {
        checks.push(Check {
            criterion: format!("{name} covers less distance than PDS"),
            measured: match (r, pds) {
                (Some(r), Some(p)) => format!("{:.0} mm vs {:.0} mm", r.mean_distance_mm, p.mean_distance_mm),
                _ => "-".into(),
            },
            pass: r.zip(pds).map(|(r, p)| r.mean_distance_mm < p.mean_distance_mm),
        });
    }
    checks.push(Check {
        criterion: "PDS median decision time < 20 ms (per-run figures)".into(),
        measured: pds.map_or("-".into(), |p| {
            let cpu = p
                .median_decision_cpu_ms
                .map_or(String::new(), |c| format!(" wall clock ({c:.2} ms CPU of the deciding thread)"));
            format!("{:.2} ms{cpu}", p.median_decision_ms)
        }),
        pass: pds.map(|p| p.median_decision_ms < 20.0),
    });
    let complete =
        meta.runs_simulated as u64 == meta.runs * meta.methods.len() as u64 && meta.shard.is_none();
    checks.push(Check {
        criterion: "whole comparison < 180 s wall clock (one uninterrupted invocation)".into(),
        measured: format!(
            "{:.1} s for {} runs on {} threads{}",
            meta.wall_seconds,
            meta.runs_simulated,
            meta.threads,
            if complete { "" } else { " (not a single complete invocation)" }
        ),
        pass: complete.then_some(meta.wall_seconds < 180.0),
    });
    checks
}

/// `report`: writes a Markdown results page for the output directory `dir` into `to`, with the
/// SVGs copied next to it into `figures` (linked relatively).
///
/// # Errors
/// I/O errors; errors of [`load_dir`].
pub fn run_report(dir: &Path, to: &Path, figures: &Path) -> Result<Vec<Check>> {
    if dir.is_dir() && !dir.join(META_FILE).exists() {
        let maps = suite_dirs(dir)?;
        if !maps.is_empty() {
            return run_suite_report(dir, &maps, to, figures);
        }
    }
    let (meta, records) = load_dir(dir)?;
    let table = summarise(&meta.scenario_name, meta.seed, &meta.methods, &records);
    let checks = acceptance(&table, &meta);
    std::fs::create_dir_all(figures).map_err(|e| HarnessError::io(figures, e))?;
    if let Some(parent) = to.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| HarnessError::io(parent, e))?;
    }
    let mut fig_links = Vec::new();
    for name in std::iter::once("all".to_string()).chain(meta.methods.iter().map(|m| m.name().to_string())) {
        let src = dir.join(format!("fig3-{name}.svg"));
        if src.exists() {
            let dst = figures.join(format!("fig3-{name}.svg"));
            std::fs::copy(&src, &dst).map_err(|e| HarnessError::io(&dst, e))?;
            fig_links.push((name, relative_link(to, &dst)));
        }
    }
    let mut s = String::new();
    let _ = writeln!(s, "# Results: Table I and Fig. 3 on `{}`\n", meta.scenario_name);
    let _ = writeln!(
        s,
        "*Generated by `pds-bench report` from `{}` — do not edit by hand; re-run the command below.*\n",
        dir.join(RUNS_FILE).display()
    );
    let _ = writeln!(s, "## Setup\n");
    let _ = writeln!(
        s,
        "- Command: `cargo run --release -p bench-harness -- compare --scenario {} --runs {} --seed {}{} --out {}` \
         then `pds-bench report --dir {}`",
        meta.scenario_path,
        meta.runs,
        meta.seed,
        if meta.collision == TruthCollision::Pose { " --collision pose" } else { "" },
        dir.display(),
        dir.display()
    );
    let c = &meta.controllers;
    let _ = writeln!(
        s,
        "- Methods: pds schedule {:?} (H = {}), det H = {}, ekf H = {} with {} Monte-Carlo samples, dm H = {} with {} \
         Diracs; noise DM L_w = {}; particle filter {} particles (SIR).",
        c.pds.schedule.counts(),
        c.pds.schedule.counts().len(),
        c.det.horizon,
        c.ekf.horizon,
        c.ekf.mc_samples,
        c.dm.horizon,
        c.dm.components,
        c.noise_components,
        meta.particles
    );
    let _ = writeln!(
        s,
        "- Truth collision rule: `{}` ({}).",
        match meta.collision {
            TruthCollision::Segment => "segment",
            TruthCollision::Pose => "pose",
        },
        match meta.collision {
            TruthCollision::Segment => "a run ends when the motion segment of a step meets an obstacle",
            TruthCollision::Pose => {
                "diagnostic: a run ends when a pose reached lies inside an obstacle, the rule of the paper's value \
                 function that the planners optimise; segments crossing a corner between two free poses do not count"
            }
        }
    );
    let _ = writeln!(
        s,
        "- Machine: {} worker threads; wall clock of the producing invocation {:.1} s for {} runs.\n",
        meta.threads, meta.wall_seconds, meta.runs_simulated
    );
    let _ = writeln!(s, "## Table I\n\n{}", table.to_markdown());
    let _ = writeln!(s, "## Decision times\n\n{}", table.decision_times_markdown());
    let _ = writeln!(s, "## Acceptance criteria\n\n| criterion | measured | met |\n|---|---|---|");
    for ch in &checks {
        let met = match ch.pass {
            Some(true) => "yes",
            Some(false) => "**no**",
            None => "n/a",
        };
        let _ = writeln!(s, "| {} | {} | {} |", ch.criterion, ch.measured, met);
    }
    let world =
        ScenarioFile::load(Path::new(&meta.scenario_path)).ok().filter(|f| f.text_hash == meta.scenario_hash);
    let _ = writeln!(
        s,
        "\n## How the runs ended\n\nA collision is counted \"between free poses\" when the colliding motion would have ended \
         outside every obstacle: the step crossed a wall or cut a corner, which a planner whose value function \
         checks only poses (the paper's g; robot-walker's `collision_check = \"pose\"`) cannot see.\n\n| method | budget reached | max steps | collisions | between free poses \
         | collisions by obstacle |\n|---|---:|---:|---:|---:|---|"
    );
    for m in &meta.methods {
        let rs: Vec<&RunRecord> = records.iter().filter(|r| r.method == *m).collect();
        let count = |s: crate::records::StopReason| rs.iter().filter(|r| r.stop == s).count();
        let mut by_obstacle: BTreeMap<usize, usize> = BTreeMap::new();
        for r in &rs {
            if let Some(o) = r.collision_obstacle {
                *by_obstacle.entry(o).or_default() += 1;
            }
        }
        let names = world.as_ref().map(|f| f.scenario.obstacle_names().to_vec()).unwrap_or_default();
        let obstacles = by_obstacle
            .iter()
            .map(|(o, n)| match names.get(*o).and_then(Option::as_ref) {
                Some(name) => format!("#{o} ({name}): {n}"),
                None => format!("#{o}: {n}"),
            })
            .collect::<Vec<_>>()
            .join("; ");
        let between_free = world.as_ref().map_or("-".to_string(), |f| {
            rs.iter()
                .filter(|r| {
                    r.collision_motion_end.is_some_and(|e| {
                        !f.scenario.world().is_in_obstacle(robot_walker::geometry::Point::new(e[0], e[1]))
                    })
                })
                .count()
                .to_string()
        });
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            m.name(),
            count(crate::records::StopReason::Budget),
            count(crate::records::StopReason::MaxSteps),
            count(crate::records::StopReason::Collision),
            between_free,
            if obstacles.is_empty() { "-".to_string() } else { obstacles }
        );
    }
    let replays = crate::replay::write_recorded_replays(dir, figures, "")?;
    if !replays.is_empty() {
        let _ = writeln!(
            s,
            "\n## Replays of the recorded runs\n\nInteractive, self-contained HTML (open in a browser): the particles, the \
             reduced mixtures, the plan and the value of every first input at each decision (`compare --record`, \
             `pds-bench replay`).\n"
        );
        for (run, methods, path) in &replays {
            let names: Vec<&str> = methods.iter().map(|m| m.name()).collect();
            let _ = writeln!(s, "- [run {run}: {}]({})", names.join(", "), relative_link(to, path));
        }
    }
    if !fig_links.is_empty() {
        let _ = writeln!(s, "\n## Fig. 3: trajectories (first 25 runs per method)\n");
        for (name, link) in &fig_links {
            let _ = writeln!(s, "![{name}]({link})\n");
        }
    }
    std::fs::write(to, s).map_err(|e| HarnessError::io(to, e))?;
    Ok(checks)
}

/// The output directories of a suite comparison: the subdirectories of `dir` holding a
/// `meta.json`, by name (`paper-fig2` first).
///
/// # Errors
/// [`HarnessError::Io`] if `dir` cannot be listed.
pub fn suite_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| HarnessError::io(dir, e))?;
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir() && p.join(META_FILE).exists())
        .collect();
    dirs.sort_by_key(|p| {
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        (name != "paper-fig2", name)
    });
    Ok(dirs)
}

/// `report` over a suite: one page with a Table I and the decision-time distribution per map
/// (the paper's acceptance criteria only for `paper-fig2`, the map they were written for).
fn run_suite_report(dir: &Path, maps: &[PathBuf], to: &Path, figures: &Path) -> Result<Vec<Check>> {
    std::fs::create_dir_all(figures).map_err(|e| HarnessError::io(figures, e))?;
    if let Some(parent) = to.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| HarnessError::io(parent, e))?;
    }
    let mut s = String::new();
    let _ = writeln!(s, "# Results: Table I on every map of the suite\n");
    let _ = writeln!(
        s,
        "*Generated by `pds-bench report` from the map directories of `{}` — do not edit by hand; re-run the \
         command below.*\n",
        dir.display()
    );
    let mut all_checks = Vec::new();
    let mut summary = String::from(
        "| map | PDS distance [mm] | PDS collisions | det | EKF | DM | PDS CPU median / p95 [ms] | DM CPU median / p95 [ms] |\n\
         |---|---:|---:|---|---|---|---:|---:|\n",
    );
    let mut sections = String::new();
    for map_dir in maps {
        let (meta, records) = load_dir(map_dir)?;
        let table = summarise(&meta.scenario_name, meta.seed, &meta.methods, &records);
        let row = |m: Method| table.rows.iter().find(|r| r.method == m);
        let brief = |m: Method| {
            row(m).map_or("-".to_string(), |r| format!("{:.0} mm / {}", r.mean_distance_mm, r.collisions))
        };
        let cpu = |m: Method| {
            row(m)
                .and_then(|r| r.median_decision_cpu_ms.zip(r.p95_decision_cpu_ms))
                .map_or("-".to_string(), |(a, b)| format!("{a:.2} / {b:.2}"))
        };
        let _ = writeln!(
            summary,
            "| `{}` | {} | {} | {} | {} | {} | {} | {} |",
            meta.scenario_name,
            row(Method::Pds).map_or("-".to_string(), |r| format!("{:.0}", r.mean_distance_mm)),
            row(Method::Pds).map_or("-".to_string(), |r| r.collisions.to_string()),
            brief(Method::Det),
            brief(Method::Ekf),
            brief(Method::Dm),
            cpu(Method::Pds),
            cpu(Method::Dm),
        );
        let _ = writeln!(sections, "## Map `{}`\n", meta.scenario_name);
        let _ = writeln!(
            sections,
            "- Command: `pds-bench compare --scenario {} --runs {} --seed {}{}{}` ({} worker threads, {:.1} s wall clock for {} runs).\n",
            meta.scenario_path,
            meta.runs,
            meta.seed,
            meta.max_expansions.map_or(String::new(), |n| format!(" --max-expansions {n}")),
            meta.deadline_ms.map_or(String::new(), |ms| format!(" --deadline-ms {ms}")),
            meta.threads,
            meta.wall_seconds,
            meta.runs_simulated
        );
        let _ = writeln!(sections, "### Table I\n\n{}", table.to_markdown());
        let _ = writeln!(sections, "### Decision times\n\n{}", table.decision_times_markdown());
        if meta.scenario_name == "paper-fig2" {
            let checks = acceptance(&table, &meta);
            let _ = writeln!(
                sections,
                "### Acceptance criteria (paper-fig2)\n\n| criterion | measured | met |\n|---|---|---|"
            );
            for ch in &checks {
                let met = match ch.pass {
                    Some(true) => "yes",
                    Some(false) => "**no**",
                    None => "n/a",
                };
                let _ = writeln!(sections, "| {} | {} | {} |", ch.criterion, ch.measured, met);
            }
            let _ = writeln!(sections);
            all_checks.extend(checks);
        }
        let replays =
            crate::replay::write_recorded_replays(map_dir, figures, &format!("{}-", meta.scenario_name))?;
        if !replays.is_empty() {
            let links: Vec<String> = replays
                .iter()
                .map(|(run, methods, path)| {
                    let names: Vec<&str> = methods.iter().map(|m| m.name()).collect();
                    format!("[run {run}: {}]({})", names.join(", "), relative_link(to, path))
                })
                .collect();
            let _ = writeln!(sections, "Replays of the recorded runs: {}.\n", links.join(", "));
        }
        let src = map_dir.join("fig3-all.svg");
        if src.exists() {
            let dst = figures.join(format!("{}-fig3-all.svg", meta.scenario_name));
            std::fs::copy(&src, &dst).map_err(|e| HarnessError::io(&dst, e))?;
            let _ = writeln!(sections, "![{}]({})\n", meta.scenario_name, relative_link(to, &dst));
        }
    }
    let _ = writeln!(s, "## Summary (mean distance / collisions per method)\n\n{summary}");
    s.push_str(&sections);
    std::fs::write(to, s).map_err(|e| HarnessError::io(to, e))?;
    Ok(all_checks)
}

/// A link from the Markdown file `from` to `target`, relative when both share a directory
/// prefix.
fn relative_link(from: &Path, target: &Path) -> String {
    let base = from.parent().unwrap_or(Path::new(""));
    match target.strip_prefix(base) {
        Ok(rel) => rel.display().to_string(),
        Err(_) => target.display().to_string(),
    }
}
