//! The reduction objective: the modified Cramér-von Mises distance between an equally weighted
//! set of `L` points and a fixed weighted target of `M` points, with its gradient and Hessian.
//!
//! With the means of both sets equal, the distance of `dirac_mixture::distance` does not depend
//! on `b_max` and reads ([`Form::MeanMatched`](dirac_mixture::distance::Form))
//!
//! `D(x) = (pi^(N/2) / 8) [ w^2 sum_ab phi(T_ab) - 2 w sum_aj v_j phi(T_aj) + sum_ij v_i v_j phi(T_ij) ]`
//!
//! with `phi(T) = T ln T`, `w = 1/L`, `T` the squared distance of a pair and all sums over
//! ordered pairs. This module evaluates exactly that formula (the same one the `dirac-mixture`
//! crate implements generically) with a kernel specialised for the hot loop of a reduction:
//! the target is stored in lane-blocked structure-of-arrays form, padded with zero-weight
//! points, so the `L x M` cross term runs as straight-line code over blocks of [`LANES`] pairs
//! that the compiler vectorises; the logarithm is branch-free (the private `ln_positive`); the
//! target's self term (`O(M^2)`) is computed once per target and cached; the reduced set's
//! equal weights are folded into constants.
//!
//! The gradient returned is the plain (unconstrained) gradient of `D`; the reducer projects
//! it onto the fixed-mean subspace.

use dirac_mixture::fastmath::ln_positive;
use dirac_mixture::{DiracMixture, Vector};

/// Number of pairs processed together in the cross-term kernel.
pub const LANES: usize = 8;

/// Squared distances are clamped to this before taking logarithms: `phi(T) -> 0` and
/// `ln(T) d -> 0` as `T -> 0`, and the clamp reproduces both limits to far below rounding.
const T_FLOOR: f64 = 1e-300;

/// Reduced sets up to this size keep their diagonal Hessian blocks on the stack while the
/// fused evaluation accumulates them (larger ones allocate once per evaluation).
const DIAGONAL_ON_STACK: usize = 32;

/// Pairwise sum of the lanes (fixed order, so deterministic).
#[inline(always)]
fn lane_sum(a: &[f64; LANES]) -> f64 {
    ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))
}

#[derive(Debug, Clone, Copy)]
struct Block<const D: usize> {
    y: [[f64; LANES]; D],
    v: [f64; LANES],
}

