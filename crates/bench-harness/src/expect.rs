//! Expectations of a comparison as data: the optional `[expect]` table of a scenario file,
//! checked by `pds-bench report` (and `compare --report`) against the measured table.
//!
//! ```toml
//! [expect]
//! max_wall_seconds = 180.0          # one uninterrupted invocation of the whole comparison
//! [expect.pds]                      # per planner, every key optional
//! max_failures = 2                  # at most this many failed runs
//! max_median_decision_ms = 20.0     # median wall-clock decision time
//! more_progress_than = ["ekf", "dm"] # a larger mean progress than each of these planners
//! fewer_failures_than = ["det"]     # fewer failures than each, on the paired runs...
//! max_p = 0.05                      # ...with McNemar's exact p below this (if given)
//! [expect.det]
//! min_failures = 30
//! ```
//! The table is not part of the runs' fingerprints: changing an expectation re-checks the same
//! runs.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::meta::RunMeta;
use crate::records::RunRecord;
use crate::table::{MethodSummary, Table, paired};

/// What one planner is expected to achieve.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerExpectation {
    /// At most this many failed runs.
    pub max_failures: Option<usize>,
    /// At least this many failed runs (a baseline that is expected to fail).
    pub min_failures: Option<usize>,
    /// Median wall-clock decision time below this (ms).
    pub max_median_decision_ms: Option<f64>,
    /// A mean progress of at least this.
    pub min_mean_progress: Option<f64>,
    /// A larger mean progress than each of these planners.
    #[serde(default)]
    pub more_progress_than: Vec<String>,
    /// Fewer failures than each of these planners on their paired runs.
    #[serde(default)]
    pub fewer_failures_than: Vec<String>,
    /// With `fewer_failures_than`: McNemar's exact two-sided p-value below this.
    pub max_p: Option<f64>,
}

/// The `[expect]` table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Expectations {
    /// The whole comparison in one uninterrupted invocation within this many seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_wall_seconds: Option<f64>,
    /// Per planner, by name.
    #[serde(flatten)]
    pub planners: BTreeMap<String, PlannerExpectation>,
}

/// One checked expectation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// The criterion.
    pub criterion: String,
    /// What was measured.
    pub measured: String,
    /// Met or not; `None` when the data cannot decide (a planner missing).
    pub pass: Option<bool>,
}

impl Expectations {
    /// Checks every expectation against `table` (and the paired `records`, for the tests
    /// between two planners), by planner name, then the whole comparison's time.
    pub fn check(&self, table: &Table, records: &[RunRecord], meta: &RunMeta) -> Vec<Check> {
        let mut checks = Vec::new();
        for (name, e) in &self.planners {
            checks.extend(e.check_counts(name, table));
            checks.extend(e.check_comparisons(name, table, records, meta));
        }
        if let Some(max) = self.max_wall_seconds {
            let complete =
                meta.runs_simulated as u64 == meta.runs * meta.methods.len() as u64 && meta.shard.is_none();
            checks.push(Check {
                criterion: format!("whole comparison < {max} s wall clock (one uninterrupted invocation)"),
                measured: format!(
                    "{:.1} s for {} runs on {} threads{}",
                    meta.wall_seconds,
                    meta.runs_simulated,
                    meta.threads,
                    if complete { "" } else { " (not a single complete invocation)" }
                ),
                pass: complete.then_some(meta.wall_seconds < max),
            });
        }
        checks
    }
}

fn row<'t>(table: &'t Table, name: &str) -> Option<&'t MethodSummary> {
    table.rows.iter().find(|r| r.method == name)
}

fn show(r: Option<&MethodSummary>, f: &dyn Fn(&MethodSummary) -> String) -> String {
    r.map_or("-".to_string(), f)
}

