//! Particle-filter behaviour: ESS, log-weights, resampling reset, collapse recovery,
//! determinism and every error path.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use estimators::nalgebra::DVector;
use estimators::{
    AdditiveNoise, DeterministicTransition, DiracMixture, Error, LikelihoodWorkspace, Matrix,
    MeasurementModel, MeasurementNoise, ParticleFilter, ParticleFilterOptions, ResamplePolicy, Resampling,
    TransitionModel, Vector,
};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Direct observation of the first coordinate with standard deviation `std`.
struct FirstCoordinate {
    std: f64,
}
impl MeasurementModel<2> for FirstCoordinate {
    fn measurement_dim(&self) -> usize {
        1
    }
    fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) {
        out[0] = x[0];
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::Diagonal(DVector::from_element(1, self.std))
    }
}

/// A likelihood that is zero everywhere (`-inf`) or NaN everywhere.
struct Impossible {
    nan: bool,
}
impl MeasurementModel<2> for Impossible {
    fn measurement_dim(&self) -> usize {
        1
    }
    fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) {
        out[0] = if self.nan { f64::NAN } else { x[0] };
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::Diagonal(DVector::from_element(1, 1.0))
    }
    fn log_likelihood_with(&self, x: &Vector<2>, z: &DVector<f64>, ws: &mut LikelihoodWorkspace) -> f64 {
        if self.nan { ws.gaussian_log_likelihood(self, x, z) } else { f64::NEG_INFINITY }
    }
}

struct Drift;
impl DeterministicTransition<2> for Drift {
    type Input = f64;
    fn apply(&self, x: &Vector<2>, u: &f64) -> Vector<2> {
        Vector::<2>::new(x[0] + 0.1 * x[1] + u, 0.9 * x[1])
    }
}

fn drift_model() -> AdditiveNoise<Drift, 2> {
    AdditiveNoise::new(Drift, Matrix::<2>::new(0.01, 0.002, 0.002, 0.02)).unwrap()
}

fn three_particles(weights: Vec<f64>, policy: ResamplePolicy) -> ParticleFilter<2> {
    let points = vec![Vector::<2>::new(0.0, 0.0), Vector::<2>::new(1.0, 0.5), Vector::<2>::new(2.0, -0.5)];
    let options = ParticleFilterOptions { policy, ..Default::default() };
    ParticleFilter::new(DiracMixture::new(points, weights).unwrap(), options).unwrap()
}

fn gaussian_filter(seed: u64, options: ParticleFilterOptions) -> (ParticleFilter<2>, Xoshiro256PlusPlus) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let pf =
        ParticleFilter::from_gaussian(Vector::<2>::zeros(), Matrix::<2>::identity(), 400, options, &mut rng)
            .unwrap();
    (pf, rng)
}

#[test]
fn ess_is_n_for_uniform_and_one_for_one_hot_weights() {
    let uniform = three_particles(vec![1.0, 1.0, 1.0], ResamplePolicy::Never);
    assert!((uniform.ess() - 3.0).abs() < 1e-12);
    let one_hot = three_particles(vec![0.0, 0.0, 5.0], ResamplePolicy::Never);
    assert!((one_hot.ess() - 1.0).abs() < 1e-15);
    let (pf, _) = gaussian_filter(1, ParticleFilterOptions::default());
    assert!((pf.ess() - 400.0).abs() < 1e-9);
    // In between: weights (1/2, 1/4, 1/4) give 1 / (1/4 + 1/16 + 1/16) = 8/3.
    let mixed = three_particles(vec![2.0, 1.0, 1.0], ResamplePolicy::Never);
    assert!((mixed.ess() - 8.0 / 3.0).abs() < 1e-12);
}

/// Likelihoods of e^-500000 underflow in linear space; log-weights keep the exact ratios.
#[test]
fn log_weights_survive_likelihoods_that_underflow() {
    let mut pf = three_particles(vec![1.0, 1.0, 1.0], ResamplePolicy::Never);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let report =
        pf.update(&FirstCoordinate { std: 1.0 }, &DVector::from_element(1, 1000.0), &mut rng).unwrap();
    assert!(!report.collapsed && !report.resampled);
    assert!(report.log_evidence.is_finite() && report.log_evidence < -490_000.0);
    let lw = pf.log_weights();
    // ln w_1 - ln w_2 = -(999^2 - 998^2) / 2 = -998.5, and ln w_0 - ln w_2 = -(1000^2 - 998^2)/2.
    assert!((lw[1] - lw[2] + 998.5).abs() < 1e-6 * 998.5);
    assert!((lw[0] - lw[2] + 1998.0).abs() < 1e-6 * 1998.0);
    assert!((pf.weights()[2] - 1.0).abs() < 1e-15);
    assert!((pf.ess() - 1.0).abs() < 1e-12);
}

