//! Planners: what a [`Controller`](crate::Controller) drives at every decision.
//!
//! Every planner is configured by a type of validated settings: [`PdsPlanner`] (Dirac mixtures along a
//! shrinking component schedule), [`ConstantDmPlanner`], [`EkfPlanner`] (Gaussian prediction
//! with Monte-Carlo expected values), [`DeterministicPlanner`] (the estimate's mean), and
//! [`PropagatorPlanner`] for a [`Propagator`] of the user's own. Each implements [`PlannerSettings`]:
//! given the system's model it builds a [`Planner`], the running search with its reusable
//! workspace, which turns the estimator's belief into a plan.
//!
//! ```
//! use nmpc_tree::{ComponentSchedule, DeterministicPlanner, EkfPlanner, PdsPlanner};
//! let pds = PdsPlanner::new(ComponentSchedule::new(vec![10, 5, 1])?)?.with_noise_components(3)?;
//! assert_eq!((pds.horizon(), pds.noise_components()), (3, 3));
//! assert_eq!(PdsPlanner::paper().horizon(), 7);
//! assert!(EkfPlanner::new(4, 0).is_err()); // no Monte-Carlo samples
//! assert!(DeterministicPlanner::new(0).is_err()); // no horizon
//! # Ok::<(), nmpc_tree::Error>(())
//! ```
//!
//! To plan with something other than a tree search over a [`Propagator`] (e.g. a Monte-Carlo
//! tree search over particle beliefs), implement [`PlannerSettings`] and [`Planner`] yourself.

use std::borrow::Cow;

use dirac_mixture::{DiracMixture, Vector};
use dm_reduce::{Reducer, ReducerOptions};
use estimators::{BeliefRef, TransitionModel};

use crate::explain::{BeliefPoints, Explanation, PriorBelief, WeightedPoints, explain_plan_with};
use crate::{
    ComponentSchedule, DEFAULT_NOISE_COMPONENTS, DiracMixturePropagator, Error, Gaussian, GaussianPropagator,
    Plan, PointPropagator, Propagator, Result, SearchOptions, TreeSearch, ValueFunction,
};

/// A planner's settings, built for a system's model into a running [`Planner`] by
/// [`ControllerBuilder::build`](crate::ControllerBuilder::build).
///
/// `M` is the model (its input type is the input set's), `V` the value function.
pub trait PlannerSettings<M, V, const N: usize, const W: usize>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
{
    /// The number of inputs of a plan.
    fn horizon(&self) -> usize;

    /// The running planner for `model`; `search` carries the warm start and the anytime
    /// budgets (its horizon is replaced by [`horizon`](Self::horizon)).
    ///
    /// # Errors
    /// The planner's settings errors for this model (e.g. a process noise the noise mixture
    /// cannot be made of).
    fn build(self, model: &M, search: SearchOptions) -> Result<Box<dyn Planner<V, N>>>;
}

/// A [`PlannerSettings`] that can search the root's subtrees in parallel (rayon, feature `parallel`):
/// the same plans bit for bit, in less wall-clock time where the subtrees are large. Chosen by
/// [`ControllerBuilder::parallel`](crate::ControllerBuilder::parallel).
#[cfg(feature = "parallel")]
pub trait ParallelPlannerSettings<M, V, const N: usize, const W: usize>: PlannerSettings<M, V, N, W>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
{
    /// [`PlannerSettings::build`] with the parallel search.
    ///
    /// # Errors
    /// As [`PlannerSettings::build`].
    fn build_parallel(self, model: &M, search: SearchOptions) -> Result<Box<dyn Planner<V, N>>>;
}

/// A planner's settings with the leaf of its search fixed ([`SearchOptions::leaf`]), whatever
/// the options it is built with: how an experiment gives one planner the value function's
/// value-to-go estimate at its leaves ([`crate::leaf`]) and another the terminal value.
///
/// ```
/// use nmpc_tree::{EkfPlanner, Leaf, WithLeaf};
/// let ekf = WithLeaf { planner: EkfPlanner::new(4, 100)?, leaf: Leaf::Estimate };
/// assert_eq!(ekf.planner.horizon(), 4);
/// # Ok::<(), nmpc_tree::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct WithLeaf<P> {
    /// The planner's settings.
    pub planner: P,
    /// Its leaf.
    pub leaf: crate::Leaf,
}

impl<M, V, P, const N: usize, const W: usize> PlannerSettings<M, V, N, W> for WithLeaf<P>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
    P: PlannerSettings<M, V, N, W>,
{
    fn horizon(&self) -> usize {
        self.planner.horizon()
    }

    fn build(self, model: &M, search: SearchOptions) -> Result<Box<dyn Planner<V, N>>> {
        self.planner.build(model, SearchOptions { leaf: self.leaf, ..search })
    }
}

