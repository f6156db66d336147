//! The Gaussian tail of PDS (`DiracMixturePropagator::with_gaussian_tail`): its moments against
//! the Kalman prediction on a linear model, branch and bound against brute force with it, the
//! point tail unchanged, and its settings checked.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{A, Linear, SortingReducer, ToyValue, inputs, model, prior_mixture};
use estimators::AdditiveNoise;
use nmpc_tree::{
    ComponentSchedule, DiracMixture, DiracMixturePropagator, Error, Matrix, PdsPlanner, Propagator,
    SearchOptions, TreeSearch, Vector, brute_force,
};
use proptest::prelude::*;

/// On a linear model with Gaussian noise the Gaussian tail carries the Kalman prediction's
/// mean and covariance through every tail depth (the noise mixture and the tail's set are
/// both moment-matched), where the point tail keeps the mean and drops the spread.
#[test]
fn the_gaussian_tail_carries_the_kalman_moments() {
    let q = Matrix::<3>::new(0.02, 0.01, 0.0, 0.01, 0.03, 0.0, 0.0, 0.0, 0.01);
    let model = AdditiveNoise::new(Linear, q).unwrap();
    let schedule = ComponentSchedule::new(vec![6, 1, 1, 1]).unwrap();
    let prior = prior_mixture([1.0, -1.0, 0.5], 0.6, 6);
    let sequence = [0.3, -0.2, 0.1, 0.4];
    for points in [4, 7, 12] {
        let mut p =
            DiracMixturePropagator::new(model.clone(), SortingReducer::default(), schedule.clone(), 5)
                .unwrap()
                .with_gaussian_tail(points)
                .unwrap();
        assert_eq!(p.tail_points(), points);
        let a = Matrix::<3>::from_row_slice(&A);
        let (mut m, mut c) = (prior.mean(), prior.covariance());
        let (mut belief, _) = p.root(&prior, 4).unwrap();
        for (depth, u) in sequence.iter().enumerate() {
            p.prepare_expansion(depth, &mut belief).unwrap();
            let propagated = belief.propagated().unwrap().clone();
            if depth >= 1 {
                assert_eq!(propagated.len(), points, "depth {depth}");
                assert!((propagated.mean() - m).norm() < 1e-9, "depth {depth}");
                assert!((propagated.covariance() - c).norm() < 1e-9, "depth {depth}");
            }
            let mut next = belief.clone();
            p.propagate(depth, &belief, u, &mut next).unwrap();
            m = a * m + Vector::<3>::new(0.0, 0.0, *u);
            c = a * c * a.transpose() + q;
            let predicted = next.evaluated();
            assert_eq!(predicted.len(), propagated.len() * 5);
            assert!((predicted.mean() - m).norm() < 1e-9, "points {points} depth {}", depth + 1);
            assert!((predicted.covariance() - c).norm() < 1e-9, "points {points} depth {}", depth + 1);
            assert!(p.deterministic_point(depth + 1, &next).is_none());
            belief = next;
        }
    }
    // The point tail: one point, the noise mean, no spread after depth 1.
    let mut p = DiracMixturePropagator::new(model, SortingReducer::default(), schedule, 5).unwrap();
    assert_eq!(p.tail_points(), 1);
    let (mut belief, _) = p.root(&prior, 4).unwrap();
    for (depth, u) in sequence.iter().enumerate() {
        p.prepare_expansion(depth, &mut belief).unwrap();
        let mut next = belief.clone();
        p.propagate(depth, &belief, u, &mut next).unwrap();
        if depth >= 1 {
            assert_eq!(next.evaluated().len(), 1);
        }
        belief = next;
    }
}

