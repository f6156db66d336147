//! Shared toy problems for the integration tests: a unicycle-like nonlinear model, a pose
//! value with an obstacle and an input cost, and a simple deterministic reducer.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::HashMap;

use dm_reduce::{Reduce, Reduction, ReductionReport};
use estimators::nalgebra::DVector;
use estimators::{
    AdditiveNoise, DeterministicTransition, Matrix, MeasurementModel, MeasurementNoise, TransitionModel,
    Vector,
};
use nmpc_tree::search::SearchObserver;
use nmpc_tree::{DiracMixture, ValueFunction};

/// Linear model x' = A x + (0, 0, u) + w.
#[derive(Debug, Clone)]
pub struct Linear;
pub const A: [f64; 9] = [1.0, 0.1, 0.0, 0.0, 1.0, 0.1, 0.05, 0.0, 0.9];
impl DeterministicTransition<3> for Linear {
    type Input = f64;
    fn apply(&self, x: &Vector<3>, u: &f64) -> Vector<3> {
        Matrix::<3>::from_row_slice(&A) * x + Vector::<3>::new(0.0, 0.0, *u)
    }
    fn jacobian(&self, _x: &Vector<3>, _u: &f64) -> Matrix<3> {
        Matrix::<3>::from_row_slice(&A)
    }
}

/// Unicycle: state (x, y, heading), input (step length, turn); turn first, then step.
#[derive(Debug, Clone)]
pub struct Unicycle;

impl DeterministicTransition<3> for Unicycle {
    type Input = [f64; 2];
    fn apply(&self, x: &Vector<3>, u: &[f64; 2]) -> Vector<3> {
        let heading = x[2] + u[1];
        Vector::<3>::new(x[0] + u[0] * heading.cos(), x[1] + u[0] * heading.sin(), heading)
    }
}

pub type Model = AdditiveNoise<Unicycle, 3>;

pub fn model(noise_std: [f64; 3]) -> Model {
    let cov = Matrix::<3>::from_diagonal(&Vector::<3>::new(
        noise_std[0].powi(2),
        noise_std[1].powi(2),
        noise_std[2].powi(2),
    ));
    AdditiveNoise::new(Unicycle, cov).unwrap()
}

/// A model with non-additive noise: the step length is scaled by (1 + w_0), the turn
/// perturbed by w_1 (noise dimension 2 < state dimension 3).
#[derive(Debug, Clone)]
pub struct SlippyUnicycle;

impl TransitionModel<3, 2> for SlippyUnicycle {
    type Input = [f64; 2];
    fn transition(&self, x: &Vector<3>, u: &[f64; 2], w: &Vector<2>) -> Vector<3> {
        let heading = x[2] + u[1] + w[1];
        let step = u[0] * (1.0 + w[0]);
        Vector::<3>::new(x[0] + step * heading.cos(), x[1] + step * heading.sin(), heading)
    }
    fn noise_covariance(&self) -> Matrix<2> {
        Matrix::<2>::new(0.01, 0.0, 0.0, 0.004)
    }
}

/// Follow the line y = 0 in +x; -4 inside a disc obstacle; a small input cost on turning.
#[derive(Debug, Clone)]
pub struct ToyValue {
    pub obstacle: [f64; 2],
    pub radius: f64,
    pub turn_cost: f64,
}

impl ToyValue {
    pub fn pose_value(&self, x: &Vector<3>) -> f64 {
        let dx = x[0] - self.obstacle[0];
        let dy = x[1] - self.obstacle[1];
        if dx * dx + dy * dy < self.radius * self.radius {
            return -4.0;
        }
        -0.1 - 0.05 * x[1].abs() - 0.1 * x[2] * x[2] / std::f64::consts::PI
    }
}

impl ValueFunction<3> for ToyValue {
    type Input = [f64; 2];
    fn stage_value(&self, _step: usize, x: &Vector<3>, u: &[f64; 2]) -> f64 {
        self.pose_value(x) - self.turn_cost * u[1].abs()
    }
    fn stage_upper_bound(&self, _step: usize) -> f64 {
        -0.1
    }
    fn terminal_value(&self, x: &Vector<3>) -> f64 {
        self.pose_value(x)
    }
    fn terminal_upper_bound(&self) -> f64 {
        -0.1
    }
}

pub fn inputs(count: usize, step: f64, turn: f64) -> Vec<[f64; 2]> {
    // Straight, left, right, then sharper turns.
    let all = [[step, 0.0], [step, turn], [step, -turn], [step, 2.0 * turn], [step, -2.0 * turn]];
    all[..count].to_vec()
}