#[cfg(feature = "parallel")]
impl<M, V, P, const N: usize, const W: usize> ParallelPlannerSettings<M, V, N, W> for WithLeaf<P>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
    P: ParallelPlannerSettings<M, V, N, W>,
{
    fn build_parallel(self, model: &M, search: SearchOptions) -> Result<Box<dyn Planner<V, N>>> {
        self.planner.build_parallel(model, SearchOptions { leaf: self.leaf, ..search })
    }
}

/// A planner built for a model: turns the estimator's belief into a plan, reusing its
/// workspace across decisions. Made by [`PlannerSettings::build`]; a [`Controller`](crate::Controller)
/// drives one. It is `Send`, so a controller can move to the thread that runs it (the model
/// and a propagator of your own must be `Send`).
pub trait Planner<V: ValueFunction<N>, const N: usize>: Send {
    /// What kind of planner this is, for messages (`"pds"`, `"ekf"`, ...).
    fn name(&self) -> &'static str;

    /// The number of inputs of a plan.
    fn horizon(&self) -> usize;

    /// The best input sequence from `belief` under `value`; `seed` seeds the planner's own
    /// randomness for this decision (Monte-Carlo samples), so a decision is a pure function of
    /// its arguments.
    ///
    /// # Errors
    /// The search's and the propagator's errors.
    fn plan(&mut self, value: &V, inputs: &[V::Input], belief: BeliefRef<'_, N>, seed: u64) -> Result<Plan>;

    /// What the search behind `plan` believed and planned (see
    /// [`Controller::explain`](crate::Controller::explain)). Default: refused.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`explain`) for a planner that cannot explain itself; else
    /// as [`plan`](Self::plan).
    fn explain(
        &mut self,
        value: &V,
        inputs: &[V::Input],
        belief: BeliefRef<'_, N>,
        plan: &[usize],
    ) -> Result<Explanation<N>> {
        let _ = (value, inputs, belief, plan);
        Err(Error::InvalidParameter {
            name: "explain",
            reason: format!("the {} planner cannot explain its decisions", self.name()),
        })
    }

    /// Forgets the previous plan (the warm start's incumbent).
    fn reset(&mut self);
}

/// How a propagator's prior is made from an estimator's belief (see [`PropagatorPlanner`]).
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

fn at_least_one(name: &'static str, value: usize) -> Result<usize> {
    if value == 0 {
        return Err(Error::InvalidParameter { name, reason: "must be at least 1".into() });
    }
    Ok(value)
}

fn checked_reducer(options: ReducerOptions) -> Result<ReducerOptions> {
    Reducer::<1>::new(options.clone())?;
    Ok(options)
}

/// The setters the two Dirac-mixture planners share (`L_w` and the reducer).
macro_rules! mixture_setters {
    () => {
        /// Sets `L_w`, the Diracs of the process-noise mixture.
        ///
        /// # Errors
        /// [`Error::InvalidParameter`] (`noise_components`) for 0.
        pub fn with_noise_components(mut self, count: usize) -> Result<Self> {
            self.noise_components = at_least_one("noise_components", count)?;
            Ok(self)
        }

        /// Sets the reducer's options.
        ///
        /// # Errors
        /// [`Error::Reduce`] for invalid options.
        pub fn with_reducer(mut self, options: ReducerOptions) -> Result<Self> {
            self.reducer = checked_reducer(options)?;
            Ok(self)
        }
    };
}

/// PDS-SNMPC: the belief as a Dirac mixture whose size shrinks along a [`ComponentSchedule`]
/// ([`DiracMixturePropagator`]), `L_w` process-noise Diracs, reductions by
/// [`dm_reduce::Reducer`].
///
/// From particles the root is the particle set (reduced to `schedule[0]` Diracs when the root
/// is expanded); from a Gaussian belief, `schedule[0]` LCD-optimal samples of it.
#[derive(Debug, Clone, PartialEq)]
pub struct PdsPlanner {
    schedule: ComponentSchedule,
    noise_components: usize,
    reducer: ReducerOptions,
    tail_points: usize,
}

impl Default for PdsPlanner {
    fn default() -> Self {
        Self::paper()
    }
}

impl PdsPlanner {
    /// The paper's: schedule `[25, 20, 14, 8, 1, 1, 1]`, `L_w = 5`, the planners' reducer
    /// ([`ReducerOptions::planning`]).
    pub fn paper() -> Self {
        PdsPlanner {
            schedule: ComponentSchedule::pds(),
            noise_components: DEFAULT_NOISE_COMPONENTS,
            reducer: ReducerOptions::planning(),
            tail_points: 1,
        }
    }

