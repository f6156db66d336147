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
    /// An error from the underlying Dirac-mixture library (e.g. an invalid warm-start set).
    #[error(transparent)]
    Mixture(#[from] dirac_mixture::Error),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, Error>;
