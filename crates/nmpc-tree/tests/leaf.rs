//! The value-to-go estimate at the leaves ([`Leaf::Estimate`]): branch and bound (open loop,
//! parallel, and with measurement branches) against the brute-force twins over the same
//! objective, the objective against its definition, the tie it breaks, and its errors.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{Ranges, SortingReducer, ToyValue, inputs, model, prior_mixture};
use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
use nmpc_tree::branching::{BranchingSearch, MeasurementBranching, brute_force_branching};
use nmpc_tree::leaf::EstimateLeaf;
use nmpc_tree::{
    ComponentSchedule, DiracMixturePropagator, Error, Leaf, PointPropagator, SearchOptions, TreeSearch,
    ValueFunction, brute_force,
};
use proptest::prelude::*;

/// The toy value with an estimate of what follows the horizon: the distance still to go to
/// `goal`, weighted; its bound either the per-stage sum (`tight = false`) or that sum with the
/// estimate's own bound only at the horizon.
#[derive(Debug, Clone)]
struct Estimated {
    toy: ToyValue,
    goal: [f64; 2],
    weight: f64,
    /// The declared bound on the estimate (admissible: >= -0.1).
    estimate_bound: f64,
}

impl ValueFunction<3> for Estimated {
    type Input = [f64; 2];
    fn stage_value(&self, step: usize, x: &Vector<3>, u: &[f64; 2]) -> f64 {
        self.toy.stage_value(step, x, u)
    }
    fn stage_upper_bound(&self, step: usize) -> f64 {
        self.toy.stage_upper_bound(step)
    }
    fn terminal_value(&self, x: &Vector<3>) -> f64 {
        self.toy.terminal_value(x)
    }
    fn terminal_upper_bound(&self) -> f64 {
        self.toy.terminal_upper_bound()
    }
    fn value_to_go_estimate(&self, _: usize, x: &Vector<3>) -> Option<f64> {
        Some(-0.1 - self.weight * (x[0] - self.goal[0]).hypot(x[1] - self.goal[1]))
    }
    fn estimated_value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        Some(-0.1 * (horizon - depth) as f64 + self.estimate_bound)
    }
}

fn estimated(goal: [f64; 2], weight: f64) -> Estimated {
    Estimated {
        toy: ToyValue { obstacle: [0.6, 0.05], radius: 0.15, turn_cost: 0.05 },
        goal,
        weight,
        estimate_bound: -0.1,
    }
}

fn with_leaf(horizon: usize) -> SearchOptions {
    SearchOptions { leaf: Leaf::Estimate, ..SearchOptions::new(horizon) }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// Random small problems: the search with the estimate at its leaves equals the exhaustive
    /// search over the same objective (`EstimateLeaf`), open loop, in parallel and with
    /// measurement branches, bit for bit.
    #[test]
    fn branch_and_bound_with_the_estimate_equals_brute_force(
        horizon in 2usize..=4,
        first in 2usize..=6,
        input_count in 2usize..=3,
        turn in 0.2f64..0.6,
        spread in 0.02f64..0.3,
        goal_x in -1.0f64..2.0,
        goal_y in -1.0f64..1.0,
        weight in 0.0f64..3.0,
        slack in 0.0f64..1.0,
        measurements in 1usize..=3,
    ) {
        let mut counts = vec![first];
        for d in 1..horizon {
            counts.push((counts[d - 1] / 2).max(1));
        }
        let schedule = ComponentSchedule::new(counts).unwrap();
        let mut propagator =
            DiracMixturePropagator::new(model([0.01, 0.01, 0.02]), SortingReducer::default(), schedule, 2).unwrap();
        let value = Estimated { estimate_bound: -0.1 + slack, ..estimated([goal_x, goal_y], weight) };
        let u = inputs(input_count, 0.25, turn);
        let prior = prior_mixture([0.0, 0.0, 0.0], spread, 12);
        let leafed = EstimateLeaf::new(&value, horizon).unwrap();

        let reference = brute_force(&mut propagator, &leafed, &u, &prior, horizon).unwrap();
        let plan = TreeSearch::new(with_leaf(horizon)).unwrap().plan(&mut propagator, &value, &u, &prior).unwrap();
        prop_assert_eq!(plan.value.to_bits(), reference.value.to_bits(), "{} vs {}", plan.value, reference.value);
        prop_assert_eq!(&plan.inputs, &reference.inputs);
        #[cfg(feature = "parallel")]
        {
            let parallel = TreeSearch::new(with_leaf(horizon))
                .unwrap()
                .plan_parallel(&mut propagator, &value, &u, &prior)
                .unwrap();
            prop_assert_eq!((parallel.value.to_bits(), &parallel.inputs), (plan.value.to_bits(), &plan.inputs));
        }

        let branching = MeasurementBranching::new(1, measurements).unwrap();
        let looking = BranchingSearch::new(with_leaf(horizon), branching)
            .unwrap()
            .plan(&mut propagator, &Ranges, &value, &u, &prior)
            .unwrap();
        let exhaustive =
            brute_force_branching(&mut propagator, &Ranges, &leafed, &u, &prior, horizon, branching).unwrap();
        prop_assert_eq!(looking.value.to_bits(), exhaustive.value.to_bits(), "{} vs {}", looking.value, exhaustive.value);
        prop_assert_eq!(&looking.inputs, &exhaustive.inputs);
    }
}

