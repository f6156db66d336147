//! The Dirac-mixture propagator with a component schedule: PDS-SNMPC (progressive density
//! simplification) and constant-DM NMPC are the same type with different schedules.

use dirac_mixture::gaussian::{SampleKind, SetOptions, standard_normal};
use dirac_mixture::{DiracMixture, Matrix, Vector};
use dm_reduce::Reduce;
use estimators::TransitionModel;

use crate::factor::covariance_factor;
use crate::{Error, Propagator, Result, StepReport};

/// Number of noise Diracs `L_w` used when none is given. In a study of plan regret on a
/// walker-like problem (the project's docs/nmpc-tree.md in the repository), `L_w = 1` was
/// clearly worse, from `L_w = 4` on the regret no longer improved systematically while the
/// decision time grew about linearly with `L_w`, and 5 had the lowest mean regret.
pub const DEFAULT_NOISE_COMPONENTS: usize = 5;

/// How many Dirac components the belief has at each prediction depth.
///
/// Entry `i` is the component count of the belief at depth `i` (`i = 0` is the current
/// state). Once an entry is 1 every later entry must be 1: from there on the prediction is
/// deterministic (a single point pushed through the model with the noise at its mean).
///
/// ```
/// use nmpc_tree::ComponentSchedule;
/// assert_eq!(ComponentSchedule::pds().counts(), &[25, 20, 14, 8, 1, 1, 1]);
/// assert_eq!(ComponentSchedule::constant(20, 4)?.counts(), &[20, 20, 20, 20]);
/// assert!(ComponentSchedule::new(vec![10, 1, 3]).is_err());
/// # Ok::<(), nmpc_tree::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(try_from = "Vec<usize>", into = "Vec<usize>"))]
pub struct ComponentSchedule {
    counts: Vec<usize>,
}

impl TryFrom<Vec<usize>> for ComponentSchedule {
    type Error = Error;

    fn try_from(counts: Vec<usize>) -> Result<Self> {
        Self::new(counts)
    }
}

impl From<ComponentSchedule> for Vec<usize> {
    fn from(schedule: ComponentSchedule) -> Vec<usize> {
        schedule.counts
    }
}

impl ComponentSchedule {
    /// A schedule from its counts.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`schedule`) for an empty schedule, a zero count, or a count
    /// above 1 after a 1.
    pub fn new(counts: Vec<usize>) -> Result<Self> {
        let invalid = |reason: String| Err(Error::InvalidParameter { name: "schedule", reason });
        if counts.is_empty() {
            return invalid("needs at least one entry".into());
        }
        if let Some(i) = counts.iter().position(|&c| c == 0) {
            return invalid(format!("entry {i} is 0; every depth needs at least one component"));
        }
        if let Some(first_one) = counts.iter().position(|&c| c == 1)
            && let Some(k) = counts[first_one..].iter().position(|&c| c != 1)
        {
            return invalid(format!(
                "entry {} is {} after entry {first_one} reached 1 (the tail after 1 is deterministic)",
                first_one + k,
                counts[first_one + k]
            ));
        }
        Ok(Self { counts })
    }

    /// The paper's PDS-SNMPC schedule for `H = 7`: `[25, 20, 14, 8, 1, 1, 1]`.
    pub fn pds() -> Self {
        Self { counts: vec![25, 20, 14, 8, 1, 1, 1] }
    }

    /// `count` components at each of `horizon` depths (the paper's constant-DM NMPC:
    /// `constant(20, 4)`).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn constant(count: usize, horizon: usize) -> Result<Self> {
        Self::new(vec![count; horizon])
    }

    /// The counts.
    pub fn counts(&self) -> &[usize] {
        &self.counts
    }

    /// Whether the belief at `depth` is a deterministic point (the schedule has reached 1).
    pub fn is_deterministic_at(&self, depth: usize) -> bool {
        self.counts.get(depth).is_some_and(|&c| c == 1)
    }
}