impl PlannerExpectation {
    /// The planner's own figures: failure counts, decision time, progress.
    fn check_counts(&self, name: &str, table: &Table) -> Vec<Check> {
        let r = row(table, name);
        let (progress, failure) = (&table.progress, &table.failure);
        let prec = if progress.unit == "mm" { 0 } else { 2 };
        let mut checks = Vec::new();
        if let Some(max) = self.max_failures {
            checks.push(Check {
                criterion: format!("{name} {} <= {max}", failure.label),
                measured: show(r, &|r| format!("{} of {}", r.failures, r.runs)),
                pass: r.map(|r| r.failures <= max),
            });
        }
        if let Some(min) = self.min_failures {
            checks.push(Check {
                criterion: format!("{name} {} >= {min}", failure.label),
                measured: show(r, &|r| format!("{} of {}", r.failures, r.runs)),
                pass: r.map(|r| r.failures >= min),
            });
        }
        if let Some(ms) = self.max_median_decision_ms {
            checks.push(Check {
                criterion: format!("{name} median decision time < {ms} ms (per-run figures)"),
                measured: show(r, &|r| {
                    let cpu = r.median_decision_cpu_ms.map_or(String::new(), |c| {
                        format!(" wall clock ({c:.2} ms CPU of the deciding thread)")
                    });
                    format!("{:.2} ms{cpu}", r.median_decision_ms)
                }),
                pass: r.map(|r| r.median_decision_ms < ms),
            });
        }
        if let Some(min) = self.min_mean_progress {
            checks.push(Check {
                criterion: format!("{name} mean {} >= {min} {}", progress.label, progress.unit),
                measured: show(r, &|r| format!("{:.prec$} {}", r.mean_progress, progress.unit)),
                pass: r.map(|r| r.mean_progress >= min),
            });
        }
        checks
    }

    /// The planner against others: more progress, fewer failures on the paired runs.
    fn check_comparisons(
        &self,
        name: &str,
        table: &Table,
        records: &[RunRecord],
        meta: &RunMeta,
    ) -> Vec<Check> {
        let r = row(table, name);
        let (progress, failure) = (&table.progress, &table.failure);
        let prec = if progress.unit == "mm" { 0 } else { 2 };
        let mut checks = Vec::new();
        for other in &self.more_progress_than {
            let o = row(table, other);
            checks.push(Check {
                criterion: format!("{other} covers less {} than {name}", progress.label),
                measured: match (o, r) {
                    (Some(o), Some(r)) => format!(
                        "{:.prec$} {u} vs {:.prec$} {u}",
                        o.mean_progress,
                        r.mean_progress,
                        u = progress.unit
                    ),
                    _ => "-".into(),
                },
                pass: o.zip(r).map(|(o, r)| o.mean_progress < r.mean_progress),
            });
        }
        for other in &self.fewer_failures_than {
            let o = row(table, other);
            let d = (r.is_some() && o.is_some()).then(|| paired(other, name, records, &meta.schema));
            let p_text = self.max_p.map_or(String::new(), |p| format!(", McNemar p < {p}"));
            checks.push(Check {
                criterion: format!("{name} fewer {} than {other} on paired runs{p_text}", failure.label),
                measured: d.as_ref().map_or("-".into(), |d| {
                    format!(
                        "{} vs {} {} over {} pairs (only {name}: {}, only {other}: {}; p = {:.2e})",
                        r.map_or(0, |r| r.failures),
                        o.map_or(0, |o| o.failures),
                        failure.label,
                        d.pairs,
                        d.only_this_failed,
                        d.only_reference_failed,
                        d.mcnemar_p
                    )
                }),
                pass: d.map(|d| d.failure_difference < 0 && self.max_p.is_none_or(|p| d.mcnemar_p < p)),
            });
        }
        checks
    }
}

/// The checks as a Markdown table.
pub fn checks_markdown(checks: &[Check]) -> String {
    let mut s = String::from("| criterion | measured | met |\n|---|---|---|\n");
    for ch in checks {
        let met = match ch.pass {
            Some(true) => "yes",
            Some(false) => "**no**",
            None => "n/a",
        };
        s.push_str(&format!("| {} | {} | {} |\n", ch.criterion, ch.measured, met));
    }
    s
}
