//! The closed loop as a library type: [`Controller`] owns an estimator, a planner with its
//! tree search and its own planner random stream, and turns measurements into inputs.
//!
//! One step of the loop (the project's `docs/architecture.md` draws it with the truth
//! simulation around it):
//!
//! ```text
//! z_k --observe--> estimator.update            (planner stream: PF resampling)
//! belief (borrowed) --> planner's prior        (PF -> DM reduced at the root | mean | Gaussian)
//! prior --> tree search over U^H --decide--> Decision { input u*_k, plan, value, stats, time }
//! u*_k --apply--> estimator.predict            (planner stream: PF prediction noise)
//! ```
//!
//! The planner stream is seeded once ([`ControllerBuilder::seed`] or
//! [`ControllerBuilder::rng`]) and never shared with the caller, so a simulation's truth noise
//! never reaches the planner and the same seed gives the same decisions.

use std::borrow::Cow;
use std::convert::Infallible;
use std::fmt;
use std::marker::PhantomData;
use std::str::FromStr;
use std::time::{Duration, Instant};

use dirac_mixture::{DiracMixture, Vector};
use dm_reduce::{Reducer, ReducerOptions, ReducerSettings};
use estimators::nalgebra::DVector;
use estimators::{BeliefRef, Estimator, MeasurementModel, TransitionModel, Xoshiro256PlusPlus};
use rand::{Rng, SeedableRng};

use crate::{
    ComponentSchedule, DEFAULT_NOISE_COMPONENTS, DiracMixturePropagator, Error, Gaussian, GaussianBelief,
    GaussianPropagator, MixtureBelief, PointPropagator, Propagator, Result, SearchOptions, SearchStats,
    TreeSearch, ValueFunction,
};

/// The four controllers of the paper, by name (`pds`, `det`, `ekf`, `dm`): what a
/// configuration file, a command line or a results table calls them.
///
/// ```
/// use nmpc_tree::Method;
/// let m: Method = "ekf".parse()?;
/// assert_eq!((m, m.to_string(), m.title()), (Method::Ekf, "ekf".to_string(), "EKF based NMPC"));
/// assert!("mpc".parse::<Method>().is_err());
/// # Ok::<(), nmpc_tree::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Method {
    /// PDS-SNMPC: Dirac-mixture prediction with a shrinking component schedule.
    Pds,
    /// Deterministic NMPC on the estimate's mean.
    Det,
    /// EKF-style prediction with Monte-Carlo expected values (on the EKF's estimate).
    Ekf,
    /// Dirac-mixture NMPC with a constant number of components.
    Dm,
}

impl Method {
    /// All four, in the paper's table order.
    pub const ALL: [Method; 4] = [Method::Pds, Method::Det, Method::Ekf, Method::Dm];

    /// The short name (`pds`, `det`, `ekf`, `dm`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Pds => "pds",
            Method::Det => "det",
            Method::Ekf => "ekf",
            Method::Dm => "dm",
        }
    }

    /// The controller's name in the paper's Table I.
    pub fn title(self) -> &'static str {
        match self {
            Method::Pds => "PDS-SNMPC (prop.)",
            Method::Det => "det. NMPC",
            Method::Ekf => "EKF based NMPC",
            Method::Dm => "DM based NMPC",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = Error;

    fn from_str(s: &str) -> Result<Method> {
        Method::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| Error::InvalidParameter {
            name: "method",
            reason: format!("'{s}' is none of pds, det, ekf, dm"),
        })
    }
}

/// PDS-SNMPC settings of [`MethodSettings`].
#[derive(Debug, Clone, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct PdsSettings {
    /// Diracs at each prediction depth; the horizon is its length.
    pub schedule: ComponentSchedule,
}

impl Default for PdsSettings {
    fn default() -> Self {
        Self { schedule: ComponentSchedule::pds() }
    }
}

/// Deterministic NMPC settings of [`MethodSettings`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct DetSettings {
    /// Horizon.
    pub horizon: usize,
}

impl Default for DetSettings {
    fn default() -> Self {
        Self { horizon: 8 }
    }
}

/// EKF-NMPC settings of [`MethodSettings`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct EkfSettings {
    /// Horizon.
    pub horizon: usize,
    /// Monte-Carlo samples per expected value.
    pub mc_samples: usize,
}

impl Default for EkfSettings {
    fn default() -> Self {
        Self { horizon: 4, mc_samples: 100 }
    }
}

/// Constant-DM NMPC settings of [`MethodSettings`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct DmSettings {
    /// Horizon.
    pub horizon: usize,
    /// Diracs at every depth.
    pub components: usize,
}

impl Default for DmSettings {
    fn default() -> Self {
        Self { horizon: 4, components: 20 }
    }
}

/// The settings of all four paper controllers, with the paper's values as defaults: what a
/// scenario file's `[controllers]` table reads into (feature `serde`; every key optional).
///
/// ```toml
/// noise_components = 5                  # L_w of the pds/dm predictions
/// [pds]
/// schedule = [25, 20, 14, 8, 1, 1, 1]   # horizon = schedule length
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
/// use nmpc_tree::{Method, MethodSettings, Planner};
/// let settings = MethodSettings::default();
/// assert_eq!(settings.horizon(Method::Pds), 7);
/// let planner: Planner<nmpc_tree::NoCustom<f64>> = settings.planner(Method::Ekf)?;
/// assert_eq!(planner, Planner::ekf(4, 100));
/// let mut bad = MethodSettings::default();
/// bad.dm.components = 0;
/// assert!(bad.validate().unwrap_err().to_string().contains("dm.components"));
/// # Ok::<(), nmpc_tree::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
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
    /// The reducer of the pds and dm predictions.
    pub reducer: ReducerSettings,
}

