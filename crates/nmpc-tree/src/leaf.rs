//! What a search puts at its leaves: the value function's terminal value (the paper's
//! objective), its estimate of the value still to come from each state ([`Leaf::Estimate`]),
//! or its estimate of the value of the whole belief ([`Leaf::Belief`]:
//! [`ValueFunction::belief_value_to_go_estimate`], which can charge for what the belief does
//! not know; with the same bound).
//!
//! A tree of horizon `H` sees nothing after its last input; with the terminal value as its
//! leaf, every plan whose `H` steps are worth the same ties, and the tie-break (lowest input
//! index) decides, which depends on the order the inputs are listed in. With
//! [`Leaf::Estimate`] the leaf is [`ValueFunction::value_to_go_estimate`] at depth `H` (for a
//! POMDP, the fully observed problem's value: an optimistic QMDP-like estimate of the belief's
//! future), so the search maximises
//!
//! ```text
//! E{ sum_{i=0}^{H-1} stage_value(i, x_i, u_i) + value_to_go_estimate(H, x_H) }
//! ```
//!
//! with the terminal value where the estimate is `None` and at terminal states. Pruning stays
//! exact: the leaf's upper bound, and the value-to-go bounds above it, come from
//! [`ValueFunction::estimated_value_to_go_upper_bound`], which a value function must give at
//! depth `H` for the estimate to be used.
//!
//! ```
//! use nmpc_tree::leaf::{EstimateLeaf, Leaf};
//! use nmpc_tree::{ValueFunction, Vector};
//!
//! /// Reach 0 on a line; the estimate is the distance still to walk, at most 0.
//! struct Walk;
//! impl ValueFunction<1> for Walk {
//!     type Input = f64;
//!     fn stage_value(&self, _: usize, _: &Vector<1>, _: &f64) -> f64 { -1.0 }
//!     fn stage_upper_bound(&self, _: usize) -> f64 { -1.0 }
//!     fn terminal_value(&self, _: &Vector<1>) -> f64 { 0.0 }
//!     fn terminal_upper_bound(&self) -> f64 { 0.0 }
//!     fn value_to_go_estimate(&self, _: usize, x: &Vector<1>) -> Option<f64> { Some(-x[0].abs()) }
//!     fn estimated_value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
//!         Some(-((horizon - depth) as f64))
//!     }
//! }
//! let leafed = EstimateLeaf::new(&Walk, 3)?;
//! assert_eq!(leafed.terminal_value(&Vector::<1>::new(-2.0)), -2.0);
//! assert_eq!(leafed.terminal_upper_bound(), 0.0);
//! assert_eq!(Leaf::default(), Leaf::Terminal);
//! # Ok::<(), nmpc_tree::Error>(())
//! ```

use dirac_mixture::Vector;

use crate::{Error, Result, ValueFunction};

/// Evaluates `$body` with `$value` (a `&V` in scope) as the search's objective for `$leaf`:
/// as it is for [`Leaf::Terminal`], wrapped in an [`EstimateLeaf`] of horizon `$horizon` for
/// [`Leaf::Estimate`] and [`Leaf::Belief`] (`?` on the wrapper's error). The one place every
/// search chooses its leaf.
macro_rules! with_leaf {
    ($leaf:expr, $value:ident, $horizon:expr, $body:expr) => {
        match $leaf {
            $crate::leaf::Leaf::Terminal => $body,
            leaf => {
                let leafed = $crate::leaf::EstimateLeaf::for_leaf(leaf, $value, $horizon)?;
                let $value = &leafed;
                $body
            }
        }
    };
}
pub(crate) use with_leaf;

/// The value a search puts at the states reached after the last input of its horizon.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum Leaf {
    /// [`ValueFunction::terminal_value`]: the paper's objective (the default).
    #[default]
    Terminal,
    /// [`ValueFunction::value_to_go_estimate`] at the horizon, bounded by
    /// [`ValueFunction::estimated_value_to_go_upper_bound`] ([`EstimateLeaf`]).
    Estimate,
    /// [`ValueFunction::belief_value_to_go_estimate`] of the whole belief at the horizon (its
    /// terminal states valued by the terminal value, the rest as one belief), with the same
    /// bound ([`EstimateLeaf::of_beliefs`]); where the value function gives no belief estimate,
    /// the expectation of `value_to_go_estimate`, as [`Leaf::Estimate`].
    Belief,
}

impl Leaf {
    /// The name in files: `terminal` or `estimate`.
    pub fn name(self) -> &'static str {
        match self {
            Leaf::Terminal => "terminal",
            Leaf::Estimate => "estimate",
            Leaf::Belief => "belief",
        }
    }
}

/// A value function whose terminal value is `inner`'s value-to-go estimate at depth `horizon`
/// (see the [module](self) documentation): what a search of horizon `horizon` with
/// [`Leaf::Estimate`] maximises, and what its brute-force twin must be given.
#[derive(Debug, Clone, Copy)]
pub struct EstimateLeaf<'a, V> {
    inner: &'a V,
    horizon: usize,
    /// The leaf's upper bound: the estimate's bound, and the terminal value's where the
    /// estimate may be missing.
    bound: f64,
    /// [`Leaf::Belief`]: the leaf is the belief estimate of the whole belief.
    beliefs: bool,
}

