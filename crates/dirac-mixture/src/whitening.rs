//! Whitening: the affine map that gives a mixture zero mean and identity covariance.
//!
//! The modified Cramér-von Mises distance is isotropic, so comparing mixtures whose coordinates
//! have different units (millimetres and radians) or very different spreads is dominated by the
//! widest coordinate. Working in the coordinates whitened by the mixture's own covariance removes
//! that, and mapping back afterwards is exact.
//!
//! Rank-deficient covariance: with `C = V diag(lambda) V^T`, eigenvalues below
//! `REL_EIGEN_FLOOR * lambda_max` are raised to that floor before inverting, so a direction in
//! which the mixture has (almost) no spread is scaled by at most `1/sqrt(floor)` and never
//! blown up to infinity; the map stays invertible and exact in both directions. If the covariance
//! is exactly zero (all components at one point) the map is a pure translation.

use crate::{DiracMixture, Error, Matrix, Result, Vector};

/// Eigenvalues below this fraction of the largest are floored to it (see module docs).
pub const REL_EIGEN_FLOOR: f64 = 1e-12;

/// An invertible affine map `z = W (x - mean)` with `W C W^T = I` on the non-degenerate
/// subspace of the covariance `C` it was built from.
#[derive(Debug, Clone, PartialEq)]
pub struct Whitening<const D: usize> {
    mean: Vector<D>,
    forward: Matrix<D>,
    inverse: Matrix<D>,
    rank: usize,
}

impl<const D: usize> Whitening<D> {
    /// Builds the whitening of a mean and a symmetric positive semi-definite covariance.
    ///
    /// # Errors
    /// [`Error::NonFiniteArgument`] for non-finite input; [`Error::NotPositiveDefinite`] if the
    /// covariance has a clearly negative eigenvalue (below `-1e-9 * lambda_max`) or is not
    /// symmetric.
    ///
    /// ```
    /// use dirac_mixture::{Matrix, Vector, Whitening};
    /// let cov = Matrix::<2>::new(4.0, 0.0, 0.0, 0.01);
    /// let w = Whitening::new(&Vector::<2>::new(1.0, 2.0), &cov)?;
    /// let z = w.to_white(&Vector::<2>::new(3.0, 2.1));
    /// assert!((z.norm() - 2f64.sqrt()).abs() < 1e-12);
    /// assert!((w.from_white(&z) - Vector::<2>::new(3.0, 2.1)).norm() < 1e-12);
    /// # Ok::<(), dirac_mixture::Error>(())
    /// ```
    pub fn new(mean: &Vector<D>, cov: &Matrix<D>) -> Result<Self> {
        if mean.iter().chain(cov.iter()).any(|v| !v.is_finite()) {
            return Err(Error::NonFiniteArgument { what: "mean or covariance" });
        }
        let scale = cov.abs().max();
        if (cov - cov.transpose()).abs().max() > 1e-9 * scale.max(f64::MIN_POSITIVE) {
            return Err(Error::NotPositiveDefinite);
        }
        let sym = (cov + cov.transpose()) * 0.5;
        // Generic const dimensions cannot use the static symmetric eigensolver (it needs
        // `DimSub`); the dynamic one costs one small allocation per whitening.
        let eig = nalgebra::DMatrix::from_column_slice(D, D, sym.as_slice()).symmetric_eigen();
        let lmax = eig.eigenvalues.max();
        if lmax <= 0.0 {
            if eig.eigenvalues.min() < 0.0 {
                return Err(Error::NotPositiveDefinite);
            }
            return Ok(Self {
                mean: *mean,
                forward: Matrix::identity(),
                inverse: Matrix::identity(),
                rank: 0,
            });
        }
        if eig.eigenvalues.min() < -1e-9 * lmax {
            return Err(Error::NotPositiveDefinite);
        }
        let floor = REL_EIGEN_FLOOR * lmax;
        let mut rank = 0;
        let mut s = Vector::<D>::zeros();
        let mut sinv = Vector::<D>::zeros();
        for i in 0..D {
            let l = eig.eigenvalues[i];
            if l > floor {
                rank += 1;
            }
            let l = l.max(floor);
            s[i] = 1.0 / l.sqrt();
            sinv[i] = l.sqrt();
        }
        let v = Matrix::<D>::from_column_slice(eig.eigenvectors.as_slice());
        let mut forward = Matrix::<D>::from_diagonal(&s) * v.transpose();
        let mut inverse = v * Matrix::<D>::from_diagonal(&sinv);
        if rank == D {
            // One refinement step: the eigensolver's absolute error (~eps * lambda_max) is large
            // relative to small eigenvalues of an ill-conditioned covariance; whitening the
            // already nearly white covariance again removes it.
            let c2 = forward * sym * forward.transpose();
            let c2 = (c2 + c2.transpose()) * 0.5;
            let e2 = nalgebra::DMatrix::from_column_slice(D, D, c2.as_slice()).symmetric_eigen();
            if e2.eigenvalues.iter().all(|&l| l > 0.5 && l < 2.0) {
                let v2 = Matrix::<D>::from_column_slice(e2.eigenvectors.as_slice());
                let l2 = Vector::<D>::from_iterator(e2.eigenvalues.iter().copied());
                forward = Matrix::<D>::from_diagonal(&l2.map(|l| 1.0 / l.sqrt())) * v2.transpose() * forward;
                inverse = inverse * v2 * Matrix::<D>::from_diagonal(&l2.map(f64::sqrt));
            }
        }
        Ok(Self { mean: *mean, forward, inverse, rank })
    }

