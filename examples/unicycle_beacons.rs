//! A second system for the controller, to show the crates are not tied to the walking robot:
//! a planar unicycle driving a loop around a circular lane, localised by bearing-only
//! measurements to three beacons, avoiding discs placed on and beside the lane. PDS-SNMPC and
//! deterministic NMPC (both on a particle filter) are compared over seeded closed-loop runs.
//!
//! ```text
//! cargo run --release --example unicycle_beacons            # 20 runs per planner
//! cargo run --release --example unicycle_beacons -- 50      # 50 runs per planner
//! cargo run --release --example unicycle_beacons -- 100 --schedule 15,10,6,1,1,1 --tsv
//! ```
//!
//! `--schedule` sets PDS-SNMPC's component schedule (default `15,10,6,1,1,1`); the
//! deterministic planner then plans over the same horizon (the schedule's length). `--tsv`
//! prints one tab-separated line per planner instead of the table, with the decision's thread
//! CPU median and every run's outcome, for `pds-lab`'s `schedule_sweep`.
//!
//! Angles: the heading is kept **unwrapped** in the state (it grows past +180 deg as the robot
//! drives the loop counter-clockwise; the model just adds the turn, so particle clouds never
//! split across a wrap and their mean is meaningful). Everything that compares two angles wraps
//! the difference to (-pi, pi]: the bearing measurement `h(x) = wrap(atan2(b - p) - heading)`,
//! its residual `z - h(x)` in the filter ([`MeasurementModel::residual_into`]), and the heading
//! error against the lane's tangent in the value function.

use std::f64::consts::PI;
use std::time::Duration;

use pds_nmpc::bench_harness::planners::PaperPlanner;
use pds_nmpc::bench_harness::system::{NoDecisionObserver, StepOutcome, System, closed_loop};
use pds_nmpc::estimators::GaussianSampler;
use pds_nmpc::estimators::nalgebra::DVector;
use pds_nmpc::nmpc_tree::prelude::*;
use pds_nmpc::nmpc_tree::{Error, Xoshiro256PlusPlus};

/// Wraps an angle to (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI { w - 2.0 * PI } else { w }
}

/// Step length (m) and turn (rad) of one input.
pub type Input = [f64; 2];

/// x' = x + v cos(h + t), y' = y + v sin(h + t), h' = h + t (heading unwrapped).
#[derive(Debug, Clone, Copy)]
pub struct Unicycle;

impl DeterministicTransition<3> for Unicycle {
    type Input = Input;
    fn apply(&self, x: &Vector<3>, u: &Input) -> Vector<3> {
        let h = x[2] + u[1];
        Vector::<3>::new(x[0] + u[0] * h.cos(), x[1] + u[0] * h.sin(), h)
    }
}

/// Bearings (relative to the heading) to fixed beacons, wrapped to (-pi, pi].
#[derive(Debug, Clone)]
pub struct Bearings {
    /// Beacon positions (m).
    pub beacons: Vec<[f64; 2]>,
    /// Standard deviation of a bearing (rad).
    pub std: f64,
}

impl MeasurementModel<3> for Bearings {
    fn measurement_dim(&self) -> usize {
        self.beacons.len()
    }
    fn measure_into(&self, x: &Vector<3>, out: &mut DVector<f64>) {
        for (o, b) in out.iter_mut().zip(&self.beacons) {
            *o = wrap((b[1] - x[1]).atan2(b[0] - x[0]) - x[2]);
        }
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::Diagonal(DVector::from_element(self.beacons.len(), self.std))
    }
    fn residual_into(&self, z: &DVector<f64>, predicted: &DVector<f64>, out: &mut DVector<f64>) {
        for ((o, zi), pi) in out.iter_mut().zip(z.iter()).zip(predicted.iter()) {
            *o = wrap(zi - pi);
        }
    }
}

/// The world: a circular lane of radius `lane_radius` around the origin, driven
/// counter-clockwise, and disc obstacles.
#[derive(Debug, Clone)]
pub struct World {
    /// Lane radius (m).
    pub lane_radius: f64,
    /// Obstacles: centre (m) and radius (m), the robot's own size included.
    pub discs: Vec<([f64; 2], f64)>,
}

