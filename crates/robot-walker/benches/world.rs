//! World queries (point-in-obstacle, motion-segment check) and the value function, on the paper
//! scenario and on synthetic maps with many non-convex obstacles, against a BVH-free baseline.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use robot_walker::Scenario;
use robot_walker::geometry::{Point, Polygon, World};
use robot_walker::value::State;
use std::hint::black_box;

/// A deterministic low-discrepancy sequence in [0, 1)^2 (no RNG needed for a benchmark input).
fn halton(i: usize) -> (f64, f64) {
    fn radical(mut n: usize, base: usize) -> f64 {
        let (mut f, mut r) = (1.0, 0.0);
        while n > 0 {
            f /= base as f64;
            r += f * (n % base) as f64;
            n /= base;
        }
        r
    }
    (radical(i + 1, 2), radical(i + 1, 3))
}

/// `side x side` L-shaped obstacles (6 vertices each) on a 200 mm grid.
fn grid_world(side: usize) -> (World, f64) {
    let mut polygons = Vec::with_capacity(side * side);
    for i in 0..side {
        for j in 0..side {
            let (x, y) = (200.0 * i as f64, 200.0 * j as f64);
            let v = [(0.0, 0.0), (100.0, 0.0), (100.0, 40.0), (40.0, 40.0), (40.0, 100.0), (0.0, 100.0)];
            polygons.push(Polygon::new(v.iter().map(|&(a, b)| Point::new(x + a, y + b)).collect()).unwrap());
        }
    }
    (World::new(polygons).unwrap(), 200.0 * side as f64)
}

fn bench_world(c: &mut Criterion) {
    let queries = 1000;
    let mut group = c.benchmark_group("world");
    group.throughput(Throughput::Elements(queries as u64));
    for side in [2usize, 10, 32] {
        let (world, extent) = grid_world(side);
        let points: Vec<Point> =
            (0..queries).map(halton).map(|(a, b)| Point::new(a * extent, b * extent)).collect();
        let n = side * side;
        group.bench_with_input(BenchmarkId::new("obstacle_at", n), &points, |b, pts| {
            b.iter(|| pts.iter().filter(|&&p| world.obstacle_at(black_box(p)).is_some()).count())
        });
        group.bench_with_input(BenchmarkId::new("crossing_rule_all_polygons", n), &points, |b, pts| {
            b.iter(|| {
                pts.iter()
                    .filter(|&&p| world.obstacles().iter().any(|poly| poly.contains(black_box(p))))
                    .count()
            })
        });
        let steps: Vec<(Point, Point)> = points
            .iter()
            .enumerate()
            .map(|(i, &p)| {
                let a = 2.0 * std::f64::consts::PI * halton(i + 7919).0;
                (p, p + Point::new(a.cos(), a.sin()) * 60.0)
            })
            .collect();
        group.bench_with_input(BenchmarkId::new("segment_hit_60mm", n), &steps, |b, s| {
            b.iter(|| {
                s.iter().filter(|&&(p, q)| world.segment_hit(black_box(p), black_box(q)).is_some()).count()
            })
        });
    }
    group.finish();
}

fn bench_value(c: &mut Criterion) {
    let scenario =
        Scenario::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/paper-fig2.toml")).unwrap();
    let g = scenario.value_function();
    let states: Vec<State> = (0..1000)
        .map(|i| {
            let (a, b) = halton(i);
            State::new(-100.0 + 2200.0 * a, -300.0 + 1400.0 * b, 6.0 * halton(i + 101).0 - 3.0)
        })
        .collect();
    let mut group = c.benchmark_group("value");
    group.throughput(Throughput::Elements(states.len() as u64));
    group.bench_function("stage_value_paper_fig2", |b| {
        b.iter(|| states.iter().map(|x| g.stage_value(black_box(x))).sum::<f64>())
    });
    group.finish();
}

/// One decision's detour lattice on `u-pocket` with the cost-to-go (w = 3): in front of the
/// pocket (every sample charged, the whole lattice and its filters) and on the free path before
/// it (the early exit), against the cost of one terminal value.
fn bench_lattice(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/u-pocket.toml");
    let text =
        std::fs::read_to_string(path).unwrap() + "terminal = \"cost_to_go\"\ncost_to_go_weight = 3.0\n";
    let config =
        robot_walker::ScenarioConfig::from_toml_str_without(&text, path, robot_walker::scenario::LAYER_KEYS)
            .unwrap();
    let scenario = config.validate().unwrap();
    let radius = scenario.prediction_radius(7);
    let g = scenario.value_function();
    let mut group = c.benchmark_group("cost_to_go");
    for (name, x) in [("lattice_in_front_of_pocket", 700.0), ("lattice_free_path", 200.0)] {
        group.bench_function(name, |b| {
            b.iter(|| g.clone().with_cost_to_go_lattice(black_box(Point::new(x, 0.0)), radius))
        });
    }
    let state = State::new(700.0, 30.0, 0.1);
    group.bench_function("terminal_value", |b| b.iter(|| g.terminal_value(black_box(&state))));
    group.finish();
}

criterion_group!(benches, bench_world, bench_value, bench_lattice);
criterion_main!(benches);
