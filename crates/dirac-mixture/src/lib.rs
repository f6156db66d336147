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
pub mod gaussian;
pub mod lbfgs;
mod mixture;
mod other;
pub mod quadrature;
pub mod special;
mod whitening;

pub use error::{Error, Result};
pub use mixture::DiracMixture;
pub use other::OtherError;
pub use whitening::{REL_EIGEN_FLOOR, Whitening};

/// A column vector of `D` coordinates.
pub type Vector<const D: usize> = nalgebra::SVector<f64, D>;
/// A `D x D` matrix.
pub type Matrix<const D: usize> = nalgebra::SMatrix<f64, D, D>;
pub use nalgebra;
