//! A linear-Gaussian test system with a closed-form Kalman filter reference.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use estimators::nalgebra::{DMatrix, DVector, SMatrix};
use estimators::{Matrix, MeasurementModel, MeasurementNoise, TransitionModel, Vector};
use rand::SeedableRng;
use rand_distr::Distribution;
use rand_xoshiro::Xoshiro256PlusPlus;

/// `x' = A x + B u + w`, `w ~ N(mu, Q)` with a full-rank, correlated `Q`.
pub struct LinearTransition {
    pub a: Matrix<3>,
    pub b: SMatrix<f64, 3, 2>,
    pub mu: Vector<3>,
    pub q: Matrix<3>,
    /// Use the analytic Jacobians (true) or the crate's finite-difference defaults (false).
    pub analytic: bool,
}

impl TransitionModel<3, 3> for LinearTransition {
    type Input = Vector<2>;
    fn transition(&self, x: &Vector<3>, u: &Vector<2>, w: &Vector<3>) -> Vector<3> {
        self.a * x + self.b * u + w
    }
    fn noise_mean(&self) -> Vector<3> {
        self.mu
    }
    fn noise_covariance(&self) -> Matrix<3> {
        self.q
    }
    fn jacobian_state(&self, x: &Vector<3>, u: &Vector<2>, w: &Vector<3>) -> Matrix<3> {
        if self.analytic { self.a } else { estimators_fd_state(self, x, u, w) }
    }
    fn jacobian_noise(&self, x: &Vector<3>, u: &Vector<2>, w: &Vector<3>) -> Matrix<3> {
        if self.analytic { Matrix::<3>::identity() } else { estimators_fd_noise(self, x, u, w) }
    }
}

/// The trait's default Jacobians, reached through a wrapper that does not override them.
fn estimators_fd_state(m: &LinearTransition, x: &Vector<3>, u: &Vector<2>, w: &Vector<3>) -> Matrix<3> {
    struct Plain<'a>(&'a LinearTransition);
    impl TransitionModel<3, 3> for Plain<'_> {
        type Input = Vector<2>;
        fn transition(&self, x: &Vector<3>, u: &Vector<2>, w: &Vector<3>) -> Vector<3> {
            self.0.transition(x, u, w)
        }
        fn noise_covariance(&self) -> Matrix<3> {
            self.0.q
        }
    }
    Plain(m).jacobian_state(x, u, w)
}

fn estimators_fd_noise(m: &LinearTransition, x: &Vector<3>, u: &Vector<2>, w: &Vector<3>) -> Matrix<3> {
    struct Plain<'a>(&'a LinearTransition);
    impl TransitionModel<3, 3> for Plain<'_> {
        type Input = Vector<2>;
        fn transition(&self, x: &Vector<3>, u: &Vector<2>, w: &Vector<3>) -> Vector<3> {
            self.0.transition(x, u, w)
        }
        fn noise_covariance(&self) -> Matrix<3> {
            self.0.q
        }
    }
    Plain(m).jacobian_noise(x, u, w)
}

/// `z = H x + v`, `v ~ N(0, R)` with a full (correlated) `R`.
pub struct LinearMeasurement {
    pub h: SMatrix<f64, 2, 3>,
    pub r: Matrix<2>,
    pub analytic: bool,
}

impl MeasurementModel<3> for LinearMeasurement {
    fn measurement_dim(&self) -> usize {
        2
    }
    fn measure_into(&self, x: &Vector<3>, out: &mut DVector<f64>) {
        let z = self.h * x;
        out[0] = z[0];
        out[1] = z[1];
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::Full(DMatrix::from_column_slice(2, 2, self.r.as_slice()))
    }
    fn jacobian(&self, x: &Vector<3>) -> DMatrix<f64> {
        if self.analytic {
            DMatrix::from_column_slice(2, 3, self.h.as_slice())
        } else {
            struct Plain<'a>(&'a LinearMeasurement);
            impl MeasurementModel<3> for Plain<'_> {
                fn measurement_dim(&self) -> usize {
                    2
                }
                fn measure_into(&self, x: &Vector<3>, out: &mut DVector<f64>) {
                    self.0.measure_into(x, out)
                }
                fn noise(&self) -> MeasurementNoise {
                    self.0.noise()
                }
            }
            Plain(self).jacobian(x)
        }
    }
}