/// The reduction objective for one fixed target mixture, with its cached constants.
///
/// Positions of the reduced set are passed as a flat slice, point-major
/// (`x[i * D + k]` is coordinate `k` of point `i`), which is the layout the L-BFGS solver uses.
///
/// ```
/// use dm_reduce::objective::Objective;
/// use dirac_mixture::{DiracMixture, Vector, distance::{distance, Form}};
/// let target = DiracMixture::uniform(vec![
///     Vector::<2>::new(-1.0, 0.0), Vector::<2>::new(1.0, 0.0),
///     Vector::<2>::new(0.0, -1.0), Vector::<2>::new(0.0, 1.0),
/// ])?;
/// let mut objective = Objective::new();
/// objective.set_target(&target);
/// let x = [-0.5, -0.5, 0.5, 0.5];
/// let mut grad = [0.0; 4];
/// let value = objective.value_gradient(&x, &mut grad);
/// let reduced = DiracMixture::uniform(vec![Vector::<2>::new(-0.5, -0.5), Vector::<2>::new(0.5, 0.5)])?;
/// let reference = distance(&reduced, &target, Form::MeanMatched)?;
/// assert!((value - reference).abs() < 1e-12);
/// # Ok::<(), dirac_mixture::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Objective<const D: usize> {
    blocks: Vec<Block<D>>,
    target_len: usize,
    target_mean: [f64; D],
    /// `sum_ij v_i v_j phi(T_ij)` over ordered pairs.
    target_self: f64,
    /// `pi^(N/2) / 8`.
    prefactor: f64,
    /// Once set, every evaluation returns NaN at once (the solvers then stop).
    cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl<const D: usize> Default for Objective<D> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const D: usize> Objective<D> {
    /// Makes every later evaluation return NaN at once when `flag` is set (`None`: never).
    pub(crate) fn set_cancel(&mut self, flag: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>) {
        self.cancel = flag;
    }

    fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// An objective without a target (set one with [`set_target`](Self::set_target)).
    pub fn new() -> Self {
        Self {
            blocks: Vec::new(),
            target_len: 0,
            target_mean: [0.0; D],
            target_self: 0.0,
            prefactor: dirac_mixture::distance::pi_factor(D) / 8.0,
            cancel: None,
        }
    }

    /// Sets the target mixture and computes its cached self term (`O(M^2)`). Reuses the
    /// workspace's buffers: no allocation once they have grown to the target size.
    pub fn set_target(&mut self, target: &DiracMixture<D>) {
        self.set_target_points(target.points().iter().copied(), target.weights());
    }

    /// [`set_target`](Self::set_target) from positions and (normalised) weights given
    /// separately, e.g. positions mapped on the fly into whitened coordinates.
    pub(crate) fn set_target_points(&mut self, points: impl Iterator<Item = Vector<D>>, weights: &[f64]) {
        let m = weights.len();
        self.target_len = m;
        self.blocks.clear();
        self.blocks.resize(m.div_ceil(LANES), Block { y: [[0.0; LANES]; D], v: [0.0; LANES] });
        let mut mean = [0.0; D];
        for (j, (p, &v)) in points.zip(weights).enumerate() {
            let block = &mut self.blocks[j / LANES];
            let lane = j % LANES;
            block.v[lane] = v;
            for k in 0..D {
                block.y[k][lane] = p[k];
                mean[k] += v * p[k];
            }
        }
        self.target_mean = mean;
        self.target_self = self.compute_target_self();
    }

    /// Number of target components.
    pub fn target_len(&self) -> usize {
        self.target_len
    }

    /// Weighted mean of the target.
    pub fn target_mean(&self) -> Vector<D> {
        Vector::<D>::from(self.target_mean)
    }

    /// The target's own term of the distance, `(pi^(N/2)/8) sum_ij v_i v_j phi(T_ij)`.
    pub fn target_self_term(&self) -> f64 {
        self.prefactor * self.target_self
    }

    fn target_point(&self, j: usize) -> ([f64; D], f64) {
        let block = &self.blocks[j / LANES];
        let lane = j % LANES;
        let mut p = [0.0; D];
        for (k, pk) in p.iter_mut().enumerate() {
            *pk = block.y[k][lane];
        }
        (p, block.v[lane])
    }

    /// `sum_ij v_i v_j phi(T_ij)`: each unordered pair once (blocks from the row's own block on,
    /// lanes at or before the row masked out), doubled.
    fn compute_target_self(&self) -> f64 {
        pulp::Arch::new().dispatch(TargetSelf(self))
    }

    #[inline(always)]
    fn compute_target_self_impl(&self) -> f64 {
        let mut total = 0.0;
        for i in 0..self.target_len {
            // O(M^2) for a large target (seconds at 20 000 points): cancellable by rows.
            if i % 256 == 0 && self.cancelled() {
                return f64::NAN;
            }
            let (yi, vi) = self.target_point(i);
            if vi == 0.0 {
                continue;
            }
            let first = i / LANES;
            let mut row = [0.0; LANES];
            for (b, block) in self.blocks[first..].iter().enumerate() {
                let mut v = block.v;
                if b == 0 {
                    for (lane, vl) in v.iter_mut().enumerate() {
                        if first * LANES + lane <= i {
                            *vl = 0.0;
                        }
                    }
                }
                for lane in 0..LANES {
                    let mut t = 0.0;
                    for k in 0..D {
                        let d = yi[k] - block.y[k][lane];
                        t = d.mul_add(d, t);
                    }
                    let tl = t.max(T_FLOOR);
                    row[lane] = (v[lane] * tl).mul_add(ln_positive(tl), row[lane]);
                }
            }
            total += vi * lane_sum(&row);
        }
        2.0 * total
    }

    /// Cross sums of one reduced point against the whole target:
    /// `sum_j v_j phi(T_ij)` and `sum_j v_j ln(T_ij) (x_i - y_j)`.
    #[inline(always)]
    fn cross_row(&self, xi: &[f64; D]) -> (f64, [f64; D]) {
        let mut acc_phi = [0.0; LANES];
        let mut acc_g = [[0.0; LANES]; D];
        for block in &self.blocks {
            // One fused loop over the lanes, so the loop vectoriser maps lanes to SIMD lanes.
            for lane in 0..LANES {
                let mut d = [0.0; D];
                let mut t = 0.0;
                for k in 0..D {
                    d[k] = xi[k] - block.y[k][lane];
                    t = d[k].mul_add(d[k], t);
                }
                let tl = t.max(T_FLOOR);
                let vl = block.v[lane] * ln_positive(tl);
                acc_phi[lane] = vl.mul_add(tl, acc_phi[lane]);
                for k in 0..D {
                    acc_g[k][lane] = vl.mul_add(d[k], acc_g[k][lane]);
                }
            }
        }
        let mut g = [0.0; D];
        for k in 0..D {
            g[k] = lane_sum(&acc_g[k]);
        }
        (lane_sum(&acc_phi), g)
    }

    /// `sum_j v_j K(T_ij, x_i - y_j)` with `K(T, d) = ln(T) I + 2 d d^T / T`, blocked like
    /// [`cross_row`](Self::cross_row).
    #[inline(always)]
    fn cross_hessian_row(&self, xi: &[f64; D]) -> [[f64; D]; D] {
        // Half-width accumulators: D (D + 1) / 2 + 1 of them at full width would not fit in the
        // vector registers and spill in the inner loop.
        const HALF: usize = LANES / 2;
        let mut acc_ln = [0.0; HALF];
        let mut acc_dd = [[[0.0; HALF]; D]; D];
        for block in &self.blocks {
            for half in 0..2 {
                for h in 0..HALF {
                    let lane = half * HALF + h;
                    let mut d = [0.0; D];
                    let mut t = 0.0;
                    for k in 0..D {
                        d[k] = xi[k] - block.y[k][lane];
                        t = d[k].mul_add(d[k], t);
                    }
                    let tl = t.max(T_FLOOR);
                    acc_ln[h] = block.v[lane].mul_add(ln_positive(tl), acc_ln[h]);
                    let q = 2.0 * block.v[lane] / tl;
                    for r in 0..D {
                        let qd = q * d[r];
                        for c in r..D {
                            acc_dd[r][c][h] = qd.mul_add(d[c], acc_dd[r][c][h]);
                        }
                    }
                }
            }
        }
        let half_sum = |a: &[f64; HALF]| (a[0] + a[1]) + (a[2] + a[3]);
        let mut k = [[0.0; D]; D];
        let ln_sum = half_sum(&acc_ln);
        for r in 0..D {
            for c in r..D {
                k[r][c] = half_sum(&acc_dd[r][c]);
                k[c][r] = k[r][c];
            }
            k[r][r] += ln_sum;
        }
        k
    }

    /// Value, gradient and Hessian sums of one reduced point against the whole target in one
    /// pass (the pair's distance and logarithm are shared): `sum_j v_j phi(T_ij)`,
    /// `sum_j v_j ln(T_ij) (x_i - y_j)` and `sum_j v_j K(T_ij, x_i - y_j)`.
    #[inline(always)]
    fn cross_all_row(&self, xi: &[f64; D]) -> (f64, [f64; D], [[f64; D]; D]) {
        // Half-width accumulators, as in `cross_hessian_row`, so they stay in registers.
        const HALF: usize = LANES / 2;
        let mut acc_phi = [0.0; HALF];
        let mut acc_g = [[0.0; HALF]; D];
        let mut acc_ln = [0.0; HALF];
        let mut acc_dd = [[[0.0; HALF]; D]; D];
        for block in &self.blocks {
            for half in 0..2 {
                for h in 0..HALF {
                    let lane = half * HALF + h;
                    let mut d = [0.0; D];
                    let mut t = 0.0;
                    for k in 0..D {
                        d[k] = xi[k] - block.y[k][lane];
                        t = d[k].mul_add(d[k], t);
                    }
                    let tl = t.max(T_FLOOR);
                    let vl = block.v[lane] * ln_positive(tl);
                    acc_phi[h] = vl.mul_add(tl, acc_phi[h]);
                    acc_ln[h] += vl;
                    for k in 0..D {
                        acc_g[k][h] = vl.mul_add(d[k], acc_g[k][h]);
                    }
                    let q = 2.0 * block.v[lane] / tl;
                    for r in 0..D {
                        let qd = q * d[r];
                        for c in r..D {
                            acc_dd[r][c][h] = qd.mul_add(d[c], acc_dd[r][c][h]);
                        }
                    }
                }
            }
        }
        let half_sum = |a: &[f64; HALF]| (a[0] + a[1]) + (a[2] + a[3]);
        let mut g = [0.0; D];
        let mut k = [[0.0; D]; D];
        let ln_sum = half_sum(&acc_ln);
        for r in 0..D {
            g[r] = half_sum(&acc_g[r]);
            for c in r..D {
                k[r][c] = half_sum(&acc_dd[r][c]);
                k[c][r] = k[r][c];
            }
            k[r][r] += ln_sum;
        }
        (half_sum(&acc_phi), g, k)
    }

    /// Value, gradient and exact Hessian in one pass over the pairs (cheaper than
    /// [`value_gradient`](Self::value_gradient) plus [`hessian`](Self::hessian), which share
    /// every distance and logarithm). Same layouts as those two; the value agrees with
    /// [`value_gradient`](Self::value_gradient) to rounding (the sums are grouped differently).
    pub fn value_gradient_hessian(&self, x: &[f64], grad: &mut [f64], hess: &mut [f64]) -> f64 {
        if self.cancelled() {
            grad.fill(f64::NAN);
            hess.fill(f64::NAN);
            return f64::NAN;
        }
        pulp::Arch::new().dispatch(ValueGradientHessian { objective: self, x, grad, hess })
    }

    #[inline(always)]
    fn value_gradient_hessian_impl(&self, x: &[f64], grad: &mut [f64], hess: &mut [f64]) -> f64 {
        let n = x.len();
        debug_assert!(n > 0 && n.is_multiple_of(D) && grad.len() == n && hess.len() == n * n);
        let l = n / D;
        let w = 1.0 / l as f64;
        let scale = 4.0 * self.prefactor * w;
        grad.iter_mut().for_each(|g| *g = 0.0);
        let mut mean = [0.0; D];
        for i in 0..l {
            for k in 0..D {
                mean[k] += x[i * D + k];
            }
        }
        mean.iter_mut().for_each(|m| *m *= w);
        let add = |hess: &mut [f64], bi: usize, bj: usize, f: f64, k: &[[f64; D]; D]| {
            for r in 0..D {
                for c in 0..D {
                    hess[(bj * D + c) * n + bi * D + r] += f * k[r][c];
                }
            }
        };
        // Every block of the Hessian is written: an off-diagonal block (a, b) gets exactly one
        // pair's term (stored, `0.0 +` keeping the sign of zero that accumulation from zero
        // gives), the diagonal blocks accumulate in a small buffer in the order a full matrix
        // would, so no zero fill and no scattered read-modify-write per pair.
        let mut on_stack = [[[0.0f64; D]; D]; DIAGONAL_ON_STACK];
        let mut on_heap = Vec::new();
        let diagonal: &mut [[[f64; D]; D]] = if l <= DIAGONAL_ON_STACK {
            &mut on_stack[..l]
        } else {
            on_heap.resize(l, [[0.0f64; D]; D]);
            &mut on_heap
        };
        let mut self_phi = 0.0;
        for a in 0..l {
            for b in (a + 1)..l {
                let mut d = [0.0; D];
                let mut t = 0.0;
                for k in 0..D {
                    d[k] = x[a * D + k] - x[b * D + k];
                    t += d[k] * d[k];
                }
                let t = t.max(T_FLOOR);
                let ln_t = ln_positive(t);
                self_phi += t * ln_t;
                let two_over_t = 2.0 / t;
                let mut k = [[0.0; D]; D];
                for r in 0..D {
                    grad[a * D + r] += ln_t * d[r];
                    grad[b * D + r] -= ln_t * d[r];
                    for c in 0..D {
                        k[r][c] = two_over_t * d[r] * d[c];
                    }
                    k[r][r] += ln_t;
                }
                let (on, off) = (scale * w, -scale * w);
                for r in 0..D {
                    for c in 0..D {
                        diagonal[a][r][c] += on * k[r][c];
                    }
                }
                for r in 0..D {
                    for c in 0..D {
                        diagonal[b][r][c] += on * k[r][c];
                    }
                }
                for r in 0..D {
                    for c in 0..D {
                        let v = 0.0 + off * k[r][c];
                        hess[(b * D + c) * n + a * D + r] = v;
                        hess[(a * D + c) * n + b * D + r] = v;
                    }
                }
            }
        }
        for (i, block) in diagonal.iter().enumerate() {
            for r in 0..D {
                for c in 0..D {
                    hess[(i * D + c) * n + i * D + r] = block[r][c];
                }
            }
        }
        let mut cross_phi = 0.0;
        for i in 0..l {
            let mut xi = [0.0; D];
            xi.copy_from_slice(&x[i * D..(i + 1) * D]);
            let (phi, g, k) = self.cross_all_row(&xi);
            cross_phi += phi;
            for r in 0..D {
                let gi = &mut grad[i * D + r];
                *gi = scale * (w * *gi - g[r] + (self.target_mean[r] - mean[r]));
            }
            add(hess, i, i, -scale, &k);
        }
        for bi in 0..l {
            for bj in 0..l {
                for r in 0..D {
                    hess[(bj * D + r) * n + bi * D + r] -= scale * w;
                }
            }
        }
        self.prefactor * (2.0 * w * w * self_phi - 2.0 * w * cross_phi + self.target_self)
    }

    /// Distance of the equally weighted set `x` (flat, point-major) to the target, writing the
    /// gradient with respect to `x` into `grad` (same layout).
    ///
    /// `x.len()` must be a non-zero multiple of `D` and `grad.len() == x.len()` (checked in debug
    /// builds; the reducer guarantees it).
    pub fn value_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        // Compiled once per instruction set (AVX2+FMA where available, else the baseline) and
        // chosen at run time. Every path performs the same IEEE operations in the same order
        // (fused multiply-adds only where written as `mul_add`, which is exactly rounded
        // everywhere), so results are bit-identical across machines.
        if self.cancelled() {
            grad.fill(f64::NAN);
            return f64::NAN;
        }
        pulp::Arch::new().dispatch(ValueGradient { objective: self, x, grad })
    }

    #[inline(always)]
    fn value_gradient_impl(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        debug_assert!(!x.is_empty() && x.len().is_multiple_of(D) && grad.len() == x.len());
        let l = x.len() / D;
        let w = 1.0 / l as f64;
        let point = |i: usize| -> [f64; D] {
            let mut p = [0.0; D];
            p.copy_from_slice(&x[i * D..(i + 1) * D]);
            p
        };
        grad.iter_mut().for_each(|g| *g = 0.0);
        let mut mean = [0.0; D];
        for i in 0..l {
            for k in 0..D {
                mean[k] += x[i * D + k];
            }
        }
        mean.iter_mut().for_each(|m| *m *= w);
        // Reduced set with itself: each unordered pair once; grad holds sum_b ln(T_ib)(x_i - x_b).
        let mut self_phi = 0.0;
        for a in 0..l {
            let xa = point(a);
            for b in (a + 1)..l {
                let mut d = [0.0; D];
                let mut t = 0.0;
                for k in 0..D {
                    d[k] = xa[k] - x[b * D + k];
                    t += d[k] * d[k];
                }
                let t = t.max(T_FLOOR);
                let ln_t = ln_positive(t);
                self_phi += t * ln_t;
                for k in 0..D {
                    grad[a * D + k] += ln_t * d[k];
                    grad[b * D + k] -= ln_t * d[k];
                }
            }
        }
        let mut cross_phi = 0.0;
        let scale = 4.0 * self.prefactor * w;
        for i in 0..l {
            let (phi, g) = self.cross_row(&point(i));
            cross_phi += phi;
            for k in 0..D {
                // The "+1" of phi'(T) = ln T + 1 sums to (mean_y - mean_x) for every point.
                let gi = &mut grad[i * D + k];
                *gi = scale * (w * *gi - g[k] + (self.target_mean[k] - mean[k]));
            }
        }
        self.prefactor * (2.0 * w * w * self_phi - 2.0 * w * cross_phi + self.target_self)
    }

    /// Value only (same cost as [`value_gradient`](Self::value_gradient) minus the gradient
    /// accumulation; used for reporting).
    pub fn value(&self, x: &[f64], scratch: &mut [f64]) -> f64 {
        self.value_gradient(x, scratch)
    }

    /// Exact Hessian of the distance with respect to `x` (flat, point-major), written densely
    /// and column-major into `hess` (`n x n`, `n = x.len()`).
    pub fn hessian(&self, x: &[f64], hess: &mut [f64]) {
        if self.cancelled() {
            hess.fill(f64::NAN);
            return;
        }
        pulp::Arch::new().dispatch(Hessian { objective: self, x, hess })
    }

    #[inline(always)]
    fn hessian_impl(&self, x: &[f64], hess: &mut [f64]) {
        let n = x.len();
        debug_assert!(n > 0 && n.is_multiple_of(D) && hess.len() == n * n);
        let l = n / D;
        let w = 1.0 / l as f64;
        let scale = 4.0 * self.prefactor * w;
        hess.iter_mut().for_each(|h| *h = 0.0);
        // K(T, d) = ln(T) I + 2 d d^T / T is the Jacobian of ln(T) d with respect to d.
        let pair_block = |d: &[f64; D], t: f64| -> [[f64; D]; D] {
            let t = t.max(T_FLOOR);
            let ln_t = ln_positive(t);
            let two_over_t = 2.0 / t;
            let mut k = [[0.0; D]; D];
            for r in 0..D {
                for c in 0..D {
                    k[r][c] = two_over_t * d[r] * d[c];
                }
                k[r][r] += ln_t;
            }
            k
        };
        let add = |hess: &mut [f64], bi: usize, bj: usize, f: f64, k: &[[f64; D]; D]| {
            for r in 0..D {
                for c in 0..D {
                    hess[(bj * D + c) * n + bi * D + r] += f * k[r][c];
                }
            }
        };
        for a in 0..l {
            for b in (a + 1)..l {
                let mut d = [0.0; D];
                let mut t = 0.0;
                for k in 0..D {
                    d[k] = x[a * D + k] - x[b * D + k];
                    t += d[k] * d[k];
                }
                let k = pair_block(&d, t);
                add(hess, a, a, scale * w, &k);
                add(hess, b, b, scale * w, &k);
                add(hess, a, b, -scale * w, &k);
                add(hess, b, a, -scale * w, &k);
            }
        }
        for i in 0..l {
            let mut xi = [0.0; D];
            xi.copy_from_slice(&x[i * D..(i + 1) * D]);
            let acc = self.cross_hessian_row(&xi);
            add(hess, i, i, -scale, &acc);
        }
        // d(-mean_x)/dx_b = -w I for every block pair.
        for bi in 0..l {
            for bj in 0..l {
                for r in 0..D {
                    hess[(bj * D + r) * n + bi * D + r] -= scale * w;
                }
            }
        }
    }
}