/// Propagates Dirac mixtures along a [`ComponentSchedule`].
///
/// The belief propagated from depth `i` has `schedule[i]` Diracs. One step from depth `i`
/// with input `u`:
/// - if `schedule[i] == 1` (deterministic tail): the single point goes to `a(x, u, E{w})`;
/// - otherwise the Cartesian product of the depth-`i` mixture with the noise mixture (`L_w`
///   LCD-optimal samples of the Gaussian process noise, [`dirac_mixture::gaussian`]) is
///   pushed through the model: `schedule[i] * L_w` components, the exact Dirac-mixture
///   prediction. Expected values at depth `i + 1` are weighted sums over this prediction.
/// - Only when the search expands the child
///   ([`prepare_expansion`](Propagator::prepare_expansion)) is the prediction reduced to
///   `schedule[i + 1]` with the reducer, so children that are evaluated and then cut off by
///   the bound, and all nodes at depth `H`, never pay for a reduction. Reducing to 1
///   component is the prediction's mean (what every mean-preserving reducer returns),
///   computed directly; a reduction is skipped when the prediction is already small enough.
///
/// At depth 0 expected values use the prior as given; it is reduced to `schedule[0]` (e.g. a
/// particle set) when the root is expanded.
///
/// ```
/// use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
/// use nmpc_tree::{ComponentSchedule, DiracMixture, DiracMixturePropagator, Propagator};
/// # #[derive(Clone)]
/// # struct MeanReducer; // stands in for a dm-reduce reducer here
/// # impl dm_reduce::Reduce<1> for MeanReducer {
/// #     fn reduce(&mut self, input: &DiracMixture<1>, count: usize) -> dm_reduce::Result<dm_reduce::Reduction<1>> {
/// #         let pts: Vec<_> = input.points().chunks(input.len().div_ceil(count)).map(|c| {
/// #             c.iter().sum::<Vector<1>>() / c.len() as f64 }).collect();
/// #         let mixture = DiracMixture::uniform(pts)?;
/// #         Ok(dm_reduce::Reduction { mixture, report: dm_reduce::ReductionReport { distance: 0.0, iterations: 0, evaluations: 0, converged: true } })
/// #     }
/// #     fn reduce_from(&mut self, input: &DiracMixture<1>, init: &DiracMixture<1>) -> dm_reduce::Result<dm_reduce::Reduction<1>> { self.reduce(input, init.len()) }
/// # }
/// struct Shift;
/// impl DeterministicTransition<1> for Shift {
///     type Input = f64;
///     fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> { x + Vector::<1>::new(*u) }
/// }
/// let model = AdditiveNoise::new(Shift, Matrix::<1>::identity() * 0.04)?;
/// let schedule = ComponentSchedule::new(vec![4, 2, 1])?;
/// let mut p = DiracMixturePropagator::new(model, MeanReducer, schedule, 3)?;
/// let prior = DiracMixture::uniform((0..4).map(|i| Vector::<1>::new(i as f64)).collect())?;
/// let (mut x0, _) = p.root(&prior, 3)?;
/// p.prepare_expansion(0, &mut x0)?;
/// let mut x1 = x0.clone();
/// p.propagate(0, &x0, &1.0, &mut x1)?;
/// assert_eq!(x1.evaluated().len(), 12); // 4 x 3 Diracs: the prediction
/// p.prepare_expansion(1, &mut x1)?;
/// let reduced = x1.propagated().ok_or("not prepared")?;
/// assert_eq!(reduced.len(), 2); // reduced to schedule[1]
/// assert!((reduced.mean()[0] - 2.5).abs() < 1e-12);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct DiracMixturePropagator<M, R, const N: usize, const W: usize> {
    model: M,
    reducer: R,
    schedule: ComponentSchedule,
    noise: DiracMixture<W>,
    noise_mean: DiracMixture<W>,
    /// The Gaussian tail's standard-normal set ([`with_gaussian_tail`](Self::with_gaussian_tail));
    /// `None`: the paper's point tail.
    tail: Option<DiracMixture<N>>,
}

/// A node's belief for [`DiracMixturePropagator`]: the mixture its expected values are taken
/// over and, once the node is expanded, the (reduced) mixture that is propagated further.
#[derive(Debug, Clone, PartialEq)]
pub struct MixtureBelief<const N: usize> {
    evaluated: DiracMixture<N>,
    reduced: DiracMixture<N>,
    state: Reduced,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reduced {
    /// Not prepared for expansion yet.
    Pending,
    /// The evaluated mixture is propagated as it is (small enough already).
    Same,
    /// `reduced` holds the reduction.
    Ready,
}

impl<const N: usize> MixtureBelief<N> {
    fn new(evaluated: DiracMixture<N>) -> Self {
        // `reduced` is written before it is first read (state `Ready`), so a one-point
        // placeholder saves a copy of a large prior (the particle set at the root).
        let placeholder = DiracMixture::from_parts_unchecked(vec![evaluated.points()[0]], vec![1.0]);
        Self { reduced: placeholder, evaluated, state: Reduced::Pending }
    }

