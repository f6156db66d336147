//! Behaviour of the reducer through its public API.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use dirac_mixture::distance::{Form, distance};
use dirac_mixture::lbfgs::LbfgsOptions;
use dirac_mixture::{DiracMixture, Matrix, Vector, Whitening};
use dm_reduce::{Error, Init, Reduce, Reducer, ReducerOptions, Solver};
use proptest::prelude::*;

#[path = "support/synthetic.rs"]
mod synthetic;
use synthetic::{by_kind, posterior_like, random_mixture};

/// Distance of `reduced` to `input`, measured in the input's whitened coordinates (what the
/// reducer minimises).
fn white_distance<const D: usize>(reduced: &DiracMixture<D>, input: &DiracMixture<D>) -> f64 {
    let w = Whitening::of(input);
    distance(&w.whiten(reduced), &w.whiten(input), Form::MeanMatched).unwrap()
}

fn mean_error<const D: usize>(reduced: &DiracMixture<D>, input: &DiracMixture<D>) -> f64 {
    let scale = input.mean().norm() + input.covariance().trace().sqrt();
    (reduced.mean() - input.mean()).norm() / scale
}

/// The distance of the (re-centred) initial set, i.e. where the optimiser starts.
fn strided_start<const D: usize>(input: &DiracMixture<D>, count: usize) -> DiracMixture<D> {
    let m = input.len();
    let mut pts: Vec<Vector<D>> = (0..count).map(|i| input.points()[i * m / count]).collect();
    let shift = input.mean() - pts.iter().fold(Vector::<D>::zeros(), |a, p| a + p) / count as f64;
    pts.iter_mut().for_each(|p| *p += shift);
    DiracMixture::uniform(pts).unwrap()
}

fn random_subset<const D: usize>(input: &DiracMixture<D>, count: usize, seed: u64) -> DiracMixture<D> {
    // A deterministic pseudo-random subset (distinct indices), re-centred onto the input mean so
    // that the comparison is with the same (mean-matched) distance.
    let m = input.len();
    let mut idx: Vec<usize> = (0..m).collect();
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    for i in (1..m).rev() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        idx.swap(i, (s % (i as u64 + 1)) as usize);
    }
    let mut pts: Vec<Vector<D>> = idx[..count].iter().map(|&j| input.points()[j]).collect();
    let shift = input.mean() - pts.iter().fold(Vector::<D>::zeros(), |a, p| a + p) / count as f64;
    pts.iter_mut().for_each(|p| *p += shift);
    DiracMixture::uniform(pts).unwrap()
}

fn check_reduction<const D: usize>(m: usize, l: usize, seed: u64) {
    let input = random_mixture::<D>(m, seed);
    let mut reducer = Reducer::<D>::default();
    let r = reducer.reduce(&input, l).unwrap();
    assert_eq!(r.mixture.len(), l);
    assert!(r.mixture.is_uniform());
    assert!(mean_error(&r.mixture, &input) < 1e-12, "mean error {}", mean_error(&r.mixture, &input));
    let d = white_distance(&r.mixture, &input);
    assert!((d - r.report.distance).abs() <= 1e-9 * d.abs().max(1e-6), "report {} vs {d}", r.report.distance);
    let d_start = white_distance(&strided_start(&input, l), &input);
    assert!(d <= d_start, "{d} above the initial guess {d_start}");
    // A local optimiser need not beat every other start (the objective has many local minima:
    // m = 20, L = 2, seed 547 in 2-D lands 0.5 % above a random subset), but started from a
    // random subset it must improve on that subset.
    let random = random_subset(&input, l, seed);
    let d_random = white_distance(&random, &input);
    let from_random = reducer.reduce_from(&input, &random).unwrap();
    let d_from_random = white_distance(&from_random.mixture, &input);
    assert!(mean_error(&from_random.mixture, &input) < 1e-12);
    assert!(d_from_random <= d_random, "{d_from_random} above its random start {d_random}");
}

