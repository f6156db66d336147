//! Criterion benches: distance + gradient (500 vs 25 in 3-D) and standard-normal set costs.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use dirac_mixture::distance::{Form, distance_with_gradient, distance_with_gradient_cached, self_term};
use dirac_mixture::gaussian::{SampleKind, SetOptions, standard_normal_set};
use dirac_mixture::{DiracMixture, Vector};
use std::hint::black_box;

fn cloud(n: usize, seed: u64) -> DiracMixture<3> {
    // A deterministic pseudo-random cloud (splitmix64), no RNG crate needed.
    let mut s = seed;
    let mut next = || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    DiracMixture::uniform((0..n).map(|_| Vector::<3>::new(next(), next(), next()) * 4.0).collect()).unwrap()
}

fn bench_distance(c: &mut Criterion) {
    let y = cloud(500, 1);
    let x = cloud(25, 2);
    let mut g = vec![Vector::<3>::zeros(); 25];
    for (name, form) in [("mean-matched", Form::MeanMatched), ("exact-b100", Form::Exact { b_max: 100.0 })] {
        let c_y = self_term(&y, form).unwrap();
        c.bench_function(&format!("distance+gradient 25 vs 500 3-D {name} (target self-term cached)"), |b| {
            b.iter(|| distance_with_gradient_cached(black_box(&x), black_box(&y), form, c_y, &mut g).unwrap())
        });
        c.bench_function(&format!("distance+gradient 25 vs 500 3-D {name} (full)"), |b| {
            b.iter(|| distance_with_gradient(black_box(&x), black_box(&y), form, &mut g).unwrap())
        });
    }
}

fn bench_sets(c: &mut Criterion) {
    // First computation: new (dim, count) keys each iteration would be cached, so time the
    // uncached path by varying nothing and clearing nothing: use `iter_custom` over fresh keys.
    let mut group = c.benchmark_group("standard-normal set");
    group.sample_size(10);
    for kind in [SampleKind::MomentMatched, SampleKind::Optimal] {
        group.bench_function(format!("first computation D=3 L=25 {kind:?}"), |b| {
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                for _ in 0..iters {
                    // The cache is process-wide; a set computed in-process for another key does
                    // not help this one, and computing it again is what a fresh process does.
                    let t = std::time::Instant::now();
                    let set = dirac_mixture::gaussian::compute_uncached(
                        3,
                        25,
                        SetOptions { kind, symmetric: false },
                    )
                    .unwrap();
                    total += t.elapsed();
                    black_box(set);
                }
                total
            })
        });
    }
    // The large-set solver (from LARGE_SET_MIN points on).
    for (dim, count) in [(3usize, 100usize), (2, 250)] {
        group.bench_function(format!("first computation D={dim} L={count} MomentMatched"), |b| {
            b.iter(|| {
                black_box(
                    dirac_mixture::gaussian::compute_uncached(dim, count, SetOptions::default()).unwrap(),
                )
            })
        });
    }
    standard_normal_set(3, 25, SetOptions::default()).unwrap();
    group.bench_function("cached lookup D=3 L=25", |b| {
        b.iter(|| standard_normal_set(black_box(3), black_box(25), SetOptions::default()).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench_distance, bench_sets);
criterion_main!(benches);
