//! Decision time of the four controllers of the paper on the built-in walker-like problem.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

#[path = "support/toy.rs"]
mod toy;

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use dirac_mixture::lbfgs::LbfgsOptions;
use dm_reduce::{Reducer, ReducerOptions};
use nmpc_tree::{
    ComponentSchedule, DEFAULT_NOISE_COMPONENTS, DiracMixturePropagator, Gaussian, GaussianPropagator,
    PointPropagator, SearchOptions, TreeSearch, brute_force,
};

fn decisions(c: &mut Criterion) {
    let value = toy::PathValue::default();
    let inputs = toy::inputs();
    let cold = |horizon| SearchOptions { warm_start: false, ..SearchOptions::new(horizon) };

    let pds_prior = toy::start_belief(25);
    let mut pds = DiracMixturePropagator::new(
        toy::model(),
        Reducer::<3>::default(),
        ComponentSchedule::pds(),
        DEFAULT_NOISE_COMPONENTS,
    )
    .unwrap();
    let dm_prior = toy::start_belief(20);
    let mut constant = DiracMixturePropagator::new(
        toy::model(),
        Reducer::<3>::default(),
        ComponentSchedule::constant(20, 4).unwrap(),
        DEFAULT_NOISE_COMPONENTS,
    )
    .unwrap();
    let mut ekf = GaussianPropagator::new(toy::model(), 100, 1).unwrap();
    let ekf_prior = Gaussian::new(pds_prior.mean(), pds_prior.covariance()).unwrap();
    let mut det = PointPropagator::new(toy::model());
    let det_prior = pds_prior.mean();

    // Nodes expanded vs brute force (printed once; the figures go to docs/benchmarks.md).
    let report = |name: &str, bb: nmpc_tree::Plan, bf: nmpc_tree::Plan| {
        assert_eq!(bb.inputs, bf.inputs);
        println!(
            "{name}: B&B expanded {} pruned {} propagations {} reductions {} | brute force expanded {} propagations {} reductions {} | plan {:?} value {:.4}",
            bb.stats.nodes_expanded,
            bb.stats.nodes_pruned,
            bb.stats.propagations,
            bb.stats.reductions,
            bf.stats.nodes_expanded,
            bf.stats.propagations,
            bf.stats.reductions,
            bb.inputs,
            bb.value
        );
    };
    let bb = TreeSearch::new(cold(7)).unwrap().plan(&mut pds, &value, &inputs, &pds_prior).unwrap();
    report("pds H=7", bb, brute_force(&mut pds, &value, &inputs, &pds_prior, 7).unwrap());
    let bb = TreeSearch::new(cold(4)).unwrap().plan(&mut constant, &value, &inputs, &dm_prior).unwrap();
    report("constant-dm H=4", bb, brute_force(&mut constant, &value, &inputs, &dm_prior, 4).unwrap());
    let bb = TreeSearch::new(cold(4)).unwrap().plan(&mut ekf, &value, &inputs, &ekf_prior).unwrap();
    report("ekf H=4", bb, brute_force(&mut ekf, &value, &inputs, &ekf_prior, 4).unwrap());
    let bb = TreeSearch::new(cold(8)).unwrap().plan(&mut det, &value, &inputs, &det_prior).unwrap();
    report("deterministic H=8", bb, brute_force(&mut det, &value, &inputs, &det_prior, 8).unwrap());

    let mut group = c.benchmark_group("decision");
    let mut search = TreeSearch::new(cold(7)).unwrap();
    group.bench_function("pds_h7", |b| {
        b.iter(|| search.plan(&mut pds, &value, &inputs, black_box(&pds_prior)).unwrap())
    });
    let mut search = TreeSearch::new(SearchOptions { warm_start: true, ..SearchOptions::new(7) }).unwrap();
    search.plan(&mut pds, &value, &inputs, &pds_prior).unwrap();
    group.bench_function("pds_h7_warm_start", |b| {
        b.iter(|| search.plan(&mut pds, &value, &inputs, black_box(&pds_prior)).unwrap())
    });
    let loose = ReducerOptions {
        lbfgs: LbfgsOptions { gradient_tolerance: 1e-4, ..ReducerOptions::default().lbfgs },
        ..ReducerOptions::default()
    };
    let mut pds_loose = DiracMixturePropagator::new(
        toy::model(),
        Reducer::<3>::new(loose).unwrap(),
        ComponentSchedule::pds(),
        DEFAULT_NOISE_COMPONENTS,
    )
    .unwrap();
    let mut search = TreeSearch::new(cold(7)).unwrap();
    group.bench_function("pds_h7_reducer_tol_1e-4", |b| {
        b.iter(|| search.plan(&mut pds_loose, &value, &inputs, black_box(&pds_prior)).unwrap())
    });
    let mut search = TreeSearch::new(cold(4)).unwrap();
    group.bench_function("constant_dm_h4", |b| {
        b.iter(|| search.plan(&mut constant, &value, &inputs, black_box(&dm_prior)).unwrap())
    });
    let mut search = TreeSearch::new(cold(4)).unwrap();
    group.bench_function("ekf_h4_mc100", |b| {
        b.iter(|| search.plan(&mut ekf, &value, &inputs, black_box(&ekf_prior)).unwrap())
    });
    let mut search = TreeSearch::new(cold(8)).unwrap();
    group.bench_function("deterministic_h8", |b| {
        b.iter(|| search.plan(&mut det, &value, &inputs, black_box(&det_prior)).unwrap())
    });
    group.bench_function("deterministic_h8_brute_force", |b| {
        b.iter(|| brute_force(&mut det, &value, &inputs, black_box(&det_prior), 8).unwrap())
    });
    group.finish();
}

criterion_group!(benches, decisions);
criterion_main!(benches);
