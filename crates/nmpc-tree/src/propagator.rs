//! The belief-propagator extension point: how a belief is pushed one prediction step forward
//! and how expected values are taken over it.

use dirac_mixture::Vector;

use crate::Result;

/// What one [`Propagator::propagate`] (or [`Propagator::root`]) call did, for the search's
/// statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepReport {
    /// Number of density reductions performed (0 or 1 for the propagators of this crate).
    pub reductions: u64,
}

/// A belief representation with its prediction step, used by the tree search.
///
/// The search keeps one belief per tree node at depth `0 ..= H` (depth 0 = the current state)
/// and asks the propagator for the belief after one more input. Implementations must be
/// **pure functions of their arguments** (and of the propagator's configuration and seed):
/// the same `(depth, belief, input)` must give the same child bit for bit, whatever was
/// propagated before. That is what makes branch and bound return exactly the brute-force
/// optimum, and the parallel search exactly the sequential one.
///
/// Buffers: `out` is a belief the search owns and reuses across nodes; implementations should
/// overwrite it in place (reusing its allocations) rather than allocate.
pub trait Propagator<const N: usize> {
    /// The control input type (the model's input type).
    type Input;
    /// What the caller hands in as the current belief (e.g. a Dirac mixture, a Gaussian, a
    /// point estimate).
    type Prior: ?Sized;
    /// The belief stored at a tree node.
    type Belief: Clone;

    /// Checks that this propagator can plan over `horizon` steps (e.g. that a component
    /// schedule is long enough).
    ///
    /// # Errors
    /// Implementation-specific, e.g. [`Error::ScheduleTooShort`](crate::Error::ScheduleTooShort).
    fn check_horizon(&self, horizon: usize) -> Result<()>;

    /// Converts the caller's prior into the depth-0 belief of a search over `horizon` steps
    /// (e.g. reducing a large particle set to the schedule's first size).
    ///
    /// # Errors
    /// Implementation-specific (invalid prior, failed reduction, ...).
    fn root(&mut self, prior: &Self::Prior, horizon: usize) -> Result<(Self::Belief, StepReport)>;

    /// Writes into `out` the belief at depth `depth + 1` reached from `belief` (at `depth`) by
    /// applying `input`.
    ///
    /// # Errors
    /// Implementation-specific (non-finite model output, failed reduction, ...).
    fn propagate(
        &mut self,
        depth: usize,
        belief: &Self::Belief,
        input: &Self::Input,
        out: &mut Self::Belief,
    ) -> Result<StepReport>;

    /// Called once on a node's belief before its children are propagated (never on nodes at
    /// depth `H`, nor on nodes the bound cuts off): finishes work needed only to propagate
    /// further, such as reducing a Dirac-mixture prediction, so that nodes which are only
    /// evaluated do not pay for it. [`propagate`](Self::propagate) may require it. Default:
    /// nothing to do.
    ///
    /// # Errors
    /// Implementation-specific (failed reduction, ...).
    fn prepare_expansion(&mut self, depth: usize, belief: &mut Self::Belief) -> Result<StepReport> {
        let _ = (depth, belief);
        Ok(StepReport::default())
    }

    /// The expected value `E{f(x)}` of `f` under `belief` (a node at depth `depth`).
    fn expectation<F: FnMut(&Vector<N>) -> f64>(&self, depth: usize, belief: &Self::Belief, f: F) -> f64;

    /// The expected values of several functions at once: `f(x, values)` writes the
    /// `out.len()` function values at `x`, and `out[k]` receives the expectation of the `k`-th,
    /// equal bit for bit to [`expectation`](Self::expectation) of that function alone. The
    /// search takes a node's expected stage values for all inputs with one call.
    ///
    /// The default evaluates `f` once per component through `expectation` (which must visit
    /// the components in the same order every time, as a pure function of the belief does)
    /// and then sums every function with `expectation`; it allocates, so the propagators of
    /// this crate override it with one pass.
    fn expectations<F: FnMut(&Vector<N>, &mut [f64])>(
        &self,
        depth: usize,
        belief: &Self::Belief,
        mut f: F,
        out: &mut [f64],
    ) {
        let k = out.len();
        let mut values = vec![0.0; k];
        let mut per_component = Vec::new();
        self.expectation(depth, belief, |x| {
            f(x, &mut values);
            per_component.extend_from_slice(&values);
            0.0
        });
        for (j, o) in out.iter_mut().enumerate() {
            let mut i = 0;
            *o = self.expectation(depth, belief, |_| {
                let v = per_component.get(i * k + j).copied().unwrap_or(f64::NAN);
                i += 1;
                v
            });
        }
    }

    /// The expected value of a function evaluated on all of the belief's states at once:
    /// `f(xs, values)` writes the value of every state of `xs` into `values` (same length), and
    /// the result equals [`expectation`](Self::expectation) of the same values bit for bit. The
    /// search uses it for value functions that
    /// [prefer batches](crate::ValueFunction::prefers_batches).
    ///
    /// The default collects the states with one `expectation` pass (which must visit them in
    /// the same order every time, as a pure function of the belief does), calls `f` once, and
    /// sums the values with a second pass.
    fn expectation_batch<F: FnMut(&[Vector<N>], &mut [f64])>(
        &self,
        depth: usize,
        belief: &Self::Belief,
        mut f: F,
    ) -> f64 {
        let mut states = Vec::new();
        self.expectation(depth, belief, |x| {
            states.push(*x);
            0.0
        });
        let mut values = vec![f64::NAN; states.len()];
        f(&states, &mut values);
        let mut i = 0;
        self.expectation(depth, belief, |_| {
            let v = values.get(i).copied().unwrap_or(f64::NAN);
            i += 1;
            v
        })
    }

    /// Calls `f` with the belief's states and their weights (summing to 1), in the order
    /// [`expectation`](Self::expectation) visits them: what a leaf that values the whole belief
    /// needs ([`ValueFunction::terminal_value_of_belief`](crate::ValueFunction::terminal_value_of_belief)).
    /// The default collects them with `1 + n` passes of `expectation` (a state's weight is the
    /// expectation of its indicator, which must be visited in the same order every time, as a
    /// pure function of the belief does); the propagators of this crate override it with one.
    fn weighted_states<R, F: FnOnce(&[Vector<N>], &[f64]) -> R>(
        &self,
        depth: usize,
        belief: &Self::Belief,
        f: F,
    ) -> R {
        let mut states = Vec::new();
        self.expectation(depth, belief, |x| {
            states.push(*x);
            0.0
        });
        let weights: Vec<f64> = (0..states.len())
            .map(|k| {
                let mut i = 0;
                self.expectation(depth, belief, |_| {
                    i += 1;
                    if i - 1 == k { 1.0 } else { 0.0 }
                })
            })
            .collect();
        f(&states, &weights)
    }

    /// The node's belief as a single state from which every later prediction is deterministic
    /// (the model with its noise at the mean), if it is one, once the node has been prepared for
    /// expansion: lets the search use
    /// [`ValueFunction::point_value_to_go_bound`](crate::ValueFunction::point_value_to_go_bound).
    /// Default: `None`.
    fn deterministic_point(&self, depth: usize, belief: &Self::Belief) -> Option<Vector<N>> {
        let _ = (depth, belief);
        None
    }

    /// Reseeds the propagator's planner random stream (called once per decision by controllers
    /// that need reproducible Monte-Carlo evaluation). Default: nothing to seed.
    fn reseed(&mut self, seed: u64) {
        let _ = seed;
    }
}
