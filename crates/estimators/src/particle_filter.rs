//! Sequential importance resampling (SIR) particle filter.

use dirac_mixture::nalgebra::DVector;
use dirac_mixture::{DiracMixture, Matrix, Vector};
use rand::Rng;
use rand_distr::Distribution;

use crate::model::{MeasurementModel, TransitionModel};
use crate::noise::{GaussianSampler, LikelihoodWorkspace};
use crate::regularisation::{Regularisation, jitter};
use crate::resampling::Resampling;
use crate::{Error, Result};

/// When the particle filter resamples after an update.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum ResamplePolicy {
    /// After every update (SIR, the setting of the PDS-SNMPC paper). Default.
    #[default]
    EveryStep,
    /// When the effective sample size falls below this fraction of the particle count
    /// (in `(0, 1]`; `1.0` resamples whenever the weights are not exactly uniform).
    EssBelow(f64),
    /// Never automatically (call [`ParticleFilter::resample`] yourself).
    Never,
}

/// Configuration of a [`ParticleFilter`].
///
/// With the optional `serde` feature it reads from a settings file; every key is optional
/// (the defaults below), e.g. in TOML:
/// ```toml
/// resampling = "systematic"                    # or "stratified", "multinomial", "residual"
/// policy = { ess_below = 0.5 }                 # or "every_step" (default), "never"
/// regularisation = { gaussian_kernel = { bandwidth_factor = 1.0 } }   # or "off" (default)
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct ParticleFilterOptions {
    /// Resampling scheme (default systematic).
    pub resampling: Resampling,
    /// When to resample (default every step).
    pub policy: ResamplePolicy,
    /// Kernel jitter after each resampling (default off: plain SIR). See [`Regularisation`].
    pub regularisation: Regularisation,
}

impl ParticleFilterOptions {
    /// Checks the options.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an ESS threshold outside `(0, 1]` (named
    /// `"ESS threshold"`) and the errors of [`Regularisation::validate`].
    ///
    /// ```
    /// use estimators::{ParticleFilterOptions, ResamplePolicy};
    /// let ok = ParticleFilterOptions { policy: ResamplePolicy::EssBelow(0.5), ..Default::default() };
    /// assert!(ok.validate().is_ok());
    /// let bad = ParticleFilterOptions { policy: ResamplePolicy::EssBelow(1.5), ..Default::default() };
    /// assert!(bad.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        if let ResamplePolicy::EssBelow(fraction) = self.policy
            && !(fraction > 0.0 && fraction <= 1.0)
        {
            return Err(Error::InvalidParameter {
                name: "ESS threshold",
                reason: format!("{fraction} is not a fraction in (0, 1]"),
            });
        }
        self.regularisation.validate()
    }
}

/// What happened in one [`ParticleFilter::update`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateReport {
    /// Effective sample size `1 / sum w_i^2` of the weights after reweighting, before any
    /// resampling (of the kept prior weights if the update collapsed).
    pub ess: f64,
    /// Whether the particles were resampled (weights are then uniform).
    pub resampled: bool,
    /// Total weight collapse: every particle had likelihood zero (or NaN), so the posterior
    /// weights are undefined. The filter then keeps the prior weights unchanged (the
    /// measurement is ignored) and, if the policy says so, resamples as usual.
    pub collapsed: bool,
    /// Number of particles whose log-likelihood was NaN or `+inf`; they were given zero
    /// weight.
    pub invalid_likelihoods: usize,
    /// Estimate of the log marginal likelihood `ln p(z | z_{1:k-1}) = ln sum_i w_i p(z | x_i)`
    /// (`-inf` on collapse). Useful for model comparison and outlier detection.
    pub log_evidence: f64,
}

