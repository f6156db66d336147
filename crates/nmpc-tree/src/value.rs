//! The value function the tree search maximises, with the per-stage upper bounds that make
//! branch and bound admissible.

use dirac_mixture::Vector;

/// An application's value function `g` (a reward; negative values are costs), over states of
/// dimension `N` and inputs of type [`Input`](Self::Input).
///
/// # Convention (exactly the paper's objective)
/// For a belief about the current state `x_0` (prediction step 0 = now) and an input sequence
/// `u_0 .. u_{H-1}`, the search maximises
///
/// ```text
/// E{ terminal_value(x_H) + sum_{i=0}^{H-1} stage_value(i, x_i, u_i) }
/// ```
///
/// where `x_{i+1} = a(x_i, u_i, w_i)`. So `stage_value(i, x, u)` is evaluated at the state
/// **before** input `u` is applied at step `i` (`x_0` is the current belief, the same for every
/// candidate sequence), and the state reached after the last input is charged by
/// [`terminal_value`](Self::terminal_value) alone. Every predicted state `x_1 .. x_H` is thus
/// evaluated exactly once: `x_1 .. x_{H-1}` through `stage_value` at steps `1 .. H-1`, `x_H`
/// through `terminal_value`.
///
/// **State-only values** (like the walking robot's, where a pose inside an obstacle is worth
/// -4): return the same function of the state from both methods, i.e.
/// `stage_value(i, x, u) == terminal_value(x)` for every `u`. Then a predicted state inside an
/// obstacle is penalised wherever it appears on the predicted path, including the last one;
/// the charge on `x_0` is a constant offset common to all sequences and does not change the
/// decision (it is still included in the reported value, so the value is the paper's
/// objective). Such values should also override
/// [`stage_value_is_state_only`](Self::stage_value_is_state_only) to return `true`, which saves
/// one expectation per input at every node.
///
/// # Bounds (admissibility of branch and bound)
/// [`stage_upper_bound`](Self::stage_upper_bound) and
/// [`terminal_upper_bound`](Self::terminal_upper_bound) must be upper bounds over **all**
/// states and inputs; the search prunes a subtree when `accumulated value + remaining upper
/// bounds` cannot beat the best sequence found so far. A bound that is too large only costs
/// pruning; one that is too small would prune the optimum, so the search checks every expected
/// stage/terminal value it computes against its bound and reports
/// [`Error::UpperBoundViolated`](crate::Error::UpperBoundViolated) instead of returning a plan
/// that may be wrong.
///
/// # Example
/// ```
/// use nmpc_tree::{ValueFunction, Vector};
///
/// /// Reward progress in x, charge distance from the line y = 0; -4 inside the disc |p - (5,0)| < 1.
/// struct Corridor;
/// impl Corridor {
///     fn pose_value(x: &Vector<2>) -> f64 {
///         let d = (x - Vector::<2>::new(5.0, 0.0)).norm();
///         if d < 1.0 { -4.0 } else { -0.1 - 0.01 * x[1].abs() }
///     }
/// }
/// impl ValueFunction<2> for Corridor {
///     type Input = f64; // a heading change
///     fn stage_value(&self, _step: usize, x: &Vector<2>, _u: &f64) -> f64 { Self::pose_value(x) }
///     fn stage_upper_bound(&self, _step: usize) -> f64 { -0.1 }
///     fn terminal_value(&self, x: &Vector<2>) -> f64 { Self::pose_value(x) }
///     fn terminal_upper_bound(&self) -> f64 { -0.1 }
/// }
/// let g = Corridor;
/// assert_eq!(g.stage_value(3, &Vector::<2>::new(5.0, 0.5), &0.0), -4.0);
/// assert!(g.terminal_value(&Vector::<2>::new(0.0, 0.0)) <= g.terminal_upper_bound());
/// ```
pub trait ValueFunction<const N: usize> {
    /// The input type (the same as the propagator's / model's input).
    type Input;

    /// `g_i(x_i, u_i)`: the value of being in state `x` at prediction step `step` (0 = now)
    /// and applying `u` there. Must be finite and at most
    /// [`stage_upper_bound(step)`](Self::stage_upper_bound).
    fn stage_value(&self, step: usize, x: &Vector<N>, u: &Self::Input) -> f64;