    /// The mixture expected values are taken over: the prior at depth 0, the unreduced
    /// prediction (Cartesian product with the noise mixture through the model) at depth >= 1,
    /// a single point in the deterministic tail.
    pub fn evaluated(&self) -> &DiracMixture<N> {
        &self.evaluated
    }

    /// The mixture propagated to the children (`schedule[depth]` components, or fewer if the
    /// evaluated mixture is that small), once the node has been prepared for expansion.
    pub fn propagated(&self) -> Option<&DiracMixture<N>> {
        match self.state {
            Reduced::Pending => None,
            Reduced::Same => Some(&self.evaluated),
            Reduced::Ready => Some(&self.reduced),
        }
    }
}

/// `count` LCD-optimal samples of `N(mean, cov)` (through a factor that exists for singular
/// `cov` too): moment-matched for `count > W`, distance-optimal otherwise; `count == 1` is the
/// mean.
pub(crate) fn noise_mixture<const W: usize>(
    mean: &Vector<W>,
    cov: &Matrix<W>,
    count: usize,
) -> Result<DiracMixture<W>> {
    if count == 0 {
        return Err(Error::InvalidParameter {
            name: "noise_components",
            reason: "must be at least 1".into(),
        });
    }
    if count == 1 {
        return Ok(DiracMixture::point(*mean)?);
    }
    let factor = covariance_factor(cov, "process noise")?;
    let standard = standard_normal::<W>(count, set_options(count, W))?;
    Ok(standard.affine(&factor, mean)?)
}

/// The standard-normal set of `count` points in `dim` dimensions: moment-matched when there
/// are more points than dimensions; below that the distance-optimal set (covariance slightly
/// too small, rank < `dim`) is the best available.
fn set_options(count: usize, dim: usize) -> SetOptions {
    if count > dim {
        SetOptions::default()
    } else {
        SetOptions { kind: SampleKind::Optimal, ..SetOptions::default() }
    }
}

/// The largest Gaussian tail ([`DiracMixturePropagator::with_gaussian_tail`]).
pub const MAX_TAIL_POINTS: usize = 1000;

/// Checks a Gaussian tail's size: 1 (the point tail) to [`MAX_TAIL_POINTS`].
pub(crate) fn check_tail_points(points: usize) -> Result<()> {
    if points == 0 || points > MAX_TAIL_POINTS {
        return Err(Error::InvalidParameter {
            name: "tail_points",
            reason: format!("must be from 1 (the point tail) to {MAX_TAIL_POINTS}, got {points}"),
        });
    }
    Ok(())
}

/// The standard-normal set of a Gaussian tail of `points` points (`None` for the point tail).
pub(crate) fn gaussian_tail<const N: usize>(points: usize) -> Result<Option<DiracMixture<N>>> {
    check_tail_points(points)?;
    if points == 1 {
        return Ok(None);
    }
    Ok(Some(standard_normal::<N>(points, set_options(points, N))?))
}

impl<M, R, const N: usize, const W: usize> DiracMixturePropagator<M, R, N, W>
where
    M: TransitionModel<N, W>,
    R: Reduce<N>,
{
    /// A propagator for `model` reducing with `reducer` along `schedule`, with
    /// `noise_components` (`L_w`) Diracs for the process noise.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `noise_components == 0` or an invalid noise covariance;
    /// errors of the Gaussian sampler.
    pub fn new(model: M, reducer: R, schedule: ComponentSchedule, noise_components: usize) -> Result<Self> {
        let mean = model.noise_mean();
        if mean.iter().any(|v| !v.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "process noise",
                reason: "mean is not finite".into(),
            });
        }
        let noise = noise_mixture(&mean, &model.noise_covariance(), noise_components)?;
        let noise_mean = DiracMixture::point(mean)?;
        Ok(Self { model, reducer, schedule, noise, noise_mean, tail: None })
    }

    /// A tail that keeps the spread: at the depths where the schedule has reached 1, instead of
    /// the paper's single point pushed through the model with the noise mean, the belief is
    /// `points` Diracs of the Gaussian moment-matched to the prediction (the LCD-optimal
    /// standard-normal set of `points` points, cached, mapped through a factor of the
    /// prediction's covariance: the same mean and covariance), propagated with the noise
    /// mixture as the head is. A tail step costs `points * L_w` transitions and one moment
    /// match, however long the tail: no reduction. `points == 1` is the paper's point tail.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`tail_points`) for 0 or more than 1000 points; errors of
    /// the Gaussian sampler.
    pub fn with_gaussian_tail(mut self, points: usize) -> Result<Self> {
        self.tail = gaussian_tail::<N>(points)?;
        Ok(self)
    }

    /// Points of the Gaussian tail (1: the paper's point tail).
    pub fn tail_points(&self) -> usize {
        self.tail.as_ref().map_or(1, DiracMixture::len)
    }

    /// The schedule.
    pub fn schedule(&self) -> &ComponentSchedule {
        &self.schedule
    }

    /// The noise mixture used in the product.
    pub fn noise(&self) -> &DiracMixture<W> {
        &self.noise
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The reducer (e.g. to read its own statistics).
    pub fn reducer(&self) -> &R {
        &self.reducer
    }
}

