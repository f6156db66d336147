//! One closed-loop Monte-Carlo run (DESIGN.md, "data flow of one closed-loop step").
//!
//! ```text
//! truth x_k --(sensor + v_k, truth RNG)--> z_k --> estimator.update (PF or EKF)
//! belief --> controller representation --> tree search --> u*_k           [timed: decision]
//! x_{k+1} = a(x_k, u*_k, w_k) (truth RNG); stop on a collision of the motion segment;
//! accumulate the true stage value g(x_{k+1}); stop when the sum reaches the budget or at
//! max_steps; estimator.predict(u*_k)
//! ```
//! The planner side (filter resampling and prediction noise, Monte-Carlo samples) draws only
//! from the planner stream, and the planner's path tracker follows the *estimate*, never the
//! truth.

use std::time::Instant;

use dm_reduce::Reducer;
use estimators::nalgebra::DVector;
use estimators::{
    Estimator, ExtendedKalmanFilter, GaussianSampler, MeasurementModel, ParticleFilter,
    ParticleFilterOptions, TransitionModel,
};
use nmpc_tree::{
    ComponentSchedule, DiracMixturePropagator, Gaussian, GaussianBelief, GaussianPropagator, MixtureBelief,
    PointPropagator, Propagator, SearchOptions, TreeSearch,
};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use robot_walker::Scenario;
use robot_walker::geometry::Point;
use robot_walker::model::{WalkerInput, WalkerTransition};
use robot_walker::path::PathTracker;
use robot_walker::value::{PathSearch, State};

use crate::config::{ControllersConfig, Method};
use crate::records::{RunRecord, StopReason};
use crate::seeds::RunSeeds;

/// How the truth simulation decides that the robot collided.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum CollisionCheck {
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
    pub controllers: &'a ControllersConfig,
    /// Particle count of the particle filter.
    pub particles: usize,
    /// Base seed.
    pub seed: u64,
    /// Collision rule of the truth simulation.
    pub collision: CollisionCheck,
}

