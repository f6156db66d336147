//! The distance-and-gradient kernel of the large-set solver: the formula of
//! `BQuadrature::distance` for equally weighted points, evaluated with vectorisable arithmetic.
//!
//! Pair part: with `z = T / (4 b_max^2)` the reduced pair integral and its derivative are
//! `I(T) - B^2/2 = (T/8) [ln z + gamma - 1 + sum_k (-1)^k z^k / (k (k+1)!)]` and
//! `I'(T) = -E1(z)/8 = (1/8) [ln z + gamma + sum_k (-1)^k z^k / (k k!)]` (the series of `E1` and
//! of `exp`, combined). Below [`Z_SERIES_MAX`] eight terms are exact to rounding; a pair beyond
//! it (points hundreds of standard deviations apart, only ever seen on wild line-search
//! trials) is evaluated with the exact scalar functions instead. The logarithm is the
//! branch-free [`ln_positive`], the Gaussian part's exponentials the branch-free
//! [`exp_nonpositive`]; coordinates are held structure-of-arrays so each row of pairs is a
//! straight loop over contiguous slices, and the whole kernel is compiled for the machine's
//! instruction set through `pulp` (AVX2 + FMA where present).

use super::BQuadrature;
use crate::distance::{pair_integral_reduced, pi_factor};
use crate::fastmath::{exp_nonpositive, ln_positive};
use crate::special::{EULER_GAMMA, expint_e1};

/// Largest `z = T / (4 b_max^2)` evaluated by the series (truncation below `2e-17` relative).
pub(super) const Z_SERIES_MAX: f64 = 0.05;

/// Squared distances are clamped to this before taking logarithms: `T ln T -> 0` and
/// `ln(T) d -> 0` as `T -> 0`, and the clamp reproduces both limits to far below rounding.
const T_FLOOR: f64 = 1e-300;

/// `(-1)^k / (k (k+1)!)`, `k = 1..=8`.
const S_VALUE: [f64; 8] = [
    -1.0 / 2.0,
    1.0 / 12.0,
    -1.0 / 72.0,
    1.0 / 480.0,
    -1.0 / 3_600.0,
    1.0 / 30_240.0,
    -1.0 / 282_240.0,
    1.0 / 2_903_040.0,
];
/// `(-1)^k / (k k!)`, `k = 1..=8`.
const S_SLOPE: [f64; 8] =
    [-1.0, 1.0 / 4.0, -1.0 / 18.0, 1.0 / 96.0, -1.0 / 600.0, 1.0 / 4_320.0, -1.0 / 35_280.0, 1.0 / 322_560.0];

/// Pairs evaluated together (the sums are kept per lane, then added in a fixed order).
const LANES: usize = 8;

/// Pairwise sum of the lanes (fixed order, so deterministic).
#[inline(always)]
fn lane_sum(a: &[f64; LANES]) -> f64 {
    ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))
}

/// `z * sum_k c_k z^(k-1)` by Horner.
#[inline(always)]
fn series(c: &[f64; 8], z: f64) -> f64 {
    let mut p = c[7];
    for k in (0..7).rev() {
        p = p.mul_add(z, c[k]);
    }
    p * z
}

/// Buffers of one problem size, allocated once.
#[derive(Debug, Clone)]
pub(super) struct SetKernel {
    dim: usize,
    count: usize,
    /// Coordinates, coordinate-major: `xs[k * count + j]`.
    xs: Vec<f64>,
    /// Gradient, same layout.
    gs: Vec<f64>,
    /// Per point: squared radius, then the Gaussian part's value and radial derivative.
    r: Vec<f64>,
    val: Vec<f64>,
    dr: Vec<f64>,
    /// Per pair of the current row: squared distance, reduced integral, derivative.
    t: Vec<f64>,
    ired: Vec<f64>,
    slope: Vec<f64>,
    /// Hessian blocks being accumulated: entry `(a, b)`, `a <= b`, of point `j` at
    /// `hs[pair_index(a, b) * count + j]`.
    hs: Vec<f64>,
}

/// Position of entry `(a, b)`, `a <= b`, among the `dim (dim + 1) / 2` entries of a symmetric
/// block stored by rows of its upper triangle.
#[inline(always)]
fn pair_index(dim: usize, a: usize, b: usize) -> usize {
    a * dim - a * (a + 1) / 2 + b
}

