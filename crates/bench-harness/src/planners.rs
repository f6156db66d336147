//! The planner menu, as an experiment configures it: the paper's four methods by name
//! ([`Method`]: `pds`, `det`, `ekf`, `dm`, with their Table I titles) and the particle-belief
//! Monte-Carlo tree search baseline at one, two and four times its budget (`pomcpow`,
//! `pomcpow_2x`, `pomcpow_4x`), their settings table ([`MethodSettings`], what a scenario
//! file's `[controllers]` table reads into) and its limits, built on `nmpc_tree`'s planner
//! types.

use std::fmt;
use std::str::FromStr;

use dm_reduce::ReducerSettings;
use estimators::{ParticleFilterOptions, TransitionModel};
use nmpc_tree::Leaf;
use nmpc_tree::branching::MeasurementBranching;
use nmpc_tree::pomcpow::{PomcpowOptions, PomcpowPlanner, Rollout};
use nmpc_tree::{
    BranchingPlanner, ComponentSchedule, ConstantDmPlanner, DEFAULT_NOISE_COMPONENTS, DeterministicPlanner,
    EkfPlanner, PdsPlanner, Planner, PlannerSettings, SearchOptions, ValueFunction,
};
use robot_walker::InvalidValue;
use serde::{Deserialize, Serialize};

/// The controllers an experiment can compare, by name: the paper's four (`pds`, `det`, `ekf`,
/// `dm`) and the POMCPOW baseline at one, two and four times its per-decision budget
/// (`pomcpow`, `pomcpow_2x`, `pomcpow_4x`, see [`PomcpowSettings`]): what a configuration
/// file, a command line or a results table calls them.
///
/// ```
/// use bench_harness::planners::Method;
/// let m: Method = "ekf".parse()?;
/// assert_eq!((m, m.to_string(), m.title()), (Method::Ekf, "ekf".to_string(), "EKF based NMPC"));
/// assert_eq!("pomcpow_2x".parse::<Method>()?.budget_multiple(), Some(2));
/// assert!("mpc".parse::<Method>().is_err());
/// # Ok::<(), nmpc_tree::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// PDS-SNMPC: Dirac-mixture prediction with a shrinking component schedule.
    Pds,
    /// Deterministic NMPC on the estimate's mean.
    Det,
    /// EKF-style prediction with Monte-Carlo expected values (on the EKF's estimate).
    Ekf,
    /// Dirac-mixture NMPC with a constant number of components (`dm`).
    #[serde(rename = "dm")]
    ConstantDm,
    /// The particle-belief Monte-Carlo tree search (POMCPOW) at its budget.
    Pomcpow,
    /// POMCPOW at twice its budget.
    #[serde(rename = "pomcpow_2x")]
    Pomcpow2x,
    /// POMCPOW at four times its budget.
    #[serde(rename = "pomcpow_4x")]
    Pomcpow4x,
}

impl Method {
    /// The paper's four, in its table order (what `compare` runs by default).
    pub const ALL: [Method; 4] = [Method::Pds, Method::Det, Method::Ekf, Method::ConstantDm];

    /// The POMCPOW baseline at its three budgets.
    pub const POMCPOW: [Method; 3] = [Method::Pomcpow, Method::Pomcpow2x, Method::Pomcpow4x];

    /// The short name (`pds`, `det`, `ekf`, `dm`, `pomcpow`, `pomcpow_2x`, `pomcpow_4x`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Pds => "pds",
            Method::Det => "det",
            Method::Ekf => "ekf",
            Method::ConstantDm => "dm",
            Method::Pomcpow => "pomcpow",
            Method::Pomcpow2x => "pomcpow_2x",
            Method::Pomcpow4x => "pomcpow_4x",
        }
    }

    /// The controller's name in tables (the paper's Table I for its four).
    pub fn title(self) -> &'static str {
        match self {
            Method::Pds => "PDS-SNMPC (prop.)",
            Method::Det => "det. NMPC",
            Method::Ekf => "EKF based NMPC",
            Method::ConstantDm => "DM based NMPC",
            Method::Pomcpow => "POMCPOW",
            Method::Pomcpow2x => "POMCPOW (2x budget)",
            Method::Pomcpow4x => "POMCPOW (4x budget)",
        }
    }

    /// How many times the POMCPOW budget a POMCPOW method gets per decision; `None` for the
    /// paper's four.
    pub fn budget_multiple(self) -> Option<u64> {
        match self {
            Method::Pomcpow => Some(1),
            Method::Pomcpow2x => Some(2),
            Method::Pomcpow4x => Some(4),
            Method::Pds | Method::Det | Method::Ekf | Method::ConstantDm => None,
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = nmpc_tree::Error;

    fn from_str(s: &str) -> nmpc_tree::Result<Method> {
        Method::ALL.into_iter().chain(Method::POMCPOW).find(|m| m.name() == s).ok_or_else(|| {
            nmpc_tree::Error::InvalidParameter {
                name: "method",
                reason: format!("'{s}' is none of pds, det, ekf, dm, pomcpow, pomcpow_2x, pomcpow_4x"),
            }
        })
    }
}

/// PDS-SNMPC settings of [`MethodSettings`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PdsSettings {
    /// Diracs at each prediction depth; the horizon is its length.
    pub schedule: ComponentSchedule,
    /// Plan to look: branch on `measurements` predicted measurements of the system's sensor at
    /// depths `1 ..= depths` (`branching = { depths = 1, measurements = 15 }`; `depths` below the
    /// horizon). Absent (the default): the open-loop search of the paper.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub branching: Option<MeasurementBranching>,
    /// What the search's leaves are worth: `"terminal"` (the default: the paper's objective)
    /// or `"estimate"`, the system's value-to-go estimate at the horizon (nmpc_tree::leaf).
    #[serde(skip_serializing_if = "is_default")]
    pub leaf: Leaf,
    /// Diracs of the tail after the schedule reaches 1: 1 (the default) is the paper's point
    /// tail; more keep the prediction's spread as that many Diracs of its moment-matched
    /// Gaussian (`PdsPlanner::with_gaussian_tail`).
    #[serde(skip_serializing_if = "is_one_point")]
    pub tail_points: usize,
}

