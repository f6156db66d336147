//! Depth-first branch and bound over input sequences, and the brute-force reference search.
//!
//! [`TreeSearch`] is what every planner of this crate runs at a decision; use it directly to
//! plan from a belief you hold yourself, with any [`Propagator`]: children ordered by a
//! one-step look-ahead, an admissible bound from the value function's per-stage upper bounds,
//! deterministic tie-breaking (lower input index wins), reusable node buffers, an optional
//! warm start from the previous shifted plan, anytime budgets, and (feature `parallel`) rayon
//! over the root subtrees with identical results. [`brute_force`] is the reference with the
//! same interface.
//!
//! ```
//! use nmpc_tree::dm_reduce::Reducer;
//! use nmpc_tree::estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
//! use nmpc_tree::{ComponentSchedule, DiracMixture, DiracMixturePropagator, SearchOptions, TreeSearch, ValueFunction};
//!
//! /// A unicycle: state (x, y, heading), input (step, turn).
//! struct Unicycle;
//! impl DeterministicTransition<3> for Unicycle {
//!     type Input = [f64; 2];
//!     fn apply(&self, x: &Vector<3>, u: &[f64; 2]) -> Vector<3> {
//!         let h = x[2] + u[1];
//!         Vector::<3>::new(x[0] + u[0] * h.cos(), x[1] + u[0] * h.sin(), h)
//!     }
//! }
//! /// Follow y = 0; -4 inside the disc of radius 0.3 around (1, 0).
//! struct Corridor;
//! impl Corridor {
//!     fn pose(x: &Vector<3>) -> f64 {
//!         if (x[0] - 1.0).hypot(x[1]) < 0.3 { -4.0 } else { -0.1 - 0.05 * x[1].abs() }
//!     }
//! }
//! impl ValueFunction<3> for Corridor {
//!     type Input = [f64; 2];
//!     fn stage_value(&self, _: usize, x: &Vector<3>, _: &[f64; 2]) -> f64 { Self::pose(x) }
//!     fn stage_upper_bound(&self, _: usize) -> f64 { -0.1 }
//!     fn terminal_value(&self, x: &Vector<3>) -> f64 { Self::pose(x) }
//!     fn terminal_upper_bound(&self) -> f64 { -0.1 }
//! }
//!
//! let model = AdditiveNoise::new(Unicycle, Matrix::<3>::identity() * 1e-4)?;
//! // A PDS-style schedule over 4 steps, 5 noise Diracs, the workspace's reducer.
//! let schedule = ComponentSchedule::new(vec![6, 4, 1, 1])?;
//! let mut propagator = DiracMixturePropagator::new(model, Reducer::<3>::default(), schedule, 5)?;
//! let belief = DiracMixture::uniform(
//!     (0..6).map(|j| Vector::<3>::new(0.01 * j as f64, 0.0, 0.0)).collect(),
//! )?;
//! let inputs = [[0.25, 0.0], [0.25, 0.4], [0.25, -0.4]];
//! let mut search = TreeSearch::new(SearchOptions::new(4))?;
//! let plan = search.plan(&mut propagator, &Corridor, &inputs, &belief)?;
//! assert_eq!(plan.inputs.len(), 4);
//! assert!(plan.value > -1.0); // the obstacle straight ahead is avoided
//! let _apply_now = inputs[plan.first_input()];
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::cmp::Ordering;
use std::time::{Duration, Instant};

use crate::leaf::{Leaf, with_leaf};
use crate::{Error, Propagator, Result, ValueFunction};

/// Options of a [`TreeSearch`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct SearchOptions {
    /// Prediction horizon `H` (number of inputs in a plan), at least 1.
    pub horizon: usize,
    /// Start each search with the previous plan shifted by one step (its last input repeated)
    /// as the incumbent. The returned plan is the same as without it; whether it saves time
    /// depends on the problem (the rollout costs `H` propagations and their reductions, which
    /// the search does not reuse; on the project's walker-like bench it did not pay).
    #[cfg_attr(feature = "serde", serde(default))]
    pub warm_start: bool,
    /// Anytime budget, deterministic: expand about this many nodes
    /// ([`SearchStats::nodes_expanded`]) and return the best sequence found
    /// ([`Plan::complete`] is then `false`). The budget is shared out over the root's children
    /// (each an equal part of what is left), and every root child's first descent (the greedy
    /// continuation along the look-ahead order) is completed whatever the budget, so every
    /// first input is compared and a plan always exists; the minimum cost is about
    /// `|U| (H - 1) + 1` expansions, and `|U|` times the exact search's cost is always enough
    /// for the exact plan. Same problem, same budget: the same plan. `None`: no limit.
    #[cfg_attr(feature = "serde", serde(default))]
    pub max_expansions: Option<u64>,
    /// Anytime budget in real time: stop branching once this much wall-clock time has passed
    /// since the search began (as [`max_expansions`](Self::max_expansions); the plan then
    /// depends on the machine's speed). `None`: no deadline.
    #[cfg_attr(feature = "serde", serde(default, with = "duration_ms"))]
    pub deadline: Option<Duration>,
    /// What the leaves are worth: the value function's terminal value (the default, the
    /// paper's objective) or its value-to-go estimate at the horizon ([`Leaf`],
    /// [`crate::leaf`]).
    #[cfg_attr(feature = "serde", serde(default))]
    pub leaf: Leaf,
}

impl SearchOptions {
    /// Options for horizon `horizon`, warm start off, no budget (the exact search).
    pub fn new(horizon: usize) -> Self {
        Self { horizon, warm_start: false, max_expansions: None, deadline: None, leaf: Leaf::Terminal }
    }
}

/// `Option<Duration>` as milliseconds (a float) in configuration files.
#[cfg(feature = "serde")]
mod duration_ms {
    use std::time::Duration;

    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(d: &Option<Duration>, s: S) -> Result<S::Ok, S::Error> {
        d.map(|d| d.as_secs_f64() * 1e3).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Duration>, D::Error> {
        match Option::<f64>::deserialize(d)? {
            None => Ok(None),
            Some(ms) if (0.0..1e12).contains(&ms) => Ok(Some(Duration::from_secs_f64(ms / 1e3))),
            Some(ms) => Err(serde::de::Error::custom(format!(
                "deadline {ms} ms is not a duration (a finite number of milliseconds >= 0)"
            ))),
        }
    }
}

/// Work done by one search.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SearchStats {
    /// Nodes whose children were generated (the root included).
    pub nodes_expanded: u64,
    /// Subtrees cut off by the bound (each counted at its root, before or after propagating
    /// it).
    pub nodes_pruned: u64,
    /// Complete sequences whose value was evaluated (the warm-start rollout included).
    pub leaves_evaluated: u64,
    /// Calls to [`Propagator::propagate`].
    pub propagations: u64,
    /// Density reductions performed by the propagator (root conversion included).
    pub reductions: u64,
}

