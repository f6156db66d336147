//! Closed loop with and without regularisation after resampling: the unicycle of
//! examples/unicycle_beacons.rs (PDS-SNMPC and deterministic NMPC on a particle filter) and the
//! walker on paper-fig2 (the paper's PF-based planners: PDS, det, DM).
//!
//! Run from the workspace root:
//! `cargo run --release -p pds-lab --bin regularised_closed_loop [RUNS] [SEED] [unicycle|walker|both]`
//! (defaults 100 runs, seed 1, both).
//!
//! The walker loop is the truth simulation of bench-harness's `sim` module (same seeds per run,
//! same stopping rules, segment collisions, progress along the path of the truth), written
//! against the library types because the harness builds its particle filter with the default
//! options. With regularisation off it reproduces the harness's records (checked: the SIR rows
//! equal `pds-bench compare` on paper-fig2, seed 1).
#![allow(missing_docs)]

#[allow(dead_code, unreachable_pub)]
#[path = "../../../../examples/unicycle_beacons.rs"]
mod unicycle;

use bench_harness::seeds::RunSeeds;
use estimators::{GaussianSampler, ParticleFilter, ParticleFilterOptions, Regularisation};
use estimators::{MeasurementModel, TransitionModel};
use nmpc_tree::{Controller, Method};
use rand_distr::{Distribution, StandardNormal};
use robot_walker::Scenario;
use robot_walker::geometry::Point;
use robot_walker::path::PathTracker;
use robot_walker::value::PathSearch;

type BoxError = Box<dyn std::error::Error>;

/// One walker run: (distance along the path in mm, collided).
fn walker_run(
    scenario: &Scenario,
    method: Method,
    run: u64,
    seed: u64,
    options: ParticleFilterOptions,
) -> Result<(f64, bool), BoxError> {
    let seeds = RunSeeds::derive(seed, method, run);
    let mut truth_rng = seeds.truth_rng();
    let initial = GaussianSampler::new(scenario.initial_mean(), scenario.initial_covariance())?;
    let process_noise = GaussianSampler::process_noise(scenario.transition())?;
    let mut x = initial.sample(&mut truth_rng);
    let (mean, covariance, particles) =
        (scenario.initial_mean(), scenario.initial_covariance(), scenario.particles());
    let mut controller = Controller::builder(
        scenario.transition().clone(),
        scenario.sensor().clone(),
        scenario.value_function(),
    )
    .inputs(scenario.inputs().to_vec())
    .planner(scenario.controllers().planner(method)?)
    .rng(seeds.planner_rng())
    .estimator_with(move |rng| ParticleFilter::from_gaussian(mean, covariance, particles, options, rng))
    .build()?;
    let params = *scenario.value_params();
    let (path, world, sensor) = (scenario.path(), scenario.world(), scenario.sensor());
    let step = scenario.inputs().iter().map(|u| u.step.abs()).fold(0.0, f64::max);
    let mut truth_tracker = scenario.path_tracker();
    let start_progress = truth_tracker.update(path, Point::new(x[0], x[1])).progress;
    let mut planner_tracker = scenario.path_tracker();
    let mut cumulative = 0.0;
    let budget_reached = |v: f64| v <= params.budget + 1e-9 * params.budget.abs().max(1.0);
    for _ in 0..params.max_steps {
        let mut z = sensor.measure(&x);
        for zi in z.iter_mut() {
            let v: f64 = StandardNormal.sample(&mut truth_rng);
            *zi += sensor.noise_std() * v;
        }
        controller.observe(&z)?;
        let est = controller.estimator().mean();
        let progress = planner_tracker.update(path, Point::new(est[0], est[1])).progress;
        let window = PathSearch::Window {
            from: progress - PathTracker::DEFAULT_WINDOW,
            to: progress + PathTracker::DEFAULT_WINDOW + step * controller.horizon() as f64,
        };
        let value = scenario.value_function().with_search(window);
        let u = controller.decide_with(&value)?.input;
        let next = scenario.transition().transition(&x, &u, &process_noise.sample(&mut truth_rng));
        if let Some(hit) = scenario.motion_hit(&x, &next) {
            let contact = x + (next - x) * hit.fraction;
            truth_tracker.update(path, Point::new(contact[0], contact[1]));
            return Ok((truth_tracker.progress() - start_progress, true));
        }
        x = next;
        let position = Point::new(x[0], x[1]);
        let projection = truth_tracker.update(path, position);
        cumulative += params.value_from_projection(x[2], world.is_in_obstacle(position), &projection);
        if budget_reached(cumulative) {
            break;
        }
        controller.apply(&u)?;
    }
    Ok((truth_tracker.progress() - start_progress, false))
}

fn filters() -> [(&'static str, ParticleFilterOptions); 2] {
    [
        ("SIR", ParticleFilterOptions::default()),
        (
            "regularised",
            ParticleFilterOptions { regularisation: Regularisation::gaussian(), ..Default::default() },
        ),
    ]
}

fn main() -> Result<(), BoxError> {
    let mut args = std::env::args().skip(1);
    let runs: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(100);
    let seed: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(1);
    let which = args.next().unwrap_or_else(|| "both".into());
    if which == "unicycle" || which == "both" {
        println!("unicycle_beacons: {runs} runs x 56 steps per planner, seed {seed}, 300 particles\n");
        println!(
            "| planner | filter | collisions | mean progress [m] | mean value |\n|---|---|---:|---:|---:|"
        );
        for (label, filter) in filters() {
            let setup = unicycle::Setup { runs, seed, filter, ..Default::default() };
            for s in unicycle::compare(&setup)? {
                println!(
                    "| {} | {label} | {} of {runs} | {:.2} | {:.2} |",
                    s.name, s.collisions, s.mean_progress, s.mean_value
                );
            }
        }
        println!();
    }
    if which == "walker" || which == "both" {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper-fig2.toml");
        let scenario = Scenario::from_file(&file)?;
        println!(
            "walker on paper-fig2: {runs} runs per planner, seed {seed}, {} particles\n",
            scenario.particles()
        );
        println!("| planner | filter | collisions | mean distance [mm] |\n|---|---|---:|---:|");
        for method in [Method::Pds, Method::Det, Method::Dm] {
            for (label, filter) in filters() {
                let (mut collisions, mut distance) = (0, 0.0);
                for run in 0..runs {
                    let (d, hit) = walker_run(&scenario, method, run, seed, filter)?;
                    distance += d;
                    collisions += usize::from(hit);
                }
                println!(
                    "| {} | {label} | {collisions} of {runs} | {:.0} |",
                    method.name(),
                    distance / runs as f64
                );
            }
        }
    }
    Ok(())
}