impl SetKernel {
    pub(super) fn new(dim: usize, count: usize) -> Self {
        Self {
            dim,
            count,
            xs: vec![0.0; dim * count],
            gs: vec![0.0; dim * count],
            r: vec![0.0; count],
            val: vec![0.0; count],
            dr: vec![0.0; count],
            t: vec![0.0; count],
            ired: vec![0.0; count],
            slope: vec![0.0; count],
            hs: Vec::new(),
        }
    }

    /// The diagonal `dim x dim` blocks of the distance's Hessian with respect to the
    /// coordinates of each equally weighted point of `pts` (point-major), into `blocks`
    /// (point `j`'s block row-major at `blocks[j * dim * dim..]`). Costs about as much as a
    /// gradient (`O(L^2 D^2)`).
    ///
    /// The Gaussian-Dirac part contributes `-4 w (v'(r) I + 2 v''(r) y y')` per point, the pair
    /// part `4 w^2 sum_j (I'(T) I + 2 I''(T) d d')` with `d = y_i - y_j`, `I'(T) = -E1(z)/8` and
    /// `2 I''(T) = e^(-z) / (4 T)`, `z = T / (4 b_max^2)`.
    pub(super) fn hessian_blocks(&mut self, quad: &BQuadrature, pts: &[f64], blocks: &mut [f64]) {
        pulp::Arch::new().dispatch(Blocks { kernel: self, quad, pts, blocks });
    }

    #[inline(always)]
    fn hessian_blocks_impl(&mut self, quad: &BQuadrature, pts: &[f64], blocks: &mut [f64]) {
        let (n, l) = (self.dim, self.count);
        let w = 1.0 / l as f64;
        let entries = n * (n + 1) / 2;
        for j in 0..l {
            for k in 0..n {
                self.xs[k * l + j] = pts[j * n + k];
            }
        }
        self.hs.clear();
        self.hs.resize(entries * l, 0.0);
        // Per point: the sum of I'(T) over its pairs (the isotropic part), in `val`.
        self.val.iter_mut().for_each(|v| *v = 0.0);
        let inv4b2 = 0.25 / (quad.b_max * quad.b_max);
        let ln_inv4b2 = inv4b2.ln();
        for i in 0..l.saturating_sub(1) {
            let m = l - i - 1;
            let t = &mut self.t[..m];
            squared_distances_after(&self.xs, l, n, i, t);
            // slope = I'(T), ired (reused) = e^(-z) / (4 T).
            let (curv, slope) = (&mut self.ired[..m], &mut self.slope[..m]);
            for ((t, c), s) in t.iter_mut().zip(curv.iter_mut()).zip(slope.iter_mut()) {
                *t = t.max(T_FLOOR);
                let z = *t * inv4b2;
                // e^(-z) by four terms below the series bound (error below z^4 / 24 = 3e-7).
                let (slope, e) = if z <= Z_SERIES_MAX {
                    (
                        0.125 * (ln_positive(*t) + ln_inv4b2 + EULER_GAMMA + series(&S_SLOPE, z)),
                        1.0 - z * (1.0 - z * (0.5 - z * (1.0 / 6.0))),
                    )
                } else {
                    (-0.125 * expint_e1(z), exp_nonpositive(-z))
                };
                *s = slope;
                *c = 0.25 * e / *t;
            }
            let (vi, vj) = self.val.split_at_mut(i + 1);
            let mut row = 0.0;
            for (v, s) in vj.iter_mut().zip(slope.iter()) {
                *v += s;
                row += s;
            }
            vi[i] += row;
            for a in 0..n {
                let xa = &self.xs[a * l..(a + 1) * l];
                for b in a..n {
                    let xb = &self.xs[b * l..(b + 1) * l];
                    let (xai, xbi) = (xa[i], xb[i]);
                    let h = &mut self.hs[pair_index(n, a, b) * l..(pair_index(n, a, b) + 1) * l];
                    let (hi, hj) = h.split_at_mut(i + 1);
                    let mut acc = 0.0;
                    for (((h, xaj), xbj), c) in
                        hj.iter_mut().zip(&xa[i + 1..]).zip(&xb[i + 1..]).zip(curv.iter())
                    {
                        let f = c * (xai - xaj) * (xbi - xbj);
                        acc += f;
                        *h += f;
                    }
                    hi[i] += acc;
                }
            }
        }
        let kf = pi_factor(n);
        let pair = 4.0 * w * w;
        for j in 0..l {
            let y = &pts[j * n..(j + 1) * n];
            let r: f64 = y.iter().map(|v| v * v).sum();
            let (mut dr, mut d2r) = (0.0, 0.0);
            for &(wb, phi, c) in &quad.nodes {
                let e = exp_nonpositive(phi - r * c);
                dr -= wb * c * e;
                d2r += wb * c * c * e;
            }
            let block = &mut blocks[j * n * n..(j + 1) * n * n];
            for a in 0..n {
                for b in a..n {
                    let mut h = -8.0 * w * d2r * y[a] * y[b] + pair * self.hs[pair_index(n, a, b) * l + j];
                    if a == b {
                        h += -4.0 * w * dr + pair * self.val[j];
                    }
                    block[a * n + b] = kf * h;
                    block[b * n + a] = kf * h;
                }
            }
        }
    }