impl Default for MethodSettings {
    fn default() -> Self {
        Self {
            noise_components: DEFAULT_NOISE_COMPONENTS,
            pds: PdsSettings::default(),
            det: DetSettings::default(),
            ekf: EkfSettings::default(),
            dm: DmSettings::default(),
            reducer: ReducerSettings::default(),
        }
    }
}

impl MethodSettings {
    /// Checks every setting.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] whose name is the field's path (`pds.schedule`,
    /// `ekf.mc_samples`, `reducer.max_step`, ...).
    pub fn validate(&self) -> Result<()> {
        let bad =
            |name: &'static str, reason: &str| Err(Error::InvalidParameter { name, reason: reason.into() });
        if self.noise_components == 0 {
            return bad("noise_components", "must be at least 1");
        }
        if self.pds.schedule.counts().windows(2).any(|w| w[1] > w[0]) {
            return bad("pds.schedule", "must not increase (a reduction cannot add components)");
        }
        for (name, value) in [
            ("det.horizon", self.det.horizon),
            ("ekf.horizon", self.ekf.horizon),
            ("ekf.mc_samples", self.ekf.mc_samples),
            ("dm.horizon", self.dm.horizon),
            ("dm.components", self.dm.components),
        ] {
            if value == 0 {
                return bad(name, "must be at least 1");
            }
        }
        if let Err(e) = self.reducer.options() {
            let (name, reason) = match e {
                dm_reduce::Error::InvalidOption { name: "iterations", reason } => {
                    ("reducer.iterations", reason)
                }
                dm_reduce::Error::InvalidOption { reason, .. } => ("reducer.max_step", reason),
                other => ("reducer", other.to_string()),
            };
            return Err(Error::InvalidParameter { name, reason });
        }
        Ok(())
    }

    /// The horizon of `method`.
    pub fn horizon(&self, method: Method) -> usize {
        match method {
            Method::Pds => self.pds.schedule.counts().len(),
            Method::Det => self.det.horizon,
            Method::Ekf => self.ekf.horizon,
            Method::Dm => self.dm.horizon,
        }
    }

    /// The planner of `method` with these settings.
    ///
    /// # Errors
    /// As [`validate`](Self::validate).
    pub fn planner<I>(&self, method: Method) -> Result<Planner<NoCustom<I>>> {
        self.validate()?;
        let reducer = self.reducer.options()?;
        Ok(match method {
            Method::Pds => Planner::Pds {
                schedule: self.pds.schedule.clone(),
                noise_components: self.noise_components,
                reducer,
            },
            Method::Det => Planner::Deterministic { horizon: self.det.horizon },
            Method::Ekf => Planner::Ekf { horizon: self.ekf.horizon, mc_samples: self.ekf.mc_samples },
            Method::Dm => Planner::ConstantDm {
                components: self.dm.components,
                horizon: self.dm.horizon,
                noise_components: self.noise_components,
                reducer,
            },
        })
    }
}

/// The planner of a [`Controller`], selected by value: one of the paper's four controllers, or
/// a [`Propagator`] of the user's own (`C`; [`NoCustom`] when there is none).
///
/// Each converts the estimator's borrowed belief ([`BeliefRef`]) into its own prior at every
/// decision, copying a particle set at most once:
///
/// | planner | from particles | from a Gaussian |
/// |---|---|---|
/// | [`Pds`](Self::Pds), [`ConstantDm`](Self::ConstantDm) | the particle set (reduced to `schedule[0]` when the root is expanded) | `schedule[0]` LCD-optimal samples |
/// | [`Ekf`](Self::Ekf) | their mean and covariance | the Gaussian |
/// | [`Deterministic`](Self::Deterministic) | their mean | the mean |
/// | [`Custom`](Self::Custom) | [`FromBelief`] of its prior type | [`FromBelief`] |
///
/// ```
/// use nmpc_tree::{ComponentSchedule, Method, NoCustom, Planner};
/// let pds: Planner<NoCustom<f64>> = Planner::pds();
/// assert_eq!((pds.method(), pds.horizon()), (Some(Method::Pds), 7));
/// let small = Planner::<NoCustom<f64>>::pds_with(ComponentSchedule::new(vec![10, 5, 1])?).with_noise_components(3)?;
/// assert_eq!(small.horizon(), 3);
/// assert!(Planner::<NoCustom<f64>>::deterministic(8).with_noise_components(3).is_err());
/// # Ok::<(), nmpc_tree::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub enum Planner<C> {
    /// PDS-SNMPC: Dirac mixtures along a shrinking schedule ([`DiracMixturePropagator`]).
    Pds {
        /// Diracs per depth; the horizon is its length.
        schedule: ComponentSchedule,
        /// `L_w`: Diracs of the process-noise mixture.
        noise_components: usize,
        /// Options of the reducer ([`dm_reduce::Reducer`]).
        reducer: ReducerOptions,
    },
    /// Constant-DM NMPC: `components` Diracs at every depth.
    ConstantDm {
        /// Diracs at every depth.
        components: usize,
        /// Horizon.
        horizon: usize,
        /// `L_w`: Diracs of the process-noise mixture.
        noise_components: usize,
        /// Options of the reducer.
        reducer: ReducerOptions,
    },
    /// EKF-style prediction with Monte-Carlo expected values ([`GaussianPropagator`]), the
    /// samples drawn from the planner stream at every decision.
    Ekf {
        /// Horizon.
        horizon: usize,
        /// Monte-Carlo samples per expected value.
        mc_samples: usize,
    },
    /// Deterministic NMPC on the estimate's mean ([`PointPropagator`]).
    Deterministic {
        /// Horizon.
        horizon: usize,
    },
    /// The user's own propagator.
    Custom {
        /// The propagator.
        propagator: C,
        /// Horizon.
        horizon: usize,
    },
}

