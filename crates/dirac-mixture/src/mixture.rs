//! The [`DiracMixture`] type: validated, normalised weighted point sets.

use crate::{Error, Matrix, Result, Vector};

/// A Dirac mixture density `f(x) = sum_j w_j delta(x - x_j)` in `D` dimensions.
///
/// Invariants (established by every constructor): at least one component, every position
/// finite, every weight finite and non-negative, weights summing to one.
///
/// ```
/// use dirac_mixture::{DiracMixture, Vector};
/// let dm = DiracMixture::new(
///     vec![Vector::<2>::new(0.0, 0.0), Vector::<2>::new(2.0, 0.0)],
///     vec![1.0, 3.0],
/// )?;
/// assert_eq!(dm.weights(), &[0.25, 0.75]);
/// assert!((dm.mean()[0] - 1.5).abs() < 1e-15);
/// # Ok::<(), dirac_mixture::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DiracMixture<const D: usize> {
    points: Vec<Vector<D>>,
    weights: Vec<f64>,
}

impl<const D: usize> DiracMixture<D> {
    /// Builds a mixture from positions and (unnormalised) weights, validating both and
    /// normalising the weights to sum to one.
    ///
    /// # Errors
    /// [`Error::Empty`], [`Error::LengthMismatch`], [`Error::NonFinitePosition`],
    /// [`Error::InvalidWeight`], [`Error::ZeroTotalWeight`].
    pub fn new(points: Vec<Vector<D>>, mut weights: Vec<f64>) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::Empty);
        }
        if points.len() != weights.len() {
            return Err(Error::LengthMismatch { points: points.len(), weights: weights.len() });
        }
        check_points(&points)?;
        let mut total = 0.0;
        for (index, &value) in weights.iter().enumerate() {
            if !value.is_finite() || value < 0.0 {
                return Err(Error::InvalidWeight { index, value });
            }
            total += value;
        }
        if !(total.is_finite() && total > f64::MIN_POSITIVE) {
            return Err(Error::ZeroTotalWeight(total));
        }
        let inv = 1.0 / total;
        weights.iter_mut().for_each(|w| *w *= inv);
        Ok(Self { points, weights })
    }

    /// Builds an equally weighted mixture.
    ///
    /// # Errors
    /// [`Error::Empty`], [`Error::NonFinitePosition`].
    ///
    /// ```
    /// use dirac_mixture::{DiracMixture, Vector};
    /// let dm = DiracMixture::uniform(vec![Vector::<1>::new(-1.0), Vector::<1>::new(1.0)])?;
    /// assert_eq!(dm.weights(), &[0.5, 0.5]);
    /// # Ok::<(), dirac_mixture::Error>(())
    /// ```
    pub fn uniform(points: Vec<Vector<D>>) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::Empty);
        }
        check_points(&points)?;
        let w = 1.0 / points.len() as f64;
        let weights = vec![w; points.len()];
        Ok(Self { points, weights })
    }

    /// A single Dirac at `point` (a point estimate).
    ///
    /// # Errors
    /// [`Error::NonFinitePosition`].
    pub fn point(point: Vector<D>) -> Result<Self> {
        Self::uniform(vec![point])
    }

    /// Number of components.
    #[allow(clippy::len_without_is_empty)] // never empty by construction
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Positions of the components.
    pub fn points(&self) -> &[Vector<D>] {
        &self.points
    }

    /// Normalised weights of the components.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Iterates over `(position, weight)` pairs.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = (&Vector<D>, f64)> + '_ {
        self.points.iter().zip(self.weights.iter().copied())
    }

    /// Consumes the mixture, returning positions and weights.
    pub fn into_parts(self) -> (Vec<Vector<D>>, Vec<f64>) {
        (self.points, self.weights)
    }

    /// Whether all weights are equal (to within one ulp-scale tolerance).
    pub fn is_uniform(&self) -> bool {
        let w = 1.0 / self.len() as f64;
        self.weights.iter().all(|&x| (x - w).abs() <= 4.0 * f64::EPSILON * w)
    }

    /// Weighted mean `sum_j w_j x_j`.
    pub fn mean(&self) -> Vector<D> {
        self.iter().fold(Vector::<D>::zeros(), |acc, (x, w)| acc + x * w)
    }

    /// Weighted covariance `sum_j w_j (x_j - mean)(x_j - mean)^T` (the mixture's own second
    /// central moment, no small-sample correction).
    pub fn covariance(&self) -> Matrix<D> {
        let mean = self.mean();
        self.iter().fold(Matrix::<D>::zeros(), |acc, (x, w)| {
            let d = x - mean;
            acc + d * d.transpose() * w
        })
    }

    /// Expected value `E{f(x)} = sum_j w_j f(x_j)` of a scalar function.
    ///
    /// ```
    /// use dirac_mixture::{DiracMixture, Vector};
    /// let dm = DiracMixture::uniform(vec![Vector::<1>::new(1.0), Vector::<1>::new(3.0)])?;
    /// assert!((dm.expectation(|x| x[0] * x[0]) - 5.0).abs() < 1e-15);
    /// # Ok::<(), dirac_mixture::Error>(())
    /// ```
    pub fn expectation(&self, mut f: impl FnMut(&Vector<D>) -> f64) -> f64 {
        self.iter().map(|(x, w)| w * f(x)).sum()
    }

    /// The expected values of `out.len()` functions in one pass: `f(x, values)` writes the
    /// function values at `x`, and `out[k]` receives `E{f_k(x)}`, summed in the same order as
    /// [`expectation`](Self::expectation) sums (so it equals that function's `expectation`
    /// bit for bit). `f` is called once per component with a buffer of `out.len()` values.
    ///
    /// ```
    /// use dirac_mixture::{DiracMixture, Vector};
    /// let dm = DiracMixture::new(vec![Vector::<1>::new(1.0), Vector::<1>::new(3.0)], vec![0.25, 0.75])?;
    /// let mut out = [0.0; 2];
    /// dm.expectations(|x, v| { v[0] = x[0]; v[1] = x[0] * x[0]; }, &mut out);
    /// assert_eq!(out, [dm.expectation(|x| x[0]), dm.expectation(|x| x[0] * x[0])]);
    /// # Ok::<(), dirac_mixture::Error>(())
    /// ```
    pub fn expectations(&self, f: impl FnMut(&Vector<D>, &mut [f64]), out: &mut [f64]) {
        weighted_sums(self.iter(), f, out);
    }

    /// Maps every position through `f`, keeping the weights (the density of `f(x)`).
    ///
    /// # Errors
    /// [`Error::NonFinitePosition`] if `f` produces a non-finite position.
    pub fn map<const E: usize>(&self, mut f: impl FnMut(&Vector<D>) -> Vector<E>) -> Result<DiracMixture<E>> {
        let points: Vec<Vector<E>> = self.points.iter().map(&mut f).collect();
        check_points(&points)?;
        Ok(DiracMixture { points, weights: self.weights.clone() })
    }

    /// Affine map `x -> a x + b`.
    ///
    /// # Errors
    /// [`Error::NonFiniteArgument`] if `a` or `b` has non-finite entries.
    ///
    /// ```
    /// use dirac_mixture::{DiracMixture, Matrix, Vector};
    /// let dm = DiracMixture::uniform(vec![Vector::<2>::new(1.0, 0.0), Vector::<2>::new(-1.0, 0.0)])?;
    /// let moved = dm.affine(&(Matrix::<2>::identity() * 2.0), &Vector::<2>::new(0.0, 5.0))?;
    /// assert_eq!(moved.points()[0], Vector::<2>::new(2.0, 5.0));
    /// # Ok::<(), dirac_mixture::Error>(())
    /// ```
    pub fn affine<const E: usize>(
        &self,
        a: &nalgebra::SMatrix<f64, E, D>,
        b: &Vector<E>,
    ) -> Result<DiracMixture<E>> {
        if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
            return Err(Error::NonFiniteArgument { what: "affine map" });
        }
        self.map(|x| a * x + b)
    }

    /// The Chapman-Kolmogorov prediction step for Dirac mixtures: the Cartesian product of this
    /// state mixture with a noise mixture pushed through `a(x, w)`, weights multiplied. The result
    /// has `self.len() * noise.len()` components, ordered state-major (all noise samples of state
    /// component 0 first).
    ///
    /// # Errors
    /// [`Error::NonFinitePosition`] if `a` produces a non-finite position.
    ///
    /// ```
    /// use dirac_mixture::{DiracMixture, Vector};
    /// let x = DiracMixture::uniform(vec![Vector::<1>::new(0.0), Vector::<1>::new(10.0)])?;
    /// let w = DiracMixture::uniform(vec![Vector::<1>::new(-1.0), Vector::<1>::new(1.0)])?;
    /// let next = x.predict(&w, |x, w| x + w)?;
    /// assert_eq!(next.len(), 4);
    /// assert!((next.mean()[0] - 5.0).abs() < 1e-12);
    /// # Ok::<(), dirac_mixture::Error>(())
    /// ```
    pub fn predict<const W: usize>(
        &self,
        noise: &DiracMixture<W>,
        a: impl FnMut(&Vector<D>, &Vector<W>) -> Vector<D>,
    ) -> Result<Self> {
        let mut out = Self { points: Vec::new(), weights: Vec::new() };
        self.predict_into(noise, a, &mut out)?;
        Ok(out)
    }

    /// [`predict`](Self::predict) into an existing mixture, reusing its buffers (no allocation
    /// once `out` has grown to the product size). On error `out` keeps its previous contents.
    ///
    /// # Errors
    /// [`Error::NonFinitePosition`] if `a` produces a non-finite position.
    pub fn predict_into<const W: usize>(
        &self,
        noise: &DiracMixture<W>,
        mut a: impl FnMut(&Vector<D>, &Vector<W>) -> Vector<D>,
        out: &mut Self,
    ) -> Result<()> {
        let n = self.len() * noise.len();
        let mut points = std::mem::take(&mut out.points);
        let mut weights = std::mem::take(&mut out.weights);
        points.clear();
        weights.clear();
        points.reserve(n);
        weights.reserve(n);
        for (x, wx) in self.iter() {
            for (w, ww) in noise.iter() {
                points.push(a(x, w));
                weights.push(wx * ww);
            }
        }
        if let Err(e) = check_points(&points) {
            out.points = points;
            out.weights = weights;
            out.points.clear();
            out.weights.clear();
            out.points.extend_from_slice(&self.points);
            out.weights.extend_from_slice(&self.weights);
            return Err(e);
        }
        // Products of normalised weights sum to one up to rounding; renormalise so the
        // invariant holds exactly as for every other constructor.
        let total: f64 = weights.iter().sum();
        weights.iter_mut().for_each(|w| *w /= total);
        out.points = points;
        out.weights = weights;
        Ok(())
    }
}

