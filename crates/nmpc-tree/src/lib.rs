//! Finite-input open-loop tree search for stochastic nonlinear model predictive control.
//!
//! Given a belief about the current state, a finite set of inputs and a horizon `H`, the search
//! finds the input sequence maximising the expected value
//! `E{ g_H(x_H) + sum_{i<H} g_i(x_i, u_i) }` (see [`ValueFunction`] for the exact convention).
#![deny(missing_docs)]

mod dm;
mod error;
mod factor;
mod gaussian;
mod point;
mod propagator;
mod search;
mod value;

pub use dirac_mixture::DiracMixture;
pub use dirac_mixture::{Matrix, Vector};
pub use dm::{ComponentSchedule, DEFAULT_NOISE_COMPONENTS, DiracMixturePropagator};
pub use error::{Error, Result};
pub use gaussian::{Gaussian, GaussianBelief, GaussianPropagator};
pub use point::PointPropagator;
pub use propagator::{Propagator, StepReport};
pub use search::{
    NoObserver, Plan, SearchObserver, SearchOptions, SearchStats, TreeSearch, brute_force,
    brute_force_observed,
};
pub use value::ValueFunction;
