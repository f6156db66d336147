//! The POMCPOW baseline at the same CPU time per decision as another planner (or as a given
//! time): `compare` turns the CPU time into a fixed iteration budget, so that the runs
//! themselves are deterministic, resumable and independent of the thread count.
//!
//! ```text
//! 1. the other methods run first (cpu_budget = "pds": PDS's runs give the target, the
//!    median CPU time of its decisions; cpu_budget = 12.5: the target is 12.5 ms)
//! 2. calibration: CALIBRATION_RUNS closed-loop runs of pomcpow at a trial budget give the
//!    median CPU time of its decisions on this map; three passes, each at the budget the
//!    previous ones point to (the first scaled from the trial, then the secant through the
//!    last two), and the budget is where the secant through the last two meets the target
//! 3. pomcpow, pomcpow_2x, pomcpow_4x run with 1, 2, 4 times that budget, resumed into the
//!    same output directory, beside the first methods' runs
//! ```
//! The budget and its calibration go to `OUT/pomcpow-budget.json` (a resumed comparison reuses
//! it when its target is the same) and into the POMCPOW methods' fingerprints; the summary of
//! budgets and CPU times to `OUT/equal-cpu.md`. Set `controllers.pomcpow.iterations` to the
//! budget found to repeat the POMCPOW runs bit for bit on any machine.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{HarnessError, Result};
use crate::experiment::{ExperimentOptions, ExperimentOutcome};
use crate::planners::{CpuBudget, Method, MethodSettings};
use crate::progress::ProgressMode;
use crate::records::RunRecord;

/// Closed-loop runs per calibration pass.
pub const CALIBRATION_RUNS: u64 = 4;
/// The first calibration pass's iterations per decision.
pub const TRIAL_ITERATIONS: u64 = 200;
/// Where the budget is written in the output directory.
pub const BUDGET_FILE: &str = "pomcpow-budget.json";
/// Where the summary is written in the output directory.
pub const SUMMARY_FILE: &str = "equal-cpu.md";

/// One calibration pass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationPass {
    /// Iterations per decision of the pass.
    pub iterations: u64,
    /// Decisions timed.
    pub decisions: usize,
    /// CPU time per iteration, ms (all decisions' CPU time over all their iterations).
    pub cpu_ms_per_iteration: f64,
    /// Median CPU time of the decisions, ms.
    pub median_decision_cpu_ms: f64,
}

/// The POMCPOW budget of a comparison (`OUT/pomcpow-budget.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PomcpowBudget {
    /// What the target is: `median decision CPU of <planner>` or `given`.
    pub target: String,
    /// The CPU time per decision aimed at, ms.
    pub target_cpu_ms: f64,
    /// The calibration passes.
    pub calibration: Vec<CalibrationPass>,
    /// Iterations per decision of `pomcpow` (`pomcpow_2x`, `pomcpow_4x`: 2x, 4x).
    pub iterations: u64,
}

/// The median of every decision's CPU time in `records` of `method`, ms.
///
/// # Errors
/// [`HarnessError::Usage`] (`--methods`) when `method` has no timed decisions (it did not run,
/// or the platform has no thread CPU clock).
pub fn median_decision_cpu(records: &[RunRecord], method: Method) -> Result<f64> {
    let mut cpu: Vec<f64> = records
        .iter()
        .filter(|r| r.method == method.name())
        .flat_map(|r| r.decision_cpu_ms.iter().copied())
        .collect();
    if cpu.is_empty() {
        return Err(HarnessError::Usage {
            flag: "--methods",
            reason: format!(
                "controllers.pomcpow.cpu_budget = \"{method}\" needs {method} among the methods (with a thread CPU clock)"
            ),
        });
    }
    cpu.sort_by(f64::total_cmp);
    let mid = cpu.len() / 2;
    Ok(if cpu.len() % 2 == 1 { cpu[mid] } else { 0.5 * (cpu[mid - 1] + cpu[mid]) })
}