impl World {
    /// The obstacle containing `(x, y)`, if any.
    pub fn inside(&self, x: f64, y: f64) -> bool {
        self.discs.iter().any(|(c, r)| (x - c[0]).hypot(y - c[1]) < *r)
    }

    /// Whether the segment from `a` to `b` meets an obstacle.
    pub fn segment_hits(&self, a: &Vector<3>, b: &Vector<3>) -> bool {
        self.discs.iter().any(|(c, r)| {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 {
                (((c[0] - a[0]) * dx + (c[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (a[0] + t * dx - c[0]).hypot(a[1] + t * dy - c[1]) < *r
        })
    }
}

/// Lane following: -0.1 per step, minus distance and heading error to the lane; -4 inside an
/// obstacle (state-only, so the bound is the motion cost).
#[derive(Debug, Clone)]
pub struct LaneValue {
    /// The world.
    pub world: World,
}

impl LaneValue {
    /// The value of a pose.
    pub fn pose_value(&self, x: &Vector<3>) -> f64 {
        if self.world.inside(x[0], x[1]) {
            return -4.0;
        }
        let r = x[0].hypot(x[1]);
        let tangent = x[1].atan2(x[0]) + PI / 2.0; // counter-clockwise direction of the lane
        let heading_error = wrap(x[2] - tangent);
        -0.1 - 0.1 * (r - self.world.lane_radius).abs() / 0.2 - 0.1 * heading_error * heading_error / PI
    }
}

impl ValueFunction<3> for LaneValue {
    type Input = Input;
    fn stage_value(&self, _: usize, x: &Vector<3>, _: &Input) -> f64 {
        self.pose_value(x)
    }
    fn stage_upper_bound(&self, _: usize) -> f64 {
        -0.1
    }
    fn terminal_value(&self, x: &Vector<3>) -> f64 {
        self.pose_value(x)
    }
    fn terminal_upper_bound(&self) -> f64 {
        -0.1
    }
    fn stage_value_is_state_only(&self) -> bool {
        true
    }
}

/// The experiment's settings.
#[derive(Debug, Clone)]
pub struct Setup {
    /// Runs per planner.
    pub runs: u64,
    /// Steps per run.
    pub steps: usize,
    /// Base seed.
    pub seed: u64,
    /// Particle-filter size.
    pub particles: usize,
    /// Particle-filter options (resampling, regularisation).
    pub filter: ParticleFilterOptions,
}

impl Default for Setup {
    fn default() -> Self {
        Setup { runs: 20, steps: 56, seed: 1, particles: 300, filter: ParticleFilterOptions::default() }
    }
}

/// One planner's results over all runs.
#[derive(Debug, Clone)]
pub struct Summary {
    /// Planner name.
    pub name: &'static str,
    /// Runs that ended in a collision.
    pub collisions: usize,
    /// Mean cumulative true value per run (a collision adds -4 and ends the run).
    pub mean_value: f64,
    /// Mean progress along the lane per run (m of arc, counter-clockwise).
    pub mean_progress: f64,
    /// Median decision time (wall clock).
    pub median_decision: Duration,
    /// Median decision time in CPU time of the deciding thread (`None` where the platform has
    /// no thread clock): unlike the wall clock it does not count time slices lost to other
    /// processes.
    pub median_decision_cpu: Option<Duration>,
    /// Per run, whether it ended in a collision (run `i` of every planner sees the same truth
    /// stream, so runs pair up across planners).
    pub collided: Vec<bool>,
    /// Largest heading reached by the truth over all runs (deg, unwrapped): > 180 means the loop
    /// crossed the +-180 deg wrap.
    pub max_heading_deg: f64,
}

/// The map: lane radius 2 m; one disc on the lane at the top of the loop (where the heading
/// passes 180 deg), a second beside the lane just after it, a third on the lane on the far side.
pub fn world() -> World {
    World { lane_radius: 2.0, discs: vec![([0.0, 2.0], 0.35), ([-1.15, 2.05], 0.3), ([-2.0, -0.2], 0.35)] }
}

/// PDS-SNMPC's component schedule unless `--schedule` says otherwise.
pub const DEFAULT_SCHEDULE: [usize; 6] = [15, 10, 6, 1, 1, 1];

fn planners(schedule: &[usize]) -> Result<[(&'static str, PaperPlanner); 2], Error> {
    let horizon = schedule.len();
    let schedule = ComponentSchedule::new(schedule.to_vec())?;
    Ok([
        ("PDS-SNMPC", PaperPlanner::Pds(PdsPlanner::new(schedule)?)),
        ("deterministic", PaperPlanner::Det(DeterministicPlanner::new(horizon)?)),
    ])
}

/// The unicycle on its lane as a closed-loop experiment sees it: the truth (start, process and
/// bearing noise), what the planners plan with, and when a run ends.
#[derive(Debug, Clone)]
pub struct LaneSystem {
    model: AdditiveNoise<Unicycle, 3>,
    sensor: Bearings,
    value: LaneValue,
    inputs: Vec<Input>,
    start: Vector<3>,
    p0: Matrix<3>,
    steps: usize,
    start_noise: GaussianSampler<3>,
    truth_noise: GaussianSampler<3>,
    measurement_noise: MeasurementNoiseSampler,
}

impl LaneSystem {
    /// The lane of [`world`], three beacons, five turns, runs of `steps` steps.
    ///
    /// # Errors
    /// Invalid noise.
    pub fn new(steps: usize) -> Result<Self, pds_nmpc::estimators::Error> {
        let q = Matrix::<3>::from_diagonal(&Vector::<3>::new(
            0.03f64.powi(2),
            0.03f64.powi(2),
            2f64.to_radians().powi(2),
        ));
        let p0 = Matrix::<3>::from_diagonal(&Vector::<3>::new(
            0.02f64.powi(2),
            0.02f64.powi(2),
            2f64.to_radians().powi(2),
        ));
        let sensor = Bearings { beacons: vec![[3.0, 3.0], [-3.0, 1.0], [0.5, -3.0]], std: 2f64.to_radians() };
        Ok(LaneSystem {
            model: AdditiveNoise::new(Unicycle, q)?,
            measurement_noise: MeasurementNoiseSampler::new(&sensor.noise())?,
            sensor,
            value: LaneValue { world: world() },
            inputs: [-0.5, -0.25, 0.0, 0.25, 0.5].iter().map(|&t| [0.25, t]).collect(),
            start: Vector::<3>::new(2.0, 0.0, PI / 2.0),
            p0,
            steps,
            start_noise: GaussianSampler::new(Vector::<3>::zeros(), p0)?,
            truth_noise: GaussianSampler::new(Vector::<3>::zeros(), q)?,
        })
    }
}

/// A lane run's figures.
#[derive(Debug, Clone, Default)]
pub struct LaneRun {
    angle: f64,
    /// Progress along the lane (m of arc, counter-clockwise).
    pub progress: f64,
    /// Sum of the true pose values (a collision adds -4).
    pub value: f64,
    /// Largest heading reached (deg, unwrapped).
    pub max_heading_deg: f64,
}

impl System<3, 3> for LaneSystem {
    type Model = AdditiveNoise<Unicycle, 3>;
    type Sensor = Bearings;
    type Value<'a> = LaneValue;
    type Run = LaneRun;

    fn model(&self) -> &Self::Model {
        &self.model
    }
    fn sensor(&self) -> &Bearings {
        &self.sensor
    }
    fn inputs(&self) -> &[Input] {
        &self.inputs
    }
    fn initial_belief(&self) -> (Vector<3>, Matrix<3>) {
        (self.start, self.p0)
    }
    fn max_steps(&self) -> usize {
        self.steps
    }
    fn value(&self) -> LaneValue {
        self.value.clone()
    }
    fn sample_start(&self, rng: &mut Xoshiro256PlusPlus) -> pds_nmpc::estimators::Result<Vector<3>> {
        Ok(self.start + self.start_noise.sample(rng))
    }
    fn measure(&self, x: &Vector<3>, rng: &mut Xoshiro256PlusPlus) -> DVector<f64> {
        let mut z = self.sensor.measure(x);
        // The dimensions agree by construction.
        let _ = self.measurement_noise.add_to(&mut z, rng);
        z
    }
    fn process_noise(&self, rng: &mut Xoshiro256PlusPlus) -> Vector<3> {
        self.truth_noise.sample(rng)
    }
    fn begin(&self, x0: &Vector<3>) -> LaneRun {
        LaneRun { angle: x0[1].atan2(x0[0]), max_heading_deg: f64::NEG_INFINITY, ..LaneRun::default() }
    }
    fn decision_value(&self, _: &mut LaneRun, _: &Vector<3>, _: usize) -> LaneValue {
        self.value.clone()
    }
    fn step(&self, run: &mut LaneRun, x: &Vector<3>, _: &Input, next: &Vector<3>) -> StepOutcome<3> {
        if self.value.world.segment_hits(x, next) {
            run.value -= 4.0;
            return StepOutcome::End { reason: "collision", failed: true, state: *x };
        }
        let next_angle = next[1].atan2(next[0]);
        run.progress += wrap(next_angle - run.angle) * self.value.world.lane_radius;
        run.angle = next_angle;
        run.max_heading_deg = run.max_heading_deg.max(next[2].to_degrees());
        run.value += self.value.pose_value(next);
        StepOutcome::Continue
    }
}

/// Runs the comparison with [`DEFAULT_SCHEDULE`] and returns one summary per planner (PDS
/// first).
///
/// # Errors
/// Any controller error.
pub fn compare(setup: &Setup) -> Result<Vec<Summary>, Box<dyn std::error::Error>> {
    compare_with(setup, &DEFAULT_SCHEDULE)
}

/// [`compare`] with PDS-SNMPC on `schedule` and the deterministic planner over the same
/// horizon (`schedule.len()`).
///
/// # Errors
/// An invalid schedule; any controller error.
pub fn compare_with(setup: &Setup, schedule: &[usize]) -> Result<Vec<Summary>, Box<dyn std::error::Error>> {
    let system = LaneSystem::new(setup.steps)?;
    let (start, p0) = system.initial_belief();
    let mut summaries = Vec::new();
    for (p, (name, planner)) in planners(schedule)?.into_iter().enumerate() {
        let (mut collisions, mut total_value, mut times, mut max_heading) =
            (0, 0.0, Vec::new(), f64::NEG_INFINITY);
        let (mut cpu_times, mut collided) = (Vec::new(), Vec::new());
        let mut total_progress = 0.0;
        for run in 0..setup.runs {
            // Separate streams: the truth's is the same for both planners (common random
            // numbers), the planner's is the controller's own.
            let mut truth_rng = Xoshiro256PlusPlus::seed_from_u64(setup.seed.wrapping_mul(1_000_003) + run);
            let (particles, filter) = (setup.particles, setup.filter);
            let mut controller =
                Controller::builder(system.model().clone(), system.sensor().clone(), system.value())
                    .inputs(system.inputs().to_vec())
                    .planner(planner.clone())
                    .estimator_with(move |rng| {
                        ParticleFilter::from_gaussian(start, p0, particles, filter, rng)
                    })
                    .seed(setup.seed ^ (run << 8) ^ p as u64)
                    .build()?;
            let (trajectory, lane) =
                closed_loop(&system, &mut controller, &mut truth_rng, &mut NoDecisionObserver)?;
            collisions += usize::from(trajectory.failed);
            total_value += lane.value;
            total_progress += lane.progress;
            max_heading = max_heading.max(lane.max_heading_deg);
            times.extend(trajectory.decision_ms.iter().map(|ms| Duration::from_secs_f64(ms / 1e3)));
            cpu_times.extend(trajectory.decision_cpu_ms.iter().map(|ms| Duration::from_secs_f64(ms / 1e3)));
            collided.push(trajectory.failed);
        }
        times.sort();
        cpu_times.sort();
        summaries.push(Summary {
            name,
            collisions,
            mean_value: total_value / setup.runs as f64,
            mean_progress: total_progress / setup.runs as f64,
            median_decision: times.get(times.len() / 2).copied().unwrap_or_default(),
            median_decision_cpu: (cpu_times.len() == times.len())
                .then(|| cpu_times.get(cpu_times.len() / 2).copied())
                .flatten(),
            collided,
            max_heading_deg: max_heading,
        });
    }
    Ok(summaries)
}

/// The summaries as a Markdown table.
pub fn table(setup: &Setup, summaries: &[Summary]) -> String {
    let mut s = format!(
        "unicycle_beacons: {} runs x {} steps per planner, seed {}, {} particles\n\n\
         | planner | collisions | mean progress [m] | mean value | median decision [ms] | max heading [deg] |\n\
         |---|---:|---:|---:|---:|---:|\n",
        setup.runs, setup.steps, setup.seed, setup.particles
    );
    for r in summaries {
        s += &format!(
            "| {} | {} of {} | {:.2} | {:.2} | {:.2} | {:.0} |\n",
            r.name,
            r.collisions,
            setup.runs,
            r.mean_progress,
            r.mean_value,
            r.median_decision.as_secs_f64() * 1e3,
            r.max_heading_deg
        );
    }
    s
}

/// The summaries as tab-separated lines: `# ` and the set-up, then one line per planner: name,
/// PDS schedule (`-` for the deterministic planner), horizon, runs, collisions, mean progress
/// (m), mean value, median decision wall clock (ms), median decision thread CPU (ms, `-` if
/// unmeasured), and one character per run (`1` = collided).
pub fn tsv(setup: &Setup, schedule: &[usize], summaries: &[Summary]) -> String {
    let names: Vec<String> = schedule.iter().map(usize::to_string).collect();
    let ms = |d: Duration| format!("{:.3}", d.as_secs_f64() * 1e3);
    let mut s = format!(
        "# {} runs x {} steps per planner, seed {}, {} particles\n",
        setup.runs, setup.steps, setup.seed, setup.particles
    );
    for r in summaries {
        let outcomes: String = r.collided.iter().map(|&c| if c { '1' } else { '0' }).collect();
        s += &format!(
            "{}\t{}\t{}\t{}\t{}\t{:.4}\t{:.4}\t{}\t{}\t{}\n",
            r.name,
            if r.name == "deterministic" { "-".to_string() } else { names.join(",") },
            schedule.len(),
            r.collided.len(),
            r.collisions,
            r.mean_progress,
            r.mean_value,
            ms(r.median_decision),
            r.median_decision_cpu.map_or_else(|| "-".to_string(), ms),
            outcomes
        );
    }
    s
}

const USAGE: &str = "usage: unicycle_beacons [RUNS] [--schedule N,N,..] [--tsv]
  RUNS                 runs per planner (default 20)
  --schedule N,N,..    PDS-SNMPC's component schedule (default 15,10,6,1,1,1); the
                       deterministic planner plans over the same horizon
  --tsv                one tab-separated line per planner instead of the table";

#[allow(dead_code)] // the integration test includes this file for `compare` only
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut setup = Setup::default();
    let mut schedule = DEFAULT_SCHEDULE.to_vec();
    let mut tsv_out = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(());
            }
            "--tsv" => tsv_out = true,
            "--schedule" => {
                let list = args.next().ok_or("--schedule needs a list such as 15,10,6,1,1,1")?;
                schedule = list
                    .split(',')
                    .map(|n| n.trim().parse().map_err(|_| format!("'{n}' in --schedule is not a number")))
                    .collect::<Result<_, _>>()?;
            }
            _ => setup.runs = a.parse().map_err(|_| format!("'{a}' is not a number of runs\n{USAGE}"))?,
        }
    }
    let summaries = compare_with(&setup, &schedule)?;
    if tsv_out {
        print!("{}", tsv(&setup, &schedule, &summaries));
    } else {
        if schedule != DEFAULT_SCHEDULE {
            println!("PDS-SNMPC schedule {schedule:?}, deterministic horizon {}", schedule.len());
        }
        print!("{}", table(&setup, &summaries));
    }
    Ok(())
}