impl<I> Planner<NoCustom<I>> {
    /// The paper's PDS-SNMPC: schedule `[25, 20, 14, 8, 1, 1, 1]`, `L_w = 5`, the planners'
    /// reducer ([`ReducerOptions::planning`]).
    pub fn pds() -> Self {
        Self::pds_with(ComponentSchedule::pds())
    }

    /// PDS-SNMPC with the given schedule, `L_w = 5`, [`ReducerOptions::planning`].
    pub fn pds_with(schedule: ComponentSchedule) -> Self {
        Planner::Pds {
            schedule,
            noise_components: DEFAULT_NOISE_COMPONENTS,
            reducer: ReducerOptions::planning(),
        }
    }

    /// Constant-DM NMPC (the paper's: `constant_dm(20, 4)`), `L_w = 5`,
    /// [`ReducerOptions::planning`].
    pub fn constant_dm(components: usize, horizon: usize) -> Self {
        Planner::ConstantDm {
            components,
            horizon,
            noise_components: DEFAULT_NOISE_COMPONENTS,
            reducer: ReducerOptions::planning(),
        }
    }

    /// EKF-NMPC (the paper's: `ekf(4, 100)`).
    pub fn ekf(horizon: usize, mc_samples: usize) -> Self {
        Planner::Ekf { horizon, mc_samples }
    }

    /// Deterministic NMPC (the paper's: `deterministic(8)`).
    pub fn deterministic(horizon: usize) -> Self {
        Planner::Deterministic { horizon }
    }
}

impl<C> Planner<C> {
    /// A planner with the user's own propagator over `horizon` steps.
    pub fn custom(propagator: C, horizon: usize) -> Self {
        Planner::Custom { propagator, horizon }
    }

    /// The horizon.
    pub fn horizon(&self) -> usize {
        match self {
            Planner::Pds { schedule, .. } => schedule.counts().len(),
            Planner::ConstantDm { horizon, .. }
            | Planner::Ekf { horizon, .. }
            | Planner::Deterministic { horizon }
            | Planner::Custom { horizon, .. } => *horizon,
        }
    }

    /// Which of the paper's controllers this is (`None` for a custom propagator).
    pub fn method(&self) -> Option<Method> {
        match self {
            Planner::Pds { .. } => Some(Method::Pds),
            Planner::ConstantDm { .. } => Some(Method::Dm),
            Planner::Ekf { .. } => Some(Method::Ekf),
            Planner::Deterministic { .. } => Some(Method::Det),
            Planner::Custom { .. } => None,
        }
    }

    /// Sets `L_w` of a Dirac-mixture planner.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`noise_components`) for 0 or a planner without a noise
    /// mixture.
    pub fn with_noise_components(mut self, count: usize) -> Result<Self> {
        if count == 0 {
            return Err(Error::InvalidParameter {
                name: "noise_components",
                reason: "must be at least 1".into(),
            });
        }
        match &mut self {
            Planner::Pds { noise_components, .. } | Planner::ConstantDm { noise_components, .. } => {
                *noise_components = count;
                Ok(self)
            }
            _ => Err(Error::InvalidParameter {
                name: "noise_components",
                reason: "only the Dirac-mixture planners (pds, dm) have a noise mixture".into(),
            }),
        }
    }

    /// Sets the reducer options of a Dirac-mixture planner.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`reducer`) for a planner without a reducer;
    /// [`Error::Reduce`] for invalid options.
    pub fn with_reducer(mut self, options: ReducerOptions) -> Result<Self> {
        Reducer::<1>::new(options.clone())?;
        match &mut self {
            Planner::Pds { reducer, .. } | Planner::ConstantDm { reducer, .. } => {
                *reducer = options;
                Ok(self)
            }
            _ => Err(Error::InvalidParameter {
                name: "reducer",
                reason: "only the Dirac-mixture planners (pds, dm) reduce".into(),
            }),
        }
    }
}

/// The custom-propagator slot of a [`Planner`] that has none (it cannot be constructed).
pub enum NoCustom<I> {
    #[doc(hidden)]
    Never(Infallible, PhantomData<fn() -> I>),
}

impl<I> NoCustom<I> {
    fn never(&self) -> ! {
        match self {
            NoCustom::Never(never, _) => match *never {},
        }
    }
}

impl<I> Clone for NoCustom<I> {
    fn clone(&self) -> Self {
        self.never()
    }
}

impl<I> fmt::Debug for NoCustom<I> {
    fn fmt(&self, _: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.never()
    }
}

impl<I> PartialEq for NoCustom<I> {
    fn eq(&self, _: &Self) -> bool {
        self.never()
    }
}

impl<I, const N: usize> Propagator<N> for NoCustom<I> {
    type Input = I;
    type Prior = Vector<N>;
    type Belief = Vector<N>;

    fn check_horizon(&self, _: usize) -> Result<()> {
        self.never()
    }

    fn root(&mut self, _: &Vector<N>, _: usize) -> Result<(Vector<N>, crate::StepReport)> {
        self.never()
    }

