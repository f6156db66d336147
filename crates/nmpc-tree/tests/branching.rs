//! The AND-OR search with measurement branches: branch and bound against its brute-force twin,
//! exact values of looking on problems solved by hand, the posterior update against the Kalman
//! filter, budgets and errors.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{Ranges, SortingReducer, ToyValue, inputs, model, prior_mixture};
use dm_reduce::Reducer;
use estimators::nalgebra::DVector;
use estimators::{
    AdditiveNoise, DeterministicTransition, LikelihoodWorkspace, Matrix, MeasurementModel, MeasurementNoise,
    Vector,
};
use nmpc_tree::branching::{
    BranchingPropagator, BranchingSearch, MeasurementBranching, brute_force_branching,
};
use nmpc_tree::{
    ComponentSchedule, DiracMixture, DiracMixturePropagator, Error, Propagator, SearchOptions, TreeSearch,
    ValueFunction,
};
use proptest::prelude::*;

/// Ranges to two landmarks whose noise grows with the distance from a light at `light`
/// (a state-dependent likelihood, as a sensor overrides it).
#[derive(Debug, Clone)]
struct LightRanges {
    light: [f64; 2],
    slope: f64,
    floor: f64,
}

impl LightRanges {
    fn sigma(&self, x: &Vector<3>) -> f64 {
        self.slope * (x[0] - self.light[0]).hypot(x[1] - self.light[1]) + self.floor
    }
}

impl MeasurementModel<3> for LightRanges {
    fn measurement_dim(&self) -> usize {
        2
    }
    fn measure_into(&self, x: &Vector<3>, out: &mut DVector<f64>) {
        Ranges.measure_into(x, out);
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::Diagonal(DVector::from_element(2, self.floor))
    }
    fn log_likelihood_with(&self, x: &Vector<3>, z: &DVector<f64>, _: &mut LikelihoodWorkspace) -> f64 {
        let s = self.sigma(x);
        let h = self.measure(x);
        let r2 = (z - h).norm_squared();
        -0.5 * r2 / (s * s) - 2.0 * s.ln() - (2.0 * std::f64::consts::PI).ln()
    }
}

fn assert_same_as_brute_force<P, S, V>(
    propagator: &mut P,
    sensor: &S,
    value: &V,
    inputs: &[P::Input],
    prior: &P::Prior,
    horizon: usize,
    branching: MeasurementBranching,
) -> (nmpc_tree::Plan, nmpc_tree::Plan)
where
    P: BranchingPropagator<3>,
    S: MeasurementModel<3>,
    V: ValueFunction<3, Input = P::Input>,
{
    let mut search = BranchingSearch::new(SearchOptions::new(horizon), branching).unwrap();
    let plan = search.plan(propagator, sensor, value, inputs, prior).unwrap();
    let reference =
        brute_force_branching(propagator, sensor, value, inputs, prior, horizon, branching).unwrap();
    assert_eq!(
        plan.value.to_bits(),
        reference.value.to_bits(),
        "value {} vs {}",
        plan.value,
        reference.value
    );
    assert_eq!(plan.inputs, reference.inputs, "policy path");
    assert_eq!(plan.inputs.len(), horizon);
    assert!(plan.complete && reference.complete);
    assert!(plan.stats.propagations <= reference.stats.propagations);
    // The same search again, on the reused workspace: the same plan bit for bit.
    let again = search.plan(propagator, sensor, value, inputs, prior).unwrap();
    assert_eq!((again.inputs.clone(), again.value.to_bits()), (plan.inputs.clone(), plan.value.to_bits()));
    (plan, reference)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    /// Random small problems: schedules, horizons, branching depths and measurement counts,
    /// input sets, priors, obstacles and lights; branch and bound equals brute force exactly.
    #[test]
    fn branch_and_bound_equals_brute_force(
        horizon in 2usize..=4,
        depths_frac in 0.0f64..1.0,
        measurements in 1usize..=3,
        first in 2usize..=6,
        input_count in 2usize..=3,
        turn in 0.2f64..0.6,
        spread in 0.02f64..0.3,
        obstacle_x in 0.2f64..0.9,
        obstacle_y in -0.3f64..0.3,
        radius in 0.05f64..0.3,
        turn_cost in 0.0f64..0.2,
        light_x in -0.5f64..1.5,
        slope in 0.0f64..0.5,
        floor in 0.005f64..0.1,
    ) {
        let depths = 1 + ((horizon - 1) as f64 * depths_frac) as usize;
        let depths = depths.min(horizon - 1);
        let mut counts = vec![first];
        for d in 1..horizon {
            counts.push((counts[d - 1] / 2).max(1));
        }
        let schedule = ComponentSchedule::new(counts).unwrap();
        let mut propagator =
            DiracMixturePropagator::new(model([0.01, 0.01, 0.02]), SortingReducer::default(), schedule, 2).unwrap();
        let sensor = LightRanges { light: [light_x, 0.0], slope, floor };
        let value = ToyValue { obstacle: [obstacle_x, obstacle_y], radius, turn_cost };
        let u = inputs(input_count, 0.25, turn);
        let prior = prior_mixture([0.0, 0.0, 0.0], spread, 12);
        let branching = MeasurementBranching::new(depths, measurements).unwrap();
        assert_same_as_brute_force(&mut propagator, &sensor, &value, &u, &prior, horizon, branching);
    }
}

