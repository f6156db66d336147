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

use std::time::Instant;

use estimators::{Estimator, ExtendedKalmanFilter, GaussianSampler, ParticleFilter, ParticleFilterOptions};
use estimators::{MeasurementModel, TransitionModel};
use nmpc_tree::Controller;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use robot_walker::Scenario;
use robot_walker::geometry::Point;
use robot_walker::model::{RangeSensor, WalkerTransition};
use robot_walker::path::PathTracker;
use robot_walker::value::{PathSearch, State, WalkerValue};

use crate::config::{Method, MethodSettings};
use crate::records::{RunRecord, StopReason};
use crate::replay::ReplayStep;
use crate::seeds::RunSeeds;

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

/// What can go wrong inside a run (converted into [`crate::HarnessError::RunFailed`]).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The truth simulation's noise description is invalid.
    #[error("truth simulation: {0}")]
    Estimator(#[from] estimators::Error),
    /// The controller (estimator, planner or search) failed.
    #[error("controller: {0}")]
    Controller(#[from] nmpc_tree::Error),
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

/// The planner's value function for one decision: the scenario's, with the path search
/// anchored at the estimate's progress `progress` (a window that covers the horizon).
fn value_at<'a>(scenario: &'a Scenario, progress: f64, horizon: usize) -> WalkerValue<'a> {
    let step = scenario.inputs().iter().map(|u| u.step.abs()).fold(0.0, f64::max);
    let window = PathSearch::Window {
        from: progress - PathTracker::DEFAULT_WINDOW,
        to: progress + PathTracker::DEFAULT_WINDOW + step * horizon as f64,
    };
    scenario.value_function().with_search(window)
}

/// CPU-time clock of the calling thread (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`, ns
/// resolution; `None` where unsupported). `/proc/thread-self/schedstat`, used before, advances
/// only at scheduler ticks (4 ms here), which made short decisions read as 0 ms.
fn thread_cpu_clock() -> Option<cpu_time::ThreadTime> {
    cpu_time::ThreadTime::try_now().ok()
}

fn pose(x: &State) -> [f64; 3] {
    [x[0], x[1], x[2]]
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
    let seeds = RunSeeds::derive(setup.seed, method, run);
    let truth = Truth::new(scenario, seeds.truth_rng())?;
    match method {
        Method::Ekf => {
            let c = controller(setup, method, seeds.planner_rng(), kalman_filter(scenario), false)?;
            closed_loop(setup, method, run, config, seeds, truth, c, recorder)
        }
        Method::Pds | Method::Det | Method::Dm => {
            let c = controller(
                setup,
                method,
                seeds.planner_rng(),
                particle_filter(scenario, setup.particles),
                false,
            )?;
            closed_loop(setup, method, run, config, seeds, truth, c, recorder)
        }
    }
}

/// The truth side of a run: its own random stream, the true pose and the process noise.
struct Truth {
    rng: Xoshiro256PlusPlus,
    process_noise: GaussianSampler<3>,
    x: State,
}

impl Truth {
    /// The initial pose is drawn from the initial belief (the filters start from that belief,
    /// so it is the correct prior of the truth).
    fn new(scenario: &Scenario, mut rng: Xoshiro256PlusPlus) -> Result<Self, RunError> {
        let initial = GaussianSampler::new(scenario.initial_mean(), scenario.initial_covariance())?;
        let process_noise = GaussianSampler::process_noise(scenario.transition())?;
        let x = initial.sample(&mut rng);
        Ok(Truth { rng, process_noise, x })
    }
}

