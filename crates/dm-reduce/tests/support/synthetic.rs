//! Reproducible synthetic inputs for dm-reduce's tests and benchmarks and for the research tools
//! of the workspace's unpublished `pds-lab` crate (the comparison with KIT's library).
//!
//! Not part of dm-reduce's API: the tests (`#[path]`), the benches (`#[path]`), the crate's unit
//! tests (`#[cfg(test)]` in `src/lib.rs`) and `pds-lab` include this one file.
//!
//! [`posterior_like`] imitates what the controller reduces: a weighted particle set of the
//! walking robot's state `(x mm, y mm, heading rad)` — curved (banana-shaped) in position,
//! correlated with the heading, coordinates in very different units, weights from a range
//! likelihood, a few duplicates as left by resampling.
#![allow(dead_code)] // every includer uses a different subset

use dirac_mixture::{DiracMixture, Vector};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

fn uniform01(rng: &mut Xoshiro256PlusPlus) -> f64 {
    ((rng.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
}

/// A standard-normal draw (Box-Muller; deterministic for a given stream).
fn normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
    let u1 = uniform01(rng);
    let u2 = uniform01(rng);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A weighted, non-Gaussian 3-D particle set of `m` components (`m >= 1`) from `seed`.
pub fn posterior_like(m: usize, seed: u64) -> DiracMixture<3> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let m = m.max(1);
    let mut points = Vec::with_capacity(m);
    let mut weights = Vec::with_capacity(m);
    while points.len() < m {
        let (a, b, c) = (normal(&mut rng), normal(&mut rng), normal(&mut rng));
        // Banana in (x, y): bend the lateral coordinate with the longitudinal one.
        let x = 400.0 + 12.0 * a;
        let y = 150.0 + 6.0 * b + 0.04 * (x - 400.0) * (x - 400.0) / 12.0;
        let heading = 0.3 + 0.02 * c + 0.0015 * (y - 150.0);
        let p = Vector::<3>::new(x, y, heading);
        // Range likelihood to a landmark at (420, 200) with sigma 5 mm, measured range 50 mm.
        let range = ((x - 420.0).powi(2) + (y - 200.0).powi(2)).sqrt();
        let w = (-0.5 * ((range - 50.0) / 15.0).powi(2)).exp() + 1e-3;
        points.push(p);
        weights.push(w);
        // Resampling leaves duplicates: repeat about one particle in ten.
        if points.len() < m && rng.next_u64() % 10 == 0 {
            points.push(p);
            weights.push(w);
        }
    }
    // Weights are positive and finite by construction.
    DiracMixture::new(points, weights).unwrap_or_else(|_| unreachable_mixture())
}

/// A correlated Gaussian particle set of `m` equally weighted components in (mm, mm, rad)
/// (`m >= 1`), as a Kalman-like belief gives.
pub fn gaussian_like(m: usize, seed: u64) -> DiracMixture<3> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let points = (0..m.max(1))
        .map(|_| {
            let (a, b, c) = (normal(&mut rng), normal(&mut rng), normal(&mut rng));
            Vector::<3>::new(400.0 + 15.0 * a, 150.0 + 6.0 * a + 8.0 * b, 0.3 + 0.003 * b + 0.03 * c)
        })
        .collect();
    DiracMixture::uniform(points).unwrap_or_else(|_| unreachable_mixture())
}

/// A two-mode weighted particle set (an ambiguous range measurement: the robot is on one of two
/// corridors) of `m` components (`m >= 1`) in (mm, mm, rad), modes of unequal mass.
pub fn bimodal(m: usize, seed: u64) -> DiracMixture<3> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut points = Vec::with_capacity(m.max(1));
    let mut weights = Vec::with_capacity(m.max(1));
    for _ in 0..m.max(1) {
        let (a, b, c) = (normal(&mut rng), normal(&mut rng), normal(&mut rng));
        let second = rng.next_u64() % 3 == 0;
        let (cx, cy, h) = if second { (460.0, 90.0, -0.2) } else { (400.0, 150.0, 0.3) };
        points.push(Vector::<3>::new(cx + 10.0 * a, cy + 5.0 * b + 3.0 * a, h + 0.04 * c));
        weights.push(0.5 + uniform01(&mut rng));
    }
    DiracMixture::new(points, weights).unwrap_or_else(|_| unreachable_mixture())
}

