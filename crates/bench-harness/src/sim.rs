//! One closed-loop Monte-Carlo run: the truth simulation around an `nmpc_tree::Controller`
//! (the project's docs/architecture.md, "one closed-loop step").
//!
//! ```text
//! truth x_k --(sensor + v_k, truth RNG)--> z_k --> controller.observe (PF or EKF update)
//! controller.decide_with(value anchored at the estimate's progress) --> u*_k   [timed: decision]
//! x_{k+1} = a(x_k, u*_k, w_k) (truth RNG); stop on a collision of the motion segment;
//! accumulate the true stage value g(x_{k+1}); stop when the sum reaches the budget or at
//! max_steps; controller.apply(u*_k) (estimator prediction)
//! ```
//! The controller owns the planner stream (filter resampling and prediction noise, Monte-Carlo
//! samples), seeded per run from (seed, method, run); this module keeps only the truth stream,
//! and the planner's path tracker follows the *estimate*, never the truth.

use estimators::{Estimator, ExtendedKalmanFilter, MeasurementModel, ParticleFilter, ParticleFilterOptions};
use nmpc_tree::Controller;
use rand_xoshiro::Xoshiro256PlusPlus;
use robot_walker::Scenario;
use robot_walker::geometry::Point;
use robot_walker::model::{RangeSensor, WalkerTransition};
use robot_walker::value::WalkerValue;

use crate::config::{Method, MethodSettings};
use crate::records::{RunRecord, StopReason};
use crate::replay::ReplayStep;
use crate::seeds::RunSeeds;
pub use crate::system::RunError;
use crate::system::{DecisionObserver, closed_loop};
use crate::systems::walker::{Walker, value_at};

/// How the truth simulation decides that the robot collided (the planners' own rule is the
/// scenario's `value.collision_check`, robot-walker's `CollisionCheck`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum TruthCollision {
    /// The motion segment of a step meets an obstacle (no tunnelling, no corner cutting): the
    /// issue's definition and the default.
    #[default]
    Segment,
    /// The pose reached by a step lies inside an obstacle: the rule of the paper's value
    /// function g, the one the planners see. A diagnostic: the difference to `segment` counts
    /// the collisions that no pose-based planner can anticipate.
    Pose,
}

/// Everything a run needs besides its identity.
#[derive(Debug, Clone, Copy)]
pub struct RunSetup<'a> {
    /// The validated scenario.
    pub scenario: &'a Scenario,
    /// Controller settings.
    pub controllers: &'a MethodSettings,
    /// Particle count of the particle filter.
    pub particles: usize,
    /// Base seed.
    pub seed: u64,
    /// Collision rule of the truth simulation.
    pub collision: TruthCollision,
    /// Anytime budget of every decision: node expansions (`None`: the exact search).
    pub max_expansions: Option<u64>,
    /// Anytime budget of every decision in real time (`None`: none).
    pub deadline: Option<std::time::Duration>,
}

/// The robot's closed-loop controller with estimator `E`.
pub type WalkerController<'a, E> = Controller<WalkerTransition, RangeSensor, WalkerValue<'a>, E, 3, 3>;

/// The controller of `method` over `setup`'s scenario, with the planner stream `rng` and the
/// estimator `make` draws from it (the initial particles of a particle filter).
fn controller<'a, E, F>(
    setup: &RunSetup<'a>,
    method: Method,
    rng: Xoshiro256PlusPlus,
    make: F,
    parallel: bool,
) -> Result<WalkerController<'a, E>, RunError>
where
    E: Estimator<3>,
    F: FnOnce(&mut Xoshiro256PlusPlus) -> estimators::Result<E> + 'static,
{
    let scenario = setup.scenario;
    Ok(Controller::builder(
        scenario.transition().clone(),
        scenario.sensor().clone(),
        scenario.value_function(),
    )
    .inputs(scenario.inputs().to_vec())
    .planner(setup.controllers.planner(method)?)
    .parallel(parallel)
    .rng(rng)
    .max_expansions(setup.max_expansions)
    .deadline(setup.deadline)
    .estimator_with(make)
    .build()?)
}