impl SearchStats {
    #[cfg(feature = "parallel")]
    fn add(&mut self, other: &SearchStats) {
        self.nodes_expanded += other.nodes_expanded;
        self.nodes_pruned += other.nodes_pruned;
        self.leaves_evaluated += other.leaves_evaluated;
        self.propagations += other.propagations;
        self.reductions += other.reductions;
    }
}

/// The result of a search: the best input sequence (as indices into the input set), its
/// expected value and the search statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Indices into the input set of the best sequence `u_0 .. u_{H-1}`; among sequences of
    /// exactly equal value the lexicographically smallest (lower input index wins).
    pub inputs: Vec<usize>,
    /// Its expected value `E{ g_H(x_H) + sum_i g_i(x_i, u_i) }` under the propagator.
    pub value: f64,
    /// Work done.
    pub stats: SearchStats,
    /// Whether the search ran to the end, so the plan is the exact optimum; `false` when an
    /// anytime budget ([`SearchOptions::max_expansions`], [`SearchOptions::deadline`]) stopped
    /// it and the plan is the best sequence found by then.
    pub complete: bool,
}

impl Plan {
    /// Index of the input to apply now (the first of the sequence).
    pub fn first_input(&self) -> usize {
        self.inputs.first().copied().unwrap_or(0)
    }
}

/// Hooks into a search, for tests and diagnostics (observers instead of printing).
pub trait SearchObserver {
    /// A subtree with input prefix `prefix` was pruned: its value cannot exceed `bound`, and
    /// the incumbent was worth `incumbent`.
    fn on_prune(&mut self, prefix: &[usize], bound: f64, incumbent: f64) {
        let _ = (prefix, bound, incumbent);
    }
    /// The complete sequence `sequence` was evaluated with value `value`.
    fn on_leaf(&mut self, sequence: &[usize], value: f64) {
        let _ = (sequence, value);
    }
}

/// The observer that observes nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl SearchObserver for NoObserver {}

/// Per-stage upper bounds of a value function and their suffix sums.
#[derive(Debug, Clone)]
pub(crate) struct Bounds {
    stage: Vec<f64>,
    terminal: f64,
    /// `rest[k] = sum_{i=k}^{H-1} stage[i] + terminal`, for `k = 0 ..= H`.
    pub(crate) rest: Vec<f64>,
    /// Sum of the bounds' magnitudes: the scale of rounding errors in accumulated values.
    scale: f64,
}

impl Bounds {
    pub(crate) fn new<const N: usize, V: ValueFunction<N>>(value: &V, horizon: usize) -> Result<Self> {
        let stage: Vec<f64> = (0..horizon).map(|i| value.stage_upper_bound(i)).collect();
        if let Some(step) = stage.iter().position(|b| !b.is_finite()) {
            return Err(Error::NonFiniteValue { what: "stage upper bound", step });
        }
        let terminal = value.terminal_upper_bound();
        if !terminal.is_finite() {
            return Err(Error::NonFiniteValue { what: "terminal upper bound", step: horizon });
        }
        let mut rest = vec![terminal; horizon + 1];
        for k in (0..horizon).rev() {
            rest[k] = rest[k + 1] + stage[k];
        }
        for (k, r) in rest.iter_mut().enumerate() {
            match value.value_to_go_upper_bound(k, horizon) {
                Some(b) if !b.is_finite() => {
                    return Err(Error::NonFiniteValue { what: "value-to-go upper bound", step: k });
                }
                Some(b) => *r = r.min(b),
                None => {}
            }
        }
        let scale = stage.iter().map(|b| b.abs()).sum::<f64>() + terminal.abs();
        Ok(Self { stage, terminal, rest, scale })
    }

    /// Tolerance of an expectation against its bound: a weighted mean of values `<= b` is
    /// `<= b` up to rounding.
    fn tolerance(bound: f64) -> f64 {
        1e-9 * (1.0 + bound.abs())
    }

    /// Whether a subtree whose value cannot exceed `bound` can be cut off: it must be strictly
    /// worse than the incumbent by more than the rounding error of the accumulated sums, so a
    /// subtree that could tie (and win the tie-break) is always explored.
    pub(crate) fn prunable(&self, bound: f64, incumbent: f64) -> bool {
        bound + 1e-8 * (1.0 + self.scale + bound.abs()) < incumbent
    }
}

/// `E{g_depth(x, u)}` over `belief`, unchecked: per state, or in one call for a value function
/// that prefers batches.
pub(crate) fn expected_stage_value<const N: usize, P, V>(
    propagator: &P,
    value: &V,
    depth: usize,
    belief: &P::Belief,
    input: &P::Input,
) -> f64
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
{
    if value.prefers_batches() {
        propagator.expectation_batch(depth, belief, |xs, out| value.stage_values_batch(depth, xs, input, out))
    } else {
        propagator.expectation(depth, belief, |x| value.stage_value(depth, x, input))
    }
}

/// `E{g_H(x)}` over `belief`, unchecked: per state, or in one call for a value function that
/// prefers batches.
pub(crate) fn expected_terminal_value<const N: usize, P, V>(
    propagator: &P,
    value: &V,
    depth: usize,
    belief: &P::Belief,
) -> f64
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
{
    if value.values_whole_beliefs() {
        // A leaf that values the belief as a whole (`Leaf::Belief`); NaN is reported as a
        // non-finite leaf value by the caller.
        propagator.weighted_states(depth, belief, |xs, ws| {
            value.terminal_value_of_belief(xs, ws).unwrap_or(f64::NAN)
        })
    } else if value.prefers_batches() {
        propagator.expectation_batch(depth, belief, |xs, out| value.terminal_values(xs, out))
    } else {
        propagator.expectation(depth, belief, |x| value.terminal_value(x))
    }
}

