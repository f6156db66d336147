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

use std::fmt;
use std::time::{Duration, Instant};

use estimators::nalgebra::DVector;
use estimators::{
    Estimator, ExtendedKalmanFilter, MeasurementModel, ParticleFilter, TransitionModel, Xoshiro256PlusPlus,
};
use rand::{Rng, SeedableRng};

use crate::planner::{Planner, PlannerSettings};
use crate::{Error, Result, SearchOptions, SearchStats, ValueFunction};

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

/// The closed loop of stochastic NMPC as one object: an estimator (`E`: the particle filter,
/// the EKF, or the user's own [`Estimator`]), a [`PlannerSettings`] built for the model, the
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
///     .planner(PdsPlanner::new(ComponentSchedule::new(vec![10, 6, 1, 1])?)?)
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
pub struct Controller<M, S, V, E, const N: usize, const W: usize>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
{
    model: M,
    sensor: S,
    value: V,
    inputs: Vec<M::Input>,
    estimator: E,
    planner: Box<dyn Planner<V, N>>,
    rng: Xoshiro256PlusPlus,
}

/// A [`Controller`] estimating with the [`ParticleFilter`].
pub type ParticleController<M, S, V, const N: usize, const W: usize> =
    Controller<M, S, V, ParticleFilter<N>, N, W>;

/// A [`Controller`] estimating with the [`ExtendedKalmanFilter`].
pub type EkfController<M, S, V, const N: usize, const W: usize> =
    Controller<M, S, V, ExtendedKalmanFilter<N>, N, W>;

impl<M, S, V, E, const N: usize, const W: usize> fmt::Debug for Controller<M, S, V, E, N, W>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
{
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Controller")
            .field("planner", &self.planner.name())
            .field("horizon", &self.planner.horizon())
            .field("inputs", &self.inputs.len())
            .finish_non_exhaustive()
    }
}

/// Makes an estimator from the planner stream.
type MakeEstimator<E> = Box<dyn FnOnce(&mut Xoshiro256PlusPlus) -> estimators::Result<E>>;

/// Builds a planner for a model: [`PlannerSettings::build`], or the parallel build chosen by
/// [`ControllerBuilder::parallel`].
type BuildPlanner<P, M, V, const N: usize> = fn(P, &M, SearchOptions) -> Result<Box<dyn Planner<V, N>>>;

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

/// Not a planner: the planner slot of a [`ControllerBuilder`] before
/// [`planner`](ControllerBuilder::planner) fills it.
#[derive(Debug, Clone, Copy)]
pub struct NoPlanner;

/// Builds a [`Controller`] with validated settings: [`Controller::builder`]. Its type
/// parameters are the controller's, then the planner's settings type `P`.
pub struct ControllerBuilder<M, S, V, E, const N: usize, const W: usize, P>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
{
    model: M,
    sensor: S,
    value: V,
    inputs: Vec<M::Input>,
    planner: Option<(P, BuildPlanner<P, M, V, N>)>,
    estimator: Option<EstimatorSource<E>>,
    rng: Xoshiro256PlusPlus,
    search: SearchOptions,
}