    /// Distance of the equally weighted points `pts` (point-major) to `N(0, I)`, and its
    /// gradient into `grad` (point-major).
    pub(super) fn distance(&mut self, quad: &BQuadrature, pts: &[f64], grad: &mut [f64]) -> f64 {
        pulp::Arch::new().dispatch(Eval { kernel: self, quad, pts, grad })
    }

    #[inline(always)]
    fn distance_impl(&mut self, quad: &BQuadrature, pts: &[f64], grad: &mut [f64]) -> f64 {
        let (n, l) = (self.dim, self.count);
        let w = 1.0 / l as f64;
        for j in 0..l {
            for k in 0..n {
                self.xs[k * l + j] = pts[j * n + k];
            }
        }
        self.gs.iter_mut().for_each(|g| *g = 0.0);

        // Gaussian-Dirac part: sum_j w sum_nodes wb (a e^(-r c) - 1), nodes outer so the inner
        // loop runs over contiguous points.
        self.r.iter_mut().for_each(|r| *r = 0.0);
        for k in 0..n {
            let x = &self.xs[k * l..(k + 1) * l];
            for (r, x) in self.r.iter_mut().zip(x) {
                *r += x * x;
            }
        }
        self.val.iter_mut().for_each(|v| *v = 0.0);
        self.dr.iter_mut().for_each(|v| *v = 0.0);
        for &(wb, phi, c) in &quad.nodes {
            for ((r, val), dr) in self.r.iter().zip(self.val.iter_mut()).zip(self.dr.iter_mut()) {
                let e = exp_nonpositive(phi - r * c);
                *val += wb * (e - 1.0);
                *dr -= wb * c * e;
            }
        }
        let d2: f64 = self.val.iter().sum::<f64>() * w; // O(L), once
        for k in 0..n {
            let x = &self.xs[k * l..(k + 1) * l];
            let g = &mut self.gs[k * l..(k + 1) * l];
            for ((g, x), dr) in g.iter_mut().zip(x).zip(&self.dr) {
                *g -= 4.0 * w * dr * x;
            }
        }

        // Dirac-Dirac part, one row of pairs (i, j > i) at a time.
        let inv4b2 = 0.25 / (quad.b_max * quad.b_max);
        let ln_inv4b2 = inv4b2.ln();
        // d3 = 2 w^2 sum_{i<j} I_red; its gradient 4 w^2 I' (x_i - x_j) per pair.
        let gscale = 4.0 * w * w;
        let mut d3 = 0.0;
        for i in 0..l.saturating_sub(1) {
            let m = l - i - 1;
            let t = &mut self.t[..m];
            squared_distances_after(&self.xs, l, n, i, t);
            let (ired, slope) = (&mut self.ired[..m], &mut self.slope[..m]);
            // Element-wise passes (they vectorise), then lane-blocked sums (a plain float sum is
            // a serial dependency the compiler must keep).
            for (t, v) in t.iter_mut().zip(ired.iter_mut()) {
                *t = t.max(T_FLOOR);
                *v = ln_positive(*t) + ln_inv4b2;
            }
            for ((t, v), s) in t.iter().zip(ired.iter_mut()).zip(slope.iter_mut()) {
                let lnz = *v;
                let z = t * inv4b2;
                *v = 0.125 * t * (lnz + (EULER_GAMMA - 1.0) + series(&S_VALUE, z));
                *s = (0.125 * gscale) * (lnz + EULER_GAMMA + series(&S_SLOPE, z));
            }
            let mut sum = [0.0; LANES];
            let mut tmax = [0.0f64; LANES];
            let (t_blocks, t_rest) = t.as_chunks::<LANES>();
            let (v_blocks, v_rest) = ired.as_chunks::<LANES>();
            for (tb, vb) in t_blocks.iter().zip(v_blocks) {
                for q in 0..LANES {
                    sum[q] += vb[q];
                    tmax[q] = if tb[q] > tmax[q] { tb[q] } else { tmax[q] };
                }
            }
            let mut row = lane_sum(&sum);
            let mut row_tmax = tmax.iter().fold(0.0f64, |a, &b| a.max(b));
            for (t, v) in t_rest.iter().zip(v_rest) {
                row += v;
                row_tmax = row_tmax.max(*t);
            }
            let row_zmax = row_tmax * inv4b2;
            if row_zmax > Z_SERIES_MAX {
                row = 0.0;
                for ((t, ired), slope) in t.iter().zip(ired.iter_mut()).zip(slope.iter_mut()) {
                    if *t * inv4b2 > Z_SERIES_MAX {
                        *ired = pair_integral_reduced(*t, quad.b_max);
                        *slope = (-0.125 * gscale) * expint_e1(*t * inv4b2);
                    }
                    row += *ired;
                }
            }
            d3 += row;
            for k in 0..n {
                let xk = &self.xs[k * l..(k + 1) * l];
                let xi = xk[i];
                let (gi, gj) = self.gs[k * l..(k + 1) * l].split_at_mut(i + 1);
                let xj = &xk[i + 1..];
                let mut acc = [0.0; LANES];
                let (g_blocks, g_rest) = gj.as_chunks_mut::<LANES>();
                let (x_blocks, x_rest) = xj.as_chunks::<LANES>();
                let (s_blocks, s_rest) = slope.as_chunks::<LANES>();
                for ((gb, xb), sb) in g_blocks.iter_mut().zip(x_blocks).zip(s_blocks) {
                    for q in 0..LANES {
                        let f = sb[q] * (xi - xb[q]);
                        acc[q] += f;
                        gb[q] -= f;
                    }
                }
                let mut total = lane_sum(&acc);
                for ((g, x), s) in g_rest.iter_mut().zip(x_rest).zip(s_rest) {
                    let f = s * (xi - x);
                    total += f;
                    *g -= f;
                }
                gi[i] += total;
            }
        }
        let d3 = 2.0 * w * w * d3;
        let kf = pi_factor(n);
        for k in 0..n {
            for j in 0..l {
                grad[j * n + k] = kf * self.gs[k * l + j];
            }
        }
        kf * (quad.gg - 2.0 * d2 + d3)
    }
}

