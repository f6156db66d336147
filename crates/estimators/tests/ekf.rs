//! EKF behaviour: innovation reporting, Joseph-form properties and every error path.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use estimators::nalgebra::{DMatrix, DVector};
use estimators::{
    AdditiveNoise, DeterministicTransition, Error, Estimator, ExtendedKalmanFilter, Matrix, MeasurementModel,
    MeasurementNoise, ParticleFilter, TransitionModel, Vector,
};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Ranges to landmarks from the position part of a state (x, y, heading).
struct Ranges {
    landmarks: Vec<Vector<2>>,
    std: f64,
}
impl MeasurementModel<3> for Ranges {
    fn measurement_dim(&self) -> usize {
        self.landmarks.len()
    }
    fn measure_into(&self, x: &Vector<3>, out: &mut DVector<f64>) {
        for (o, l) in out.iter_mut().zip(&self.landmarks) {
            *o = ((x[0] - l[0]).powi(2) + (x[1] - l[1]).powi(2)).sqrt();
        }
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::Diagonal(DVector::from_element(self.landmarks.len(), self.std))
    }
}

/// Unicycle: input (distance, turn).
struct Unicycle;
impl DeterministicTransition<3> for Unicycle {
    type Input = (f64, f64);
    fn apply(&self, x: &Vector<3>, u: &(f64, f64)) -> Vector<3> {
        let phi = x[2] + u.1;
        Vector::<3>::new(x[0] + u.0 * phi.cos(), x[1] + u.0 * phi.sin(), phi)
    }
}

fn landmarks() -> Vec<Vector<2>> {
    vec![
        Vector::<2>::new(0.0, 0.0),
        Vector::<2>::new(10.0, 0.0),
        Vector::<2>::new(0.0, 10.0),
        Vector::<2>::new(10.0, 10.0),
    ]
}

/// Direct measurement of x[1] with given noise covariance.
struct SecondCoordinate {
    noise: MeasurementNoise,
}
impl MeasurementModel<2> for SecondCoordinate {
    fn measurement_dim(&self) -> usize {
        1
    }
    fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) {
        out[0] = x[1];
    }
    fn noise(&self) -> MeasurementNoise {
        self.noise.clone()
    }
}

#[test]
fn innovation_and_its_covariance_are_reported() {
    let sensor = Ranges { landmarks: landmarks(), std: 0.1 };
    let mut ekf =
        ExtendedKalmanFilter::new(Vector::<3>::new(3.0, 4.0, 0.2), Matrix::<3>::identity() * 0.04).unwrap();
    let z = DVector::from_vec(vec![5.1, 8.0, 6.8, 9.3]);
    let predicted = sensor.measure(&ekf.mean());
    let h = sensor.jacobian(&ekf.mean());
    let p = DMatrix::from_column_slice(3, 3, ekf.covariance().as_slice());
    let s = &h * &p * h.transpose() + DMatrix::identity(4, 4) * 0.01;
    let report = ekf.update(&sensor, &z).unwrap();
    assert!((&report.innovation - (&z - &predicted)).amax() < 1e-14);
    assert!((&report.innovation_covariance - &s).amax() < 1e-9);
    let nis = (report.innovation.transpose() * s.clone().try_inverse().unwrap() * &report.innovation)[0];
    assert!((report.normalized_innovation_squared - nis).abs() < 1e-8 * nis.max(1.0));
    // The update moves the predicted ranges towards the measurement.
    // Mean and covariance of the update, computed independently with an explicit inverse.
    let gain = &p * h.transpose() * s.clone().try_inverse().unwrap();
    let expected_mean = DVector::from_column_slice(&[3.0, 4.0, 0.2]) + &gain * (&z - &predicted);
    let expected_cov = (DMatrix::identity(3, 3) - &gain * &h) * &p;
    assert!((DVector::from_column_slice(ekf.mean().as_slice()) - expected_mean).amax() < 1e-12);
    assert!((DMatrix::from_column_slice(3, 3, ekf.covariance().as_slice()) - expected_cov).amax() < 1e-12);
    // The update moves the predicted ranges towards the measurement.
    assert!((&z - sensor.measure(&ekf.mean())).norm() < (&z - &predicted).norm());
}

/// Joseph form keeps the covariance exactly symmetric and positive semi-definite even for a
/// near-perfect measurement, where the textbook `(I - K H) P` loses definiteness to round-off.
#[test]
fn joseph_form_stays_symmetric_positive_definite() {
    let mut ekf =
        ExtendedKalmanFilter::new(Vector::<2>::new(0.0, 0.0), Matrix::<2>::new(1e6, 999.0, 999.0, 1.0))
            .unwrap();
    let sensor = SecondCoordinate { noise: MeasurementNoise::Diagonal(DVector::from_element(1, 1e-9)) };
    ekf.update(&sensor, &DVector::from_element(1, 0.5)).unwrap();
    let p = ekf.covariance();
    assert_eq!(p, p.transpose());
    let eig = p.symmetric_eigenvalues();
    assert!(eig.min() > -1e-9 * eig.max(), "eigenvalues {eig}");
    assert!((ekf.mean()[1] - 0.5).abs() < 1e-6);
}

