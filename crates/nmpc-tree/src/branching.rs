//! Planning to look: an AND-OR tree search that branches on predicted measurements at the
//! first depths of the horizon.
//!
//! The open-loop search ([`TreeSearch`]) predicts every belief without the measurements the
//! system will take, so moving to where the sensor is precise has no value in its tree. Here,
//! at depths `1 ..= K` ([`MeasurementBranching::depths`]), a node's predicted belief is split
//! into `M` ([`MeasurementBranching::measurements`]) representative measurements, each with
//! its probability and its posterior belief ([`BranchingPropagator::branch`]); the value of
//! the input that led there is the probability-weighted mean of the best values from the
//! posteriors:
//!
//! ```text
//! V_d(b)      = max_u [ E_b{g_d(x, u)} + C_{d+1}(b'_u) ]        b'_u: b predicted with u
//! C_{d+1}(b') = E_{b'}{g_H(x)}                                  d + 1 = H
//!             = sum_j p_j V_{d+1}(b'_j)                         d + 1 <= K (branches j)
//!             = V_{d+1}(b') of the open-loop search from b'     otherwise
//! ```
//!
//! so the decision at depth 0 is the first input of a policy whose inputs at depths `1 ..= K`
//! depend on what is measured there. Below depth `K` every branch is planned open loop by a
//! [`TreeSearch`] (its own branch and bound, bounds, budgets). The search is exact: inputs
//! are cut off only when the value function's upper bounds show they cannot beat the best
//! input found at the same node, and a measurement node stops as soon as its evaluated
//! branches plus the bound on the rest cannot; [`brute_force_branching`] is the exhaustive
//! twin with the same numbers.
//!
//! Cost: the AND-OR part has at most `(|U| M)^K` open-loop subtrees of horizon `H - K` and
//! `(|U| M)^(K-1) |U| M` posterior reductions; `K` and `M` set it, and the bound prunes part
//! of it. An anytime budget ([`SearchOptions::max_expansions`], [`SearchOptions::deadline`])
//! is shared by the open-loop subtrees in the order they are searched (each gets an equal
//! part of what is left for the subtrees still to come); every subtree's greedy descent is
//! always completed, so a plan always exists and its floor is `(|U| M)^K` greedy descents.
//!
//! ```
//! use nmpc_tree::branching::{BranchingSearch, MeasurementBranching};
//! use nmpc_tree::dm_reduce::Reducer;
//! use nmpc_tree::estimators::{AdditiveNoise, DeterministicTransition, Matrix, MeasurementModel, MeasurementNoise, Vector};
//! use nmpc_tree::estimators::nalgebra::DVector;
//! use nmpc_tree::{ComponentSchedule, DiracMixture, DiracMixturePropagator, SearchOptions, TreeSearch, ValueFunction};
//!
//! /// State (side, position): the side is hidden and never changes, the input moves the position.
//! struct Move;
//! impl DeterministicTransition<2> for Move {
//!     type Input = f64;
//!     fn apply(&self, x: &Vector<2>, u: &f64) -> Vector<2> { Vector::<2>::new(x[0], x[1] + u) }
//! }
//! /// The side is measured precisely.
//! struct SeeSide;
//! impl MeasurementModel<2> for SeeSide {
//!     fn measurement_dim(&self) -> usize { 1 }
//!     fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) { out[0] = x[0]; }
//!     fn noise(&self) -> MeasurementNoise { MeasurementNoise::from_std_devs(DVector::from_element(1, 0.01)) }
//! }
//! /// End on the hidden side.
//! struct Reach;
//! impl ValueFunction<2> for Reach {
//!     type Input = f64;
//!     fn stage_value(&self, _: usize, _: &Vector<2>, _: &f64) -> f64 { 0.0 }
//!     fn stage_upper_bound(&self, _: usize) -> f64 { 0.0 }
//!     fn terminal_value(&self, x: &Vector<2>) -> f64 { -(x[1] - x[0]).powi(2) }
//!     fn terminal_upper_bound(&self) -> f64 { 0.0 }
//! }
//!
//! let model = AdditiveNoise::new(Move, Matrix::<2>::identity() * 1e-12)?;
//! let schedule = ComponentSchedule::new(vec![2, 2])?;
//! let mut propagator = DiracMixturePropagator::new(model, Reducer::<2>::default(), schedule, 1)?;
//! let prior = DiracMixture::uniform(vec![Vector::<2>::new(-1.0, 0.0), Vector::<2>::new(1.0, 0.0)])?;
//! let inputs = [-1.0, 0.0, 1.0];
//! // Open loop the best is to stay in the middle: E{-(y - s)^2} = -1.
//! let open = TreeSearch::new(SearchOptions::new(2))?.plan(&mut propagator, &Reach, &inputs, &prior)?;
//! assert!((open.value + 1.0).abs() < 1e-9);
//! // Looking after the first step, the second input goes to the side that was seen: value 0.
//! let mut search = BranchingSearch::new(SearchOptions::new(2), MeasurementBranching::new(1, 2)?)?;
//! let plan = search.plan(&mut propagator, &SeeSide, &Reach, &inputs, &prior)?;
//! assert!(plan.value.abs() < 1e-9);
//! assert_eq!(plan.first_input(), 1); // wait for the measurement
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::cmp::Ordering;
use std::time::{Duration, Instant};