/// The workspace's own reducer (not only the test reducer), a deeper tree: still exact.
#[test]
fn exact_with_the_workspace_reducer() {
    let schedule = ComponentSchedule::new(vec![8, 6, 3, 1]).unwrap();
    let mut propagator =
        DiracMixturePropagator::new(model([0.01, 0.01, 0.02]), Reducer::<3>::default(), schedule, 3).unwrap();
    let sensor = LightRanges { light: [0.5, 0.3], slope: 0.3, floor: 0.01 };
    let value = ToyValue { obstacle: [0.6, 0.05], radius: 0.15, turn_cost: 0.05 };
    let u = inputs(3, 0.25, 0.4);
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.2, 40);
    for (depths, measurements) in [(1, 3), (2, 2)] {
        let branching = MeasurementBranching::new(depths, measurements).unwrap();
        let (plan, reference) =
            assert_same_as_brute_force(&mut propagator, &sensor, &value, &u, &prior, 4, branching);
        assert!(plan.stats.propagations < reference.stats.propagations, "the bound prunes something here");
    }
}

/// State (hidden side s = +-1, position y); the input moves y by -1, 0 or +1.
#[derive(Debug, Clone)]
struct Walk;

impl DeterministicTransition<2> for Walk {
    type Input = f64;
    fn apply(&self, x: &Vector<2>, u: &f64) -> Vector<2> {
        Vector::<2>::new(x[0], x[1] + u)
    }
}

/// Measures the side with noise `sigma`.
#[derive(Debug, Clone)]
struct Side {
    sigma: f64,
}

impl MeasurementModel<2> for Side {
    fn measurement_dim(&self) -> usize {
        1
    }
    fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) {
        out[0] = x[0];
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::from_std_devs(DVector::from_element(1, self.sigma))
    }
}

/// A sensor that learns nothing: the same likelihood for every state.
#[derive(Debug, Clone)]
struct Blind;

impl MeasurementModel<2> for Blind {
    fn measurement_dim(&self) -> usize {
        1
    }
    fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) {
        out[0] = x[0];
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::from_std_devs(DVector::from_element(1, 1.0))
    }
    fn log_likelihood_with(&self, _: &Vector<2>, _: &DVector<f64>, _: &mut LikelihoodWorkspace) -> f64 {
        -1.0
    }
}

/// Be at the hidden side at the end: `-(y - s)^2`; each step costs `step_cost`.
#[derive(Debug, Clone)]
struct Reach {
    step_cost: f64,
}

impl ValueFunction<2> for Reach {
    type Input = f64;
    fn stage_value(&self, _: usize, _: &Vector<2>, u: &f64) -> f64 {
        -self.step_cost * u.abs()
    }
    fn stage_upper_bound(&self, _: usize) -> f64 {
        0.0
    }
    fn terminal_value(&self, x: &Vector<2>) -> f64 {
        -(x[1] - x[0]).powi(2)
    }
    fn terminal_upper_bound(&self) -> f64 {
        0.0
    }
}

type WalkPropagator = DiracMixturePropagator<AdditiveNoise<Walk, 2>, Reducer<2>, 2, 2>;

fn walk_propagator(horizon: usize) -> WalkPropagator {
    let model = AdditiveNoise::new(Walk, Matrix::<2>::identity() * 1e-14).unwrap();
    DiracMixturePropagator::new(
        model,
        Reducer::<2>::default(),
        ComponentSchedule::constant(2, horizon).unwrap(),
        1,
    )
    .unwrap()
}

