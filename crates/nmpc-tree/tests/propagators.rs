//! Propagator semantics: component schedules, the deterministic tail, noise mixtures, the
//! EKF prediction against the Kalman prediction, Monte-Carlo expectations, reductions counted.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{A, Linear, SortingReducer, ToyValue, inputs, model, prior_mixture};
use estimators::{AdditiveNoise, TransitionModel};
use nmpc_tree::{
    ComponentSchedule, DiracMixture, DiracMixturePropagator, Gaussian, GaussianPropagator, Matrix,
    Propagator, SearchOptions, TreeSearch, Vector, brute_force,
};

/// Walks one input sequence and returns the belief at every depth `0 ..= H` (every node but
/// the last prepared for expansion, as the search does).
fn walk<P: Propagator<3>>(p: &mut P, prior: &P::Prior, sequence: &[P::Input]) -> Vec<P::Belief> {
    let (root, _) = p.root(prior, sequence.len()).unwrap();
    let mut beliefs = vec![root];
    for (depth, u) in sequence.iter().enumerate() {
        p.prepare_expansion(depth, &mut beliefs[depth]).unwrap();
        let mut next = beliefs[depth].clone();
        p.propagate(depth, &beliefs[depth], u, &mut next).unwrap();
        beliefs.push(next);
    }
    beliefs
}

#[test]
fn pds_schedule_component_counts_and_deterministic_tail() {
    let noise = 5;
    let m = model([0.0035, 0.0035, 1f64.to_radians()]);
    let mut p =
        DiracMixturePropagator::new(m.clone(), SortingReducer::default(), ComponentSchedule::pds(), noise)
            .unwrap();
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.02, 100);
    let u = inputs(3, 0.06, 25f64.to_radians());
    let sequence = [u[1], u[0], u[2], u[0], u[1], u[1], u[0]];
    let beliefs = walk(&mut p, &prior, &sequence);
    // Propagated mixtures follow the schedule.
    let propagated: Vec<usize> = beliefs[..7].iter().map(|b| b.propagated().unwrap().len()).collect();
    assert_eq!(propagated, vec![25, 20, 14, 8, 1, 1, 1]);
    // Evaluated mixtures: the prior, then the unreduced predictions schedule[i-1] * L_w, then
    // points in the deterministic tail (depth H included).
    let evaluated: Vec<usize> = beliefs.iter().map(|b| b.evaluated().len()).collect();
    assert_eq!(evaluated, vec![100, 25 * noise, 20 * noise, 14 * noise, 8 * noise, 1, 1, 1]);
    assert!(beliefs[7].propagated().is_none(), "depth H is never prepared");
    // Each prediction is exactly the product of the reduced parent with the noise mixture.
    for depth in 0..4 {
        let parent = beliefs[depth].propagated().unwrap();
        let product = parent.predict(p.noise(), |x, w| m.transition(x, &sequence[depth], w)).unwrap();
        assert_eq!(&product, beliefs[depth + 1].evaluated());
        // Reductions keep the mean.
        let reduced = beliefs[depth + 1].propagated().unwrap();
        assert!((reduced.mean() - product.mean()).norm() < 1e-9);
    }
    // 8 -> 1 is exactly the mean of the prediction.
    assert_eq!(beliefs[4].propagated().unwrap().points()[0], beliefs[4].evaluated().mean());
    // After 1 Dirac: the noise at its mean, exactly.
    for depth in 4..7 {
        let x = beliefs[depth].propagated().unwrap().points()[0];
        let expected = m.transition(&x, &sequence[depth], &m.noise_mean());
        assert_eq!(beliefs[depth + 1].evaluated().points(), &[expected]);
    }
}

#[test]
fn constant_schedule_keeps_its_size_and_leaves_the_terminal_product_unreduced() {
    let m = model([0.0035, 0.0035, 1f64.to_radians()]);
    let mut p = DiracMixturePropagator::new(
        m,
        SortingReducer::default(),
        ComponentSchedule::constant(20, 4).unwrap(),
        4,
    )
    .unwrap();
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.02, 20);
    let u = inputs(3, 0.06, 25f64.to_radians());
    let beliefs = walk(&mut p, &prior, &[u[0], u[1], u[2], u[0]]);
    let propagated: Vec<usize> = beliefs[..4].iter().map(|b| b.propagated().unwrap().len()).collect();
    assert_eq!(propagated, vec![20, 20, 20, 20]);
    let evaluated: Vec<usize> = beliefs.iter().map(|b| b.evaluated().len()).collect();
    assert_eq!(evaluated, vec![20, 80, 80, 80, 80]);
    // A prior smaller than the schedule's first entry is kept as it is.
    let small = prior_mixture([0.0, 0.0, 0.0], 0.02, 7);
    let (mut root, _) = p.root(&small, 4).unwrap();
    let report = p.prepare_expansion(0, &mut root).unwrap();
    assert_eq!((root.propagated().unwrap().len(), report.reductions), (7, 0));
    // Propagating an unprepared node is an error, not a silent wrong answer.
    let mut next = root.clone();
    let (fresh, _) = p.root(&prior, 4).unwrap();
    assert!(p.propagate(0, &fresh, &u[0], &mut next).is_err());
}

