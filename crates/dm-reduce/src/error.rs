//! The crate's error type.

/// Everything that can go wrong in a reduction.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The requested number of components is zero.
    #[error("cannot reduce to zero components")]
    ZeroCount,
    /// A reducer option is outside its valid range.
    #[error("invalid reducer option {name}: {reason}")]
    InvalidOption {
        /// Option name.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// The reduction was cancelled through its flag ([`Reducer::set_cancel`](crate::Reducer::set_cancel)).
    #[error("the reduction was cancelled")]
    Cancelled,
    /// An error from the underlying Dirac-mixture library (e.g. an invalid warm-start set).
    #[error(transparent)]
    Mixture(#[from] dirac_mixture::Error),
    /// An error of user code plugged in here (a [`Reduce`](crate::Reduce) implementation of
    /// the user's own); build it with [`Error::other`].
    #[error(transparent)]
    Other(dirac_mixture::OtherError),
}

impl Error {
    /// Wraps an error of user code (or a message).
    ///
    /// ```
    /// let e = dm_reduce::Error::other("my reducer diverged");
    /// assert_eq!(e.to_string(), "my reducer diverged");
    /// ```
    pub fn other(error: impl Into<Box<dyn std::error::Error + Send + Sync + 'static>>) -> Self {
        Error::Other(dirac_mixture::OtherError::new(error))
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, Error>;
