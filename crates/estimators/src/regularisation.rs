//! Regularisation after resampling: the regularised particle filter of Musso, Oudjane and
//! Le Gland ("Improving regularised particle filters", in *Sequential Monte Carlo Methods in
//! Practice*, 2001).
//!
//! Resampling copies particles, so after a few steps many particles sit on the same few points
//! and the cloud's spread understates the posterior's ("sample impoverishment"): the filter
//! becomes overconfident. The regularised filter resamples from a kernel density around the
//! particles instead of from the particles themselves: every resampled particle moves by
//! `h D e`, `e ~ N(0, I)`, where `D D' = S` is a factor of the particles' weighted covariance
//! `S` (taken before resampling) and `h` the kernel bandwidth.
//!
//! The bandwidth is the one that minimises the mean integrated squared error between the
//! kernel density and a Gaussian posterior (Silverman's rule for a Gaussian kernel),
//! `h_opt = A n^(-1/(d+4))`, `A = (4 / (d + 2))^(1/(d+4))`, for `n` particles in `d`
//! dimensions, times a factor of the user's (1 for the textbook value). The jitter inflates the
//! cloud's covariance by `1 + h^2` in expectation and keeps its mean.

use dirac_mixture::{Matrix, Vector};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::noise::semidefinite_factor;
use crate::{Error, Result};

/// Whether, and how, the particle filter regularises its particles after resampling.
///
/// Off by default: with [`Regularisation::Off`] the filter draws exactly the random numbers it
/// drew before this option existed, so seeded records stay bit-identical.
///
/// ```
/// use estimators::{ParticleFilterOptions, Regularisation};
/// let options = ParticleFilterOptions { regularisation: Regularisation::gaussian(), ..Default::default() };
/// assert!(options.validate().is_ok());
/// // Silverman's optimal bandwidth for 500 particles in 3 dimensions.
/// let h = Regularisation::gaussian().bandwidth(3, 500);
/// assert!((h - (4.0f64 / 5.0).powf(1.0 / 7.0) * 500f64.powf(-1.0 / 7.0)).abs() < 1e-15);
/// assert_eq!(Regularisation::Off.bandwidth(3, 500), 0.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case", deny_unknown_fields))]
pub enum Regularisation {
    /// No regularisation: resampled particles are exact copies (plain SIR). Default.
    #[default]
    Off,
    /// After every resampling, move each particle by a draw of the Gaussian kernel
    /// `N(0, h^2 S)`: `S` is the particles' weighted covariance before resampling and
    /// `h = bandwidth_factor * h_opt(d, n)` ([`optimal_gaussian_bandwidth`]).
    ///
    /// A covariance `S` that is not positive definite (a cloud with no spread in some direction,
    /// e.g. a single distinct particle, or a state component that never varies) is factored by
    /// its eigen-decomposition, clipping negative eigenvalues to zero: directions without spread
    /// get no jitter (the kernel cannot invent spread the particles do not have; the next
    /// prediction's process noise restores it) and the others get the full kernel.
    GaussianKernel {
        /// Multiplies the optimal bandwidth (finite and positive; 1 for the textbook value,
        /// below 1 for less smoothing of multi-modal posteriors). Dimensionless.
        bandwidth_factor: f64,
    },
}

impl Regularisation {
    /// The Gaussian kernel with the optimal bandwidth (`bandwidth_factor` 1).
    pub fn gaussian() -> Self {
        Regularisation::GaussianKernel { bandwidth_factor: 1.0 }
    }

    /// The kernel bandwidth `h` (a multiple of the particles' standard deviation) for `particles`
    /// particles in `dim` dimensions; 0 when off.
    pub fn bandwidth(&self, dim: usize, particles: usize) -> f64 {
        match self {
            Regularisation::Off => 0.0,
            Regularisation::GaussianKernel { bandwidth_factor } => {
                bandwidth_factor * optimal_gaussian_bandwidth(dim, particles)
            }
        }
    }

    /// Checks the setting.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] named `"regularisation bandwidth factor"` for a factor that
    /// is not finite and positive.
    ///
    /// ```
    /// use estimators::{Error, Regularisation};
    /// assert!(Regularisation::GaussianKernel { bandwidth_factor: 0.5 }.validate().is_ok());
    /// let bad = Regularisation::GaussianKernel { bandwidth_factor: 0.0 }.validate();
    /// assert!(matches!(bad, Err(Error::InvalidParameter { name: "regularisation bandwidth factor", .. })));
    /// ```
    pub fn validate(&self) -> Result<()> {
        match self {
            Regularisation::Off => Ok(()),
            Regularisation::GaussianKernel { bandwidth_factor } => {
                if bandwidth_factor.is_finite() && *bandwidth_factor > 0.0 {
                    Ok(())
                } else {
                    Err(Error::InvalidParameter {
                        name: "regularisation bandwidth factor",
                        reason: format!("{bandwidth_factor} is not a finite positive number"),
                    })
                }
            }
        }
    }

    /// The kernel's factor `h D` (`D D' = covariance`) for `particles` particles, or `None` when
    /// off. `covariance` must be finite.
    pub(crate) fn kernel_factor<const N: usize>(
        &self,
        covariance: &Matrix<N>,
        particles: usize,
    ) -> Option<Matrix<N>> {
        match self {
            Regularisation::Off => None,
            Regularisation::GaussianKernel { .. } => {
                Some(semidefinite_factor(covariance) * self.bandwidth(N, particles))
            }
        }
    }
}

/// The bandwidth of a Gaussian kernel that minimises the mean integrated squared error for a
/// Gaussian density (Musso, Oudjane, Le Gland 2001): `A n^(-1/(d+4))` with
/// `A = (4 / (d + 2))^(1/(d+4))`, for `n` samples in `d` dimensions. In units of the samples'
/// standard deviation (the kernel's covariance is `h^2` times the samples' covariance).
///
/// ```
/// // One dimension: A = (4/3)^(1/5), the familiar 1.06 n^(-1/5) of Silverman's rule.
/// let h = estimators::optimal_gaussian_bandwidth(1, 100);
/// assert!((h - (4.0f64 / 3.0).powf(0.2) * 100f64.powf(-0.2)).abs() < 1e-15);
/// assert!((h / 100f64.powf(-0.2) - 1.0592).abs() < 1e-4);
/// ```
pub fn optimal_gaussian_bandwidth(dim: usize, samples: usize) -> f64 {
    let d = dim as f64;
    let n = samples.max(1) as f64;
    (4.0 / (d + 2.0)).powf(1.0 / (d + 4.0)) * n.powf(-1.0 / (d + 4.0))
}

/// Adds `factor * e`, `e ~ N(0, I)`, to every particle in order (`N` standard normals per
/// particle, in component order).
pub(crate) fn jitter<const N: usize, R: Rng + ?Sized>(
    particles: &mut [Vector<N>],
    factor: &Matrix<N>,
    rng: &mut R,
) {
    for x in particles {
        let e = Vector::<N>::from_fn(|_, _| StandardNormal.sample(rng));
        *x += factor * e;
    }
}