    /// PDS with `schedule` (its length is the horizon), `L_w = 5`,
    /// [`ReducerOptions::planning`].
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`schedule`) for a schedule that grows somewhere (a
    /// reduction cannot add components).
    pub fn new(schedule: ComponentSchedule) -> Result<Self> {
        Self::paper().with_schedule(schedule)
    }

    /// Replaces the schedule.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn with_schedule(mut self, schedule: ComponentSchedule) -> Result<Self> {
        if schedule.counts().windows(2).any(|w| w[1] > w[0]) {
            return Err(Error::InvalidParameter {
                name: "schedule",
                reason: "must not increase (a reduction cannot add components)".into(),
            });
        }
        self.schedule = schedule;
        Ok(self)
    }

    mixture_setters!();

    /// A tail that keeps the spread: at the depths where the schedule has reached 1, `points`
    /// Diracs of the Gaussian moment-matched to the prediction instead of the paper's single
    /// point ([`DiracMixturePropagator::with_gaussian_tail`]; `1`: the paper's point tail, the
    /// default).
    ///
    /// ```
    /// use nmpc_tree::{ComponentSchedule, PdsPlanner};
    /// let pds = PdsPlanner::new(ComponentSchedule::new(vec![15, 10, 6, 1, 1, 1])?)?.with_gaussian_tail(7)?;
    /// assert_eq!(pds.tail_points(), 7);
    /// assert!(PdsPlanner::paper().with_gaussian_tail(0).is_err());
    /// # Ok::<(), nmpc_tree::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`tail_points`) for 0 or more than
    /// [`MAX_TAIL_POINTS`](crate::dm::MAX_TAIL_POINTS) points.
    pub fn with_gaussian_tail(mut self, points: usize) -> Result<Self> {
        crate::dm::check_tail_points(points)?;
        self.tail_points = points;
        Ok(self)
    }

    /// Points of the Gaussian tail (1: the paper's point tail).
    pub fn tail_points(&self) -> usize {
        self.tail_points
    }

    /// The component schedule.
    pub fn schedule(&self) -> &ComponentSchedule {
        &self.schedule
    }

    /// `L_w`.
    pub fn noise_components(&self) -> usize {
        self.noise_components
    }

    /// The reducer's options.
    pub fn reducer(&self) -> &ReducerOptions {
        &self.reducer
    }

    /// The number of inputs of a plan (the schedule's length).
    pub fn horizon(&self) -> usize {
        self.schedule.counts().len()
    }
}

/// Constant-DM NMPC: a Dirac mixture of the same size at every depth (the paper's:
/// `ConstantDmPlanner::new(20, 4)`), otherwise as [`PdsPlanner`].
#[derive(Debug, Clone, PartialEq)]
pub struct ConstantDmPlanner {
    components: usize,
    horizon: usize,
    noise_components: usize,
    reducer: ReducerOptions,
}

impl Default for ConstantDmPlanner {
    fn default() -> Self {
        Self::paper()
    }
}

impl ConstantDmPlanner {
    /// The paper's: 20 Diracs, horizon 4, `L_w = 5`, [`ReducerOptions::planning`].
    pub fn paper() -> Self {
        ConstantDmPlanner {
            components: 20,
            horizon: 4,
            noise_components: DEFAULT_NOISE_COMPONENTS,
            reducer: ReducerOptions::planning(),
        }
    }

    /// `components` Diracs at every one of `horizon` depths.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`components`, `horizon`) for 0.
    pub fn new(components: usize, horizon: usize) -> Result<Self> {
        Ok(ConstantDmPlanner {
            components: at_least_one("components", components)?,
            horizon: at_least_one("horizon", horizon)?,
            ..Self::paper()
        })
    }

    mixture_setters!();

    /// Diracs at every depth.
    pub fn components(&self) -> usize {
        self.components
    }

    /// `L_w`.
    pub fn noise_components(&self) -> usize {
        self.noise_components
    }

    /// The reducer's options.
    pub fn reducer(&self) -> &ReducerOptions {
        &self.reducer
    }

    /// The number of inputs of a plan.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
}

/// EKF-style NMPC: the belief as a Gaussian pushed through the linearised model
/// ([`GaussianPropagator`]), expected values over `mc_samples` Monte-Carlo samples drawn
/// afresh at every decision from the planner stream (the paper's: `EkfPlanner::new(4, 100)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EkfPlanner {
    horizon: usize,
    mc_samples: usize,
}

impl Default for EkfPlanner {
    fn default() -> Self {
        Self::paper()
    }
}

impl EkfPlanner {
    /// The paper's: horizon 4, 100 samples.
    pub fn paper() -> Self {
        EkfPlanner { horizon: 4, mc_samples: 100 }
    }

    /// Horizon and Monte-Carlo samples per expected value.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`horizon`, `mc_samples`) for 0.
    pub fn new(horizon: usize, mc_samples: usize) -> Result<Self> {
        Ok(EkfPlanner {
            horizon: at_least_one("horizon", horizon)?,
            mc_samples: at_least_one("mc_samples", mc_samples)?,
        })
    }