    /// The whitening of a mixture by its own mean and covariance.
    ///
    /// A mixture's covariance is PSD by construction, so this cannot fail except when the
    /// covariance overflows (coordinates beyond about 1e154): then the map is a pure translation
    /// and [`rank`](Self::rank) is 0. Use [`Whitening::new`] to get that case as an error.
    pub fn of(dm: &DiracMixture<D>) -> Self {
        Self::new(&dm.mean(), &dm.covariance()).unwrap_or(Self {
            mean: dm.mean(),
            forward: Matrix::identity(),
            inverse: Matrix::identity(),
            rank: 0,
        })
    }

    /// Mean used for centring.
    pub fn mean(&self) -> &Vector<D> {
        &self.mean
    }

    /// The matrix `W` of `z = W (x - mean)`.
    pub fn forward(&self) -> &Matrix<D> {
        &self.forward
    }

    /// The matrix `W^-1` of `x = mean + W^-1 z`.
    pub fn inverse(&self) -> &Matrix<D> {
        &self.inverse
    }

    /// Number of eigenvalues above the floor (the numerical rank of the covariance).
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// Maps a point into whitened coordinates.
    pub fn to_white(&self, x: &Vector<D>) -> Vector<D> {
        self.forward * (x - self.mean)
    }

    /// Maps a whitened point back.
    pub fn from_white(&self, z: &Vector<D>) -> Vector<D> {
        self.mean + self.inverse * z
    }

    /// Maps a whole mixture into whitened coordinates.
    pub fn whiten(&self, dm: &DiracMixture<D>) -> DiracMixture<D> {
        let points = dm.points().iter().map(|x| self.to_white(x)).collect();
        DiracMixture::from_parts_unchecked(points, dm.weights().to_vec())
    }

    /// Maps a whitened mixture back to the original coordinates.
    pub fn unwhiten(&self, dm: &DiracMixture<D>) -> DiracMixture<D> {
        let points = dm.points().iter().map(|z| self.from_white(z)).collect();
        DiracMixture::from_parts_unchecked(points, dm.weights().to_vec())
    }
}

impl<const D: usize> DiracMixture<D> {
    /// This mixture in the coordinates whitened by its own covariance, and the map back.
    ///
    /// ```
    /// use dirac_mixture::{DiracMixture, Matrix, Vector};
    /// let dm = DiracMixture::uniform(vec![
    ///     Vector::<2>::new(0.0, 0.0), Vector::<2>::new(1000.0, 0.1), Vector::<2>::new(0.0, 0.2),
    /// ])?;
    /// let (white, map) = dm.whiten();
    /// assert!((white.covariance() - Matrix::<2>::identity()).norm() < 1e-9);
    /// assert!((map.unwhiten(&white).points()[1] - dm.points()[1]).norm() < 1e-9);
    /// # Ok::<(), dirac_mixture::Error>(())
    /// ```
    pub fn whiten(&self) -> (DiracMixture<D>, Whitening<D>) {
        let w = Whitening::of(self);
        (w.whiten(self), w)
    }
}
