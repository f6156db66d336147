//! The belief estimate at the leaves ([`Leaf::Belief`]): branch and bound (open loop, parallel,
//! and with measurement branches) against the brute-force twins over the same objective, the
//! objective against its definition summed by hand, terminal states, the fall-back to the
//! estimate, and a propagator's default `weighted_states` against the overrides.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{Ranges, SortingReducer, ToyValue, inputs, model, prior_mixture};
use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
use nmpc_tree::branching::{BranchingSearch, MeasurementBranching, brute_force_branching};
use nmpc_tree::leaf::EstimateLeaf;
use nmpc_tree::{
    ComponentSchedule, DiracMixture, DiracMixturePropagator, Leaf, Propagator, Result, SearchOptions,
    StepReport, TreeSearch, ValueFunction, brute_force,
};
use proptest::prelude::*;

/// The toy value with a belief estimate that is not an expectation over the states: minus the
/// weighted distance of the belief's mean to `goal`, minus `spread` times the spread of its
/// positions (the root of the trace of their covariance), so a wide belief is worth less than
/// a narrow one with the same mean.
#[derive(Debug, Clone)]
struct Spread {
    toy: ToyValue,
    goal: [f64; 2],
    weight: f64,
    spread: f64,
    /// The declared bound on the estimate (admissible: >= -0.1).
    estimate_bound: f64,
}

impl Spread {
    fn belief(&self, xs: &[Vector<3>], ws: &[f64]) -> f64 {
        let mean = xs.iter().zip(ws).fold([0.0; 2], |m, (x, w)| [m[0] + w * x[0], m[1] + w * x[1]]);
        let var: f64 =
            xs.iter().zip(ws).map(|(x, w)| w * ((x[0] - mean[0]).powi(2) + (x[1] - mean[1]).powi(2))).sum();
        -0.1 - self.weight * (mean[0] - self.goal[0]).hypot(mean[1] - self.goal[1]) - self.spread * var.sqrt()
    }
}

impl ValueFunction<3> for Spread {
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
        Some(self.belief(&[*x], &[1.0]))
    }
    fn belief_value_to_go_estimate(&self, _: usize, xs: &[Vector<3>], ws: &[f64]) -> Option<f64> {
        Some(self.belief(xs, ws))
    }
    fn estimated_value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        Some(-0.1 * (horizon - depth) as f64 + self.estimate_bound)
    }
}

fn spread(goal: [f64; 2], weight: f64, spread: f64) -> Spread {
    Spread {
        toy: ToyValue { obstacle: [0.6, 0.05], radius: 0.15, turn_cost: 0.05 },
        goal,
        weight,
        spread,
        estimate_bound: -0.1,
    }
}

fn options(horizon: usize, leaf: Leaf) -> SearchOptions {
    SearchOptions { leaf, ..SearchOptions::new(horizon) }
}