use estimators::MeasurementModel;
use estimators::nalgebra::DVector;

use crate::explain::{
    BeliefPoints, BranchingDepth, ExplainedBranch, Explanation, PlannedDepth, check_plan_inputs, finite,
};
use crate::leaf::{Leaf, with_leaf};
use crate::search::{Bounds, all_terminal, brute_force, edge_values, terminal_expectation};
use crate::shifted::{Shifted, ShiftedValue, whole_tree_error};
use crate::{
    Error, Plan, Propagator, Result, SearchOptions, SearchStats, StepReport, TreeSearch, ValueFunction,
};

/// How the first depths of the horizon branch on measurements: at depths `1 ..= depths` every
/// predicted belief is split into `measurements` representative measurements.
///
/// ```
/// use nmpc_tree::branching::MeasurementBranching;
/// let b = MeasurementBranching::new(2, 3)?;
/// assert_eq!((b.depths(), b.measurements()), (2, 3));
/// assert!(MeasurementBranching::new(0, 3).is_err());
/// assert!(MeasurementBranching::new(1, 0).is_err());
/// # Ok::<(), nmpc_tree::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, try_from = "BranchingFields"))]
pub struct MeasurementBranching {
    depths: usize,
    measurements: usize,
}

/// The file form of [`MeasurementBranching`], validated on the way in.
#[cfg(feature = "serde")]
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct BranchingFields {
    depths: usize,
    measurements: usize,
}

#[cfg(feature = "serde")]
impl TryFrom<BranchingFields> for MeasurementBranching {
    type Error = Error;

    fn try_from(f: BranchingFields) -> Result<Self> {
        Self::new(f.depths, f.measurements)
    }
}

impl MeasurementBranching {
    /// Branch at depths `1 ..= depths` (`K`) on `measurements` (`M`) measurements each.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`branching.depths`, `branching.measurements`) for 0.
    pub fn new(depths: usize, measurements: usize) -> Result<Self> {
        if depths == 0 {
            return Err(Error::InvalidParameter {
                name: "branching.depths",
                reason: "must be at least 1 (without branching depths the search is open loop)".into(),
            });
        }
        if measurements == 0 {
            return Err(Error::InvalidParameter {
                name: "branching.measurements",
                reason: "must be at least 1".into(),
            });
        }
        Ok(Self { depths, measurements })
    }

    /// `K`: the depths `1 ..= K` that branch.
    pub fn depths(&self) -> usize {
        self.depths
    }

    /// `M`: measurements per branching node.
    pub fn measurements(&self) -> usize {
        self.measurements
    }

    /// Checks that a search over `horizon` steps can branch at depths `1 ..= K`: a decision
    /// must follow the last branching depth (`K <= H - 1`).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`branching.depths`).
    pub fn check_horizon(&self, horizon: usize) -> Result<()> {
        if self.depths >= horizon {
            return Err(Error::InvalidParameter {
                name: "branching.depths",
                reason: format!(
                    "{} is not below the horizon {horizon} (a measurement only helps when an input follows it)",
                    self.depths
                ),
            });
        }
        Ok(())
    }