/// A belief with no spread stays a set of coinciding points (a degenerate covariance has a
/// factor), and without process noise the tail is exact.
#[test]
fn a_point_belief_gives_coinciding_tail_points() {
    let model = AdditiveNoise::new(Linear, Matrix::<3>::zeros()).unwrap();
    let schedule = ComponentSchedule::new(vec![1, 1, 1]).unwrap();
    let mut p = DiracMixturePropagator::new(model, SortingReducer::default(), schedule, 1)
        .unwrap()
        .with_gaussian_tail(5)
        .unwrap();
    let prior = DiracMixture::point(Vector::<3>::new(0.5, 0.2, -0.1)).unwrap();
    let (mut belief, _) = p.root(&prior, 3).unwrap();
    p.prepare_expansion(0, &mut belief).unwrap();
    let mut next = belief.clone();
    p.propagate(0, &belief, &0.2, &mut next).unwrap();
    p.prepare_expansion(1, &mut next).unwrap();
    let tail = next.propagated().unwrap();
    assert_eq!(tail.len(), 5);
    let x =
        Matrix::<3>::from_row_slice(&A) * Vector::<3>::new(0.5, 0.2, -0.1) + Vector::<3>::new(0.0, 0.0, 0.2);
    assert!(tail.points().iter().all(|p| (p - x).norm() < 1e-12), "{tail:?}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Random small problems with a Gaussian tail: branch and bound equals brute force bit for
    /// bit, and the tail of one point is the paper's search exactly.
    #[test]
    fn branch_and_bound_with_the_gaussian_tail_equals_brute_force(
        head in 1usize..=2,
        horizon in 2usize..=4,
        first in 2usize..=6,
        points in 2usize..=7,
        input_count in 2usize..=3,
        spread in 0.02f64..0.3,
        obstacle_x in 0.2f64..0.9,
        obstacle_y in -0.3f64..0.3,
        radius in 0.05f64..0.3,
    ) {
        let head = head.min(horizon - 1);
        let mut counts = vec![first; head];
        counts.resize(horizon, 1);
        let schedule = ComponentSchedule::new(counts).unwrap();
        let value = ToyValue { obstacle: [obstacle_x, obstacle_y], radius, turn_cost: 0.05 };
        let u = inputs(input_count, 0.25, 0.4);
        let prior = prior_mixture([0.0, 0.0, 0.0], spread, 12);
        let make = |tail: usize| {
            DiracMixturePropagator::new(model([0.02, 0.02, 0.03]), SortingReducer::default(), schedule.clone(), 3)
                .unwrap()
                .with_gaussian_tail(tail)
                .unwrap()
        };
        let mut p = make(points);
        let reference = brute_force(&mut p, &value, &u, &prior, horizon).unwrap();
        let plan = TreeSearch::new(SearchOptions::new(horizon)).unwrap().plan(&mut p, &value, &u, &prior).unwrap();
        prop_assert_eq!(plan.value.to_bits(), reference.value.to_bits(), "{} vs {}", plan.value, reference.value);
        prop_assert_eq!(&plan.inputs, &reference.inputs);
        let mut point = make(1);
        let mut paper =
            DiracMixturePropagator::new(model([0.02, 0.02, 0.03]), SortingReducer::default(), schedule.clone(), 3).unwrap();
        let a = TreeSearch::new(SearchOptions::new(horizon)).unwrap().plan(&mut point, &value, &u, &prior).unwrap();
        let b = TreeSearch::new(SearchOptions::new(horizon)).unwrap().plan(&mut paper, &value, &u, &prior).unwrap();
        prop_assert_eq!((a.value.to_bits(), a.inputs, a.stats), (b.value.to_bits(), b.inputs, b.stats));
    }
}

/// The planner's setting reaches the propagator, and bad sizes are refused naming the key.
#[test]
fn the_tail_setting_is_checked() {
    for bad in [0, 1001] {
        let e = PdsPlanner::paper().with_gaussian_tail(bad).unwrap_err();
        assert!(matches!(e, Error::InvalidParameter { name: "tail_points", .. }), "{e}");
    }
    let e = DiracMixturePropagator::new(
        model([0.02, 0.02, 0.03]),
        SortingReducer::default(),
        ComponentSchedule::pds(),
        3,
    )
    .unwrap()
    .with_gaussian_tail(0)
    .unwrap_err();
    assert!(e.to_string().contains("tail_points"), "{e}");
    assert_eq!(PdsPlanner::paper().tail_points(), 1);
}