/// `E{g_depth(x, u)}` over `belief`, checked against the declared bound.
pub(crate) fn stage_expectation<const N: usize, P, V>(
    propagator: &P,
    value: &V,
    bounds: &Bounds,
    depth: usize,
    belief: &P::Belief,
    input: &P::Input,
) -> Result<f64>
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
{
    let e = expected_stage_value(propagator, value, depth, belief, input);
    if !e.is_finite() {
        return Err(Error::NonFiniteValue { what: "expected stage value", step: depth });
    }
    let bound = bounds.stage[depth];
    if e > bound + Bounds::tolerance(bound) {
        return Err(Error::UpperBoundViolated { step: depth, value: e, bound });
    }
    Ok(e)
}

/// `E{g_H(x)}` over `belief`, checked against the declared bound.
pub(crate) fn terminal_expectation<const N: usize, P, V>(
    propagator: &P,
    value: &V,
    bounds: &Bounds,
    depth: usize,
    belief: &P::Belief,
) -> Result<f64>
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
{
    let e = expected_terminal_value(propagator, value, depth, belief);
    if !e.is_finite() {
        return Err(Error::NonFiniteValue { what: "expected terminal value", step: depth });
    }
    if e > bounds.terminal + Bounds::tolerance(bounds.terminal) {
        return Err(Error::UpperBoundViolated { step: depth, value: e, bound: bounds.terminal });
    }
    Ok(e)
}

pub(crate) fn edge_values<const N: usize, P, V>(
    propagator: &P,
    value: &V,
    bounds: &Bounds,
    depth: usize,
    belief: &P::Belief,
    inputs: &[P::Input],
    out: &mut [f64],
) -> Result<()>
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
{
    if value.stage_value_is_state_only() {
        if let Some(first) = inputs.first() {
            let e = stage_expectation(propagator, value, bounds, depth, belief, first)?;
            out.iter_mut().for_each(|o| *o = e);
        }
        return Ok(());
    }
    if value.prefers_batches() {
        // One call per input, each over the whole belief.
        for (o, input) in out.iter_mut().zip(inputs) {
            *o = expected_stage_value(propagator, value, depth, belief, input);
        }
    } else {
        // All inputs in one pass over the belief (the value function may share work between
        // them); the same sums, checks and errors as one `stage_expectation` per input.
        propagator.expectations(depth, belief, |x, o| value.stage_values(depth, x, inputs, o), out);
    }
    let bound = bounds.stage[depth];
    for &e in out.iter() {
        if !e.is_finite() {
            return Err(Error::NonFiniteValue { what: "expected stage value", step: depth });
        }
        if e > bound + Bounds::tolerance(bound) {
            return Err(Error::UpperBoundViolated { step: depth, value: e, bound });
        }
    }
    Ok(())
}

/// Whether every component of `belief` is a terminal state of `value` (checked only for value
/// functions that [may terminate](ValueFunction::may_terminate)).
pub(crate) fn all_terminal<const N: usize, P, V>(
    propagator: &P,
    value: &V,
    depth: usize,
    belief: &P::Belief,
) -> bool
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
{
    value.may_terminate()
        && propagator.expectation(depth, belief, |x| if value.is_terminal(x) { 0.0 } else { 1.0 }) <= 0.0
}

fn max_of(values: &[f64]) -> f64 {
    values.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// The children of one node, reused from search to search.
#[derive(Debug, Clone)]
struct Level<B> {
    /// Child beliefs, one slot per input.
    children: Vec<B>,
    /// Row `u`: expected stage values of child `u` for every input (children not at depth H).
    child_edges: Vec<f64>,
    /// Child `u`: max of its row, or its expected terminal value at depth H.
    look_ahead: Vec<f64>,
    /// Ordering key of child `u`: edge value plus look-ahead.
    keys: Vec<f64>,
    /// Whether child `u`'s whole belief is terminal (not expanded).
    terminal: Vec<bool>,
    /// Surviving children in search order.
    order: Vec<usize>,
}

impl<B: Clone> Level<B> {
    fn new() -> Self {
        Self {
            children: Vec::new(),
            child_edges: Vec::new(),
            look_ahead: Vec::new(),
            keys: Vec::new(),
            terminal: Vec::new(),
            order: Vec::new(),
        }
    }

    fn prepare(&mut self, template: &B, inputs: usize) {
        self.children.truncate(inputs);
        while self.children.len() < inputs {
            self.children.push(template.clone());
        }
        self.child_edges.resize(inputs * inputs, 0.0);
        self.look_ahead.resize(inputs, 0.0);
        self.keys.resize(inputs, 0.0);
        self.terminal.resize(inputs, false);
        self.order.clear();
    }
}

fn prepare_levels<B: Clone>(levels: &mut Vec<Level<B>>, count: usize, template: &B, inputs: usize) {
    levels.truncate(count);
    while levels.len() < count {
        levels.push(Level::new());
    }
    for level in levels.iter_mut() {
        level.prepare(template, inputs);
    }
}

/// Mutable state of one (sub)search.
struct Context<'a, const N: usize, P: Propagator<N>, V, O> {
    propagator: &'a mut P,
    value: &'a V,
    inputs: &'a [P::Input],
    bounds: &'a Bounds,
    horizon: usize,
    observer: &'a mut O,
    stats: SearchStats,
    best_value: f64,
    best_inputs: Vec<usize>,
    prefix: Vec<usize>,
    budget: Budget,
    /// State-dependent bounds of the nodes on the current path (total bound, depth).
    point_bounds: Vec<(f64, usize)>,
}

/// When a search stops branching: the budget is shared out over the root's children in
/// search order (each gets an equal part of what is left, so what one subtree does not use goes
/// to the next), and every root child's first descent is completed, so every first input is
/// compared on at least its greedy continuation.
#[derive(Debug, Clone, Copy, Default)]
struct Budget {
    max_expansions: Option<u64>,
    deadline: Option<Instant>,
    /// Limits of the current root subtree.
    share: (Option<u64>, Option<Instant>),
    /// Whether the current root subtree has reached a leaf (its first descent is done).
    leaf_in_subtree: bool,
    /// Set once an expansion was refused: the plan is not the exact optimum.
    exhausted: bool,
}