/// A walk on the integers: the input is the step.
struct Step;
impl DeterministicTransition<1> for Step {
    type Input = f64;
    fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> {
        Vector::<1>::new(x[0] + u)
    }
}

/// Every step costs 1, the terminal value is 0 (so every plan of `H` steps ties), and the
/// estimate is minus the distance still to go to `goal`.
struct Reach {
    goal: f64,
    /// Whether it declares the estimate's bound.
    bounded: bool,
}
impl ValueFunction<1> for Reach {
    type Input = f64;
    fn stage_value(&self, _: usize, _: &Vector<1>, _: &f64) -> f64 {
        -1.0
    }
    fn stage_upper_bound(&self, _: usize) -> f64 {
        -1.0
    }
    fn terminal_value(&self, _: &Vector<1>) -> f64 {
        0.0
    }
    fn terminal_upper_bound(&self) -> f64 {
        0.0
    }
    fn value_to_go_estimate(&self, _: usize, x: &Vector<1>) -> Option<f64> {
        Some(-(x[0] - self.goal).abs())
    }
    fn estimated_value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        self.bounded.then(|| -((horizon - depth) as f64))
    }
}

fn walk() -> PointPropagator<AdditiveNoise<Step, 1>, 1, 1> {
    PointPropagator::new(AdditiveNoise::new(Step, Matrix::<1>::identity() * 1e-9).unwrap())
}

/// The objective is the definition's: the stage values plus the estimate at the state reached
/// after the last input, summed by hand.
#[test]
fn the_value_is_the_stages_plus_the_estimate_at_the_horizon() {
    let mut p = walk();
    let x0 = Vector::<1>::new(0.0);
    let goal = 7.0;
    for horizon in 1..=4 {
        let plan = TreeSearch::new(with_leaf(horizon))
            .unwrap()
            .plan(&mut p, &Reach { goal, bounded: true }, &[-1.0, 1.0, 2.0], &x0)
            .unwrap();
        // Every sequence by hand: -H - |x_H - 7|.
        let steps = [-1.0, 1.0, 2.0];
        let expected = (0..3usize.pow(horizon as u32))
            .map(|code| {
                let end: f64 = (0..horizon).map(|i| steps[code / 3usize.pow(i as u32) % 3]).sum();
                -(horizon as f64) - (end - goal).abs()
            })
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(
            plan.value.to_bits(),
            expected.to_bits(),
            "horizon {horizon}: {} vs {expected}",
            plan.value
        );
        let end: f64 = plan.inputs.iter().map(|&u| steps[u]).sum();
        assert_eq!(
            (-(horizon as f64) - (end - goal).abs()).to_bits(),
            expected.to_bits(),
            "{:?}",
            plan.inputs
        );
    }
}