fn two_sides() -> DiracMixture<2> {
    DiracMixture::uniform(vec![Vector::<2>::new(-1.0, 0.0), Vector::<2>::new(1.0, 0.0)]).unwrap()
}

/// Worked by hand: with a precise sensor, a decision after the measurement reaches the side
/// (value 0 minus one step); open loop the best is to stay in the middle (value -1); with a
/// uselessly noisy sensor looking is worth (almost) nothing.
#[test]
fn the_value_of_looking_is_exact_on_a_problem_solved_by_hand() {
    let inputs = [-1.0, 0.0, 1.0];
    let value = Reach { step_cost: 0.1 };
    let mut p = walk_propagator(2);
    let open =
        TreeSearch::new(SearchOptions::new(2)).unwrap().plan(&mut p, &value, &inputs, &two_sides()).unwrap();
    assert!((open.value + 1.0).abs() < 1e-9, "open loop {}", open.value);
    let branching = MeasurementBranching::new(1, 2).unwrap();
    let mut search = BranchingSearch::new(SearchOptions::new(2), branching).unwrap();
    let looking = search.plan(&mut p, &Side { sigma: 0.01 }, &value, &inputs, &two_sides()).unwrap();
    // Stay (no step cost), see the side, step to it (0.1).
    assert!((looking.value + 0.1).abs() < 1e-9, "closed loop {}", looking.value);
    assert_eq!(looking.first_input(), 1);
    // A sensor with sigma 100: the posterior is the prior up to 1e-4, the value open loop's.
    let noisy = search.plan(&mut p, &Side { sigma: 100.0 }, &value, &inputs, &two_sides()).unwrap();
    assert!((noisy.value - open.value).abs() < 1e-3, "noisy {} vs open {}", noisy.value, open.value);
    // Horizon 3, branching at depths 1 and 2: looking once is enough, the same value.
    let mut p3 = walk_propagator(3);
    let b2 = MeasurementBranching::new(2, 2).unwrap();
    let mut s3 = BranchingSearch::new(SearchOptions::new(3), b2).unwrap();
    let deep = s3.plan(&mut p3, &Side { sigma: 0.01 }, &value, &inputs, &two_sides()).unwrap();
    assert!((deep.value + 0.1).abs() < 1e-9, "{}", deep.value);
}

/// A sensor that learns nothing gives exactly the open-loop decision and value (up to the
/// rounding of the branch average).
#[test]
fn a_blind_sensor_gives_the_open_loop_plan() {
    let schedule = ComponentSchedule::new(vec![6, 4, 2, 1]).unwrap();
    let model = AdditiveNoise::new(Walk, Matrix::<2>::identity() * 0.01).unwrap();
    let mut p = DiracMixturePropagator::new(model, Reducer::<2>::default(), schedule, 3).unwrap();
    let prior = DiracMixture::uniform(
        (0..6).map(|i| Vector::<2>::new(0.3 * i as f64 - 0.75, 0.1 * i as f64)).collect(),
    )
    .unwrap();
    let inputs = [-1.0, 0.0, 0.5, 1.0];
    let value = Reach { step_cost: 0.05 };
    let open = TreeSearch::new(SearchOptions::new(4)).unwrap().plan(&mut p, &value, &inputs, &prior).unwrap();
    for (k, m) in [(1, 3), (2, 2), (3, 1)] {
        let mut search =
            BranchingSearch::new(SearchOptions::new(4), MeasurementBranching::new(k, m).unwrap()).unwrap();
        let blind = search.plan(&mut p, &Blind, &value, &inputs, &prior).unwrap();
        assert_eq!(blind.first_input(), open.first_input(), "K {k} M {m}");
        assert!((blind.value - open.value).abs() < 1e-12 * (1.0 + open.value.abs()), "K {k} M {m}");
    }
}