#[test]
fn a_local_minimum_above_a_random_subset_is_still_below_its_start() {
    check_reduction::<2>(20, 2, 547);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn reduction_beats_start_and_random_subset_1d(m in 6usize..80, frac in 0.05f64..0.6, seed in 0u64..1000) {
        check_reduction::<1>(m, ((m as f64 * frac) as usize).clamp(2, m - 1), seed);
    }

    #[test]
    fn reduction_beats_start_and_random_subset_2d(m in 6usize..80, frac in 0.05f64..0.6, seed in 0u64..1000) {
        check_reduction::<2>(m, ((m as f64 * frac) as usize).clamp(2, m - 1), seed);
    }

    #[test]
    fn reduction_beats_start_and_random_subset_3d(m in 6usize..80, frac in 0.05f64..0.6, seed in 0u64..1000) {
        check_reduction::<3>(m, ((m as f64 * frac) as usize).clamp(2, m - 1), seed);
    }

    #[test]
    fn reduction_beats_start_and_random_subset_4d(m in 6usize..60, frac in 0.05f64..0.6, seed in 0u64..1000) {
        check_reduction::<4>(m, ((m as f64 * frac) as usize).clamp(2, m - 1), seed);
    }

    /// Any finite input: a typed result, never a panic; when it succeeds, the invariants hold.
    #[test]
    fn no_panic_on_finite_input(
        raw in proptest::collection::vec((-1e6f64..1e6, -1e-3f64..1e-3, 0.0f64..10.0), 1..40),
        dup in 0usize..4,
        count in 0usize..45,
    ) {
        let mut points: Vec<Vector<2>> = raw.iter().map(|&(a, b, _)| Vector::<2>::new(a, b)).collect();
        let mut weights: Vec<f64> = raw.iter().map(|&(_, _, w)| w).collect();
        for k in 0..dup.min(points.len()) {
            points.push(points[k]);
            weights.push(weights[k]);
        }
        if let Ok(input) = DiracMixture::new(points, weights) {
            let mut reducer = Reducer::<2>::default();
            match reducer.reduce(&input, count) {
                Ok(r) => {
                    prop_assert!(count > 0);
                    prop_assert_eq!(r.mixture.len(), count.min(input.len()));
                    let scale = input.mean().norm() + input.covariance().trace().sqrt() + 1.0;
                    prop_assert!((r.mixture.mean() - input.mean()).norm() <= 1e-12 * scale);
                }
                Err(e) => prop_assert_eq!(e, Error::ZeroCount),
            }
        }
    }
}

#[test]
fn posterior_like_sizes_converge_with_exact_mean() {
    let mut reducer = Reducer::<3>::default();
    for (m, l) in [(250usize, 20usize), (70, 8), (40, 8)] {
        let input = posterior_like(m, 5 + m as u64);
        let r = reducer.reduce(&input, l).unwrap();
        assert!(r.report.converged);
        assert!(mean_error(&r.mixture, &input) < 1e-12);
        assert!(
            r.report.distance > 0.0 && r.report.distance < white_distance(&strided_start(&input, l), &input)
        );
    }
}

/// Every benchmark input kind (unimodal, two modes of unequal mass, clustered tree-node
/// products) converges with the exact mean, and the thorough preset is never above the default
/// (its race starts with the default's start and keeps the lowest).
#[test]
fn every_input_kind_converges_and_thorough_is_no_worse() {
    let mut single = Reducer::<3>::default();
    let mut thorough = Reducer::<3>::new(ReducerOptions::thorough()).unwrap();
    for kind in ["posterior", "gaussian", "bimodal", "tree"] {
        for (m, l) in [(125usize, 20usize), (40, 8)] {
            let input = by_kind(kind, m, 77 + m as u64).unwrap();
            let a = single.reduce(&input, l).unwrap();
            let b = thorough.reduce(&input, l).unwrap();
            for r in [&a, &b] {
                assert!(r.report.converged, "{kind} {m}->{l}");
                assert!(mean_error(&r.mixture, &input) < 1e-12, "{kind} {m}->{l}");
                assert!(r.report.distance < white_distance(&strided_start(&input, l), &input));
            }
            assert!(b.report.distance <= a.report.distance, "{kind} {m}->{l}");
            assert!(b.report.evaluations > a.report.evaluations);
        }
    }
    assert!(by_kind("no such kind", 10, 1).is_none());
}