impl<M, S, V, const N: usize, const W: usize> Controller<M, S, V, NoEstimator, N, W>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
{
    /// Starts a controller for the system `model` (dynamics) and `sensor` (measurements),
    /// maximising `value`. Then give the input set, a planner and an estimator; the planner
    /// stream defaults to seed 0.
    #[allow(clippy::new_ret_no_self)]
    pub fn builder(
        model: M,
        sensor: S,
        value: V,
    ) -> ControllerBuilder<M, S, V, NoEstimator, N, W, NoPlanner> {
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

impl<M, S, V, E, const N: usize, const W: usize> ControllerBuilder<M, S, V, E, N, W, NoPlanner>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
{
    /// The planner: [`PdsPlanner`](crate::PdsPlanner), [`ConstantDmPlanner`](crate::ConstantDmPlanner),
    /// [`EkfPlanner`](crate::EkfPlanner), [`DeterministicPlanner`](crate::DeterministicPlanner),
    /// a [`PropagatorPlanner`](crate::PropagatorPlanner) over a propagator of your own, or any
    /// other [`PlannerSettings`].
    pub fn planner<P: PlannerSettings<M, V, N, W>>(
        self,
        planner: P,
    ) -> ControllerBuilder<M, S, V, E, N, W, P> {
        ControllerBuilder {
            model: self.model,
            sensor: self.sensor,
            value: self.value,
            inputs: self.inputs,
            planner: Some((planner, P::build)),
            estimator: self.estimator,
            rng: self.rng,
            search: self.search,
        }
    }
}

#[cfg(feature = "parallel")]
impl<M, S, V, E, const N: usize, const W: usize, P> ControllerBuilder<M, S, V, E, N, W, P>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
    P: crate::ParallelPlannerSettings<M, V, N, W>,
{
    /// Searches the root's subtrees in parallel (rayon, feature `parallel`; after
    /// [`planner`](Self::planner)): the same decisions (plan and value bit for bit; the
    /// statistics differ), in less wall-clock time where the subtrees are large.
    pub fn parallel(mut self, on: bool) -> Self {
        if let Some((_, build)) = self.planner.as_mut() {
            *build = if on { P::build_parallel } else { P::build };
        }
        self
    }
}

impl<M, S, V, E, const N: usize, const W: usize, P> ControllerBuilder<M, S, V, E, N, W, P>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
{
    /// The finite input set `U` (at least one input).
    pub fn inputs(mut self, inputs: Vec<M::Input>) -> Self {
        self.inputs = inputs;
        self
    }

    /// The estimator, ready made.
    pub fn estimator<E2>(self, estimator: E2) -> ControllerBuilder<M, S, V, E2, N, W, P> {
        self.with_estimator(EstimatorSource::Ready(estimator))
    }

    /// The estimator, made at [`build`](Self::build) from the controller's planner stream
    /// (after seeding), e.g. a particle filter whose initial particles are drawn from it.
    pub fn estimator_with<E2, F>(self, make: F) -> ControllerBuilder<M, S, V, E2, N, W, P>
    where
        F: FnOnce(&mut Xoshiro256PlusPlus) -> estimators::Result<E2> + 'static,
    {
        self.with_estimator(EstimatorSource::Make(Box::new(make)))
    }

    fn with_estimator<E2>(self, source: EstimatorSource<E2>) -> ControllerBuilder<M, S, V, E2, N, W, P> {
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

    /// What the search's leaves are worth ([`SearchOptions::leaf`]): the terminal value (the
    /// default) or the value function's value-to-go estimate ([`crate::leaf`]).
    pub fn leaf(mut self, leaf: crate::Leaf) -> Self {
        self.search.leaf = leaf;
        self
    }
}

impl<M, S, V, E, const N: usize, const W: usize, P> ControllerBuilder<M, S, V, E, N, W, P>
where
    M: TransitionModel<N, W>,
    S: MeasurementModel<N>,
    V: ValueFunction<N, Input = M::Input>,
    E: Estimator<N>,
{
    /// The controller.
    ///
    /// # Errors
    /// [`Error::EmptyInputSet`]; [`Error::Missing`] without a planner or an estimator;
    /// the planner's own settings errors for the model (e.g. its process noise);
    /// [`Error::Estimator`] if making the estimator fails.
    pub fn build(self) -> Result<Controller<M, S, V, E, N, W>> {
        let mut rng = self.rng;
        if self.inputs.is_empty() {
            return Err(Error::EmptyInputSet);
        }
        let (planner, build) = self.planner.ok_or(Error::Missing { what: "a planner", call: "planner" })?;
        let planner = build(planner, &self.model, self.search)?;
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
            planner,
            rng,
        })
    }
}

impl<M, S, V, E, const N: usize, const W: usize> Controller<M, S, V, E, N, W>
where
    M: TransitionModel<N, W>,
    S: MeasurementModel<N>,
    V: ValueFunction<N, Input = M::Input>,
    E: Estimator<N>,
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
        let plan = self.planner.plan(&self.value, &self.inputs, self.estimator.belief(), seed)?;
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
        let plan = self.planner.plan(value, &self.inputs, self.estimator.belief(), seed)?;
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
    /// first input ([`explain_plan`](crate::explain::explain_plan)). Call it right after
    /// [`decide`](Self::decide), before [`apply`](Self::apply), so the estimator still holds
    /// the belief the decision was made from. It draws nothing from the planner stream and
    /// leaves later decisions unchanged; it costs about one more search.
    ///
    /// # Errors
    /// As [`decide`](Self::decide); [`Error::InvalidParameter`] (`explain`) for a planner
    /// that cannot explain itself (a [`PropagatorPlanner`](crate::PropagatorPlanner) not made
    /// [`explainable`](crate::PropagatorPlanner::explainable)).
    pub fn explain(&mut self, decision: &Decision<M::Input>) -> Result<crate::Explanation<N>> {
        let belief = self.estimator.belief();
        self.planner.explain(&self.value, &self.inputs, belief, &decision.plan)
    }

    /// [`explain`](Self::explain) for a decision made by [`decide_with`](Self::decide_with)
    /// with the value function `value`.
    ///
    /// # Errors
    /// As [`explain`](Self::explain).
    pub fn explain_with(
        &mut self,
        value: &V,
        decision: &Decision<M::Input>,
    ) -> Result<crate::Explanation<N>> {
        let belief = self.estimator.belief();
        self.planner.explain(value, &self.inputs, belief, &decision.plan)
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

impl<M, S, V, E, const N: usize, const W: usize> Controller<M, S, V, E, N, W>
where
    M: TransitionModel<N, W>,
    V: ValueFunction<N, Input = M::Input>,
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
        self.planner.horizon()
    }

    /// What kind of planner plans (`"pds"`, `"ekf"`, ...: [`Planner::name`]).
    pub fn planner_name(&self) -> &'static str {
        self.planner.name()
    }

    /// Restarts the planner stream from `seed` and forgets the previous plan (the estimator is
    /// left as it is).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        self.planner.reset();
    }

    /// Forgets the previous plan (the warm start's incumbent), e.g. when a new run starts.
    pub fn reset(&mut self) {
        self.planner.reset();
    }
}
