//! A search rooted at a node of a larger tree: the propagator and the value function seen from
//! a later depth.

use dirac_mixture::Vector;

use crate::{Error, Propagator, Result, StepReport, ValueFunction};

/// A propagator seen `by` depths deeper: a subtree searched as a tree of its own whose prior
/// is a node's belief (the open-loop subtrees below the branching depths, the root subtrees of
/// an explanation).
pub(crate) struct Shifted<'a, P> {
    pub(crate) inner: &'a mut P,
    pub(crate) by: usize,
}

impl<const N: usize, P: Propagator<N>> Propagator<N> for Shifted<'_, P> {
    type Input = P::Input;
    type Prior = P::Belief;
    type Belief = P::Belief;

    fn check_horizon(&self, horizon: usize) -> Result<()> {
        self.inner.check_horizon(horizon + self.by)
    }

    fn root(&mut self, prior: &P::Belief, _horizon: usize) -> Result<(P::Belief, StepReport)> {
        Ok((prior.clone(), StepReport::default()))
    }

    fn propagate(
        &mut self,
        depth: usize,
        belief: &P::Belief,
        input: &P::Input,
        out: &mut P::Belief,
    ) -> Result<StepReport> {
        self.inner.propagate(depth + self.by, belief, input, out)
    }

    fn prepare_expansion(&mut self, depth: usize, belief: &mut P::Belief) -> Result<StepReport> {
        self.inner.prepare_expansion(depth + self.by, belief)
    }

    fn expectation<F: FnMut(&Vector<N>) -> f64>(&self, depth: usize, belief: &P::Belief, f: F) -> f64 {
        self.inner.expectation(depth + self.by, belief, f)
    }

    fn expectations<F: FnMut(&Vector<N>, &mut [f64])>(
        &self,
        depth: usize,
        belief: &P::Belief,
        f: F,
        out: &mut [f64],
    ) {
        self.inner.expectations(depth + self.by, belief, f, out);
    }

    fn expectation_batch<F: FnMut(&[Vector<N>], &mut [f64])>(
        &self,
        depth: usize,
        belief: &P::Belief,
        f: F,
    ) -> f64 {
        self.inner.expectation_batch(depth + self.by, belief, f)
    }

    fn deterministic_point(&self, depth: usize, belief: &P::Belief) -> Option<Vector<N>> {
        self.inner.deterministic_point(depth + self.by, belief)
    }

    fn weighted_states<T, F: FnOnce(&[Vector<N>], &[f64]) -> T>(
        &self,
        depth: usize,
        belief: &P::Belief,
        f: F,
    ) -> T {
        self.inner.weighted_states(depth + self.by, belief, f)
    }
}

/// A value function seen `by` depths deeper (see [`Shifted`]).
pub(crate) struct ShiftedValue<'a, V> {
    pub(crate) inner: &'a V,
    pub(crate) by: usize,
}

impl<const N: usize, V: ValueFunction<N>> ValueFunction<N> for ShiftedValue<'_, V> {
    type Input = V::Input;

    fn stage_value(&self, step: usize, x: &Vector<N>, u: &V::Input) -> f64 {
        self.inner.stage_value(step + self.by, x, u)
    }

    fn stage_values(&self, step: usize, x: &Vector<N>, inputs: &[V::Input], out: &mut [f64]) {
        self.inner.stage_values(step + self.by, x, inputs, out);
    }

    fn stage_upper_bound(&self, step: usize) -> f64 {
        self.inner.stage_upper_bound(step + self.by)
    }

    fn terminal_value(&self, x: &Vector<N>) -> f64 {
        self.inner.terminal_value(x)
    }

    fn terminal_upper_bound(&self) -> f64 {
        self.inner.terminal_upper_bound()
    }

    fn stage_value_is_state_only(&self) -> bool {
        self.inner.stage_value_is_state_only()
    }

    fn prefers_batches(&self) -> bool {
        self.inner.prefers_batches()
    }

    fn stage_values_batch(&self, step: usize, xs: &[Vector<N>], u: &V::Input, out: &mut [f64]) {
        self.inner.stage_values_batch(step + self.by, xs, u, out);
    }

    fn terminal_values(&self, xs: &[Vector<N>], out: &mut [f64]) {
        self.inner.terminal_values(xs, out);
    }

    fn point_value_to_go_bound(&self, depth: usize, horizon: usize, x: &Vector<N>) -> Option<f64> {
        self.inner.point_value_to_go_bound(depth + self.by, horizon + self.by, x)
    }

    fn value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        self.inner.value_to_go_upper_bound(depth + self.by, horizon + self.by)
    }

    fn value_to_go_estimate(&self, depth: usize, x: &Vector<N>) -> Option<f64> {
        self.inner.value_to_go_estimate(depth + self.by, x)
    }

    fn estimated_value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        self.inner.estimated_value_to_go_upper_bound(depth + self.by, horizon + self.by)
    }

    fn belief_value_to_go_estimate(&self, depth: usize, xs: &[Vector<N>], weights: &[f64]) -> Option<f64> {
        self.inner.belief_value_to_go_estimate(depth + self.by, xs, weights)
    }

    fn values_whole_beliefs(&self) -> bool {
        self.inner.values_whole_beliefs()
    }

    fn terminal_value_of_belief(&self, xs: &[Vector<N>], weights: &[f64]) -> Option<f64> {
        self.inner.terminal_value_of_belief(xs, weights)
    }

    fn may_terminate(&self) -> bool {
        self.inner.may_terminate()
    }

    fn is_terminal(&self, x: &Vector<N>) -> bool {
        self.inner.is_terminal(x)
    }
}

/// An error of a search rooted `by` depths deep, with its steps counted from the whole tree's
/// root (a subtree counts from its own).
pub(crate) fn whole_tree_error(e: Error, by: usize) -> Error {
    match e {
        Error::UpperBoundViolated { step, value, bound } => {
            Error::UpperBoundViolated { step: step + by, value, bound }
        }
        Error::NonFiniteValue { what, step } => Error::NonFiniteValue { what, step: step + by },
        other => other,
    }
}