/// `max_step` bounds how far a point moves per trust-region iteration: after `k` iterations no
/// point is farther than `k * max_step` (whitened) from where it started.
#[test]
fn max_step_bounds_every_move() {
    let input = posterior_like(125, 3);
    let l = 20;
    let free = Reducer::<3>::default().reduce(&input, l).unwrap();
    let options = ReducerOptions { max_step: 0.05, ..Default::default() };
    let r = Reducer::<3>::new(options).unwrap().reduce(&input, l).unwrap();
    assert!(r.report.converged);
    let start = strided_start(&input, l);
    assert!(r.report.distance < white_distance(&start, &input));
    let w = Whitening::of(&input);
    let moved = r
        .mixture
        .points()
        .iter()
        .zip(start.points())
        .map(|(a, b)| (w.to_white(a) - w.to_white(b)).norm())
        .fold(0.0, f64::max);
    // (+ 1e-2: coinciding start points are separated by up to 1e-3 per coordinate first.)
    assert!(
        moved <= r.report.iterations as f64 * 0.05 + 1e-2,
        "{moved} in {} iterations",
        r.report.iterations
    );
    assert!(moved > 0.05, "the points did travel, {moved}");
    assert!(r.report.iterations > free.report.iterations);
}

/// Covariance: the distance does not constrain it; in whitened coordinates the reduced set's
/// covariance stays within 0.25 (spectral norm) of the identity at these sizes, which is the
/// tolerance we document.
#[test]
fn covariance_close_in_whitened_coordinates() {
    let mut reducer = Reducer::<3>::default();
    for (m, l) in [(500usize, 25usize), (250, 20), (125, 20), (100, 14), (70, 8), (40, 8)] {
        let input = posterior_like(m, 1000 + m as u64);
        let r = reducer.reduce(&input, l).unwrap();
        let w = Whitening::of(&input);
        let c = w.whiten(&r.mixture).covariance() - Matrix::<3>::identity();
        let norm = c.symmetric_eigenvalues().abs().max();
        assert!(norm < 0.25, "{m}->{l}: |C_white - I| = {norm}");
    }
}

#[test]
fn deterministic_bit_for_bit_and_independent_of_history() {
    let input = posterior_like(300, 3);
    let mut fresh = Reducer::<3>::default();
    let a = fresh.reduce(&input, 20).unwrap();
    let mut used = Reducer::<3>::default();
    for (m, l) in [(100usize, 7usize), (40, 20), (500, 25)] {
        used.reduce(&posterior_like(m, 9), l).unwrap();
    }
    let b = used.reduce(&input, 20).unwrap();
    let c = fresh.reduce(&input, 20).unwrap();
    for r in [&b, &c] {
        assert_eq!(r.report, a.report);
        for (p, q) in r.mixture.points().iter().zip(a.mixture.points()) {
            for k in 0..3 {
                assert_eq!(p[k].to_bits(), q[k].to_bits());
            }
        }
    }
}

#[test]
fn trivial_counts() {
    let input = posterior_like(30, 1);
    let mut reducer = Reducer::<3>::default();
    assert_eq!(reducer.reduce(&input, 0), Err(Error::ZeroCount));
    let one = reducer.reduce(&input, 1).unwrap();
    assert_eq!(one.mixture.points(), &[input.mean()]);
    assert!(one.report.distance > 0.0);
    for count in [30, 31, 1000] {
        let same = reducer.reduce(&input, count).unwrap();
        assert_eq!(same.mixture, input);
        assert_eq!(same.report.distance.to_bits(), 0.0f64.to_bits());
    }
    // reduce_from follows the same rules through the size of the start set.
    let same = reducer.reduce_from(&input, &input).unwrap();
    assert_eq!(same.mixture, input);
}