#[test]
fn reductions_are_counted_in_the_statistics() {
    // Brute force over 3 inputs, PDS-like schedule [6, 4, 2, 1, 1]: the root reduces the
    // 30-Dirac prior once; the 3 depth-1 and 9 depth-2 nodes reduce with the reducer, the 27
    // depth-3 nodes reduce to the mean; the tail and depth H do not reduce.
    let mut p = DiracMixturePropagator::new(
        model([0.01, 0.01, 0.01]),
        SortingReducer::default(),
        ComponentSchedule::new(vec![6, 4, 2, 1, 1]).unwrap(),
        3,
    )
    .unwrap();
    let v = ToyValue { obstacle: [9.0, 9.0], radius: 0.1, turn_cost: 0.0 };
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.1, 30);
    let reference = brute_force(&mut p, &v, &inputs(3, 0.3, 0.3), &prior, 5).unwrap();
    assert_eq!(reference.stats.reductions, 1 + 3 + 9 + 27);
    assert_eq!(reference.stats.propagations, 3 + 9 + 27 + 81 + 243);
}

#[test]
fn noise_mixture_matches_the_model_noise_moments() {
    let m = model([0.0035, 0.0035, 1f64.to_radians()]);
    for l in [4, 5, 7, 10] {
        let p =
            DiracMixturePropagator::new(m.clone(), SortingReducer::default(), ComponentSchedule::pds(), l)
                .unwrap();
        assert_eq!(p.noise().len(), l);
        assert!(p.noise().mean().norm() < 1e-14);
        let cov = p.noise().covariance();
        assert!((cov - m.noise_covariance()).norm() < 1e-12 * m.noise_covariance().norm(), "L_w = {l}");
    }
    let p = DiracMixturePropagator::new(m, SortingReducer::default(), ComponentSchedule::pds(), 1).unwrap();
    assert_eq!(p.noise().points(), &[Vector::<3>::zeros()]);
}

#[test]
fn gaussian_prediction_is_the_kalman_prediction_on_a_linear_model() {
    let q = Matrix::<3>::new(0.02, 0.01, 0.0, 0.01, 0.03, 0.0, 0.0, 0.0, 0.01);
    let model = AdditiveNoise::new(Linear, q).unwrap();
    let mut p = GaussianPropagator::new(model, 4000, 5).unwrap();
    let p0 = Matrix::<3>::new(0.5, 0.1, 0.0, 0.1, 0.4, 0.05, 0.0, 0.05, 0.3);
    let prior = Gaussian::new(Vector::<3>::new(1.0, -1.0, 0.5), p0).unwrap();
    let beliefs = walk(&mut p, &prior, &[0.3, -0.2, 0.1]);
    let a = Matrix::<3>::from_row_slice(&A);
    let (mut m, mut c) = (*prior.mean(), *prior.covariance());
    for (depth, u) in [0.3, -0.2, 0.1].iter().enumerate() {
        m = a * m + Vector::<3>::new(0.0, 0.0, *u);
        c = a * c * a.transpose() + q;
        let b = &beliefs[depth + 1];
        assert!((b.mean - m).norm() < 1e-12);
        assert!((b.covariance - c).norm() < 1e-12);
        // Monte-Carlo expectation of a quadratic: E{(x-m)^T (x-m)} = tr(C), with a 5-sigma
        // allowance for 4000 samples (the variance of the estimate is 2 tr(C^2) / S).
        let mc = p.expectation(depth + 1, b, |x| (x - m).norm_squared());
        let sigma = (2.0 * (c * c).trace() / 4000.0).sqrt();
        assert!((mc - c.trace()).abs() < 5.0 * sigma, "{mc} vs {}", c.trace());
        // Depths use different draws.
        assert_ne!(b.samples[0] - b.mean, beliefs[depth].samples[0] - beliefs[depth].mean);
    }
}

#[test]
fn gaussian_zero_covariance_gives_point_evaluations() {
    let model = AdditiveNoise::new(Linear, Matrix::<3>::zeros()).unwrap();
    let mut p = GaussianPropagator::new(model, 10, 1).unwrap();
    let prior = Gaussian::new(Vector::<3>::new(1.0, 2.0, 3.0), Matrix::<3>::zeros()).unwrap();
    let beliefs = walk(&mut p, &prior, &[0.5, 0.5]);
    for b in &beliefs {
        assert!(b.samples.iter().all(|s| (s - b.mean).norm() < 1e-15));
        assert!((p.expectation(0, b, |x| x[0]) - b.mean[0]).abs() < 1e-12);
    }
}

