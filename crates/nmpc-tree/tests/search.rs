//! Branch and bound against brute force, bound admissibility, determinism and errors, for each
//! propagator.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{Recorder, SlippyUnicycle, SortingReducer, ToyValue, inputs, model, prior_mixture};
use nmpc_tree::search::brute_force_observed;
use nmpc_tree::{
    ComponentSchedule, DiracMixture, DiracMixturePropagator, Error, Gaussian, GaussianPropagator, Matrix,
    Plan, PointPropagator, Propagator, SearchOptions, TreeSearch, ValueFunction, Vector, brute_force,
};
use proptest::prelude::*;

/// Plans with B&B (fresh workspace, recorded) and brute force (recorded), checks they agree
/// exactly and that every prune was admissible; returns (B&B plan, brute-force plan).
fn check_against_brute_force<const N: usize, P, V>(
    propagator: &mut P,
    value: &V,
    inputs: &[P::Input],
    prior: &P::Prior,
    horizon: usize,
) -> (Plan, Plan)
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
{
    let mut bb_record = Recorder::default();
    let mut search =
        TreeSearch::new(SearchOptions { warm_start: false, ..SearchOptions::new(horizon) }).unwrap();
    let plan = search.plan_observed(propagator, value, inputs, prior, &mut bb_record).unwrap();
    let mut bf_record = Recorder::default();
    let reference = brute_force_observed(propagator, value, inputs, prior, horizon, &mut bf_record).unwrap();
    assert_eq!(plan.inputs, reference.inputs, "best sequence");
    assert_eq!(plan.value.to_bits(), reference.value.to_bits(), "best value");
    assert_eq!(plan.inputs.len(), horizon);
    assert_eq!(bf_record.leaves.len(), inputs.len().pow(horizon as u32));
    // Every leaf B&B evaluated has exactly the brute-force value.
    for (seq, v) in &bb_record.leaves {
        assert_eq!(v.to_bits(), bf_record.leaves[seq].to_bits(), "leaf {seq:?}");
    }
    // Admissibility: nothing below a pruned prefix reaches its bound or the incumbent then.
    for (prefix, bound, incumbent) in &bb_record.prunes {
        let best_below = bf_record
            .leaves
            .iter()
            .filter(|(s, _)| s.starts_with(prefix))
            .map(|(_, v)| *v)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(best_below <= *bound + 1e-9, "bound {bound} below reachable {best_below} at {prefix:?}");
        assert!(best_below < *incumbent, "pruned {prefix:?} could reach {best_below} >= {incumbent}");
    }
    let expanded_bound: u64 = (0..horizon as u32).map(|d| inputs.len().pow(d) as u64).sum();
    assert_eq!(reference.stats.nodes_expanded, expanded_bound);
    assert!(plan.stats.nodes_expanded <= reference.stats.nodes_expanded);
    assert!(plan.stats.propagations <= reference.stats.propagations);
    (plan, reference)
}