/// Reduces `input` to `count` components into `out` (a copy if it is small enough already).
fn reduce_to<const N: usize, R: Reduce<N>>(
    reducer: &mut R,
    input: &DiracMixture<N>,
    count: usize,
    out: &mut DiracMixture<N>,
) -> Result<StepReport> {
    if count >= input.len() {
        out.clone_from(input);
        return Ok(StepReport::default());
    }
    if count == 1 {
        *out = DiracMixture::point(input.mean())?;
    } else {
        *out = reducer.reduce(input, count)?.mixture;
    }
    Ok(StepReport { reductions: 1 })
}

impl<M, R, const N: usize, const W: usize> Propagator<N> for DiracMixturePropagator<M, R, N, W>
where
    M: TransitionModel<N, W>,
    R: Reduce<N>,
{
    type Input = M::Input;
    type Prior = DiracMixture<N>;
    type Belief = MixtureBelief<N>;

    fn check_horizon(&self, horizon: usize) -> Result<()> {
        if horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        if self.schedule.counts.len() < horizon {
            return Err(Error::ScheduleTooShort { len: self.schedule.counts.len(), horizon });
        }
        Ok(())
    }

    fn root(&mut self, prior: &DiracMixture<N>, horizon: usize) -> Result<(MixtureBelief<N>, StepReport)> {
        self.check_horizon(horizon)?;
        Ok((MixtureBelief::new(prior.clone()), StepReport::default()))
    }

    fn prepare_expansion(&mut self, depth: usize, belief: &mut MixtureBelief<N>) -> Result<StepReport> {
        if belief.state != Reduced::Pending {
            return Ok(StepReport::default());
        }
        let target = self.schedule.counts.get(depth).copied().unwrap_or(1);
        if target == 1
            && let Some(standard) = &self.tail
        {
            // The Gaussian tail: the prediction's moments, as `standard.len()` Diracs.
            let factor = covariance_factor(&belief.evaluated.covariance(), "predicted covariance")?;
            belief.reduced = standard.affine(&factor, &belief.evaluated.mean())?;
            belief.state = Reduced::Ready;
            return Ok(StepReport::default());
        }
        if target >= belief.evaluated.len() {
            belief.state = Reduced::Same;
            return Ok(StepReport::default());
        }
        let report = reduce_to(&mut self.reducer, &belief.evaluated, target, &mut belief.reduced)?;
        belief.state = Reduced::Ready;
        Ok(report)
    }

    fn propagate(
        &mut self,
        depth: usize,
        belief: &MixtureBelief<N>,
        input: &M::Input,
        out: &mut MixtureBelief<N>,
    ) -> Result<StepReport> {
        let source = belief.propagated().ok_or_else(|| Error::InvalidParameter {
            name: "belief",
            reason: format!("the node at depth {depth} was propagated before prepare_expansion"),
        })?;
        let model = &self.model;
        let point_tail = self.tail.is_none() && self.schedule.is_deterministic_at(depth);
        let noise = if point_tail { &self.noise_mean } else { &self.noise };
        if model.prefers_batches() {
            // The whole product (state-major, as `predict_into` visits it) in one model call.
            let mut xs = Vec::with_capacity(source.len() * noise.len());
            let mut ws = Vec::with_capacity(xs.capacity());
            for x in source.points() {
                for w in noise.points() {
                    xs.push(*x);
                    ws.push(*w);
                }
            }
            let mut next = Vec::with_capacity(xs.len());
            model.transition_batch(&xs, input, &ws, &mut next);
            if next.len() != xs.len() {
                return Err(Error::InvalidParameter {
                    name: "transition_batch",
                    reason: format!("returned {} states for {} inputs", next.len(), xs.len()),
                });
            }
            let mut next = next.into_iter();
            source.predict_into(
                noise,
                |_, _| next.next().unwrap_or_else(Vector::<N>::zeros),
                &mut out.evaluated,
            )?;
        } else {
            let step = |x: &Vector<N>, w: &Vector<W>| model.transition(x, input, w);
            source.predict_into(noise, step, &mut out.evaluated)?;
        }
        out.state = Reduced::Pending;
        Ok(StepReport::default())
    }

    fn expectation<F: FnMut(&Vector<N>) -> f64>(
        &self,
        _depth: usize,
        belief: &MixtureBelief<N>,
        f: F,
    ) -> f64 {
        belief.evaluated.expectation(f)
    }

    fn expectations<F: FnMut(&Vector<N>, &mut [f64])>(
        &self,
        _depth: usize,
        belief: &MixtureBelief<N>,
        f: F,
        out: &mut [f64],
    ) {
        belief.evaluated.expectations(f, out);
    }

    fn weighted_states<T, F: FnOnce(&[Vector<N>], &[f64]) -> T>(
        &self,
        _depth: usize,
        belief: &MixtureBelief<N>,
        f: F,
    ) -> T {
        f(belief.evaluated.points(), belief.evaluated.weights())
    }

    fn deterministic_point(&self, depth: usize, belief: &MixtureBelief<N>) -> Option<Vector<N>> {
        // From a depth whose schedule entry is 1 on, the prediction uses the noise mean only.
        let propagated = belief.propagated()?;
        (self.tail.is_none() && propagated.len() == 1 && self.schedule.is_deterministic_at(depth))
            .then(|| propagated.points()[0])
    }
}