    /// Monte-Carlo samples per expected value.
    pub fn mc_samples(&self) -> usize {
        self.mc_samples
    }

    /// The number of inputs of a plan.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
}

/// Deterministic NMPC on the estimate's mean ([`PointPropagator`]; the paper's:
/// `DeterministicPlanner::new(8)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeterministicPlanner {
    horizon: usize,
}

impl Default for DeterministicPlanner {
    fn default() -> Self {
        Self::paper()
    }
}

impl DeterministicPlanner {
    /// The paper's: horizon 8.
    pub fn paper() -> Self {
        DeterministicPlanner { horizon: 8 }
    }

    /// Plans over `horizon` steps.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`horizon`) for 0.
    pub fn new(horizon: usize) -> Result<Self> {
        Ok(DeterministicPlanner { horizon: at_least_one("horizon", horizon)? })
    }

    /// The number of inputs of a plan.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
}

/// A tree search over a [`Propagator`] of the user's own: its prior is made from the
/// estimator's belief by [`FromBelief`], and it is reseeded at every decision
/// ([`Propagator::reseed`]).
///
/// ```
/// use nmpc_tree::{PointPropagator, PropagatorPlanner};
/// use nmpc_tree::estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
/// struct Drift;
/// impl DeterministicTransition<1> for Drift {
///     type Input = f64;
///     fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> { x + Vector::<1>::new(*u) }
/// }
/// let propagator = PointPropagator::new(AdditiveNoise::new(Drift, Matrix::<1>::identity())?);
/// let planner = PropagatorPlanner::new(propagator, 5)?.explainable();
/// assert_eq!(planner.horizon(), 5);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct PropagatorPlanner<P: Propagator<N>, const N: usize> {
    propagator: P,
    horizon: usize,
    points: Option<PointsOf<P::Belief, N>>,
}

impl<P: Propagator<N> + Clone, const N: usize> Clone for PropagatorPlanner<P, N> {
    fn clone(&self) -> Self {
        PropagatorPlanner { propagator: self.propagator.clone(), horizon: self.horizon, points: self.points }
    }
}

impl<P: Propagator<N>, const N: usize> std::fmt::Debug for PropagatorPlanner<P, N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PropagatorPlanner")
            .field("horizon", &self.horizon)
            .field("explainable", &self.points.is_some())
            .finish_non_exhaustive()
    }
}

impl<P: Propagator<N>, const N: usize> PropagatorPlanner<P, N> {
    /// A search over `horizon` steps with `propagator`.
    ///
    /// # Errors
    /// [`Error::ZeroHorizon`]; the propagator's
    /// [`check_horizon`](Propagator::check_horizon).
    pub fn new(propagator: P, horizon: usize) -> Result<Self> {
        if horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        propagator.check_horizon(horizon)?;
        Ok(PropagatorPlanner { propagator, horizon, points: None })
    }

    /// Lets [`Controller::explain`](crate::Controller::explain) look inside its decisions
    /// (the belief must show itself as weighted points).
    pub fn explainable(mut self) -> Self
    where
        P::Belief: BeliefPoints<N>,
    {
        self.points = Some(PointsOf::<P::Belief, N>::of());
        self
    }

    /// The number of inputs of a plan.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The propagator.
    pub fn propagator(&self) -> &P {
        &self.propagator
    }
}

/// A belief's [`BeliefPoints`] as plain functions, so a planner can explain beliefs of a type
/// that it does not require to implement the trait.
pub(crate) struct PointsOf<B, const N: usize> {
    pub(crate) propagated: fn(&B) -> WeightedPoints<N>,
    pub(crate) evaluated: fn(&B) -> WeightedPoints<N>,
}

impl<B, const N: usize> Clone for PointsOf<B, N> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<B, const N: usize> Copy for PointsOf<B, N> {}

impl<B: BeliefPoints<N>, const N: usize> PointsOf<B, N> {
    fn of() -> Self {
        PointsOf { propagated: B::propagated_points, evaluated: B::evaluated_points }
    }
}

/// Makes a propagator's prior from a belief.
type PriorOf<P, const N: usize> =
    for<'a> fn(&P, BeliefRef<'a, N>) -> Result<Cow<'a, <P as Propagator<N>>::Prior>>;

/// The running form of every planner of this crate: a propagator, its tree search, how its
/// prior is made and how its beliefs show themselves.
pub(crate) struct SearchPlanner<P: Propagator<N>, const N: usize>
where
    P::Prior: ToOwned,
{
    name: &'static str,
    propagator: P,
    search: TreeSearch<P::Belief>,
    prior: PriorOf<P, N>,
    points: Option<PointsOf<P::Belief, N>>,
}