#[test]
fn update_weights_match_bayes_rule_and_evidence() {
    let mut pf = three_particles(vec![0.5, 0.3, 0.2], ResamplePolicy::Never);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let std = 0.8;
    let z = 1.3;
    let report = pf.update(&FirstCoordinate { std }, &DVector::from_element(1, z), &mut rng).unwrap();
    let density =
        |x: f64| (-(z - x).powi(2) / (2.0 * std * std)).exp() / (std * (2.0 * std::f64::consts::PI).sqrt());
    let unnormalised = [0.5 * density(0.0), 0.3 * density(1.0), 0.2 * density(2.0)];
    let evidence: f64 = unnormalised.iter().sum();
    for (w, u) in pf.weights().iter().zip(unnormalised) {
        assert!((w - u / evidence).abs() < 1e-14);
    }
    assert!((report.log_evidence - evidence.ln()).abs() < 1e-12);
    let ess = 1.0 / unnormalised.iter().map(|u| (u / evidence).powi(2)).sum::<f64>();
    assert!((report.ess - ess).abs() < 1e-12);
    assert!((pf.ess() - ess).abs() < 1e-12);
}

#[test]
fn weights_reset_to_uniform_after_resampling() {
    let mut pf = three_particles(vec![0.7, 0.2, 0.1], ResamplePolicy::EveryStep);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    let report = pf.update(&FirstCoordinate { std: 1.0 }, &DVector::from_element(1, 0.4), &mut rng).unwrap();
    assert!(report.resampled);
    assert!(report.ess < 3.0);
    assert!(pf.weights().iter().all(|w| (w - 1.0 / 3.0).abs() < 1e-15));
    assert!(pf.log_weights().iter().all(|l| (l + 3f64.ln()).abs() < 1e-15));
    assert!((pf.ess() - 3.0).abs() < 1e-12);
    // Resampled particles are copies of the originals.
    let originals = [0.0, 1.0, 2.0];
    assert!(pf.particles().iter().all(|p| originals.contains(&p[0])));
    let belief = pf.mixture();
    assert!(belief.is_uniform());
    assert_eq!(belief.points(), pf.particles());
}

#[test]
fn ess_policy_resamples_only_below_threshold() {
    let options =
        ParticleFilterOptions { resampling: Resampling::Systematic, policy: ResamplePolicy::EssBelow(0.5) };
    let (mut pf, mut rng) = gaussian_filter(2, options);
    // A weak measurement barely changes the weights: ESS stays high, no resampling.
    let weak = pf.update(&FirstCoordinate { std: 10.0 }, &DVector::from_element(1, 0.0), &mut rng).unwrap();
    assert!(weak.ess > 200.0 && !weak.resampled);
    assert!(!pf.mixture().is_uniform());
    // A sharp measurement drops the ESS below 200: resample.
    let sharp = pf.update(&FirstCoordinate { std: 0.05 }, &DVector::from_element(1, 0.3), &mut rng).unwrap();
    assert!(sharp.ess < 200.0 && sharp.resampled);
    assert!(pf.mixture().is_uniform());
}

#[test]
fn total_collapse_keeps_prior_weights_and_reports_it() {
    for nan in [false, true] {
        let mut pf = three_particles(vec![0.5, 0.3, 0.2], ResamplePolicy::Never);
        let before = (pf.particles().to_vec(), pf.weights().to_vec());
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        let report = pf.update(&Impossible { nan }, &DVector::from_element(1, 0.0), &mut rng).unwrap();
        assert!(report.collapsed, "nan = {nan}");
        assert_eq!(report.invalid_likelihoods, if nan { 3 } else { 0 });
        assert!(report.log_evidence.is_infinite() && report.log_evidence < 0.0);
        assert!(!report.resampled);
        assert_eq!((pf.particles().to_vec(), pf.weights().to_vec()), before);
        assert!(pf.mean().iter().all(|v| v.is_finite()));
        assert!((report.ess - pf.ess()).abs() < 1e-15);
    }
    // With SIR the kept prior weights are then resampled as usual.
    let mut pf = three_particles(vec![0.5, 0.3, 0.2], ResamplePolicy::EveryStep);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let report = pf.update(&Impossible { nan: false }, &DVector::from_element(1, 0.0), &mut rng).unwrap();
    assert!(report.collapsed && report.resampled);
    assert!(pf.mixture().is_uniform());
}