fn is_one_point(points: &usize) -> bool {
    *points == 1
}

impl Default for PdsSettings {
    fn default() -> Self {
        Self { schedule: ComponentSchedule::pds(), branching: None, leaf: Leaf::Terminal, tail_points: 1 }
    }
}

/// Deterministic NMPC settings of [`MethodSettings`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetSettings {
    /// Horizon.
    pub horizon: usize,
    /// What the search's leaves are worth: `"terminal"` (the default: the paper's objective)
    /// or `"estimate"`, the system's value-to-go estimate at the horizon (nmpc_tree::leaf).
    #[serde(skip_serializing_if = "is_default")]
    pub leaf: Leaf,
}

impl Default for DetSettings {
    fn default() -> Self {
        Self { horizon: DeterministicPlanner::paper().horizon(), leaf: Leaf::Terminal }
    }
}

/// EKF-NMPC settings of [`MethodSettings`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EkfSettings {
    /// Horizon.
    pub horizon: usize,
    /// Monte-Carlo samples per expected value.
    pub mc_samples: usize,
    /// What the search's leaves are worth: `"terminal"` (the default: the paper's objective)
    /// or `"estimate"`, the system's value-to-go estimate at the horizon (nmpc_tree::leaf).
    #[serde(skip_serializing_if = "is_default")]
    pub leaf: Leaf,
}

impl Default for EkfSettings {
    fn default() -> Self {
        let paper = EkfPlanner::paper();
        Self { horizon: paper.horizon(), mc_samples: paper.mc_samples(), leaf: Leaf::Terminal }
    }
}

/// Constant-DM NMPC settings of [`MethodSettings`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DmSettings {
    /// Horizon.
    pub horizon: usize,
    /// Diracs at every depth.
    pub components: usize,
    /// Plan to look, as [`PdsSettings::branching`]; absent (the default): open loop.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub branching: Option<MeasurementBranching>,
    /// What the search's leaves are worth: `"terminal"` (the default: the paper's objective)
    /// or `"estimate"`, the system's value-to-go estimate at the horizon (nmpc_tree::leaf).
    #[serde(skip_serializing_if = "is_default")]
    pub leaf: Leaf,
}

impl Default for DmSettings {
    fn default() -> Self {
        let paper = ConstantDmPlanner::paper();
        Self {
            horizon: paper.horizon(),
            components: paper.components(),
            branching: None,
            leaf: Leaf::Terminal,
        }
    }
}

/// What sets the POMCPOW budget of a decision when it is not the fixed
/// [`iterations`](PomcpowSettings::iterations): a CPU time, which `compare` turns into a fixed
/// iteration budget by calibration ([`crate::equal_cpu`]). In a file: a planner's name
/// (`cpu_budget = "pds"`) or milliseconds (`cpu_budget = 12.5`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum CpuBudget {
    /// The median CPU time per decision of this planner's runs in the same comparison (which
    /// then runs first).
    Planner(Method),
    /// This many milliseconds of CPU time per decision.
    Ms(f64),
}

impl<'de> Deserialize<'de> for CpuBudget {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Name(String),
            Ms(f64),
        }
        let expected = "a planner's name (\"pds\") or a CPU time in ms (e.g. 12.5)";
        match Raw::deserialize(d).map_err(|_| serde::de::Error::custom(format!("expected {expected}")))? {
            Raw::Name(name) => name.parse().map(CpuBudget::Planner).map_err(serde::de::Error::custom),
            Raw::Ms(ms) => Ok(CpuBudget::Ms(ms)),
        }
    }
}

