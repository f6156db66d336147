//! The interface common to the particle filter and the extended Kalman filter.

use dirac_mixture::nalgebra::DVector;
use dirac_mixture::{Matrix, Vector};
use rand::Rng;

use dirac_mixture::DiracMixture;

use crate::Result;
use crate::ekf::{EkfUpdateReport, ExtendedKalmanFilter};
use crate::model::{MeasurementModel, TransitionModel};
use crate::particle_filter::{ParticleFilter, UpdateReport};

/// An estimator's current belief, borrowed: what a planner converts into its own prior
/// representation at each decision (see `nmpc_tree::Controller`), without copying a particle
/// set it does not need.
///
/// ```
/// use estimators::{BeliefRef, DiracMixture, Estimator, ExtendedKalmanFilter, ParticleFilter, Matrix, Vector};
/// let prior = DiracMixture::uniform(vec![Vector::<1>::new(0.0), Vector::<1>::new(2.0)])?;
/// let pf = ParticleFilter::new(prior, Default::default())?;
/// match pf.belief() {
///     BeliefRef::Particles(mixture) => assert_eq!(mixture.len(), 2), // borrowed, not copied
///     BeliefRef::Gaussian { .. } => unreachable!(),
/// }
/// let ekf = ExtendedKalmanFilter::new(Vector::<1>::new(1.0), Matrix::<1>::new(0.5))?;
/// assert_eq!(ekf.belief().mean()[0], 1.0);
/// assert_eq!(pf.belief().covariance()[(0, 0)], 1.0);
/// # Ok::<(), estimators::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BeliefRef<'a, const N: usize> {
    /// A weighted particle set (the particle filter's posterior).
    Particles(&'a DiracMixture<N>),
    /// A Gaussian `N(mean, covariance)` (the EKF's estimate; also the default for estimators
    /// that only report two moments).
    Gaussian {
        /// Mean.
        mean: Vector<N>,
        /// Covariance.
        covariance: Matrix<N>,
    },
}

impl<const N: usize> BeliefRef<'_, N> {
    /// The belief's mean.
    pub fn mean(&self) -> Vector<N> {
        match self {
            BeliefRef::Particles(mixture) => mixture.mean(),
            BeliefRef::Gaussian { mean, .. } => *mean,
        }
    }

    /// The belief's covariance.
    pub fn covariance(&self) -> Matrix<N> {
        match self {
            BeliefRef::Particles(mixture) => mixture.covariance(),
            BeliefRef::Gaussian { covariance, .. } => *covariance,
        }
    }
}

/// A recursive Bayesian estimator of an `N`-dimensional state: predict with an input, update
/// with a measurement, read the belief's first two moments.
///
/// Both methods take the caller's RNG so that sampling and deterministic estimators are
/// interchangeable in generic code (the EKF ignores it). On a concrete
/// [`ExtendedKalmanFilter`] the inherent `predict`/`update` take no RNG; call the trait
/// methods as `Estimator::predict(&mut ekf, ..)`.
///
/// # Example
/// ```
/// use estimators::{AdditiveNoise, DeterministicTransition, Estimator, ExtendedKalmanFilter};
/// use estimators::{MeasurementModel, MeasurementNoise, ParticleFilter, Vector, Matrix};
/// use estimators::nalgebra::DVector;
/// use rand::SeedableRng;
///
/// struct Still;
/// impl DeterministicTransition<1> for Still {
///     type Input = ();
///     fn apply(&self, x: &Vector<1>, _: &()) -> Vector<1> { *x }
/// }
/// struct Direct;
/// impl MeasurementModel<1> for Direct {
///     fn measurement_dim(&self) -> usize { 1 }
///     fn measure_into(&self, x: &Vector<1>, out: &mut DVector<f64>) { out[0] = x[0]; }
///     fn noise(&self) -> MeasurementNoise { MeasurementNoise::from_std_devs(DVector::from_element(1, 0.5)) }
/// }
///
/// /// One filter step, whatever the estimator.
/// fn step<E: Estimator<1>>(e: &mut E, rng: &mut impl rand::Rng) -> estimators::Result<f64> {
///     let model = AdditiveNoise::from_covariance(Still, Matrix::<1>::new(0.01))?;
///     e.predict(&model, &(), rng)?;
///     e.update(&Direct, &DVector::from_element(1, 1.0), rng)?;
///     Ok(e.mean()[0])
/// }
///
/// let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0);
/// let mut ekf = ExtendedKalmanFilter::new(Vector::<1>::new(0.0), Matrix::<1>::new(1.0))?;
/// let mut pf = ParticleFilter::from_gaussian(
///     Vector::<1>::new(0.0), Matrix::<1>::new(1.0), 4000, Default::default(), &mut rng)?;
/// let (a, b) = (step(&mut ekf, &mut rng)?, step(&mut pf, &mut rng)?);
/// assert!((a - 0.8016).abs() < 1e-3 && (a - b).abs() < 0.05);
/// # Ok::<(), estimators::Error>(())
/// ```
pub trait Estimator<const N: usize> {
    /// What an update reports (weights/ESS for the PF, innovation for the EKF).
    type UpdateReport;