impl<P: Propagator<N>, const N: usize> SearchPlanner<P, N>
where
    P::Prior: ToOwned,
{
    fn new(
        name: &'static str,
        propagator: P,
        search: SearchOptions,
        horizon: usize,
        prior: PriorOf<P, N>,
        points: Option<PointsOf<P::Belief, N>>,
    ) -> Result<Self> {
        propagator.check_horizon(horizon)?;
        let search = TreeSearch::new(SearchOptions { horizon, ..search })?;
        Ok(SearchPlanner { name, propagator, search, prior, points })
    }

    fn explain_from<V: ValueFunction<N, Input = P::Input>>(
        &mut self,
        value: &V,
        inputs: &[P::Input],
        belief: BeliefRef<'_, N>,
        plan: &[usize],
    ) -> Result<Explanation<N>> {
        let Some(points) = self.points else {
            return Err(Error::InvalidParameter {
                name: "explain",
                reason: format!(
                    "the {} planner's beliefs cannot show themselves (PropagatorPlanner::explainable)",
                    self.name
                ),
            });
        };
        let prior_belief = PriorBelief::from_belief(&belief);
        let prior = (self.prior)(&self.propagator, belief)?;
        let (propagated, evaluated) = (points.propagated, points.evaluated);
        let leaf = self.search.options().leaf;
        let mut explanation = crate::leaf::with_leaf!(
            leaf,
            value,
            plan.len(),
            explain_plan_with(&mut self.propagator, value, inputs, &prior, plan, propagated, evaluated)?
        );
        explanation.prior = Some(prior_belief);
        Ok(explanation)
    }
}

impl<P, V, const N: usize> Planner<V, N> for SearchPlanner<P, N>
where
    P: Propagator<N> + Send,
    P::Belief: Send,
    P::Prior: ToOwned,
    V: ValueFunction<N, Input = P::Input>,
{
    fn name(&self) -> &'static str {
        self.name
    }

    fn horizon(&self) -> usize {
        self.search.options().horizon
    }

    fn plan(&mut self, value: &V, inputs: &[V::Input], belief: BeliefRef<'_, N>, seed: u64) -> Result<Plan> {
        self.propagator.reseed(seed);
        let prior = (self.prior)(&self.propagator, belief)?;
        self.search.plan(&mut self.propagator, value, inputs, &prior)
    }

    fn explain(
        &mut self,
        value: &V,
        inputs: &[V::Input],
        belief: BeliefRef<'_, N>,
        plan: &[usize],
    ) -> Result<Explanation<N>> {
        self.explain_from(value, inputs, belief, plan)
    }

    fn reset(&mut self) {
        self.search.reset();
    }
}

/// [`SearchPlanner`] with the root's subtrees searched in parallel.
#[cfg(feature = "parallel")]
pub(crate) struct ParallelSearchPlanner<P: Propagator<N>, const N: usize>(SearchPlanner<P, N>)
where
    P::Prior: ToOwned;

#[cfg(feature = "parallel")]
impl<P, V, const N: usize> Planner<V, N> for ParallelSearchPlanner<P, N>
where
    P: Propagator<N> + Clone + Send,
    P::Prior: ToOwned,
    P::Input: Sync,
    P::Belief: Send + Sync,
    V: ValueFunction<N, Input = P::Input> + Sync,
{
    fn name(&self) -> &'static str {
        self.0.name
    }

    fn horizon(&self) -> usize {
        self.0.search.options().horizon
    }

    fn plan(&mut self, value: &V, inputs: &[V::Input], belief: BeliefRef<'_, N>, seed: u64) -> Result<Plan> {
        let s = &mut self.0;
        s.propagator.reseed(seed);
        let prior = (s.prior)(&s.propagator, belief)?;
        s.search.plan_parallel(&mut s.propagator, value, inputs, &prior)
    }

    fn explain(
        &mut self,
        value: &V,
        inputs: &[V::Input],
        belief: BeliefRef<'_, N>,
        plan: &[usize],
    ) -> Result<Explanation<N>> {
        self.0.explain_from(value, inputs, belief, plan)
    }

    fn reset(&mut self) {
        self.0.search.reset();
    }
}

/// The Dirac-mixture planners' prior: the particle set itself, or `schedule[0]` LCD-optimal
/// samples of a Gaussian belief.
fn mixture_prior<'a, M, const N: usize, const W: usize>(
    propagator: &DiracMixturePropagator<M, Reducer<N>, N, W>,
    belief: BeliefRef<'a, N>,
) -> Result<Cow<'a, DiracMixture<N>>>
where
    M: TransitionModel<N, W>,
{
    match belief {
        BeliefRef::Particles(particles) => Ok(Cow::Borrowed(particles)),
        BeliefRef::Gaussian { mean, covariance } => {
            let count = propagator.schedule().counts().first().copied().unwrap_or(1);
            Ok(Cow::Owned(dirac_mixture::gaussian::sample(&mean, &covariance, count)?))
        }
    }
}