/// Particles whose likelihood is NaN get weight zero; the others are normalised among
/// themselves.
#[test]
fn nan_likelihoods_of_some_particles_get_zero_weight() {
    struct NanLeft;
    impl MeasurementModel<2> for NanLeft {
        fn measurement_dim(&self) -> usize {
            1
        }
        fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) {
            out[0] = if x[0] < 0.5 { f64::NAN } else { x[0] };
        }
        fn noise(&self) -> MeasurementNoise {
            MeasurementNoise::Diagonal(DVector::from_element(1, 1.0))
        }
    }
    let mut pf = three_particles(vec![1.0, 1.0, 1.0], ResamplePolicy::Never);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let report = pf.update(&NanLeft, &DVector::from_element(1, 1.5), &mut rng).unwrap();
    assert!(!report.collapsed);
    assert_eq!(report.invalid_likelihoods, 1);
    assert_eq!(pf.weights()[0].to_bits(), 0.0f64.to_bits(), "exactly zero weight");
    assert!((pf.weights()[1] - 0.5).abs() < 1e-15 && (pf.weights()[2] - 0.5).abs() < 1e-15);
}

fn trajectory(seed: u64) -> Vec<Vector<2>> {
    let (mut pf, mut rng) = gaussian_filter(seed, ParticleFilterOptions::default());
    let model = drift_model();
    let mut means = Vec::new();
    for k in 0..10 {
        pf.predict(&model, &0.1, &mut rng).unwrap();
        pf.update(&FirstCoordinate { std: 0.3 }, &DVector::from_element(1, 0.1 * k as f64), &mut rng)
            .unwrap();
        means.push(pf.mean());
    }
    means.extend_from_slice(pf.particles());
    means
}

#[test]
fn same_seed_same_trajectory_different_seed_different() {
    let a = trajectory(17);
    assert_eq!(a, trajectory(17), "same seed must reproduce bit for bit");
    let b = trajectory(18);
    assert!(a.iter().zip(&b).all(|(x, y)| x != y), "different seeds should differ everywhere");
}

#[test]
fn prediction_moves_the_cloud_like_the_model() {
    // 400 particles from N(0, I) through x' = F x + (u, 0) + w: mean F m + (u, 0), covariance
    // F F' + Q; the standard error of a mean component is ~ sqrt(1.01 / 400) = 0.05.
    let (mut pf, mut rng) = gaussian_filter(5, ParticleFilterOptions::default());
    let m0 = pf.mean();
    let p0 = pf.covariance();
    let model = drift_model();
    pf.predict(&model, &1.0, &mut rng).unwrap();
    let f = Matrix::<2>::new(1.0, 0.1, 0.0, 0.9);
    let expected_mean = f * m0 + Vector::<2>::new(1.0, 0.0);
    let expected_cov = f * p0 * f.transpose() + model.noise_covariance();
    assert!((pf.mean() - expected_mean).amax() < 0.03, "{} vs {expected_mean}", pf.mean());
    // Sample covariance of the propagated cloud vs the propagated sample covariance: only the
    // noise draws differ (standard error ~ sqrt(2 * 0.02^2 / 400) + cross terms ~ 0.01).
    assert!((pf.covariance() - expected_cov).amax() < 0.05);
    assert!((pf.ess() - 400.0).abs() < 1e-9, "prediction must not change the weights");
}