fn toy_value(obstacle: [f64; 2], radius: f64, turn_cost: f64) -> ToyValue {
    ToyValue { obstacle, radius, turn_cost }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn point_branch_and_bound_equals_brute_force(
        x0 in (-0.5..0.5f64, -0.5..0.5f64, -0.6..0.6f64),
        obstacle in (0.5..3.0f64, -1.0..1.0f64),
        radius in 0.1..0.8f64,
        turn_cost in 0.0..0.05f64,
        n_inputs in 1usize..=4,
        horizon in 1usize..=5,
    ) {
        let mut p = PointPropagator::new(model([0.05, 0.05, 0.02]));
        let v = toy_value([obstacle.0, obstacle.1], radius, turn_cost);
        let u = inputs(n_inputs, 0.4, 0.35);
        check_against_brute_force(&mut p, &v, &u, &Vector::<3>::new(x0.0, x0.1, x0.2), horizon);
    }

    #[test]
    fn dirac_mixture_branch_and_bound_equals_brute_force(
        x0 in (-0.3..0.3f64, -0.3..0.3f64),
        obstacle in (0.5..2.0f64, -0.7..0.7f64),
        radius in 0.1..0.6f64,
        turn_cost in 0.0..0.05f64,
        n_inputs in 2usize..=3,
        schedule in prop::sample::select(vec![vec![6, 4, 2, 1], vec![5, 5, 5], vec![4, 3, 1, 1, 1], vec![3, 2, 2, 2]]),
        noise_components in 1usize..=4,
    ) {
        let horizon = schedule.len();
        let schedule = ComponentSchedule::new(schedule).unwrap();
        let mut p = DiracMixturePropagator::new(model([0.05, 0.05, 0.03]), SortingReducer::default(), schedule, noise_components).unwrap();
        let v = toy_value([obstacle.0, obstacle.1], radius, turn_cost);
        let u = inputs(n_inputs, 0.4, 0.35);
        let prior = prior_mixture([x0.0, x0.1, 0.0], 0.2, 9);
        check_against_brute_force(&mut p, &v, &u, &prior, horizon);
    }

    #[test]
    fn gaussian_branch_and_bound_equals_brute_force(
        x0 in (-0.3..0.3f64, -0.3..0.3f64),
        obstacle in (0.5..2.0f64, -0.7..0.7f64),
        radius in 0.1..0.6f64,
        n_inputs in 2usize..=3,
        horizon in 1usize..=4,
        seed in any::<u64>(),
    ) {
        let mut p = GaussianPropagator::new(model([0.05, 0.05, 0.03]), 30, seed).unwrap();
        let v = toy_value([obstacle.0, obstacle.1], radius, 0.01);
        let u = inputs(n_inputs, 0.4, 0.35);
        let prior = Gaussian::new(Vector::<3>::new(x0.0, x0.1, 0.0), Matrix::<3>::identity() * 0.01).unwrap();
        check_against_brute_force(&mut p, &v, &u, &prior, horizon);
    }
}

#[test]
fn non_additive_noise_model_matches_brute_force() {
    let mut p = DiracMixturePropagator::new(
        SlippyUnicycle,
        SortingReducer::default(),
        ComponentSchedule::new(vec![6, 4, 1, 1]).unwrap(),
        3,
    )
    .unwrap();
    let v = toy_value([1.2, 0.1], 0.4, 0.01);
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.1, 6);
    check_against_brute_force(&mut p, &v, &inputs(3, 0.4, 0.35), &prior, 4);
}

#[test]
fn obstacle_ahead_is_avoided_and_pruning_happens() {
    // An obstacle straight ahead: the plan must turn away, and the bound must cut subtrees.
    let mut p = PointPropagator::new(model([0.0, 0.0, 0.0]));
    let v = toy_value([1.2, 0.0], 0.45, 0.0);
    let (plan, reference) =
        check_against_brute_force(&mut p, &v, &inputs(3, 0.4, 0.35), &Vector::<3>::zeros(), 6);
    assert_ne!(plan.inputs[..3], [0, 0, 0]);
    assert!(plan.value > -1.5, "the obstacle was not avoided: {}", plan.value);
    assert!(plan.stats.nodes_pruned > 0);
    assert!(plan.stats.propagations * 2 < reference.stats.propagations, "{:?}", plan.stats);
}

#[test]
fn ties_go_to_the_lower_input_index() {
    // Two identical inputs and a symmetric problem: every tie must resolve to index 0/1 order.
    let mut p = PointPropagator::new(model([0.0, 0.0, 0.0]));
    let v = toy_value([50.0, 50.0], 0.1, 0.0);
    let u = vec![[0.3, 0.2], [0.3, 0.2], [0.3, -0.2]];
    let (plan, _) = check_against_brute_force(&mut p, &v, &u, &Vector::<3>::zeros(), 4);
    assert!(plan.inputs.iter().all(|&i| i != 1), "{:?}", plan.inputs);
}