/// The branches of a linear-Gaussian problem against exact answers: a 1-D prior N(0, 1) as
/// 300 LCD samples, z = x + v with v ~ N(0, 0.5^2), 5 branches. Each branch's posterior is
/// the Kalman filter's at its measurement, and its probability the quadrature of its
/// definition, `p_j = int N(x; 0, 1) q_j(x) dx` with `q_j(x) = N(z_j; x, r) / sum_k
/// N(z_k; x, r)`.
#[test]
fn branches_match_the_kalman_update_and_their_definition() {
    #[derive(Debug, Clone)]
    struct Still;
    impl DeterministicTransition<1> for Still {
        type Input = ();
        fn apply(&self, x: &Vector<1>, _: &()) -> Vector<1> {
            *x
        }
    }
    #[derive(Debug, Clone)]
    struct Direct;
    impl MeasurementModel<1> for Direct {
        fn measurement_dim(&self) -> usize {
            1
        }
        fn measure_into(&self, x: &Vector<1>, out: &mut DVector<f64>) {
            out[0] = x[0];
        }
        fn noise(&self) -> MeasurementNoise {
            MeasurementNoise::from_std_devs(DVector::from_element(1, 0.5))
        }
    }
    let r = 0.25;
    let samples =
        dirac_mixture::gaussian::sample(&Vector::<1>::zeros(), &Matrix::<1>::new(1.0), 300).unwrap();
    let model = AdditiveNoise::new(Still, Matrix::<1>::zeros()).unwrap();
    let schedule = ComponentSchedule::new(vec![300, 300]).unwrap();
    let mut p = DiracMixturePropagator::new(model, Reducer::<1>::default(), schedule, 1).unwrap();
    let (mut root, _) = p.root(&samples, 2).unwrap();
    p.prepare_expansion(0, &mut root).unwrap();
    let mut predicted = root.clone();
    p.propagate(0, &root, &(), &mut predicted).unwrap();
    let mut branches = Vec::new();
    p.branch(1, &predicted, &Direct, 5, &mut branches).unwrap();
    assert_eq!(branches.len(), 5);
    let total: f64 = branches.iter().map(|b| b.probability).sum();
    assert!((total - 1.0).abs() < 1e-12);
    let zs: Vec<f64> = branches.iter().map(|b| b.measurement[0]).collect();
    assert!(zs.iter().sum::<f64>().abs() < 1e-9, "the measurements are centred: {zs:?}");
    assert!(zs.windows(2).all(|w| (w[0] - w[1]).abs() > 0.1), "spread: {zs:?}");
    // Quadrature of the definition on [-8, 8].
    let density = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let likelihood = |z: f64, x: f64| (-0.5 * (z - x) * (z - x) / r).exp();
    let membership =
        |j: usize, x: f64| likelihood(zs[j], x) / zs.iter().map(|&z| likelihood(z, x)).sum::<f64>();
    let steps = 40_000;
    let h = 16.0 / steps as f64;
    let gain = 1.0 / (1.0 + r);
    let post_var = r / (1.0 + r);
    for (j, b) in branches.iter().enumerate() {
        let mut m0 = 0.0;
        for k in 0..=steps {
            let x = -8.0 + k as f64 * h;
            m0 += density(x) * membership(j, x) * if k == 0 || k == steps { 0.5 } else { 1.0 } * h;
        }
        assert!((b.probability - m0).abs() < 2e-3, "branch {j}: probability {} vs {m0}", b.probability);
        let posterior = b.belief.evaluated();
        let (mean, var) = (posterior.mean()[0], posterior.covariance()[(0, 0)]);
        assert!((mean - gain * zs[j]).abs() < 2e-3, "branch {j}: mean {mean} vs {}", gain * zs[j]);
        assert!((var - post_var).abs() < 2e-3, "branch {j}: variance {var} vs {post_var}");
    }
}

/// An anytime budget: a plan always exists (every subtree's greedy descent), it is marked
/// incomplete when the budget cut it, and a budget large enough gives the exact plan.
#[test]
fn budgets_give_a_plan_and_enough_budget_the_exact_one() {
    let schedule = ComponentSchedule::new(vec![6, 4, 2, 1, 1]).unwrap();
    let mut p =
        DiracMixturePropagator::new(model([0.01, 0.01, 0.02]), SortingReducer::default(), schedule, 2)
            .unwrap();
    let sensor = LightRanges { light: [0.5, 0.0], slope: 0.2, floor: 0.02 };
    let value = ToyValue { obstacle: [0.7, 0.0], radius: 0.2, turn_cost: 0.02 };
    let u = inputs(3, 0.25, 0.4);
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.1, 12);
    let branching = MeasurementBranching::new(1, 2).unwrap();
    let exact = BranchingSearch::new(SearchOptions::new(5), branching)
        .unwrap()
        .plan(&mut p, &sensor, &value, &u, &prior)
        .unwrap();
    let tiny = SearchOptions { max_expansions: Some(0), ..SearchOptions::new(5) };
    let cut =
        BranchingSearch::new(tiny, branching).unwrap().plan(&mut p, &sensor, &value, &u, &prior).unwrap();
    assert!(!cut.complete);
    assert_eq!(cut.inputs.len(), 5);
    assert!(cut.value <= exact.value + 1e-12);
    assert!(cut.stats.nodes_expanded < exact.stats.nodes_expanded);
    let generous = SearchOptions { max_expansions: Some(1_000_000), ..SearchOptions::new(5) };
    let full =
        BranchingSearch::new(generous, branching).unwrap().plan(&mut p, &sensor, &value, &u, &prior).unwrap();
    assert!(full.complete);
    assert_eq!((full.inputs, full.value.to_bits()), (exact.inputs, exact.value.to_bits()));
}