#[test]
fn pds_plans_with_the_real_reducer_match_brute_force() {
    // The workspace reducer (dm-reduce) in the loop, on a small PDS-like schedule.
    let mut p = DiracMixturePropagator::new(
        model([0.03, 0.03, 0.02]),
        dm_reduce::Reducer::<3>::default(),
        ComponentSchedule::new(vec![8, 6, 3, 1, 1]).unwrap(),
        4,
    )
    .unwrap();
    let v = ToyValue { obstacle: [1.0, 0.05], radius: 0.3, turn_cost: 0.01 };
    let u = inputs(3, 0.3, 0.35);
    let prior: DiracMixture<3> = prior_mixture([0.0, 0.0, 0.0], 0.1, 40);
    let reference = brute_force(&mut p, &v, &u, &prior, 5).unwrap();
    let plan = TreeSearch::new(SearchOptions::new(5)).unwrap().plan(&mut p, &v, &u, &prior).unwrap();
    assert_eq!(plan.inputs, reference.inputs);
    assert_eq!(plan.value.to_bits(), reference.value.to_bits());
    assert!(plan.stats.reductions <= reference.stats.reductions);
}

/// Forwards everything but `expectations`, which it leaves to the trait's default.
struct DefaultExpectations<P>(P);

impl<P: Propagator<3>> Propagator<3> for DefaultExpectations<P> {
    type Input = P::Input;
    type Prior = P::Prior;
    type Belief = P::Belief;
    fn check_horizon(&self, horizon: usize) -> nmpc_tree::Result<()> {
        self.0.check_horizon(horizon)
    }
    fn root(
        &mut self,
        prior: &P::Prior,
        horizon: usize,
    ) -> nmpc_tree::Result<(P::Belief, nmpc_tree::StepReport)> {
        self.0.root(prior, horizon)
    }
    fn propagate(
        &mut self,
        depth: usize,
        belief: &P::Belief,
        input: &P::Input,
        out: &mut P::Belief,
    ) -> nmpc_tree::Result<nmpc_tree::StepReport> {
        self.0.propagate(depth, belief, input, out)
    }
    fn prepare_expansion(
        &mut self,
        depth: usize,
        belief: &mut P::Belief,
    ) -> nmpc_tree::Result<nmpc_tree::StepReport> {
        self.0.prepare_expansion(depth, belief)
    }
    fn expectation<F: FnMut(&Vector<3>) -> f64>(&self, depth: usize, belief: &P::Belief, f: F) -> f64 {
        self.0.expectation(depth, belief, f)
    }
}

/// `expectations` (all functions in one pass, as the search takes a node's stage values) must
/// equal `expectation` per function bit for bit: the overrides of the mixture and Gaussian
/// propagators, and the trait's default.
fn check_expectations<P: Propagator<3>>(p: &P, beliefs: &[P::Belief]) {
    let f = |k: usize, x: &Vector<3>| (x[0] * (k as f64 + 1.0)).sin() + x[1] * x[2] - k as f64 * x.norm();
    for (depth, b) in beliefs.iter().enumerate() {
        for functions in [1, 3, 9] {
            let mut out = vec![f64::NAN; functions];
            p.expectations(
                depth,
                b,
                |x, v| v.iter_mut().enumerate().for_each(|(k, o)| *o = f(k, x)),
                &mut out,
            );
            for (k, o) in out.iter().enumerate() {
                assert_eq!(
                    o.to_bits(),
                    p.expectation(depth, b, |x| f(k, x)).to_bits(),
                    "depth {depth}, f{k}"
                );
            }
        }
    }
}

#[test]
fn expectations_of_several_functions_equal_one_expectation_each() {
    let m = model([0.0035, 0.0035, 1f64.to_radians()]);
    let u = inputs(3, 0.06, 25f64.to_radians());
    let sequence = [u[1], u[0], u[2], u[0], u[1]];
    let prior = prior_mixture([0.0, 0.0, 0.0], 0.02, 60);
    let mk = || {
        DiracMixturePropagator::new(m.clone(), SortingReducer::default(), ComponentSchedule::pds(), 5)
            .unwrap()
    };
    let mut p = mk();
    let beliefs = walk(&mut p, &prior, &sequence);
    check_expectations(&p, &beliefs);
    let mut d = DefaultExpectations(mk());
    let beliefs = walk(&mut d, &prior, &sequence);
    check_expectations(&d, &beliefs);

    let q = Matrix::<3>::new(0.02, 0.01, 0.0, 0.01, 0.03, 0.0, 0.0, 0.0, 0.01);
    let mut g = GaussianPropagator::new(AdditiveNoise::new(Linear, q).unwrap(), 50, 5).unwrap();
    let prior = Gaussian::new(Vector::<3>::new(1.0, -1.0, 0.5), Matrix::<3>::identity() * 0.3).unwrap();
    let beliefs = walk(&mut g, &prior, &[0.3, -0.2, 0.1]);
    check_expectations(&g, &beliefs);
}