fn schedule(first: usize, horizon: usize) -> ComponentSchedule {
    let mut counts = vec![first];
    for d in 1..horizon {
        counts.push((counts[d - 1] / 2).max(1));
    }
    ComponentSchedule::new(counts).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// Random small problems: the search with the belief estimate at its leaves equals the
    /// exhaustive search over the same objective (`EstimateLeaf::of_beliefs`), open loop, in
    /// parallel and with measurement branches, bit for bit.
    #[test]
    fn branch_and_bound_with_the_belief_estimate_equals_brute_force(
        horizon in 2usize..=4,
        first in 2usize..=6,
        input_count in 2usize..=3,
        turn in 0.2f64..0.6,
        width in 0.02f64..0.3,
        goal_x in -1.0f64..2.0,
        goal_y in -1.0f64..1.0,
        weight in 0.0f64..3.0,
        penalty in 0.0f64..5.0,
        slack in 0.0f64..1.0,
        measurements in 1usize..=3,
    ) {
        let mut propagator = DiracMixturePropagator::new(
            model([0.01, 0.01, 0.02]), SortingReducer::default(), schedule(first, horizon), 2,
        ).unwrap();
        let value = Spread { estimate_bound: -0.1 + slack, ..spread([goal_x, goal_y], weight, penalty) };
        let u = inputs(input_count, 0.25, turn);
        let prior = prior_mixture([0.0, 0.0, 0.0], width, 12);
        let leafed = EstimateLeaf::of_beliefs(&value, horizon).unwrap();

        let reference = brute_force(&mut propagator, &leafed, &u, &prior, horizon).unwrap();
        let plan = TreeSearch::new(options(horizon, Leaf::Belief))
            .unwrap()
            .plan(&mut propagator, &value, &u, &prior)
            .unwrap();
        prop_assert_eq!(plan.value.to_bits(), reference.value.to_bits(), "{} vs {}", plan.value, reference.value);
        prop_assert_eq!(&plan.inputs, &reference.inputs);
        #[cfg(feature = "parallel")]
        {
            let parallel = TreeSearch::new(options(horizon, Leaf::Belief))
                .unwrap()
                .plan_parallel(&mut propagator, &value, &u, &prior)
                .unwrap();
            prop_assert_eq!((parallel.value.to_bits(), &parallel.inputs), (plan.value.to_bits(), &plan.inputs));
        }

        let branching = MeasurementBranching::new(1, measurements).unwrap();
        let looking = BranchingSearch::new(options(horizon, Leaf::Belief), branching)
            .unwrap()
            .plan(&mut propagator, &Ranges, &value, &u, &prior)
            .unwrap();
        let exhaustive =
            brute_force_branching(&mut propagator, &Ranges, &leafed, &u, &prior, horizon, branching).unwrap();
        prop_assert_eq!(looking.value.to_bits(), exhaustive.value.to_bits(), "{} vs {}", looking.value, exhaustive.value);
        prop_assert_eq!(&looking.inputs, &exhaustive.inputs);
    }

    /// A value function without a belief estimate: `Leaf::Belief` is `Leaf::Estimate`, bit for
    /// bit (the expectation of the per-state estimate).
    #[test]
    fn without_a_belief_estimate_the_leaf_is_the_estimate(
        horizon in 1usize..=3,
        first in 2usize..=6,
        turn in 0.2f64..0.6,
        goal_x in -1.0f64..2.0,
        weight in 0.0f64..3.0,
    ) {
        struct PerState(Spread);
        impl ValueFunction<3> for PerState {
            type Input = [f64; 2];
            fn stage_value(&self, step: usize, x: &Vector<3>, u: &[f64; 2]) -> f64 { self.0.stage_value(step, x, u) }
            fn stage_upper_bound(&self, step: usize) -> f64 { self.0.stage_upper_bound(step) }
            fn terminal_value(&self, x: &Vector<3>) -> f64 { self.0.terminal_value(x) }
            fn terminal_upper_bound(&self) -> f64 { self.0.terminal_upper_bound() }
            fn value_to_go_estimate(&self, d: usize, x: &Vector<3>) -> Option<f64> { self.0.value_to_go_estimate(d, x) }
            fn estimated_value_to_go_upper_bound(&self, d: usize, h: usize) -> Option<f64> {
                self.0.estimated_value_to_go_upper_bound(d, h)
            }
        }
        let propagator = DiracMixturePropagator::new(
            model([0.01, 0.01, 0.02]), SortingReducer::default(), schedule(first, horizon), 2,
        ).unwrap();
        let value = PerState(spread([goal_x, 0.0], weight, 1.0));
        let u = inputs(3, 0.25, turn);
        let prior = prior_mixture([0.0, 0.0, 0.0], 0.2, 10);
        let plan = |leaf| TreeSearch::new(options(horizon, leaf)).unwrap().plan(&mut propagator.clone(), &value, &u, &prior).unwrap();
        let (belief, estimate) = (plan(Leaf::Belief), plan(Leaf::Estimate));
        prop_assert_eq!((belief.value.to_bits(), &belief.inputs), (estimate.value.to_bits(), &estimate.inputs));
    }
}

/// A walk on the line: the input is the step; states beyond `end` are absorbing.
#[derive(Clone)]
struct Step {
    end: f64,
}
impl DeterministicTransition<1> for Step {
    type Input = f64;
    fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> {
        if x[0] > self.end { *x } else { Vector::<1>::new(x[0] + u) }
    }
}

/// Every step costs 1; the belief estimate is minus the distance of the mean to `goal` minus
/// `spread` times the largest distance between two Diracs of non-zero weight; states beyond
/// `end` are terminal (worth 0).
struct Reach {
    goal: f64,
    spread: f64,
    end: f64,
}
impl ValueFunction<1> for Reach {
    type Input = f64;
    fn stage_value(&self, _: usize, x: &Vector<1>, _: &f64) -> f64 {
        if self.is_terminal(x) { 0.0 } else { -1.0 }
    }
    fn stage_upper_bound(&self, _: usize) -> f64 {
        0.0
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
    fn belief_value_to_go_estimate(&self, _: usize, xs: &[Vector<1>], ws: &[f64]) -> Option<f64> {
        let mean: f64 = xs.iter().zip(ws).map(|(x, w)| w * x[0]).sum();
        let (lo, hi) =
            xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| (l.min(x[0]), h.max(x[0])));
        Some(-(mean - self.goal).abs() - self.spread * (hi - lo))
    }
    fn estimated_value_to_go_upper_bound(&self, _: usize, _: usize) -> Option<f64> {
        Some(0.0)
    }
    fn may_terminate(&self) -> bool {
        true
    }
    fn is_terminal(&self, x: &Vector<1>) -> bool {
        x[0] > self.end
    }
}