    /// The most open-loop subtrees a search explores: `(|U| M)^K` (saturating).
    pub fn max_subtrees(&self, inputs: usize) -> u64 {
        let per_depth = (inputs as u64).saturating_mul(self.measurements as u64);
        (0..self.depths).fold(1u64, |acc, _| acc.saturating_mul(per_depth))
    }
}

/// One measurement branch of a predicted belief: its probability, the measurement it stands
/// for and the posterior belief after it.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch<B> {
    /// Probability of the branch (the branches of one node sum to 1).
    pub probability: f64,
    /// The representative measurement.
    pub measurement: DVector<f64>,
    /// The posterior belief (not yet prepared for expansion).
    pub belief: B,
}

/// A [`Propagator`] whose beliefs can be split by what a sensor will measure: the measurement
/// update of the AND-OR search.
pub trait BranchingPropagator<const N: usize>: Propagator<N> {
    /// Writes into `out` (cleared first) at most `count` branches of the predicted belief
    /// `predicted` at `depth`: representative measurements of `sensor` with probabilities
    /// summing to 1 and the posterior beliefs they give. Must be a pure function of its
    /// arguments (as [`Propagator::propagate`]).
    ///
    /// # Errors
    /// Implementation-specific (a failed reduction, a sensor that gives no finite likelihood
    /// anywhere).
    fn branch<S: MeasurementModel<N> + ?Sized>(
        &mut self,
        depth: usize,
        predicted: &Self::Belief,
        sensor: &S,
        count: usize,
        out: &mut Vec<Branch<Self::Belief>>,
    ) -> Result<StepReport>;
}

/// The AND-OR tree search with measurement branches (see the [module](self) documentation):
/// branch and bound over inputs at every depth, the expectation over measurement branches at
/// depths `1 ..= K`, open-loop [`TreeSearch`]es below. Reuses its workspace across
/// decisions. The warm start of [`SearchOptions`] does not apply.
#[derive(Debug, Clone)]
pub struct BranchingSearch<B> {
    options: SearchOptions,
    branching: MeasurementBranching,
    /// The open-loop search of the subtrees at depth `K` (horizon `H - K`).
    subtree: TreeSearch<B>,
}

impl<B: Clone> BranchingSearch<B> {
    /// A search over `options.horizon` steps branching as `branching` says.
    ///
    /// # Errors
    /// [`Error::ZeroHorizon`]; [`MeasurementBranching::check_horizon`].
    pub fn new(options: SearchOptions, branching: MeasurementBranching) -> Result<Self> {
        if options.horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        branching.check_horizon(options.horizon)?;
        let subtree = TreeSearch::new(SearchOptions::new(options.horizon - branching.depths))?;
        Ok(Self { options, branching, subtree })
    }

    /// The options.
    pub fn options(&self) -> SearchOptions {
        self.options
    }

    /// The branching settings.
    pub fn branching(&self) -> MeasurementBranching {
        self.branching
    }

    /// The best first input from `prior`, looking at `sensor`'s measurements at depths
    /// `1 ..= K`. The plan's `inputs` are the policy's most probable path (at every branching
    /// node the first most probable branch), its `value` the policy's expected value.
    ///
    /// # Errors
    /// [`Error::EmptyInputSet`]; the propagator's, the branching's and the value function's
    /// errors, as [`TreeSearch::plan`].
    pub fn plan<const N: usize, P, S, V>(
        &mut self,
        propagator: &mut P,
        sensor: &S,
        value: &V,
        inputs: &[P::Input],
        prior: &P::Prior,
    ) -> Result<Plan>
    where
        P: BranchingPropagator<N, Belief = B>,
        S: MeasurementModel<N> + ?Sized,
        V: ValueFunction<N, Input = P::Input>,
    {
        let (leaf, horizon) = (self.options.leaf, self.options.horizon);
        with_leaf!(leaf, value, horizon, self.plan_with(propagator, sensor, value, inputs, prior))
    }