/// POMCPOW settings of [`MethodSettings`] ([`nmpc_tree::pomcpow::PomcpowOptions`]'s defaults):
/// the maximum depth, the UCB and widening constants, and the budget of `pomcpow` per decision
/// (`pomcpow_2x` and `pomcpow_4x` get twice and four times as many iterations).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PomcpowSettings {
    /// Maximum depth of a simulation (the plan's length).
    pub horizon: usize,
    /// UCB exploration constant, in the value function's units.
    pub exploration: f64,
    /// Observation widening factor `k`.
    pub k_observation: f64,
    /// Observation widening exponent `alpha` in `[0, 1]`.
    pub alpha_observation: f64,
    /// Iterations (simulations from the root) per decision of `pomcpow`, when `cpu_budget` is
    /// not set.
    pub iterations: u64,
    /// A CPU time per decision instead of `iterations` (calibrated into iterations by `compare`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_budget: Option<CpuBudget>,
    /// The leaf estimate below a new node: `"random"` (uniformly random rollouts, the default),
    /// `"terminal"` (the reached state's terminal value for each remaining step), `"value"` (the
    /// value function's value-to-go estimate, e.g. the fully observed problem's value) or an
    /// input's index (rollouts applying that input).
    pub rollout: RolloutSetting,
    /// The value function's discount per step, which scales the exploration bonus at depth `d`
    /// by `discount^d` ([`PomcpowOptions::discount`]); 1 (the default) for an undiscounted value.
    #[serde(skip_serializing_if = "is_one")]
    pub discount: f64,
}

/// Whether a setting is exactly 1 (its default: any other value is in the fingerprint).
#[allow(clippy::float_cmp, clippy::trivially_copy_pass_by_ref)] // exact by design; serde passes `&T`
pub(crate) fn is_one(x: &f64) -> bool {
    *x == 1.0
}

/// [`PomcpowSettings::rollout`]: [`Rollout`] as a file writes it (`"random"`, `"terminal"`,
/// `"value"` or an input index).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RolloutSetting(pub Rollout);

impl Serialize for RolloutSetting {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            Rollout::Random => s.serialize_str("random"),
            Rollout::Terminal => s.serialize_str("terminal"),
            Rollout::Value => s.serialize_str("value"),
            Rollout::Input(i) => s.serialize_u64(i as u64),
        }
    }
}

impl<'de> Deserialize<'de> for RolloutSetting {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Name(String),
            Input(u64),
        }
        let expected = "expected \"random\", \"terminal\", \"value\" or an input's index (e.g. 0)";
        match Raw::deserialize(d).map_err(|_| serde::de::Error::custom(expected))? {
            Raw::Name(name) if name == "random" => Ok(RolloutSetting(Rollout::Random)),
            Raw::Name(name) if name == "terminal" => Ok(RolloutSetting(Rollout::Terminal)),
            Raw::Name(name) if name == "value" => Ok(RolloutSetting(Rollout::Value)),
            Raw::Name(name) => Err(serde::de::Error::custom(format!("'{name}': {expected}"))),
            Raw::Input(i) => usize::try_from(i)
                .map(|i| RolloutSetting(Rollout::Input(i)))
                .map_err(|_| serde::de::Error::custom(expected)),
        }
    }
}

impl Default for PomcpowSettings {
    fn default() -> Self {
        let o = PomcpowOptions::default();
        Self {
            horizon: o.horizon(),
            exploration: o.exploration(),
            k_observation: o.k_observation(),
            alpha_observation: o.alpha_observation(),
            iterations: o.iterations().unwrap_or(1000),
            cpu_budget: None,
            rollout: RolloutSetting(o.rollout()),
            discount: o.discount(),
        }
    }
}

impl PomcpowSettings {
    /// The planner's options with `iterations` iterations per decision.
    ///
    /// # Errors
    /// [`nmpc_tree::Error::InvalidParameter`] naming the field (`pomcpow.horizon`, ...).
    pub fn options(&self, iterations: u64) -> nmpc_tree::Result<PomcpowOptions> {
        let field = |name: &'static str| {
            move |e: nmpc_tree::Error| match e {
                nmpc_tree::Error::InvalidParameter { reason, .. } => {
                    nmpc_tree::Error::InvalidParameter { name, reason }
                }
                nmpc_tree::Error::ZeroHorizon => {
                    nmpc_tree::Error::InvalidParameter { name, reason: "must be at least 1".into() }
                }
                other => other,
            }
        };
        PomcpowOptions::new(self.horizon)
            .map_err(field("pomcpow.horizon"))?
            .with_exploration(self.exploration)
            .map_err(field("pomcpow.exploration"))?
            .with_k_observation(self.k_observation)
            .map_err(field("pomcpow.k_observation"))?
            .with_alpha_observation(self.alpha_observation)
            .map_err(field("pomcpow.alpha_observation"))?
            .with_iterations(Some(iterations))
            .map_err(field("pomcpow.iterations"))?
            .with_discount(self.discount)
            .map_err(field("pomcpow.discount"))
            .map(|o| o.with_rollout(self.rollout.0))
    }

    /// The planner of a POMCPOW method with `multiple` times `iterations` per decision,
    /// simulating observations with `sensor`.
    ///
    /// # Errors
    /// As [`options`](Self::options).
    pub fn planner<S>(&self, sensor: S, multiple: u64) -> nmpc_tree::Result<PomcpowPlanner<S>> {
        Ok(PomcpowPlanner::new(sensor, self.options(self.iterations.saturating_mul(multiple))?))
    }

    /// Checks every setting.
    ///
    /// # Errors
    /// [`nmpc_tree::Error::InvalidParameter`] naming the field.
    pub fn validate(&self) -> nmpc_tree::Result<()> {
        self.options(self.iterations)?;
        let invalid =
            |reason: String| nmpc_tree::Error::InvalidParameter { name: "pomcpow.cpu_budget", reason };
        match self.cpu_budget {
            Some(CpuBudget::Ms(ms)) if !(ms.is_finite() && ms > 0.0 && ms < 1e6) => {
                Err(invalid(format!("{ms} is not a CPU time in ms (> 0)")))
            }
            Some(CpuBudget::Planner(m)) if m.budget_multiple().is_some() => {
                Err(invalid(format!("{m} cannot set its own budget; name one of pds, det, ekf, dm")))
            }
            _ => Ok(()),
        }
    }
}