impl<'a, V> EstimateLeaf<'a, V> {
    /// `inner` with its estimate at depth `horizon` as the terminal value.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`leaf`) when `inner` gives no finite
    /// [`estimated_value_to_go_upper_bound(horizon, horizon)`](ValueFunction::estimated_value_to_go_upper_bound):
    /// without a bound on the estimate the search could not prune exactly.
    pub fn new<const N: usize>(inner: &'a V, horizon: usize) -> Result<Self>
    where
        V: ValueFunction<N>,
    {
        let Some(estimate) =
            inner.estimated_value_to_go_upper_bound(horizon, horizon).filter(|b| b.is_finite())
        else {
            return Err(Error::InvalidParameter {
                name: "leaf",
                reason: "`estimate` needs the value function's estimated_value_to_go_upper_bound at the \
                         horizon (a finite bound on value_to_go_estimate there), and it gives none"
                    .into(),
            });
        };
        Ok(Self { inner, horizon, bound: estimate.max(inner.terminal_upper_bound()), beliefs: false })
    }

    /// `inner` with its belief estimate at depth `horizon` as the value of a leaf's belief
    /// ([`Leaf::Belief`]).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn of_beliefs<const N: usize>(inner: &'a V, horizon: usize) -> Result<Self>
    where
        V: ValueFunction<N>,
    {
        Self::for_leaf(Leaf::Belief, inner, horizon)
    }

    /// The wrapper of [`Leaf::Estimate`] or [`Leaf::Belief`] (the one the searches build).
    pub(crate) fn for_leaf<const N: usize>(leaf: Leaf, inner: &'a V, horizon: usize) -> Result<Self>
    where
        V: ValueFunction<N>,
    {
        Ok(Self { beliefs: leaf == Leaf::Belief, ..Self::new(inner, horizon)? })
    }

    /// The depth whose estimate is the leaf.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
}

impl<const N: usize, V: ValueFunction<N>> ValueFunction<N> for EstimateLeaf<'_, V> {
    type Input = V::Input;

    fn stage_value(&self, step: usize, x: &Vector<N>, u: &V::Input) -> f64 {
        self.inner.stage_value(step, x, u)
    }

    fn stage_values(&self, step: usize, x: &Vector<N>, inputs: &[V::Input], out: &mut [f64]) {
        self.inner.stage_values(step, x, inputs, out);
    }

    fn stage_upper_bound(&self, step: usize) -> f64 {
        self.inner.stage_upper_bound(step)
    }

    /// The estimate at the horizon; the terminal value at terminal states and where there is
    /// no estimate.
    fn terminal_value(&self, x: &Vector<N>) -> f64 {
        if self.inner.may_terminate() && self.inner.is_terminal(x) {
            return self.inner.terminal_value(x);
        }
        self.inner.value_to_go_estimate(self.horizon, x).unwrap_or_else(|| self.inner.terminal_value(x))
    }

    fn terminal_upper_bound(&self) -> f64 {
        self.bound
    }

    fn stage_value_is_state_only(&self) -> bool {
        self.inner.stage_value_is_state_only()
    }

    fn prefers_batches(&self) -> bool {
        self.inner.prefers_batches()
    }

    fn stage_values_batch(&self, step: usize, xs: &[Vector<N>], u: &V::Input, out: &mut [f64]) {
        self.inner.stage_values_batch(step, xs, u, out);
    }

    fn terminal_values(&self, xs: &[Vector<N>], out: &mut [f64]) {
        for (o, x) in out.iter_mut().zip(xs) {
            *o = self.terminal_value(x);
        }
    }

    /// The bound with the estimate as the leaf (the inner value's bound with its terminal value
    /// does not hold for it).
    fn value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        if depth >= horizon {
            return Some(self.bound);
        }
        self.inner.estimated_value_to_go_upper_bound(depth, horizon)
    }

    fn value_to_go_estimate(&self, depth: usize, x: &Vector<N>) -> Option<f64> {
        self.inner.value_to_go_estimate(depth, x)
    }

    fn estimated_value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        self.inner.estimated_value_to_go_upper_bound(depth, horizon)
    }

    fn belief_value_to_go_estimate(&self, depth: usize, xs: &[Vector<N>], weights: &[f64]) -> Option<f64> {
        self.inner.belief_value_to_go_estimate(depth, xs, weights)
    }

    fn values_whole_beliefs(&self) -> bool {
        self.beliefs
    }

    /// [`Leaf::Belief`]: the terminal states' terminal values, plus the belief estimate of the
    /// others (their weights renormalised) times their share; without a belief estimate, the
    /// expectation of [`terminal_value`](ValueFunction::terminal_value) (the estimate per state).
    fn terminal_value_of_belief(&self, xs: &[Vector<N>], weights: &[f64]) -> Option<f64> {
        if !self.beliefs {
            return None;
        }
        let per_state = || xs.iter().zip(weights).map(|(x, w)| w * self.terminal_value(x)).sum::<f64>();
        let terminal = |x: &Vector<N>| self.inner.may_terminate() && self.inner.is_terminal(x);
        let mut ended = 0.0;
        let mut share = 0.0;
        let (mut live, mut live_weights) = (Vec::with_capacity(xs.len()), Vec::with_capacity(xs.len()));
        for (x, &w) in xs.iter().zip(weights) {
            if terminal(x) {
                ended += w * self.inner.terminal_value(x);
            } else {
                share += w;
                live.push(*x);
                live_weights.push(w);
            }
        }
        if live.is_empty() {
            return Some(ended);
        }
        live_weights.iter_mut().for_each(|w| *w /= share);
        Some(match self.inner.belief_value_to_go_estimate(self.horizon, &live, &live_weights) {
            Some(v) => ended + share * v,
            None => per_state(),
        })
    }

    fn may_terminate(&self) -> bool {
        self.inner.may_terminate()
    }

    fn is_terminal(&self, x: &Vector<N>) -> bool {
        self.inner.is_terminal(x)
    }

    /// `None`: the inner bound is on the terminal value's tail, not the estimate's.
    fn point_value_to_go_bound(&self, _: usize, _: usize, _: &Vector<N>) -> Option<f64> {
        None
    }
}