fn gaussian_prior<'a, P: Propagator<N, Prior = Gaussian<N>>, const N: usize>(
    _: &P,
    belief: BeliefRef<'a, N>,
) -> Result<Cow<'a, Gaussian<N>>> {
    Gaussian::from_belief(belief)
}

fn point_prior<'a, P: Propagator<N, Prior = Vector<N>>, const N: usize>(
    _: &P,
    belief: BeliefRef<'a, N>,
) -> Result<Cow<'a, Vector<N>>> {
    Vector::from_belief(belief)
}

fn custom_prior<'a, P, const N: usize>(_: &P, belief: BeliefRef<'a, N>) -> Result<Cow<'a, P::Prior>>
where
    P: Propagator<N>,
    P::Prior: FromBelief<N>,
{
    <P::Prior as FromBelief<N>>::from_belief(belief)
}

/// The running planners of this crate's planner types, one function per type, so that
/// [`PlannerSettings::build`] and [`PlannerSettings::build_parallel`] share them.
trait SearchPlannerOf<M, const N: usize, const W: usize>
where
    M: TransitionModel<N, W>,
{
    type Propagator: Propagator<N, Input = M::Input>;
    fn search_planner(self, model: &M, search: SearchOptions) -> Result<SearchPlanner<Self::Propagator, N>>
    where
        <Self::Propagator as Propagator<N>>::Prior: ToOwned;
}

#[allow(clippy::too_many_arguments)]
fn mixture_planner<M, const N: usize, const W: usize>(
    name: &'static str,
    model: &M,
    schedule: ComponentSchedule,
    noise_components: usize,
    reducer: ReducerOptions,
    tail_points: usize,
    search: SearchOptions,
) -> Result<SearchPlanner<DiracMixturePropagator<M, Reducer<N>, N, W>, N>>
where
    M: TransitionModel<N, W> + Clone,
{
    let horizon = schedule.counts().len();
    let propagator =
        DiracMixturePropagator::new(model.clone(), Reducer::new(reducer)?, schedule, noise_components)?
            .with_gaussian_tail(tail_points)?;
    let points = Some(PointsOf::<crate::MixtureBelief<N>, N>::of());
    SearchPlanner::new(name, propagator, search, horizon, mixture_prior, points)
}

impl<M: TransitionModel<N, W> + Clone, const N: usize, const W: usize> SearchPlannerOf<M, N, W>
    for PdsPlanner
{
    type Propagator = DiracMixturePropagator<M, Reducer<N>, N, W>;
    fn search_planner(self, model: &M, search: SearchOptions) -> Result<SearchPlanner<Self::Propagator, N>> {
        mixture_planner(
            "pds",
            model,
            self.schedule,
            self.noise_components,
            self.reducer,
            self.tail_points,
            search,
        )
    }
}

impl<M: TransitionModel<N, W> + Clone, const N: usize, const W: usize> SearchPlannerOf<M, N, W>
    for ConstantDmPlanner
{
    type Propagator = DiracMixturePropagator<M, Reducer<N>, N, W>;
    fn search_planner(self, model: &M, search: SearchOptions) -> Result<SearchPlanner<Self::Propagator, N>> {
        let schedule = ComponentSchedule::constant(self.components, self.horizon)?;
        mixture_planner("constant-dm", model, schedule, self.noise_components, self.reducer, 1, search)
    }
}

impl<M: TransitionModel<N, W> + Clone, const N: usize, const W: usize> SearchPlannerOf<M, N, W>
    for EkfPlanner
{
    type Propagator = GaussianPropagator<M, N, W>;
    fn search_planner(self, model: &M, search: SearchOptions) -> Result<SearchPlanner<Self::Propagator, N>> {
        let propagator = GaussianPropagator::new(model.clone(), self.mc_samples, 0)?;
        let points = Some(PointsOf::<crate::GaussianBelief<N>, N>::of());
        SearchPlanner::new("ekf", propagator, search, self.horizon, gaussian_prior, points)
    }
}

impl<M: TransitionModel<N, W> + Clone, const N: usize, const W: usize> SearchPlannerOf<M, N, W>
    for DeterministicPlanner
{
    type Propagator = PointPropagator<M, N, W>;
    fn search_planner(self, model: &M, search: SearchOptions) -> Result<SearchPlanner<Self::Propagator, N>> {
        let points = Some(PointsOf::<Vector<N>, N>::of());
        SearchPlanner::new(
            "deterministic",
            PointPropagator::new(model.clone()),
            search,
            self.horizon,
            point_prior,
            points,
        )
    }
}