#[allow(clippy::too_many_arguments)]
fn closed_loop<'a, E: Estimator<3>>(
    setup: &RunSetup<'a>,
    method: Method,
    run: u64,
    config: &str,
    seeds: RunSeeds,
    mut truth_side: Truth,
    mut controller: WalkerController<'a, E>,
    mut recorder: Option<&mut Vec<ReplayStep>>,
) -> Result<RunRecord, RunError> {
    let scenario = setup.scenario;
    let params = *scenario.value_params();
    let transition = scenario.transition();
    let sensor = scenario.sensor();
    let path = scenario.path();
    let world = scenario.world();
    let measurement_std = sensor.noise_std();
    let truth_rng = &mut truth_side.rng;
    let mut x = truth_side.x;

    let mut truth_tracker = scenario.path_tracker();
    let start_progress = truth_tracker.update(path, Point::new(x[0], x[1])).progress;
    let mut planner_tracker = scenario.path_tracker();

    let mut truth = vec![pose(&x)];
    let mut estimate = Vec::new();
    let mut decision_ms = Vec::new();
    let mut cumulative = 0.0;
    let mut collision_at = None;
    let mut collision_obstacle = None;
    let mut collision_motion_end = None;
    let mut decision_cpu_ms = Vec::new();
    let mut decision_expansions = Vec::new();
    let mut incomplete_decisions = 0;
    let mut stop = StopReason::MaxSteps;
    let budget_reached = |v: f64| v <= params.budget + 1e-9 * params.budget.abs().max(1.0);

    for _step in 0..params.max_steps {
        // Measurement of the true pose (truth stream: one normal per landmark, every step).
        let mut z = sensor.measure(&x);
        for zi in z.iter_mut() {
            let v: f64 = StandardNormal.sample(truth_rng);
            *zi += measurement_std * v;
        }
        controller.observe(&z)?;
        let est = controller.estimator().mean();
        estimate.push(pose(&est));
        let progress = planner_tracker.update(path, Point::new(est[0], est[1])).progress;

        let cpu0 = thread_cpu_clock();
        let t0 = Instant::now();
        let value = value_at(scenario, progress, controller.horizon());
        let decision = controller.decide_with(&value)?;
        let u = decision.input;
        decision_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        if let Some(elapsed) = cpu0.and_then(|c| c.try_elapsed().ok()) {
            decision_cpu_ms.push(elapsed.as_secs_f64() * 1e3);
        }
        decision_expansions.push(decision.stats.nodes_expanded);
        incomplete_decisions += usize::from(!decision.complete);
        if let Some(steps) = recorder.as_deref_mut() {
            let explanation = controller.explain_with(&value, &decision)?;
            let ms = decision_ms.last().copied().unwrap_or_default();
            steps.push(ReplayStep::new(steps.len(), &decision, &explanation, ms));
        }

        // True motion (truth stream: one process-noise draw every step).
        let w = truth_side.process_noise.sample(truth_rng);
        let next = transition.transition(&x, &u, &w);
        let hit = match setup.collision {
            TruthCollision::Segment => scenario.motion_hit(&x, &next),
            TruthCollision::Pose => world
                .obstacle_at(Point::new(next[0], next[1]))
                .map(|obstacle| robot_walker::geometry::SegmentHit { obstacle, fraction: 1.0 }),
        };
        if let Some(hit) = hit {
            let contact = x + (next - x) * hit.fraction;
            collision_at = Some([contact[0], contact[1]]);
            collision_obstacle = Some(hit.obstacle);
            collision_motion_end = Some([next[0], next[1]]);
            truth.push(pose(&contact));
            truth_tracker.update(path, Point::new(contact[0], contact[1]));
            cumulative += params.collision_value;
            stop = StopReason::Collision;
            break;
        }
        x = next;
        truth.push(pose(&x));
        let position = Point::new(x[0], x[1]);
        let projection = truth_tracker.update(path, position);
        cumulative += params.value_from_projection(x[2], world.is_in_obstacle(position), &projection);
        if budget_reached(cumulative) {
            stop = StopReason::Budget;
            break;
        }
        controller.apply(&u)?;
    }

    Ok(RunRecord {
        method,
        run,
        seed: setup.seed,
        truth_seed: seeds.truth,
        planner_seed: seeds.planner,
        config: config.to_string(),
        steps: decision_ms.len(),
        distance_mm: truth_tracker.progress() - start_progress,
        collided: collision_at.is_some(),
        collision_at,
        collision_obstacle,
        collision_motion_end,
        stop,
        cumulative_value: cumulative,
        decision_cpu_ms: if decision_cpu_ms.len() == decision_ms.len() {
            decision_cpu_ms
        } else {
            Vec::new()
        },
        decision_ms,
        decision_expansions,
        incomplete_decisions,
        truth,
        estimate,
    })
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