/// A calibration pass from the records of `pomcpow` runs at `iterations` per decision.
///
/// # Errors
/// [`HarnessError::RunFailed`] when no decision was timed.
pub fn calibration_pass(records: &[RunRecord], iterations: u64) -> Result<CalibrationPass> {
    let cpu: f64 = records.iter().flat_map(|r| r.decision_cpu_ms.iter()).sum();
    let done: u64 = records.iter().flat_map(|r| r.decision_expansions.iter()).sum();
    let decisions = records.iter().map(|r| r.decision_cpu_ms.len()).sum();
    if decisions == 0 || done == 0 || cpu.is_nan() || cpu <= 0.0 {
        return Err(HarnessError::RunFailed {
            method: Method::Pomcpow.name().into(),
            run: 0,
            reason: "calibration timed no decision (no thread CPU clock?)".into(),
        });
    }
    let median = median_decision_cpu(records, Method::Pomcpow)?;
    Ok(CalibrationPass {
        iterations,
        decisions,
        cpu_ms_per_iteration: cpu / done as f64,
        median_decision_cpu_ms: median,
    })
}

/// The iterations whose median decision takes `target_cpu_ms`: scaled from one pass, or on
/// the secant through the median decision CPU times of two passes (at least 1, at most the
/// settings' limit).
pub fn iterations_for(target_cpu_ms: f64, pass: &CalibrationPass, before: Option<&CalibrationPass>) -> u64 {
    let scaled = target_cpu_ms * pass.iterations as f64 / pass.median_decision_cpu_ms;
    let n = match before {
        Some(b) if b.iterations != pass.iterations => {
            let slope = (pass.median_decision_cpu_ms - b.median_decision_cpu_ms)
                / (pass.iterations as f64 - b.iterations as f64);
            let secant = pass.iterations as f64 + (target_cpu_ms - pass.median_decision_cpu_ms) / slope;
            // A noisy secant (a slope <= 0, or none) is no estimate: scale instead.
            if slope > 0.0 && secant.is_finite() { secant } else { scaled }
        }
        _ => scaled,
    };
    (n.round().max(1.0) as u64).min(crate::planners::MAX_POMCPOW_ITERATIONS / 4)
}

/// The options of a calibration pass: `CALIBRATION_RUNS` runs in memory, quietly.
pub fn calibration_options(run: &ExperimentOptions) -> ExperimentOptions {
    ExperimentOptions {
        runs: CALIBRATION_RUNS,
        shard: None,
        out: None,
        resume: false,
        record: None,
        plots: false,
        progress: ProgressMode::Quiet,
        ..run.clone()
    }
}

/// Finds the budget for `target_cpu_ms`: two calibration passes of `run_pass(iterations)` (the
/// records of `pomcpow` runs at that budget).
///
/// # Errors
/// The runs' errors; [`calibration_pass`]'s.
pub fn calibrate(
    target: String,
    target_cpu_ms: f64,
    mut run_pass: impl FnMut(u64) -> Result<Vec<RunRecord>>,
) -> Result<PomcpowBudget> {
    let first = calibration_pass(&run_pass(TRIAL_ITERATIONS)?, TRIAL_ITERATIONS)?;
    let n = iterations_for(target_cpu_ms, &first, None);
    let second = calibration_pass(&run_pass(n)?, n)?;
    let n = iterations_for(target_cpu_ms, &second, Some(&first));
    let third = calibration_pass(&run_pass(n)?, n)?;
    let iterations = iterations_for(target_cpu_ms, &third, Some(&second));
    Ok(PomcpowBudget { target, target_cpu_ms, calibration: vec![first, second, third], iterations })
}

/// The budget a resumed comparison in `dir` found before for the same target, if any.
pub fn previous_budget(dir: &Path, target_cpu_ms: f64) -> Option<PomcpowBudget> {
    let text = std::fs::read_to_string(dir.join(BUDGET_FILE)).ok()?;
    let budget: PomcpowBudget = serde_json::from_str(&text).ok()?;
    (budget.target_cpu_ms.to_bits() == target_cpu_ms.to_bits()).then_some(budget)
}

/// What the target of `budget` is called in the budget file.
pub fn target_name(budget: CpuBudget) -> String {
    match budget {
        CpuBudget::Planner(m) => format!("median decision CPU of {m}"),
        CpuBudget::Ms(_) => "given".into(),
    }
}