/// Posterior weights below this fraction of the largest are dropped: their share of any
/// expectation is below rounding, and a reduction of a mixture dominated by a few Diracs with
/// a tail of vanishing weights is ill-conditioned for nothing.
const NEGLIGIBLE_POSTERIOR_WEIGHT: f64 = 1e-12;

impl<M, R, const N: usize, const W: usize> crate::branching::BranchingPropagator<N>
    for DiracMixturePropagator<M, R, N, W>
where
    M: TransitionModel<N, W>,
    R: Reduce<N>,
{
    /// The measurement branches of a predicted mixture `{(x_i, w_i)}`:
    /// - `count` representative measurements `z_j = h(r_j)` of representative states `r_j`: the
    ///   prediction's own Diracs when it has at most `count`, else its reduction to `count`
    ///   Diracs by the reducer (its mean for `count == 1`);
    /// - branch `j` stands for the measurements nearer to `z_j` than to the others in the
    ///   sensor's likelihood: a state's measurement falls into it with probability
    ///   `q_ij = p(z_j | x_i) / sum_k p(z_k | x_i)`, so its probability is
    ///   `p_j = sum_i w_i q_ij` (the branches' probabilities sum to 1);
    /// - its posterior is the prediction updated by the measurement `z_j` itself, weights
    ///   `w_i p(z_j | x_i)` normalised: the belief after the representative measurement of the
    ///   branch.
    ///
    /// So the expected value over the branches is a quadrature of the expectation over the
    /// predicted measurement density: each cell's probability times the value after its
    /// representative measurement. Likelihoods come from
    /// [`MeasurementModel::log_likelihoods`](estimators::MeasurementModel::log_likelihoods), so a state-dependent noise in an overridden
    /// likelihood is honoured; an invalid value (NaN or `+inf`) counts as `-inf`, as in the
    /// particle filter. A state none of the `z_k` can come from (all `-inf`) has
    /// `q_ij = 1/count`; a measurement no state can give keeps the prediction as its
    /// posterior; branches of probability 0 are left out; posterior weights below `1e-12` of
    /// the largest are dropped.
    fn branch<S: estimators::MeasurementModel<N> + ?Sized>(
        &mut self,
        _depth: usize,
        predicted: &MixtureBelief<N>,
        sensor: &S,
        count: usize,
        out: &mut Vec<crate::branching::Branch<MixtureBelief<N>>>,
    ) -> Result<StepReport> {
        use estimators::LikelihoodWorkspace;
        use estimators::nalgebra::DVector;

        out.clear();
        if count == 0 {
            return Err(Error::InvalidParameter {
                name: "branching.measurements",
                reason: "must be at least 1".into(),
            });
        }
        let prediction = &predicted.evaluated;
        let n = prediction.len();
        let mut report = StepReport::default();
        let mut reduced = DiracMixture::point(prediction.points()[0])?;
        let representatives = if count >= n {
            prediction
        } else {
            report = reduce_to(&mut self.reducer, prediction, count, &mut reduced)?;
            &reduced
        };
        let m = representatives.len();
        let mut workspace = LikelihoodWorkspace::new(sensor)?;
        let mut z = DVector::zeros(sensor.measurement_dim());
        let mut measurements = Vec::with_capacity(m);
        // `q[j * n + i]`: log-likelihood of z_j at x_i, then the membership q_ij.
        let mut q = Vec::with_capacity(m * n);
        let mut row = Vec::with_capacity(n);
        for x in representatives.points() {
            sensor.measure_into(x, &mut z);
            if z.iter().any(|v| !v.is_finite()) {
                return Err(Error::NonFiniteState {
                    what: "predicted measurement of a representative state",
                });
            }
            sensor.log_likelihoods(prediction.points(), &z, &mut workspace, &mut row);
            if row.len() != n {
                return Err(Error::InvalidParameter {
                    name: "log_likelihoods",
                    reason: format!("returned {} values for {n} states", row.len()),
                });
            }
            q.extend_from_slice(&row);
            measurements.push(z.clone());
        }
        // The posteriors' weights, before `q` turns into memberships.
        let mut posteriors = Vec::with_capacity(m);
        for j in 0..m {
            let l = &q[j * n..(j + 1) * n];
            let top = l.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
            let weights: Vec<f64> = if top.is_finite() {
                prediction
                    .weights()
                    .iter()
                    .zip(l)
                    .map(|(w, v)| if v.is_finite() { w * (v - top).exp() } else { 0.0 })
                    .collect()
            } else {
                prediction.weights().to_vec()
            };
            posteriors.push(weights);
        }
        for i in 0..n {
            let top =
                (0..m).map(|j| q[j * n + i]).filter(|l| l.is_finite()).fold(f64::NEG_INFINITY, f64::max);
            if !top.is_finite() {
                (0..m).for_each(|j| q[j * n + i] = 1.0 / m as f64);
                continue;
            }
            let mut total = 0.0;
            for j in 0..m {
                let l = q[j * n + i];
                let e = if l.is_finite() { (l - top).exp() } else { 0.0 };
                q[j * n + i] = e;
                total += e;
            }
            (0..m).for_each(|j| q[j * n + i] /= total);
        }
        for (j, (measurement, joint)) in measurements.into_iter().zip(posteriors).enumerate() {
            let memberships = &q[j * n..(j + 1) * n];
            let probability: f64 = prediction.weights().iter().zip(memberships).map(|(w, q)| w * q).sum();
            if probability.is_nan() || probability <= 0.0 {
                continue;
            }
            let largest = joint.iter().copied().fold(0.0, f64::max);
            let mut points = Vec::with_capacity(n);
            let mut weights = Vec::with_capacity(n);
            for (p, x) in joint.iter().zip(prediction.points()) {
                if *p > NEGLIGIBLE_POSTERIOR_WEIGHT * largest {
                    points.push(*x);
                    weights.push(*p);
                }
            }
            let mixture = DiracMixture::new(points, weights)?;
            out.push(crate::branching::Branch {
                probability,
                measurement,
                belief: MixtureBelief::new(mixture),
            });
        }
        Ok(report)
    }
}