/// Keeps the `count` Diracs of largest weight (a deterministic stand-in for a reducer, so
/// the hand sum below can follow it); `count >= n` is the identity.
#[derive(Clone, Default)]
struct KeepHeaviest;
impl dm_reduce::Reduce<1> for KeepHeaviest {
    fn reduce(
        &mut self,
        input: &DiracMixture<1>,
        count: usize,
    ) -> dm_reduce::Result<dm_reduce::Reduction<1>> {
        let mut order: Vec<usize> = (0..input.len()).collect();
        order.sort_by(|&a, &b| input.weights()[b].total_cmp(&input.weights()[a]).then(a.cmp(&b)));
        order.truncate(count);
        order.sort_unstable();
        let points = order.iter().map(|&i| input.points()[i]).collect();
        let weights = order.iter().map(|&i| input.weights()[i]).collect();
        let mixture = DiracMixture::new(points, weights)?;
        let report =
            dm_reduce::ReductionReport { distance: 0.0, iterations: 0, evaluations: 0, converged: true };
        Ok(dm_reduce::Reduction { mixture, report })
    }
    fn reduce_from(
        &mut self,
        input: &DiracMixture<1>,
        init: &DiracMixture<1>,
    ) -> dm_reduce::Result<dm_reduce::Reduction<1>> {
        self.reduce(input, init.len())
    }
}

/// The objective is the definition's: the stage values plus the belief estimate of the mixture
/// reached after the last input (its terminal Diracs valued 0 and the rest as one belief,
/// weighted by their share), every input sequence summed by hand.
#[test]
fn the_value_is_the_stages_plus_the_belief_estimate_at_the_horizon() {
    // Three Diracs that the walk moves rigidly; one step of noise would blur the hand sum, so
    // the noise is negligible and its one Dirac is its mean.
    let prior = DiracMixture::new(
        vec![Vector::<1>::new(-1.0), Vector::<1>::new(0.0), Vector::<1>::new(2.0)],
        vec![0.2, 0.5, 0.3],
    )
    .unwrap();
    let steps = [-1.0, 1.0, 3.0];
    for (spread, end) in [(0.0, 100.0), (0.7, 100.0), (0.7, 5.5), (2.0, 4.5)] {
        let value = Reach { goal: 4.0, spread, end };
        for horizon in 1..=3usize {
            let schedule = ComponentSchedule::new(vec![3; horizon]).unwrap();
            let model = AdditiveNoise::new(Step { end }, Matrix::<1>::identity() * 1e-30).unwrap();
            let mut p = DiracMixturePropagator::new(model, KeepHeaviest, schedule, 1).unwrap();
            let plan = TreeSearch::new(options(horizon, Leaf::Belief))
                .unwrap()
                .plan(&mut p, &value, &steps, &prior)
                .unwrap();
            let by_hand = |code: usize| {
                let mut xs: Vec<f64> = prior.points().iter().map(|x| x[0]).collect();
                let mut total = 0.0;
                for i in 0..horizon {
                    let u = steps[code / 3usize.pow(i as u32) % 3];
                    total += xs
                        .iter()
                        .zip(prior.weights())
                        .map(|(x, w)| if *x > end { 0.0 } else { -w })
                        .sum::<f64>();
                    xs.iter_mut().for_each(|x| {
                        if *x <= end {
                            *x += u
                        }
                    });
                }
                // The leaf: terminal Diracs 0, the others one belief with renormalised weights.
                let live: Vec<(f64, f64)> = xs
                    .iter()
                    .copied()
                    .zip(prior.weights().iter().copied())
                    .filter(|(x, _)| *x <= end)
                    .collect();
                let share: f64 = live.iter().map(|(_, w)| w).sum();
                if live.is_empty() {
                    return total;
                }
                let mean = live.iter().map(|(x, w)| x * w).sum::<f64>() / share;
                let (lo, hi) = live
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), (x, _)| (l.min(*x), h.max(*x)));
                total + share * (-(mean - 4.0).abs() - spread * (hi - lo))
            };
            let expected = (0..3usize.pow(horizon as u32)).map(by_hand).fold(f64::NEG_INFINITY, f64::max);
            assert!(
                (plan.value - expected).abs() < 1e-9,
                "spread {spread}, end {end}, horizon {horizon}: {} vs {expected}",
                plan.value
            );
            let code: usize = plan.inputs.iter().enumerate().map(|(i, &u)| u * 3usize.pow(i as u32)).sum();
            assert!((by_hand(code) - expected).abs() < 1e-9, "{:?}", plan.inputs);
        }
    }
}