/// Settings errors name what is wrong.
#[test]
fn branching_settings_are_checked() {
    let err = BranchingSearch::<()>::new(SearchOptions::new(3), MeasurementBranching::new(3, 2).unwrap())
        .unwrap_err();
    match err {
        Error::InvalidParameter { name, reason } => {
            assert_eq!(name, "branching.depths");
            assert!(reason.contains("horizon 3"), "{reason}");
        }
        other => panic!("unexpected {other:?}"),
    }
    assert!(matches!(
        MeasurementBranching::new(0, 2),
        Err(Error::InvalidParameter { name: "branching.depths", .. })
    ));
    assert!(matches!(
        MeasurementBranching::new(1, 0),
        Err(Error::InvalidParameter { name: "branching.measurements", .. })
    ));
    assert_eq!(MeasurementBranching::new(2, 3).unwrap().max_subtrees(5), 225);
    // An empty input set.
    let mut p = walk_propagator(2);
    let mut search =
        BranchingSearch::new(SearchOptions::new(2), MeasurementBranching::new(1, 2).unwrap()).unwrap();
    let none: [f64; 0] = [];
    assert!(matches!(
        search.plan(&mut p, &Side { sigma: 0.1 }, &Reach { step_cost: 0.0 }, &none, &two_sides()),
        Err(Error::EmptyInputSet)
    ));
}

/// Through `Controller`: the planner of `PdsPlanner::with_measurement_branching` decides as a
/// hand-written loop with the same streams and `BranchingSearch` does, step for step.
#[test]
fn the_controller_runs_the_branching_search() {
    use estimators::rand::{Rng, SeedableRng};
    use estimators::{ParticleFilter, TransitionModel, Xoshiro256PlusPlus};
    use nmpc_tree::{Controller, PdsPlanner};

    let model = model([0.02, 0.02, 0.02]);
    let value = ToyValue { obstacle: [0.9, 0.0], radius: 0.25, turn_cost: 0.0 };
    let inputs = vec![[0.2, 0.0], [0.2, 0.4], [0.2, -0.4]];
    let m0 = Vector::<3>::zeros();
    let p0 = Matrix::<3>::from_diagonal(&Vector::<3>::new(1e-2, 1e-2, 1e-3));
    let schedule = ComponentSchedule::new(vec![8, 4, 1, 1]).unwrap();
    let branching = MeasurementBranching::new(1, 2).unwrap();
    let planner =
        PdsPlanner::new(schedule.clone()).unwrap().with_measurement_branching(Ranges, branching).unwrap();
    let mut controller = Controller::builder(model.clone(), Ranges, value.clone())
        .inputs(inputs.clone())
        .planner(planner)
        .estimator_with(move |rng| ParticleFilter::from_gaussian(m0, p0, 120, Default::default(), rng))
        .seed(5)
        .build()
        .unwrap();

    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let mut pf = ParticleFilter::from_gaussian(m0, p0, 120, Default::default(), &mut rng).unwrap();
    let reducer = Reducer::<3>::new(dm_reduce::ReducerOptions::planning()).unwrap();
    let mut propagator = DiracMixturePropagator::new(model.clone(), reducer, schedule, 5).unwrap();
    let mut search = BranchingSearch::new(SearchOptions::new(4), branching).unwrap();
    let mut truth = Vector::<3>::new(0.05, -0.05, 0.0);
    for _ in 0..4 {
        let z = Ranges.measure(&truth);
        pf.update(&Ranges, &z, &mut rng).unwrap();
        let _seed = rng.next_u64();
        let expected = search.plan(&mut propagator, &Ranges, &value, &inputs, pf.mixture()).unwrap();
        let decision = controller.step(&z).unwrap();
        assert_eq!(decision.index, expected.first_input());
        assert_eq!(decision.value.to_bits(), expected.value.to_bits());
        assert_eq!(decision.plan, expected.inputs);
        let u = inputs[expected.first_input()];
        truth = model.transition(&truth, &u, &Vector::<3>::zeros());
        pf.predict(&model, &u, &mut rng).unwrap();
    }
}

