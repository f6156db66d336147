//! State estimation for nonlinear stochastic systems: model traits, a SIR particle filter and
//! an extended Kalman filter.
//!
//! * [`TransitionModel`] / [`MeasurementModel`] describe the system (the extension point, like
//!   rand's `Distribution`): `x' = a(x, u, w)` with Gaussian process noise `w`, and
//!   `z = h(x) + v` with Gaussian measurement noise `v`. Jacobians default to central finite
//!   differences; [`AdditiveNoise`] covers `x' = f(x, u) + w`.
//!
//! # Quick start
//! ```
//! use estimators::{MeasurementModel, MeasurementNoise, TransitionModel, Vector, Matrix};
//! use estimators::nalgebra::DVector;
//!
//! /// A 1-D random walk driven by the input, observed directly.
//! struct Walk;
//! impl TransitionModel<1, 1> for Walk {
//!     type Input = f64;
//!     fn transition(&self, x: &Vector<1>, u: &f64, w: &Vector<1>) -> Vector<1> {
//!         x + Vector::<1>::new(*u) + w
//!     }
//!     fn noise_covariance(&self) -> Matrix<1> { Matrix::<1>::new(0.1) }
//! }
//! struct Direct;
//! impl MeasurementModel<1> for Direct {
//!     fn measurement_dim(&self) -> usize { 1 }
//!     fn measure_into(&self, x: &Vector<1>, out: &mut DVector<f64>) { out[0] = x[0]; }
//!     fn noise(&self) -> MeasurementNoise { MeasurementNoise::Diagonal(DVector::from_vec(vec![0.5])) }
//! }
//!
//! let x = Walk.transition(&Vector::<1>::new(0.0), &1.0, &Walk.noise_mean());
//! assert!(Direct.log_likelihood(&x, &DVector::from_vec(vec![1.0]))? > Direct.log_likelihood(&x, &DVector::from_vec(vec![2.0]))?);
//! # Ok::<(), estimators::Error>(())
//! ```
//!
//! # Reproducibility
//! Nothing in this crate owns a random number generator: every randomised operation takes
//! `&mut R where R: rand::Rng + ?Sized` from the caller, so the same seeded generator gives
//! the same results.
#![deny(missing_docs)]

mod ekf;
mod error;
mod estimator;
mod model;
mod noise;
mod particle_filter;
mod resampling;

pub use dirac_mixture::{DiracMixture, Matrix, Vector, nalgebra};
pub use ekf::{EkfUpdateReport, ExtendedKalmanFilter};
pub use error::{Error, Result};
pub use estimator::Estimator;
pub use model::{AdditiveNoise, DeterministicTransition, MeasurementModel, TransitionModel};
pub use noise::{GaussianSampler, LikelihoodWorkspace, MeasurementNoise};
pub use particle_filter::{ParticleFilter, ParticleFilterOptions, ResamplePolicy, UpdateReport};
pub use resampling::Resampling;