/// `settings` with the POMCPOW methods' budget set to `iterations` per decision (the cpu budget
/// resolved).
pub fn with_iterations(settings: &MethodSettings, iterations: u64) -> MethodSettings {
    let mut s = settings.clone();
    s.pomcpow.iterations = iterations;
    s
}

/// The summary page of a comparison with the POMCPOW baseline: per planner its iterations per
/// decision, decision CPU time (median, p95), progress and failures against the table's first.
pub fn summary_markdown(outcome: &ExperimentOutcome, budget: &PomcpowBudget) -> String {
    let t = &outcome.table;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Scenario `{}`, seed {}: POMCPOW at {} iterations per decision (target {:.2} ms CPU, {}; \
         calibrated at {:.4} ms per iteration).\n",
        t.scenario,
        t.seed,
        budget.iterations,
        budget.target_cpu_ms,
        budget.target,
        budget.calibration.last().map_or(f64::NAN, |p| p.cpu_ms_per_iteration)
    );
    let _ = writeln!(
        s,
        "| method | runs | iterations / decision | mean {} | {} | vs first: McNemar p | vs first: {} difference (95% CI) | decision CPU median [ms] | decision CPU p95 [ms] |",
        t.progress.heading(),
        t.failure.label,
        t.progress.label
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &t.rows {
        let iterations = r.method.parse::<Method>().ok().and_then(Method::budget_multiple);
        let iterations = iterations.map_or("-".into(), |k| (k * budget.iterations).to_string());
        let (p, ci) = match &r.vs_first {
            Some(d) => (
                format!("{:.3}", d.mcnemar_p),
                d.progress_difference_ci.map_or("-".into(), |[lo, hi]| format!("[{lo:.0}, {hi:.0}]")),
            ),
            None => ("-".into(), "-".into()),
        };
        let cpu = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2}"));
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.0} | {} | {} | {} | {} | {} |",
            r.method,
            r.runs,
            iterations,
            r.mean_progress,
            r.failures,
            p,
            ci,
            cpu(r.median_decision_cpu_ms),
            cpu(r.p95_decision_cpu_ms)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn record(method: &str, cpu: &[f64], expansions: &[u64]) -> RunRecord {
        RunRecord {
            method: method.into(),
            run: 0,
            seed: 1,
            truth_seed: 0,
            planner_seed: 0,
            config: String::new(),
            steps: cpu.len(),
            stop: "max_steps".into(),
            decision_ms: cpu.to_vec(),
            decision_cpu_ms: cpu.to_vec(),
            decision_expansions: expansions.to_vec(),
            incomplete_decisions: 0,
            truth: Vec::new(),
            estimate: Vec::new(),
            fields: serde_json::Map::new(),
        }
    }

    #[test]
    fn the_target_is_the_median_of_every_decision() {
        let rs = [record("pds", &[1.0, 9.0], &[]), record("pds", &[3.0], &[]), record("det", &[100.0], &[])];
        assert!((median_decision_cpu(&rs, Method::Pds).unwrap() - 3.0).abs() < 1e-12);
        assert!((median_decision_cpu(&rs[..1], Method::Pds).unwrap() - 5.0).abs() < 1e-12);
        let err = median_decision_cpu(&rs, Method::Ekf).unwrap_err().to_string();
        assert!(err.contains("ekf among the methods"), "{err}");
    }

    #[test]
    fn calibration_divides_cpu_by_iterations_and_refines_once() {
        // A cost of 0.01 ms per iteration plus 0.5 ms per decision.
        let run = |n: u64| Ok(vec![record("pomcpow", &[0.5 + 0.01 * n as f64; 10], &[n; 10])]);
        let b = calibrate("given".into(), 10.0, run).unwrap();
        assert_eq!(b.calibration[0].iterations, TRIAL_ITERATIONS);
        // First pass: 2.5 ms at 200 -> 800; then the secant of a line is exact: 950.
        assert_eq!(b.calibration[1].iterations, 800);
        assert_eq!((b.calibration[2].iterations, b.iterations), (950, 950));
        assert!((b.calibration[0].cpu_ms_per_iteration - 0.0125).abs() < 1e-12);
        assert!(calibration_pass(&[record("pomcpow", &[], &[])], 5).is_err());
        assert_eq!(iterations_for(1e-9, &b.calibration[0], None), 1);
    }
}