impl<const D: usize> DiracMixture<D> {
    /// Builds a mixture from parts that the caller guarantees satisfy the invariants (used by
    /// crates of this workspace in hot loops after their own validation). Checked in debug
    /// builds.
    #[doc(hidden)]
    pub fn from_parts_unchecked(points: Vec<Vector<D>>, weights: Vec<f64>) -> Self {
        debug_assert!(!points.is_empty() && points.len() == weights.len());
        debug_assert!(check_points(&points).is_ok());
        debug_assert!((weights.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        Self { points, weights }
    }

    /// Mutable access to the positions and weights for crates of this workspace that keep a
    /// mixture up to date in place (the particle filter); the caller restores the invariants
    /// before the mixture is read again. Not part of the supported API.
    #[doc(hidden)]
    pub fn parts_mut_unchecked(&mut self) -> (&mut Vec<Vector<D>>, &mut Vec<f64>) {
        (&mut self.points, &mut self.weights)
    }
}

pub(crate) fn check_points<const D: usize>(points: &[Vector<D>]) -> Result<()> {
    for (index, p) in points.iter().enumerate() {
        if let Some(coordinate) = p.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinitePosition { index, coordinate });
        }
    }
    Ok(())
}

/// `out[k] = sum_i w_i f_k(x_i)` over `(x_i, w_i)` in iteration order, folded from `-0.0` like
/// `Sum for f64` (so each sum equals `components.map(|(x, w)| w * f_k(x)).sum()` bit for bit);
/// `f(x, values)` writes the `out.len()` function values at `x`. The one-pass form of
/// [`DiracMixture::expectations`] for other weighted point sets (equal weights: pass `1.0` and
/// divide afterwards).
pub fn weighted_sums<'a, const D: usize>(
    components: impl Iterator<Item = (&'a Vector<D>, f64)>,
    mut f: impl FnMut(&Vector<D>, &mut [f64]),
    out: &mut [f64],
) {
    out.fill(-0.0);
    let mut values = [0.0f64; 8];
    let mut heap = Vec::new();
    let buffer: &mut [f64] = if out.len() <= values.len() {
        &mut values[..out.len()]
    } else {
        heap.resize(out.len(), 0.0);
        &mut heap
    };
    for (x, w) in components {
        f(x, buffer);
        for (o, v) in out.iter_mut().zip(buffer.iter()) {
            *o += w * v;
        }
    }
}