/// The particle filter every method but `ekf` estimates with: `particles` particles drawn from
/// the scenario's initial Gaussian.
fn particle_filter(
    scenario: &Scenario,
    particles: usize,
) -> impl FnOnce(&mut Xoshiro256PlusPlus) -> estimators::Result<ParticleFilter<3>> + 'static {
    let (mean, covariance) = (scenario.initial_mean(), scenario.initial_covariance());
    move |rng| {
        ParticleFilter::from_gaussian(mean, covariance, particles, ParticleFilterOptions::default(), rng)
    }
}

/// The EKF of `ekf`, at the scenario's initial Gaussian.
fn kalman_filter(
    scenario: &Scenario,
) -> impl FnOnce(&mut Xoshiro256PlusPlus) -> estimators::Result<ExtendedKalmanFilter<3>> + 'static {
    let (mean, covariance) = (scenario.initial_mean(), scenario.initial_covariance());
    move |_| ExtendedKalmanFilter::new(mean, covariance)
}

/// Runs one closed loop: `method`, run index `run`, fingerprint `config` (stored in the record).
///
/// # Errors
/// [`RunError`] if the estimator, the reducer or the search fails.
pub fn simulate(setup: &RunSetup<'_>, method: Method, run: u64, config: &str) -> Result<RunRecord, RunError> {
    simulate_inner(setup, method, run, config, None)
}

/// [`simulate`] recording every decision (`compare --record`): the run's record (identical to
/// [`simulate`]'s apart from the timings) and one [`ReplayStep`] per decision. Each decision is
/// explained after it was timed, so `decision_ms` does not include the explanation.
///
/// # Errors
/// As [`simulate`].
pub fn simulate_recorded(
    setup: &RunSetup<'_>,
    method: Method,
    run: u64,
    config: &str,
) -> Result<(RunRecord, Vec<ReplayStep>), RunError> {
    let mut steps = Vec::new();
    let record = simulate_inner(setup, method, run, config, Some(&mut steps))?;
    Ok((record, steps))
}

fn simulate_inner(
    setup: &RunSetup<'_>,
    method: Method,
    run: u64,
    config: &str,
    recorder: Option<&mut Vec<ReplayStep>>,
) -> Result<RunRecord, RunError> {
    let scenario = setup.scenario;
    let walker = Walker::new(scenario, setup.collision)?;
    let seeds = RunSeeds::derive(setup.seed, method, run);
    let mut truth_rng = seeds.truth_rng();
    let mut recording = Recorder(recorder);
    let (trajectory, walk) = match method {
        Method::Ekf => {
            let mut c = controller(setup, method, seeds.planner_rng(), kalman_filter(scenario), false)?;
            closed_loop(&walker, &mut c, &mut truth_rng, &mut recording)?
        }
        Method::Pds | Method::Det | Method::Dm => {
            let pf = particle_filter(scenario, setup.particles);
            let mut c = controller(setup, method, seeds.planner_rng(), pf, false)?;
            closed_loop(&walker, &mut c, &mut truth_rng, &mut recording)?
        }
    };
    let stop = match trajectory.stop {
        "collision" => StopReason::Collision,
        "budget" => StopReason::Budget,
        _ => StopReason::MaxSteps,
    };
    Ok(RunRecord {
        method,
        run,
        seed: setup.seed,
        truth_seed: seeds.truth,
        planner_seed: seeds.planner,
        config: config.to_string(),
        steps: trajectory.steps(),
        distance_mm: walk.distance_mm(),
        collided: walk.collision_at.is_some(),
        collision_at: walk.collision_at,
        collision_obstacle: walk.collision_obstacle,
        collision_motion_end: walk.collision_motion_end,
        stop,
        cumulative_value: walk.cumulative_value,
        decision_cpu_ms: trajectory.decision_cpu_ms,
        decision_ms: trajectory.decision_ms,
        decision_expansions: trajectory.decision_expansions,
        incomplete_decisions: trajectory.incomplete_decisions,
        truth: trajectory.truth,
        estimate: trajectory.estimate,
    })
}

