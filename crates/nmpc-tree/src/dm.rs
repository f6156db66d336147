//! The Dirac-mixture propagator with a component schedule: PDS-SNMPC (progressive density
//! simplification) and constant-DM NMPC are the same type with different schedules.

use dirac_mixture::gaussian::{SampleKind, SetOptions, standard_normal};
use dirac_mixture::{DiracMixture, Matrix, Vector};
use dm_reduce::Reduce;
use estimators::TransitionModel;

use crate::factor::covariance_factor;
use crate::{Error, Propagator, Result, StepReport};

/// Number of noise Diracs `L_w` used when none is given (chosen by the study in
/// `docs/nmpc-tree.md`).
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
pub struct ComponentSchedule {
    counts: Vec<usize>,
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
/// One step from depth `i` with input `u`:
/// - if `schedule[i] == 1` (deterministic tail): the single point goes to `a(x, u, E{w})`;
/// - otherwise the Cartesian product of the belief with the noise mixture (`L_w` LCD-optimal
///   samples of the Gaussian process noise, [`dirac_mixture::gaussian`]) is pushed through
///   the model (`schedule[i] * L_w` components), then reduced to `schedule[i + 1]` with the
///   reducer. Reducing to 1 component is the product's mean (what every mean-preserving
///   reducer returns), computed directly. A reduction is skipped when the product is already
///   small enough.
/// - The belief at depth `H` is only evaluated with the terminal value, never propagated, so
///   it is the unreduced product (more accurate and cheaper than reducing it); after a
///   deterministic tail it is a point.
///
/// A prior with more than `schedule[0]` components (e.g. a particle set) is reduced to
/// `schedule[0]` by [`root`](Propagator::root).
///
/// Expected values are weighted sums over the Diracs.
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
/// let (x0, _) = p.root(&prior, 3)?;
/// let mut x1 = x0.clone();
/// p.propagate(0, &x0, &1.0, &mut x1)?;
/// assert_eq!(x1.len(), 2); // 4 x 3 = 12 Diracs reduced to 2
/// assert!((x1.mean()[0] - 2.5).abs() < 1e-12);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct DiracMixturePropagator<M, R, const N: usize, const W: usize> {
    model: M,
    reducer: R,
    schedule: ComponentSchedule,
    noise: DiracMixture<W>,
    noise_mean: DiracMixture<W>,
    product: DiracMixture<N>,
    horizon: usize,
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
    // Moment matching needs more points than dimensions; below that the distance-optimal set
    // (covariance slightly too small, rank < W) is the best available.
    let options = if count > W {
        SetOptions::default()
    } else {
        SetOptions { kind: SampleKind::Optimal, ..SetOptions::default() }
    };
    let standard = standard_normal::<W>(count, options)?;
    Ok(standard.affine(&factor, mean)?)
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
        let product = DiracMixture::point(Vector::<N>::zeros())?;
        Ok(Self { model, reducer, schedule, noise, noise_mean, product, horizon: 0 })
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
    type Belief = DiracMixture<N>;

    fn check_horizon(&self, horizon: usize) -> Result<()> {
        if horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        if self.schedule.counts.len() < horizon {
            return Err(Error::ScheduleTooShort { len: self.schedule.counts.len(), horizon });
        }
        Ok(())
    }

    fn root(&mut self, prior: &DiracMixture<N>, horizon: usize) -> Result<(DiracMixture<N>, StepReport)> {
        self.check_horizon(horizon)?;
        self.horizon = horizon;
        let mut out = prior.clone();
        let report = reduce_to(&mut self.reducer, prior, self.schedule.counts[0], &mut out)?;
        Ok((out, report))
    }

    fn propagate(
        &mut self,
        depth: usize,
        belief: &DiracMixture<N>,
        input: &M::Input,
        out: &mut DiracMixture<N>,
    ) -> Result<StepReport> {
        let model = &self.model;
        let step = |x: &Vector<N>, w: &Vector<W>| model.transition(x, input, w);
        if self.schedule.is_deterministic_at(depth) {
            belief.predict_into(&self.noise_mean, step, out)?;
            return Ok(StepReport::default());
        }
        if depth + 1 >= self.horizon {
            belief.predict_into(&self.noise, step, out)?;
            return Ok(StepReport::default());
        }
        belief.predict_into(&self.noise, step, &mut self.product)?;
        let target = self.schedule.counts[depth + 1];
        if target >= self.product.len() {
            // Nothing to reduce: hand the product over and keep `out`'s buffers for next time.
            std::mem::swap(out, &mut self.product);
            Ok(StepReport::default())
        } else {
            reduce_to(&mut self.reducer, &self.product, target, out)
        }
    }

    fn expectation<F: FnMut(&Vector<N>) -> f64>(&self, _depth: usize, belief: &DiracMixture<N>, f: F) -> f64 {
        belief.expectation(f)
    }

    fn preview<F: FnMut(&Vector<N>) -> f64>(
        &self,
        _depth: usize,
        belief: &DiracMixture<N>,
        input: &M::Input,
        mut f: F,
    ) -> Option<f64> {
        let w = &self.noise_mean.points()[0];
        Some(belief.expectation(|x| f(&self.model.transition(x, input, w))))
    }
}