impl<M, P, const N: usize, const W: usize> SearchPlannerOf<M, N, W> for PropagatorPlanner<P, N>
where
    M: TransitionModel<N, W>,
    P: Propagator<N, Input = M::Input>,
    P::Prior: FromBelief<N>,
{
    type Propagator = P;
    fn search_planner(self, _: &M, search: SearchOptions) -> Result<SearchPlanner<P, N>> {
        SearchPlanner::new("custom", self.propagator, search, self.horizon, custom_prior::<P, N>, self.points)
    }
}

/// `PlannerSettings` (and `ParallelPlannerSettings`) for the planner types of this crate, through their
/// `SearchPlanner`.
macro_rules! search_planner {
    ($ty:ty, [$($generics:tt)*], [$($bounds:tt)*], [$($parallel_bounds:tt)*]) => {
        impl<M, V, $($generics)* const N: usize, const W: usize> PlannerSettings<M, V, N, W> for $ty
        where
            M: TransitionModel<N, W> + Send + 'static,
            V: ValueFunction<N, Input = M::Input>,
            $($bounds)*
        {
            fn horizon(&self) -> usize {
                <$ty>::horizon(self)
            }

            fn build(self, model: &M, search: SearchOptions) -> Result<Box<dyn Planner<V, N>>> {
                Ok(Box::new(self.search_planner(model, search)?))
            }
        }

        #[cfg(feature = "parallel")]
        impl<M, V, $($generics)* const N: usize, const W: usize> ParallelPlannerSettings<M, V, N, W> for $ty
        where
            M: TransitionModel<N, W> + Send + 'static,
            M::Input: Sync,
            V: ValueFunction<N, Input = M::Input> + Sync,
            $($bounds)*
            $($parallel_bounds)*
        {
            fn build_parallel(self, model: &M, search: SearchOptions) -> Result<Box<dyn Planner<V, N>>> {
                Ok(Box::new(ParallelSearchPlanner(self.search_planner(model, search)?)))
            }
        }
    };
}

search_planner!(PdsPlanner, [], [M: Clone,], []);
search_planner!(ConstantDmPlanner, [], [M: Clone,], []);
search_planner!(EkfPlanner, [], [M: Clone,], []);
search_planner!(DeterministicPlanner, [], [M: Clone,], []);
search_planner!(
    PropagatorPlanner<P, N>,
    [P,],
    [P: Propagator<N, Input = M::Input> + Send + 'static, P::Belief: Send, P::Prior: FromBelief<N>,],
    [P: Clone + Send, P::Belief: Send + Sync,]
);

/// A Dirac-mixture planner that plans to look: PDS or constant-DM whose first `K` depths
/// branch on `M` representative measurements of `sensor`
/// ([`crate::branching::BranchingSearch`]): the decision is the first input of a policy whose
/// inputs after each branching depth depend on what is measured there. Made by
/// [`PdsPlanner::with_measurement_branching`] or
/// [`ConstantDmPlanner::with_measurement_branching`].
///
/// ```
/// use nmpc_tree::branching::MeasurementBranching;
/// use nmpc_tree::estimators::{MeasurementModel, MeasurementNoise, Vector};
/// use nmpc_tree::estimators::nalgebra::DVector;
/// use nmpc_tree::{ComponentSchedule, PdsPlanner};
/// #[derive(Clone)]
/// struct Gps;
/// impl MeasurementModel<2> for Gps {
///     fn measurement_dim(&self) -> usize { 2 }
///     fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) { out.copy_from_slice(x.as_slice()); }
///     fn noise(&self) -> MeasurementNoise { MeasurementNoise::from_std_devs(DVector::from_element(2, 0.1)) }
/// }
/// let pds = PdsPlanner::new(ComponentSchedule::new(vec![10, 6, 3, 1])?)?;
/// let looking = pds.with_measurement_branching(Gps, MeasurementBranching::new(2, 3)?)?;
/// assert_eq!((looking.horizon(), looking.branching().depths()), (4, 2));
/// // Branching at the last depth is refused: no input follows the measurement.
/// let short = PdsPlanner::new(ComponentSchedule::new(vec![10, 1])?)?;
/// assert!(short.with_measurement_branching(Gps, MeasurementBranching::new(2, 3)?).is_err());
/// # Ok::<(), nmpc_tree::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct BranchingPlanner<S> {
    name: &'static str,
    schedule: ComponentSchedule,
    noise_components: usize,
    reducer: ReducerOptions,
    tail_points: usize,
    sensor: S,
    branching: crate::branching::MeasurementBranching,
}

impl<S> BranchingPlanner<S> {
    #[allow(clippy::too_many_arguments)]
    fn new(
        name: &'static str,
        schedule: ComponentSchedule,
        noise_components: usize,
        reducer: ReducerOptions,
        tail_points: usize,
        sensor: S,
        branching: crate::branching::MeasurementBranching,
    ) -> Result<Self> {
        branching.check_horizon(schedule.counts().len())?;
        Ok(Self { name, schedule, noise_components, reducer, tail_points, sensor, branching })
    }