#[test]
fn same_problem_gives_the_same_plan_with_fresh_reused_and_warm_started_workspaces() {
    let v = toy_value([1.0, 0.2], 0.35, 0.01);
    let u = inputs(3, 0.4, 0.35);
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.15, 30);
    let make = || {
        DiracMixturePropagator::new(
            model([0.04, 0.04, 0.02]),
            SortingReducer::default(),
            ComponentSchedule::new(vec![10, 8, 5, 1, 1, 1]).unwrap(),
            3,
        )
        .unwrap()
    };
    let mut cold = TreeSearch::new(SearchOptions { warm_start: false, ..SearchOptions::new(6) }).unwrap();
    let first = cold.plan(&mut make(), &v, &u, &prior).unwrap();
    let again = cold.plan(&mut make(), &v, &u, &prior).unwrap();
    assert_eq!(first, again);
    let mut reused_propagator = make();
    let a = TreeSearch::new(SearchOptions { warm_start: false, ..SearchOptions::new(6) })
        .unwrap()
        .plan(&mut reused_propagator, &v, &u, &prior)
        .unwrap();
    let b = TreeSearch::new(SearchOptions { warm_start: false, ..SearchOptions::new(6) })
        .unwrap()
        .plan(&mut reused_propagator, &v, &u, &prior)
        .unwrap();
    assert_eq!(a, b);
    assert_eq!(a, first);
    // Warm start: the second call starts from the first plan shifted; same answer here since
    // the problem did not change, and the shifted plan is offered first.
    let mut warm = TreeSearch::new(SearchOptions { warm_start: true, ..SearchOptions::new(6) }).unwrap();
    let w1 = warm.plan(&mut make(), &v, &u, &prior).unwrap();
    assert_eq!(w1.inputs, first.inputs);
    let shifted = warm.shifted_previous_plan().unwrap();
    assert_eq!(&shifted[..5], &first.inputs[1..]);
    let w2 = warm.plan(&mut make(), &v, &u, &prior).unwrap();
    assert_eq!((w2.inputs.clone(), w2.value.to_bits()), (first.inputs.clone(), first.value.to_bits()));
    assert!(w2.stats.leaves_evaluated >= 1);
    warm.reset();
    assert!(warm.shifted_previous_plan().is_none());
}

#[test]
fn warm_start_on_a_moved_problem_still_matches_brute_force() {
    let v = toy_value([1.0, -0.1], 0.35, 0.01);
    let u = inputs(3, 0.4, 0.35);
    let mut p = PointPropagator::new(model([0.0, 0.0, 0.0]));
    let mut search = TreeSearch::new(SearchOptions { warm_start: true, ..SearchOptions::new(5) }).unwrap();
    let mut x = Vector::<3>::zeros();
    for _ in 0..4 {
        let plan = search.plan(&mut p, &v, &u, &x).unwrap();
        let reference = brute_force(&mut p, &v, &u, &x, 5).unwrap();
        assert_eq!(plan.inputs, reference.inputs);
        assert_eq!(plan.value.to_bits(), reference.value.to_bits());
        let mut next = x;
        p.propagate(0, &x, &u[plan.first_input()], &mut next).unwrap();
        x = next;
    }
}

#[test]
fn gaussian_results_depend_on_the_seed_only() {
    let v = toy_value([0.9, 0.05], 0.3, 0.01);
    let u = inputs(3, 0.4, 0.35);
    let prior = Gaussian::new(Vector::<3>::new(0.0, 0.0, 0.0), Matrix::<3>::identity() * 0.02).unwrap();
    let mut p = GaussianPropagator::new(model([0.05, 0.05, 0.03]), 100, 11).unwrap();
    let mut search = TreeSearch::new(SearchOptions { warm_start: false, ..SearchOptions::new(4) }).unwrap();
    let a = search.plan(&mut p, &v, &u, &prior).unwrap();
    p.reseed(12);
    let b = search.plan(&mut p, &v, &u, &prior).unwrap();
    p.reseed(11);
    let c = search.plan(&mut p, &v, &u, &prior).unwrap();
    assert_eq!(a, c);
    assert_ne!(a.value.to_bits(), b.value.to_bits());
}

