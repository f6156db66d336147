//! Square-root factors of covariance matrices that may be singular.

use dirac_mixture::Matrix;
use dirac_mixture::nalgebra::{Cholesky, DMatrix, SymmetricEigen};

use crate::{Error, Result};

/// A matrix `S` with `S S^T = cov` for a symmetric positive semi-definite `cov`: the Cholesky
/// factor when it exists, otherwise the symmetric square root with negative eigenvalues (from
/// rounding) clamped to zero, so degenerate covariances (e.g. noise in fewer dimensions than
/// the state, or an exactly known coordinate) still have a factor.
///
/// # Errors
/// [`Error::InvalidParameter`] naming `what` for non-finite entries or an eigenvalue clearly
/// below zero (relative to the largest).
pub(crate) fn covariance_factor<const D: usize>(cov: &Matrix<D>, what: &'static str) -> Result<Matrix<D>> {
    if cov.iter().any(|v| !v.is_finite()) {
        return Err(Error::InvalidParameter {
            name: what,
            reason: "covariance has non-finite entries".into(),
        });
    }
    let sym = (cov + cov.transpose()) * 0.5;
    if let Some(chol) = Cholesky::new(sym) {
        return Ok(chol.l());
    }
    // Const-generic static matrices have no eigen-decomposition in nalgebra; this fallback
    // is rare (singular covariances), so a dynamic copy is fine.
    let eigen = SymmetricEigen::new(DMatrix::from_column_slice(D, D, sym.as_slice()));
    let largest = eigen.eigenvalues.iter().fold(0.0_f64, |a, &b| a.max(b.abs()));
    if eigen.eigenvalues.iter().any(|&l| l < -1e-9 * largest.max(f64::MIN_POSITIVE)) {
        return Err(Error::InvalidParameter {
            name: what,
            reason: "covariance is not positive semi-definite".into(),
        });
    }
    let mut root = DMatrix::<f64>::zeros(D, D);
    for (k, &l) in eigen.eigenvalues.iter().enumerate() {
        let v = eigen.eigenvectors.column(k);
        root += v * v.transpose() * l.max(0.0).sqrt();
    }
    Ok(Matrix::<D>::from_column_slice(root.as_slice()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factor_reproduces_positive_definite_and_singular_covariances() {
        let pd = Matrix::<3>::new(4.0, 1.0, 0.0, 1.0, 3.0, 0.5, 0.0, 0.5, 2.0);
        let s = covariance_factor(&pd, "test").unwrap_or_else(|_| Matrix::<3>::zeros());
        assert!((s * s.transpose() - pd).norm() < 1e-12);
        let v = dirac_mixture::Vector::<3>::new(1.0, 2.0, -1.0);
        let singular = v * v.transpose();
        let s = covariance_factor(&singular, "test").unwrap_or_else(|_| Matrix::<3>::zeros());
        assert!((s * s.transpose() - singular).norm() < 1e-9);
        let zero =
            covariance_factor(&Matrix::<3>::zeros(), "test").unwrap_or_else(|_| Matrix::<3>::identity());
        assert!(zero.norm() < 1e-300);
        assert!(covariance_factor(&(-Matrix::<3>::identity()), "test").is_err());
    }
}
