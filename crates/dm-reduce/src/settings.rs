//! [`ReducerSettings`]: the reducer settings a configuration file carries.

use crate::{Error, ReducerOptions, Result};

/// Trust-region iterations per reduction in the controllers' default settings
/// ([`ReducerSettings::default`], [`ReducerOptions::planning`]).
///
/// A planner's reductions need not be converged minimisers: on the project's paper scenario,
/// PDS-SNMPC and constant-DM NMPC kept their closed-loop distance and collisions (3 seeds x 100
/// runs each; the figures are in the project's docs/benchmarks.md in the repository) with every
/// reduction stopped after 6 iterations instead of the 20-30 that convergence takes, at about a
/// third of the CPU per decision. The distance of such a reduction is above the converged one
/// (median +23 % to +40 % on the tree search's inputs, more on the tails), so offline use
/// keeps [`ReducerOptions::default`], which converges.
pub const PLANNING_ITERATIONS: usize = 6;

/// Largest [`ReducerSettings::iterations`] accepted (a configuration-file value).
pub const MAX_ITERATIONS: usize = 10_000;

/// The reducer settings worth exposing in a configuration file (a scenario file's
/// `[controllers.reducer]` table), read straight into this type with the optional `serde`
/// feature; [`options`](Self::options) turns them into the full [`ReducerOptions`].
///
/// ```
/// use dm_reduce::{ReducerOptions, ReducerSettings};
/// assert_eq!(ReducerSettings::default().options()?, ReducerOptions::planning());
/// let thorough = ReducerSettings { thorough: true, max_step: Some(0.3), ..Default::default() }.options()?;
/// assert_eq!(thorough.race_starts, ReducerOptions::thorough().race_starts);
/// assert_eq!(thorough.max_step, 0.3);
/// assert!(ReducerSettings { max_step: Some(-1.0), ..Default::default() }.options().is_err());
/// // Converged reductions (the library default) instead of the planners' capped ones:
/// let converged = ReducerSettings { iterations: 100, ..Default::default() }.options()?;
/// assert_eq!(converged, ReducerOptions::default());
/// assert!(ReducerSettings { iterations: 0, ..Default::default() }.options().is_err());
/// # Ok::<(), dm_reduce::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct ReducerSettings {
    /// Start from [`ReducerOptions::thorough`] (a race of three starts, ~3x the time) instead
    /// of the default single start.
    pub thorough: bool,
    /// [`ReducerOptions::max_step`]: the farthest one point may move per trust-region
    /// iteration, in whitened coordinates; `None`: no limit (the default).
    pub max_step: Option<f64>,
    /// [`ReducerOptions::newton_iterations`]: trust-region iterations per reduction at most
    /// (per start with `thorough`). Default [`PLANNING_ITERATIONS`] (6): an approximate
    /// minimiser, as cheap as the closed loop allows; `100` (the library default) runs every
    /// reduction to convergence, as the controllers did before.
    pub iterations: usize,
}

impl Default for ReducerSettings {
    fn default() -> Self {
        Self { thorough: false, max_step: None, iterations: PLANNING_ITERATIONS }
    }
}

impl ReducerSettings {
    /// The reducer options these settings describe, validated.
    ///
    /// # Errors
    /// [`Error::InvalidOption`] (`max_step`) for a step limit that is not > 0, (`iterations`)
    /// for 0 iterations or more than [`MAX_ITERATIONS`].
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
        if self.iterations == 0 || self.iterations > MAX_ITERATIONS {
            return Err(Error::InvalidOption {
                name: "iterations",
                reason: format!("must be 1 ..= {MAX_ITERATIONS}, got {}", self.iterations),
            });
        }
        options.newton_iterations = self.iterations;
        Ok(options)
    }

    /// Whether these are the defaults (the single start, no step limit, [`PLANNING_ITERATIONS`]).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}