    fn propagate(&mut self, _: usize, _: &Vector<N>, _: &I, _: &mut Vector<N>) -> Result<crate::StepReport> {
        self.never()
    }

    fn expectation<F: FnMut(&Vector<N>) -> f64>(&self, _: usize, _: &Vector<N>, _: F) -> f64 {
        self.never()
    }
}

/// How a custom propagator's prior is made from an estimator's belief (see [`Planner`]).
///
/// Implemented for the priors of this crate's propagators: [`DiracMixture`] (the particle
/// set, borrowed; a Gaussian belief has no canonical component count and is an error —
/// convert it in your own prior type), [`Gaussian`] (moments of particles) and [`Vector`]
/// (the mean).
pub trait FromBelief<const N: usize>: Clone {
    /// The prior for `belief`, borrowed from it where possible.
    ///
    /// # Errors
    /// When the belief cannot be represented (e.g. an invalid covariance).
    fn from_belief<'a>(belief: BeliefRef<'a, N>) -> Result<Cow<'a, Self>>;
}

impl<const N: usize> FromBelief<N> for DiracMixture<N> {
    fn from_belief<'a>(belief: BeliefRef<'a, N>) -> Result<Cow<'a, Self>> {
        match belief {
            BeliefRef::Particles(mixture) => Ok(Cow::Borrowed(mixture)),
            BeliefRef::Gaussian { .. } => Err(Error::InvalidParameter {
                name: "belief",
                reason: "a Gaussian belief has no Dirac-mixture size; use a prior type of your own that samples it"
                    .into(),
            }),
        }
    }
}

impl<const N: usize> FromBelief<N> for Gaussian<N> {
    fn from_belief<'a>(belief: BeliefRef<'a, N>) -> Result<Cow<'a, Self>> {
        Ok(Cow::Owned(Gaussian::new(belief.mean(), belief.covariance())?))
    }
}

impl<const N: usize> FromBelief<N> for Vector<N> {
    fn from_belief<'a>(belief: BeliefRef<'a, N>) -> Result<Cow<'a, Self>> {
        Ok(Cow::Owned(belief.mean()))
    }
}

/// What [`Controller::decide`] chose, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision<I> {
    /// Index of the chosen input in the input set.
    pub index: usize,
    /// The chosen input (the first of the plan), to apply now.
    pub input: I,
    /// The whole best sequence, as indices into the input set.
    pub plan: Vec<usize>,
    /// Its expected value under the planner's prediction.
    pub value: f64,
    /// Work the search did.
    pub stats: SearchStats,
    /// Whether the search ran to the end (the plan is the exact optimum), or an anytime
    /// budget stopped it ([`ControllerBuilder::max_expansions`], [`ControllerBuilder::deadline`]).
    pub complete: bool,
    /// Wall-clock time of the decision (prior conversion and search).
    pub elapsed: Duration,
}

/// The body of [`Engine::plan`] and [`Engine::plan_parallel`]: the prior conversion of each
/// planner, then `$search.$method(..)`.
macro_rules! engine_plan {
    ($engine:expr, $value:expr, $inputs:expr, $belief:expr, $seed:expr, $method:ident) => {{
        let (value, inputs, belief, seed) = ($value, $inputs, $belief, $seed);
        match $engine {
            Engine::Mixture { propagator, search } => match belief {
                BeliefRef::Particles(particles) => {
                    search.$method(propagator.as_mut(), value, inputs, particles)
                }
                BeliefRef::Gaussian { mean, covariance } => {
                    let count = propagator.schedule().counts().first().copied().unwrap_or(1);
                    let prior = dirac_mixture::gaussian::sample(&mean, &covariance, count)?;
                    search.$method(propagator.as_mut(), value, inputs, &prior)
                }
            },
            Engine::Gaussian { propagator, search } => {
                propagator.reseed(seed);
                let prior = Gaussian::new(belief.mean(), belief.covariance())?;
                search.$method(propagator.as_mut(), value, inputs, &prior)
            }
            Engine::Point { propagator, search } => search.$method(propagator, value, inputs, &belief.mean()),
            Engine::Custom { propagator, search } => {
                propagator.reseed(seed);
                let prior = <C::Prior as FromBelief<N>>::from_belief(belief)?;
                search.$method(propagator.as_mut(), value, inputs, &*prior)
            }
        }
    }};
}

/// The built propagator and its search, one variant per kind of planner.
pub(crate) enum Engine<M, C, const N: usize, const W: usize>
where
    M: TransitionModel<N, W>,
    C: Propagator<N>,
{
    Mixture {
        propagator: Box<DiracMixturePropagator<M, Reducer<N>, N, W>>,
        search: TreeSearch<MixtureBelief<N>>,
    },
    Gaussian {
        propagator: Box<GaussianPropagator<M, N, W>>,
        search: TreeSearch<GaussianBelief<N>>,
    },
    Point {
        propagator: PointPropagator<M, N, W>,
        search: TreeSearch<Vector<N>>,
    },
    Custom {
        propagator: Box<C>,
        search: TreeSearch<C::Belief>,
    },
}