/// A particle filter whose belief is a weighted set of particles (a [`DiracMixture`]).
///
/// * Weights are kept as normalised log-weights, so tiny likelihoods never underflow;
///   normalisation uses log-sum-exp.
/// * [`predict`](Self::predict) draws one process-noise sample per particle from the model's
///   Gaussian noise; [`update`](Self::update) reweights with
///   [`MeasurementModel::log_likelihood_with`] and resamples per [`ResamplePolicy`], then
///   regularises the resampled particles if [`ParticleFilterOptions::regularisation`] says so
///   (off by default).
/// * The RNG is always passed in by the caller: same generator state, same result.
///
/// # Example
/// ```
/// use estimators::{AdditiveNoise, DeterministicTransition, MeasurementModel, MeasurementNoise};
/// use estimators::{ParticleFilter, ParticleFilterOptions, Vector, Matrix};
/// use estimators::nalgebra::DVector;
/// use rand::SeedableRng;
///
/// struct Drift;
/// impl DeterministicTransition<1> for Drift {
///     type Input = f64;
///     fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> { x + Vector::<1>::new(*u) }
/// }
/// struct Direct;
/// impl MeasurementModel<1> for Direct {
///     fn measurement_dim(&self) -> usize { 1 }
///     fn measure_into(&self, x: &Vector<1>, out: &mut DVector<f64>) { out[0] = x[0]; }
///     fn noise(&self) -> MeasurementNoise { MeasurementNoise::from_std_devs(DVector::from_element(1, 0.1)) }
/// }
///
/// let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(42);
/// let model = AdditiveNoise::from_covariance(Drift, Matrix::<1>::new(0.01))?;
/// let mut pf = ParticleFilter::from_gaussian(
///     Vector::<1>::new(0.0), Matrix::<1>::new(1.0), 2000, ParticleFilterOptions::default(), &mut rng)?;
/// pf.predict(&model, &1.0, &mut rng)?;
/// let report = pf.update(&Direct, &DVector::from_element(1, 1.2), &mut rng)?;
/// assert!(report.resampled && !report.collapsed);
/// // Posterior of a N(1, 1.01) prior and a measurement 1.2 with variance 0.01: mean ~ 1.198.
/// assert!((pf.mean()[0] - 1.198).abs() < 0.02);
/// let belief = pf.mixture();
/// assert_eq!(belief.len(), 2000);
/// # Ok::<(), estimators::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct ParticleFilter<const N: usize> {
    /// The particles and their normalised weights `exp(log_weights)` (kept in sync, equal to
    /// round-off), held as the mixture the planner borrows ([`mixture`](Self::mixture)).
    mixture: DiracMixture<N>,
    /// Normalised: `logsumexp(log_weights) == 0`.
    log_weights: Vec<f64>,
    options: ParticleFilterOptions,
    scratch_particles: Vec<Vector<N>>,
    scratch_log_weights: Vec<f64>,
    cumulative: Vec<f64>,
    indices: Vec<usize>,
}

impl<const N: usize> ParticleFilter<N> {
    /// A filter whose initial belief is `prior` (particles and weights).
    ///
    /// # Errors
    /// The errors of [`ParticleFilterOptions::validate`].
    ///
    /// # Example
    /// ```
    /// use estimators::{DiracMixture, ParticleFilter, ParticleFilterOptions, ResamplePolicy, Resampling, Vector};
    /// use rand::SeedableRng;
    ///
    /// let prior = DiracMixture::new(vec![Vector::<1>::new(-1.0), Vector::<1>::new(1.0)], vec![0.25, 0.75])?;
    /// let options = ParticleFilterOptions {
    ///     resampling: Resampling::Residual, policy: ResamplePolicy::EssBelow(0.5), ..Default::default()
    /// };
    /// let mut pf = ParticleFilter::new(prior, options)?;
    /// assert!((pf.mean()[0] - 0.5).abs() < 1e-15);
    /// assert!((pf.covariance()[(0, 0)] - 0.75).abs() < 1e-15);
    ///
    /// // Manual resampling: residual keeps floor(2 * 0.75) = 1 copy of the heavy particle.
    /// let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
    /// pf.resample(&mut rng);
    /// assert!(pf.particles().contains(&Vector::<1>::new(1.0)));
    /// assert_eq!(pf.weights(), &[0.5, 0.5]);
    /// # Ok::<(), estimators::Error>(())
    /// ```
    pub fn new(prior: DiracMixture<N>, options: ParticleFilterOptions) -> Result<Self> {
        options.validate()?;
        let log_weights = prior.weights().iter().map(|w| w.ln()).collect();
        let n = prior.len();
        Ok(Self {
            mixture: prior,
            log_weights,
            options,
            scratch_particles: Vec::with_capacity(n),
            scratch_log_weights: Vec::with_capacity(n),
            cumulative: Vec::with_capacity(n),
            indices: Vec::with_capacity(n),
        })
    }