    /// The number of inputs of a plan (the schedule's length).
    pub fn horizon(&self) -> usize {
        self.schedule.counts().len()
    }

    /// The component schedule.
    pub fn schedule(&self) -> &ComponentSchedule {
        &self.schedule
    }

    /// The branching settings.
    pub fn branching(&self) -> crate::branching::MeasurementBranching {
        self.branching
    }

    /// The sensor whose measurements the search branches on.
    pub fn sensor(&self) -> &S {
        &self.sensor
    }
}

impl PdsPlanner {
    /// PDS that plans to look: the same schedule, `L_w` and reducer, with the first
    /// `branching.depths()` depths branching on `branching.measurements()` measurements of
    /// `sensor` (give it the controller's sensor, or a model of it).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`branching.depths`) when no input follows the last branching
    /// depth (`K >= H`).
    pub fn with_measurement_branching<S>(
        self,
        sensor: S,
        branching: crate::branching::MeasurementBranching,
    ) -> Result<BranchingPlanner<S>> {
        let (schedule, reducer) = (self.schedule, self.reducer);
        BranchingPlanner::new(
            "pds",
            schedule,
            self.noise_components,
            reducer,
            self.tail_points,
            sensor,
            branching,
        )
    }
}

impl ConstantDmPlanner {
    /// Constant-DM NMPC that plans to look (see [`PdsPlanner::with_measurement_branching`]).
    ///
    /// # Errors
    /// As [`PdsPlanner::with_measurement_branching`].
    pub fn with_measurement_branching<S>(
        self,
        sensor: S,
        branching: crate::branching::MeasurementBranching,
    ) -> Result<BranchingPlanner<S>> {
        let schedule = ComponentSchedule::constant(self.components, self.horizon)?;
        BranchingPlanner::new(
            "constant-dm",
            schedule,
            self.noise_components,
            self.reducer,
            1,
            sensor,
            branching,
        )
    }
}

/// The running [`BranchingPlanner`].
struct BranchingSearchPlanner<M, S, const N: usize, const W: usize>
where
    M: TransitionModel<N, W>,
{
    name: &'static str,
    propagator: DiracMixturePropagator<M, Reducer<N>, N, W>,
    sensor: S,
    search: crate::branching::BranchingSearch<crate::MixtureBelief<N>>,
}

impl<M, V, S, const N: usize, const W: usize> PlannerSettings<M, V, N, W> for BranchingPlanner<S>
where
    M: TransitionModel<N, W> + Clone + Send + 'static,
    V: ValueFunction<N, Input = M::Input>,
    S: estimators::MeasurementModel<N> + Send + 'static,
{
    fn horizon(&self) -> usize {
        BranchingPlanner::horizon(self)
    }

    fn build(self, model: &M, search: SearchOptions) -> Result<Box<dyn Planner<V, N>>> {
        let horizon = self.horizon();
        let propagator = DiracMixturePropagator::new(
            model.clone(),
            Reducer::new(self.reducer)?,
            self.schedule,
            self.noise_components,
        )?
        .with_gaussian_tail(self.tail_points)?;
        propagator.check_horizon(horizon)?;
        let search =
            crate::branching::BranchingSearch::new(SearchOptions { horizon, ..search }, self.branching)?;
        Ok(Box::new(BranchingSearchPlanner { name: self.name, propagator, sensor: self.sensor, search }))
    }
}

impl<M, V, S, const N: usize, const W: usize> Planner<V, N> for BranchingSearchPlanner<M, S, N, W>
where
    M: TransitionModel<N, W> + Send,
    V: ValueFunction<N, Input = M::Input>,
    S: estimators::MeasurementModel<N> + Send,
{
    fn name(&self) -> &'static str {
        self.name
    }

    fn horizon(&self) -> usize {
        self.search.options().horizon
    }

    fn plan(&mut self, value: &V, inputs: &[V::Input], belief: BeliefRef<'_, N>, _seed: u64) -> Result<Plan> {
        let prior = mixture_prior(&self.propagator, belief)?;
        self.search.plan(&mut self.propagator, &self.sensor, value, inputs, &prior)
    }

    /// The plan's path through the most probable branches, every branching depth's branches
    /// and every first input's exact value ([`crate::branching::BranchingSearch::explain`]).
    fn explain(
        &mut self,
        value: &V,
        inputs: &[V::Input],
        belief: BeliefRef<'_, N>,
        plan: &[usize],
    ) -> Result<Explanation<N>> {
        let prior_belief = PriorBelief::from_belief(&belief);
        let prior = mixture_prior(&self.propagator, belief)?;
        let mut explanation =
            self.search.explain(&mut self.propagator, &self.sensor, value, inputs, &prior, plan)?;
        explanation.prior = Some(prior_belief);
        Ok(explanation)
    }

    fn reset(&mut self) {}
}