/// Records every decision with its explanation into a replay (when there is one to fill).
struct Recorder<'r>(Option<&'r mut Vec<ReplayStep>>);

impl<I> DecisionObserver<I, 3> for Recorder<'_> {
    fn decided(
        &mut self,
        decision: &nmpc_tree::Decision<I>,
        decision_ms: f64,
        explain: &mut dyn FnMut() -> nmpc_tree::Result<nmpc_tree::Explanation<3>>,
    ) -> nmpc_tree::Result<()> {
        if let Some(steps) = self.0.as_deref_mut() {
            let explanation = explain()?;
            steps.push(ReplayStep::new(steps.len(), decision, &explanation, decision_ms));
        }
        Ok(())
    }
}

/// A method's controller with either estimator.
enum AnyController<'a> {
    Particles(WalkerController<'a, ParticleFilter<3>>),
    Gaussian(WalkerController<'a, ExtendedKalmanFilter<3>>),
}

/// One method's controller with its estimator at the scenario start, after the first
/// measurement (noise-free, at the start pose): what the decision benchmark times.
pub struct StartDecision<'a> {
    scenario: &'a Scenario,
    controller: AnyController<'a>,
    progress: f64,
}

impl<'a> StartDecision<'a> {
    /// Builds the estimator (PF with `setup.particles`, or the EKF) and the controller of
    /// `method` (searching the root's subtrees in parallel on the current rayon pool if
    /// `parallel`: the same decisions), and applies one noise-free measurement at the start
    /// pose.
    ///
    /// # Errors
    /// As [`simulate`].
    pub fn new(setup: &RunSetup<'a>, method: Method, parallel: bool) -> Result<Self, RunError> {
        let scenario = setup.scenario;
        let rng = RunSeeds::derive(setup.seed, method, 0).planner_rng();
        let z = scenario.sensor().measure(&scenario.start());
        let (controller, est) = match method {
            Method::Ekf => {
                let mut c = controller(setup, method, rng, kalman_filter(scenario), parallel)?;
                c.observe(&z)?;
                let est = c.estimator().mean();
                (AnyController::Gaussian(c), est)
            }
            Method::Pds | Method::Det | Method::Dm => {
                let mut c =
                    controller(setup, method, rng, particle_filter(scenario, setup.particles), parallel)?;
                c.observe(&z)?;
                let est = c.estimator().mean();
                (AnyController::Particles(c), est)
            }
        };
        let progress = scenario.path_tracker().update(scenario.path(), Point::new(est[0], est[1])).progress;
        Ok(StartDecision { scenario, controller, progress })
    }

    /// The particle-filter posterior (None for the EKF method), e.g. to time the PF -> DM
    /// reduction on its own.
    pub fn particles(&self) -> Option<&estimators::DiracMixture<3>> {
        match &self.controller {
            AnyController::Particles(c) => Some(c.estimator().mixture()),
            AnyController::Gaussian(_) => None,
        }
    }

    /// One decision from scratch (the planner stream restarted from seed 7 and the warm start
    /// cleared first): conversion of the belief to the controller's representation plus the
    /// tree search. Returns the input index.
    ///
    /// # Errors
    /// As [`simulate`].
    pub fn decide(&mut self) -> Result<usize, RunError> {
        fn one<'a, E: Estimator<3>>(
            c: &mut WalkerController<'a, E>,
            scenario: &'a Scenario,
            progress: f64,
        ) -> Result<usize, RunError> {
            c.reseed(7);
            let value = value_at(scenario, progress, c.horizon());
            Ok(c.decide_with(&value)?.index)
        }
        match &mut self.controller {
            AnyController::Particles(c) => one(c, self.scenario, self.progress),
            AnyController::Gaussian(c) => one(c, self.scenario, self.progress),
        }
    }
}