/// What can go wrong inside a run (converted into [`crate::HarnessError::RunFailed`]).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The estimator failed.
    #[error("estimator: {0}")]
    Estimator(#[from] estimators::Error),
    /// The tree search or a propagator failed.
    #[error("controller: {0}")]
    Controller(#[from] nmpc_tree::Error),
    /// A reduction failed.
    #[error("reduction: {0}")]
    Reduce(#[from] dm_reduce::Error),
    /// A Dirac-mixture operation failed.
    #[error("mixture: {0}")]
    Mixture(#[from] dirac_mixture::Error),
    /// The method cannot run with the crates of this build.
    #[error("{0}")]
    Unsupported(String),
}

/// The state estimator of a run.
enum Belief {
    Particles(ParticleFilter<3>),
    Gaussian(ExtendedKalmanFilter<3>),
}

impl Belief {
    fn mean(&self) -> State {
        match self {
            Belief::Particles(pf) => pf.mean(),
            Belief::Gaussian(ekf) => ekf.mean(),
        }
    }

    fn update<R: Rng + ?Sized>(
        &mut self,
        scenario: &Scenario,
        z: &DVector<f64>,
        rng: &mut R,
    ) -> Result<(), RunError> {
        match self {
            Belief::Particles(pf) => {
                pf.update(scenario.sensor(), z, rng)?;
            }
            Belief::Gaussian(ekf) => {
                Estimator::update(ekf, scenario.sensor(), z, rng)?;
            }
        }
        Ok(())
    }

    fn predict<R: Rng + ?Sized>(
        &mut self,
        model: &WalkerTransition,
        u: &WalkerInput,
        rng: &mut R,
    ) -> Result<(), RunError> {
        match self {
            Belief::Particles(pf) => pf.predict(model, u, rng)?,
            Belief::Gaussian(ekf) => ekf.predict(model, u)?,
        }
        Ok(())
    }
}

/// A method's controller: its propagator and its tree search (buffers reused across steps).
enum Controller {
    /// det: the PF mean pushed through the model with the noise at its mean.
    Point { propagator: PointPropagator<WalkerTransition, 3, 3>, search: TreeSearch<State> },
    /// pds and dm: the PF posterior reduced to a Dirac mixture, propagated along a schedule.
    Mixture {
        propagator: Box<DiracMixturePropagator<WalkerTransition, Reducer<3>, 3, 3>>,
        search: TreeSearch<MixtureBelief<3>>,
    },
    /// ekf: the EKF's Gaussian, linearised prediction, Monte-Carlo expected values.
    Gaussian {
        propagator: Box<GaussianPropagator<WalkerTransition, 3, 3>>,
        search: TreeSearch<GaussianBelief<3>>,
    },
}

impl Controller {
    fn new(method: Method, setup: &RunSetup<'_>) -> Result<Controller, RunError> {
        let c = setup.controllers;
        let model = setup.scenario.transition().clone();
        let mixture = |schedule: ComponentSchedule| -> Result<Controller, RunError> {
            let horizon = schedule.counts().len();
            Ok(Controller::Mixture {
                propagator: Box::new(DiracMixturePropagator::new(
                    model.clone(),
                    Reducer::new(c.reducer.options())?,
                    schedule,
                    c.noise_components,
                )?),
                search: TreeSearch::new(SearchOptions::new(horizon))?,
            })
        };
        match method {
            Method::Det => Ok(Controller::Point {
                propagator: PointPropagator::new(model),
                search: TreeSearch::new(SearchOptions::new(c.det.horizon))?,
            }),
            Method::Pds => mixture(ComponentSchedule::new(c.pds.schedule.clone())?),
            Method::Dm => mixture(ComponentSchedule::constant(c.dm.components, c.dm.horizon)?),
            Method::Ekf => Ok(Controller::Gaussian {
                propagator: Box::new(GaussianPropagator::new(model, c.ekf.mc_samples, 0)?),
                search: TreeSearch::new(SearchOptions::new(c.ekf.horizon))?,
            }),
        }
    }

    fn horizon(&self) -> usize {
        match self {
            Controller::Point { search, .. } => search.options().horizon,
            Controller::Mixture { search, .. } => search.options().horizon,
            Controller::Gaussian { search, .. } => search.options().horizon,
        }
    }

    /// Index of the input to apply, planning from `belief` with the value function's path
    /// search anchored at the estimate's progress `progress`. `planner_seed` seeds this
    /// decision's Monte-Carlo samples (ekf).
    fn decide(
        &mut self,
        scenario: &Scenario,
        belief: &Belief,
        progress: f64,
        planner_seed: u64,
    ) -> Result<usize, RunError> {
        let step = scenario.inputs().iter().map(|u| u.step.abs()).fold(0.0, f64::max);
        let window = PathSearch::Window {
            from: progress - PathTracker::DEFAULT_WINDOW,
            to: progress + PathTracker::DEFAULT_WINDOW + step * self.horizon() as f64,
        };
        let value = scenario.value_function().with_search(window);
        let inputs = scenario.inputs();
        let plan = match (self, belief) {
            (Controller::Point { propagator, search }, b) => {
                search.plan(propagator, &value, inputs, &b.mean())?
            }
            (Controller::Mixture { propagator, search }, Belief::Particles(pf)) => {
                search.plan(propagator.as_mut(), &value, inputs, &pf.belief())?
            }
            (Controller::Gaussian { propagator, search }, Belief::Gaussian(ekf)) => {
                propagator.reseed(planner_seed);
                let prior = Gaussian::new(ekf.mean(), ekf.covariance())?;
                search.plan(propagator.as_mut(), &value, inputs, &prior)?
            }
            _ => return Err(RunError::Unsupported("controller and estimator do not match".into())),
        };
        Ok(plan.first_input())
    }
}

/// CPU-time clock of the calling thread (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`, ns
/// resolution; `None` where unsupported). `/proc/thread-self/schedstat`, used before, advances
/// only at scheduler ticks (4 ms here), which made short decisions read as 0 ms.
fn thread_cpu_clock() -> Option<cpu_time::ThreadTime> {
    cpu_time::ThreadTime::try_now().ok()
}

/// The estimator's initial belief: the scenario's initial Gaussian, as an EKF for `ekf` and
/// as `particles` particles drawn from the planner stream otherwise.
fn initial_belief<R: rand::Rng + ?Sized>(
    scenario: &Scenario,
    method: Method,
    particles: usize,
    rng: &mut R,
) -> Result<Belief, RunError> {
    Ok(match method {
        Method::Ekf => Belief::Gaussian(ExtendedKalmanFilter::new(
            scenario.initial_mean(),
            scenario.initial_covariance(),
        )?),
        _ => Belief::Particles(ParticleFilter::from_gaussian(
            scenario.initial_mean(),
            scenario.initial_covariance(),
            particles,
            ParticleFilterOptions::default(),
            rng,
        )?),
    })
}

fn pose(x: &State) -> [f64; 3] {
    [x[0], x[1], x[2]]
}

/// Runs one closed loop: `method`, run index `run`, fingerprint `config` (stored in the record).
///
/// # Errors
/// [`RunError`] if the estimator, the reducer or the search fails.
pub fn simulate(setup: &RunSetup<'_>, method: Method, run: u64, config: &str) -> Result<RunRecord, RunError> {
    let scenario = setup.scenario;
    let seeds = RunSeeds::derive(setup.seed, method.name(), run);
    let mut truth_rng = seeds.truth_rng();
    let mut planner_rng = seeds.planner_rng();
    let params = *scenario.value_params();
    let transition = scenario.transition();
    let sensor = scenario.sensor();
    let path = scenario.path();
    let world = scenario.world();
    let measurement_std = sensor.noise_std();

    // Truth: the initial pose is drawn from the initial belief (the filters start from that
    // belief, so it is the correct prior of the truth).
    let initial = GaussianSampler::new(scenario.initial_mean(), scenario.initial_covariance())?;
    let process_noise = GaussianSampler::process_noise(transition)?;
    let mut x: State = initial.sample(&mut truth_rng);

    let mut belief = initial_belief(scenario, method, setup.particles, &mut planner_rng)?;
    let mut controller = Controller::new(method, setup)?;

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
    let mut stop = StopReason::MaxSteps;
    let budget_reached = |v: f64| v <= params.budget + 1e-9 * params.budget.abs().max(1.0);

    for _step in 0..params.max_steps {
        // Measurement of the true pose (truth stream: one normal per landmark, every step).
        let mut z = sensor.measure(&x);
        for zi in z.iter_mut() {
            let v: f64 = StandardNormal.sample(&mut truth_rng);
            *zi += measurement_std * v;
        }
        belief.update(scenario, &z, &mut planner_rng)?;
        let est = belief.mean();
        estimate.push(pose(&est));
        let progress = planner_tracker.update(path, Point::new(est[0], est[1])).progress;

        let cpu0 = thread_cpu_clock();
        let t0 = Instant::now();
        let u_index = controller.decide(scenario, &belief, progress, planner_rng.next_u64())?;
        decision_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        if let Some(elapsed) = cpu0.and_then(|c| c.try_elapsed().ok()) {
            decision_cpu_ms.push(elapsed.as_secs_f64() * 1e3);
        }
        let u = scenario.inputs()[u_index];

        // True motion (truth stream: one process-noise draw every step).
        let w = process_noise.sample(&mut truth_rng);
        let next = transition.transition(&x, &u, &w);
        let hit = match setup.collision {
            CollisionCheck::Segment => scenario.motion_hit(&x, &next),
            CollisionCheck::Pose => world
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
        belief.predict(transition, &u, &mut planner_rng)?;
    }

    Ok(RunRecord {
        method: method.name().to_string(),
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
        truth,
        estimate,
    })
}

impl Controller {
    fn reset(&mut self) {
        match self {
            Controller::Point { search, .. } => search.reset(),
            Controller::Mixture { search, .. } => search.reset(),
            Controller::Gaussian { search, .. } => search.reset(),
        }
    }
}

/// One method's controller with its estimator at the scenario start, after the first
/// measurement (noise-free, at the start pose): what the decision benchmark times.
pub struct StartDecision<'a> {
    scenario: &'a Scenario,
    controller: Controller,
    belief: Belief,
    progress: f64,
}

impl<'a> StartDecision<'a> {
    /// Builds the estimator (PF with `setup.particles`, or the EKF) and the controller of
    /// `method`, and applies one noise-free measurement at the start pose.
    ///
    /// # Errors
    /// As [`simulate`].
    pub fn new(setup: &RunSetup<'a>, method: Method) -> Result<Self, RunError> {
        let scenario = setup.scenario;
        let seeds = RunSeeds::derive(setup.seed, method.name(), 0);
        let mut rng = seeds.planner_rng();
        let mut belief = initial_belief(scenario, method, setup.particles, &mut rng)?;
        let start = scenario.start();
        belief.update(scenario, &scenario.sensor().measure(&start), &mut rng)?;
        let est = belief.mean();
        let progress = scenario.path_tracker().update(scenario.path(), Point::new(est[0], est[1])).progress;
        Ok(StartDecision { scenario, controller: Controller::new(method, setup)?, belief, progress })
    }

    /// The particle-filter posterior (None for the EKF method), e.g. to time the PF -> DM
    /// reduction on its own.
    pub fn particles(&self) -> Option<estimators::DiracMixture<3>> {
        match &self.belief {
            Belief::Particles(pf) => Some(pf.belief()),
            Belief::Gaussian(_) => None,
        }
    }

    /// One decision from scratch (the search's warm start is cleared first): conversion of the
    /// belief to the controller's representation plus the tree search. Returns the input index.
    ///
    /// # Errors
    /// As [`simulate`].
    pub fn decide(&mut self) -> Result<usize, RunError> {
        self.controller.reset();
        self.controller.decide(self.scenario, &self.belief, self.progress, 7)
    }
}
