//! Dirac mixture densities for nonlinear estimation and stochastic control.
//!
//! A [`DiracMixture`] is a weighted set of points representing a probability density. This crate
//! gives validated construction, moments and expectations, transformations (point-wise and affine
//! maps, whitening, the Cartesian-product prediction step), the localized cumulative distribution
//! (LCD), and the modified Cramér-von Mises distance with its gradient ([`distance`]).
//!
//! # Quick start
//! ```
//! use dirac_mixture::{DiracMixture, Vector, distance::{distance, Form}};
//!
//! // A state mixture and a noise mixture, pushed through x' = x + w.
//! let x = DiracMixture::uniform(vec![Vector::<2>::new(0.0, 0.0), Vector::<2>::new(1.0, 1.0)])?;
//! let w = DiracMixture::uniform(vec![Vector::<2>::new(-0.1, 0.0), Vector::<2>::new(0.1, 0.0)])?;
//! let next = x.predict(&w, |x, w| x + w)?;
//! assert_eq!(next.len(), 4);
//!
//! // How far is the prediction from the original?
//! let d = distance(&next, &x, Form::Exact { b_max: 100.0 })?;
//! assert!(d > 0.0);
//! # Ok::<(), dirac_mixture::Error>(())
//! ```
//!
//! # Reproducibility
//! Nothing here draws random numbers: every result is a deterministic function of its inputs.
#![deny(missing_docs)]

pub mod distance;
mod error;
pub mod fastmath;
pub mod gaussian;
pub mod lbfgs;
mod mixture;
mod other;
pub mod quadrature;
pub mod special;
mod whitening;

pub use error::{Error, Result};
pub use mixture::{DiracMixture, weighted_sums};
pub use other::OtherError;
pub use whitening::{REL_EIGEN_FLOOR, Whitening};

/// A column vector of `D` coordinates.
pub type Vector<const D: usize> = nalgebra::SVector<f64, D>;
/// A `D x D` matrix.
pub type Matrix<const D: usize> = nalgebra::SMatrix<f64, D, D>;
pub use nalgebra;

/// The largest dimension [`with_dim!`] dispatches to.
pub const MAX_DIM: usize = 6;

/// Runs `$body` with a `const $D: usize` equal to the run-time dimension `$dim` when it is in
/// `1..=`[`MAX_DIM`], and `$other` (with `$d` bound to the dimension) otherwise: the one
/// dispatch from a run-time dimension to the const-generic types, for the CLI's and the Python
/// package's Dirac-mixture tools.
///
/// ```
/// use dirac_mixture::{Vector, with_dim};
/// fn zeros_len(dim: usize) -> Result<usize, String> {
///     with_dim!(dim, D => Ok(Vector::<D>::zeros().len()), d => Err(format!("dimension {d}")))
/// }
/// assert_eq!(zeros_len(4), Ok(4));
/// assert_eq!(zeros_len(7), Err("dimension 7".to_string()));
/// ```
#[macro_export]
macro_rules! with_dim {
    ($dim:expr, $D:ident => $body:expr, $d:ident => $other:expr) => {
        match $dim {
            1 => {
                const $D: usize = 1;
                $body
            }
            2 => {
                const $D: usize = 2;
                $body
            }
            3 => {
                const $D: usize = 3;
                $body
            }
            4 => {
                const $D: usize = 4;
                $body
            }
            5 => {
                const $D: usize = 5;
                $body
            }
            6 => {
                const $D: usize = 6;
                $body
            }
            $d => $other,
        }
    };
}

/// The README's examples, compiled and run as doctests.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
