//! Decision introspection: what a search believed and planned, as plain data.
//!
//! After a decision, [`explain_plan`] (or [`Controller::explain`](crate::Controller::explain))
//! reconstructs
//! - the root belief the search started from (after the root's conversion, e.g. the particle
//!   set reduced to `schedule[0]` Diracs),
//! - the chosen plan's predicted belief at every depth, by rolling the plan out through the
//!   propagator with the same calls the search makes (`root`, `prepare_expansion`,
//!   `propagate`), so the mixtures are exactly the ones the search evaluated, and
//! - the value of every first input: the **exact** best expected value of the sequences that
//!   start with it, from one branch-and-bound search per input over the subtree below that
//!   root child (horizon `H - 1`, depths shifted by one). The chosen input's value equals the
//!   plan's value (up to the order of the floating-point sums).
//!
//! This costs about one more full search per decision (the subtree searches share no
//! incumbent), so it is meant for recorded decisions only; nothing here runs during an
//! ordinary [`TreeSearch::plan`]. The propagators are pure functions of their arguments, so
//! explaining a decision does not change later decisions.

use dirac_mixture::Vector;
use estimators::BeliefRef;

use crate::shifted::{Shifted, ShiftedValue, whole_tree_error};
use crate::{
    Error, GaussianBelief, MixtureBelief, Propagator, Result, SearchOptions, TreeSearch, ValueFunction,
};

/// A belief as weighted points in plain arrays (what a recording or a plot needs).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WeightedPoints<const N: usize> {
    /// The points.
    pub points: Vec<[f64; N]>,
    /// Their weights (summing to 1), one per point.
    pub weights: Vec<f64>,
}

impl<const N: usize> WeightedPoints<N> {
    /// From points and weights of nalgebra vectors.
    pub fn from_weighted<'a>(items: impl IntoIterator<Item = (&'a Vector<N>, f64)>) -> Self {
        let (points, weights) = items.into_iter().map(|(p, w)| (array(p), w)).unzip();
        Self { points, weights }
    }

    /// Equally weighted points.
    pub fn uniform<'a>(points: impl ExactSizeIterator<Item = &'a Vector<N>>) -> Self {
        let w = 1.0 / points.len().max(1) as f64;
        Self::from_weighted(points.map(|p| (p, w)))
    }

    /// The weighted mean (zeros for no points).
    pub fn mean(&self) -> [f64; N] {
        let mut m = [0.0; N];
        for (p, w) in self.points.iter().zip(&self.weights) {
            for (mi, pi) in m.iter_mut().zip(p) {
                *mi += w * pi;
            }
        }
        m
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

fn array<const N: usize>(v: &Vector<N>) -> [f64; N] {
    std::array::from_fn(|i| v[i])
}

/// A tree node's belief viewed as weighted points, for introspection
/// ([`explain_plan`]). Implemented for the beliefs of this crate's propagators; implement it
/// for a custom propagator's belief to explain its decisions.
pub trait BeliefPoints<const N: usize> {
    /// The points propagated to the node's children (for a Dirac mixture: the reduced mixture
    /// once the node has been prepared for expansion, the prediction before).
    fn propagated_points(&self) -> WeightedPoints<N>;

    /// The points expected values at the node are taken over (for a Dirac mixture: the
    /// unreduced prediction). Default: [`propagated_points`](Self::propagated_points).
    fn evaluated_points(&self) -> WeightedPoints<N> {
        self.propagated_points()
    }
}

impl<const N: usize> BeliefPoints<N> for MixtureBelief<N> {
    fn propagated_points(&self) -> WeightedPoints<N> {
        WeightedPoints::from_weighted(self.propagated().unwrap_or(self.evaluated()).iter())
    }

    fn evaluated_points(&self) -> WeightedPoints<N> {
        WeightedPoints::from_weighted(self.evaluated().iter())
    }
}

/// The Monte-Carlo samples the expected values are taken over (equally weighted).
impl<const N: usize> BeliefPoints<N> for GaussianBelief<N> {
    fn propagated_points(&self) -> WeightedPoints<N> {
        WeightedPoints::uniform(self.samples.iter())
    }
}

/// A point estimate: one point of weight 1.
impl<const N: usize> BeliefPoints<N> for Vector<N> {
    fn propagated_points(&self) -> WeightedPoints<N> {
        WeightedPoints { points: vec![array(self)], weights: vec![1.0] }
    }
}

/// The estimator's belief a decision started from.
#[derive(Debug, Clone, PartialEq)]
pub enum PriorBelief<const N: usize> {
    /// A particle set (the particle filter's posterior).
    Particles(WeightedPoints<N>),
    /// A Gaussian (the EKF's estimate).
    Gaussian {
        /// Mean.
        mean: [f64; N],
        /// Covariance, row-major.
        covariance: [[f64; N]; N],
    },
}

impl<const N: usize> PriorBelief<N> {
    /// The estimator's belief as plain data.
    pub fn from_belief(belief: &BeliefRef<'_, N>) -> Self {
        match belief {
            BeliefRef::Particles(m) => PriorBelief::Particles(WeightedPoints::from_weighted(m.iter())),
            BeliefRef::Gaussian { mean, covariance } => PriorBelief::Gaussian {
                mean: array(mean),
                covariance: std::array::from_fn(|r| std::array::from_fn(|c| covariance[(r, c)])),
            },
        }
    }
}

/// The chosen plan's predicted belief at one depth.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedDepth<const N: usize> {
    /// Depth `1 ..= H` (after `depth` inputs of the plan).
    pub depth: usize,
    /// Index of the input that led here (`plan[depth - 1]`).
    pub input: usize,
    /// The prediction expected values are taken over (for PDS: `schedule[depth - 1] * L_w`
    /// Diracs, a single point in the deterministic tail).
    pub predicted: WeightedPoints<N>,
    /// The reduced mixture propagated further (`schedule[depth]` Diracs); `None` at depth `H`,
    /// which is never expanded.
    pub propagated: Option<WeightedPoints<N>>,
    /// The expected stage value at this depth under the plan's next input (the expected
    /// terminal value at depth `H`).
    pub expected_value: f64,
}