impl Budget {
    fn new(options: &SearchOptions, started: Instant) -> Self {
        let deadline = options.deadline.and_then(|d| started.checked_add(d));
        Budget { max_expansions: options.max_expansions, deadline, ..Budget::default() }
    }

    /// The budget of a subtree searched on its own (the parallel search) whose first descent
    /// is not done yet.
    #[cfg(feature = "parallel")]
    fn subtree(max_expansions: Option<u64>, deadline: Option<Instant>) -> Self {
        Budget { max_expansions, deadline, share: (max_expansions, deadline), ..Budget::default() }
    }

    /// The search enters one of the `remaining` root children still to be searched, after
    /// `expanded` expansions.
    fn enter_root_child(&mut self, expanded: u64, remaining: usize) {
        let k = remaining.max(1) as u64;
        self.leaf_in_subtree = false;
        self.share.0 = self.max_expansions.map(|m| expanded + m.saturating_sub(expanded) / k);
        self.share.1 = self.deadline.map(|d| {
            let now = Instant::now();
            if d > now { now + (d - now) / k as u32 } else { d }
        });
    }

    /// Whether the search may expand one more node after `expanded` expansions.
    fn allows(&mut self, expanded: u64) -> bool {
        if !self.leaf_in_subtree {
            return true;
        }
        let over =
            self.share.0.is_some_and(|m| expanded >= m) || self.share.1.is_some_and(|d| Instant::now() >= d);
        self.exhausted |= over;
        !over
    }
}

impl<const N: usize, P, V, O> Context<'_, N, P, V, O>
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
    O: SearchObserver,
{
    /// Offers the complete sequence in `self.prefix` with value `value` as the incumbent.
    fn consider(&mut self, value: f64) {
        self.stats.leaves_evaluated += 1;
        self.budget.leaf_in_subtree = true;
        self.observer.on_leaf(&self.prefix, value);
        let better = match value.total_cmp(&self.best_value) {
            Ordering::Greater => true,
            Ordering::Equal => self.prefix < self.best_inputs,
            Ordering::Less => false,
        };
        if better {
            self.best_value = value;
            self.best_inputs.clone_from(&self.prefix);
        }
    }

    /// Offers a sequence found elsewhere (a parallel subtree) as the incumbent.
    #[cfg(feature = "parallel")]
    fn offer(&mut self, value: f64, sequence: Vec<usize>) {
        let better = match value.total_cmp(&self.best_value) {
            Ordering::Greater => true,
            Ordering::Equal => sequence < self.best_inputs,
            Ordering::Less => false,
        };
        if better {
            self.best_value = value;
            self.best_inputs = sequence;
        }
    }

    /// Checks a leaf's value against the state-dependent bounds of its ancestors (the
    /// run-time check of [`ValueFunction::point_value_to_go_bound`]'s admissibility).
    fn check_point_bounds(&self, value: f64) -> Result<()> {
        for &(bound, at) in &self.point_bounds {
            if value > bound + 1e-8 * (1.0 + self.bounds.scale + bound.abs()) {
                return Err(Error::UpperBoundViolated { step: at, value, bound });
            }
        }
        Ok(())
    }

    /// Prunes (and records) the subtree at `self.prefix` if `bound` cannot beat the incumbent.
    fn try_prune(&mut self, bound: f64) -> bool {
        if self.bounds.prunable(bound, self.best_value) {
            self.stats.nodes_pruned += 1;
            self.observer.on_prune(&self.prefix, bound, self.best_value);
            true
        } else {
            false
        }
    }

    /// Generates the children of a node at `depth` (belief `belief`, expected stage values
    /// `edges` per input, accumulated value `acc`) into `level`: cuts off those the bound
    /// already excludes, propagates the rest (cheap: expensive work such as a reduction is
    /// deferred to [`Propagator::prepare_expansion`]), evaluates each child's look-ahead (its
    /// expected stage values, or its terminal value at depth `H`) and orders them best first.
    fn generate(
        &mut self,
        level: &mut Level<P::Belief>,
        depth: usize,
        belief: &P::Belief,
        edges: &[f64],
        acc: f64,
    ) -> Result<()> {
        self.stats.nodes_expanded += 1;
        let count = self.inputs.len();
        let leaf_children = depth + 1 == self.horizon;
        level.order.clear();
        for u in 0..count {
            self.prefix.push(u);
            let pruned = self.try_prune(acc + edges[u] + self.bounds.rest[depth + 1]);
            self.prefix.pop();
            if pruned {
                continue;
            }
            let child = &mut level.children[u];
            let report = self.propagator.propagate(depth, belief, &self.inputs[u], child)?;
            self.stats.propagations += 1;
            self.stats.reductions += report.reductions;
            let look = if leaf_children {
                terminal_expectation(&*self.propagator, self.value, self.bounds, depth + 1, child)?
            } else {
                let row = &mut level.child_edges[u * count..(u + 1) * count];
                edge_values(&*self.propagator, self.value, self.bounds, depth + 1, child, self.inputs, row)?;
                max_of(row)
            };
            level.look_ahead[u] = look;
            level.terminal[u] =
                !leaf_children && all_terminal(&*self.propagator, self.value, depth + 1, &level.children[u]);
            level.keys[u] = edges[u] + look;
            level.order.push(u);
        }
        // The sort is stable, so equal keys keep ascending input order.
        let keys = &level.keys;
        level.order.sort_by(|&a, &b| keys[b].total_cmp(&keys[a]));
        Ok(())
    }

    /// Searches the subtrees below a node whose children `generate` has put into `level`.
    fn descend(
        &mut self,
        level: &mut Level<P::Belief>,
        deeper: &mut [Level<P::Belief>],
        depth: usize,
        edges: &[f64],
        acc: f64,
    ) -> Result<()> {
        let count = level.order.len();
        for i in 0..count {
            if depth == 0 {
                self.budget.enter_root_child(self.stats.nodes_expanded, count - i);
            }
            let u = level.order[i];
            self.descend_child(level, deeper, depth, edges, acc, u)?;
        }
        Ok(())
    }

    /// Child `u` (already generated): a leaf is offered as the incumbent; otherwise the bound
    /// is re-checked against the current incumbent, the child is prepared for expansion and
    /// its subtree searched.
    fn descend_child(
        &mut self,
        level: &mut Level<P::Belief>,
        deeper: &mut [Level<P::Belief>],
        depth: usize,
        edges: &[f64],
        acc: f64,
        u: usize,
    ) -> Result<()> {
        let count = self.inputs.len();
        let through = acc + edges[u];
        self.prefix.push(u);
        let result = if depth + 1 == self.horizon {
            let value = through + level.look_ahead[u];
            self.consider(value);
            self.check_point_bounds(value)
        } else if level.terminal[u] {
            // An absorbing belief: every continuation is worth its first stage value (0 from
            // then on); the one of lowest input indices wins the tie, as in the exhaustive search.
            let value = through + level.look_ahead[u];
            let reached = self.prefix.len();
            self.prefix.resize(self.horizon, 0);
            self.consider(value);
            self.prefix.truncate(reached);
            self.check_point_bounds(value)
        } else if self.try_prune(through + level.look_ahead[u] + self.bounds.rest[depth + 2]) {
            Ok(())
        } else if !self.budget.allows(self.stats.nodes_expanded) {
            // Out of this root subtree's budget (its first descent is done): no more expansions
            // here; children already evaluated are still offered as leaves.
            Ok(())
        } else {
            match self.propagator.prepare_expansion(depth + 1, &mut level.children[u]) {
                Ok(report) => {
                    self.stats.reductions += report.reductions;
                    let child = &level.children[u];
                    let point = self.propagator.deterministic_point(depth + 1, child);
                    let to_go =
                        point.and_then(|x| self.value.point_value_to_go_bound(depth + 1, self.horizon, &x));
                    match to_go {
                        Some(v) if !v.is_finite() => {
                            Err(Error::NonFiniteValue { what: "value-to-go bound", step: depth + 1 })
                        }
                        Some(v) if v < self.bounds.rest[depth + 2] => {
                            // A state-dependent bound tighter than the per-stage ones.
                            let bound = through + level.look_ahead[u] + v;
                            if self.try_prune(bound) {
                                Ok(())
                            } else {
                                self.point_bounds.push((bound, depth + 1));
                                let child_edges = &level.child_edges[u * count..(u + 1) * count];
                                let r = self.expand(deeper, depth + 1, child, child_edges, through);
                                self.point_bounds.pop();
                                r
                            }
                        }
                        _ => {
                            let child_edges = &level.child_edges[u * count..(u + 1) * count];
                            self.expand(deeper, depth + 1, child, child_edges, through)
                        }
                    }
                }
                Err(e) => Err(e),
            }
        };
        self.prefix.pop();
        result
    }

    /// Full depth-first branch and bound below a node at `depth`; `levels[0]` holds its
    /// children.
    fn expand(
        &mut self,
        levels: &mut [Level<P::Belief>],
        depth: usize,
        belief: &P::Belief,
        edges: &[f64],
        acc: f64,
    ) -> Result<()> {
        let Some((level, deeper)) = levels.split_first_mut() else {
            return Err(Error::InvalidParameter { name: "workspace", reason: "too few levels".into() });
        };
        self.generate(level, depth, belief, edges, acc)?;
        self.descend(level, deeper, depth, edges, acc)
    }

    /// Value of one complete sequence by direct rollout, summed in the same order as the
    /// search sums it (so the numbers agree bit for bit).
    fn rollout(&mut self, root: &P::Belief, sequence: &[usize], scratch: &mut [P::Belief; 2]) -> Result<f64> {
        let mut acc = 0.0;
        scratch[0].clone_from(root);
        for (depth, &u) in sequence.iter().enumerate() {
            let input = &self.inputs[u];
            let evaluated_with = if self.value.stage_value_is_state_only() { &self.inputs[0] } else { input };
            let [current, next] = &mut *scratch;
            acc += stage_expectation(
                &*self.propagator,
                self.value,
                self.bounds,
                depth,
                current,
                evaluated_with,
            )?;
            if depth > 0 {
                // The root was prepared by the caller.
                let report = self.propagator.prepare_expansion(depth, current)?;
                self.stats.reductions += report.reductions;
            }
            let report = self.propagator.propagate(depth, current, input, next)?;
            self.stats.propagations += 1;
            self.stats.reductions += report.reductions;
            scratch.swap(0, 1);
        }
        Ok(acc
            + terminal_expectation(&*self.propagator, self.value, self.bounds, sequence.len(), &scratch[0])?)
    }
}