    /// [`stage_value`](Self::stage_value) of one state for every input of `inputs`, into `out`
    /// (`out.len() == inputs.len()`): the search asks for all inputs of a node at once, so a
    /// value function whose inputs share work (the robot's path projection of the state, with
    /// only the motion-segment test depending on the input) can do it once. Must equal
    /// `stage_value(step, x, u)` for every input bit for bit. Default: one `stage_value` per
    /// input.
    fn stage_values(&self, step: usize, x: &Vector<N>, inputs: &[Self::Input], out: &mut [f64]) {
        for (o, u) in out.iter_mut().zip(inputs) {
            *o = self.stage_value(step, x, u);
        }
    }

    /// An upper bound of [`stage_value(step, ., .)`](Self::stage_value) over all states and
    /// inputs (for the robot: the motion cost -0.1, since every other term is <= 0).
    fn stage_upper_bound(&self, step: usize) -> f64;

    /// `g_{k+H}(x_{k+H})`: the value of the state reached after the last input of the horizon.
    /// Must be finite and at most [`terminal_upper_bound`](Self::terminal_upper_bound).
    fn terminal_value(&self, x: &Vector<N>) -> f64;

    /// An upper bound of [`terminal_value`](Self::terminal_value) over all states.
    fn terminal_upper_bound(&self) -> f64;

    /// Whether [`stage_value`](Self::stage_value) ignores its input argument (a state-only
    /// value such as the robot's). Returning `true` lets the search take one expectation per
    /// node instead of one per input (it then evaluates with the first input of the set).
    /// Default: `false`.
    fn stage_value_is_state_only(&self) -> bool {
        false
    }

    /// Whether the batch methods ([`stage_values_batch`](Self::stage_values_batch),
    /// [`terminal_values`](Self::terminal_values)) are cheaper than one call per state, so the
    /// search evaluates a node's whole belief in one call per input (a value function written in
    /// Python over numpy arrays). Default `false`: per state, as the built-in values prefer.
    fn prefers_batches(&self) -> bool {
        false
    }

    /// [`stage_value(step, x, u)`](Self::stage_value) for every state `x` of `xs`, into `out`
    /// (`out.len() == xs.len()`). Must give the values `stage_value` gives. Default: one
    /// `stage_value` per state.
    fn stage_values_batch(&self, step: usize, xs: &[Vector<N>], u: &Self::Input, out: &mut [f64]) {
        for (o, x) in out.iter_mut().zip(xs) {
            *o = self.stage_value(step, x, u);
        }
    }

    /// [`terminal_value`](Self::terminal_value) of every state of `xs`, into `out`
    /// (`out.len() == xs.len()`). Must give the values `terminal_value` gives. Default: one
    /// `terminal_value` per state.
    fn terminal_values(&self, xs: &[Vector<N>], out: &mut [f64]) {
        for (o, x) in out.iter_mut().zip(xs) {
            *o = self.terminal_value(x);
        }
    }

