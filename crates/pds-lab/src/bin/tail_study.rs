//! The Gaussian tail of PDS (`PdsPlanner::with_gaussian_tail`) on a car whose lane passes two
//! discs close to its centre: the car of nmpc-experiment's `examples/car.rs` (x, y, heading,
//! speed; ranges to two beacons and the speedometer) with discs of radius 1 m at (8, 1.2) and
//! (14, -1.2), 100 paired runs of PDS `[15, 10, 6, 1, 1, 1]` with the point tail and with the
//! Gaussian tail, EKF-NMPC (H 4, 20 samples) and constant-DM (10 Diracs, H 4).
//! `cargo run --release -p pds-lab --bin tail_study -- [TAIL_POINTS (default 9)]`
use nmpc_experiment::experiment::{Estimation, Experiment, ScenarioId};
use nmpc_tree::prelude::*;
use nmpc_tree::{ConstantDmPlanner, EkfPlanner};

/// The car of nmpc-experiment's example, with its discs as a parameter.
#[path = "../../../nmpc-experiment/examples/car.rs"]
mod car;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let car = car::car(vec![([8.0, 1.2], 1.0), ([14.0, -1.2], 1.0)])?;
    let tail: usize = match std::env::args().nth(1) {
        None => 9,
        Some(a) => a.parse().map_err(|_| format!("TAIL_POINTS must be a whole number, got {a:?}"))?,
    };
    let schedule = ComponentSchedule::new(vec![15, 10, 6, 1, 1, 1])?;
    let outcome = Experiment::new(&car, ScenarioId::of("car-tail", "two discs touching the lane"))
        .planner("pds", PdsPlanner::new(schedule.clone())?, Estimation::particles(200))
        .planner("pds_tail", PdsPlanner::new(schedule)?.with_gaussian_tail(tail)?, Estimation::particles(200))
        .planner("ekf", EkfPlanner::new(4, 20)?, Estimation::Ekf)
        .planner("dm", ConstantDmPlanner::new(10, 4)?, Estimation::particles(200))
        .runs(100)
        .threads(2)
        .run()?;
    println!("{}", outcome.table.to_markdown());
    Ok(())
}