    /// [`plan`](Self::plan) with `value`'s own leaves.
    fn plan_with<const N: usize, P, S, V>(
        &mut self,
        propagator: &mut P,
        sensor: &S,
        value: &V,
        inputs: &[P::Input],
        prior: &P::Prior,
    ) -> Result<Plan>
    where
        P: BranchingPropagator<N, Belief = B>,
        S: MeasurementModel<N> + ?Sized,
        V: ValueFunction<N, Input = P::Input>,
    {
        let horizon = self.options.horizon;
        let started = Instant::now();
        let mut run = AndOr::start(
            propagator,
            sensor,
            value,
            inputs,
            horizon,
            self.branching,
            Mode::BranchAndBound(&mut self.subtree),
        )?;
        run.budget = SubtreeBudget {
            expansions_left: self.options.max_expansions,
            deadline: self.options.deadline.and_then(|d| started.checked_add(d)),
            subtrees_left: self.branching.max_subtrees(inputs.len()),
        };
        run.finish(prior)
    }
}

impl<B: Clone> BranchingSearch<B> {
    /// Explains the plan `plan` found for `prior` by [`plan`](Self::plan) (see
    /// [`crate::explain`]): the root belief; along the plan's path (at every branching depth
    /// the most probable branch, as the plan's inputs follow it) the predicted belief, the
    /// posterior of the followed branch and the expected stage value; at every branching depth
    /// of the path all its branches with their probabilities, measurements, posteriors, values
    /// and best inputs ([`Explanation::branches`]); and the exact value of every first input
    /// (edge value plus the expectation over its measurement branches). The chosen input's
    /// value is the plan's value bit for bit. Costs about one more search per input.
    ///
    /// # Errors
    /// As [`plan`](Self::plan); [`Error::InvalidParameter`] (`plan`) for a plan that is not of
    /// the horizon's length or has an input index out of range.
    pub fn explain<const N: usize, P, S, V>(
        &mut self,
        propagator: &mut P,
        sensor: &S,
        value: &V,
        inputs: &[P::Input],
        prior: &P::Prior,
        plan: &[usize],
    ) -> Result<Explanation<N>>
    where
        P: BranchingPropagator<N, Belief = B>,
        B: BeliefPoints<N>,
        S: MeasurementModel<N> + ?Sized,
        V: ValueFunction<N, Input = P::Input>,
    {
        let horizon = self.options.horizon;
        if plan.len() != horizon {
            return Err(Error::InvalidParameter {
                name: "plan",
                reason: format!("{} inputs for a horizon of {horizon}", plan.len()),
            });
        }
        check_plan_inputs(plan, inputs.len())?;
        let (branching, leaf) = (self.branching, self.options.leaf);
        let mode = Mode::BranchAndBound(&mut self.subtree);
        with_leaf!(
            leaf,
            value,
            horizon,
            AndOr::start(propagator, sensor, value, inputs, horizon, branching, mode)?.explain(prior, plan)
        )
    }
}

/// Exhaustive reference for [`BranchingSearch`]: every input at every node, every branch, and
/// [`brute_force`] below depth `K`, with the same numbers (values summed in the same order,
/// the same tie-break: among equal values the lower input index). Exponential: small problems
/// only.
///
/// # Errors
/// As [`BranchingSearch::plan`], plus [`Error::ZeroHorizon`] and
/// [`MeasurementBranching::check_horizon`].
pub fn brute_force_branching<const N: usize, P, S, V>(
    propagator: &mut P,
    sensor: &S,
    value: &V,
    inputs: &[P::Input],
    prior: &P::Prior,
    horizon: usize,
    branching: MeasurementBranching,
) -> Result<Plan>
where
    P: BranchingPropagator<N>,
    S: MeasurementModel<N> + ?Sized,
    V: ValueFunction<N, Input = P::Input>,
{
    if horizon == 0 {
        return Err(Error::ZeroHorizon);
    }
    branching.check_horizon(horizon)?;
    AndOr::start(propagator, sensor, value, inputs, horizon, branching, Mode::Exhaustive)?.finish(prior)
}

/// How the open-loop subtrees are searched.
enum Mode<'a, B> {
    BranchAndBound(&'a mut TreeSearch<B>),
    Exhaustive,
}

/// The anytime budget of the open-loop subtrees, shared out in search order.
#[derive(Debug, Clone, Copy, Default)]
struct SubtreeBudget {
    expansions_left: Option<u64>,
    deadline: Option<Instant>,
    /// Upper bound on the subtrees still to be searched.
    subtrees_left: u64,
}