/// The leaf wrapper's value of a belief, directly: terminal Diracs by their terminal value,
/// the rest as one belief with weights renormalised, times their share; `Leaf::Estimate`'s
/// wrapper does not value whole beliefs.
#[test]
fn the_leaf_values_the_live_part_of_a_belief_as_one() {
    let value = Reach { goal: 0.0, spread: 1.0, end: 5.0 };
    let leaf = EstimateLeaf::of_beliefs(&value, 2).unwrap();
    assert!(leaf.values_whole_beliefs());
    let xs = [Vector::<1>::new(1.0), Vector::<1>::new(3.0), Vector::<1>::new(9.0)];
    let ws = [0.25, 0.25, 0.5];
    // Live: 1 and 3 at 0.5 each: mean 2, range 2 -> -4; times the share 0.5; terminal 0.
    assert_eq!(leaf.terminal_value_of_belief(&xs, &ws), Some(-2.0));
    assert_eq!(leaf.terminal_value_of_belief(&xs[2..], &[1.0]), Some(0.0));
    let estimate = EstimateLeaf::new(&value, 2).unwrap();
    assert!(!estimate.values_whole_beliefs());
    assert_eq!(estimate.terminal_value_of_belief(&xs, &ws), None);
    assert_eq!(Leaf::Belief.name(), "belief");
}

/// A propagator that leaves `weighted_states` to the trait's default (1 + n passes of
/// `expectation`).
#[derive(Clone)]
struct Plain<P>(P);
impl<P: Propagator<3>> Propagator<3> for Plain<P> {
    type Input = P::Input;
    type Prior = P::Prior;
    type Belief = P::Belief;
    fn check_horizon(&self, horizon: usize) -> Result<()> {
        self.0.check_horizon(horizon)
    }
    fn root(&mut self, prior: &P::Prior, horizon: usize) -> Result<(P::Belief, StepReport)> {
        self.0.root(prior, horizon)
    }
    fn propagate(
        &mut self,
        depth: usize,
        b: &P::Belief,
        u: &P::Input,
        out: &mut P::Belief,
    ) -> Result<StepReport> {
        self.0.propagate(depth, b, u, out)
    }
    fn prepare_expansion(&mut self, depth: usize, b: &mut P::Belief) -> Result<StepReport> {
        self.0.prepare_expansion(depth, b)
    }
    fn expectation<F: FnMut(&Vector<3>) -> f64>(&self, depth: usize, b: &P::Belief, f: F) -> f64 {
        self.0.expectation(depth, b, f)
    }
}

/// The default `weighted_states` gives the override's states and weights (up to the
/// rounding of its sums), and a search through it decides the same.
#[test]
fn the_default_weighted_states_are_the_mixtures() {
    let dm =
        DiracMixturePropagator::new(model([0.01, 0.01, 0.02]), SortingReducer::default(), schedule(6, 3), 2)
            .unwrap();
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.2, 9);
    let (belief, _) = dm.clone().root(&prior, 3).unwrap();
    let (xs, ws) = dm.weighted_states(0, &belief, |xs, ws| (xs.to_vec(), ws.to_vec()));
    let (dxs, dws) = Plain(dm.clone()).weighted_states(0, &belief, |xs, ws| (xs.to_vec(), ws.to_vec()));
    assert_eq!(xs, dxs);
    assert_eq!(xs.len(), 9);
    assert!(ws.iter().zip(&dws).all(|(a, b)| (a - b).abs() < 1e-15), "{ws:?} vs {dws:?}");
    let value = spread([1.0, 0.2], 1.0, 2.0);
    let u = inputs(3, 0.25, 0.4);
    let a =
        TreeSearch::new(options(3, Leaf::Belief)).unwrap().plan(&mut dm.clone(), &value, &u, &prior).unwrap();
    let b =
        TreeSearch::new(options(3, Leaf::Belief)).unwrap().plan(&mut Plain(dm), &value, &u, &prior).unwrap();
    assert_eq!(a.inputs, b.inputs);
    assert!((a.value - b.value).abs() < 1e-12);
}