/// Everything [`explain_plan`] reconstructs about one decision.
#[derive(Debug, Clone, PartialEq)]
pub struct Explanation<const N: usize> {
    /// The estimator's belief ([`Controller::explain`](crate::Controller::explain) only;
    /// `None` from [`explain_plan`]).
    pub prior: Option<PriorBelief<N>>,
    /// The root belief the search propagated (the prior after the planner's conversion).
    pub root: WeightedPoints<N>,
    /// The expected stage value at depth 0 (the same for every sequence with a state-only
    /// value function).
    pub root_value: f64,
    /// The plan's predicted beliefs, depths `1 ..= H`.
    pub plan: Vec<PlannedDepth<N>>,
    /// Per input (in input-set order): the exact best expected value of the sequences starting
    /// with it (of the policies starting with it, for a search that plans to look).
    pub input_values: Vec<f64>,
    /// For a search that plans to look ([`crate::branching`]): the measurement branches at
    /// each branching depth of the plan's path, `1 ..= K`; the plan follows the most probable
    /// branch. Empty for an open-loop search.
    pub branches: Vec<BranchingDepth<N>>,
}

/// The measurement branches of the plan's predicted belief at one branching depth.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchingDepth<const N: usize> {
    /// Depth `1 ..= K`.
    pub depth: usize,
    /// The branches, in the order the search evaluated them; their probabilities sum to 1.
    pub branches: Vec<ExplainedBranch<N>>,
    /// Index in [`branches`](Self::branches) of the branch the plan follows (the first of the
    /// largest probability).
    pub followed: usize,
}

/// One measurement branch, as the search valued it.
#[derive(Debug, Clone, PartialEq)]
pub struct ExplainedBranch<const N: usize> {
    /// Its probability.
    pub probability: f64,
    /// The representative measurement.
    pub measurement: Vec<f64>,
    /// The posterior belief after it (reduced as the search propagates it).
    pub posterior: WeightedPoints<N>,
    /// The best expected value from the posterior on (`V_depth`, discounted from the root as
    /// the stage values are).
    pub value: f64,
    /// The best input after this measurement.
    pub input: usize,
}

/// A plan to explain has only indices into the input set.
pub(crate) fn check_plan_inputs(plan: &[usize], inputs: usize) -> Result<()> {
    match plan.iter().find(|&&u| u >= inputs) {
        Some(&bad) => Err(Error::InvalidParameter {
            name: "plan",
            reason: format!("input index {bad} is not below the input count {inputs}"),
        }),
        None => Ok(()),
    }
}

pub(crate) fn finite(v: f64, what: &'static str, step: usize) -> Result<f64> {
    if v.is_finite() { Ok(v) } else { Err(Error::NonFiniteValue { what, step }) }
}

