//! [`ReducerSettings`]: the reducer settings a configuration file carries.

use crate::{Error, ReducerOptions, Result};

/// The reducer settings worth exposing in a configuration file (a scenario file's
/// `[controllers.reducer]` table), read straight into this type with the optional `serde`
/// feature; [`options`](Self::options) turns them into the full [`ReducerOptions`].
///
/// ```
/// use dm_reduce::{ReducerOptions, ReducerSettings};
/// assert_eq!(ReducerSettings::default().options()?, ReducerOptions::default());
/// let thorough = ReducerSettings { thorough: true, max_step: Some(0.3) }.options()?;
/// assert_eq!(thorough.race_starts, ReducerOptions::thorough().race_starts);
/// assert_eq!(thorough.max_step, 0.3);
/// assert!(ReducerSettings { thorough: false, max_step: Some(-1.0) }.options().is_err());
/// # Ok::<(), dm_reduce::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct ReducerSettings {
    /// Start from [`ReducerOptions::thorough`] (a race of three starts, ~3x the time) instead
    /// of the default single start.
    pub thorough: bool,
    /// [`ReducerOptions::max_step`]: the farthest one point may move per trust-region
    /// iteration, in whitened coordinates; `None`: no limit (the default).
    pub max_step: Option<f64>,
}

impl ReducerSettings {
    /// The reducer options these settings describe, validated.
    ///
    /// # Errors
    /// [`Error::InvalidOption`] (`max_step`) for a step limit that is not > 0.
    pub fn options(&self) -> Result<ReducerOptions> {
        let mut options = if self.thorough { ReducerOptions::thorough() } else { ReducerOptions::default() };
        if let Some(step) = self.max_step {
            if step.is_nan() || step <= 0.0 {
                return Err(Error::InvalidOption {
                    name: "max_step",
                    reason: format!("must be > 0, got {step}"),
                });
            }
            options.max_step = step;
        }
        Ok(options)
    }

    /// Whether these are the defaults (the single start, no step limit).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}
