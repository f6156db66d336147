//! Particle-filter behaviour: ESS, log-weights, resampling reset, collapse recovery,
//! determinism and every error path.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use estimators::nalgebra::DVector;
use estimators::{
    AdditiveNoise, DeterministicTransition, DiracMixture, Error, LikelihoodWorkspace, Matrix,
    MeasurementModel, MeasurementNoise, ParticleFilter, ParticleFilterOptions, Regularisation,
    ResamplePolicy, Resampling, TransitionModel, Vector,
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
    let options = ParticleFilterOptions {
        resampling: Resampling::Systematic,
        policy: ResamplePolicy::EssBelow(0.5),
        ..Default::default()
    };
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
        let options = ParticleFilterOptions { resampling: scheme, policy: ResamplePolicy::EssBelow(0.3), ..Default::default() };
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

/// FNV-1a over the bits of every particle and log-weight: a fingerprint of the filter state.
fn fingerprint(pf: &ParticleFilter<2>) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    let bits = pf.particles().iter().flat_map(|p| p.iter().copied()).chain(pf.log_weights().iter().copied());
    for v in bits {
        for b in v.to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01B3);
        }
    }
    h
}

/// Ten predict/update steps of every resampling scheme and policy from seed 17, then the
/// generator's next output: with regularisation off the filter must draw exactly the numbers
/// it drew before regularisation existed (the closed-loop records depend on it). The golden
/// fingerprints were recorded from the filter without the regularisation option.
#[test]
fn default_options_draw_the_same_numbers_as_before_regularisation() {
    use rand::Rng;
    let mut found = Vec::new();
    for resampling in
        [Resampling::Systematic, Resampling::Stratified, Resampling::Multinomial, Resampling::Residual]
    {
        for policy in [ResamplePolicy::EveryStep, ResamplePolicy::EssBelow(0.5)] {
            let options = ParticleFilterOptions { resampling, policy, ..Default::default() };
            let (mut pf, mut rng) = gaussian_filter(17, options);
            for k in 0..10 {
                pf.predict(&drift_model(), &0.1, &mut rng).unwrap();
                pf.update(&FirstCoordinate { std: 0.3 }, &DVector::from_element(1, 0.1 * k as f64), &mut rng)
                    .unwrap();
            }
            found.push((fingerprint(&pf), rng.next_u64()));
        }
    }
    let golden: [(u64, u64); 8] = [
        (0x465f728c1b966aeb, 0xb05233aa4f8c001b),
        (0x15b003586467d4a2, 0xc3576afab2a089ca),
        (0xd73397258bba7330, 0x393f9ef2fed37ec),
        (0x2371183125bab1f5, 0x805cd3efcbde59f5),
        (0xd351d9b922200998, 0xac9c8bf83044e522),
        (0xa01bb02012c1469c, 0xe6655ad4608ab01d),
        (0x628e3c358a2a6b7f, 0xb00cdeb4286dae2e),
        (0x2f962e9dca20c8d6, 0x602e75647cc0bbf8),
    ];
    assert_eq!(found, golden, "found {found:x?}");
    // Spelling the option out gives the same filter as the default.
    let spelled = ParticleFilterOptions { regularisation: Regularisation::Off, ..Default::default() };
    assert_eq!(spelled, ParticleFilterOptions::default());
}

fn regularised(bandwidth_factor: f64) -> ParticleFilterOptions {
    ParticleFilterOptions {
        regularisation: Regularisation::GaussianKernel { bandwidth_factor },
        ..Default::default()
    }
}

