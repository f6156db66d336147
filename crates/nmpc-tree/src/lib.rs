//! Finite-input open-loop tree search for stochastic nonlinear model predictive control, after
//! Chlebek, Hekler and Hanebeck, "Stochastic NMPC based on progressive density simplification".
//!
//! Given a belief about the current state, a finite input set `U` and a horizon `H`, the
//! controller finds the input sequence maximising the expected value
//! `E{ g_H(x_H) + sum_{i<H} g_i(x_i, u_i) }` (see [`ValueFunction`] for the exact
//! convention) and applies its first input; the caller re-plans at the next step.
//!
//! - [`TreeSearch`]: depth-first branch and bound with children ordered by a one-step
//!   look-ahead, an admissible bound from the value function's per-stage upper bounds,
//!   deterministic tie-breaking (lower input index wins), reusable node buffers, an optional
//!   warm start from the previous shifted plan, and (feature `parallel`) rayon over the root
//!   subtrees with identical results. [`brute_force`] is the reference with the same
//!   interface.
//! - [`Propagator`]: how a belief moves one step. Three are provided:
//!   [`DiracMixturePropagator`] (Dirac mixtures along a [`ComponentSchedule`]: PDS-SNMPC
//!   `[25, 20, 14, 8, 1, 1, 1]` and constant-DM `[20, 20, 20, 20]`, reducing with any
//!   [`dm_reduce::Reduce`] implementor), [`GaussianPropagator`] (EKF-style linearisation with
//!   Monte-Carlo expected values from a per-decision seed) and [`PointPropagator`] (the
//!   deterministic controller on a point estimate).
//! - The system comes in through [`estimators::TransitionModel`]; the value function and its
//!   bounds through [`ValueFunction`].
//!
//! # Quick start
//! ```
//! use dm_reduce::Reducer;
//! use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
//! use nmpc_tree::{ComponentSchedule, DiracMixture, DiracMixturePropagator, SearchOptions, TreeSearch, ValueFunction};
//!
//! /// A unicycle: state (x, y, heading), input (step, turn).
//! struct Unicycle;
//! impl DeterministicTransition<3> for Unicycle {
//!     type Input = [f64; 2];
//!     fn apply(&self, x: &Vector<3>, u: &[f64; 2]) -> Vector<3> {
//!         let h = x[2] + u[1];
//!         Vector::<3>::new(x[0] + u[0] * h.cos(), x[1] + u[0] * h.sin(), h)
//!     }
//! }
//! /// Follow y = 0; -4 inside the disc of radius 0.3 around (1, 0).
//! struct Corridor;
//! impl Corridor {
//!     fn pose(x: &Vector<3>) -> f64 {
//!         if (x[0] - 1.0).hypot(x[1]) < 0.3 { -4.0 } else { -0.1 - 0.05 * x[1].abs() }
//!     }
//! }
//! impl ValueFunction<3> for Corridor {
//!     type Input = [f64; 2];
//!     fn stage_value(&self, _: usize, x: &Vector<3>, _: &[f64; 2]) -> f64 { Self::pose(x) }
//!     fn stage_upper_bound(&self, _: usize) -> f64 { -0.1 }
//!     fn terminal_value(&self, x: &Vector<3>) -> f64 { Self::pose(x) }
//!     fn terminal_upper_bound(&self) -> f64 { -0.1 }
//! }
//!
//! let model = AdditiveNoise::new(Unicycle, Matrix::<3>::identity() * 1e-4)?;
//! // A PDS-style schedule over 4 steps, 5 noise Diracs, the workspace's reducer.
//! let schedule = ComponentSchedule::new(vec![6, 4, 1, 1])?;
//! let mut propagator = DiracMixturePropagator::new(model, Reducer::<3>::default(), schedule, 5)?;
//! let belief = DiracMixture::uniform(
//!     (0..6).map(|j| Vector::<3>::new(0.01 * j as f64, 0.0, 0.0)).collect(),
//! )?;
//! let inputs = [[0.25, 0.0], [0.25, 0.4], [0.25, -0.4]];
//! let mut search = TreeSearch::new(SearchOptions::new(4))?;
//! let plan = search.plan(&mut propagator, &Corridor, &inputs, &belief)?;
//! assert_eq!(plan.inputs.len(), 4);
//! assert!(plan.value > -1.0); // the obstacle straight ahead is avoided
//! let _apply_now = inputs[plan.first_input()];
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Reproducibility
//! Every propagator is a pure function of its inputs (the Gaussian one of its seed too, which
//! [`Propagator::reseed`] sets per decision), so the same problem gives the same plan, the
//! branch-and-bound plan equals the brute-force plan bit for bit, and the parallel search
//! equals the sequential one.
#![deny(missing_docs)]

pub mod controller;
mod dm;
mod error;
mod explain;
mod factor;
mod gaussian;
mod point;
mod propagator;
mod search;
mod value;

pub use controller::{
    Controller, ControllerBuilder, Decision, DetSettings, DmSettings, EkfSettings, FromBelief, Method,
    MethodSettings, NoCustom, NoEstimator, PdsSettings, Planner,
};
pub use dirac_mixture::DiracMixture;
pub use dirac_mixture::{Matrix, Vector};
pub use dm::{ComponentSchedule, DEFAULT_NOISE_COMPONENTS, DiracMixturePropagator, MixtureBelief};
pub use error::{Error, Result};
/// The random-number crates the API names (`Rng`, `SeedableRng`, `Distribution`).
pub use estimators::{Xoshiro256PlusPlus, rand, rand_distr};
pub use explain::{BeliefPoints, Explanation, PlannedDepth, PriorBelief, WeightedPoints, explain_plan};
pub use gaussian::{Gaussian, GaussianBelief, GaussianPropagator};
pub use point::PointPropagator;
pub use propagator::{Propagator, StepReport};
pub use search::{
    NoObserver, Plan, SearchObserver, SearchOptions, SearchStats, TreeSearch, brute_force,
    brute_force_observed,
};
pub use value::ValueFunction;
/// The crates this API is built on, re-exported so a user needs no guessed versions.
pub use {dirac_mixture, dm_reduce, estimators};

/// Everything a user needs to put a [`Controller`] on their own system, in one import:
/// `use nmpc_tree::prelude::*;`.
pub mod prelude {
    pub use crate::{
        ComponentSchedule, Controller, Decision, DiracMixture, Matrix, Method, MethodSettings, Planner,
        SearchOptions, TreeSearch, ValueFunction, Vector,
    };
    pub use dm_reduce::{Reducer, ReducerOptions};
    pub use estimators::rand::{Rng, SeedableRng};
    pub use estimators::{
        AdditiveNoise, BeliefRef, DeterministicTransition, Estimator, ExtendedKalmanFilter, MeasurementModel,
        MeasurementNoise, MeasurementNoiseSampler, ParticleFilter, ParticleFilterOptions, TransitionModel,
        Xoshiro256PlusPlus,
    };
}
