//! Every public constructor and entry point of the crate returns an error, never panics, on
//! NaN/inf, empty input, mismatched sizes, non-SPD covariances and zero weights.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use estimators::nalgebra::{DMatrix, DVector};
use estimators::rand::SeedableRng;
use estimators::{
    DiracMixture, ExtendedKalmanFilter, GaussianSampler, Matrix, MeasurementNoise, MeasurementNoiseSampler,
    ParticleFilter, ParticleFilterOptions, ResamplePolicy, Resampling, Vector, Xoshiro256PlusPlus,
};

fn bad_covariances() -> Vec<Matrix<2>> {
    vec![
        Matrix::<2>::new(1.0, 2.0, 2.0, 1.0),
        -Matrix::<2>::identity(),
        Matrix::<2>::new(1.0, 0.0, 0.0, f64::NAN),
        Matrix::<2>::new(1.0, 0.0, 0.0, f64::INFINITY),
        Matrix::<2>::new(1.0, 0.5, -0.5, 1.0),
    ]
}

#[test]
fn ekf_and_gaussian_sampler_refuse_bad_moments() {
    for cov in bad_covariances() {
        assert!(ExtendedKalmanFilter::new(Vector::<2>::zeros(), cov).is_err(), "{cov}");
        assert!(GaussianSampler::new(Vector::<2>::zeros(), cov).is_err(), "{cov}");
    }
    for bad in [f64::NAN, f64::INFINITY] {
        assert!(ExtendedKalmanFilter::new(Vector::<2>::new(bad, 0.0), Matrix::<2>::identity()).is_err());
        assert!(GaussianSampler::new(Vector::<2>::new(0.0, bad), Matrix::<2>::identity()).is_err());
    }
}

#[test]
fn measurement_noise_refuses_bad_stds_and_shapes() {
    let bad = [
        MeasurementNoise::Diagonal(DVector::from_vec(vec![1.0, 0.0])),
        MeasurementNoise::Diagonal(DVector::from_vec(vec![1.0, -1.0])),
        MeasurementNoise::Diagonal(DVector::from_vec(vec![f64::NAN])),
        MeasurementNoise::Diagonal(DVector::from_vec(Vec::new())),
        MeasurementNoise::Full(DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0])),
        MeasurementNoise::Full(DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0])),
        MeasurementNoise::Full(DMatrix::from_row_slice(1, 1, &[f64::INFINITY])),
    ];
    for noise in &bad {
        assert!(noise.validate().is_err(), "{noise:?}");
        assert!(MeasurementNoiseSampler::new(noise).is_err(), "{noise:?}");
    }
}

#[test]
fn particle_filter_and_resampling_refuse_bad_input() {
    let prior = DiracMixture::uniform(vec![Vector::<2>::zeros(), Vector::<2>::new(1.0, 0.0)]).unwrap();
    for fraction in [0.0, -0.5, 1.5, f64::NAN] {
        let options =
            ParticleFilterOptions { policy: ResamplePolicy::EssBelow(fraction), ..Default::default() };
        assert!(ParticleFilter::new(prior.clone(), options).is_err(), "{fraction}");
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let mut out = Vec::new();
    for scheme in
        [Resampling::Systematic, Resampling::Stratified, Resampling::Multinomial, Resampling::Residual]
    {
        for weights in
            [vec![], vec![0.0, 0.0], vec![1.0, f64::NAN], vec![1.0, -1.0], vec![f64::INFINITY, 1.0]]
        {
            assert!(scheme.indices(&weights, &mut rng, &mut out).is_err(), "{scheme:?} {weights:?}");
        }
    }
}