/// Depth-first branch-and-bound tree search over input sequences, with reusable workspace.
///
/// The children of a node are generated together: a child whose bound (accumulated value +
/// its edge's expected stage value + the upper bounds of all later stages) cannot beat the
/// incumbent is cut off before it is propagated; the others are propagated and ordered by
/// their one-step look-ahead (edge value plus the best expected stage value at the child, or
/// its expected terminal value at depth `H`), best first, lower input index first among
/// equals, so a good incumbent appears early. Before a child's subtree is searched its bound
/// is checked again, one stage tighter and against the incumbent its elder siblings produced,
/// and only then is it prepared for expansion ([`Propagator::prepare_expansion`]: the
/// Dirac-mixture reduction), so evaluated-but-cut-off nodes never pay for a reduction. The
/// bound is admissible and a subtree that could tie is never cut: the returned plan is exactly
/// the brute-force optimum ([`brute_force`]), including the tie-break (among equal values the
/// lexicographically smallest index sequence).
///
/// A `TreeSearch` keeps its node buffers between calls, so repeated decisions do not
/// allocate per node (beyond what a propagator's reducer returns); with
/// [`SearchOptions::warm_start`] it also remembers the last plan.
///
/// # Example
/// ```
/// use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
/// use nmpc_tree::{PointPropagator, SearchOptions, TreeSearch, ValueFunction};
///
/// /// A 1-D integrator x' = x + u.
/// struct Integrator;
/// impl DeterministicTransition<1> for Integrator {
///     type Input = f64;
///     fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> { x + Vector::<1>::new(*u) }
/// }
/// /// Stay close to x = 3.
/// struct Target;
/// impl ValueFunction<1> for Target {
///     type Input = f64;
///     fn stage_value(&self, _: usize, x: &Vector<1>, _: &f64) -> f64 { -(x[0] - 3.0).abs() }
///     fn stage_upper_bound(&self, _: usize) -> f64 { 0.0 }
///     fn terminal_value(&self, x: &Vector<1>) -> f64 { -(x[0] - 3.0).abs() }
///     fn terminal_upper_bound(&self) -> f64 { 0.0 }
/// }
///
/// let model = AdditiveNoise::new(Integrator, Matrix::<1>::identity() * 0.01)?;
/// let mut propagator = PointPropagator::new(model);
/// let mut search = TreeSearch::new(SearchOptions::new(3))?;
/// let inputs = [-1.0, 0.0, 1.0];
/// let plan = search.plan(&mut propagator, &Target, &inputs, &Vector::<1>::new(0.0))?;
/// assert_eq!(plan.inputs, vec![2, 2, 2]); // +1 three times reaches 3
/// assert!((plan.value - (-3.0 - 2.0 - 1.0)).abs() < 1e-12);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct TreeSearch<B> {
    pub(crate) options: SearchOptions,
    levels: Vec<Level<B>>,
    root_edges: Vec<f64>,
    previous: Option<Vec<usize>>,
    scratch: Option<[B; 2]>,
    #[cfg(feature = "parallel")]
    subtree_levels: Vec<Vec<Level<B>>>,
}

