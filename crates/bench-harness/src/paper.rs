//! The paper's experiment on top of the generic one: its planner menu as an experiment's
//! planners ([`PaperPlanners`]), their titles, its Table I figures beside the measured ones on
//! its own scenario, and its settings as `meta.json` records them.

use std::collections::BTreeMap;
use std::fmt;

use nmpc_experiment::experiment::{Estimation, Experiment};
use nmpc_experiment::system::System;
use nmpc_experiment::table::{Presentation, ReferenceColumns, ReferenceRow};
use serde::{Deserialize, Serialize};

use crate::error::{HarnessError, Result};
use crate::planners::{Method, MethodSettings};

/// The name of the paper's scenario (`scenarios/paper-fig2.toml`): its tables show the paper's
/// Table I figures beside the measured ones.
pub const PAPER_SCENARIO: &str = "paper-fig2";

/// Label of the paper's columns in tables.
pub const PAPER_LABEL: &str = "paper";

/// The paper's Table I figures for one method (100 Monte-Carlo runs each; distance in mm);
/// `None` for a method the paper did not run.
///
/// ```
/// use bench_harness::config::Method;
/// use bench_harness::paper::paper_row;
/// assert_eq!(paper_row(Method::Det).map(|r| r.failures), Some(85));
/// assert!(paper_row(Method::Pomcpow).is_none());
/// ```
pub fn paper_row(method: Method) -> Option<ReferenceRow> {
    let (progress, failures, relative_time) = match method {
        Method::Pds => (1345.0, 0, 1.00),
        Method::Det => (753.0, 85, 0.48),
        Method::Ekf => (1163.0, 9, 1.20),
        Method::ConstantDm => (1169.0, 10, 0.93),
        Method::Pomcpow | Method::Pomcpow2x | Method::Pomcpow4x => return None,
    };
    Some(ReferenceRow { progress, failures, relative_time })
}

/// The paper's Table I as reference columns.
pub fn paper_columns() -> ReferenceColumns {
    let rows: BTreeMap<String, ReferenceRow> = Method::ALL
        .into_iter()
        .chain(Method::POMCPOW)
        .filter_map(|m| paper_row(m).map(|r| (m.name().to_string(), r)))
        .collect();
    ReferenceColumns { label: PAPER_LABEL.to_string(), rows }
}

/// A planner's title: [`Method::title`] for the menu's methods, the name otherwise.
pub fn planner_title(name: &str) -> String {
    name.parse::<Method>().map_or_else(|_| name.to_string(), |m| m.title().to_string())
}

/// How tables present a run of the menu's `methods`: their titles, times relative to PDS, and
/// the paper's columns when `paper` (the paper's scenario).
pub fn presentation(methods: &[Method], paper: bool) -> Presentation {
    Presentation {
        titles: methods.iter().map(|m| (m.name().to_string(), m.title().to_string())).collect(),
        time_reference: Some(Method::Pds.name().to_string()),
        reference: paper.then(paper_columns),
    }
}

/// Settings of the walker's comparison recorded in `meta.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperSettings {
    /// Particle count.
    pub particles: usize,
    /// Controller settings used.
    pub controllers: MethodSettings,
}

/// The paper's planner menu on any [`Experiment`]: the experiment layer knows no menu, this
/// trait adds it (import it, then call the methods on an experiment).
pub trait PaperPlanners: Sized {
    /// The paper's planners `methods` with `settings` (names `pds`, `det`, `ekf`, `dm`, titled
    /// as in its Table I): the EKF planner on the EKF, the others on a particle filter of
    /// `particles` particles; `pds` and `dm` plan to look, branching on measurements of the
    /// system's sensor, where their settings have a `branching`
    /// ([`MethodSettings::branching_planner`]). The POMCPOW methods: [`planners_of`](Self::planners_of).
    ///
    /// # Errors
    /// Invalid settings for a method; a POMCPOW method.
    fn paper_planners(self, settings: &MethodSettings, methods: &[Method], particles: usize) -> Result<Self>;