#[test]
fn ekf_and_pf_agree_on_a_weakly_nonlinear_range_problem() {
    // One step of the robot problem with small noise, where linearisation is accurate: the
    // EKF and a 20000-particle PF agree on the posterior mean to a small fraction of sigma.
    let model = AdditiveNoise::new(Unicycle, Matrix::<3>::from_diagonal(&Vector::<3>::new(1e-3, 1e-3, 1e-4)))
        .unwrap();
    let sensor = Ranges { landmarks: landmarks(), std: 0.05 };
    let m0 = Vector::<3>::new(3.0, 4.0, 0.3);
    let p0 = Matrix::<3>::from_diagonal(&Vector::<3>::new(0.01, 0.01, 0.001));
    let z = DVector::from_vec(vec![5.95, 7.5, 6.4, 8.7]);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    let mut ekf = ExtendedKalmanFilter::new(m0, p0).unwrap();
    let mut pf = ParticleFilter::from_gaussian(m0, p0, 20_000, Default::default(), &mut rng).unwrap();
    let u = (1.0, 0.1);
    Estimator::predict(&mut ekf, &model, &u, &mut rng).unwrap();
    Estimator::update(&mut ekf, &sensor, &z, &mut rng).unwrap();
    pf.predict(&model, &u, &mut rng).unwrap();
    pf.update(&sensor, &z, &mut rng).unwrap();
    let sigma = ekf.covariance().diagonal().map(f64::sqrt);
    let err = (pf.mean() - ekf.mean()).component_div(&sigma);
    assert!(err.amax() < 0.15, "normalised mean difference {err}");
    let ratio = pf.covariance().diagonal().component_div(&ekf.covariance().diagonal());
    assert!(ratio.iter().all(|r| (0.8..1.25).contains(r)), "variance ratios {ratio}");
}

#[test]
fn innovation_not_positive_definite() {
    // Zero measurement noise on a coordinate with zero variance: S = 0.
    let mut ekf =
        ExtendedKalmanFilter::new(Vector::<2>::zeros(), Matrix::<2>::new(1.0, 0.0, 0.0, 0.0)).unwrap();
    let before = ekf.clone();
    let sensor = SecondCoordinate { noise: MeasurementNoise::Full(DMatrix::zeros(1, 1)) };
    assert!(matches!(
        ekf.update(&sensor, &DVector::from_element(1, 1.0)),
        Err(Error::InnovationNotPositiveDefinite { min_diagonal }) if min_diagonal == 0.0
    ));
    assert_eq!(ekf, before);
    // With any positive noise the same update succeeds.
    let sensor = SecondCoordinate { noise: MeasurementNoise::Full(DMatrix::from_element(1, 1, 1e-6)) };
    assert!(ekf.update(&sensor, &DVector::from_element(1, 1.0)).is_ok());
}

