//! The Gaussian (EKF-style) propagator: mean and covariance propagated by linearisation,
//! expected values by Monte Carlo with a reproducible planner random stream.

use dirac_mixture::{Matrix, Vector};
use estimators::TransitionModel;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::factor::covariance_factor;
use crate::point::check_finite;
use crate::{Error, Propagator, Result, StepReport};

/// A Gaussian belief `N(mean, covariance)`: the prior of a [`GaussianPropagator`] (e.g. an
/// EKF's estimate).
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian<const N: usize> {
    mean: Vector<N>,
    covariance: Matrix<N>,
}

impl<const N: usize> Gaussian<N> {
    /// A Gaussian with the given mean and (symmetric positive semi-definite) covariance.
    ///
    /// # Errors
    /// [`Error::NonFiniteState`] for a non-finite mean; [`Error::InvalidParameter`] for a
    /// covariance that is not finite, symmetric (to 1e-9 relative) and positive semi-definite.
    ///
    /// ```
    /// use nmpc_tree::{Gaussian, Matrix, Vector};
    /// let g = Gaussian::new(Vector::<2>::new(1.0, 2.0), Matrix::<2>::identity())?;
    /// assert_eq!(g.mean()[1], 2.0);
    /// assert!(Gaussian::new(Vector::<2>::zeros(), -Matrix::<2>::identity()).is_err());
    /// # Ok::<(), nmpc_tree::Error>(())
    /// ```
    pub fn new(mean: Vector<N>, covariance: Matrix<N>) -> Result<Self> {
        check_finite(&mean, "Gaussian mean")?;
        let asym = (covariance - covariance.transpose()).abs().max();
        if asym > 1e-9 * (1.0 + covariance.abs().max()) {
            return Err(Error::InvalidParameter { name: "covariance", reason: "not symmetric".into() });
        }
        covariance_factor(&covariance, "covariance")?;
        Ok(Self { mean, covariance })
    }

    /// The mean.
    pub fn mean(&self) -> &Vector<N> {
        &self.mean
    }

    /// The covariance.
    pub fn covariance(&self) -> &Matrix<N> {
        &self.covariance
    }
}

/// A tree node's Gaussian belief with its Monte-Carlo evaluation points.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianBelief<const N: usize> {
    /// Mean.
    pub mean: Vector<N>,
    /// Covariance.
    pub covariance: Matrix<N>,
    /// Evaluation points `mean + S z_j` (`S S^T = covariance`) for this node's depth.
    pub samples: Vec<Vector<N>>,
}

/// EKF-style prediction with Monte-Carlo expected values (the paper's EKF-based NMPC: 100
/// samples).
///
/// Propagation: `m' = a(m, u, E{w})`, `P' = A P A^T + B Q B^T` with the model's Jacobians
/// `A = da/dx`, `B = da/dw` at `(m, u, E{w})`.
///
/// Expected values: `E{g(x)} ~ (1/S) sum_j g(m + S_P z_{d,j})` with `mc_samples` standard
/// normal vectors `z_{d,j}` per depth `d`, drawn once per decision from a
/// [`Xoshiro256PlusPlus`] seeded with the propagator's seed ([`reseed`](Propagator::reseed)
/// it per decision). Every node at the same depth uses the same `z` (common random numbers), so
/// an expected value is a deterministic function of the node's belief: the result does not
/// depend on the order in which the tree is searched (branch and bound = brute force, parallel
/// = sequential), and competing inputs are compared on the same noise draws.
///
/// ```
/// use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
/// use nmpc_tree::{Gaussian, GaussianPropagator, Propagator};
/// struct Shift;
/// impl DeterministicTransition<1> for Shift {
///     type Input = f64;
///     fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> { x + Vector::<1>::new(*u) }
/// }
/// let model = AdditiveNoise::new(Shift, Matrix::<1>::identity() * 0.5)?;
/// let mut p = GaussianPropagator::new(model, 100, 7)?;
/// let prior = Gaussian::new(Vector::<1>::new(0.0), Matrix::<1>::identity())?;
/// let (b0, _) = p.root(&prior, 2)?;
/// let mut b1 = b0.clone();
/// p.propagate(0, &b0, &1.0, &mut b1)?;
/// assert!((b1.mean[0] - 1.0).abs() < 1e-12 && (b1.covariance[(0, 0)] - 1.5).abs() < 1e-8);
/// let second_moment = p.expectation(1, &b1, |x| (x[0] - 1.0).powi(2));
/// assert!((second_moment - 1.5).abs() < 0.5); // Monte-Carlo estimate of the variance
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct GaussianPropagator<M, const N: usize, const W: usize> {
    model: M,
    noise_mean: Vector<W>,
    noise_covariance: Matrix<W>,
    mc_samples: usize,
    seed: u64,
    /// `z_{d,j}` depth-major: `normals[d * mc_samples + j]`, depths `0 ..= horizon`.
    normals: Vec<Vector<N>>,
    drawn_for: Option<(u64, usize)>,
}