impl<B: Clone> TreeSearch<B> {
    /// A search with the given options.
    ///
    /// # Errors
    /// [`Error::ZeroHorizon`] if `options.horizon == 0`.
    pub fn new(options: SearchOptions) -> Result<Self> {
        if options.horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        Ok(Self {
            options,
            levels: Vec::new(),
            root_edges: Vec::new(),
            previous: None,
            scratch: None,
            #[cfg(feature = "parallel")]
            subtree_levels: Vec::new(),
        })
    }

    /// The options.
    pub fn options(&self) -> SearchOptions {
        self.options
    }

    /// Forgets the previous plan (call when a new closed-loop run starts).
    pub fn reset(&mut self) {
        self.previous = None;
    }

    /// The warm-start sequence the next search would use: the previous plan shifted by one
    /// step with its last input repeated, if warm start is on and a previous plan exists.
    pub fn shifted_previous_plan(&self) -> Option<Vec<usize>> {
        if !self.options.warm_start {
            return None;
        }
        let previous = self.previous.as_ref()?;
        let last = *previous.last()?;
        let mut shifted: Vec<usize> = previous.iter().skip(1).copied().collect();
        shifted.push(last);
        Some(shifted)
    }

    /// Finds the best input sequence for the belief `prior` (see the type's documentation).
    ///
    /// # Errors
    /// [`Error::EmptyInputSet`]; the propagator's [`check_horizon`](Propagator::check_horizon),
    /// [`root`](Propagator::root) and [`propagate`](Propagator::propagate) errors;
    /// [`Error::NonFiniteValue`] / [`Error::UpperBoundViolated`] for a value function that
    /// breaks its contract.
    pub fn plan<const N: usize, P, V>(
        &mut self,
        propagator: &mut P,
        value: &V,
        inputs: &[P::Input],
        prior: &P::Prior,
    ) -> Result<Plan>
    where
        P: Propagator<N, Belief = B>,
        V: ValueFunction<N, Input = P::Input>,
    {
        self.plan_observed(propagator, value, inputs, prior, &mut NoObserver)
    }

    /// [`plan`](Self::plan) reporting prunes and evaluated sequences to `observer`.
    ///
    /// # Errors
    /// As [`plan`](Self::plan).
    pub fn plan_observed<const N: usize, P, V, O>(
        &mut self,
        propagator: &mut P,
        value: &V,
        inputs: &[P::Input],
        prior: &P::Prior,
        observer: &mut O,
    ) -> Result<Plan>
    where
        P: Propagator<N, Belief = B>,
        V: ValueFunction<N, Input = P::Input>,
        O: SearchObserver,
    {
        let (leaf, horizon) = (self.options.leaf, self.options.horizon);
        with_leaf!(leaf, value, horizon, self.plan_with(propagator, value, inputs, prior, observer))
    }

    /// [`plan_observed`](Self::plan_observed) with `value`'s own leaves.
    fn plan_with<const N: usize, P, V, O>(
        &mut self,
        propagator: &mut P,
        value: &V,
        inputs: &[P::Input],
        prior: &P::Prior,
        observer: &mut O,
    ) -> Result<Plan>
    where
        P: Propagator<N, Belief = B>,
        V: ValueFunction<N, Input = P::Input>,
        O: SearchObserver,
    {
        let bounds = self.bounds(propagator, value, inputs)?;
        let (root, mut cx) = self.begin(propagator, value, inputs, prior, &bounds, observer)?;
        cx.expand(&mut self.levels, 0, &root, &self.root_edges, 0.0)?;
        Ok(self.finish(cx))
    }

    /// Validates a search's arguments and returns its pruning bounds.
    fn bounds<const N: usize, P, V>(&self, propagator: &P, value: &V, inputs: &[P::Input]) -> Result<Bounds>
    where
        P: Propagator<N, Belief = B>,
        V: ValueFunction<N, Input = P::Input>,
    {
        if inputs.is_empty() {
            return Err(Error::EmptyInputSet);
        }
        propagator.check_horizon(self.options.horizon)?;
        Bounds::new(value, self.options.horizon)
    }