/// One run of the AND-OR search.
struct AndOr<'a, const N: usize, P: Propagator<N>, S: ?Sized, V> {
    propagator: &'a mut P,
    sensor: &'a S,
    value: &'a V,
    inputs: &'a [P::Input],
    bounds: Bounds,
    horizon: usize,
    branching: MeasurementBranching,
    mode: Mode<'a, P::Belief>,
    budget: SubtreeBudget,
    stats: SearchStats,
    complete: bool,
}

/// The value of a node and the most probable path of the policy below it.
type Valued = (f64, Vec<usize>);

impl<'a, const N: usize, P, S, V> AndOr<'a, N, P, S, V>
where
    P: BranchingPropagator<N>,
    S: MeasurementModel<N> + ?Sized,
    V: ValueFunction<N, Input = P::Input>,
{
    fn start(
        propagator: &'a mut P,
        sensor: &'a S,
        value: &'a V,
        inputs: &'a [P::Input],
        horizon: usize,
        branching: MeasurementBranching,
        mode: Mode<'a, P::Belief>,
    ) -> Result<Self> {
        if inputs.is_empty() {
            return Err(Error::EmptyInputSet);
        }
        propagator.check_horizon(horizon)?;
        let bounds = Bounds::new(value, horizon)?;
        Ok(Self {
            propagator,
            sensor,
            value,
            inputs,
            bounds,
            horizon,
            branching,
            mode,
            budget: SubtreeBudget::default(),
            stats: SearchStats::default(),
            complete: true,
        })
    }

    fn finish(mut self, prior: &P::Prior) -> Result<Plan> {
        let (mut root, report) = self.propagator.root(prior, self.horizon)?;
        self.stats.reductions += report.reductions;
        let (value, inputs) = self.or_node(0, &mut root)?;
        Ok(Plan { inputs, value, stats: self.stats, complete: self.complete })
    }

    fn exhaustive(&self) -> bool {
        matches!(self.mode, Mode::Exhaustive)
    }

    /// `V_depth(belief)`: the best input at a node (depth < K) and its value.
    fn or_node(&mut self, depth: usize, belief: &mut P::Belief) -> Result<Valued> {
        if depth > 0 && !self.exhaustive() && all_terminal(&*self.propagator, self.value, depth, belief) {
            // Absorbed: worth 0 from here on whatever follows; the lowest indices, as exhaustively.
            return Ok((0.0, vec![0; self.horizon - depth]));
        }
        if depth >= self.branching.depths {
            return self.open_loop(depth, belief);
        }
        self.stats.reductions += self.propagator.prepare_expansion(depth, belief)?.reductions;
        self.stats.nodes_expanded += 1;
        let count = self.inputs.len();
        let mut edges = vec![0.0; count];
        edge_values(&*self.propagator, self.value, &self.bounds, depth, belief, self.inputs, &mut edges)?;
        // Best stage value first (lower index among equals): a good incumbent early.
        let mut order: Vec<usize> = (0..count).collect();
        if !self.exhaustive() {
            order.sort_by(|&a, &b| edges[b].total_cmp(&edges[a]));
        }
        let mut best: Option<(f64, usize, Vec<usize>)> = None;
        let mut child = belief.clone();
        for u in order {
            let incumbent = if self.exhaustive() { None } else { best.as_ref().map(|b| b.0) };
            if let Some(t) = incumbent
                && self.bounds.prunable(edges[u] + self.bounds.rest[depth + 1], t)
            {
                self.stats.nodes_pruned += 1;
                continue;
            }
            let report = self.propagator.propagate(depth, belief, &self.inputs[u], &mut child)?;
            self.stats.propagations += 1;
            self.stats.reductions += report.reductions;
            let continued = if depth + 1 == self.horizon {
                self.stats.leaves_evaluated += 1;
                let t = terminal_expectation(&*self.propagator, self.value, &self.bounds, depth + 1, &child)?;
                Some((t, Vec::new()))
            } else {
                self.and_node(depth + 1, &child, edges[u], incumbent)?
            };
            let Some((c, tail)) = continued else {
                continue;
            };
            let v = edges[u] + c;
            let better = match &best {
                None => true,
                Some((b, bu, _)) => match v.total_cmp(b) {
                    Ordering::Greater => true,
                    Ordering::Equal => u < *bu,
                    Ordering::Less => false,
                },
            };
            if better {
                let mut path = Vec::with_capacity(self.horizon - depth);
                path.push(u);
                path.extend(tail);
                best = Some((v, u, path));
            }
        }
        best.map(|(v, _, path)| (v, path)).ok_or_else(|| Error::InvalidParameter {
            name: "search",
            reason: "no input was evaluated".into(),
        })
    }

    /// [`BranchingSearch::explain`] with this run's propagator, sensor and value.
    fn explain(mut self, prior: &P::Prior, plan: &[usize]) -> Result<Explanation<N>>
    where
        P::Belief: BeliefPoints<N>,
    {
        let horizon = self.horizon;
        let state_only = self.value.stage_value_is_state_only();
        let evaluated_with = |u: usize| if state_only { 0 } else { u };
        let (mut root, _) = self.propagator.root(prior, horizon)?;
        self.propagator.prepare_expansion(0, &mut root)?;
        let root_points = root.propagated_points();
        let count = self.inputs.len();
        let mut edges = vec![0.0; count];
        edge_values(&*self.propagator, self.value, &self.bounds, 0, &root, self.inputs, &mut edges)?;
        let root_value = edges[evaluated_with(plan[0])];

        // Every first input, exactly: its edge plus the expectation over its branches.
        let mut input_values = Vec::with_capacity(count);
        let mut child = root.clone();
        for (u, edge) in edges.iter().enumerate() {
            self.propagator.propagate(0, &root, &self.inputs[u], &mut child)?;
            let c = if horizon == 1 {
                terminal_expectation(&*self.propagator, self.value, &self.bounds, 1, &child)?
            } else {
                self.and_node(1, &child, *edge, None)?.map_or(f64::NEG_INFINITY, |(c, _)| c)
            };
            input_values.push(finite(edge + c, "expected value", 0)?);
        }

        // The plan's path, following the most probable branch at every branching depth.
        let mut depths = Vec::with_capacity(horizon);
        let mut branches = Vec::new();
        let mut current = root;
        let mut next = current.clone();
        for (d, &u) in plan.iter().enumerate() {
            self.propagator.propagate(d, &current, &self.inputs[u], &mut next)?;
            let depth = d + 1;
            let predicted = next.evaluated_points();
            if depth == horizon {
                let v = terminal_expectation(&*self.propagator, self.value, &self.bounds, depth, &next)?;
                depths.push(PlannedDepth { depth, input: u, predicted, propagated: None, expected_value: v });
                break;
            }
            if depth <= self.branching.depths {
                let mut split = Vec::new();
                self.propagator.branch(depth, &next, self.sensor, self.branching.measurements, &mut split)?;
                let mut explained = Vec::with_capacity(split.len());
                let mut followed: Option<(usize, f64)> = None;
                let mut posteriors = Vec::with_capacity(split.len());
                for (j, branch) in split.into_iter().enumerate() {
                    let mut belief = branch.belief;
                    // Above depth K the node prepares the posterior in place; at K (an
                    // open-loop subtree) it is prepared here (a no-op when it already is).
                    let (v, tail) = self.or_node(depth, &mut belief)?;
                    self.propagator.prepare_expansion(depth, &mut belief)?;
                    if followed.is_none_or(|(_, p)| branch.probability > p) {
                        followed = Some((j, branch.probability));
                    }
                    explained.push(ExplainedBranch {
                        probability: branch.probability,
                        measurement: branch.measurement.iter().copied().collect(),
                        posterior: belief.propagated_points(),
                        value: v,
                        input: tail.first().copied().unwrap_or(0),
                    });
                    posteriors.push(belief);
                }
                let Some((j, _)) = followed else {
                    return Err(Error::InvalidParameter {
                        name: "branch",
                        reason: format!("the propagator gave no measurement branch at depth {depth}"),
                    });
                };
                next = posteriors.swap_remove(j);
                branches.push(BranchingDepth { depth, branches: explained, followed: j });
            } else {
                self.propagator.prepare_expansion(depth, &mut next)?;
            }
            let e = crate::search::expected_stage_value(
                &*self.propagator,
                self.value,
                depth,
                &next,
                &self.inputs[evaluated_with(plan[depth])],
            );
            let expected_value = finite(e, "expected stage value", depth)?;
            depths.push(PlannedDepth {
                depth,
                input: u,
                predicted,
                propagated: Some(next.propagated_points()),
                expected_value,
            });
            std::mem::swap(&mut current, &mut next);
        }
        Ok(Explanation { prior: None, root: root_points, root_value, plan: depths, input_values, branches })
    }

    /// `C_depth(predicted)`: the expected best value over the measurement branches of a
    /// predicted belief; `None` when the branches seen so far plus the bound on the rest show
    /// that `edge + C` cannot beat `incumbent`.
    fn and_node(
        &mut self,
        depth: usize,
        predicted: &P::Belief,
        edge: f64,
        incumbent: Option<f64>,
    ) -> Result<Option<Valued>> {
        let mut branches = Vec::new();
        let report = self.propagator.branch(
            depth,
            predicted,
            self.sensor,
            self.branching.measurements,
            &mut branches,
        )?;
        self.stats.reductions += report.reductions;
        if branches.is_empty() {
            return Err(Error::InvalidParameter {
                name: "branch",
                reason: format!("the propagator gave no measurement branch at depth {depth}"),
            });
        }
        let rest = self.bounds.rest[depth];
        let mut sum = 0.0;
        let mut left = 1.0f64;
        let mut path: Option<(f64, Vec<usize>)> = None;
        for branch in &mut branches {
            if let Some(t) = incumbent
                && self.bounds.prunable(edge + sum + left.max(0.0) * rest, t)
            {
                self.stats.nodes_pruned += 1;
                return Ok(None);
            }
            let (v, tail) = self.or_node(depth, &mut branch.belief)?;
            sum += branch.probability * v;
            left -= branch.probability;
            if path.as_ref().is_none_or(|(p, _)| branch.probability > *p) {
                path = Some((branch.probability, tail));
            }
        }
        Ok(Some((sum, path.map(|(_, tail)| tail).unwrap_or_default())))
    }

    /// The open-loop value of a node at `depth >= K` (horizon `H - depth`).
    fn open_loop(&mut self, depth: usize, belief: &P::Belief) -> Result<Valued> {
        let horizon = self.horizon - depth;
        let mut propagator = Shifted { inner: &mut *self.propagator, by: depth };
        let value = ShiftedValue { inner: self.value, by: depth };
        // A subtree counts its steps from its own root: errors name the whole tree's.
        let whole_tree = |e| whole_tree_error(e, depth);
        let plan = match &mut self.mode {
            Mode::Exhaustive => {
                brute_force(&mut propagator, &value, self.inputs, belief, horizon).map_err(whole_tree)?
            }
            Mode::BranchAndBound(search) => {
                let budget = &mut self.budget;
                let share = budget.subtrees_left.max(1);
                budget.subtrees_left = budget.subtrees_left.saturating_sub(1);
                search.options = SearchOptions {
                    horizon,
                    warm_start: false,
                    max_expansions: budget.expansions_left.map(|left| left / share),
                    deadline: budget.deadline.map(|d| {
                        let now = Instant::now();
                        if d > now {
                            (d - now) / u32::try_from(share).unwrap_or(u32::MAX)
                        } else {
                            Duration::ZERO
                        }
                    }),
                    // The leaf is in `value` already (the whole tree's, shifted).
                    leaf: Leaf::Terminal,
                };
                let plan = search.plan(&mut propagator, &value, self.inputs, belief).map_err(whole_tree)?;
                if let Some(left) = &mut budget.expansions_left {
                    *left = left.saturating_sub(plan.stats.nodes_expanded);
                }
                plan
            }
        };
        self.complete &= plan.complete;
        let s = plan.stats;
        self.stats.nodes_expanded += s.nodes_expanded;
        self.stats.nodes_pruned += s.nodes_pruned;
        self.stats.leaves_evaluated += s.leaves_evaluated;
        self.stats.propagations += s.propagations;
        self.stats.reductions += s.reductions;
        Ok((plan.value, plan.inputs))
    }
}