/// A small Light Dark: state (position s, done flag); input 0 stops (absorbing), others move;
/// the position is measured with noise `slope |s - light| + floor`; stopping within 0.5 of the
/// origin is worth +100, elsewhere -100, a move -1, all discounted by 0.95 per step.
#[derive(Debug, Clone)]
struct Lit;

impl DeterministicTransition<2> for Lit {
    type Input = f64;
    fn apply(&self, x: &Vector<2>, u: &f64) -> Vector<2> {
        if x[1] >= 0.5 {
            *x
        } else if *u == 0.0 {
            Vector::<2>::new(x[0], 1.0)
        } else {
            Vector::<2>::new(x[0] + u, 0.0)
        }
    }
}

#[derive(Debug, Clone)]
struct LightSensor {
    light: f64,
    slope: f64,
    floor: f64,
}

impl MeasurementModel<2> for LightSensor {
    fn measurement_dim(&self) -> usize {
        1
    }
    fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) {
        out[0] = x[0];
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::from_std_devs(DVector::from_element(1, self.floor))
    }
    fn log_likelihood_with(&self, x: &Vector<2>, z: &DVector<f64>, _: &mut LikelihoodWorkspace) -> f64 {
        let s = self.slope * (x[0] - self.light).abs() + self.floor;
        let r = (z[0] - x[0]) / s;
        -0.5 * r * r - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
    }
}

#[derive(Debug, Clone)]
struct StopAtOrigin {
    tight_bound: bool,
}

impl ValueFunction<2> for StopAtOrigin {
    type Input = f64;
    fn stage_value(&self, step: usize, x: &Vector<2>, u: &f64) -> f64 {
        let discount = 0.95f64.powi(step as i32);
        if x[1] >= 0.5 {
            0.0
        } else if *u == 0.0 {
            discount * if x[0].abs() < 0.5 { 100.0 } else { -100.0 }
        } else {
            -discount
        }
    }
    fn stage_upper_bound(&self, step: usize) -> f64 {
        100.0 * 0.95f64.powi(step as i32)
    }
    fn terminal_value(&self, _: &Vector<2>) -> f64 {
        0.0
    }
    fn terminal_upper_bound(&self) -> f64 {
        0.0
    }
    fn value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        // One stop at most: the +100 once, at the earliest at `depth`.
        (self.tight_bound && depth < horizon).then(|| 100.0 * 0.95f64.powi(depth as i32))
    }
    fn may_terminate(&self) -> bool {
        true
    }
    fn is_terminal(&self, x: &Vector<2>) -> bool {
        x[1] >= 0.5
    }
}

type LitPropagator = DiracMixturePropagator<AdditiveNoise<Lit, 2>, SortingReducer, 2, 2>;

