//! The crate's error type.

/// Everything that can go wrong when setting up or running a tree search.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The input set is empty, so there is nothing to choose from.
    #[error("the input set is empty")]
    EmptyInputSet,
    /// The horizon is zero.
    #[error("the horizon must be at least 1")]
    ZeroHorizon,
    /// A Dirac-mixture component schedule has fewer entries than the horizon.
    #[error("the component schedule has {len} entries but the horizon is {horizon}")]
    ScheduleTooShort {
        /// Number of schedule entries.
        len: usize,
        /// Requested horizon.
        horizon: usize,
    },
    /// An expected stage or terminal value exceeds the upper bound its value function declared,
    /// so branch and bound could prune the optimum.
    #[error("expected value {value} at step {step} exceeds the declared upper bound {bound}")]
    UpperBoundViolated {
        /// Prediction step (`horizon` for the terminal value).
        step: usize,
        /// The expected value computed.
        value: f64,
        /// The declared upper bound.
        bound: f64,
    },
    /// A value function returned a non-finite value, or declared a non-finite bound.
    #[error("non-finite {what} at step {step}")]
    NonFiniteValue {
        /// Which quantity.
        what: &'static str,
        /// Prediction step.
        step: usize,
    },
    /// The model produced (or the caller gave) a state with NaN or infinite entries.
    #[error("{what} is not finite")]
    NonFiniteState {
        /// Which state.
        what: &'static str,
    },
    /// A parameter is outside its valid range.
    #[error("invalid {name}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// An error from the reducer.
    #[error(transparent)]
    Reduce(#[from] dm_reduce::Error),
    /// An error from the Dirac-mixture layer.
    #[error(transparent)]
    DiracMixture(#[from] dirac_mixture::Error),
    /// An error from the estimator (the particle filter, the EKF, or the user's own) of a
    /// [`Controller`](crate::Controller).
    #[error(transparent)]
    Estimator(#[from] estimators::Error),
    /// A [`ControllerBuilder`](crate::ControllerBuilder) was built without a required part.
    #[error("the controller needs {what}: call ControllerBuilder::{call}")]
    Missing {
        /// What is missing.
        what: &'static str,
        /// The builder method that provides it.
        call: &'static str,
    },
    /// An error of user code plugged in here (a [`Propagator`](crate::Propagator) or value
    /// function of the user's own); build it with [`Error::other`].
    #[error(transparent)]
    Other(dirac_mixture::OtherError),
}

impl Error {
    /// Wraps an error of user code (or a message).
    ///
    /// ```
    /// let e = nmpc_tree::Error::other("map server unreachable");
    /// assert_eq!(e.to_string(), "map server unreachable");
    /// ```
    pub fn other(error: impl Into<Box<dyn std::error::Error + Send + Sync + 'static>>) -> Self {
        Error::Other(dirac_mixture::OtherError::new(error))
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, Error>;
