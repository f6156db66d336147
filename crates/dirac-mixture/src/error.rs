//! The crate's error type.

/// Everything that can go wrong when building or transforming a Dirac mixture.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A mixture needs at least one component.
    #[error("a Dirac mixture needs at least one component")]
    Empty,
    /// The number of weights differs from the number of positions.
    #[error("{points} positions but {weights} weights")]
    LengthMismatch {
        /// Number of positions given.
        points: usize,
        /// Number of weights given.
        weights: usize,
    },
    /// A position coordinate is NaN or infinite.
    #[error("position of component {index} is not finite (coordinate {coordinate})")]
    NonFinitePosition {
        /// Component index.
        index: usize,
        /// Coordinate index within the position.
        coordinate: usize,
    },
    /// A weight is negative, NaN or infinite.
    #[error("weight of component {index} is {value}; weights must be finite and non-negative")]
    InvalidWeight {
        /// Component index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// All weights are zero (or their sum underflows), so they cannot be normalised.
    #[error("the weights sum to {0}, which cannot be normalised")]
    ZeroTotalWeight(f64),
    /// A covariance matrix that must be symmetric positive definite is not.
    #[error("covariance is not symmetric positive definite")]
    NotPositiveDefinite,
    /// A matrix or vector argument contains NaN or infinite entries.
    #[error("{what} contains non-finite entries")]
    NonFiniteArgument {
        /// Which argument.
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
    /// A long computation was stopped by its cancellation hook before it finished.
    #[error("cancelled before the computation finished")]
    Cancelled,
    /// A standard-normal set larger than can be computed in reasonable time was requested.
    #[error(
        "a {count}-point set in {dim} dimensions is beyond the limit of {limit} points \
         (it would take an estimated {estimate})"
    )]
    CountTooLarge {
        /// Points requested.
        count: usize,
        /// Dimension.
        dim: usize,
        /// Largest count accepted.
        limit: usize,
        /// Human-readable estimate of the computing time, e.g. `"about 3 hours"`.
        estimate: String,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, Error>;
