//! A small built-in walker-like problem shared by the bench and the L_w study (the binaries
//! `noise_components_study` and `reduction_profile` of `crates/pds-lab` include this file): the paper's
//! motion model (1) in millimetres, its noise and input set, and a paper-style value on a
//! straight reference path with two disc obstacles (one beside the path forming a narrow
//! passage, one on it).
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::PI;

use estimators::{AdditiveNoise, DeterministicTransition, Matrix, Vector};
use nmpc_tree::{DiracMixture, ValueFunction};

/// x' = x + v cos(phi + dphi), y' = y + v sin(phi + dphi), phi' = phi + dphi.
#[derive(Debug, Clone)]
pub struct Walker;

impl DeterministicTransition<3> for Walker {
    type Input = [f64; 2];
    fn apply(&self, x: &Vector<3>, u: &[f64; 2]) -> Vector<3> {
        let heading = x[2] + u[1];
        Vector::<3>::new(x[0] + u[0] * heading.cos(), x[1] + u[0] * heading.sin(), heading)
    }
    fn jacobian(&self, x: &Vector<3>, u: &[f64; 2]) -> Matrix<3> {
        let heading = x[2] + u[1];
        Matrix::<3>::new(1.0, 0.0, -u[0] * heading.sin(), 0.0, 1.0, u[0] * heading.cos(), 0.0, 0.0, 1.0)
    }
}

/// The paper's noise: sigma = 3.5 mm, 3.5 mm, 1 deg.
pub fn model() -> AdditiveNoise<Walker, 3> {
    let s = Vector::<3>::new(3.5, 3.5, 1f64.to_radians());
    AdditiveNoise::new(Walker, Matrix::<3>::from_diagonal(&s.component_mul(&s))).unwrap()
}

/// The paper's inputs: 60 mm straight, +25 deg, -25 deg.
pub fn inputs() -> Vec<[f64; 2]> {
    vec![[60.0, 0.0], [60.0, 25f64.to_radians()], [60.0, -25f64.to_radians()]]
}

/// Paper-style value on the path y = 0 (direction +x): -4 inside an obstacle disc, else
/// C_m + C_d + C_alpha = -0.1 - 0.1 |y| / 200 - 0.1 alpha^2 / pi.
#[derive(Debug, Clone)]
pub struct PathValue {
    /// Disc obstacles: (centre, radius) in mm.
    pub obstacles: Vec<([f64; 2], f64)>,
}

impl Default for PathValue {
    fn default() -> Self {
        // A disc on the path at x = 300 mm and one just beside it leaving a narrow gap.
        Self { obstacles: vec![([300.0, 10.0], 45.0), ([310.0, -95.0], 35.0)] }
    }
}

impl PathValue {
    /// The value of a pose (state only).
    pub fn pose_value(&self, x: &Vector<3>) -> f64 {
        for (c, r) in &self.obstacles {
            let (dx, dy) = (x[0] - c[0], x[1] - c[1]);
            if dx * dx + dy * dy < r * r {
                return -4.0;
            }
        }
        let alpha = (x[2] + PI).rem_euclid(2.0 * PI) - PI;
        -0.1 - 0.1 * x[1].abs() / 200.0 - 0.1 * alpha * alpha / PI
    }
}

impl ValueFunction<3> for PathValue {
    type Input = [f64; 2];
    fn stage_value(&self, _step: usize, x: &Vector<3>, _u: &[f64; 2]) -> f64 {
        self.pose_value(x)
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
    fn stage_value_is_state_only(&self) -> bool {
        true
    }
}

/// A particle-filter-like belief: `count` equally weighted poses around `center` with
/// standard deviations `std` (deterministic quasi-random points through Box-Muller).
pub fn belief(center: [f64; 3], std: [f64; 3], count: usize) -> DiracMixture<3> {
    let halton = |mut i: usize, base: usize| {
        let (mut f, mut r) = (1.0, 0.0);
        while i > 0 {
            f /= base as f64;
            r += f * (i % base) as f64;
            i /= base;
        }
        r
    };
    let points = (1..=count)
        .map(|j| {
            let (u1, u2, u3, u4) = (halton(j, 2), halton(j, 3), halton(j, 5), halton(j, 7));
            let r1 = (-2.0 * u1.ln()).sqrt();
            let r2 = (-2.0 * u3.ln()).sqrt();
            Vector::<3>::new(
                center[0] + std[0] * r1 * (2.0 * PI * u2).cos(),
                center[1] + std[1] * r1 * (2.0 * PI * u2).sin(),
                center[2] + std[2] * r2 * (2.0 * PI * u4).cos(),
            )
        })
        .collect();
    DiracMixture::uniform(points).unwrap()
}

/// The start used by the bench: 120 mm before the obstacles, 10 mm estimation spread.
pub fn start_belief(count: usize) -> DiracMixture<3> {
    belief([120.0, 0.0, 0.0], [10.0, 10.0, 2f64.to_radians()], count)
}