#[test]
fn errors_are_typed() {
    let v = toy_value([1.0, 0.0], 0.3, 0.0);
    let x0 = Vector::<3>::zeros();
    let mut p = PointPropagator::new(model([0.0, 0.0, 0.0]));
    let none: Vec<[f64; 2]> = Vec::new();
    assert_eq!(TreeSearch::<Vector<3>>::new(SearchOptions::new(0)).unwrap_err(), Error::ZeroHorizon);
    assert_eq!(brute_force(&mut p, &v, &inputs(2, 0.4, 0.3), &x0, 0).unwrap_err(), Error::ZeroHorizon);
    let mut search = TreeSearch::new(SearchOptions::new(3)).unwrap();
    assert_eq!(search.plan(&mut p, &v, &none, &x0).unwrap_err(), Error::EmptyInputSet);
    assert_eq!(brute_force(&mut p, &v, &none, &x0, 3).unwrap_err(), Error::EmptyInputSet);

    let mut dm = DiracMixturePropagator::new(
        model([0.01, 0.01, 0.01]),
        SortingReducer::default(),
        ComponentSchedule::new(vec![4, 2, 1]).unwrap(),
        2,
    )
    .unwrap();
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.1, 4);
    let mut long = TreeSearch::new(SearchOptions::new(4)).unwrap();
    assert_eq!(
        long.plan(&mut dm, &v, &inputs(2, 0.4, 0.3), &prior).unwrap_err(),
        Error::ScheduleTooShort { len: 3, horizon: 4 }
    );
    assert!(matches!(
        ComponentSchedule::new(vec![]).unwrap_err(),
        Error::InvalidParameter { name: "schedule", .. }
    ));
    assert!(matches!(
        ComponentSchedule::new(vec![3, 0]).unwrap_err(),
        Error::InvalidParameter { name: "schedule", .. }
    ));
    assert!(matches!(
        DiracMixturePropagator::new(model([0.01; 3]), SortingReducer::default(), ComponentSchedule::pds(), 0)
            .unwrap_err(),
        Error::InvalidParameter { name: "noise_components", .. }
    ));
    assert!(matches!(
        GaussianPropagator::new(model([0.01; 3]), 0, 1).unwrap_err(),
        Error::InvalidParameter { name: "mc_samples", .. }
    ));
    let mut bad_prior = TreeSearch::new(SearchOptions::new(2)).unwrap();
    assert!(matches!(
        bad_prior.plan(&mut p, &v, &inputs(2, 0.4, 0.3), &Vector::<3>::new(f64::NAN, 0.0, 0.0)).unwrap_err(),
        Error::NonFiniteState { .. }
    ));
}

/// A value function that lies about its bound, and one that returns NaN.
struct Liar {
    nan: bool,
}
impl ValueFunction<3> for Liar {
    type Input = [f64; 2];
    fn stage_value(&self, _: usize, x: &Vector<3>, _: &[f64; 2]) -> f64 {
        if self.nan { f64::NAN } else { x[0] }
    }
    fn stage_upper_bound(&self, _: usize) -> f64 {
        0.0
    }
    fn terminal_value(&self, _: &Vector<3>) -> f64 {
        -1.0
    }
    fn terminal_upper_bound(&self) -> f64 {
        0.0
    }
}

#[test]
fn a_value_function_breaking_its_bound_is_reported() {
    let mut p = PointPropagator::new(model([0.0, 0.0, 0.0]));
    let mut search = TreeSearch::new(SearchOptions::new(3)).unwrap();
    let x0 = Vector::<3>::new(0.0, 0.0, 0.0);
    let err = search.plan(&mut p, &Liar { nan: false }, &inputs(2, 0.4, 0.3), &x0).unwrap_err();
    assert!(matches!(err, Error::UpperBoundViolated { step: 1, bound: 0.0, .. }), "{err:?}");
    let err = search.plan(&mut p, &Liar { nan: true }, &inputs(2, 0.4, 0.3), &x0).unwrap_err();
    assert!(matches!(err, Error::NonFiniteValue { step: 0, .. }), "{err:?}");
}