impl<M, C, const N: usize, const W: usize> Engine<M, C, N, W>
where
    M: TransitionModel<N, W> + Clone,
    C: Propagator<N, Input = M::Input>,
{
    fn new(planner: Planner<C>, model: &M, search: SearchOptions) -> Result<Self> {
        let horizon = planner.horizon();
        let options = SearchOptions { horizon, ..search };
        let mixture = |schedule: ComponentSchedule, noise_components: usize, reducer: ReducerOptions| {
            Ok(Engine::Mixture {
                propagator: Box::new(DiracMixturePropagator::new(
                    model.clone(),
                    Reducer::new(reducer)?,
                    schedule,
                    noise_components,
                )?),
                search: TreeSearch::new(options)?,
            })
        };
        match planner {
            Planner::Pds { schedule, noise_components, reducer } => {
                mixture(schedule, noise_components, reducer)
            }
            Planner::ConstantDm { components, horizon, noise_components, reducer } => {
                mixture(ComponentSchedule::constant(components, horizon)?, noise_components, reducer)
            }
            Planner::Ekf { mc_samples, .. } => Ok(Engine::Gaussian {
                propagator: Box::new(GaussianPropagator::new(model.clone(), mc_samples, 0)?),
                search: TreeSearch::new(options)?,
            }),
            Planner::Deterministic { .. } => Ok(Engine::Point {
                propagator: PointPropagator::new(model.clone()),
                search: TreeSearch::new(options)?,
            }),
            Planner::Custom { propagator, .. } => {
                propagator.check_horizon(horizon)?;
                Ok(Engine::Custom { propagator: Box::new(propagator), search: TreeSearch::new(options)? })
            }
        }
    }

    fn horizon(&self) -> usize {
        match self {
            Engine::Mixture { search, .. } => search.options().horizon,
            Engine::Gaussian { search, .. } => search.options().horizon,
            Engine::Point { search, .. } => search.options().horizon,
            Engine::Custom { search, .. } => search.options().horizon,
        }
    }

    fn reset(&mut self) {
        match self {
            Engine::Mixture { search, .. } => search.reset(),
            Engine::Gaussian { search, .. } => search.reset(),
            Engine::Point { search, .. } => search.reset(),
            Engine::Custom { search, .. } => search.reset(),
        }
    }

    fn kind(&self) -> &'static str {
        match self {
            Engine::Mixture { .. } => "Dirac mixture",
            Engine::Gaussian { .. } => "Gaussian",
            Engine::Point { .. } => "deterministic",
            Engine::Custom { .. } => "custom",
        }
    }

    /// One search from `belief`; `seed` reseeds the propagator's planner randomness.
    fn plan<V>(
        &mut self,
        value: &V,
        inputs: &[M::Input],
        belief: BeliefRef<'_, N>,
        seed: u64,
    ) -> Result<crate::Plan>
    where
        V: ValueFunction<N, Input = M::Input>,
        C::Prior: FromBelief<N>,
    {
        engine_plan!(self, value, inputs, belief, seed, plan)
    }
}

#[cfg(feature = "parallel")]
impl<M, C, const N: usize, const W: usize> Engine<M, C, N, W>
where
    M: TransitionModel<N, W> + Clone + Send,
    M::Input: Sync,
    C: Propagator<N, Input = M::Input> + Clone + Send,
    C::Belief: Send + Sync,
{
    /// [`plan`](Self::plan) with the root subtrees searched in parallel (the same plan).
    fn plan_parallel<V>(
        &mut self,
        value: &V,
        inputs: &[M::Input],
        belief: BeliefRef<'_, N>,
        seed: u64,
    ) -> Result<crate::Plan>
    where
        V: ValueFunction<N, Input = M::Input> + Sync,
        C::Prior: FromBelief<N>,
    {
        engine_plan!(self, value, inputs, belief, seed, plan_parallel)
    }
}

/// The closed loop of stochastic NMPC as one object: an estimator (`E`: the particle filter,
/// the EKF, or the user's own [`Estimator`]), a [`Planner`] with its [`TreeSearch`], the
/// system (`M`: [`TransitionModel`], `S`: [`MeasurementModel`]), the value function (`V`) and
/// the input set, and its own planner random stream.
///
/// Drive it with [`observe`](Self::observe) (a measurement), [`decide`](Self::decide) (an
/// input, with the plan behind it) and [`apply`](Self::apply) (the input that was applied),
/// or [`step`](Self::step) for all three. It works for any state dimension `N`, noise
/// dimension `W` and input type.
///
/// # Example: PDS-SNMPC on your own system
/// ```
/// use nmpc_tree::prelude::*;
/// use nmpc_tree::estimators::nalgebra::DVector;
///
/// /// x' = x + u + w in 2-D; measured directly; stay near the origin, avoid the disc at (1, 0).
/// #[derive(Clone)]
/// struct Walk;
/// impl DeterministicTransition<2> for Walk {
///     type Input = [f64; 2];
///     fn apply(&self, x: &Vector<2>, u: &[f64; 2]) -> Vector<2> { x + Vector::<2>::new(u[0], u[1]) }
/// }
/// struct Gps;
/// impl MeasurementModel<2> for Gps {
///     fn measurement_dim(&self) -> usize { 2 }
///     fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) { out.copy_from_slice(x.as_slice()); }
///     fn noise(&self) -> MeasurementNoise { MeasurementNoise::Diagonal(DVector::from_element(2, 0.05)) }
/// }
/// struct Goal;
/// impl ValueFunction<2> for Goal {
///     type Input = [f64; 2];
///     fn stage_value(&self, _: usize, x: &Vector<2>, _: &[f64; 2]) -> f64 { self.terminal_value(x) }
///     fn stage_upper_bound(&self, _: usize) -> f64 { 0.0 }
///     fn terminal_value(&self, x: &Vector<2>) -> f64 {
///         if (x - Vector::<2>::new(1.0, 0.0)).norm() < 0.3 { -4.0 } else { -(x[0] - 2.0).abs() * 0.1 }
///     }
///     fn terminal_upper_bound(&self) -> f64 { 0.0 }
///     fn stage_value_is_state_only(&self) -> bool { true }
/// }
///
/// let model = AdditiveNoise::new(Walk, Matrix::<2>::identity() * 1e-4)?;
/// let inputs = vec![[0.2, 0.0], [0.14, 0.14], [0.14, -0.14], [0.0, 0.0]];
/// let mut controller = Controller::builder(model, Gps, Goal)
///     .inputs(inputs)
///     .planner(Planner::pds_with(ComponentSchedule::new(vec![10, 6, 1, 1])?))
///     .estimator_with(|rng| ParticleFilter::from_gaussian(Vector::<2>::zeros(), Matrix::<2>::identity() * 0.01, 200, Default::default(), rng))
///     .seed(7)
///     .build()?;
///
/// let mut truth = Vector::<2>::zeros();
/// for _ in 0..8 {
///     let z = DVector::from_column_slice(truth.as_slice()); // a (noise-free) measurement
///     let decision = controller.step(&z)?;                  // observe + decide + apply
///     truth += Vector::<2>::new(decision.input[0], decision.input[1]);
///     assert!((truth - Vector::<2>::new(1.0, 0.0)).norm() >= 0.3, "walked into the disc");
/// }
/// assert!(truth[0] > 1.0); // went around the disc towards x = 2
/// # Ok::<(), nmpc_tree::Error>(())
/// ```
pub struct Controller<
    M,
    S,
    V,
    E,
    const N: usize,
    const W: usize,
    C = NoCustom<<M as TransitionModel<N, W>>::Input>,
