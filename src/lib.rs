//! PDS-SNMPC: stochastic nonlinear model predictive control with progressive density
//! simplification. This root package re-exports the workspace crates.
#![deny(missing_docs)]

pub use dirac_mixture;