fn lit_propagator(counts: Vec<usize>) -> LitPropagator {
    let model = AdditiveNoise::new(Lit, Matrix::<2>::zeros()).unwrap();
    DiracMixturePropagator::new(model, SortingReducer::default(), ComponentSchedule::new(counts).unwrap(), 1)
        .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// Terminal states and a value-to-go bound: the open-loop search and the AND-OR search
    /// equal their exhaustive twins exactly, and expand fewer nodes.
    #[test]
    fn terminal_states_are_cut_off_exactly(
        horizon in 2usize..=5,
        depths in 1usize..=2,
        measurements in 1usize..=3,
        light in -4.0f64..4.0,
        slope in 0.1f64..1.0,
        offset in -3.0f64..3.0,
        width in 0.5f64..4.0,
        tight_bound in proptest::bool::ANY,
    ) {
        let depths = depths.min(horizon - 1);
        let mut counts: Vec<usize> = vec![6];
        for d in 1..horizon {
            counts.push(counts[d - 1].saturating_sub(2).max(1));
        }
        let mut p = lit_propagator(counts);
        let sensor = LightSensor { light, slope, floor: 0.05 };
        let value = StopAtOrigin { tight_bound };
        let inputs = [0.0, -2.0, -1.0, 1.0, 2.0];
        let prior = DiracMixture::uniform(
            (0..6).map(|i| Vector::<2>::new(offset + width * (i as f64 / 5.0 - 0.5), 0.0)).collect(),
        ).unwrap();
        let open = TreeSearch::new(SearchOptions::new(horizon)).unwrap().plan(&mut p, &value, &inputs, &prior).unwrap();
        let open_reference = nmpc_tree::brute_force(&mut p, &value, &inputs, &prior, horizon).unwrap();
        prop_assert_eq!(&open.inputs, &open_reference.inputs);
        prop_assert_eq!(open.value.to_bits(), open_reference.value.to_bits());
        prop_assert!(open.stats.nodes_expanded < open_reference.stats.nodes_expanded);
        let branching = MeasurementBranching::new(depths, measurements).unwrap();
        let mut search = BranchingSearch::new(SearchOptions::new(horizon), branching).unwrap();
        let closed = search.plan(&mut p, &sensor, &value, &inputs, &prior).unwrap();
        let reference = brute_force_branching(&mut p, &sensor, &value, &inputs, &prior, horizon, branching).unwrap();
        prop_assert_eq!(&closed.inputs, &reference.inputs);
        prop_assert_eq!(closed.value.to_bits(), reference.value.to_bits());
        prop_assert!(closed.value.is_finite() && closed.value <= 100.0);
    }
}

/// The explanation of a decision that plans to look, on the problem solved by hand: stay,
/// see the side (two branches of probability 1/2, each posterior on its side), then step to
/// the side seen; every first input's value against the hand computation.
#[test]
fn the_explanation_shows_the_branches_worked_by_hand() {
    let inputs = [-1.0, 0.0, 1.0];
    let value = Reach { step_cost: 0.1 };
    let mut p = walk_propagator(2);
    let mut search =
        BranchingSearch::new(SearchOptions::new(2), MeasurementBranching::new(1, 2).unwrap()).unwrap();
    let sensor = Side { sigma: 0.01 };
    let plan = search.plan(&mut p, &sensor, &value, &inputs, &two_sides()).unwrap();
    let e = search.explain(&mut p, &sensor, &value, &inputs, &two_sides(), &plan.inputs).unwrap();
    assert_eq!(e.input_values[plan.first_input()].to_bits(), plan.value.to_bits());
    // Stepping first (to y = -1, say) costs 0.1; on the side stepped to, stay (0); on the
    // other, one step back to y = 0 (0.1) ends 1 away (-1): -0.1 + (0 - 1.1) / 2 = -0.65.
    assert!((e.input_values[1] + 0.1).abs() < 1e-9, "{:?}", e.input_values);
    for u in [0, 2] {
        assert!((e.input_values[u] + 0.65).abs() < 1e-6, "{:?}", e.input_values);
    }
    assert_eq!(e.branches.len(), 1);
    let b = &e.branches[0];
    assert_eq!(b.depth, 1);
    assert_eq!(b.branches.len(), 2);
    let total: f64 = b.branches.iter().map(|x| x.probability).sum();
    assert!((total - 1.0).abs() < 1e-12);
    let mut sides: Vec<(f64, usize)> = b
        .branches
        .iter()
        .map(|x| {
            assert!((x.probability - 0.5).abs() < 1e-6, "{}", x.probability);
            assert!((x.value + 0.1).abs() < 1e-6, "{}", x.value);
            let mean = x.posterior.mean();
            assert!((mean[0].abs() - 1.0).abs() < 1e-6, "posterior on one side: {mean:?}");
            assert!((x.measurement[0] - mean[0]).abs() < 0.1, "{:?} vs {mean:?}", x.measurement);
            (mean[0], x.input)
        })
        .collect();
    sides.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert_eq!(sides.iter().map(|s| s.1).collect::<Vec<_>>(), [0, 2], "step to the side seen");
    assert_eq!(b.branches[b.followed].input, plan.inputs[1]);
    // The path: the prediction before the measurement (both sides), the followed posterior.
    assert_eq!(e.plan.len(), 2);
    assert_eq!(e.plan[0].predicted.len(), 2);
    let followed = e.plan[0].propagated.as_ref().unwrap().mean();
    assert_eq!(followed.map(f64::to_bits), b.branches[b.followed].posterior.mean().map(f64::to_bits));
    let err = search.explain(&mut p, &sensor, &value, &inputs, &two_sides(), &[1]).unwrap_err();
    assert!(matches!(err, Error::InvalidParameter { name: "plan", .. }), "{err}");
}

