//! The one place that uses `bench-harness`'s comparison: a thin layer over
//! `bench_harness::compare::run_compare`, so an API change there is adapted here only.
//! The Python wrapper (`pds_nmpc.compare`) reads the outputs (`table.json`, `runs.jsonl`,
//! `meta.json`) that `run_compare` writes.

use std::path::PathBuf;

use bench_harness::compare::{CompareOptions, run_compare};
use bench_harness::config::Method;
use bench_harness::progress::ProgressMode;

/// The default scenario (`scenarios/paper-fig2.toml`), compiled in so that an installed package
/// needs no checkout.
pub const PAPER_FIG2: &str = include_str!("../../../scenarios/paper-fig2.toml");

/// File name the default scenario is written to inside the output directory.
pub const PAPER_FIG2_FILE: &str = "paper-fig2.toml";

/// Arguments of one comparison, as the Python function takes them.
#[derive(Debug, Clone)]
pub struct CompareArgs {
    /// Scenario file; `None`: [`PAPER_FIG2`], written into `out`.
    pub scenario: Option<PathBuf>,
    /// Runs per method (`None`: [`CompareOptions::default`]'s).
    pub runs: Option<u64>,
    /// Method names (`pds`, `det`, `ekf`, `dm`; `None`: all four).
    pub methods: Option<Vec<String>>,
    /// Base seed (`None`: the default's).
    pub seed: Option<u64>,
    /// Worker threads (0: all cores; `None`: the default's).
    pub threads: Option<usize>,
    /// Output directory.
    pub out: PathBuf,
    /// Draw the Fig. 3 SVGs.
    pub plots: bool,
    /// Keep the runs already in `out/runs.jsonl`.
    pub resume: bool,
    /// Progress lines on standard error.
    pub progress: bool,
    /// `KEY=VALUE` overrides of the scenario's settings (as `pds-bench compare --set`).
    pub overrides: Vec<String>,
}

/// Runs the comparison; returns the scenario path used.
///
/// # Errors
/// An unknown method name, failure to write the default scenario, and every error of
/// `run_compare`, as its text.
pub fn compare(args: &CompareArgs) -> Result<PathBuf, String> {
    let defaults = CompareOptions::default();
    let methods = match &args.methods {
        None => defaults.methods.clone(),
        Some(names) => names
            .iter()
            .map(|name| {
                name.parse::<Method>().map_err(|_| {
                    let known: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
                    format!("unknown method {name:?}; methods are {}", known.join(", "))
                })
            })
            .collect::<Result<Vec<_>, _>>()?,
    };
    let scenario = match &args.scenario {
        Some(path) => path.clone(),
        None => {
            std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
            let path = args.out.join(PAPER_FIG2_FILE);
            // Never overwrite a user's edited copy: only write where there is none (or the same).
            match std::fs::read_to_string(&path) {
                Ok(text) if text == PAPER_FIG2 => {}
                Ok(_) => {
                    return Err(format!(
                        "{} exists and is not the default scenario; pass it as scenario= or use another out",
                        path.display()
                    ));
                }
                Err(_) => {
                    std::fs::write(&path, PAPER_FIG2).map_err(|e| format!("{}: {e}", path.display()))?
                }
            }
            path
        }
    };
    let overrides = args
        .overrides
        .iter()
        .map(|o| o.parse().map_err(|e: String| format!("invalid setting: {e}")))
        .collect::<Result<Vec<_>, _>>()?;
    let opts = CompareOptions {
        scenario: scenario.clone(),
        runs: args.runs.unwrap_or(defaults.runs),
        methods,
        seed: args.seed.unwrap_or(defaults.seed),
        threads: args.threads.unwrap_or(defaults.threads),
        out: args.out.clone(),
        resume: args.resume,
        plots: args.plots,
        progress: if args.progress { ProgressMode::Lines } else { ProgressMode::Quiet },
        overrides,
        ..defaults
    };
    run_compare(&opts).map_err(|e| e.to_string())?;
    Ok(scenario)
}