#[test]
fn plan_value_is_the_expected_objective_of_its_sequence() {
    // Recompute the plan's value by hand along its sequence with the propagator.
    let v = toy_value([1.0, 0.1], 0.3, 0.02);
    let u = inputs(3, 0.4, 0.35);
    let mut p = DiracMixturePropagator::new(
        model([0.04, 0.04, 0.02]),
        SortingReducer::default(),
        ComponentSchedule::new(vec![8, 5, 1, 1]).unwrap(),
        3,
    )
    .unwrap();
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.1, 8);
    let plan = TreeSearch::new(SearchOptions::new(4)).unwrap().plan(&mut p, &v, &u, &prior).unwrap();
    let (mut belief, _) = p.root(&prior, 4).unwrap();
    let mut total = 0.0;
    for (depth, &i) in plan.inputs.iter().enumerate() {
        let evaluated: &DiracMixture<3> = belief.evaluated();
        total += evaluated.expectation(|x| v.stage_value(depth, x, &u[i]));
        p.prepare_expansion(depth, &mut belief).unwrap();
        let mut next = belief.clone();
        p.propagate(depth, &belief, &u[i], &mut next).unwrap();
        belief = next;
    }
    total += belief.evaluated().expectation(|x| v.terminal_value(x));
    assert!((total - plan.value).abs() < 1e-12, "{total} vs {}", plan.value);
}

#[cfg(feature = "parallel")]
#[test]
fn parallel_search_equals_sequential_for_each_propagator() {
    let v = toy_value([1.0, 0.15], 0.35, 0.01);
    let u = inputs(3, 0.4, 0.35);
    for warm_start in [false, true] {
        let options = SearchOptions { warm_start, ..SearchOptions::new(6) };
        let prior = prior_mixture([0.0, 0.0, 0.0], 0.15, 30);
        let mut dm = DiracMixturePropagator::new(
            model([0.04, 0.04, 0.02]),
            SortingReducer::default(),
            ComponentSchedule::new(vec![10, 8, 5, 1, 1, 1]).unwrap(),
            3,
        )
        .unwrap();
        let mut seq = TreeSearch::new(options).unwrap();
        let mut par = TreeSearch::new(options).unwrap();
        for _ in 0..2 {
            let a = seq.plan(&mut dm, &v, &u, &prior).unwrap();
            let mut twin = par.clone();
            let b = par.plan_parallel(&mut dm, &v, &u, &prior).unwrap();
            let c = twin.plan_parallel(&mut dm.clone(), &v, &u, &prior).unwrap();
            assert_eq!((a.inputs.clone(), a.value.to_bits()), (b.inputs.clone(), b.value.to_bits()));
            assert_eq!(b, c, "parallel statistics are deterministic too");
        }
        let g0 = Gaussian::new(Vector::<3>::zeros(), Matrix::<3>::identity() * 0.01).unwrap();
        let mut ekf = GaussianPropagator::new(model([0.04, 0.04, 0.02]), 50, 3).unwrap();
        let a = TreeSearch::new(options).unwrap().plan(&mut ekf, &v, &u, &g0).unwrap();
        let b = TreeSearch::new(options).unwrap().plan_parallel(&mut ekf, &v, &u, &g0).unwrap();
        assert_eq!((a.inputs, a.value.to_bits()), (b.inputs, b.value.to_bits()));
        let mut point = PointPropagator::new(model([0.0; 3]));
        let x0 = Vector::<3>::zeros();
        let a = TreeSearch::new(options).unwrap().plan(&mut point, &v, &u, &x0).unwrap();
        let b = TreeSearch::new(options).unwrap().plan_parallel(&mut point, &v, &u, &x0).unwrap();
        assert_eq!((a.inputs, a.value.to_bits()), (b.inputs, b.value.to_bits()));
    }
}

/// The toy value without its input cost, declared state-only.
struct StateOnly(ToyValue);
impl ValueFunction<3> for StateOnly {
    type Input = [f64; 2];
    fn stage_value(&self, _: usize, x: &Vector<3>, _: &[f64; 2]) -> f64 {
        self.0.pose_value(x)
    }
    fn stage_upper_bound(&self, _: usize) -> f64 {
        -0.1
    }
    fn terminal_value(&self, x: &Vector<3>) -> f64 {
        self.0.pose_value(x)
    }
    fn terminal_upper_bound(&self) -> f64 {
        -0.1
    }
    fn stage_value_is_state_only(&self) -> bool {
        true
    }
}