    /// What every search does before descending: the root belief prepared for expansion, the
    /// workspace sized, the warm-start incumbent, and the root's edge values.
    fn begin<'c, const N: usize, P, V, O>(
        &mut self,
        propagator: &'c mut P,
        value: &'c V,
        inputs: &'c [P::Input],
        prior: &P::Prior,
        bounds: &'c Bounds,
        observer: &'c mut O,
    ) -> Result<(B, Context<'c, N, P, V, O>)>
    where
        P: Propagator<N, Belief = B>,
        V: ValueFunction<N, Input = P::Input>,
        O: SearchObserver,
    {
        let started = Instant::now();
        let horizon = self.options.horizon;
        let (mut root, mut report) = propagator.root(prior, horizon)?;
        report.reductions += propagator.prepare_expansion(0, &mut root)?.reductions;
        let warm = self.shifted_previous_plan().filter(|s| s.iter().all(|&u| u < inputs.len()));
        prepare_levels(&mut self.levels, horizon, &root, inputs.len());
        self.root_edges.resize(inputs.len(), 0.0);
        let mut cx = Context {
            propagator,
            value,
            inputs,
            bounds,
            horizon,
            observer,
            stats: SearchStats { reductions: report.reductions, ..SearchStats::default() },
            best_value: f64::NEG_INFINITY,
            best_inputs: Vec::new(),
            prefix: Vec::with_capacity(horizon),
            budget: Budget::new(&self.options, started),
            point_bounds: Vec::new(),
        };
        if let Some(sequence) = warm {
            let scratch = self.scratch.get_or_insert_with(|| [root.clone(), root.clone()]);
            let v = cx.rollout(&root, &sequence, scratch)?;
            cx.prefix.clone_from(&sequence);
            cx.consider(v);
            cx.prefix.clear();
        }
        edge_values(&*cx.propagator, value, bounds, 0, &root, inputs, &mut self.root_edges)?;
        Ok((root, cx))
    }

    /// The plan of a finished search, remembered for the next warm start.
    fn finish<const N: usize, P, V, O>(&mut self, cx: Context<'_, N, P, V, O>) -> Plan
    where
        P: Propagator<N, Belief = B>,
    {
        let plan = Plan {
            inputs: cx.best_inputs,
            value: cx.best_value,
            stats: cx.stats,
            complete: !cx.budget.exhausted,
        };
        self.previous = Some(plan.inputs.clone());
        plan
    }
}

/// Exhaustive reference search over all `|U|^H` sequences, with the same interface and the
/// same numbers as [`TreeSearch`] (values summed in the same order, the same tie-break), for
/// testing branch and bound. Exponential: small problems only.
///
/// # Errors
/// As [`TreeSearch::plan`], plus [`Error::ZeroHorizon`].
///
/// ```
/// use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
/// use nmpc_tree::{brute_force, PointPropagator, SearchOptions, TreeSearch, ValueFunction};
/// # struct Integrator;
/// # impl DeterministicTransition<1> for Integrator {
/// #     type Input = f64;
/// #     fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> { x + Vector::<1>::new(*u) }
/// # }
/// # struct Target;
/// # impl ValueFunction<1> for Target {
/// #     type Input = f64;
/// #     fn stage_value(&self, _: usize, x: &Vector<1>, _: &f64) -> f64 { -(x[0] - 3.0).abs() }
/// #     fn stage_upper_bound(&self, _: usize) -> f64 { 0.0 }
/// #     fn terminal_value(&self, x: &Vector<1>) -> f64 { -(x[0] - 3.0).abs() }
/// #     fn terminal_upper_bound(&self) -> f64 { 0.0 }
/// # }
/// let mut propagator = PointPropagator::new(AdditiveNoise::new(Integrator, Matrix::<1>::identity())?);
/// let inputs = [-1.0, 0.0, 1.0];
/// let x0 = Vector::<1>::new(0.0);
/// let reference = brute_force(&mut propagator, &Target, &inputs, &x0, 4)?;
/// let plan = TreeSearch::new(SearchOptions::new(4))?.plan(&mut propagator, &Target, &inputs, &x0)?;
/// assert_eq!((plan.inputs, plan.value), (reference.inputs, reference.value));
/// assert!(plan.stats.propagations < reference.stats.propagations);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn brute_force<const N: usize, P, V>(
    propagator: &mut P,
    value: &V,
    inputs: &[P::Input],
    prior: &P::Prior,
    horizon: usize,
) -> Result<Plan>
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
{
    brute_force_observed(propagator, value, inputs, prior, horizon, &mut NoObserver)
}

/// [`brute_force`] reporting every evaluated sequence to `observer`.
///
/// # Errors
/// As [`brute_force`].
pub fn brute_force_observed<const N: usize, P, V, O>(
    propagator: &mut P,
    value: &V,
    inputs: &[P::Input],
    prior: &P::Prior,
    horizon: usize,
    observer: &mut O,
) -> Result<Plan>
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
    O: SearchObserver,
{
    if horizon == 0 {
        return Err(Error::ZeroHorizon);
    }
    if inputs.is_empty() {
        return Err(Error::EmptyInputSet);
    }
    propagator.check_horizon(horizon)?;
    let bounds = Bounds::new(value, horizon)?;
    let (mut root, mut report) = propagator.root(prior, horizon)?;
    report.reductions += propagator.prepare_expansion(0, &mut root)?.reductions;
    let mut cx = Context {
        propagator,
        value,
        inputs,
        bounds: &bounds,
        horizon,
        observer,
        stats: SearchStats { reductions: report.reductions, ..SearchStats::default() },
        best_value: f64::NEG_INFINITY,
        best_inputs: Vec::new(),
        prefix: Vec::with_capacity(horizon),
        budget: Budget::default(),
        point_bounds: Vec::new(),
    };
    enumerate(&mut cx, 0, &root, 0.0)?;
    Ok(Plan { inputs: cx.best_inputs, value: cx.best_value, stats: cx.stats, complete: true })
}

/// Visits every sequence in lexicographic order (so a strict improvement rule keeps the
/// lexicographically smallest among equal values, as `consider` does).
fn enumerate<const N: usize, P, V, O>(
    cx: &mut Context<'_, N, P, V, O>,
    depth: usize,
    belief: &P::Belief,
    acc: f64,
) -> Result<()>
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
    O: SearchObserver,
{
    cx.stats.nodes_expanded += 1;
    for u in 0..cx.inputs.len() {
        let input = &cx.inputs[u];
        // The same numbers as the tree search, which evaluates state-only values once per node.
        let evaluated_with = if cx.value.stage_value_is_state_only() { &cx.inputs[0] } else { input };
        let through =
            acc + stage_expectation(&*cx.propagator, cx.value, cx.bounds, depth, belief, evaluated_with)?;
        let mut child = belief.clone();
        let report = cx.propagator.propagate(depth, belief, input, &mut child)?;
        cx.stats.propagations += 1;
        cx.stats.reductions += report.reductions;
        cx.prefix.push(u);
        if depth + 1 == cx.horizon {
            let t = terminal_expectation(&*cx.propagator, cx.value, cx.bounds, depth + 1, &child)?;
            cx.consider(through + t);
        } else {
            cx.stats.reductions += cx.propagator.prepare_expansion(depth + 1, &mut child)?.reductions;
            enumerate(cx, depth + 1, &child, through)?;
        }
        cx.prefix.pop();
    }
    Ok(())
}