> where
    M: TransitionModel<N, W>,
    C: Propagator<N>,
{
    model: M,
    sensor: S,
    value: V,
    inputs: Vec<M::Input>,
    estimator: E,
    engine: Engine<M, C, N, W>,
    rng: Xoshiro256PlusPlus,
}

impl<M, S, V, E, C, const N: usize, const W: usize> fmt::Debug for Controller<M, S, V, E, N, W, C>
where
    M: TransitionModel<N, W> + Clone,
    C: Propagator<N, Input = M::Input>,
{
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Controller")
            .field("planner", &self.engine.kind())
            .field("horizon", &self.engine.horizon())
            .field("inputs", &self.inputs.len())
            .finish_non_exhaustive()
    }
}

/// Makes an estimator from the planner stream.
type MakeEstimator<E> = Box<dyn FnOnce(&mut Xoshiro256PlusPlus) -> estimators::Result<E>>;

/// The estimator of a [`ControllerBuilder`], ready or made from the planner stream at build.
enum EstimatorSource<E> {
    Ready(E),
    Make(MakeEstimator<E>),
}

/// Not an estimator: the estimator slot of a [`ControllerBuilder`] before
/// [`estimator`](ControllerBuilder::estimator) or
/// [`estimator_with`](ControllerBuilder::estimator_with) fills it.
#[derive(Debug, Clone, Copy)]
pub struct NoEstimator;

/// Builds a [`Controller`] with validated settings: [`Controller::builder`].
pub struct ControllerBuilder<M, S, V, E, C, const N: usize, const W: usize>
where
    M: TransitionModel<N, W>,
{
    model: M,
    sensor: S,
    value: V,
    inputs: Vec<M::Input>,
    planner: Option<Planner<C>>,
    estimator: Option<EstimatorSource<E>>,
    rng: Xoshiro256PlusPlus,
    search: SearchOptions,
}

impl<M, S, V, const N: usize, const W: usize> Controller<M, S, V, NoEstimator, N, W>
where
    M: TransitionModel<N, W>,
{
    /// Starts a controller for the system `model` (dynamics) and `sensor` (measurements),
    /// maximising `value`. Then give the input set, a planner and an estimator; the planner
    /// stream defaults to seed 0.
    #[allow(clippy::new_ret_no_self)]
    pub fn builder(
        model: M,
        sensor: S,
        value: V,
    ) -> ControllerBuilder<M, S, V, NoEstimator, NoCustom<M::Input>, N, W> {
        ControllerBuilder {
            model,
            sensor,
            value,
            inputs: Vec::new(),
            planner: None,
            estimator: None,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            search: SearchOptions::new(1),
        }
    }
}