/// Explains the plan `plan` (input indices, its length the horizon) found for `prior`: the
/// root belief, the plan's predicted beliefs per depth and the exact best value of every first
/// input (see the [module documentation](self)). Uses `propagator` as the search did (a
/// Monte-Carlo propagator must still carry the decision's seed).
///
/// # Errors
/// [`Error::ZeroHorizon`] for an empty plan, [`Error::EmptyInputSet`], an input index out of
/// range ([`Error::InvalidParameter`]), and the propagator's and search's errors.
///
/// ```
/// use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
/// use nmpc_tree::explain::explain_plan;
/// use nmpc_tree::{PointPropagator, SearchOptions, TreeSearch, ValueFunction};
/// struct Integrator;
/// impl DeterministicTransition<1> for Integrator {
///     type Input = f64;
///     fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> { x + Vector::<1>::new(*u) }
/// }
/// struct Target;
/// impl ValueFunction<1> for Target {
///     type Input = f64;
///     fn stage_value(&self, _: usize, x: &Vector<1>, _: &f64) -> f64 { -(x[0] - 3.0).abs() }
///     fn stage_upper_bound(&self, _: usize) -> f64 { 0.0 }
///     fn terminal_value(&self, x: &Vector<1>) -> f64 { -(x[0] - 3.0).abs() }
///     fn terminal_upper_bound(&self) -> f64 { 0.0 }
/// }
/// let mut p = PointPropagator::new(AdditiveNoise::new(Integrator, Matrix::<1>::identity())?);
/// let inputs = [-1.0, 0.0, 1.0];
/// let x0 = Vector::<1>::new(0.0);
/// let plan = TreeSearch::new(SearchOptions::new(3))?.plan(&mut p, &Target, &inputs, &x0)?;
/// let e = explain_plan(&mut p, &Target, &inputs, &x0, &plan.inputs)?;
/// assert_eq!(e.plan.iter().map(|d| d.predicted.points[0][0]).collect::<Vec<_>>(), [1.0, 2.0, 3.0]);
/// assert!((e.input_values[2] - plan.value).abs() < 1e-12); // the chosen input's value
/// assert!(e.input_values[0] < e.input_values[1] && e.input_values[1] < e.input_values[2]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn explain_plan<const N: usize, P, V>(
    propagator: &mut P,
    value: &V,
    inputs: &[P::Input],
    prior: &P::Prior,
    plan: &[usize],
) -> Result<Explanation<N>>
where
    P: Propagator<N>,
    P::Belief: BeliefPoints<N>,
    V: ValueFunction<N, Input = P::Input>,
{
    explain_plan_with(
        propagator,
        value,
        inputs,
        prior,
        plan,
        P::Belief::propagated_points,
        P::Belief::evaluated_points,
    )
}

/// [`explain_plan`] with the beliefs' points given as functions (a planner explains beliefs of
/// a type that need not implement [`BeliefPoints`]).
pub(crate) fn explain_plan_with<const N: usize, P, V>(
    propagator: &mut P,
    value: &V,
    inputs: &[P::Input],
    prior: &P::Prior,
    plan: &[usize],
    propagated_points: fn(&P::Belief) -> WeightedPoints<N>,
    evaluated_points: fn(&P::Belief) -> WeightedPoints<N>,
) -> Result<Explanation<N>>
where
    P: Propagator<N>,
    V: ValueFunction<N, Input = P::Input>,
{
    let horizon = plan.len();
    if horizon == 0 {
        return Err(Error::ZeroHorizon);
    }
    let first = inputs.first().ok_or(Error::EmptyInputSet)?;
    check_plan_inputs(plan, inputs.len())?;
    propagator.check_horizon(horizon)?;
    let state_only = value.stage_value_is_state_only();
    // The search evaluates a state-only stage value once per node, with the first input.
    let evaluated_with = |u: usize| if state_only { first } else { &inputs[u] };

    let (mut root, _) = propagator.root(prior, horizon)?;
    propagator.prepare_expansion(0, &mut root)?;
    let root_points = propagated_points(&root);
    let stage = |p: &P, depth: usize, b: &P::Belief, u: usize| {
        crate::search::expected_stage_value(p, value, depth, b, evaluated_with(u))
    };
    let root_value = finite(stage(propagator, 0, &root, plan[0]), "expected stage value", 0)?;

    // The plan, rolled out as the search expanded it.
    let mut depths = Vec::with_capacity(horizon);
    let mut current = root.clone();
    let mut next = root.clone();
    for (d, &u) in plan.iter().enumerate() {
        propagator.propagate(d, &current, &inputs[u], &mut next)?;
        let depth = d + 1;
        let predicted = evaluated_points(&next);
        let (propagated, expected_value) = if depth < horizon {
            propagator.prepare_expansion(depth, &mut next)?;
            let v = stage(propagator, depth, &next, plan[depth]);
            (Some(propagated_points(&next)), finite(v, "expected stage value", depth)?)
        } else {
            let v = crate::search::expected_terminal_value(&*propagator, value, depth, &next);
            (None, finite(v, "expected terminal value", depth)?)
        };
        depths.push(PlannedDepth { depth, input: u, predicted, propagated, expected_value });
        std::mem::swap(&mut current, &mut next);
    }

    // The exact best value below every root child.
    let mut input_values = Vec::with_capacity(inputs.len());
    let mut sub = if horizon > 1 { Some(TreeSearch::new(SearchOptions::new(horizon - 1))?) } else { None };
    let mut child = root.clone();
    for (u, input) in inputs.iter().enumerate() {
        let edge = finite(stage(propagator, 0, &root, u), "expected stage value", 0)?;
        propagator.propagate(0, &root, input, &mut child)?;
        let below = match sub.as_mut() {
            None => crate::search::expected_terminal_value(&*propagator, value, 1, &child),
            Some(search) => {
                propagator.prepare_expansion(1, &mut child)?;
                let mut shifted = Shifted { inner: &mut *propagator, by: 1 };
                search
                    .plan(&mut shifted, &ShiftedValue { inner: value, by: 1 }, inputs, &child)
                    .map_err(|e| whole_tree_error(e, 1))?
                    .value
            }
        };
        input_values.push(finite(edge + below, "expected value", 0)?);
    }
    Ok(Explanation {
        prior: None,
        root: root_points,
        root_value,
        plan: depths,
        input_values,
        branches: Vec::new(),
    })
}