    /// A filter with `count` equally weighted particles drawn from `N(mean, covariance)`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `count == 0`, the errors of [`GaussianSampler::new`]
    /// and of [`ParticleFilterOptions::validate`].
    pub fn from_gaussian<R: Rng + ?Sized>(
        mean: Vector<N>,
        covariance: Matrix<N>,
        count: usize,
        options: ParticleFilterOptions,
        rng: &mut R,
    ) -> Result<Self> {
        if count == 0 {
            return Err(Error::InvalidParameter {
                name: "particle count",
                reason: "must be at least 1".into(),
            });
        }
        let sampler = GaussianSampler::new(mean, covariance).map_err(|e| match e {
            Error::InvalidCovariance { reason, .. } => {
                Error::InvalidCovariance { which: "initial state", reason }
            }
            Error::NonFinite { .. } => Error::NonFinite { what: "initial mean" },
            other => other,
        })?;
        let particles: Vec<Vector<N>> = (0..count).map(|_| sampler.sample(rng)).collect();
        Self::new(DiracMixture::uniform(particles)?, options)
    }

    /// Propagates every particle through `x' = a(x, u, w)` with its own process-noise sample
    /// `w ~ N(model.noise_mean(), model.noise_covariance())`. Weights are unchanged.
    ///
    /// # Errors
    /// [`Error::InvalidCovariance`]/[`Error::NonFinite`] for an invalid noise description,
    /// [`Error::NonFinite`] if the model returns a non-finite state; the filter is then left
    /// unchanged (the generator has advanced).
    pub fn predict<const W: usize, T, R>(&mut self, model: &T, input: &T::Input, rng: &mut R) -> Result<()>
    where
        T: TransitionModel<N, W> + ?Sized,
        R: Rng + ?Sized,
    {
        let sampler = GaussianSampler::process_noise(model)?;
        // One noise draw per particle, in particle order, then the whole set through the
        // model in one call (the model's own batch; per particle by default).
        let noise: Vec<Vector<W>> = self.mixture.points().iter().map(|_| sampler.sample(rng)).collect();
        model.transition_batch(self.mixture.points(), input, &noise, &mut self.scratch_particles);
        if self.scratch_particles.len() != self.mixture.len() {
            return Err(Error::DimensionMismatch {
                what: "predicted particles",
                expected: self.mixture.len(),
                found: self.scratch_particles.len(),
            });
        }
        if self.scratch_particles.iter().any(|x| x.iter().any(|v| !v.is_finite())) {
            return Err(Error::NonFinite { what: "predicted particle" });
        }
        std::mem::swap(self.mixture.parts_mut_unchecked().0, &mut self.scratch_particles);
        Ok(())
    }