#[test]
fn warm_start_is_cheaper_and_no_worse() {
    let mut reducer = Reducer::<3>::default();
    let input = posterior_like(500, 11);
    let cold = reducer.reduce(&input, 25).unwrap();
    // The next control step: the belief pushed through a mildly nonlinear motion, and the
    // previous reduced set pushed through the same motion as the warm start.
    let motion = |x: &Vector<3>| {
        let c = (x[2] * 0.5).cos();
        Vector::<3>::new(x[0] + 30.0 * c, 1.05 * x[1] - 1.0 + 2e-4 * (x[0] - 400.0).powi(2), x[2] + 0.01)
    };
    let moved = input.map(motion).unwrap();
    let start = cold.mixture.map(motion).unwrap();
    let warm = reducer.reduce_from(&moved, &start).unwrap();
    let cold_moved = reducer.reduce(&moved, 25).unwrap();
    assert!(warm.report.converged);
    assert!(warm.report.evaluations < cold_moved.report.evaluations);
    // (MeanMatched is the distance only between sets with equal means: compare with the start
    // moved onto the input's mean, which is where the reducer starts.)
    let shift = moved.mean() - start.mean();
    let d_start = white_distance(&start.map(|x| x + shift).unwrap(), &moved);
    assert!(warm.report.distance <= d_start * (1.0 + 1e-12), "{} vs start {d_start}", warm.report.distance);
    assert!(mean_error(&warm.mixture, &moved) < 1e-12);
}

/// Whitening makes the result equivariant under affine maps of the input (up to rounding).
#[test]
fn affine_equivariance_from_whitening() {
    let input = random_mixture::<2>(60, 4);
    let a = Matrix::<2>::new(1000.0, 0.0, 3.0, 0.001);
    let b = Vector::<2>::new(-5.0, 7.0);
    let mapped = input.affine(&a, &b).unwrap();
    let mut reducer = Reducer::<2>::default();
    let r1 = reducer.reduce(&input, 9).unwrap();
    let r2 = reducer.reduce(&mapped, 9).unwrap();
    assert!((r1.report.distance - r2.report.distance).abs() < 1e-6 * r1.report.distance);
}

#[test]
fn every_solver_and_init_improves_on_its_start() {
    let input = posterior_like(120, 21);
    let d_start = white_distance(&strided_start(&input, 12), &input);
    for solver in [
        Solver::Lbfgs,
        Solver::Newton,
        Solver::LbfgsThenNewton,
        Solver::Hybrid { lbfgs_iterations: 10, rounds: 20 },
        Solver::TrustRegion,
    ] {
        // Pure Newton walks from far away with damped steps: give it room.
        let mut reducer =
            Reducer::<3>::new(ReducerOptions { solver, newton_iterations: 200, ..Default::default() })
                .unwrap();
        let r = reducer.reduce(&input, 12).unwrap();
        assert!(r.report.converged, "{solver:?}");
        assert!(r.report.distance < d_start, "{solver:?}");
        assert!(mean_error(&r.mixture, &input) < 1e-12);
    }
    for init in [Init::KMeansPlusPlus { seed: 3, lloyd_iterations: 2 }, Init::StandardNormal] {
        let mut reducer = Reducer::<3>::new(ReducerOptions { init, ..Default::default() }).unwrap();
        let r = reducer.reduce(&input, 12).unwrap();
        assert!(r.report.converged, "{init:?}");
        assert!(mean_error(&r.mixture, &input) < 1e-12);
    }
    let mut coarse = Reducer::<3>::new(ReducerOptions { coarse_factor: 3, ..Default::default() }).unwrap();
    let r = coarse.reduce(&input, 12).unwrap();
    assert!(r.report.distance < d_start && mean_error(&r.mixture, &input) < 1e-12);
}

/// The race runs every start exactly as a single-start reducer with that initialisation would
/// and keeps the lowest: its distance is the minimum of theirs, bit for bit, and its cost their sum.
#[test]
fn race_keeps_the_best_of_its_starts() {
    let starts = [Init::Strided, Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 3 }, Init::StandardNormal];
    for (m, l, seed) in [(125usize, 20usize, 2125u64), (100, 14, 4100), (60, 8, 7)] {
        let input = posterior_like(m, seed);
        let singles: Vec<_> = starts
            .iter()
            .map(|&init| {
                Reducer::<3>::new(ReducerOptions { init, ..Default::default() })
                    .unwrap()
                    .reduce(&input, l)
                    .unwrap()
            })
            .collect();
        let options = ReducerOptions { race_starts: starts[1..].to_vec(), ..Default::default() };
        let raced = Reducer::<3>::new(options.clone()).unwrap().reduce(&input, l).unwrap();
        let best = singles.iter().map(|r| r.report.distance).fold(f64::INFINITY, f64::min);
        assert_eq!(raced.report.distance.to_bits(), best.to_bits(), "{m}->{l}");
        let winner = singles.iter().find(|r| r.report.distance.to_bits() == best.to_bits()).unwrap();
        assert_eq!(raced.mixture, winner.mixture);
        let evaluations: usize = singles.iter().map(|r| r.report.evaluations).sum();
        assert_eq!(raced.report.evaluations, evaluations);
        assert!(raced.report.converged && mean_error(&raced.mixture, &input) < 1e-12);
        // Deterministic, and a truncated race still converges and beats the start.
        let again = Reducer::<3>::new(options.clone()).unwrap().reduce(&input, l).unwrap();
        assert_eq!(again, raced);
        let truncated = Reducer::<3>::new(ReducerOptions { race_iterations: 3, ..options })
            .unwrap()
            .reduce(&input, l)
            .unwrap();
        assert!(truncated.report.converged);
        assert!(truncated.report.distance < white_distance(&strided_start(&input, l), &input));
    }
}

