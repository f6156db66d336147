//! The crate's error type.

/// Everything that can go wrong when configuring or running an estimator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// Building or transforming a Dirac mixture failed.
    #[error(transparent)]
    DiracMixture(#[from] dirac_mixture::Error),
    /// A vector or matrix argument (or a model output) contains NaN or infinite entries.
    #[error("{what} contains non-finite entries")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
    },
    /// A covariance matrix is not symmetric positive (semi-)definite as required.
    #[error("{which} covariance is invalid: {reason}")]
    InvalidCovariance {
        /// Which covariance (e.g. "process noise", "measurement noise", "initial state").
        which: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A measurement (or a model output) has the wrong number of components.
    #[error("{what} has {found} components, the measurement model expects {expected}")]
    DimensionMismatch {
        /// Which quantity.
        what: &'static str,
        /// Dimension the measurement model reports.
        expected: usize,
        /// Dimension found.
        found: usize,
    },
    /// The EKF innovation covariance `H P H' + R` is not positive definite, so the update
    /// cannot be computed.
    #[error("innovation covariance is not positive definite (smallest diagonal entry {min_diagonal})")]
    InnovationNotPositiveDefinite {
        /// Smallest diagonal entry of the innovation covariance, to help diagnose the cause.
        min_diagonal: f64,
    },
    /// A configuration parameter is outside its valid range.
    #[error("invalid {name}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// An error of user code plugged in here (a model or estimator of the user's own); build
    /// it with [`Error::other`].
    #[error(transparent)]
    Other(dirac_mixture::OtherError),
}

impl Error {
    /// Wraps an error of user code (or a message).
    ///
    /// ```
    /// let e = estimators::Error::other("IMU timed out");
    /// assert_eq!(e.to_string(), "IMU timed out");
    /// ```
    pub fn other(error: impl Into<Box<dyn std::error::Error + Send + Sync + 'static>>) -> Self {
        Error::Other(dirac_mixture::OtherError::new(error))
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, Error>;