impl<M, S, V, E, C, const N: usize, const W: usize> ControllerBuilder<M, S, V, E, C, N, W>
where
    M: TransitionModel<N, W>,
{
    /// The finite input set `U` (at least one input).
    pub fn inputs(mut self, inputs: Vec<M::Input>) -> Self {
        self.inputs = inputs;
        self
    }

    /// The planner ([`Planner::pds`], [`Planner::ekf`], ... or [`Planner::custom`]).
    pub fn planner<C2>(self, planner: Planner<C2>) -> ControllerBuilder<M, S, V, E, C2, N, W> {
        ControllerBuilder {
            model: self.model,
            sensor: self.sensor,
            value: self.value,
            inputs: self.inputs,
            planner: Some(planner),
            estimator: self.estimator,
            rng: self.rng,
            search: self.search,
        }
    }

    /// The estimator, ready made.
    pub fn estimator<E2>(self, estimator: E2) -> ControllerBuilder<M, S, V, E2, C, N, W> {
        self.with_estimator(EstimatorSource::Ready(estimator))
    }

    /// The estimator, made at [`build`](Self::build) from the controller's planner stream
    /// (after seeding), e.g. a particle filter whose initial particles are drawn from it.
    pub fn estimator_with<E2, F>(self, make: F) -> ControllerBuilder<M, S, V, E2, C, N, W>
    where
        F: FnOnce(&mut Xoshiro256PlusPlus) -> estimators::Result<E2> + 'static,
    {
        self.with_estimator(EstimatorSource::Make(Box::new(make)))
    }

    fn with_estimator<E2>(self, source: EstimatorSource<E2>) -> ControllerBuilder<M, S, V, E2, C, N, W> {
        ControllerBuilder {
            model: self.model,
            sensor: self.sensor,
            value: self.value,
            inputs: self.inputs,
            planner: self.planner,
            estimator: Some(source),
            rng: self.rng,
            search: self.search,
        }
    }

    /// Seeds the planner stream (estimator sampling, Monte-Carlo evaluation).
    pub fn seed(mut self, seed: u64) -> Self {
        self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        self
    }

    /// Hands over a planner stream (e.g. one derived from a run index).
    pub fn rng(mut self, rng: Xoshiro256PlusPlus) -> Self {
        self.rng = rng;
        self
    }

    /// Starts every search from the previous plan shifted by one step
    /// ([`SearchOptions::warm_start`]; the plans are the same).
    pub fn warm_start(mut self, on: bool) -> Self {
        self.search.warm_start = on;
        self
    }

    /// An anytime budget per decision, deterministic: at most about `expansions` node
    /// expansions ([`SearchOptions::max_expansions`]); the decision reports whether the search
    /// completed. `None`: the exact search.
    pub fn max_expansions(mut self, expansions: Option<u64>) -> Self {
        self.search.max_expansions = expansions;
        self
    }

    /// An anytime budget per decision in real time ([`SearchOptions::deadline`]). `None`: no
    /// deadline.
    pub fn deadline(mut self, deadline: Option<Duration>) -> Self {
        self.search.deadline = deadline;
        self
    }
}

impl<M, S, V, E, C, const N: usize, const W: usize> ControllerBuilder<M, S, V, E, C, N, W>
where
    M: TransitionModel<N, W> + Clone,
    S: MeasurementModel<N>,
    V: ValueFunction<N, Input = M::Input>,
    E: Estimator<N>,
    C: Propagator<N, Input = M::Input>,
    C::Prior: FromBelief<N>,
{
    /// The controller.
    ///
    /// # Errors
    /// [`Error::EmptyInputSet`]; [`Error::Missing`] without a planner or an estimator;
    /// [`Error::ZeroHorizon`] and the planner's own settings errors (schedule, noise
    /// components, Monte-Carlo samples, reducer options, the model's process noise);
    /// [`Error::Estimator`] if making the estimator fails.
    pub fn build(self) -> Result<Controller<M, S, V, E, N, W, C>> {
        let mut rng = self.rng;
        if self.inputs.is_empty() {
            return Err(Error::EmptyInputSet);
        }
        let planner = self.planner.ok_or(Error::Missing { what: "a planner", call: "planner" })?;
        let engine = Engine::new(planner, &self.model, self.search)?;
        let estimator =
            match self.estimator.ok_or(Error::Missing { what: "an estimator", call: "estimator" })? {
                EstimatorSource::Ready(e) => e,
                EstimatorSource::Make(make) => make(&mut rng)?,
            };
        Ok(Controller {
            model: self.model,
            sensor: self.sensor,
            value: self.value,
            inputs: self.inputs,
            estimator,
            engine,
            rng,
        })
    }
}