    /// Reweights the particles with the likelihood of measurement `z` and resamples per the
    /// filter's [`ResamplePolicy`]. Handles total weight collapse as described in
    /// [`UpdateReport::collapsed`].
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`]/[`Error::NonFinite`] for a bad measurement, and the errors
    /// of [`LikelihoodWorkspace::new`] for an invalid noise description. On error the filter
    /// is unchanged.
    pub fn update<H, R>(&mut self, model: &H, z: &DVector<f64>, rng: &mut R) -> Result<UpdateReport>
    where
        H: MeasurementModel<N> + ?Sized,
        R: Rng + ?Sized,
    {
        let mut workspace = LikelihoodWorkspace::new(model)?;
        workspace.check_measurement(z)?;

        let mut likelihoods = Vec::with_capacity(self.mixture.len());
        model.log_likelihoods(self.mixture.points(), z, &mut workspace, &mut likelihoods);
        if likelihoods.len() != self.mixture.len() {
            return Err(Error::DimensionMismatch {
                what: "log-likelihoods",
                expected: self.mixture.len(),
                found: likelihoods.len(),
            });
        }
        self.scratch_log_weights.clear();
        let mut invalid_likelihoods = 0;
        let mut max = f64::NEG_INFINITY;
        for (&ll, lw) in likelihoods.iter().zip(&self.log_weights) {
            let mut ll = ll;
            if ll.is_nan() || ll == f64::INFINITY {
                invalid_likelihoods += 1;
                ll = f64::NEG_INFINITY;
            }
            let posterior = lw + ll;
            max = max.max(posterior);
            self.scratch_log_weights.push(posterior);
        }

        let collapsed = max == f64::NEG_INFINITY;
        let log_evidence = if collapsed {
            f64::NEG_INFINITY
        } else {
            // log-sum-exp: the largest term is exp(0) = 1, so the sum neither under- nor
            // overflows. The shifted exponentials are kept, so each particle costs one exp.
            let weights = self.mixture.parts_mut_unchecked().1;
            let mut sum = 0.0;
            for (w, posterior) in weights.iter_mut().zip(&self.scratch_log_weights) {
                *w = (posterior - max).exp();
                sum += *w;
            }
            let log_sum = sum.ln();
            for ((w, lw), posterior) in
                weights.iter_mut().zip(&mut self.log_weights).zip(&self.scratch_log_weights)
            {
                *w /= sum;
                *lw = posterior - max - log_sum;
            }
            max + log_sum
        };

        let ess = self.ess();
        let resampled = match self.options.policy {
            ResamplePolicy::EveryStep => true,
            ResamplePolicy::EssBelow(fraction) => ess < fraction * self.mixture.len() as f64,
            ResamplePolicy::Never => false,
        };
        if resampled {
            self.resample(rng);
        }
        Ok(UpdateReport { ess, resampled, collapsed, invalid_likelihoods, log_evidence })
    }

    /// Resamples with the configured scheme: particles are replaced by their drawn ancestors
    /// and all weights become `1/N`. With [`Regularisation::GaussianKernel`] every resampled
    /// particle then moves by a draw of the kernel scaled to the weighted covariance of the
    /// particles before resampling (`N` standard normals per particle, drawn after the
    /// resampling's own random numbers); with [`Regularisation::Off`] nothing more is drawn.
    ///
    /// ```
    /// use estimators::{DiracMixture, ParticleFilter, ParticleFilterOptions, Regularisation, Vector};
    /// use rand::SeedableRng;
    ///
    /// let points: Vec<Vector<1>> = (0..400).map(|i| Vector::<1>::new((i % 2) as f64)).collect();
    /// let options = ParticleFilterOptions { regularisation: Regularisation::gaussian(), ..Default::default() };
    /// let mut pf = ParticleFilter::new(DiracMixture::uniform(points)?, options)?;
    /// let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    /// pf.resample(&mut rng);
    /// // Copies of 0 and 1 have become distinct points; the variance grew by about h^2.
    /// let h = Regularisation::gaussian().bandwidth(1, 400);
    /// assert!(pf.particles().iter().all(|x| x[0] != 0.0 && x[0] != 1.0));
    /// assert!((pf.covariance()[(0, 0)] / (0.25 * (1.0 + h * h)) - 1.0).abs() < 0.05);
    /// # Ok::<(), estimators::Error>(())
    /// ```
    pub fn resample<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        // Off must not even compute the covariance: plain SIR stays as cheap as before.
        let kernel = match self.options.regularisation {
            Regularisation::Off => None,
            kernel => kernel.kernel_factor(&self.covariance(), self.mixture.len()),
        };
        let total: f64 = self.mixture.weights().iter().sum();
        self.options.resampling.indices_unchecked(
            self.mixture.weights(),
            total,
            &mut self.cumulative,
            rng,
            &mut self.indices,
        );
        let (particles, weights) = self.mixture.parts_mut_unchecked();
        self.scratch_particles.clear();
        self.scratch_particles.extend(self.indices.iter().map(|&i| particles[i]));
        std::mem::swap(particles, &mut self.scratch_particles);
        let n = particles.len() as f64;
        self.log_weights.iter_mut().for_each(|l| *l = -n.ln());
        weights.iter_mut().for_each(|w| *w = 1.0 / n);
        if let Some(factor) = kernel {
            jitter(particles, &factor, rng);
        }
    }

    /// Effective sample size `1 / sum_i w_i^2`: `N` for uniform weights, 1 for a single
    /// particle carrying all the weight.
    ///
    /// ```
    /// use estimators::{DiracMixture, ParticleFilter, ParticleFilterOptions, Vector};
    /// let points = vec![Vector::<1>::new(0.0), Vector::<1>::new(1.0), Vector::<1>::new(2.0)];
    /// let pf = ParticleFilter::new(DiracMixture::new(points, vec![0.0, 1.0, 0.0])?, Default::default())?;
    /// assert!((pf.ess() - 1.0).abs() < 1e-15);
    /// # Ok::<(), estimators::Error>(())
    /// ```
    pub fn ess(&self) -> f64 {
        1.0 / self.mixture.weights().iter().map(|w| w * w).sum::<f64>()
    }

    /// The belief as a weighted Dirac mixture, borrowed (no copy): what a planner reads
    /// each decision. Its invariants hold by construction: particles are finite (checked in
    /// [`predict`](Self::predict)) and the weights are normalised exponentials of normalised
    /// log-weights.
    ///
    /// ```
    /// use estimators::{DiracMixture, ParticleFilter, Vector};
    /// let prior = DiracMixture::uniform(vec![Vector::<1>::new(0.0), Vector::<1>::new(2.0)])?;
    /// let pf = ParticleFilter::new(prior.clone(), Default::default())?;
    /// assert_eq!(pf.mixture(), &prior);
    /// # Ok::<(), estimators::Error>(())
    /// ```
    pub fn mixture(&self) -> &DiracMixture<N> {
        &self.mixture
    }

    /// The belief as a weighted Dirac mixture, consuming the filter (no copy).
    ///
    /// ```
    /// use estimators::{DiracMixture, ParticleFilter, Vector};
    /// let prior = DiracMixture::uniform(vec![Vector::<1>::new(0.0), Vector::<1>::new(2.0)])?;
    /// let belief = ParticleFilter::new(prior.clone(), Default::default())?.into_mixture();
    /// assert_eq!(belief, prior);
    /// # Ok::<(), estimators::Error>(())
    /// ```
    pub fn into_mixture(self) -> DiracMixture<N> {
        self.mixture
    }

    /// Weighted (arithmetic) mean of the particles. Components that are angles wrapped to a
    /// fixed interval need a circular mean instead when the cloud straddles the wrap.
    pub fn mean(&self) -> Vector<N> {
        let (particles, weights) = (self.mixture.points(), self.mixture.weights());
        particles.iter().zip(weights).fold(Vector::<N>::zeros(), |acc, (x, w)| acc + x * *w)
    }

    /// Weighted covariance `sum_i w_i (x_i - mean)(x_i - mean)'` (no small-sample correction,
    /// like [`DiracMixture::covariance`]).
    pub fn covariance(&self) -> Matrix<N> {
        let mean = self.mean();
        let (particles, weights) = (self.mixture.points(), self.mixture.weights());
        particles.iter().zip(weights).fold(Matrix::<N>::zeros(), |acc, (x, w)| {
            let d = x - mean;
            acc + d * d.transpose() * *w
        })
    }

    /// The particles.
    pub fn particles(&self) -> &[Vector<N>] {
        self.mixture.points()
    }

    /// The normalised weights.
    pub fn weights(&self) -> &[f64] {
        self.mixture.weights()
    }

    /// The normalised log-weights (`-inf` for particles of weight zero).
    pub fn log_weights(&self) -> &[f64] {
        &self.log_weights
    }

    /// Number of particles.
    pub fn particle_count(&self) -> usize {
        self.mixture.len()
    }

    /// The filter's options.
    pub fn options(&self) -> &ParticleFilterOptions {
        &self.options
    }
}
