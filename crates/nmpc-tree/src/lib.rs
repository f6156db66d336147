//! Finite-input open-loop tree search for stochastic nonlinear model predictive control.
//!
//! Given a belief about the current state, a finite set of inputs and a horizon `H`, the search
//! finds the input sequence maximising the expected value
//! `E{ g_H(x_H) + sum_{i<H} g_i(x_i, u_i) }` (see [`ValueFunction`] for the exact convention).
//!
//! This crate is being built up; the value-function trait is stable.
#![deny(missing_docs)]

mod error;
mod value;

pub use dirac_mixture::{Matrix, Vector};
pub use error::{Error, Result};
pub use value::ValueFunction;