    /// Time update through `model` with input `input`.
    ///
    /// # Errors
    /// The estimator's own prediction errors (invalid noise, non-finite model output).
    fn predict<const W: usize, T, R>(&mut self, model: &T, input: &T::Input, rng: &mut R) -> Result<()>
    where
        T: TransitionModel<N, W> + ?Sized,
        R: Rng + ?Sized;

    /// Measurement update with measurement `z` of `model`.
    ///
    /// # Errors
    /// The estimator's own update errors (wrong dimension, invalid noise, ...).
    fn update<H, R>(&mut self, model: &H, z: &DVector<f64>, rng: &mut R) -> Result<Self::UpdateReport>
    where
        H: MeasurementModel<N> + ?Sized,
        R: Rng + ?Sized;

    /// Mean of the current belief.
    fn mean(&self) -> Vector<N>;

    /// Covariance of the current belief.
    fn covariance(&self) -> Matrix<N>;

    /// The current belief, borrowed (the particle filter's particles, not a copy). Default:
    /// the Gaussian with this estimator's [`mean`](Self::mean) and
    /// [`covariance`](Self::covariance).
    fn belief(&self) -> BeliefRef<'_, N> {
        BeliefRef::Gaussian { mean: self.mean(), covariance: self.covariance() }
    }
}

impl<const N: usize> Estimator<N> for ParticleFilter<N> {
    type UpdateReport = UpdateReport;

    fn predict<const W: usize, T, R>(&mut self, model: &T, input: &T::Input, rng: &mut R) -> Result<()>
    where
        T: TransitionModel<N, W> + ?Sized,
        R: Rng + ?Sized,
    {
        ParticleFilter::predict(self, model, input, rng)
    }

    fn update<H, R>(&mut self, model: &H, z: &DVector<f64>, rng: &mut R) -> Result<UpdateReport>
    where
        H: MeasurementModel<N> + ?Sized,
        R: Rng + ?Sized,
    {
        ParticleFilter::update(self, model, z, rng)
    }

    fn mean(&self) -> Vector<N> {
        ParticleFilter::mean(self)
    }

    fn covariance(&self) -> Matrix<N> {
        ParticleFilter::covariance(self)
    }

    fn belief(&self) -> BeliefRef<'_, N> {
        BeliefRef::Particles(self.mixture())
    }
}

impl<const N: usize> Estimator<N> for ExtendedKalmanFilter<N> {
    type UpdateReport = EkfUpdateReport;

    fn predict<const W: usize, T, R>(&mut self, model: &T, input: &T::Input, _rng: &mut R) -> Result<()>
    where
        T: TransitionModel<N, W> + ?Sized,
        R: Rng + ?Sized,
    {
        ExtendedKalmanFilter::predict(self, model, input)
    }

    fn update<H, R>(&mut self, model: &H, z: &DVector<f64>, _rng: &mut R) -> Result<EkfUpdateReport>
    where
        H: MeasurementModel<N> + ?Sized,
        R: Rng + ?Sized,
    {
        ExtendedKalmanFilter::update(self, model, z)
    }

    fn mean(&self) -> Vector<N> {
        ExtendedKalmanFilter::mean(self)
    }

    fn covariance(&self) -> Matrix<N> {
        ExtendedKalmanFilter::covariance(self)
    }
}