/// With the terminal value every plan ties and the lowest input index wins, so the decision
/// depends on how the inputs are listed; with the estimate the decision is the step towards
/// the goal in either order.
#[test]
fn the_estimate_breaks_the_tie_the_terminal_value_leaves_to_the_input_order() {
    let mut p = walk();
    let x0 = Vector::<1>::new(0.0);
    let value = Reach { goal: 5.0, bounded: true };
    for (us, towards) in [([-1.0, 1.0], 1usize), ([1.0, -1.0], 0usize)] {
        let tied = TreeSearch::new(SearchOptions::new(3)).unwrap().plan(&mut p, &value, &us, &x0).unwrap();
        assert_eq!(tied.first_input(), 0, "the tie-break takes the first listed");
        let estimated = TreeSearch::new(with_leaf(3)).unwrap().plan(&mut p, &value, &us, &x0).unwrap();
        assert_eq!(estimated.first_input(), towards, "inputs {us:?}");
    }
}

/// A value function without the bound cannot be searched with the estimate (no silent
/// unbounded leaves); a bound below the estimate is caught.
#[test]
fn a_missing_or_wrong_bound_is_an_error() {
    let mut p = walk();
    let x0 = Vector::<1>::new(0.0);
    let err = TreeSearch::new(with_leaf(2))
        .unwrap()
        .plan(&mut p, &Reach { goal: 0.0, bounded: false }, &[1.0], &x0)
        .unwrap_err();
    assert!(matches!(err, Error::InvalidParameter { name: "leaf", .. }), "{err}");
    assert!(err.to_string().contains("estimated_value_to_go_upper_bound"), "{err}");

    // The estimate grows with the distance (about +4.4 near the start), the bound says -0.1.
    let wrong = estimated([5.0, 0.0], -1.0);
    let mut propagator = DiracMixturePropagator::new(
        model([0.01, 0.01, 0.02]),
        SortingReducer::default(),
        ComponentSchedule::new(vec![4, 2]).unwrap(),
        2,
    )
    .unwrap();
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.1, 8);
    let err = TreeSearch::new(with_leaf(2))
        .unwrap()
        .plan(&mut propagator, &wrong, &inputs(2, 0.25, 0.3), &prior)
        .unwrap_err();
    assert!(matches!(err, Error::UpperBoundViolated { step: 2, .. }), "{err}");
    // The same below the branching depth, where an open-loop subtree searches: the step is
    // the whole tree's.
    let err = BranchingSearch::new(with_leaf(2), MeasurementBranching::new(1, 2).unwrap())
        .unwrap()
        .plan(&mut propagator, &Ranges, &wrong, &inputs(2, 0.25, 0.3), &prior)
        .unwrap_err();
    assert!(matches!(err, Error::UpperBoundViolated { step: 2, .. }), "{err}");
}

/// The controller's option reaches the search, and an explanation shows the same values.
#[test]
fn the_controller_plans_and_explains_with_the_estimate() {
    use nmpc_tree::{Controller, PdsPlanner, WithLeaf};
    let value = estimated([1.5, 0.5], 2.0);
    let schedule = ComponentSchedule::new(vec![6, 3, 1]).unwrap();
    let build = |leaf: Option<Leaf>| {
        let builder = Controller::builder(model([0.01, 0.01, 0.02]), Ranges, value.clone())
            .inputs(inputs(3, 0.25, 0.4))
            .seed(3);
        let estimator =
            estimators::ParticleFilter::new(prior_mixture([0.0, 0.0, 0.0], 0.1, 50), Default::default())
                .unwrap();
        match leaf {
            Some(leaf) => builder
                .planner(PdsPlanner::new(schedule.clone()).unwrap())
                .estimator(estimator)
                .leaf(leaf)
                .build()
                .unwrap(),
            None => builder
                .planner(WithLeaf {
                    planner: PdsPlanner::new(schedule.clone()).unwrap(),
                    leaf: Leaf::Estimate,
                })
                .estimator(estimator)
                .build()
                .unwrap(),
        }
    };
    let mut by_option = build(Some(Leaf::Estimate));
    let mut by_adapter = build(None);
    let mut terminal = build(Some(Leaf::Terminal));
    let a = by_option.decide().unwrap();
    let b = by_adapter.decide().unwrap();
    let t = terminal.decide().unwrap();
    assert_eq!((a.plan.clone(), a.value.to_bits()), (b.plan.clone(), b.value.to_bits()));
    assert_ne!(a.value.to_bits(), t.value.to_bits(), "the leaf changes the objective");
    let explanation = by_option.explain(&a).unwrap();
    let best = explanation.input_values[a.index];
    assert!((best - a.value).abs() < 1e-9, "explained {best} vs planned {}", a.value);
}