/// Copies of a component (as left by resampling) are merged into one target point with the
/// summed weight: the same problem, so the same result as on the merged input, to rounding.
#[test]
fn duplicates_are_merged_without_changing_the_problem() {
    let base = random_mixture::<3>(40, 17);
    let mut points = base.points().to_vec();
    let mut weights = base.weights().to_vec();
    for i in (0..40).step_by(3) {
        points.push(base.points()[i]);
        weights.push(base.weights()[i]);
    }
    let with_copies = DiracMixture::new(points, weights).unwrap();
    let merged_weights: Vec<f64> =
        (0..40).map(|i| base.weights()[i] * if i % 3 == 0 { 2.0 } else { 1.0 }).collect();
    let merged = DiracMixture::new(base.points().to_vec(), merged_weights).unwrap();
    let start = strided_start(&base, 7);
    let mut reducer = Reducer::<3>::default();
    let a = reducer.reduce_from(&with_copies, &start).unwrap();
    let b = reducer.reduce_from(&merged, &start).unwrap();
    assert!((a.report.distance - b.report.distance).abs() <= 1e-9 * b.report.distance);
    // And the reported distance is the distance to the input with its copies.
    let d = white_distance(&a.mixture, &with_copies);
    assert!((d - a.report.distance).abs() <= 1e-9 * d);
    // The same minimum, possibly reached with the points in another order (rounding differs
    // along the way): every point of one result has a counterpart in the other.
    let w = Whitening::of(&merged);
    for p in a.mixture.points() {
        let nearest = b
            .mixture
            .points()
            .iter()
            .map(|q| (w.to_white(p) - w.to_white(q)).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(nearest <= 1e-5, "{p}: nearest counterpart {nearest} away (whitened)");
    }
}

#[test]
fn error_variants() {
    // ZeroCount.
    let input = posterior_like(20, 2);
    assert_eq!(Reducer::<3>::default().reduce(&input, 0), Err(Error::ZeroCount));
    // InvalidOption, one per checked field.
    let bad = [
        ReducerOptions {
            lbfgs: LbfgsOptions { memory: 0, ..ReducerOptions::default().lbfgs },
            ..Default::default()
        },
        ReducerOptions {
            lbfgs: LbfgsOptions { gradient_tolerance: f64::NAN, ..ReducerOptions::default().lbfgs },
            ..Default::default()
        },
        ReducerOptions {
            lbfgs: LbfgsOptions { relative_tolerance: -1.0, ..ReducerOptions::default().lbfgs },
            ..Default::default()
        },
        ReducerOptions {
            solver: Solver::Lbfgs,
            lbfgs: LbfgsOptions { max_iterations: 0, ..ReducerOptions::default().lbfgs },
            ..Default::default()
        },
        ReducerOptions { solver: Solver::Newton, newton_iterations: 0, ..Default::default() },
        ReducerOptions { newton_gradient_tolerance: f64::INFINITY, ..Default::default() },
        ReducerOptions { max_step: 0.0, ..Default::default() },
        ReducerOptions { solver: Solver::Hybrid { lbfgs_iterations: 0, rounds: 3 }, ..Default::default() },
    ];
    let names = [
        "lbfgs.memory",
        "lbfgs.gradient_tolerance",
        "lbfgs.relative_tolerance",
        "lbfgs.max_iterations",
        "newton_iterations",
        "newton_gradient_tolerance",
        "max_step",
        "solver",
    ];
    for (options, expected) in bad.into_iter().zip(names) {
        match Reducer::<3>::new(options) {
            Err(Error::InvalidOption { name, .. }) => assert_eq!(name, expected),
            other => panic!("expected InvalidOption({expected}), got {other:?}"),
        }
    }
    // Mixture (from dirac-mixture): coordinates so large that the covariance overflows.
    let huge = DiracMixture::uniform(vec![
        Vector::<2>::new(-1e200, 0.0),
        Vector::<2>::new(1e200, 1.0),
        Vector::<2>::new(0.0, 2.0),
    ])
    .unwrap();
    match Reducer::<2>::default().reduce(&huge, 2) {
        Err(Error::Mixture(dirac_mixture::Error::NonFiniteArgument { .. })) => {}
        other => panic!("expected Mixture(NonFiniteArgument), got {other:?}"),
    }
}

/// The planners' reducer (`ReducerOptions::planning`, at most `PLANNING_ITERATIONS`
/// trust-region iterations): the contract holds (count, equal weights, exact mean), it stops
/// where it says, and its distance stays within a small factor of the converged reduction's on
/// the inputs a tree search reduces (tree-node-like clusters and particle posteriors).
#[test]
fn planning_reductions_keep_the_contract_and_stay_near_the_converged_distance() {
    use dm_reduce::PLANNING_ITERATIONS;
    let mut capped = Reducer::<3>::new(ReducerOptions::planning()).unwrap();
    let mut converged = Reducer::<3>::default();
    let mut ratios = Vec::new();
    for (kind, m, l) in [("tree", 125, 20), ("tree", 100, 14), ("tree", 70, 8), ("posterior", 500, 25)] {
        for seed in 0..6u64 {
            let input = by_kind(kind, m, 7000 + seed).unwrap();
            let a = capped.reduce(&input, l).unwrap();
            let b = converged.reduce(&input, l).unwrap();
            assert_eq!(a.mixture.len(), l);
            assert!(a.mixture.weights().iter().all(|&w| (w - 1.0 / l as f64).abs() < 1e-15));
            assert!((a.mixture.mean() - input.mean()).norm() < 1e-9 * (1.0 + input.mean().norm()));
            assert!(a.report.iterations <= PLANNING_ITERATIONS, "{kind} {m}->{l}: {:?}", a.report);
            assert!(
                b.report.converged && b.report.iterations > PLANNING_ITERATIONS,
                "{kind} {m}->{l}: {:?}",
                b.report
            );
            let ratio = a.report.distance / b.report.distance;
            assert!(
                ratio < 4.0,
                "{kind} {m}->{l} seed {seed}: capped {} vs converged {}",
                a.report.distance,
                b.report.distance
            );
            ratios.push(ratio);
        }
    }
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    assert!(median > 1.0 && median < 1.8, "median distance ratio {median}");
}

/// A flag set from another thread while a long reduction runs stops it with `Cancelled`; the
/// same reducer then reduces as if nothing had happened.
#[test]
fn a_cancel_flag_set_mid_reduction_stops_it() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let points: Vec<Vector<3>> = (0..20_000)
        .map(|i| {
            let t = f64::from(i) * 0.001;
            Vector::<3>::new(t.sin() * 3.0, (t * 1.7).cos(), t.fract())
        })
        .collect();
    let input = DiracMixture::uniform(points).unwrap();
    let flag = Arc::new(AtomicBool::new(false));
    let mut reducer = Reducer::<3>::default();
    reducer.set_cancel(Some(Arc::clone(&flag)));
    let setter = {
        let flag = Arc::clone(&flag);
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(100));
            flag.store(true, Ordering::Relaxed);
        })
    };
    let result = reducer.reduce(&input, 300);
    setter.join().unwrap();
    assert_eq!(result.unwrap_err(), dm_reduce::Error::Cancelled);
    reducer.set_cancel(None);
    let small = DiracMixture::uniform(input.points()[..500].to_vec()).unwrap();
    let after = reducer.reduce(&small, 10).unwrap();
    let fresh = Reducer::<3>::default().reduce(&small, 10).unwrap();
    assert_eq!(after.mixture, fresh.mixture);
}