// Kernel entry points as `pulp::WithSimd` operations: `with_simd` is inlined into pulp's
// `#[target_feature]` functions, so the whole kernel is compiled for each instruction set.
// (A closure passed to `dispatch` is not inlined there and would run baseline code.)

struct TargetSelf<'a, const D: usize>(&'a Objective<D>);

impl<const D: usize> pulp::WithSimd for TargetSelf<'_, D> {
    type Output = f64;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> f64 {
        self.0.compute_target_self_impl()
    }
}

struct ValueGradient<'a, const D: usize> {
    objective: &'a Objective<D>,
    x: &'a [f64],
    grad: &'a mut [f64],
}

impl<const D: usize> pulp::WithSimd for ValueGradient<'_, D> {
    type Output = f64;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> f64 {
        self.objective.value_gradient_impl(self.x, self.grad)
    }
}

struct ValueGradientHessian<'a, const D: usize> {
    objective: &'a Objective<D>,
    x: &'a [f64],
    grad: &'a mut [f64],
    hess: &'a mut [f64],
}

impl<const D: usize> pulp::WithSimd for ValueGradientHessian<'_, D> {
    type Output = f64;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> f64 {
        self.objective.value_gradient_hessian_impl(self.x, self.grad, self.hess)
    }
}

struct Hessian<'a, const D: usize> {
    objective: &'a Objective<D>,
    x: &'a [f64],
    hess: &'a mut [f64],
}