    /// Every method of the menu among `methods`, in their order: the paper's four as
    /// [`paper_planners`](Self::paper_planners), and the POMCPOW methods (`pomcpow`,
    /// `pomcpow_2x`, `pomcpow_4x`) with `settings.pomcpow`, simulating the system's sensor, on a
    /// particle filter of `particles` particles, with 1, 2 and 4 times
    /// `settings.pomcpow.iterations` iterations per decision.
    ///
    /// # Errors
    /// Invalid settings for a method.
    fn planners_of(self, settings: &MethodSettings, methods: &[Method], particles: usize) -> Result<Self>;
}

/// `e` with the menu's method `m` under its name, fingerprint and title, times relative to PDS.
fn menu_planner<'s, S, P, const N: usize, const W: usize>(
    e: Experiment<'s, S, N, W>,
    settings: &MethodSettings,
    m: Method,
    planner: P,
    estimation: Estimation,
    particles: usize,
) -> Experiment<'s, S, N, W>
where
    S: System<N, W>,
    P: nmpc_tree::PlannerSettings<S::Model, S::Value<'s>, N, W> + Clone + Send + Sync + 's,
{
    let fingerprint = crate::config::method_json(settings, m, particles);
    let planner = nmpc_tree::WithLeaf { planner, leaf: settings.leaf(m) };
    e.planner_with_fingerprint(m.name(), planner, estimation, fingerprint)
        .title(m.name(), m.title())
        .time_reference(Method::Pds.name())
}

/// The menu's particle filter: `particles` particles with the settings' options.
fn particle_filter(settings: &MethodSettings, particles: usize) -> Estimation {
    Estimation::Particles { count: particles, options: settings.particle_filter }
}

/// A planner told to put the value-to-go estimate at its leaves needs a system that gives one
/// with its bound: refused before the first run, naming the key.
fn check_leaf<S: System<N, W>, const N: usize, const W: usize>(
    system: &S,
    settings: &MethodSettings,
    m: Method,
) -> Result<()> {
    let leaf = settings.leaf(m);
    if leaf == nmpc_tree::Leaf::Terminal {
        return Ok(());
    }
    let horizon = settings.horizon(m);
    let value = system.value();
    if nmpc_tree::ValueFunction::estimated_value_to_go_upper_bound(&value, horizon, horizon).is_none() {
        let key = m.name();
        return Err(HarnessError::Usage {
            flag: "controllers",
            reason: format!(
                "{key}.leaf = \"{}\": this system's value function gives no value-to-go estimate with a \
                 bound (ValueFunction::estimated_value_to_go_upper_bound); use the default \"terminal\"",
                leaf.name()
            ),
        });
    }
    Ok(())
}

fn invalid(m: Method, e: impl fmt::Display) -> HarnessError {
    HarnessError::Usage { flag: "controllers", reason: format!("{m}: {e}") }
}

impl<'s, S, const N: usize, const W: usize> PaperPlanners for Experiment<'s, S, N, W>
where
    S: System<N, W>,
    S::Sensor: Send + Sync,
{
    fn paper_planners(
        mut self,
        settings: &MethodSettings,
        methods: &[Method],
        particles: usize,
    ) -> Result<Self> {
        for &m in methods {
            check_leaf(self.system(), settings, m)?;
            let estimation =
                if m == Method::Ekf { Estimation::Ekf } else { particle_filter(settings, particles) };
            let sensor = self.system().sensor().clone();
            if let Some(looking) = settings.branching_planner(m, sensor).map_err(|e| invalid(m, e))? {
                self = menu_planner(self, settings, m, looking, estimation, particles);
                continue;
            }
            let planner = settings.planner(m).map_err(|e| invalid(m, e))?;
            self = menu_planner(self, settings, m, planner, estimation, particles);
        }
        Ok(self)
    }

    fn planners_of(
        mut self,
        settings: &MethodSettings,
        methods: &[Method],
        particles: usize,
    ) -> Result<Self> {
        for &m in methods {
            let Some(multiple) = m.budget_multiple() else {
                self = self.paper_planners(settings, &[m], particles)?;
                continue;
            };
            let planner = settings
                .pomcpow
                .planner(self.system().sensor().clone(), multiple)
                .map_err(|e| invalid(m, e))?;
            self = menu_planner(self, settings, m, planner, particle_filter(settings, particles), particles);
        }
        Ok(self)
    }
}