    /// An upper bound on the value still to come from depth `depth` of a search over `horizon`
    /// steps, `sum_{i=depth}^{horizon-1} stage_value(i, x_i, u_i) + terminal_value(x_horizon)`,
    /// over **every** state and input sequence, where it is tighter than the sum of the
    /// per-stage bounds: for a reward that can be collected only once (a goal that ends the
    /// episode), the sum of per-stage bounds counts it at every step. The search uses the
    /// smaller of the two. `None` (default): the sum of the per-stage bounds.
    ///
    /// It must be admissible: a bound that is too small prunes the optimum, and the search
    /// cannot tell (it checks expected stage and terminal values against their own bounds only).
    fn value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        let _ = (depth, horizon);
        None
    }

    /// An estimate of the best value still to come from state `x` reached at depth `depth`,
    /// `sum_{i >= depth} stage_value(i, x_i, u_i)` under a good policy, discounted as the stage
    /// values are (from the root): for a POMDP, typically the value of the *fully observed*
    /// problem from `x` (the state known from then on; POMCPOW.jl's `FOValue`, QMDP's values).
    /// The POMCPOW baseline's [`Rollout::Value`](crate::pomcpow::Rollout::Value) uses it as the
    /// leaf estimate; the tree searches use it at their leaves with
    /// [`Leaf::Estimate`](crate::leaf::Leaf::Estimate) (default: their tail ends in
    /// [`terminal_value`](Self::terminal_value)). Must be finite where given, and 0 at
    /// terminal states. `None` (default):
    /// no estimate.
    fn value_to_go_estimate(&self, depth: usize, x: &Vector<N>) -> Option<f64> {
        let _ = (depth, x);
        None
    }

    /// An estimate of the best value still to come from a *belief* reached at depth `depth`:
    /// the states `xs` with weights `weights` (positive, summing to 1, none of them terminal),
    /// discounted as the stage values are. Where [`value_to_go_estimate`](Self::value_to_go_estimate)
    /// values each state as if it were known from then on (so an uncertain belief is worth the
    /// mean of its states' values, whatever it does not know), a belief estimate can charge
    /// for what is not known: for a POMDP, e.g. the value of the best of a few simple policies
    /// that act on the belief as it is (commit now, or go and look first). The tree searches
    /// use it at their leaves with [`Leaf::Belief`](crate::leaf::Leaf::Belief); it must be
    /// finite and within [`estimated_value_to_go_upper_bound`](Self::estimated_value_to_go_upper_bound)
    /// at the horizon. `None` (default): no belief estimate, and the leaf is the expectation
    /// of `value_to_go_estimate` (as with [`Leaf::Estimate`](crate::leaf::Leaf::Estimate)).
    fn belief_value_to_go_estimate(&self, depth: usize, xs: &[Vector<N>], weights: &[f64]) -> Option<f64> {
        let _ = (depth, xs, weights);
        None
    }

    /// Whether the leaf value of a belief is [`terminal_value_of_belief`](Self::terminal_value_of_belief)
    /// rather than the expectation of [`terminal_value`](Self::terminal_value) over its
    /// states: the searches' leaf wrapper for [`Leaf::Belief`](crate::leaf::Leaf::Belief) says
    /// so. Default: `false`.
    fn values_whole_beliefs(&self) -> bool {
        false
    }

    /// The leaf value of a whole belief (states `xs`, weights `weights` summing to 1), where
    /// [`values_whole_beliefs`](Self::values_whole_beliefs) is `true`; `None` (default) for the
    /// expectation of [`terminal_value`](Self::terminal_value).
    fn terminal_value_of_belief(&self, xs: &[Vector<N>], weights: &[f64]) -> Option<f64> {
        let _ = (xs, weights);
        None
    }

    /// An upper bound on the value still to come from depth `depth` of a search over `horizon`
    /// steps whose leaf is the estimate ([`Leaf::Estimate`](crate::leaf::Leaf::Estimate)):
    /// `sum_{i=depth}^{horizon-1} stage_value(i, x_i, u_i) + value_to_go_estimate(horizon, x_horizon)`
    /// over **every** state and input sequence; at `depth == horizon`, a bound on the estimate
    /// alone. A search with the estimate as its leaf needs it at the horizon (and refuses to run
    /// without it); at the other depths it uses the smaller of it and the per-stage sum. For a
    /// POMDP whose estimate is the fully observed value, the bound on the value from `depth` on
    /// (the best reward that can still be collected, discounted to `depth`) usually serves at
    /// every depth. `None` (default): no bound, no estimate at the leaves.
    ///
    /// It must be admissible; the search checks every expected leaf value against the bound at
    /// the horizon and reports [`Error::UpperBoundViolated`](crate::Error::UpperBoundViolated).
    fn estimated_value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        let _ = (depth, horizon);
        None
    }

    /// Whether some states are terminal ([`is_terminal`](Self::is_terminal)), so the search
    /// checks for them. Default: `false`.
    fn may_terminate(&self) -> bool {
        false
    }

    /// Whether `x` is a terminal (absorbing) state: the episode has ended, the model keeps the
    /// state where it is, and every later stage value and the terminal value are 0 there
    /// (that is the contract; the search does not check it). The search does not expand a node
    /// whose whole belief is terminal: every continuation is worth the same, and it takes the
    /// one of lowest input indices, as the exhaustive search would. Only asked when
    /// [`may_terminate`](Self::may_terminate) is `true`. Default: `false`.
    fn is_terminal(&self, x: &Vector<N>) -> bool {
        let _ = x;
        false
    }

    /// A state-dependent bound: an upper bound on the value still to come below a node whose
    /// belief is the single state `x` at depth `depth`, from which every later prediction is
    /// deterministic (see [`Propagator::deterministic_point`](crate::Propagator::deterministic_point)),
    /// i.e. on `sum_{i=depth+1}^{horizon-1} stage_value(i, x_i, u_i) + terminal_value(x_horizon)`
    /// over every input sequence, `x_{depth+j}` being reached from `x` in `j` deterministic
    /// steps. It is used instead of the per-stage bounds where it is smaller. `None` (default):
    /// no such bound.
    ///
    /// It must be admissible; the search checks every leaf below a node so bounded against
    /// the bound and reports [`Error::UpperBoundViolated`](crate::Error::UpperBoundViolated)
    /// otherwise.
    fn point_value_to_go_bound(&self, depth: usize, horizon: usize, x: &Vector<N>) -> Option<f64> {
        let _ = (depth, horizon, x);
        None
    }
}