/// The settings of all four paper controllers, with the paper's values as defaults: what a
/// scenario file's `[controllers]` table reads into (every key optional).
///
/// ```toml
/// noise_components = 5                  # L_w of the pds/dm predictions
/// [pds]
/// schedule = [25, 20, 14, 8, 1, 1, 1]   # horizon = schedule length
/// # branching = { depths = 1, measurements = 15 }   # plan to look (default: open loop)
/// [det]
/// horizon = 8
/// [ekf]
/// horizon = 4
/// mc_samples = 100
/// [dm]
/// horizon = 4
/// components = 20
/// [reducer]                             # dm_reduce::ReducerSettings
/// thorough = false
/// iterations = 6                        # per reduction (dm_reduce::PLANNING_ITERATIONS)
/// ```
///
/// ```
/// use bench_harness::planners::{Method, MethodSettings, PaperPlanner};
/// let settings = MethodSettings::default();
/// assert_eq!(settings.horizon(Method::Pds), 7);
/// assert_eq!(settings.planner(Method::Ekf)?, PaperPlanner::Ekf(nmpc_tree::EkfPlanner::new(4, 100)?));
/// let mut bad = MethodSettings::default();
/// bad.dm.components = 0;
/// assert!(bad.validate().unwrap_err().to_string().contains("dm.components"));
/// # Ok::<(), nmpc_tree::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MethodSettings {
    /// `L_w`, the size of the process-noise Dirac mixture in the pds/dm predictions.
    pub noise_components: usize,
    /// PDS-SNMPC.
    pub pds: PdsSettings,
    /// Deterministic NMPC.
    pub det: DetSettings,
    /// EKF-NMPC.
    pub ekf: EkfSettings,
    /// Constant-DM NMPC.
    pub dm: DmSettings,
    /// The POMCPOW baseline.
    pub pomcpow: PomcpowSettings,
    /// The reducer of the pds and dm predictions.
    pub reducer: ReducerSettings,
    /// The particle filter of every planner but `ekf` (`[controllers.particle_filter]`:
    /// `resampling`, `policy`, `regularisation`, as [`ParticleFilterOptions`]); default the
    /// paper's SIR (systematic resampling after every update). A system without process noise
    /// keeps every hypothesis with `policy = "never"` (the weights are then the exact
    /// posterior of the particles drawn from the initial belief).
    #[serde(skip_serializing_if = "is_default")]
    pub particle_filter: ParticleFilterOptions,
}

fn is_default<T: Default + PartialEq>(value: &T) -> bool {
    *value == T::default()
}

impl Default for MethodSettings {
    fn default() -> Self {
        Self {
            noise_components: DEFAULT_NOISE_COMPONENTS,
            pds: PdsSettings::default(),
            det: DetSettings::default(),
            ekf: EkfSettings::default(),
            dm: DmSettings::default(),
            pomcpow: PomcpowSettings::default(),
            reducer: ReducerSettings::default(),
            particle_filter: ParticleFilterOptions::default(),
        }
    }
}

impl MethodSettings {
    /// Checks every setting by building the four paper planners from them, and the POMCPOW
    /// settings.
    ///
    /// # Errors
    /// [`nmpc_tree::Error::InvalidParameter`] whose name is the field's path
    /// (`pds.schedule`, `ekf.mc_samples`, `reducer.max_step`, `pomcpow.exploration`, ...).
    pub fn validate(&self) -> nmpc_tree::Result<()> {
        for method in Method::ALL {
            self.planner(method)?;
            // Any sensor shows whether the branching fits the horizon.
            self.branching_planner(method, ())?;
        }
        self.particle_filter.validate().map_err(|e| nmpc_tree::Error::InvalidParameter {
            name: "particle_filter",
            reason: match e {
                estimators::Error::InvalidParameter { name, reason } => format!("{name}: {reason}"),
                other => other.to_string(),
            },
        })?;
        self.pomcpow.validate()
    }

