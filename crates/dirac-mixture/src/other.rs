//! [`OtherError`]: how an error of user code travels through the workspace's error enums.

use std::error::Error as StdError;
use std::fmt;
use std::sync::Arc;

/// An error raised by code a user plugs into the workspace (their own model, reducer,
/// propagator or estimator), carried by the `Other` variant of every library crate's error
/// enum so that it keeps its type and its `source()` chain.
///
/// It is a shared pointer rather than a `Box` so that the error enums stay `Clone` and
/// `PartialEq` (two `OtherError`s are equal when they are the same error or print the same).
///
/// ```
/// use dirac_mixture::OtherError;
///
/// #[derive(Debug)]
/// struct SensorOffline;
/// impl std::fmt::Display for SensorOffline {
///     fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result { f.write_str("sensor offline") }
/// }
/// impl std::error::Error for SensorOffline {}
///
/// let e = OtherError::new(SensorOffline);
/// assert_eq!(e.to_string(), "sensor offline");
/// assert!(e.downcast_ref::<SensorOffline>().is_some());
/// let from_text = OtherError::new("a plain message");
/// assert_eq!(from_text.to_string(), "a plain message");
/// ```
#[derive(Clone)]
pub struct OtherError(Arc<dyn StdError + Send + Sync + 'static>);

impl OtherError {
    /// Wraps any error (or a message: `&str` and `String` convert too).
    pub fn new(error: impl Into<Box<dyn StdError + Send + Sync + 'static>>) -> Self {
        Self(Arc::from(error.into()))
    }

    /// The wrapped error.
    pub fn get_ref(&self) -> &(dyn StdError + Send + Sync + 'static) {
        &*self.0
    }

    /// The wrapped error as a `T`, if it is one.
    pub fn downcast_ref<T: StdError + 'static>(&self) -> Option<&T> {
        self.0.downcast_ref::<T>()
    }
}

impl fmt::Debug for OtherError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(&*self.0, f)
    }
}

impl fmt::Display for OtherError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&*self.0, f)
    }
}

impl StdError for OtherError {
    fn source(&self) -> Option<&(dyn StdError + 'static)> {
        self.0.source()
    }
}

impl PartialEq for OtherError {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0) || self.0.to_string() == other.0.to_string()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[derive(Debug)]
    struct Outer(std::io::Error);
    impl fmt::Display for Outer {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("outer")
        }
    }
    impl StdError for Outer {
        fn source(&self) -> Option<&(dyn StdError + 'static)> {
            Some(&self.0)
        }
    }

    #[test]
    fn keeps_the_source_chain_and_compares_by_identity_or_text() {
        let e = OtherError::new(Outer(std::io::Error::other("inner")));
        assert_eq!(e.source().unwrap().to_string(), "inner");
        assert_eq!(e, e.clone());
        assert_eq!(OtherError::new("x"), OtherError::new("x"));
        assert_ne!(OtherError::new("x"), OtherError::new("y"));
        assert!(e.downcast_ref::<std::io::Error>().is_none());
    }
}