struct Eval<'a> {
    kernel: &'a mut SetKernel,
    quad: &'a BQuadrature,
    pts: &'a [f64],
    grad: &'a mut [f64],
}

impl pulp::WithSimd for Eval<'_> {
    type Output = f64;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> f64 {
        self.kernel.distance_impl(self.quad, self.pts, self.grad)
    }
}

struct Blocks<'a> {
    kernel: &'a mut SetKernel,
    quad: &'a BQuadrature,
    pts: &'a [f64],
    blocks: &'a mut [f64],
}

impl pulp::WithSimd for Blocks<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.kernel.hessian_blocks_impl(self.quad, self.pts, self.blocks)
    }
}

/// `t[j - i - 1] = |x_i - x_j|^2` for every `j > i`, from coordinate-major points `xs` (`n`
/// rows of `l`), summed coordinate by coordinate (the order both passes rely on).
#[inline(always)]
fn squared_distances_after(xs: &[f64], l: usize, n: usize, i: usize, t: &mut [f64]) {
    t.iter_mut().for_each(|v| *v = 0.0);
    for k in 0..n {
        let xk = &xs[k * l..(k + 1) * l];
        let xi = xk[i];
        for (t, xj) in t.iter_mut().zip(&xk[i + 1..]) {
            let d = xi - xj;
            *t += d * d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic points spread like a wide cloud, with one far outlier so that some pairs
    /// take the exact (beyond-the-series) branch.
    fn cloud(dim: usize, count: usize, outlier: f64) -> Vec<f64> {
        let mut s = 7u64;
        let mut next = || {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 4.0
        };
        let mut p: Vec<f64> = (0..dim * count).map(|_| next()).collect();
        p[0] = outlier;
        // Two coincident points: the T = 0 limit.
        let (a, b) = (dim, 2 * dim);
        for k in 0..dim {
            p[b + k] = p[a + k];
        }
        p
    }

    #[test]
    fn kernel_matches_the_scalar_distance_and_gradient() {
        for (dim, count, outlier) in [(3usize, 37usize, 0.5), (2, 20, 120.0), (6, 11, 1.0), (1, 9, 300.0)] {
            let quad = BQuadrature::new(dim, crate::gaussian::SET_B_MAX);
            let pts = cloud(dim, count, outlier);
            let w = vec![1.0 / count as f64; count];
            let mut g_ref = vec![0.0; pts.len()];
            let reference = quad.distance(&pts, &w, Some(&mut g_ref));
            let mut kernel = SetKernel::new(dim, count);
            let mut g = vec![0.0; pts.len()];
            let value = kernel.distance(&quad, &pts, &mut g);
            assert!(
                (value - reference).abs() <= 1e-11 * reference.abs(),
                "D={dim} L={count}: {value} vs {reference}"
            );
            let scale = g_ref.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (i, (a, b)) in g.iter().zip(&g_ref).enumerate() {
                assert!((a - b).abs() <= 1e-10 * scale, "D={dim} L={count} entry {i}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn hessian_blocks_match_central_differences_of_the_gradient() {
        for (dim, count, outlier) in [(3usize, 23usize, 0.5), (2, 17, 120.0), (6, 9, 1.0), (1, 8, 2.0)] {
            let quad = BQuadrature::new(dim, crate::gaussian::SET_B_MAX);
            let mut pts = cloud(dim, count, outlier);
            // Separate the coincident pair: the Hessian is singular (log) at T = 0.
            pts[2 * dim] += 0.3;
            let mut kernel = SetKernel::new(dim, count);
            let mut blocks = vec![0.0; dim * dim * count];
            kernel.hessian_blocks(&quad, &pts, &mut blocks);
            let (mut gp, mut gm) = (vec![0.0; pts.len()], vec![0.0; pts.len()]);
            let h = 1e-5;
            let scale = blocks.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for j in 0..count {
                for b in 0..dim {
                    let (mut xp, mut xm) = (pts.clone(), pts.clone());
                    xp[j * dim + b] += h;
                    xm[j * dim + b] -= h;
                    kernel.distance(&quad, &xp, &mut gp);
                    kernel.distance(&quad, &xm, &mut gm);
                    for a in 0..dim {
                        let fd = (gp[j * dim + a] - gm[j * dim + a]) / (2.0 * h);
                        let got = blocks[j * dim * dim + a * dim + b];
                        assert!(
                            (got - fd).abs() <= 1e-6 * scale,
                            "D={dim} L={count} point {j} ({a},{b}): {got} vs {fd}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn series_is_exact_to_rounding_up_to_its_bound() {
        let b_max = crate::gaussian::SET_B_MAX;
        let inv4b2 = 0.25 / (b_max * b_max);
        for k in 1..=400 {
            let z = Z_SERIES_MAX * k as f64 / 400.0;
            let t = z / inv4b2;
            let lnz = z.ln();
            let value = 0.125 * t * (lnz + (EULER_GAMMA - 1.0) + series(&S_VALUE, z));
            let slope = 0.125 * (lnz + EULER_GAMMA + series(&S_SLOPE, z));
            let exact_value = pair_integral_reduced(t, b_max);
            let exact_slope = -0.125 * expint_e1(z);
            assert!(
                (value - exact_value).abs() <= 1e-13 * exact_value.abs(),
                "z={z}: {value} vs {exact_value}"
            );
            assert!(
                (slope - exact_slope).abs() <= 1e-13 * exact_slope.abs(),
                "z={z}: {slope} vs {exact_slope}"
            );
        }
    }
}
