//! EKF and particle filter against the closed-form Kalman filter on a linear-Gaussian system
//! with full-rank, correlated process noise (non-zero mean) and correlated measurement noise.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{input, kalman_filter, simulate, system};
use estimators::{ExtendedKalmanFilter, ParticleFilter, ParticleFilterOptions, ResamplePolicy, Resampling};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

const STEPS: usize = 50;

/// On a linear model with analytic Jacobians the EKF *is* the Kalman filter: the Joseph form
/// and the textbook form `(I - K H) P` agree to round-off.
#[test]
fn ekf_equals_closed_form_kalman_filter_over_50_steps() {
    let sys = system(true);
    for data_seed in [1, 2] {
        let zs = simulate(&sys, STEPS, data_seed);
        let reference = kalman_filter(&sys, &zs);
        let mut ekf = ExtendedKalmanFilter::new(sys.m0, sys.p0).unwrap();
        for (k, z) in zs.iter().enumerate() {
            ekf.predict(&sys.transition, &input(k)).unwrap();
            ekf.update(&sys.measurement, z).unwrap();
            let (m, p) = reference[k];
            assert!((ekf.mean() - m).amax() < 1e-10, "step {k}: mean {} vs {m}", ekf.mean());
            assert!(
                (ekf.covariance() - p).amax() < 1e-10,
                "step {k}: covariance {} vs {p}",
                ekf.covariance()
            );
            assert_eq!(
                ekf.covariance(),
                ekf.covariance().transpose(),
                "covariance must stay exactly symmetric"
            );
        }
    }
}

/// With the finite-difference default Jacobians the EKF still matches the Kalman filter, to
/// the accuracy of central differences on a linear function (~1e-10 per entry).
#[test]
fn ekf_with_default_jacobians_matches_kalman_filter() {
    let sys = system(false);
    let zs = simulate(&sys, STEPS, 3);
    let reference = kalman_filter(&sys, &zs);
    let mut ekf = ExtendedKalmanFilter::new(sys.m0, sys.p0).unwrap();
    for (k, z) in zs.iter().enumerate() {
        ekf.predict(&sys.transition, &input(k)).unwrap();
        ekf.update(&sys.measurement, z).unwrap();
        let (m, p) = reference[k];
        assert!((ekf.mean() - m).amax() < 1e-7, "step {k}");
        assert!((ekf.covariance() - p).amax() < 1e-7, "step {k}");
    }
}

/// Errors of one particle-filter run against the Kalman filter, in units of the posterior
/// standard deviations: `(max, rms)` of the mean error `|dm_i| / sigma_i` and of the
/// normalised covariance error `|dP_ij| / (sigma_i sigma_j)` over all steps and entries.
fn pf_errors(options: ParticleFilterOptions, particles: usize, data_seed: u64, pf_seed: u64) -> [f64; 4] {
    let sys = system(true);
    let zs = simulate(&sys, STEPS, data_seed);
    let reference = kalman_filter(&sys, &zs);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(pf_seed);
    let mut pf = ParticleFilter::from_gaussian(sys.m0, sys.p0, particles, options, &mut rng).unwrap();
    let (mut max_mean, mut sum_mean, mut max_cov, mut sum_cov) = (0.0f64, 0.0, 0.0f64, 0.0);
    for (k, z) in zs.iter().enumerate() {
        pf.predict(&sys.transition, &input(k), &mut rng).unwrap();
        let report = pf.update(&sys.measurement, z, &mut rng).unwrap();
        assert!(!report.collapsed);
        let (m, p) = reference[k];
        let (pm, pp) = (pf.mean(), pf.covariance());
        for i in 0..3 {
            let e = (pm[i] - m[i]).abs() / p[(i, i)].sqrt();
            max_mean = max_mean.max(e);
            sum_mean += e * e;
            for j in 0..3 {
                let e = (pp[(i, j)] - p[(i, j)]).abs() / (p[(i, i)] * p[(j, j)]).sqrt();
                max_cov = max_cov.max(e);
                sum_cov += e * e;
            }
        }
    }
    [max_mean, (sum_mean / (3 * STEPS) as f64).sqrt(), max_cov, (sum_cov / (9 * STEPS) as f64).sqrt()]
}

/// Monte-Carlo bounds for a 5000-particle SIR filter, in posterior standard deviations.
///
/// An i.i.d. sample of N = 5000 would give mean errors with standard deviation
/// `1/sqrt(N) = 0.014 sigma` and relative variance errors of `sqrt(2/N) = 0.02`. SIR is
/// worse: resampling every step adds variance, and after a large innovation (NIS ~ 7 here) the
/// effective sample size drops to ~200, an error the filter then carries for several steps.
/// Calibration on this exact system (4 measurement records, independent filter seeds):
/// systematic resampling over 60 runs and stratified / multinomial / residual over 32 runs
/// each. Worst cases seen: per-run maximum mean error 0.37 sigma, per-run RMS mean error
/// 0.095 sigma (~7 i.i.d. standard errors), maximum normalised covariance error 0.65, RMS
/// covariance error 0.086. The bounds below leave ~25-35% headroom over those worst cases. The
/// RMS bounds are the sharp ones. Checked by mutation: ignoring the process-noise mean gives an
/// RMS mean error of 0.20 sigma; a likelihood with its variance inflated by 1/0.7 gives an RMS
/// covariance error of 0.111 (systematic) and an RMS mean error of 0.15 sigma (multinomial);
/// 50 particles fail as well (`bounds_reject_an_undersized_filter`).
const MAX_MEAN_ERR: f64 = 0.5;
const RMS_MEAN_ERR: f64 = 0.12;
const MAX_COV_ERR: f64 = 0.85;
const RMS_COV_ERR: f64 = 0.11;

fn assert_within_bounds(label: &str, e: [f64; 4]) {
    assert!(e[0] <= MAX_MEAN_ERR, "{label}: max mean error {} sigma", e[0]);
    assert!(e[1] <= RMS_MEAN_ERR, "{label}: rms mean error {} sigma", e[1]);
    assert!(e[2] <= MAX_COV_ERR, "{label}: max covariance error {}", e[2]);
    assert!(e[3] <= RMS_COV_ERR, "{label}: rms covariance error {}", e[3]);
}

#[test]
fn particle_filter_tracks_kalman_filter_with_5000_particles() {
    assert_within_bounds("systematic, every step", pf_errors(ParticleFilterOptions::default(), 5000, 1, 100));
}

#[test]
fn every_resampling_scheme_and_the_ess_policy_track_the_kalman_filter() {
    for (seed, resampling) in
        [(7, Resampling::Stratified), (8, Resampling::Multinomial), (9, Resampling::Residual)]
    {
        let options =
            ParticleFilterOptions { resampling, policy: ResamplePolicy::EveryStep, ..Default::default() };
        assert_within_bounds(&format!("{resampling:?}"), pf_errors(options, 5000, 2, seed));
    }
    let options = ParticleFilterOptions {
        resampling: Resampling::Systematic,
        policy: ResamplePolicy::EssBelow(0.5),
        ..Default::default()
    };
    assert_within_bounds("ESS below 0.5", pf_errors(options, 5000, 2, 10));
}

/// The bounds have teeth: too few particles break them (this is what a filter that lost
/// most of its diversity looks like).
#[test]
fn bounds_reject_an_undersized_filter() {
    for seed in [100, 101, 102] {
        let e = pf_errors(ParticleFilterOptions::default(), 50, 1, seed);
        assert!(
            e[1] > RMS_MEAN_ERR || e[3] > RMS_COV_ERR,
            "50 particles passed the 5000-particle bounds: {e:?}"
        );
    }
}