    /// What the leaves of `method`'s search are worth ([`PdsSettings::leaf`], ...); the
    /// terminal value for the POMCPOW baselines (their leaf is their rollout).
    pub fn leaf(&self, method: Method) -> Leaf {
        match method {
            Method::Pds => self.pds.leaf,
            Method::Det => self.det.leaf,
            Method::Ekf => self.ekf.leaf,
            Method::ConstantDm => self.dm.leaf,
            Method::Pomcpow | Method::Pomcpow2x | Method::Pomcpow4x => Leaf::Terminal,
        }
    }

    /// The measurement branching of `method`'s search ([`PdsSettings::branching`],
    /// [`DmSettings::branching`]); `None` for an open-loop search and the other methods.
    pub fn branching(&self, method: Method) -> Option<MeasurementBranching> {
        match method {
            Method::Pds => self.pds.branching,
            Method::ConstantDm => self.dm.branching,
            Method::Det | Method::Ekf | Method::Pomcpow | Method::Pomcpow2x | Method::Pomcpow4x => None,
        }
    }

    /// The planner of `method` that plans to look, branching on measurements of `sensor` (the
    /// system's), when its settings have a [`branching`](Self::branching); `None` otherwise
    /// (then [`planner`](Self::planner) is the method's planner).
    ///
    /// # Errors
    /// As [`planner`](Self::planner); [`nmpc_tree::Error::InvalidParameter`] named
    /// `pds.branching` / `dm.branching` when the branching depths reach the horizon.
    ///
    /// ```
    /// use bench_harness::planners::{Method, MethodSettings};
    /// use nmpc_tree::branching::MeasurementBranching;
    /// let mut settings = MethodSettings::default();
    /// assert!(settings.branching_planner(Method::Pds, ())?.is_none());
    /// settings.pds.branching = Some(MeasurementBranching::new(2, 3)?);
    /// let looking = settings.branching_planner(Method::Pds, ())?.unwrap();
    /// assert_eq!((looking.horizon(), looking.branching().measurements()), (7, 3));
    /// settings.pds.branching = Some(MeasurementBranching::new(7, 3)?); // K = H
    /// assert!(settings.validate().unwrap_err().to_string().contains("pds.branching"));
    /// # Ok::<(), nmpc_tree::Error>(())
    /// ```
    pub fn branching_planner<S>(
        &self,
        method: Method,
        sensor: S,
    ) -> nmpc_tree::Result<Option<BranchingPlanner<S>>> {
        let Some(branching) = self.branching(method) else { return Ok(None) };
        let name = if method == Method::Pds { "pds.branching" } else { "dm.branching" };
        let field = move |e: nmpc_tree::Error| match e {
            nmpc_tree::Error::InvalidParameter { reason, .. } => {
                nmpc_tree::Error::InvalidParameter { name, reason }
            }
            other => other,
        };
        let planner = match self.planner(method)? {
            PaperPlanner::Pds(p) => p.with_measurement_branching(sensor, branching),
            PaperPlanner::ConstantDm(p) => p.with_measurement_branching(sensor, branching),
            PaperPlanner::Det(_) | PaperPlanner::Ekf(_) => return Ok(None),
        };
        planner.map(Some).map_err(field)
    }

    /// The horizon of `method`.
    pub fn horizon(&self, method: Method) -> usize {
        match method {
            Method::Pds => self.pds.schedule.counts().len(),
            Method::Det => self.det.horizon,
            Method::Ekf => self.ekf.horizon,
            Method::ConstantDm => self.dm.horizon,
            Method::Pomcpow | Method::Pomcpow2x | Method::Pomcpow4x => self.pomcpow.horizon,
        }
    }

    /// The planner of one of the paper's four methods with these settings (the POMCPOW
    /// methods simulate the system's sensor: [`PomcpowSettings::planner`]).
    ///
    /// # Errors
    /// [`nmpc_tree::Error::InvalidParameter`] naming the field's path; `method` for a POMCPOW
    /// method.
    pub fn planner(&self, method: Method) -> nmpc_tree::Result<PaperPlanner> {
        let reducer = || {
            self.reducer.options().map_err(|e| {
                let (name, reason) = match e {
                    dm_reduce::Error::InvalidOption { name: "iterations", reason } => {
                        ("reducer.iterations", reason)
                    }
                    dm_reduce::Error::InvalidOption { reason, .. } => ("reducer.max_step", reason),
                    other => ("reducer", other.to_string()),
                };
                nmpc_tree::Error::InvalidParameter { name, reason }
            })
        };
        let field = |prefix: &'static str| {
            move |e: nmpc_tree::Error| match e {
                nmpc_tree::Error::InvalidParameter { name, reason } => {
                    nmpc_tree::Error::InvalidParameter { name: qualified(prefix, name), reason }
                }
                other => other,
            }
        };
        Ok(match method {
            Method::Pds => PaperPlanner::Pds(
                PdsPlanner::new(self.pds.schedule.clone())
                    .map_err(field("pds"))?
                    .with_noise_components(self.noise_components)
                    .map_err(field(""))?
                    .with_reducer(reducer()?)?
                    .with_gaussian_tail(self.pds.tail_points)
                    .map_err(field("pds"))?,
            ),
            Method::Det => {
                PaperPlanner::Det(DeterministicPlanner::new(self.det.horizon).map_err(field("det"))?)
            }
            Method::Ekf => PaperPlanner::Ekf(
                EkfPlanner::new(self.ekf.horizon, self.ekf.mc_samples).map_err(field("ekf"))?,
            ),
            Method::ConstantDm => PaperPlanner::ConstantDm(
                ConstantDmPlanner::new(self.dm.components, self.dm.horizon)
                    .map_err(field("dm"))?
                    .with_noise_components(self.noise_components)
                    .map_err(field(""))?
                    .with_reducer(reducer()?)?,
            ),
            Method::Pomcpow | Method::Pomcpow2x | Method::Pomcpow4x => {
                return Err(nmpc_tree::Error::InvalidParameter {
                    name: "method",
                    reason: format!("{method} plans with the system's sensor: use PomcpowSettings::planner"),
                });
            }
        })
    }
}