#[test]
fn state_only_values_give_the_same_plan_as_per_input_evaluation() {
    let state_only = StateOnly(toy_value([1.0, 0.1], 0.35, 0.0));
    let per_input = toy_value([1.0, 0.1], 0.35, 0.0);
    let u = inputs(3, 0.4, 0.35);
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.15, 12);
    let mut p = DiracMixturePropagator::new(
        model([0.04, 0.04, 0.02]),
        SortingReducer::default(),
        ComponentSchedule::new(vec![10, 6, 3, 1, 1]).unwrap(),
        4,
    )
    .unwrap();
    let (a, _) = check_against_brute_force(&mut p, &state_only, &u, &prior, 5);
    let (b, _) = check_against_brute_force(&mut p, &per_input, &u, &prior, 5);
    assert_eq!((a.inputs, a.value.to_bits()), (b.inputs, b.value.to_bits()));
}

type BudgetProblem =
    (DiracMixturePropagator<common::Model, SortingReducer, 3, 3>, ToyValue, Vec<[f64; 2]>, DiracMixture<3>);

/// The Dirac-mixture toy problem of the budget tests: H = 6, four inputs.
fn budget_problem() -> BudgetProblem {
    let schedule = ComponentSchedule::new(vec![6, 4, 2, 1, 1, 1]).unwrap();
    let p = DiracMixturePropagator::new(model([0.05, 0.05, 0.03]), SortingReducer::default(), schedule, 3)
        .unwrap();
    (p, toy_value([1.0, 0.1], 0.4, 0.01), inputs(4, 0.4, 0.35), prior_mixture([0.0, 0.0, 0.0], 0.2, 9))
}

/// Plans of the budget toy problem with an expansion budget or a deadline.
fn budgeted(max_expansions: Option<u64>, deadline: Option<std::time::Duration>) -> Plan {
    let (_, _, _, prior) = budget_problem();
    budgeted_from(&prior, max_expansions, deadline)
}

/// [`budgeted`] from another starting belief.
fn budgeted_from(
    prior: &DiracMixture<3>,
    max_expansions: Option<u64>,
    deadline: Option<std::time::Duration>,
) -> Plan {
    let (mut p, v, u, _) = budget_problem();
    let options = SearchOptions { max_expansions, deadline, ..SearchOptions::new(6) };
    TreeSearch::new(options).unwrap().plan(&mut p, &v, &u, prior).unwrap()
}

#[test]
fn an_expansion_budget_is_anytime_and_reproducible() {
    let exact = budgeted(None, None);
    assert!(exact.complete);
    let full = exact.stats.nodes_expanded;
    assert!(full > 20, "the toy problem is too easy to test budgets ({full} expansions)");
    // The budget is shared equally over the 4 root children, so 4x the exact cost leaves every
    // subtree at least what the exact search spends there: nothing changes.
    let ample = budgeted(Some(4 * full), None);
    assert!(ample.complete && ample.inputs == exact.inputs && ample.value.to_bits() == exact.value.to_bits());
    // Every root child's first descent is done: |U| (H - 1) + 1 expansions at most for that.
    let mandatory = 4 * 5 + 1;
    for budget in [0, 1, 2, full / 8, full / 4, full / 2, full - 1] {
        let plan = budgeted(Some(budget), None);
        assert_eq!(plan.inputs.len(), 6, "a complete sequence whatever the budget");
        assert!(plan.stats.nodes_expanded <= budget.max(mandatory) + 4, "budget {budget}: {:?}", plan.stats);
        assert!(plan.value <= exact.value, "budget {budget} beat the optimum");
        if budget < mandatory {
            assert!(!plan.complete, "budget {budget} of {full} reported complete");
        }
        // Reproducible.
        let again = budgeted(Some(budget), None);
        assert_eq!((again.inputs, again.value.to_bits()), (plan.inputs, plan.value.to_bits()));
    }
    // The smallest budget still compares every first input on its greedy continuation.
    let tiny = budgeted(Some(0), None);
    assert!(tiny.stats.leaves_evaluated >= 4, "{:?}", tiny.stats);
}

