//! The deterministic propagator: a point estimate pushed through the model with the noise at
//! its mean (deterministic NMPC on the particle-filter mean).

use dirac_mixture::Vector;
use estimators::TransitionModel;

use crate::{Error, Propagator, Result, StepReport};

/// Propagates a point `x' = a(x, u, E{w})`; expected values are plain evaluations.
///
/// ```
/// use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
/// use nmpc_tree::{PointPropagator, Propagator};
/// struct Shift;
/// impl DeterministicTransition<1> for Shift {
///     type Input = f64;
///     fn apply(&self, x: &Vector<1>, u: &f64) -> Vector<1> { x + Vector::<1>::new(*u) }
/// }
/// let mut p = PointPropagator::new(AdditiveNoise::new(Shift, Matrix::<1>::identity())?);
/// let (x0, _) = p.root(&Vector::<1>::new(1.0), 3)?;
/// let mut x1 = x0;
/// p.propagate(0, &x0, &2.0, &mut x1)?;
/// assert_eq!(x1[0], 3.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct PointPropagator<M, const N: usize, const W: usize> {
    model: M,
    noise_mean: Vector<W>,
}

impl<M: TransitionModel<N, W>, const N: usize, const W: usize> PointPropagator<M, N, W> {
    /// A point propagator for `model`.
    pub fn new(model: M) -> Self {
        let noise_mean = model.noise_mean();
        Self { model, noise_mean }
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }
}

pub(crate) fn check_finite<const N: usize>(x: &Vector<N>, what: &'static str) -> Result<()> {
    if x.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(Error::NonFiniteState { what }) }
}

impl<M: TransitionModel<N, W>, const N: usize, const W: usize> Propagator<N> for PointPropagator<M, N, W> {
    type Input = M::Input;
    type Prior = Vector<N>;
    type Belief = Vector<N>;

    fn check_horizon(&self, _horizon: usize) -> Result<()> {
        Ok(())
    }

    fn root(&mut self, prior: &Vector<N>, _horizon: usize) -> Result<(Vector<N>, StepReport)> {
        check_finite(prior, "prior point")?;
        Ok((*prior, StepReport::default()))
    }

    fn propagate(
        &mut self,
        _depth: usize,
        belief: &Vector<N>,
        input: &M::Input,
        out: &mut Vector<N>,
    ) -> Result<StepReport> {
        let next = self.model.transition(belief, input, &self.noise_mean);
        check_finite(&next, "predicted point")?;
        *out = next;
        Ok(StepReport::default())
    }

    fn expectation<F: FnMut(&Vector<N>) -> f64>(&self, _depth: usize, belief: &Vector<N>, mut f: F) -> f64 {
        f(belief)
    }

    fn expectations<F: FnMut(&Vector<N>, &mut [f64])>(
        &self,
        _depth: usize,
        belief: &Vector<N>,
        mut f: F,
        out: &mut [f64],
    ) {
        f(belief, out);
    }

    fn weighted_states<T, F: FnOnce(&[Vector<N>], &[f64]) -> T>(
        &self,
        _depth: usize,
        belief: &Vector<N>,
        f: F,
    ) -> T {
        f(std::slice::from_ref(belief), &[1.0])
    }

    fn deterministic_point(&self, _depth: usize, belief: &Vector<N>) -> Option<Vector<N>> {
        Some(*belief)
    }
}
