//! Criterion benchmarks of dm-reduce (figures in docs/benchmarks.md, section `## dm-reduce`).
//!
//! `CARGO_TARGET_DIR=target-dm-reduce cargo bench -p dm-reduce --bench reduce -- --warm-up-time 1 --measurement-time 3`
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use dirac_mixture::distance::{Form, distance_with_gradient_cached, self_term};
use dirac_mixture::{DiracMixture, Vector};
use dm_reduce::objective::Objective;
use dm_reduce::{Init, Reduce, Reducer, ReducerOptions, Solver};
use std::hint::black_box;

#[path = "../tests/support/synthetic.rs"]
mod synthetic;
use synthetic::posterior_like;

/// The controller's sizes (input M -> reduced L), 3-D.
const SIZES: [(usize, usize); 6] = [(500, 25), (250, 20), (125, 20), (100, 14), (70, 8), (40, 8)];

fn input(m: usize) -> DiracMixture<3> {
    // Same inputs as the KIT comparison (`pds-lab`'s `compare_kit`).
    posterior_like(m, 1000 + m as u64)
}

fn reduce_sizes(c: &mut Criterion) {
    let mut g = c.benchmark_group("reduce_default");
    for (m, l) in SIZES {
        let dm = input(m);
        let mut reducer = Reducer::<3>::default();
        g.bench_function(BenchmarkId::from_parameter(format!("{m}->{l}")), |b| {
            b.iter(|| reducer.reduce(black_box(&dm), l).unwrap())
        });
    }
    g.finish();
}

fn solvers(c: &mut Criterion) {
    let mut g = c.benchmark_group("solver");
    let variants = [
        ("lbfgs", Solver::Lbfgs),
        ("newton", Solver::Newton),
        ("lbfgs_then_newton", Solver::LbfgsThenNewton),
        ("hybrid10", Solver::Hybrid { lbfgs_iterations: 10, rounds: 40 }),
        ("hybrid15", Solver::Hybrid { lbfgs_iterations: 15, rounds: 40 }),
        ("trust_region", Solver::TrustRegion),
    ];
    for (m, l) in [(500usize, 25usize), (40, 8)] {
        let dm = input(m);
        for (name, solver) in variants {
            let options = ReducerOptions { solver, newton_iterations: 200, ..Default::default() };
            let options = if matches!(solver, Solver::Lbfgs | Solver::Hybrid { .. } | Solver::TrustRegion) {
                ReducerOptions { newton_iterations: ReducerOptions::default().newton_iterations, ..options }
            } else {
                options
            };
            let mut reducer = Reducer::<3>::new(options).unwrap();
            g.bench_function(BenchmarkId::new(name, format!("{m}->{l}")), |b| {
                b.iter(|| reducer.reduce(black_box(&dm), l).unwrap())
            });
        }
    }
    g.finish();
}

fn inits(c: &mut Criterion) {
    let mut g = c.benchmark_group("init");
    let variants = [
        ("strided", Init::Strided),
        ("kmeans++", Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 3 }),
        ("standard_normal", Init::StandardNormal),
    ];
    for (m, l) in [(500usize, 25usize), (125, 20), (40, 8)] {
        let dm = input(m);
        for (name, init) in variants {
            let mut reducer = Reducer::<3>::new(ReducerOptions { init, ..Default::default() }).unwrap();
            reducer.reduce(&dm, l).unwrap(); // the standard-normal set is computed once and cached
            g.bench_function(BenchmarkId::new(name, format!("{m}->{l}")), |b| {
                b.iter(|| reducer.reduce(black_box(&dm), l).unwrap())
            });
        }
    }
    g.finish();
}

/// The three-start race of `ReducerOptions::thorough()`, against the single default start.
fn race(c: &mut Criterion) {
    let mut g = c.benchmark_group("race");
    for (m, l) in [(500usize, 25usize), (125, 20), (40, 8)] {
        let dm = input(m);
        let mut reducer = Reducer::<3>::new(ReducerOptions::thorough()).unwrap();
        reducer.reduce(&dm, l).unwrap();
        g.bench_function(BenchmarkId::new("thorough", format!("{m}->{l}")), |b| {
            b.iter(|| reducer.reduce(black_box(&dm), l).unwrap())
        });
    }
    g.finish();
}

fn warm_start(c: &mut Criterion) {
    let mut g = c.benchmark_group("warm_start");
    let dm = input(500);
    let mut reducer = Reducer::<3>::default();
    let previous = reducer.reduce(&dm, 25).unwrap().mixture;
    let motion = |x: &Vector<3>| {
        let c = (x[2] * 0.5).cos();
        Vector::<3>::new(x[0] + 30.0 * c, 1.05 * x[1] - 1.0 + 2e-4 * (x[0] - 400.0).powi(2), x[2] + 0.01)
    };
    let next = dm.map(motion).unwrap();
    let start = previous.map(motion).unwrap();
    g.bench_function("cold 500->25", |b| b.iter(|| reducer.reduce(black_box(&next), 25).unwrap()));
    g.bench_function("warm 500->25", |b| b.iter(|| reducer.reduce_from(black_box(&next), &start).unwrap()));
    g.finish();
}

fn kernel(c: &mut Criterion) {
    let mut g = c.benchmark_group("kernel_500x25");
    let (white, _) = input(500).whiten();
    let mut objective = Objective::<3>::new();
    objective.set_target(&white);
    let x: Vec<f64> =
        (0..25).flat_map(|i| white.points()[i * 20].iter().copied().collect::<Vec<_>>()).collect();
    let mut grad = vec![0.0; x.len()];
    g.bench_function("dm-reduce value_gradient", |b| {
        b.iter(|| objective.value_gradient(black_box(&x), &mut grad))
    });
    let mut hess = vec![0.0; x.len() * x.len()];
    g.bench_function("dm-reduce hessian", |b| b.iter(|| objective.hessian(black_box(&x), &mut hess)));
    g.bench_function("dm-reduce value_gradient_hessian (fused)", |b| {
        b.iter(|| objective.value_gradient_hessian(black_box(&x), &mut grad, &mut hess))
    });
    g.bench_function("dm-reduce set_target (self term)", |b| {
        b.iter(|| objective.set_target(black_box(&white)))
    });
    let xm = DiracMixture::uniform(x.chunks(3).map(Vector::<3>::from_column_slice).collect()).unwrap();
    let c_self = self_term(&white, Form::MeanMatched).unwrap();
    let mut gv = vec![Vector::<3>::zeros(); 25];
    g.bench_function("dirac-mixture distance_with_gradient_cached", |b| {
        b.iter(|| {
            distance_with_gradient_cached(black_box(&xm), &white, Form::MeanMatched, c_self, &mut gv).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, reduce_sizes, solvers, inits, race, warm_start, kernel);
criterion_main!(benches);