#[test]
fn error_variants() {
    // Construction.
    assert!(matches!(
        ExtendedKalmanFilter::new(Vector::<2>::new(f64::NAN, 0.0), Matrix::<2>::identity()),
        Err(Error::NonFinite { what: "initial mean" })
    ));
    assert!(matches!(
        ExtendedKalmanFilter::new(Vector::<2>::zeros(), Matrix::<2>::new(1.0, 0.0, 0.0, -1.0)),
        Err(Error::InvalidCovariance { which: "initial state", .. })
    ));

    let mut ekf = ExtendedKalmanFilter::new(Vector::<2>::new(1.0, 2.0), Matrix::<2>::identity()).unwrap();
    let before = ekf.clone();
    let good = SecondCoordinate { noise: MeasurementNoise::Diagonal(DVector::from_element(1, 0.1)) };

    // Measurement problems.
    assert!(matches!(
        ekf.update(&good, &DVector::zeros(3)),
        Err(Error::DimensionMismatch { what: "measurement", expected: 1, found: 3 })
    ));
    assert!(matches!(
        ekf.update(&good, &DVector::from_element(1, f64::NAN)),
        Err(Error::NonFinite { what: "measurement" })
    ));
    let wrong_dim = SecondCoordinate { noise: MeasurementNoise::Diagonal(DVector::from_element(2, 0.1)) };
    assert!(matches!(
        ekf.update(&wrong_dim, &DVector::zeros(1)),
        Err(Error::DimensionMismatch { what: "measurement noise", .. })
    ));
    let not_square = SecondCoordinate { noise: MeasurementNoise::Full(DMatrix::zeros(1, 2)) };
    assert!(matches!(
        ekf.update(&not_square, &DVector::zeros(1)),
        Err(Error::InvalidCovariance { which: "measurement noise", .. })
    ));
    let negative = SecondCoordinate { noise: MeasurementNoise::Full(DMatrix::from_element(1, 1, -1.0)) };
    assert!(matches!(
        ekf.update(&negative, &DVector::zeros(1)),
        Err(Error::InvalidCovariance { which: "measurement noise", .. })
    ));
    struct NanSensor;
    impl MeasurementModel<2> for NanSensor {
        fn measurement_dim(&self) -> usize {
            1
        }
        fn measure_into(&self, _: &Vector<2>, out: &mut DVector<f64>) {
            out[0] = f64::NAN;
        }
        fn noise(&self) -> MeasurementNoise {
            MeasurementNoise::Diagonal(DVector::from_element(1, 1.0))
        }
    }
    assert!(matches!(
        ekf.update(&NanSensor, &DVector::zeros(1)),
        Err(Error::NonFinite { what: "predicted measurement" })
    ));
    struct BadJacobian {
        rows: usize,
        cols: usize,
        value: f64,
    }
    impl MeasurementModel<2> for BadJacobian {
        fn measurement_dim(&self) -> usize {
            1
        }
        fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) {
            out[0] = x[0];
        }
        fn noise(&self) -> MeasurementNoise {
            MeasurementNoise::Diagonal(DVector::from_element(1, 1.0))
        }
        fn jacobian(&self, _: &Vector<2>) -> DMatrix<f64> {
            DMatrix::from_element(self.rows, self.cols, self.value)
        }
    }
    assert!(matches!(
        ekf.update(&BadJacobian { rows: 2, cols: 2, value: 1.0 }, &DVector::zeros(1)),
        Err(Error::DimensionMismatch { what: "measurement Jacobian rows", expected: 1, found: 2 })
    ));
    assert!(matches!(
        ekf.update(&BadJacobian { rows: 1, cols: 3, value: 1.0 }, &DVector::zeros(1)),
        Err(Error::DimensionMismatch { what: "measurement Jacobian columns", expected: 2, found: 3 })
    ));
    assert!(matches!(
        ekf.update(&BadJacobian { rows: 1, cols: 2, value: f64::INFINITY }, &DVector::zeros(1)),
        Err(Error::NonFinite { what: "measurement Jacobian" })
    ));

    // Prediction problems.
    struct Model {
        q: Matrix<2>,
        mean: Vector<2>,
        scale: f64,
    }
    impl TransitionModel<2, 2> for Model {
        type Input = ();
        fn transition(&self, x: &Vector<2>, _: &(), w: &Vector<2>) -> Vector<2> {
            x * self.scale + w
        }
        fn noise_mean(&self) -> Vector<2> {
            self.mean
        }
        fn noise_covariance(&self) -> Matrix<2> {
            self.q
        }
    }
    let ok = Model { q: Matrix::<2>::identity(), mean: Vector::<2>::zeros(), scale: 1.0 };
    let bad_q = Model { q: Matrix::<2>::new(1.0, 3.0, 3.0, 1.0), ..ok };
    assert!(matches!(ekf.predict(&bad_q, &()), Err(Error::InvalidCovariance { which: "process noise", .. })));
    let bad_mean = Model { mean: Vector::<2>::new(f64::NAN, 0.0), ..ok };
    assert!(matches!(ekf.predict(&bad_mean, &()), Err(Error::NonFinite { what: "process noise mean" })));
    let overflow = Model { scale: f64::INFINITY, ..ok };
    assert!(matches!(ekf.predict(&overflow, &()), Err(Error::NonFinite { what: "predicted state" })));
    let huge = Model { scale: 1e200, ..ok };
    let mut ekf_small =
        ExtendedKalmanFilter::new(Vector::<2>::new(1e-300, 0.0), Matrix::<2>::identity()).unwrap();
    assert!(matches!(ekf_small.predict(&huge, &()), Err(Error::NonFinite { what: "predicted covariance" })));

    // Every failed call left the filter untouched.
    assert_eq!(ekf, before);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random predict/update sequences on the unicycle with range measurements keep the
    /// covariance exactly symmetric and positive definite.
    #[test]
    fn covariance_stays_symmetric_positive_definite(
        steps in proptest::collection::vec((0.0f64..1.0, -0.5f64..0.5, -1.0f64..1.0), 1..15),
        std in 0.001f64..1.0,
    ) {
        let model = AdditiveNoise::new(Unicycle, Matrix::<3>::from_diagonal(&Vector::<3>::new(1e-3, 2e-3, 1e-4))).unwrap();
        let sensor = Ranges { landmarks: landmarks(), std };
        let mut ekf = ExtendedKalmanFilter::new(Vector::<3>::new(5.0, 5.0, 0.0), Matrix::<3>::identity() * 0.1).unwrap();
        for (d, turn, noise) in steps {
            ekf.predict(&model, &(d, turn)).unwrap();
            let z = sensor.measure(&ekf.mean()).add_scalar(noise * std);
            ekf.update(&sensor, &z).unwrap();
            let p = ekf.covariance();
            prop_assert_eq!(p, p.transpose());
            prop_assert!(p.cholesky().is_some(), "not positive definite: {}", p);
        }
    }
}