/// `prefix.name` for the planner fields the settings table nests (`pds.schedule`, ...).
fn qualified(prefix: &'static str, name: &'static str) -> &'static str {
    match (prefix, name) {
        ("pds", "schedule") => "pds.schedule",
        ("pds", "tail_points") => "pds.tail_points",
        ("det", "horizon") => "det.horizon",
        ("ekf", "horizon") => "ekf.horizon",
        ("ekf", "mc_samples") => "ekf.mc_samples",
        ("dm", "horizon") => "dm.horizon",
        ("dm", "components") => "dm.components",
        _ => name,
    }
}

/// One of the paper's four planners, chosen by [`Method`]: a [`PlannerSettings`] like the types it
/// wraps.
#[derive(Debug, Clone, PartialEq)]
pub enum PaperPlanner {
    /// PDS-SNMPC.
    Pds(PdsPlanner),
    /// Deterministic NMPC.
    Det(DeterministicPlanner),
    /// EKF-NMPC.
    Ekf(EkfPlanner),
    /// Constant-DM NMPC.
    ConstantDm(ConstantDmPlanner),
}

impl<M, V, const N: usize, const W: usize> PlannerSettings<M, V, N, W> for PaperPlanner
where
    M: TransitionModel<N, W> + Clone + Send + 'static,
    V: ValueFunction<N, Input = M::Input>,
{
    fn horizon(&self) -> usize {
        match self {
            PaperPlanner::Pds(p) => p.horizon(),
            PaperPlanner::Det(p) => p.horizon(),
            PaperPlanner::Ekf(p) => p.horizon(),
            PaperPlanner::ConstantDm(p) => p.horizon(),
        }
    }

    fn build(self, model: &M, search: SearchOptions) -> nmpc_tree::Result<Box<dyn Planner<V, N>>> {
        match self {
            PaperPlanner::Pds(p) => PlannerSettings::<M, V, N, W>::build(p, model, search),
            PaperPlanner::Det(p) => PlannerSettings::<M, V, N, W>::build(p, model, search),
            PaperPlanner::Ekf(p) => PlannerSettings::<M, V, N, W>::build(p, model, search),
            PaperPlanner::ConstantDm(p) => PlannerSettings::<M, V, N, W>::build(p, model, search),
        }
    }
}

impl<M, V, const N: usize, const W: usize> nmpc_tree::ParallelPlannerSettings<M, V, N, W> for PaperPlanner
where
    M: TransitionModel<N, W> + Clone + Send + 'static,
    M::Input: Sync,
    V: ValueFunction<N, Input = M::Input> + Sync,
{
    fn build_parallel(self, model: &M, search: SearchOptions) -> nmpc_tree::Result<Box<dyn Planner<V, N>>> {
        use nmpc_tree::ParallelPlannerSettings as P;
        match self {
            PaperPlanner::Pds(p) => P::<M, V, N, W>::build_parallel(p, model, search),
            PaperPlanner::Det(p) => P::<M, V, N, W>::build_parallel(p, model, search),
            PaperPlanner::Ekf(p) => P::<M, V, N, W>::build_parallel(p, model, search),
            PaperPlanner::ConstantDm(p) => P::<M, V, N, W>::build_parallel(p, model, search),
        }
    }
}

/// Largest horizon of any controller (paper: at most 8).
pub const MAX_HORIZON: usize = 64;
/// Largest number of leaves of a search tree, `|U|^H` (paper: 3^8 = 6561).
pub const MAX_TREE_LEAVES: u128 = 100_000_000;
/// Largest Dirac count of a schedule entry or of `dm.components` (paper: 25).
pub const MAX_COMPONENTS: usize = 10_000;
/// Largest `noise_components` (paper: 5).
pub const MAX_NOISE_COMPONENTS: usize = 1_000;
/// Largest `ekf.mc_samples` (paper: 100).
pub const MAX_MC_SAMPLES: usize = 100_000;
/// Largest `pomcpow.iterations` (the tree of a decision holds up to `horizon` particles per
/// iteration).
pub const MAX_POMCPOW_ITERATIONS: u64 = 10_000_000;