/// A deterministic, mean-preserving reducer for tests (stands in for dm-reduce's solvers):
/// sorts the components along the principal axis, merges consecutive runs of equal
/// cumulative weight into their weighted means, and shifts the equally weighted result onto
/// the input mean.
#[derive(Debug, Clone, Default)]
pub struct SortingReducer {
    pub calls: usize,
}

impl<const D: usize> Reduce<D> for SortingReducer {
    fn reduce(&mut self, input: &DiracMixture<D>, count: usize) -> dm_reduce::Result<Reduction<D>> {
        if count == 0 {
            return Err(dm_reduce::Error::ZeroCount);
        }
        self.calls += 1;
        let report = ReductionReport { distance: 0.0, iterations: 0, evaluations: 0, converged: true };
        if count >= input.len() {
            return Ok(Reduction { mixture: input.clone(), report });
        }
        let mean = input.mean();
        if count == 1 {
            return Ok(Reduction { mixture: DiracMixture::point(mean)?, report });
        }
        let cov = input.covariance();
        // Principal axis by power iteration (deterministic start).
        let mut axis = Vector::<D>::from_fn(|i, _| 1.0 + i as f64 * 0.1).normalize();
        for _ in 0..60 {
            let next = cov * axis;
            let norm = next.norm();
            if norm <= 1e-300 {
                break;
            }
            axis = next / norm;
        }
        let mut order: Vec<usize> = (0..input.len()).collect();
        let key: Vec<f64> = input.points().iter().map(|p| (p - mean).dot(&axis)).collect();
        order.sort_by(|&a, &b| key[a].total_cmp(&key[b]).then(a.cmp(&b)));
        let mut sums = vec![Vector::<D>::zeros(); count];
        let mut masses = vec![0.0; count];
        let mut cumulative = 0.0;
        for &j in &order {
            let w = input.weights()[j];
            let group = (((cumulative + 0.5 * w) * count as f64) as usize).min(count - 1);
            sums[group] += input.points()[j] * w;
            masses[group] += w;
            cumulative += w;
        }
        let mut points: Vec<Vector<D>> =
            sums.iter().zip(&masses).filter(|(_, m)| **m > 0.0).map(|(s, m)| s / *m).collect();
        while points.len() < count {
            points.push(mean);
        }
        let uniform_mean = points.iter().sum::<Vector<D>>() / points.len() as f64;
        let shift = mean - uniform_mean;
        points.iter_mut().for_each(|p| *p += shift);
        Ok(Reduction { mixture: DiracMixture::uniform(points)?, report })
    }

    fn reduce_from(
        &mut self,
        input: &DiracMixture<D>,
        init: &DiracMixture<D>,
    ) -> dm_reduce::Result<Reduction<D>> {
        self.reduce(input, init.len())
    }
}

/// Records every prune and every evaluated leaf.
#[derive(Debug, Default)]
pub struct Recorder {
    pub prunes: Vec<(Vec<usize>, f64, f64)>,
    pub leaves: HashMap<Vec<usize>, f64>,
}

impl SearchObserver for Recorder {
    fn on_prune(&mut self, prefix: &[usize], bound: f64, incumbent: f64) {
        self.prunes.push((prefix.to_vec(), bound, incumbent));
    }
    fn on_leaf(&mut self, sequence: &[usize], value: f64) {
        self.leaves.insert(sequence.to_vec(), value);
    }
}

/// A particle-like prior: `count` points around `center` on a deterministic spiral.
pub fn prior_mixture(center: [f64; 3], spread: f64, count: usize) -> DiracMixture<3> {
    let points = (0..count)
        .map(|j| {
            let t = j as f64 / count as f64;
            let angle = 2.399_963 * j as f64; // golden angle
            Vector::<3>::new(
                center[0] + spread * t.sqrt() * angle.cos(),
                center[1] + spread * t.sqrt() * angle.sin(),
                center[2] + 0.05 * (t - 0.5),
            )
        })
        .collect();
    DiracMixture::uniform(points).unwrap()
}

/// Ranges to the landmarks (0, 1) and (2, -1), 0.02 noise: the toy problems' sensor.
#[derive(Debug, Clone)]
pub struct Ranges;

impl MeasurementModel<3> for Ranges {
    fn measurement_dim(&self) -> usize {
        2
    }
    fn measure_into(&self, x: &Vector<3>, out: &mut DVector<f64>) {
        out[0] = x[0].hypot(x[1] - 1.0);
        out[1] = (x[0] - 2.0).hypot(x[1] + 1.0);
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::Diagonal(DVector::from_element(2, 0.02))
    }
}
