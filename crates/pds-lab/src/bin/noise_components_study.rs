//! Study for the default number of noise Diracs `L_w` of the Dirac-mixture propagator (and the
//! reducer tolerance), on the built-in walker-like problem of the bench.
//!
//! For several start beliefs in front of the obstacles, plan with PDS-SNMPC (H = 7) for each
//! `L_w`, and score each plan by its *true* expected value: a Monte-Carlo rollout of the
//! open-loop sequence (20 000 trajectories: prior particle + Gaussian process noise at every
//! step) of `sum_{i<H} g(x_i) + g(x_H)`. Regret = best true value among all configurations
//! for that start minus the configuration's. Also reported: agreement of the first input with
//! the `L_w = 15` plan and the median decision time.
//!
//! Run: `cargo run --release -p pds-lab --bin noise_components_study`
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

#[path = "../../../nmpc-tree/benches/support/toy.rs"]
mod toy;

use std::time::Instant;

use dirac_mixture::lbfgs::LbfgsOptions;
use dm_reduce::{Reducer, ReducerOptions};
use estimators::{TransitionModel, Vector};
use nmpc_tree::{ComponentSchedule, DiracMixture, DiracMixturePropagator, SearchOptions, TreeSearch};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

const H: usize = 7;

fn true_value(prior: &DiracMixture<3>, sequence: &[[f64; 2]], value: &toy::PathValue, seed: u64) -> f64 {
    let model = toy::model();
    let std = model.noise_covariance().map_diagonal(f64::sqrt);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let runs = 20_000;
    let mut total = 0.0;
    for _ in 0..runs {
        let mut x = prior.points()[rng.random_range(0..prior.len())];
        let mut sum = 0.0;
        for u in sequence {
            sum += value.pose_value(&x);
            let w = Vector::<3>::from_fn(|i, _| {
                let z: f64 = StandardNormal.sample(&mut rng);
                std[i] * z
            });
            x = model.transition(&x, u, &w);
        }
        total += sum + value.pose_value(&x);
    }
    total / runs as f64
}

fn main() {
    let value = toy::PathValue::default();
    let inputs = toy::inputs();
    // 24 starts on a grid in front of the obstacle pair (x 60..200 mm, y -60..60 mm,
    // heading -0.2..0.2 rad).
    let starts: Vec<[f64; 3]> = (0..24)
        .map(|k| {
            let x = 60.0 + 140.0 * ((k % 4) as f64 / 3.0);
            let y = -60.0 + 120.0 * (((k / 4) % 3) as f64 / 2.0);
            let heading = if k / 12 == 0 { -0.2 } else { 0.2 };
            [x, y, heading]
        })
        .collect();
    let configs: Vec<(usize, f64)> = vec![
        (1, 1e-8),
        (4, 1e-8),
        (5, 1e-8),
        (7, 1e-8),
        (10, 1e-8),
        (15, 1e-8),
        (4, 1e-5),
        (4, 1e-4),
        (5, 1e-5),
        (5, 1e-4),
    ];
    let mut rows = Vec::new();
    // per config: (true values per start, first inputs per start, median times)
    for &(lw, tol) in &configs {
        let options = ReducerOptions {
            lbfgs: LbfgsOptions { gradient_tolerance: tol, ..ReducerOptions::default().lbfgs },
            ..ReducerOptions::default()
        };
        let mut propagator = DiracMixturePropagator::new(
            toy::model(),
            Reducer::<3>::new(options).unwrap(),
            ComponentSchedule::pds(),
            lw,
        )
        .unwrap();
        let mut search =
            TreeSearch::new(SearchOptions { warm_start: false, ..SearchOptions::new(H) }).unwrap();
        let mut values = Vec::new();
        let mut firsts = Vec::new();
        let mut times = Vec::new();
        for (k, s) in starts.iter().enumerate() {
            let prior = toy::belief(*s, [10.0, 10.0, 2f64.to_radians()], 25);
            let mut t = Vec::new();
            let mut plan = None;
            for _ in 0..3 {
                let start = Instant::now();
                plan = Some(search.plan(&mut propagator, &value, &inputs, &prior).unwrap());
                t.push(start.elapsed().as_secs_f64() * 1e3);
            }
            t.sort_by(f64::total_cmp);
            times.push(t[1]);
            let plan = plan.unwrap();
            let sequence: Vec<[f64; 2]> = plan.inputs.iter().map(|&i| inputs[i]).collect();
            let truth = true_value(&prior, &sequence, &value, 1000 + k as u64);
            if std::env::var_os("STUDY_VERBOSE").is_some() {
                eprintln!(
                    "L_w {lw} tol {tol:e} start {k}: predicted {:.4} true {truth:.4} plan {:?}",
                    plan.value, plan.inputs
                );
            }
            values.push(truth);
            firsts.push(plan.first_input());
        }
        rows.push((lw, tol, values, firsts, times));
    }
    let reference = rows.iter().find(|r| r.0 == 15).map(|r| r.3.clone()).unwrap();
    let best: Vec<f64> =
        (0..starts.len()).map(|k| rows.iter().map(|r| r.2[k]).fold(f64::NEG_INFINITY, f64::max)).collect();
    println!(
        "| L_w | reducer gradient tol | mean regret | max regret | starts with regret > 0.05 | first input = L_w 15 | median decision [ms] |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (lw, tol, values, firsts, times) in &rows {
        let regrets: Vec<f64> = values.iter().zip(&best).map(|(v, b)| b - v).collect();
        let mean = regrets.iter().sum::<f64>() / regrets.len() as f64;
        let max = regrets.iter().copied().fold(0.0, f64::max);
        let bad = regrets.iter().filter(|&&r| r > 0.05).count();
        let agree = firsts.iter().zip(&reference).filter(|(a, b)| a == b).count();
        let mut t = times.clone();
        t.sort_by(f64::total_cmp);
        println!(
            "| {lw} | {tol:e} | {mean:.4} | {max:.4} | {bad} | {agree}/{} | {:.1} |",
            starts.len(),
            t[t.len() / 2]
        );
    }
}