#[cfg(feature = "parallel")]
impl<B: Clone + Send + Sync> TreeSearch<B> {
    /// [`plan`](Self::plan) with the subtrees below the root searched in parallel (rayon).
    ///
    /// The root's children are generated and ordered as in the sequential search; each root
    /// child's subtree is then searched by its own clone of the propagator and its own
    /// workspace,
    /// starting from the same incumbent (the warm start, if any). The plan and its value are
    /// identical to the sequential search's (both are the unique optimum under the
    /// tie-break); the statistics are deterministic too but differ from the sequential ones,
    /// since subtrees do not share incumbents found concurrently.
    ///
    /// # Errors
    /// As [`plan`](Self::plan).
    ///
    /// ```
    /// use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
    /// use nmpc_tree::{PointPropagator, SearchOptions, TreeSearch, ValueFunction};
    /// # #[derive(Clone)]
    /// # struct Integrator;
    /// # impl DeterministicTransition<1> for Integrator {
    /// #     type Input = f64;
    /// #     fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> { x + Vector::<1>::new(*u) }
    /// # }
    /// # struct Target;
    /// # impl ValueFunction<1> for Target {
    /// #     type Input = f64;
    /// #     fn stage_value(&self, _: usize, x: &Vector<1>, _: &f64) -> f64 { -(x[0] - 3.0).abs() }
    /// #     fn stage_upper_bound(&self, _: usize) -> f64 { 0.0 }
    /// #     fn terminal_value(&self, x: &Vector<1>) -> f64 { -(x[0] - 3.0).abs() }
    /// #     fn terminal_upper_bound(&self) -> f64 { 0.0 }
    /// # }
    /// let mut propagator = PointPropagator::new(AdditiveNoise::new(Integrator, Matrix::<1>::identity())?);
    /// let x0 = Vector::<1>::new(0.0);
    /// let inputs = [-1.0, 0.0, 1.0];
    /// let options = SearchOptions::new(5);
    /// let sequential = TreeSearch::new(options)?.plan(&mut propagator, &Target, &inputs, &x0)?;
    /// let parallel = TreeSearch::new(options)?.plan_parallel(&mut propagator, &Target, &inputs, &x0)?;
    /// assert_eq!((sequential.inputs, sequential.value), (parallel.inputs, parallel.value));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn plan_parallel<const N: usize, P, V>(
        &mut self,
        propagator: &mut P,
        value: &V,
        inputs: &[P::Input],
        prior: &P::Prior,
    ) -> Result<Plan>
    where
        P: Propagator<N, Belief = B> + Clone + Send,
        P::Input: Sync,
        V: ValueFunction<N, Input = P::Input> + Sync,
    {
        let (leaf, horizon) = (self.options.leaf, self.options.horizon);
        with_leaf!(leaf, value, horizon, self.plan_parallel_with(propagator, value, inputs, prior))
    }

    /// [`plan_parallel`](Self::plan_parallel) with `value`'s own leaves.
    fn plan_parallel_with<const N: usize, P, V>(
        &mut self,
        propagator: &mut P,
        value: &V,
        inputs: &[P::Input],
        prior: &P::Prior,
    ) -> Result<Plan>
    where
        P: Propagator<N, Belief = B> + Clone + Send,
        P::Input: Sync,
        V: ValueFunction<N, Input = P::Input> + Sync,
    {
        use rayon::prelude::*;

        let horizon = self.options.horizon;
        let bounds = self.bounds(propagator, value, inputs)?;
        let mut observer = NoObserver;
        let (root, mut cx) = self.begin(propagator, value, inputs, prior, &bounds, &mut observer)?;
        let Some((root_level, _)) = self.levels.split_first_mut() else {
            return Err(Error::InvalidParameter { name: "workspace", reason: "too few levels".into() });
        };
        cx.generate(root_level, 0, &root, &self.root_edges, 0.0)?;
        let root_level: &Level<B> = root_level;
        let order = root_level.order.clone();
        let count = inputs.len();
        self.subtree_levels.truncate(order.len());
        while self.subtree_levels.len() < order.len() {
            self.subtree_levels.push(Vec::new());
        }
        for levels in &mut self.subtree_levels {
            prepare_levels(levels, horizon - 1, &root, count);
        }
        let mut propagators: Vec<P> = order.iter().map(|_| cx.propagator.clone()).collect();
        let incumbent_value = cx.best_value;
        let incumbent_inputs = cx.best_inputs.clone();
        let root_edges = &self.root_edges;
        // The expansion budget left after the root is shared equally by the subtrees (so the
        // plan is still reproducible); the deadline is common.
        let share = cx
            .budget
            .max_expansions
            .map(|m| m.saturating_sub(cx.stats.nodes_expanded) / order.len().max(1) as u64);
        let subtree_budget = Budget::subtree(share, cx.budget.deadline);
        // Per subtree: its best value and sequence, its statistics, whether its budget ran out.
        type Subtree = (f64, Vec<usize>, SearchStats, bool);
        let results: Vec<Result<Subtree>> = self
            .subtree_levels
            .par_iter_mut()
            .zip(propagators.par_iter_mut())
            .zip(order.par_iter())
            .map(|((levels, subtree_propagator), &u)| {
                let mut no_observer = NoObserver;
                let mut sub = Context {
                    propagator: subtree_propagator,
                    value,
                    inputs,
                    bounds: &bounds,
                    horizon,
                    observer: &mut no_observer,
                    stats: SearchStats::default(),
                    best_value: incumbent_value,
                    best_inputs: incumbent_inputs.clone(),
                    prefix: Vec::with_capacity(horizon),
                    budget: subtree_budget,
                    point_bounds: Vec::new(),
                };
                // Each subtree owns a copy of the root level, so its root child can be prepared
                // for expansion in place.
                let mut own = root_level.clone();
                sub.descend_child(&mut own, levels, 0, root_edges, 0.0, u)?;
                Ok((sub.best_value, sub.best_inputs, sub.stats, sub.budget.exhausted))
            })
            .collect();
        for result in results {
            let (v, sequence, stats, exhausted) = result?;
            cx.stats.add(&stats);
            cx.offer(v, sequence);
            cx.budget.exhausted |= exhausted;
        }
        Ok(self.finish(cx))
    }
}