#[test]
fn a_larger_expansion_budget_never_returns_a_worse_plan() {
    // The budget toy problem from several starting beliefs: within each root subtree the
    // traversal is the exact search's up to its cut, a larger budget cuts later, and a better
    // incumbent from an earlier subtree only cuts what cannot beat it.
    let mut improved = 0;
    for (k, centre) in
        [[0.0, 0.0, 0.0], [0.3, -0.4, 0.5], [-0.5, 0.6, -0.8], [1.0, 0.2, 1.4]].iter().enumerate()
    {
        let prior = prior_mixture(*centre, 0.2, 9);
        let plan_with = |max_expansions| budgeted_from(&prior, max_expansions, None);
        let exact = plan_with(None);
        let full = exact.stats.nodes_expanded;
        improved += usize::from(plan_with(Some(0)).value < exact.value);
        let mut previous = f64::NEG_INFINITY;
        for budget in 0..=2 * full {
            let plan = plan_with(Some(budget));
            assert!(plan.value >= previous, "start {k}, budget {budget}: {} after {previous}", plan.value);
            previous = plan.value;
        }
        assert!(previous <= exact.value, "start {k}");
    }
    assert!(improved >= 2, "budgets change the plan on only {improved} of 4 starts: a weak test");
}

#[test]
fn a_deadline_that_has_passed_returns_the_first_descent() {
    let plan = budgeted(None, Some(std::time::Duration::ZERO));
    let first_descent = budgeted(Some(0), None);
    assert!(!plan.complete);
    assert_eq!((plan.inputs, plan.value.to_bits()), (first_descent.inputs, first_descent.value.to_bits()));
    let generous = budgeted(None, Some(std::time::Duration::from_secs(3600)));
    assert!(generous.complete);
}

#[cfg(feature = "parallel")]
#[test]
fn a_parallel_search_with_a_budget_is_reproducible() {
    let (mut p, v, u, prior) = budget_problem();
    let exact = budgeted(None, None);
    let options =
        SearchOptions { max_expansions: Some(exact.stats.nodes_expanded / 4), ..SearchOptions::new(6) };
    let a = TreeSearch::new(options).unwrap().plan_parallel(&mut p, &v, &u, &prior).unwrap();
    let b = TreeSearch::new(options).unwrap().plan_parallel(&mut p.clone(), &v, &u, &prior).unwrap();
    assert_eq!(a, b);
    assert!(a.value <= exact.value && a.inputs.len() == 6);
    let ample =
        SearchOptions { max_expansions: Some(exact.stats.nodes_expanded * 10), ..SearchOptions::new(6) };
    let c = TreeSearch::new(ample).unwrap().plan_parallel(&mut p, &v, &u, &prior).unwrap();
    assert!(c.complete);
    assert_eq!((c.inputs, c.value.to_bits()), (exact.inputs, exact.value.to_bits()));
}

/// The toy value with a state-dependent bound for deterministic points: from `x`, the position
/// moves at most `reach` and the heading at most `max_turn` per step, so in `j` steps `|y|` and
/// `|heading|` shrink by at most `j reach` and `j max_turn`.
struct Reaching {
    inner: ToyValue,
    reach: f64,
    max_turn: f64,
    /// Makes the bound too small by this much (to see the run-time check catch it).
    cheat: f64,
}