impl<M: TransitionModel<N, W>, const N: usize, const W: usize> GaussianPropagator<M, N, W> {
    /// A propagator for `model` with `mc_samples` Monte-Carlo samples per expected value and
    /// planner seed `seed`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `mc_samples == 0` or an invalid noise description.
    pub fn new(model: M, mc_samples: usize, seed: u64) -> Result<Self> {
        if mc_samples == 0 {
            return Err(Error::InvalidParameter { name: "mc_samples", reason: "must be at least 1".into() });
        }
        let noise_mean = model.noise_mean();
        if noise_mean.iter().any(|v| !v.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "process noise",
                reason: "mean is not finite".into(),
            });
        }
        let noise_covariance = model.noise_covariance();
        covariance_factor(&noise_covariance, "process noise")?;
        Ok(Self {
            model,
            noise_mean,
            noise_covariance,
            mc_samples,
            seed,
            normals: Vec::new(),
            drawn_for: None,
        })
    }

    /// Monte-Carlo samples per expected value.
    pub fn mc_samples(&self) -> usize {
        self.mc_samples
    }

    /// The current planner seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    fn draw_normals(&mut self, horizon: usize) {
        if self.drawn_for == Some((self.seed, horizon)) {
            return;
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(self.seed);
        self.normals.clear();
        for _ in 0..(horizon + 1) * self.mc_samples {
            self.normals.push(Vector::<N>::from_fn(|_, _| StandardNormal.sample(&mut rng)));
        }
        self.drawn_for = Some((self.seed, horizon));
    }

    fn fill_samples(&self, depth: usize, belief: &mut GaussianBelief<N>) -> Result<()> {
        let factor = covariance_factor(&belief.covariance, "predicted covariance")?;
        let start = depth * self.mc_samples;
        let normals =
            self.normals.get(start..start + self.mc_samples).ok_or_else(|| Error::InvalidParameter {
                name: "depth",
                reason: format!("depth {depth} beyond the horizon the samples were drawn for"),
            })?;
        belief.samples.clear();
        belief.samples.extend(normals.iter().map(|z| belief.mean + factor * z));
        Ok(())
    }
}

impl<M: TransitionModel<N, W>, const N: usize, const W: usize> Propagator<N> for GaussianPropagator<M, N, W> {
    type Input = M::Input;
    type Prior = Gaussian<N>;
    type Belief = GaussianBelief<N>;

    fn check_horizon(&self, horizon: usize) -> Result<()> {
        if horizon == 0 { Err(Error::ZeroHorizon) } else { Ok(()) }
    }

    fn root(&mut self, prior: &Gaussian<N>, horizon: usize) -> Result<(GaussianBelief<N>, StepReport)> {
        self.check_horizon(horizon)?;
        self.draw_normals(horizon);
        let mut belief = GaussianBelief {
            mean: prior.mean,
            covariance: prior.covariance,
            samples: Vec::with_capacity(self.mc_samples),
        };
        self.fill_samples(0, &mut belief)?;
        Ok((belief, StepReport::default()))
    }

    fn propagate(
        &mut self,
        depth: usize,
        belief: &GaussianBelief<N>,
        input: &M::Input,
        out: &mut GaussianBelief<N>,
    ) -> Result<StepReport> {
        let w = &self.noise_mean;
        let mean = self.model.transition(&belief.mean, input, w);
        check_finite(&mean, "predicted mean")?;
        let a = self.model.jacobian_state(&belief.mean, input, w);
        let b = self.model.jacobian_noise(&belief.mean, input, w);
        let cov = a * belief.covariance * a.transpose() + b * self.noise_covariance * b.transpose();
        out.mean = mean;
        out.covariance = (cov + cov.transpose()) * 0.5;
        self.fill_samples(depth + 1, out)?;
        Ok(StepReport::default())
    }

    fn expectation<F: FnMut(&Vector<N>) -> f64>(
        &self,
        _depth: usize,
        belief: &GaussianBelief<N>,
        mut f: F,
    ) -> f64 {
        let sum: f64 = belief.samples.iter().map(&mut f).sum();
        sum / belief.samples.len() as f64
    }

    fn expectations<F: FnMut(&Vector<N>, &mut [f64])>(
        &self,
        _depth: usize,
        belief: &GaussianBelief<N>,
        f: F,
        out: &mut [f64],
    ) {
        // Equal weights 1 / n: the same sums as `expectation`, divided once at the end.
        dirac_mixture::weighted_sums(belief.samples.iter().map(|x| (x, 1.0)), f, out);
        let n = belief.samples.len() as f64;
        out.iter_mut().for_each(|o| *o /= n);
    }

    fn weighted_states<T, F: FnOnce(&[Vector<N>], &[f64]) -> T>(
        &self,
        _depth: usize,
        belief: &GaussianBelief<N>,
        f: F,
    ) -> T {
        let n = belief.samples.len();
        f(&belief.samples, &vec![1.0 / n as f64; n])
    }

    fn reseed(&mut self, seed: u64) {
        self.seed = seed;
    }
}