/// `base^exp`, saturating at `u128::MAX`.
fn saturating_pow(base: usize, exp: usize) -> u128 {
    let mut acc: u128 = 1;
    for _ in 0..exp {
        acc = acc.saturating_mul(base as u128);
    }
    acc
}

fn count(value: usize, max: usize, what: &'static str) -> Result<(), InvalidValue> {
    if value > max {
        Err(InvalidValue::TooLarge { value: value as u128, max: max as u128, what })
    } else {
        Ok(())
    }
}

/// The size limits of controller settings for an input set of `inputs` inputs: horizons, the
/// tree size `inputs^H`, component counts, Monte-Carlo samples, checked before anything of
/// that size is allocated. Returns the field (relative to `controllers.`) and the problem.
///
/// # Errors
/// The first setting over its limit.
///
/// ```
/// use bench_harness::planners::{MethodSettings, check_limits};
/// let mut s = MethodSettings::default();
/// assert!(check_limits(&s, 3).is_ok());
/// s.det.horizon = 40; // 3^40 leaves
/// let (field, problem) = check_limits(&s, 3).unwrap_err();
/// assert_eq!(field, "det.horizon");
/// assert!(problem.to_string().contains("leaves"), "{problem}");
/// ```
pub fn check_limits(settings: &MethodSettings, inputs: usize) -> Result<(), (&'static str, InvalidValue)> {
    let horizons = [
        ("pds.schedule", settings.pds.schedule.counts().len()),
        ("det.horizon", settings.det.horizon),
        ("ekf.horizon", settings.ekf.horizon),
        ("dm.horizon", settings.dm.horizon),
    ];
    for (name, h) in horizons {
        count(h, MAX_HORIZON, "horizon").map_err(|p| (name, p))?;
        let leaves = saturating_pow(inputs, h);
        if leaves > MAX_TREE_LEAVES {
            return Err((
                name,
                InvalidValue::TooLarge {
                    value: leaves,
                    max: MAX_TREE_LEAVES,
                    what: "leaves of the search tree, |U|^H with |U| the number of inputs",
                },
            ));
        }
    }
    for (name, method) in [("pds.branching", Method::Pds), ("dm.branching", Method::ConstantDm)] {
        let Some(b) = settings.branching(method) else { continue };
        count(b.measurements(), MAX_COMPONENTS, "measurements per branching node").map_err(|p| (name, p))?;
        // (|U| M)^K open-loop subtrees of |U|^(H - K) leaves each.
        let open_loop = saturating_pow(inputs, settings.horizon(method).saturating_sub(b.depths()));
        let leaves = u128::from(b.max_subtrees(inputs)).saturating_mul(open_loop);
        if leaves > MAX_TREE_LEAVES {
            return Err((
                name,
                InvalidValue::TooLarge {
                    value: leaves,
                    max: MAX_TREE_LEAVES,
                    what: "leaves of the search tree, (|U| M)^K |U|^(H - K) with |U| the number of inputs",
                },
            ));
        }
    }
    for &c in settings.pds.schedule.counts() {
        count(c, MAX_COMPONENTS, "Diracs per stage").map_err(|p| ("pds.schedule", p))?;
    }
    count(settings.dm.components, MAX_COMPONENTS, "Diracs").map_err(|p| ("dm.components", p))?;
    count(settings.noise_components, MAX_NOISE_COMPONENTS, "Diracs of the noise mixture")
        .map_err(|p| ("noise_components", p))?;
    count(settings.ekf.mc_samples, MAX_MC_SAMPLES, "samples per expected value")
        .map_err(|p| ("ekf.mc_samples", p))?;
    // A sampled tree's size is its iterations, not |U|^H.
    count(settings.pomcpow.horizon, MAX_HORIZON, "horizon").map_err(|p| ("pomcpow.horizon", p))?;
    let iterations = settings.pomcpow.iterations;
    if iterations > MAX_POMCPOW_ITERATIONS {
        return Err((
            "pomcpow.iterations",
            InvalidValue::TooLarge {
                value: u128::from(iterations),
                max: u128::from(MAX_POMCPOW_ITERATIONS),
                what: "iterations per decision",
            },
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn limits_name_the_field() {
        let mut s = MethodSettings::default();
        check_limits(&s, 3).unwrap();
        // The paper's settings with 64 inputs exceed the tree limit (64^8 leaves).
        assert_eq!(check_limits(&s, 64).unwrap_err().0, "pds.schedule");
        s.ekf.mc_samples = MAX_MC_SAMPLES + 1;
        assert_eq!(check_limits(&s, 3).unwrap_err().0, "ekf.mc_samples");
        let s = MethodSettings { noise_components: 5000, ..MethodSettings::default() };
        assert_eq!(check_limits(&s, 3).unwrap_err().0, "noise_components");
        let mut s = MethodSettings::default();
        s.dm.horizon = 100;
        let (field, p) = check_limits(&s, 1).unwrap_err();
        assert_eq!(field, "dm.horizon");
        assert!(p.to_string().contains("at most 64"), "{p}");
        assert_eq!(saturating_pow(3, 8), 6561);
        assert_eq!(saturating_pow(64, 64), u128::MAX);
        assert_eq!(saturating_pow(0, 0), 1);
    }

    #[test]
    fn validation_names_the_nested_field() {
        let mut s = MethodSettings::default();
        s.pds.schedule = ComponentSchedule::new(vec![5, 8]).unwrap();
        assert!(s.validate().unwrap_err().to_string().contains("pds.schedule"));
        let mut s = MethodSettings::default();
        s.det.horizon = 0;
        assert!(s.validate().unwrap_err().to_string().contains("det.horizon"));
        let s = MethodSettings { noise_components: 0, ..MethodSettings::default() };
        assert!(s.validate().unwrap_err().to_string().contains("noise_components"));
    }

    #[test]
    fn the_paper_planners_are_the_library_types_paper_settings() {
        let s = MethodSettings::default();
        assert_eq!(s.planner(Method::Pds).unwrap(), PaperPlanner::Pds(PdsPlanner::paper()));
        assert_eq!(s.planner(Method::Det).unwrap(), PaperPlanner::Det(DeterministicPlanner::paper()));
        assert_eq!(s.planner(Method::Ekf).unwrap(), PaperPlanner::Ekf(EkfPlanner::paper()));
        assert_eq!(
            s.planner(Method::ConstantDm).unwrap(),
            PaperPlanner::ConstantDm(ConstantDmPlanner::paper())
        );
    }

    #[test]
    fn the_pomcpow_methods_parse_and_their_settings_name_their_fields() {
        for m in Method::POMCPOW {
            assert_eq!(m.name().parse::<Method>().unwrap(), m);
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{}\"", m.name()));
            let err = MethodSettings::default().planner(m).unwrap_err().to_string();
            assert!(err.contains("PomcpowSettings::planner"), "{err}");
        }
        assert_eq!(Method::ALL.iter().filter_map(|m| m.budget_multiple()).count(), 0);
        let err = "pomcpow_3x".parse::<Method>().unwrap_err().to_string();
        assert!(err.contains("pomcpow_4x"), "{err}");
        let s = MethodSettings::default();
        assert_eq!(s.horizon(Method::Pomcpow4x), 7);
        let options = s.pomcpow.planner((), 4).unwrap();
        assert_eq!(options.options().iterations(), Some(4000));
        type Change = fn(&mut PomcpowSettings);
        let cases: [(Change, &str); 5] = [
            (|p| p.horizon = 0, "pomcpow.horizon"),
            (|p| p.exploration = -1.0, "pomcpow.exploration"),
            (|p| p.k_observation = 0.0, "pomcpow.k_observation"),
            (|p| p.iterations = 0, "pomcpow.iterations"),
            (|p| p.cpu_budget = Some(CpuBudget::Ms(0.0)), "pomcpow.cpu_budget"),
        ];
        for (change, field) in cases {
            let mut s = MethodSettings::default();
            change(&mut s.pomcpow);
            let err = s.validate().unwrap_err().to_string();
            assert!(err.contains(field), "{field}: {err}");
        }
        let mut s = MethodSettings::default();
        s.pomcpow.iterations = MAX_POMCPOW_ITERATIONS + 1;
        assert_eq!(check_limits(&s, 3).unwrap_err().0, "pomcpow.iterations");
    }

    #[test]
    fn a_cpu_budget_reads_as_a_planner_or_milliseconds() {
        let read = |v: &str| toml::from_str::<PomcpowSettings>(&format!("cpu_budget = {v}"));
        assert_eq!(read("\"pds\"").unwrap().cpu_budget, Some(CpuBudget::Planner(Method::Pds)));
        assert_eq!(read("12.5").unwrap().cpu_budget, Some(CpuBudget::Ms(12.5)));
        let err = read("true").unwrap_err().to_string();
        assert!(err.contains("a planner's name"), "{err}");
        let err = read("\"mpc\"").unwrap_err().to_string();
        assert!(err.contains("none of pds"), "{err}");
        // Defaults are left out when written back, so a settings table round-trips.
        let text = toml::to_string(&PomcpowSettings::default()).unwrap();
        assert!(!text.contains("cpu_budget") && text.contains("rollout = \"terminal\""), "{text}");
        let read_rollout =
            |v: &str| toml::from_str::<PomcpowSettings>(&format!("rollout = {v}")).map(|p| p.rollout.0);
        assert_eq!(read_rollout("\"terminal\"").unwrap(), Rollout::Terminal);
        assert_eq!(read_rollout("\"value\"").unwrap(), Rollout::Value);
        assert_eq!(read_rollout("2").unwrap(), Rollout::Input(2));
        assert!(read_rollout("\"greedy\"").unwrap_err().to_string().contains("'greedy'"));
        assert_eq!(toml::from_str::<PomcpowSettings>(&text).unwrap(), PomcpowSettings::default());
    }
}
