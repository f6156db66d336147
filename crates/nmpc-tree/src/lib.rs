#![doc = include_str!("../README.md")]
#![deny(missing_docs)]

pub mod branching;
pub mod controller;
pub mod dm;
mod error;
pub mod explain;
mod factor;
mod gaussian;
pub mod leaf;
pub mod planner;
mod point;
pub mod pomcpow;
pub mod problem;
mod propagator;
pub mod search;
mod shifted;
mod value;

pub use controller::{Controller, ControllerBuilder, Decision, EkfController, ParticleController};
pub use dirac_mixture::DiracMixture;
pub use dirac_mixture::{Matrix, Vector};
pub use dm::{ComponentSchedule, DEFAULT_NOISE_COMPONENTS, DiracMixturePropagator, MixtureBelief};
pub use error::{Error, Result};
/// The random-number crates the API names (`Rng`, `SeedableRng`, `Distribution`).
pub use estimators::{Xoshiro256PlusPlus, rand, rand_distr};
pub use explain::Explanation;
pub use gaussian::{Gaussian, GaussianBelief, GaussianPropagator};
pub use leaf::Leaf;
#[cfg(feature = "parallel")]
pub use planner::ParallelPlannerSettings;
pub use planner::{
    BranchingPlanner, ConstantDmPlanner, DeterministicPlanner, EkfPlanner, FromBelief, PdsPlanner, Planner,
    PlannerSettings, PropagatorPlanner, WithLeaf,
};
pub use point::PointPropagator;
pub use pomcpow::{PomcpowOptions, PomcpowPlanner};
pub use problem::{InputOf, Problem};
pub use propagator::{Propagator, StepReport};
pub use search::{Plan, SearchOptions, SearchStats, TreeSearch, brute_force};
pub use value::ValueFunction;
/// The crates this API is built on, re-exported so a user needs no guessed versions.
pub use {dirac_mixture, dm_reduce, estimators};

/// Everything a user needs to put a [`Controller`] on their own system and simulate it, in one
/// import: `use nmpc_tree::prelude::*;`.
pub mod prelude {
    pub use crate::branching::MeasurementBranching;
    pub use crate::{
        BranchingPlanner, ComponentSchedule, ConstantDmPlanner, Controller, Decision, DeterministicPlanner,
        DiracMixture, EkfPlanner, Matrix, PdsPlanner, PlannerSettings, Problem, PropagatorPlanner,
        SearchOptions, ValueFunction, Vector,
    };
    pub use dm_reduce::{Reducer, ReducerOptions};
    pub use estimators::nalgebra::DVector;
    pub use estimators::rand::{Rng, RngExt, SeedableRng};
    pub use estimators::rand_distr::Distribution;
    pub use estimators::{
        AdditiveNoise, BeliefRef, DeterministicTransition, Estimator, ExtendedKalmanFilter, GaussianSampler,
        InitialBelief, MeasurementModel, MeasurementNoise, MeasurementNoiseSampler, ParticleFilter,
        ParticleFilterOptions, TransitionModel, Xoshiro256PlusPlus,
    };
}
