//! A system of a user's own and a 100-run paired comparison: a car (x, y, heading, speed) drives
//! to x = 20 m past a disc at (10, 0), located by ranges to two beacons and its speedometer.
//! `cargo run --release -p nmpc-experiment --example car` (pds-lab's `tail_study` reuses the
//! car with other discs).
use nmpc_experiment::experiment::{Estimation, Experiment, ScenarioId};
use nmpc_experiment::serde_json::{Map, Value, json};
use nmpc_experiment::system::{
    InitialBelief, Measure, Problem, RecordSchema, StepOutcome, System, Trajectory,
};
use nmpc_tree::prelude::*;

/// 0.5 s steps; input (acceleration m/s^2, turn rate rad/s); speed in [0, 4] m/s.
#[derive(Clone)]
pub struct Kinematics;
impl DeterministicTransition<4> for Kinematics {
    type Input = [f64; 2];
    fn apply(&self, x: &Vector<4>, u: &[f64; 2]) -> Vector<4> {
        let (h, v) = (x[2] + 0.5 * u[1], (x[3] + 0.5 * u[0]).clamp(0.0, 4.0));
        Vector::<4>::new(x[0] + 0.5 * v * h.cos(), x[1] + 0.5 * v * h.sin(), h, v)
    }
}

/// Ranges (m) to beacons at (0, 5) and (20, -5), and the speed, with 0.3 m / 0.1 m/s noise.
#[derive(Clone)]
pub struct Sensors;
impl MeasurementModel<4> for Sensors {
    fn measurement_dim(&self) -> usize {
        3
    }
    fn measure_into(&self, x: &Vector<4>, z: &mut DVector<f64>) {
        (z[0], z[1], z[2]) = (x[0].hypot(x[1] - 5.0), (x[0] - 20.0).hypot(x[1] + 5.0), x[3]);
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::from_std_devs(DVector::from_vec(vec![0.3, 0.3, 0.1]))
    }
}

/// Discs (centre, radius) in m.
pub type Discs = Vec<([f64; 2], f64)>;
fn hits(discs: &Discs, x: &Vector<4>) -> bool {
    discs.iter().any(|(c, r)| (x[0] - c[0]).hypot(x[1] - c[1]) < *r)
}

/// Speed along the lane y = 0 is worth 0.1 per m/s, a disc costs 100.
pub struct Drive(Discs);
impl ValueFunction<4> for Drive {
    type Input = [f64; 2];
    fn stage_value(&self, _: usize, x: &Vector<4>, _: &[f64; 2]) -> f64 {
        if hits(&self.0, x) { -100.0 } else { 0.1 * x[3].min(4.0) * x[2].cos() - 0.05 * x[1].abs() }
    }
    fn terminal_value(&self, x: &Vector<4>) -> f64 {
        self.stage_value(0, x, &[0.0, 0.0])
    }
    fn stage_upper_bound(&self, _: usize) -> f64 {
        0.4
    }
    fn terminal_upper_bound(&self) -> f64 {
        0.4
    }
}

// ---- what the experiment adds: the problem object and the truth's end of a run ----
/// The car among its discs.
pub struct Car {
    /// The kinematics with additive noise.
    pub model: AdditiveNoise<Kinematics, 4>,
    /// The input set.
    pub inputs: Vec<[f64; 2]>,
    /// The discs to miss.
    pub discs: Discs,
}
impl Problem<4, 4> for Car {
    type Model = AdditiveNoise<Kinematics, 4>;
    type Sensor = Sensors;
    type Value<'a> = Drive;
    fn model(&self) -> &Self::Model {
        &self.model
    }
    fn sensor(&self) -> &Sensors {
        &Sensors
    }
    fn inputs(&self) -> &[[f64; 2]] {
        &self.inputs
    }
    fn value(&self) -> Drive {
        Drive(self.discs.clone())
    }
    fn initial_belief(&self) -> InitialBelief<4> {
        let spread = Vector::<4>::new(0.5, 0.5, 0.05, 0.1).map(|s| s * s);
        InitialBelief::gaussian(Vector::<4>::new(0.0, 0.0, 0.0, 2.0), Matrix::<4>::from_diagonal(&spread))
    }
}
impl System<4, 4> for Car {
    type Run = f64; // x reached
    fn max_steps(&self) -> usize {
        40
    }
    fn begin(&self, x0: &Vector<4>) -> f64 {
        x0[0]
    }
    fn step(&self, run: &mut f64, _: &Vector<4>, _: &[f64; 2], next: &Vector<4>) -> StepOutcome<4> {
        *run = next[0];
        match (hits(&self.discs, next), next[0] >= 20.0) {
            (true, _) => StepOutcome::End { reason: "crash", failed: true, state: *next },
            (_, true) => StepOutcome::End { reason: "arrived", failed: false, state: *next },
            _ => StepOutcome::Continue,
        }
    }
    fn schema(&self) -> RecordSchema {
        let (progress, failure) =
            (Measure::new("x_m", "x reached", "m"), Measure::new("crashed", "crashes", ""));
        RecordSchema { system: "car".into(), progress, failure, position: [0, 1], heading: Some(2) }
    }
    fn record_fields(&self, run: &f64, t: &Trajectory<4>) -> Map<String, Value> {
        json!({ "x_m": run, "crashed": t.failed }).as_object().cloned().unwrap_or_default()
    }
}

/// The car with its noise and nine inputs, among `discs`.
pub fn car(discs: Discs) -> Result<Car, Box<dyn std::error::Error>> {
    let noise = Vector::<4>::new(0.05, 0.05, 0.02, 0.05);
    let inputs = [-1.0, 0.0, 1.0].iter().flat_map(|&a| [-0.6, 0.0, 0.6].map(|w| [a, w])).collect();
    Ok(Car { model: AdditiveNoise::from_std_devs(Kinematics, noise)?, inputs, discs })
}

#[allow(dead_code)] // pds-lab's tail_study includes this file as a module
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let car = car(vec![([10.0, 0.0], 1.5)])?;
    let outcome = Experiment::new(&car, ScenarioId::of("car", "disc at (10, 0), beacons (0, 5), (20, -5)"))
        .planner("det", DeterministicPlanner::new(5)?, Estimation::particles(200))
        .planner(
            "pds",
            PdsPlanner::new(ComponentSchedule::new(vec![12, 6, 3, 1, 1])?)?,
            Estimation::particles(200),
        )
        .runs(100)
        .run()?;
    println!("{}", outcome.table.to_markdown());
    Ok(())
}