/// Random decisions of the AND-OR search: the explained value of every first input is at most
/// the plan's, the chosen one's is the plan's bit for bit, and each branching depth's branches
/// average to the value the search gave their node.
#[test]
fn explanations_agree_with_the_search_on_random_problems() {
    let mut runner =
        proptest::test_runner::TestRunner::new(ProptestConfig { cases: 16, ..ProptestConfig::default() });
    runner
        .run(
            &(2usize..=4, 1usize..=3, 2usize..=3, 0.02f64..0.3, -0.5f64..1.5, 0.0f64..0.5),
            |(horizon, measurements, input_count, spread, light_x, slope)| {
                let depths = (horizon - 1).min(2);
                let mut counts = vec![6];
                for d in 1..horizon {
                    counts.push((counts[d - 1] / 2).max(1));
                }
                let schedule = ComponentSchedule::new(counts).unwrap();
                let mut p = DiracMixturePropagator::new(
                    model([0.01, 0.01, 0.02]),
                    SortingReducer::default(),
                    schedule,
                    2,
                )
                .unwrap();
                let sensor = LightRanges { light: [light_x, 0.0], slope, floor: 0.02 };
                let value = ToyValue { obstacle: [0.5, 0.0], radius: 0.15, turn_cost: 0.05 };
                let u = inputs(input_count, 0.25, 0.4);
                let prior = prior_mixture([0.0, 0.0, 0.0], spread, 12);
                let branching = MeasurementBranching::new(depths, measurements).unwrap();
                let mut search = BranchingSearch::new(SearchOptions::new(horizon), branching).unwrap();
                let plan = search.plan(&mut p, &sensor, &value, &u, &prior).unwrap();
                let e = search.explain(&mut p, &sensor, &value, &u, &prior, &plan.inputs).unwrap();
                prop_assert_eq!(e.input_values[plan.first_input()].to_bits(), plan.value.to_bits());
                prop_assert!(e.input_values.iter().all(|v| *v <= plan.value));
                // Every first input's value is the exhaustive optimum of the policies starting
                // with it (the others made worthless at step 0).
                for first in 0..u.len() {
                    let forced = ForceFirst { inner: &value, inputs: &u, first };
                    let reference =
                        brute_force_branching(&mut p, &sensor, &forced, &u, &prior, horizon, branching)
                            .unwrap();
                    prop_assert_eq!(reference.inputs[0], first);
                    prop_assert!(
                        (reference.value - e.input_values[first]).abs()
                            < 1e-12 * (1.0 + reference.value.abs()),
                        "input {}: {} vs {}",
                        first,
                        reference.value,
                        e.input_values[first]
                    );
                }
                prop_assert_eq!(e.branches.len(), depths);
                prop_assert_eq!(e.plan.len(), horizon);
                let mut path_value = e.root_value;
                for b in &e.branches {
                    let total: f64 = b.branches.iter().map(|x| x.probability).sum();
                    prop_assert!((total - 1.0).abs() < 1e-9);
                    prop_assert_eq!(b.branches[b.followed].input, plan.inputs[b.depth]);
                    let best = b.branches.iter().map(|x| x.probability).fold(0.0, f64::max);
                    prop_assert_eq!(b.branches[b.followed].probability.to_bits(), best.to_bits());
                    if b.depth == 1 {
                        let average: f64 = b.branches.iter().map(|x| x.probability * x.value).sum();
                        path_value += average;
                        prop_assert!((path_value - plan.value).abs() < 1e-9 * (1.0 + plan.value.abs()));
                    }
                }
                Ok(())
            },
        )
        .unwrap();
}

/// `inner` with every first input but `first` worth -1e6 at step 0: the optimum of the
/// policies that start with `first`.
struct ForceFirst<'a, V> {
    inner: &'a V,
    inputs: &'a [[f64; 2]],
    first: usize,
}

impl<V: ValueFunction<3, Input = [f64; 2]>> ValueFunction<3> for ForceFirst<'_, V> {
    type Input = [f64; 2];
    fn stage_value(&self, step: usize, x: &Vector<3>, u: &[f64; 2]) -> f64 {
        let v = self.inner.stage_value(step, x, u);
        if step == 0 && u.map(f64::to_bits) != self.inputs[self.first].map(f64::to_bits) {
            v - 1e6
        } else {
            v
        }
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
}