pub struct System {
    pub transition: LinearTransition,
    pub measurement: LinearMeasurement,
    pub m0: Vector<3>,
    pub p0: Matrix<3>,
}

pub fn system(analytic: bool) -> System {
    let dt = 0.1;
    let a = Matrix::<3>::new(1.0, dt, 0.0, 0.0, 0.95, 0.1, 0.02, -0.1, 0.95);
    let b = SMatrix::<f64, 3, 2>::new(0.5 * dt * dt, 0.0, dt, 0.0, 0.0, dt);
    // Q = L L' with a full lower-triangular L: full rank and correlated.
    let l = Matrix::<3>::new(0.2, 0.0, 0.0, 0.05, 0.15, 0.0, -0.03, 0.04, 0.1);
    let q = l * l.transpose();
    let h = SMatrix::<f64, 2, 3>::new(1.0, 0.5, 0.0, 0.0, 0.0, 1.0);
    let r = Matrix::<2>::new(0.09, 0.02, 0.02, 0.04);
    let p0 = Matrix::<3>::new(0.08, -0.04, 0.005, -0.04, 0.15, -0.002, 0.005, -0.002, 0.03);
    System {
        transition: LinearTransition { a, b, mu: Vector::<3>::new(0.01, 0.0, -0.02), q, analytic },
        measurement: LinearMeasurement { h, r, analytic },
        m0: Vector::<3>::new(1.0, 0.0, -1.0),
        p0,
    }
}

pub fn input(k: usize) -> Vector<2> {
    Vector::<2>::new((0.1 * k as f64).sin(), (0.2 * k as f64).cos())
}

/// Simulated measurements `z_0..z_{steps-1}`: the truth starts at a draw from the prior and
/// evolves with input `input(k)`; `z_k` is taken after the `k`-th transition.
pub fn simulate(sys: &System, steps: usize, seed: u64) -> Vec<DVector<f64>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let prior = estimators::GaussianSampler::new(sys.m0, sys.p0).unwrap();
    let w = estimators::GaussianSampler::new(sys.transition.mu, sys.transition.q).unwrap();
    let v = estimators::GaussianSampler::new(Vector::<2>::zeros(), sys.measurement.r).unwrap();
    let mut x = prior.sample(&mut rng);
    (0..steps)
        .map(|k| {
            x = sys.transition.transition(&x, &input(k), &w.sample(&mut rng));
            let z = sys.measurement.h * x + v.sample(&mut rng);
            DVector::from_column_slice(z.as_slice())
        })
        .collect()
}

/// Closed-form Kalman filter (textbook form, explicit inverse), independent of the crate.
pub fn kalman_filter(sys: &System, zs: &[DVector<f64>]) -> Vec<(Vector<3>, Matrix<3>)> {
    let t = &sys.transition;
    let hm = sys.measurement.h;
    let mut m = sys.m0;
    let mut p = sys.p0;
    zs.iter()
        .enumerate()
        .map(|(k, z)| {
            m = t.a * m + t.b * input(k) + t.mu;
            p = t.a * p * t.a.transpose() + t.q;
            let s = hm * p * hm.transpose() + sys.measurement.r;
            let gain = p * hm.transpose() * s.try_inverse().unwrap();
            let z = Vector::<2>::new(z[0], z[1]);
            m += gain * (z - hm * m);
            p = (Matrix::<3>::identity() - gain * hm) * p;
            (m, p)
        })
        .collect()
}
