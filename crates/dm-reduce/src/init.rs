//! Initial positions for the optimisation, all in whitened coordinates.

use dirac_mixture::Vector;
use dirac_mixture::gaussian::{SampleKind, SetOptions, standard_normal_set};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// How the initial reduced set is chosen (in the input's whitened coordinates).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Init {
    /// Every `(M/L)`-th input component (indices `floor(i M / L)`), ignoring weights. Cheap;
    /// what KIT's library does by default.
    #[default]
    Strided,
    /// Weighted k-means++ seeding (`D^2` sampling with a fixed seed) followed by
    /// `lloyd_iterations` weighted Lloyd steps.
    KMeansPlusPlus {
        /// Seed of the `Xoshiro256PlusPlus` stream.
        seed: u64,
        /// Lloyd iterations after seeding (`0` keeps the seeds).
        lloyd_iterations: usize,
    },
    /// The LCD-optimal set of `L` points for the standard normal
    /// ([`dirac_mixture::gaussian`], kind `Optimal`): in the input's whitened coordinates this
    /// is the Gaussian with the input's mean and covariance. Computed once per `(D, L)` and
    /// cached for the process (the first use of a size costs one set optimisation).
    StandardNormal,
}

/// Writes `count` initial points (flat, point-major) into `out`.
///
/// # Errors
/// Only [`Init::StandardNormal`] can fail (from the set computation).
pub(crate) fn initial_points<const D: usize>(
    init: Init,
    points: &[Vector<D>],
    weights: &[f64],
    count: usize,
    out: &mut Vec<f64>,
    scratch: &mut Vec<f64>,
) -> crate::Result<()> {
    out.clear();
    match init {
        Init::StandardNormal => {
            let options = SetOptions { kind: SampleKind::Optimal, symmetric: false };
            let set = standard_normal_set(D, count, options)?;
            out.extend_from_slice(set.coordinates());
        }
        Init::Strided => {
            let m = points.len();
            for i in 0..count {
                out.extend_from_slice(points[i * m / count].as_slice());
            }
        }
        Init::KMeansPlusPlus { seed, lloyd_iterations } => {
            kmeans_plus_plus(points, weights, count, seed, out, scratch);
            for _ in 0..lloyd_iterations {
                lloyd_step(points, weights, out, scratch);
            }
        }
    }
    Ok(())
}

fn uniform01(rng: &mut Xoshiro256PlusPlus) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Index `j` with probability `p_j / sum p` (`p` non-negative, at least one positive).
fn sample_index(p: &[f64], total: f64, rng: &mut Xoshiro256PlusPlus) -> usize {
    let target = uniform01(rng) * total;
    let mut acc = 0.0;
    let mut last_positive = 0;
    for (j, &pj) in p.iter().enumerate() {
        if pj > 0.0 {
            acc += pj;
            last_positive = j;
            if acc > target {
                return j;
            }
        }
    }
    last_positive
}

fn squared_distance<const D: usize>(a: &[f64], b: &Vector<D>) -> f64 {
    a.iter().zip(b.iter()).map(|(x, y)| (x - y) * (x - y)).sum()
}

fn kmeans_plus_plus<const D: usize>(
    points: &[Vector<D>],
    weights: &[f64],
    count: usize,
    seed: u64,
    out: &mut Vec<f64>,
    nearest: &mut Vec<f64>,
) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let first = sample_index(weights, 1.0, &mut rng);
    out.extend_from_slice(points[first].as_slice());
    nearest.clear();
    nearest.extend(points.iter().map(|p| squared_distance(&out[0..D], p)));
    let mut score: Vec<f64> = Vec::with_capacity(points.len());
    for c in 1..count {
        score.clear();
        score.extend(nearest.iter().zip(weights).map(|(d, w)| d * w));
        let total: f64 = score.iter().sum();
        let next = if total > 0.0 {
            sample_index(&score, total, &mut rng)
        } else {
            // Fewer distinct points than requested: repeat (de-duplicated by the caller).
            c % points.len()
        };
        let start = out.len();
        out.extend_from_slice(points[next].as_slice());
        for (d, p) in nearest.iter_mut().zip(points) {
            *d = d.min(squared_distance(&out[start..start + D], p));
        }
    }
}

fn lloyd_step<const D: usize>(
    points: &[Vector<D>],
    weights: &[f64],
    centres: &mut [f64],
    acc: &mut Vec<f64>,
) {
    let count = centres.len() / D;
    acc.clear();
    acc.resize(count * (D + 1), 0.0);
    for (p, &w) in points.iter().zip(weights) {
        let mut best = 0;
        let mut best_d = f64::INFINITY;
        for c in 0..count {
            let d = squared_distance(&centres[c * D..(c + 1) * D], p);
            if d < best_d {
                best_d = d;
                best = c;
            }
        }
        let a = &mut acc[best * (D + 1)..(best + 1) * (D + 1)];
        for k in 0..D {
            a[k] += w * p[k];
        }
        a[D] += w;
    }
    for c in 0..count {
        let a = &acc[c * (D + 1)..(c + 1) * (D + 1)];
        if a[D] > 0.0 {
            for k in 0..D {
                centres[c * D + k] = a[k] / a[D];
            }
        }
    }
}

/// Moves `x` (flat, point-major) so that its plain mean is exactly `mean` up to rounding.
pub(crate) fn recentre<const D: usize>(x: &mut [f64], mean: &[f64; D]) {
    let l = x.len() / D;
    let mut m = [0.0; D];
    for i in 0..l {
        for k in 0..D {
            m[k] += x[i * D + k];
        }
    }
    for k in 0..D {
        let shift = mean[k] - m[k] / l as f64;
        for i in 0..l {
            x[i * D + k] += shift;
        }
    }
}

/// Separates coinciding points: two reduced points at exactly one position have identical
/// gradients and would never separate. Each later duplicate is moved by `spread` times a
/// deterministic direction that depends on its index only.
pub(crate) fn separate_duplicates<const D: usize>(x: &mut [f64], spread: f64) {
    let l = x.len() / D;
    for i in 1..l {
        let mut moved = 0u64;
        while (0..i).any(|j| (0..D).all(|k| x[i * D + k].to_bits() == x[j * D + k].to_bits())) && moved < 64 {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x5eed ^ ((i as u64) << 8) ^ moved);
            for k in 0..D {
                x[i * D + k] += spread * (2.0 * uniform01(&mut rng) - 1.0);
            }
            moved += 1;
        }
    }
}