impl<const D: usize> pulp::WithSimd for Hessian<'_, D> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.objective.hessian_impl(self.x, self.hess)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::synthetic::random_mixture;
    use dirac_mixture::distance::{Form, distance, self_term};

    fn flat<const D: usize>(dm: &DiracMixture<D>) -> Vec<f64> {
        dm.points().iter().flat_map(|p| p.iter().copied().collect::<Vec<_>>()).collect()
    }

    fn check_dim<const D: usize>() {
        for (m, l, seed) in [(37usize, 5usize, 1u64), (9, 4, 2), (64, 11, 3)] {
            let (target, _) = random_mixture::<D>(m, seed).whiten();
            let mut objective = Objective::<D>::new();
            objective.set_target(&target);
            // Reference self term from dirac-mixture (its generic implementation).
            let reference_self = self_term(&target, Form::MeanMatched).unwrap();
            assert!(
                (objective.target_self_term() - reference_self).abs()
                    <= 1e-12 * reference_self.abs().max(1.0)
            );
            // A reduced set with the target's mean (where MeanMatched is the distance).
            // (In the target's scale: far-away points make the objective a difference of huge
            // numbers and finite differences meaningless.)
            let mut x = flat(&random_mixture::<D>(l, seed + 100).whiten().0);
            crate::init::recentre::<D>(&mut x, &objective.target_mean().into());
            let reduced =
                DiracMixture::uniform(x.chunks(D).map(Vector::<D>::from_column_slice).collect()).unwrap();
            let mut grad = vec![0.0; x.len()];
            let value = objective.value_gradient(&x, &mut grad);
            let reference = distance(&reduced, &target, Form::MeanMatched).unwrap();
            assert!((value - reference).abs() <= 1e-12 * reference.abs().max(1e-3), "{value} vs {reference}");
            // Full gradient against central differences (off the constraint too).
            let h = 1e-6;
            let mut scratch = vec![0.0; x.len()];
            for i in 0..x.len() {
                let mut xp = x.clone();
                xp[i] += h;
                let mut xm = x.clone();
                xm[i] -= h;
                let fd =
                    (objective.value(&xp, &mut scratch) - objective.value(&xm, &mut scratch)) / (2.0 * h);
                assert!(
                    (fd - grad[i]).abs() <= 1e-7 * (1.0 + grad[i].abs()),
                    "D={D} grad[{i}]: {} vs fd {fd}",
                    grad[i]
                );
            }
            // Hessian against central differences of the gradient.
            let n = x.len();
            let mut hess = vec![0.0; n * n];
            objective.hessian(&x, &mut hess);
            let mut gp = vec![0.0; n];
            let mut gm = vec![0.0; n];
            for c in 0..n {
                let mut xp = x.clone();
                xp[c] += h;
                let mut xm = x.clone();
                xm[c] -= h;
                objective.value_gradient(&xp, &mut gp);
                objective.value_gradient(&xm, &mut gm);
                for r in 0..n {
                    let fd = (gp[r] - gm[r]) / (2.0 * h);
                    let an = hess[c * n + r];
                    assert!((fd - an).abs() <= 1e-5 * (1.0 + an.abs()), "H[{r},{c}]: {an} vs fd {fd}");
                }
            }
        }
    }

    #[test]
    fn value_gradient_and_hessian_match_reference_and_finite_differences() {
        check_dim::<1>();
        check_dim::<2>();
        check_dim::<3>();
        check_dim::<4>();
    }

    #[test]
    fn fused_value_gradient_hessian_matches_separate_kernels() {
        fn check<const D: usize>() {
            let (target, _) = random_mixture::<D>(53, 7).whiten();
            let mut objective = Objective::<D>::new();
            objective.set_target(&target);
            let x = flat(&random_mixture::<D>(6, 8).whiten().0);
            let n = x.len();
            let (mut g1, mut g2) = (vec![0.0; n], vec![0.0; n]);
            let (mut h1, mut h2) = (vec![0.0; n * n], vec![0.0; n * n]);
            let v1 = objective.value_gradient(&x, &mut g1);
            objective.hessian(&x, &mut h1);
            let v2 = objective.value_gradient_hessian(&x, &mut g2, &mut h2);
            assert!((v1 - v2).abs() <= 1e-13 * v1.abs().max(1.0), "D={D}: {v1} vs {v2}");
            for (a, b) in g1.iter().zip(&g2).chain(h1.iter().zip(&h2)) {
                assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()), "D={D}: {a} vs {b}");
            }
        }
        check::<1>();
        check::<2>();
        check::<3>();
        check::<4>();
    }

    #[test]
    fn coinciding_points_give_finite_value_and_gradient() {
        let target =
            DiracMixture::uniform(vec![Vector::<2>::new(0.0, 0.0), Vector::<2>::new(1.0, 0.0)]).unwrap();
        let mut objective = Objective::<2>::new();
        objective.set_target(&target);
        // Both reduced points on a target point and on each other.
        let x = [0.0, 0.0, 0.0, 0.0];
        let mut grad = [0.0; 4];
        let value = objective.value_gradient(&x, &mut grad);
        assert!(value.is_finite() && grad.iter().all(|g| g.is_finite()));
        let mut hess = [0.0; 16];
        objective.hessian(&x, &mut hess);
        assert!(hess.iter().all(|h| h.is_finite()));
    }
}