#[test]
fn error_variants() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    // Invalid options.
    for fraction in [0.0, -0.5, 1.5, f64::NAN] {
        let options =
            ParticleFilterOptions { policy: ResamplePolicy::EssBelow(fraction), ..Default::default() };
        assert!(matches!(
            ParticleFilter::<2>::from_gaussian(
                Vector::<2>::zeros(),
                Matrix::<2>::identity(),
                10,
                options,
                &mut rng
            ),
            Err(Error::InvalidParameter { name: "ESS threshold", .. })
        ));
    }
    assert!(matches!(
        ParticleFilter::<2>::from_gaussian(
            Vector::<2>::zeros(),
            Matrix::<2>::identity(),
            0,
            Default::default(),
            &mut rng
        ),
        Err(Error::InvalidParameter { name: "particle count", .. })
    ));
    assert!(matches!(
        ParticleFilter::<2>::from_gaussian(
            Vector::<2>::zeros(),
            Matrix::<2>::new(1.0, 2.0, 2.0, 1.0),
            10,
            Default::default(),
            &mut rng
        ),
        Err(Error::InvalidCovariance { which: "initial state", .. })
    ));
    assert!(matches!(
        ParticleFilter::<2>::from_gaussian(
            Vector::<2>::new(f64::NAN, 0.0),
            Matrix::<2>::identity(),
            10,
            Default::default(),
            &mut rng
        ),
        Err(Error::NonFinite { what: "initial mean" })
    ));

    let mut pf = three_particles(vec![0.5, 0.3, 0.2], ResamplePolicy::Never);
    let snapshot = (pf.particles().to_vec(), pf.log_weights().to_vec());
    // Measurement of the wrong dimension, non-finite measurement, invalid noise.
    assert!(matches!(
        pf.update(&FirstCoordinate { std: 1.0 }, &DVector::zeros(2), &mut rng),
        Err(Error::DimensionMismatch { what: "measurement", expected: 1, found: 2 })
    ));
    assert!(matches!(
        pf.update(&FirstCoordinate { std: 1.0 }, &DVector::from_element(1, f64::INFINITY), &mut rng),
        Err(Error::NonFinite { what: "measurement" })
    ));
    assert!(matches!(
        pf.update(&FirstCoordinate { std: 0.0 }, &DVector::zeros(1), &mut rng),
        Err(Error::InvalidCovariance { which: "measurement noise", .. })
    ));
    // A transition that returns NaN, and a process noise that is not a covariance.
    struct Exploding;
    impl TransitionModel<2, 2> for Exploding {
        type Input = ();
        fn transition(&self, x: &Vector<2>, _: &(), w: &Vector<2>) -> Vector<2> {
            Vector::<2>::new(x[0] / 0.0 * 0.0, x[1] + w[1])
        }
        fn noise_covariance(&self) -> Matrix<2> {
            Matrix::<2>::identity()
        }
    }
    assert!(matches!(
        pf.predict(&Exploding, &(), &mut rng),
        Err(Error::NonFinite { what: "predicted particle" })
    ));
    struct BadNoise;
    impl TransitionModel<2, 2> for BadNoise {
        type Input = ();
        fn transition(&self, x: &Vector<2>, _: &(), w: &Vector<2>) -> Vector<2> {
            x + w
        }
        fn noise_covariance(&self) -> Matrix<2> {
            Matrix::<2>::new(1.0, 0.0, 0.3, 1.0)
        }
    }
    assert!(matches!(
        pf.predict(&BadNoise, &(), &mut rng),
        Err(Error::InvalidCovariance { which: "process noise", .. })
    ));
    // Failed calls leave the filter unchanged.
    assert_eq!((pf.particles().to_vec(), pf.log_weights().to_vec()), snapshot);

    // Errors of the Dirac-mixture layer convert with `?` and keep their message.
    fn build() -> estimators::Result<DiracMixture<1>> {
        Ok(DiracMixture::uniform(Vec::new())?)
    }
    let err = build().unwrap_err();
    assert!(matches!(err, Error::DiracMixture(dirac_mixture::Error::Empty)));
    assert_eq!(err.to_string(), dirac_mixture::Error::Empty.to_string());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Whatever the likelihood, the weights stay normalised, the ESS stays in [1, N] and the
    /// log-weights stay consistent with the weights.
    #[test]
    fn weights_stay_normalised(
        z in -50.0f64..50.0,
        std in 0.01f64..10.0,
        seed in 0u64..1000,
        scheme in prop_oneof![
            Just(Resampling::Systematic), Just(Resampling::Stratified),
            Just(Resampling::Multinomial), Just(Resampling::Residual)
        ],
    ) {
        let options = ParticleFilterOptions { resampling: scheme, policy: ResamplePolicy::EssBelow(0.3) };
        let (mut pf, mut rng) = gaussian_filter(seed, options);
        for _ in 0..3 {
            pf.predict(&drift_model(), &0.0, &mut rng).unwrap();
            let report = pf.update(&FirstCoordinate { std }, &DVector::from_element(1, z), &mut rng).unwrap();
            prop_assert!(!report.collapsed);
            let sum: f64 = pf.weights().iter().sum();
            prop_assert!((sum - 1.0).abs() < 1e-12);
            prop_assert!(report.ess >= 1.0 - 1e-9 && report.ess <= 400.0 + 1e-9);
            for (w, l) in pf.weights().iter().zip(pf.log_weights()) {
                prop_assert!((w - l.exp()).abs() < 1e-15);
            }
        }
    }
}