impl ValueFunction<3> for Reaching {
    type Input = [f64; 2];
    fn stage_value(&self, step: usize, x: &Vector<3>, u: &[f64; 2]) -> f64 {
        self.inner.stage_value(step, x, u)
    }
    fn stage_upper_bound(&self, step: usize) -> f64 {
        self.inner.stage_upper_bound(step)
    }
    fn terminal_value(&self, x: &Vector<3>) -> f64 {
        self.inner.terminal_value(x)
    }
    fn terminal_upper_bound(&self) -> f64 {
        self.inner.terminal_upper_bound()
    }
    fn point_value_to_go_bound(&self, depth: usize, horizon: usize, x: &Vector<3>) -> Option<f64> {
        let bound: f64 = (1..=horizon - depth)
            .map(|j| {
                let y = (x[1].abs() - j as f64 * self.reach).max(0.0);
                let h = (x[2].abs() - j as f64 * self.max_turn).max(0.0);
                (-0.1 - 0.05 * y - 0.1 * h * h / std::f64::consts::PI).max(-4.0)
            })
            .sum();
        Some(bound - self.cheat)
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// The state-dependent bound keeps branch and bound exact (point propagator: every node is a
    /// deterministic point) and never prunes less.
    #[test]
    fn point_bounds_keep_branch_and_bound_exact(
        x0 in (-0.5..0.5f64, -0.8..0.8f64, -0.9..0.9f64),
        obstacle in (0.5..3.0f64, -1.0..1.0f64),
        radius in 0.1..0.8f64,
        n_inputs in 2usize..=4,
        horizon in 2usize..=6,
    ) {
        let mut p = PointPropagator::new(model([0.05, 0.05, 0.02]));
        let u = inputs(n_inputs, 0.4, 0.35);
        let value = Reaching { inner: toy_value([obstacle.0, obstacle.1], radius, 0.0), reach: 0.4, max_turn: 0.7, cheat: 0.0 };
        let x = Vector::<3>::new(x0.0, x0.1, x0.2);
        let (plan, _) = check_against_brute_force(&mut p, &value, &u, &x, horizon);
        let plain = TreeSearch::new(SearchOptions::new(horizon)).unwrap().plan(&mut p, &value.inner, &u, &x).unwrap();
        prop_assert!(plan.stats.nodes_expanded <= plain.stats.nodes_expanded);
    }

    /// The same with Dirac mixtures whose schedule ends in a deterministic tail.
    #[test]
    fn point_bounds_keep_the_mixture_search_exact(
        x0 in (-0.3..0.3f64, -0.5..0.5f64),
        obstacle in (0.5..2.0f64, -0.7..0.7f64),
        radius in 0.1..0.6f64,
        schedule in prop::sample::select(vec![vec![6, 1, 1, 1], vec![5, 3, 1, 1, 1], vec![4, 1, 1, 1, 1]]),
    ) {
        let horizon = schedule.len();
        let schedule = ComponentSchedule::new(schedule).unwrap();
        let mut p = DiracMixturePropagator::new(model([0.05, 0.05, 0.03]), SortingReducer::default(), schedule, 3).unwrap();
        let value = Reaching { inner: toy_value([obstacle.0, obstacle.1], radius, 0.0), reach: 0.4, max_turn: 0.7, cheat: 0.0 };
        let prior = prior_mixture([x0.0, x0.1, 0.0], 0.2, 9);
        check_against_brute_force(&mut p, &value, &inputs(3, 0.4, 0.35), &prior, horizon);
    }
}

#[test]
fn a_point_bound_that_is_too_small_is_reported() {
    let mut p = PointPropagator::new(model([0.0; 3]));
    let value = Reaching { inner: toy_value([5.0, 3.0], 0.1, 0.0), reach: 0.4, max_turn: 0.7, cheat: 0.5 };
    let err = TreeSearch::new(SearchOptions::new(4)).unwrap().plan(
        &mut p,
        &value,
        &inputs(3, 0.4, 0.35),
        &Vector::<3>::zeros(),
    );
    assert!(matches!(err, Err(Error::UpperBoundViolated { .. })), "{err:?}");
}

#[test]
fn a_point_bound_prunes_where_the_per_stage_bounds_cannot() {
    // Far off the line y = 0 and turned away: the per-stage bound -0.1 is loose, the
    // state-dependent one is not.
    let mut p = PointPropagator::new(model([0.0; 3]));
    let value = Reaching { inner: toy_value([9.0, 9.0], 0.1, 0.0), reach: 0.4, max_turn: 0.7, cheat: 0.0 };
    let u = inputs(3, 0.4, 0.35);
    let x = Vector::<3>::new(0.0, 2.0, 0.8);
    let (bounded, reference) = check_against_brute_force(&mut p, &value, &u, &x, 6);
    let plain = TreeSearch::new(SearchOptions::new(6)).unwrap().plan(&mut p, &value.inner, &u, &x).unwrap();
    assert_eq!(bounded.inputs, reference.inputs);
    assert!(
        bounded.stats.nodes_expanded < plain.stats.nodes_expanded,
        "{:?} vs {:?}",
        bounded.stats,
        plain.stats
    );
}