/// What a node of the PDS tree reduces: an equally weighted belief of `m / 5` poses (a banana),
/// each moved by one step of a unicycle-like walker under 5 deterministic noise samples (turn and
/// stride), so `m` components (rounded down to a multiple of 5, at least 5) in (mm, mm, rad)
/// that come in clusters of 5.
pub fn tree_node_like(m: usize, seed: u64) -> DiracMixture<3> {
    // A 5-point standard-normal-like set in (turn, stride) (symmetric, unit covariance).
    const NOISE: [(f64, f64); 5] = [(0.0, 0.0), (1.58, 0.0), (-1.58, 0.0), (0.0, 1.58), (0.0, -1.58)];
    let lx = (m / 5).max(1);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut points = Vec::with_capacity(5 * lx);
    for _ in 0..lx {
        let (a, b, c) = (normal(&mut rng), normal(&mut rng), normal(&mut rng));
        let x = 400.0 + 10.0 * a;
        let y = 150.0 + 5.0 * b + 0.03 * (x - 400.0) * (x - 400.0) / 10.0;
        let heading = 0.3 + 0.03 * c + 0.002 * (y - 150.0);
        for (turn, stride) in NOISE {
            let h = heading + 0.05 * turn;
            let s = 60.0 * (1.0 + 0.08 * stride);
            points.push(Vector::<3>::new(x + s * h.cos(), y + s * h.sin(), h));
        }
    }
    DiracMixture::uniform(points).unwrap_or_else(|_| unreachable_mixture())
}

/// The synthetic input kinds by name (for the benchmark tools): `posterior` ([`posterior_like`]),
/// `gaussian` ([`gaussian_like`]), `bimodal` ([`bimodal`]), `tree` ([`tree_node_like`]).
/// `None` for an unknown name.
pub fn by_kind(kind: &str, m: usize, seed: u64) -> Option<DiracMixture<3>> {
    match kind {
        "posterior" => Some(posterior_like(m, seed)),
        "gaussian" => Some(gaussian_like(m, seed)),
        "bimodal" => Some(bimodal(m, seed)),
        "tree" => Some(tree_node_like(m, seed)),
        _ => None,
    }
}

/// A random mixture of `m` components in `D` dimensions with coordinate scales spanning several
/// orders of magnitude and random positive weights (for property tests).
pub fn random_mixture<const D: usize>(m: usize, seed: u64) -> DiracMixture<D> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let scales: Vec<f64> = (0..D).map(|k| 10f64.powi(k as i32 * 2 - 1)).collect();
    let points: Vec<Vector<D>> = (0..m.max(1))
        .map(|_| Vector::<D>::from_fn(|k, _| scales[k] * (normal(&mut rng) + 0.5 * normal(&mut rng).powi(2))))
        .collect();
    let weights: Vec<f64> = points.iter().map(|_| 0.1 + uniform01(&mut rng)).collect();
    DiracMixture::new(points, weights).unwrap_or_else(|_| unreachable_mixture())
}

fn unreachable_mixture<const D: usize>() -> DiracMixture<D> {
    DiracMixture::from_parts_unchecked(vec![Vector::<D>::zeros()], vec![1.0])
}

#[cfg(test)]
mod tests {
    // Paths instead of a glob import: a harness-less bench compiles this module without its
    // `#[test]` functions, and an unused import would fail its lint run.
    #[test]
    fn sizes_and_weights_are_as_documented() {
        let dm = super::posterior_like(500, 7);
        assert_eq!(dm.len(), 500);
        assert!(!dm.is_uniform());
        let dm = super::gaussian_like(100, 3);
        assert_eq!(dm.len(), 100);
        assert!(dm.is_uniform());
        assert_eq!(super::bimodal(70, 3).len(), 70);
        assert_eq!(super::tree_node_like(125, 3).len(), 125);
        assert_eq!(super::random_mixture::<2>(40, 1).len(), 40);
        assert!(super::by_kind("tree", 40, 1).is_some_and(|dm| dm.len() == 40));
        assert!(super::by_kind("banana", 40, 1).is_none());
    }
}