impl<M, S, V, E, C, const N: usize, const W: usize> Controller<M, S, V, E, N, W, C>
where
    M: TransitionModel<N, W> + Clone,
    S: MeasurementModel<N>,
    V: ValueFunction<N, Input = M::Input>,
    E: Estimator<N>,
    C: Propagator<N, Input = M::Input>,
    C::Prior: FromBelief<N>,
{
    /// Measurement update of the estimator with `z` (draws from the planner stream, e.g. for
    /// resampling).
    ///
    /// # Errors
    /// [`Error::Estimator`] (wrong dimension, non-finite measurement, ...).
    pub fn observe(&mut self, z: &DVector<f64>) -> Result<E::UpdateReport> {
        Ok(self.estimator.update(&self.sensor, z, &mut self.rng)?)
    }

    /// Plans from the current belief with the controller's value function and returns the
    /// input to apply now. Draws one seed from the planner stream per decision (for the
    /// planner's Monte-Carlo samples), so decisions are reproducible.
    ///
    /// # Errors
    /// The planner's errors (a failed reduction, a value function breaking its bounds, ...).
    pub fn decide(&mut self) -> Result<Decision<M::Input>>
    where
        M::Input: Clone,
    {
        let started = Instant::now();
        let seed = self.rng.next_u64();
        let plan = self.engine.plan(&self.value, &self.inputs, self.estimator.belief(), seed)?;
        self.decision(plan, started)
    }

    /// [`decide`](Self::decide) with a value function for this decision only (e.g. one
    /// anchored at the estimate's progress along a path).
    ///
    /// # Errors
    /// As [`decide`](Self::decide).
    pub fn decide_with(&mut self, value: &V) -> Result<Decision<M::Input>>
    where
        M::Input: Clone,
    {
        let started = Instant::now();
        let seed = self.rng.next_u64();
        let plan = self.engine.plan(value, &self.inputs, self.estimator.belief(), seed)?;
        self.decision(plan, started)
    }

    fn decision(&self, plan: crate::Plan, started: Instant) -> Result<Decision<M::Input>>
    where
        M::Input: Clone,
    {
        let index = plan.first_input();
        let input = self.inputs.get(index).cloned().ok_or(Error::EmptyInputSet)?;
        Ok(Decision {
            index,
            input,
            plan: plan.inputs,
            value: plan.value,
            stats: plan.stats,
            complete: plan.complete,
            elapsed: started.elapsed(),
        })
    }

    /// What the search behind `decision` believed and planned: the estimator's belief, the
    /// root mixture, the plan's predicted beliefs per depth and the exact best value of every
    /// first input ([`explain_plan`](crate::explain_plan)). Call it right after
    /// [`decide`](Self::decide), before [`apply`](Self::apply), so the estimator still holds
    /// the belief the decision was made from. It draws nothing from the planner stream and
    /// leaves later decisions unchanged; it costs about one more search.
    ///
    /// # Errors
    /// As [`decide`](Self::decide).
    pub fn explain(&mut self, decision: &Decision<M::Input>) -> Result<crate::Explanation<N>>
    where
        C::Belief: crate::BeliefPoints<N>,
    {
        let belief = self.estimator.belief();
        self.engine.explain(&self.value, &self.inputs, belief, &decision.plan)
    }

    /// [`explain`](Self::explain) for a decision made by [`decide_with`](Self::decide_with)
    /// with the value function `value`.
    ///
    /// # Errors
    /// As [`decide`](Self::decide).
    pub fn explain_with(&mut self, value: &V, decision: &Decision<M::Input>) -> Result<crate::Explanation<N>>
    where
        C::Belief: crate::BeliefPoints<N>,
    {
        let belief = self.estimator.belief();
        self.engine.explain(value, &self.inputs, belief, &decision.plan)
    }

    /// Time update of the estimator with the input that was applied (draws from the planner
    /// stream, e.g. the particles' process noise).
    ///
    /// # Errors
    /// [`Error::Estimator`] (non-finite prediction, invalid noise).
    pub fn apply(&mut self, input: &M::Input) -> Result<()> {
        Ok(self.estimator.predict(&self.model, input, &mut self.rng)?)
    }

    /// One whole step: [`observe`](Self::observe) `z`, [`decide`](Self::decide), and
    /// [`apply`](Self::apply) the decision's input (the caller then applies it to the
    /// system).
    ///
    /// # Errors
    /// As the three.
    pub fn step(&mut self, z: &DVector<f64>) -> Result<Decision<M::Input>>
    where
        M::Input: Clone,
    {
        self.observe(z)?;
        let decision = self.decide()?;
        self.apply(&decision.input)?;
        Ok(decision)
    }
}

#[cfg(feature = "parallel")]
impl<M, S, V, E, C, const N: usize, const W: usize> Controller<M, S, V, E, N, W, C>
where
    M: TransitionModel<N, W> + Clone + Send,
    M::Input: Clone + Sync,
    S: MeasurementModel<N>,
    V: ValueFunction<N, Input = M::Input> + Sync,
    E: Estimator<N>,
    C: Propagator<N, Input = M::Input> + Clone + Send,
    C::Belief: Send + Sync,
    C::Prior: FromBelief<N>,
{
    /// [`decide`](Self::decide) with the root's subtrees searched in parallel (rayon, feature
    /// `parallel`): the same decision (plan and value bit for bit; the statistics differ), in
    /// less wall-clock time where the subtrees are large.
    ///
    /// # Errors
    /// As [`decide`](Self::decide).
    pub fn decide_parallel(&mut self) -> Result<Decision<M::Input>> {
        let started = Instant::now();
        let seed = self.rng.next_u64();
        let plan = self.engine.plan_parallel(&self.value, &self.inputs, self.estimator.belief(), seed)?;
        self.decision(plan, started)
    }

    /// [`decide_with`](Self::decide_with), in parallel as [`decide_parallel`](Self::decide_parallel).
    ///
    /// # Errors
    /// As [`decide`](Self::decide).
    pub fn decide_parallel_with(&mut self, value: &V) -> Result<Decision<M::Input>> {
        let started = Instant::now();
        let seed = self.rng.next_u64();
        let plan = self.engine.plan_parallel(value, &self.inputs, self.estimator.belief(), seed)?;
        self.decision(plan, started)
    }
}

impl<M, S, V, E, C, const N: usize, const W: usize> Controller<M, S, V, E, N, W, C>
where
    M: TransitionModel<N, W> + Clone,
    C: Propagator<N, Input = M::Input>,
{
    /// The estimator (e.g. to read its mean).
    pub fn estimator(&self) -> &E {
        &self.estimator
    }

    /// The estimator, mutably (e.g. to re-initialise it).
    pub fn estimator_mut(&mut self) -> &mut E {
        &mut self.estimator
    }

    /// The value function used by [`decide`](Self::decide).
    pub fn value(&self) -> &V {
        &self.value
    }

    /// Replaces the value function used by [`decide`](Self::decide).
    pub fn set_value(&mut self, value: V) {
        self.value = value;
    }

    /// The input set.
    pub fn inputs(&self) -> &[M::Input] {
        &self.inputs
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The sensor.
    pub fn sensor(&self) -> &S {
        &self.sensor
    }

    /// The planner's horizon.
    pub fn horizon(&self) -> usize {
        self.engine.horizon()
    }

    /// Restarts the planner stream from `seed` and forgets the previous plan (the estimator is
    /// left as it is).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        self.engine.reset();
    }

    /// Forgets the previous plan (the warm start's incumbent), e.g. when a new run starts.
    pub fn reset(&mut self) {
        self.engine.reset();
    }
}