/// Regularisation moves every resampled particle by a draw of `N(0, h^2 S)` (S: the weighted
/// covariance before resampling) after the same ancestors as plain resampling: the mean stays,
/// the covariance becomes that of the kernel density, `(1 + h^2) S`.
#[test]
fn regularisation_jitter_is_the_kernel_scaled_to_the_weighted_covariance() {
    // A weighted cloud: a Gaussian prior reweighted by one measurement, not resampled.
    let options = ParticleFilterOptions { policy: ResamplePolicy::Never, ..Default::default() };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(21);
    let correlated = Matrix::<2>::new(1.0, 0.6, 0.6, 1.0);
    let mut weighted =
        ParticleFilter::from_gaussian(Vector::<2>::zeros(), correlated, 400, options, &mut rng).unwrap();
    weighted.predict(&drift_model(), &0.0, &mut rng).unwrap();
    weighted.update(&FirstCoordinate { std: 0.5 }, &DVector::from_element(1, 0.4), &mut rng).unwrap();
    let (s, n) = (weighted.covariance(), weighted.particle_count());

    let mut plain =
        ParticleFilter::new(weighted.mixture().clone(), ParticleFilterOptions::default()).unwrap();
    let mut kernel = ParticleFilter::new(weighted.mixture().clone(), regularised(2.0)).unwrap();
    plain.resample(&mut rng.clone());
    kernel.resample(&mut rng);
    let h = Regularisation::GaussianKernel { bandwidth_factor: 2.0 }.bandwidth(2, n);
    assert!((h - 2.0 * estimators::optimal_gaussian_bandwidth(2, n)).abs() < 1e-15);
    assert!(kernel.mixture().is_uniform());

    let jitter: Vec<Vector<2>> =
        kernel.particles().iter().zip(plain.particles()).map(|(a, b)| a - b).collect();
    assert!(jitter.iter().all(|j| j.norm() > 0.0), "every particle moves");
    // Sample moments of n draws of N(0, C), C = h^2 S: standard error of C_ij is
    // sqrt((C_ii C_jj + C_ij^2) / n), of the mean sqrt(C_ii / n). Bounds at 4 standard errors.
    let expected = s * (h * h);
    let jitter_cov = jitter.iter().map(|j| j * j.transpose()).sum::<Matrix<2>>() / n as f64;
    let jitter_mean = jitter.iter().sum::<Vector<2>>() / n as f64;
    for i in 0..2 {
        assert!(jitter_mean[i].abs() < 4.0 * (expected[(i, i)] / n as f64).sqrt(), "mean {jitter_mean}");
        for j in 0..2 {
            let se = ((expected[(i, i)] * expected[(j, j)] + expected[(i, j)].powi(2)) / n as f64).sqrt();
            assert!(
                (jitter_cov[(i, j)] - expected[(i, j)]).abs() < 4.0 * se,
                "({i},{j}): {jitter_cov} vs {expected}"
            );
        }
    }
    // The jitter is not a rescaled copy of the identity: S is correlated and so is the jitter.
    assert!(expected[(0, 1)].abs() > 0.1 * (expected[(0, 0)] * expected[(1, 1)]).sqrt());
}

/// The regularised filter is as reproducible as the plain one, and differs from it.
#[test]
fn regularised_filter_is_reproducible() {
    let run = |options| {
        let (mut pf, mut rng) = gaussian_filter(33, options);
        for k in 0..5 {
            pf.predict(&drift_model(), &0.1, &mut rng).unwrap();
            pf.update(&FirstCoordinate { std: 0.3 }, &DVector::from_element(1, 0.1 * k as f64), &mut rng)
                .unwrap();
        }
        pf.particles().to_vec()
    };
    assert_eq!(run(regularised(1.0)), run(regularised(1.0)));
    assert_ne!(run(regularised(1.0)), run(ParticleFilterOptions::default()));
}

/// A cloud without spread in some direction: no jitter there (the covariance falls back to its
/// eigen-factor), full jitter along the directions with spread, and nothing non-finite.
#[test]
fn regularisation_of_degenerate_clouds() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    // Every particle the same point: S = 0 up to the rounding of the mean, nothing moves.
    let point = Vector::<2>::new(1.0, -2.0);
    let mut pf =
        ParticleFilter::new(DiracMixture::uniform(vec![point; 50]).unwrap(), regularised(1.0)).unwrap();
    pf.resample(&mut rng);
    assert!(pf.particles().iter().all(|x| (x - point).norm() < 1e-14), "{:?}", pf.particles());
    // Points on the line y = 2x + 1 (rank-one S): jittered points stay on the line.
    let line: Vec<Vector<2>> =
        (0..50).map(|i| Vector::<2>::new(i as f64 * 0.1, i as f64 * 0.2 + 1.0)).collect();
    let mut pf = ParticleFilter::new(DiracMixture::uniform(line.clone()).unwrap(), regularised(1.0)).unwrap();
    pf.resample(&mut rng);
    assert!(pf.particles().iter().all(|x| (x[1] - 2.0 * x[0] - 1.0).abs() < 1e-9));
    assert!(pf.particles().iter().filter(|x| line.contains(x)).count() < 5, "the particles moved");
    // A single particle.
    let mut pf =
        ParticleFilter::new(DiracMixture::uniform(vec![Vector::<2>::zeros()]).unwrap(), regularised(1.0))
            .unwrap();
    pf.resample(&mut rng);
    assert_eq!(pf.particles(), &[Vector::<2>::zeros()]);
}

#[test]
fn invalid_bandwidth_factors_are_named_errors() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    for factor in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let result = ParticleFilter::<2>::from_gaussian(
            Vector::<2>::zeros(),
            Matrix::<2>::identity(),
            10,
            regularised(factor),
            &mut rng,
        );
        assert!(
            matches!(result, Err(Error::InvalidParameter { name: "regularisation bandwidth factor", .. })),
            "{factor}"
        );
        let prior = DiracMixture::uniform(vec![Vector::<2>::zeros()]).unwrap();
        assert!(ParticleFilter::new(prior, regularised(factor)).is_err());
    }
}
