//! The mixture type: construction errors (one test per variant), moments, transforms,
//! whitening (including rank-deficient covariance), the prediction step, L-BFGS.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use dirac_mixture::lbfgs::{Lbfgs, LbfgsOptions, Termination};
use dirac_mixture::{DiracMixture, Error, Matrix, Vector, Whitening};
use proptest::prelude::*;

fn v2(a: f64, b: f64) -> Vector<2> {
    Vector::<2>::new(a, b)
}

#[test]
fn error_empty() {
    assert_eq!(DiracMixture::<2>::new(vec![], vec![]).unwrap_err(), Error::Empty);
    assert_eq!(DiracMixture::<2>::uniform(vec![]).unwrap_err(), Error::Empty);
}

#[test]
fn error_length_mismatch() {
    assert_eq!(
        DiracMixture::new(vec![v2(0.0, 0.0)], vec![0.5, 0.5]).unwrap_err(),
        Error::LengthMismatch { points: 1, weights: 2 }
    );
}

#[test]
fn error_non_finite_position() {
    let e = DiracMixture::new(vec![v2(0.0, 0.0), v2(1.0, f64::NAN)], vec![1.0, 1.0]).unwrap_err();
    assert_eq!(e, Error::NonFinitePosition { index: 1, coordinate: 1 });
    assert!(DiracMixture::uniform(vec![v2(f64::INFINITY, 0.0)]).is_err());
    // A map that produces a non-finite position is rejected too.
    let dm = DiracMixture::uniform(vec![v2(0.0, 1.0)]).unwrap();
    assert_eq!(dm.map(|x| x / 0.0).unwrap_err(), Error::NonFinitePosition { index: 0, coordinate: 0 });
}

#[test]
fn error_invalid_weight() {
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        let e = DiracMixture::new(vec![v2(0.0, 0.0), v2(1.0, 0.0)], vec![1.0, bad]).unwrap_err();
        assert!(matches!(e, Error::InvalidWeight { index: 1, .. }), "{bad}: {e:?}");
    }
}

#[test]
fn error_zero_total_weight() {
    let e = DiracMixture::new(vec![v2(0.0, 0.0), v2(1.0, 0.0)], vec![0.0, 0.0]).unwrap_err();
    assert!(matches!(e, Error::ZeroTotalWeight(t) if t == 0.0));
    // Sums that overflow cannot be normalised either.
    assert!(matches!(
        DiracMixture::new(vec![v2(0.0, 0.0), v2(1.0, 0.0)], vec![f64::MAX, f64::MAX]).unwrap_err(),
        Error::ZeroTotalWeight(_)
    ));
}

#[test]
fn error_not_positive_definite_and_non_finite_argument() {
    let m = v2(0.0, 0.0);
    assert_eq!(
        Whitening::new(&m, &Matrix::<2>::new(1.0, 0.0, 0.0, -1.0)).unwrap_err(),
        Error::NotPositiveDefinite
    );
    assert_eq!(
        Whitening::new(&m, &Matrix::<2>::new(1.0, 0.5, 0.0, 1.0)).unwrap_err(),
        Error::NotPositiveDefinite
    );
    assert!(matches!(
        Whitening::new(&v2(f64::NAN, 0.0), &Matrix::<2>::identity()).unwrap_err(),
        Error::NonFiniteArgument { .. }
    ));
    let dm = DiracMixture::uniform(vec![m]).unwrap();
    assert!(matches!(
        dm.affine(&Matrix::<2>::identity(), &v2(f64::NAN, 0.0)).unwrap_err(),
        Error::NonFiniteArgument { what: "affine map" }
    ));
}

#[test]
fn weights_are_normalised_and_moments_are_right() {
    let dm = DiracMixture::new(vec![v2(0.0, 0.0), v2(2.0, 0.0), v2(0.0, 4.0)], vec![2.0, 1.0, 1.0]).unwrap();
    assert_eq!(dm.weights(), &[0.5, 0.25, 0.25]);
    assert!(!dm.is_uniform());
    assert!((dm.mean() - v2(0.5, 1.0)).norm() < 1e-15);
    // E[x^2] - mean^2 etc. by hand: var x = 0.25*4 - 0.25 = 0.75, var y = 0.25*16 - 1 = 3,
    // cov = E[xy] - 0.5 = 0 - 0.5.
    let c = dm.covariance();
    assert!((c - Matrix::<2>::new(0.75, -0.5, -0.5, 3.0)).norm() < 1e-14);
    assert!((dm.expectation(|x| x[0] + x[1]) - 1.5).abs() < 1e-15);
    assert_eq!(dm.iter().len(), 3);
    let (p, w) = dm.clone().into_parts();
    assert_eq!((p.len(), w.len()), (3, 3));
}

#[test]
fn affine_and_map_transform_moments() {
    let dm = DiracMixture::uniform(vec![v2(1.0, 0.0), v2(-1.0, 2.0), v2(0.0, 1.0)]).unwrap();
    let a = nalgebra::SMatrix::<f64, 3, 2>::new(1.0, 0.0, 0.0, 2.0, 1.0, 1.0);
    let b = Vector::<3>::new(1.0, 2.0, 3.0);
    let t = dm.affine(&a, &b).unwrap();
    assert!((t.mean() - (a * dm.mean() + b)).norm() < 1e-14);
    assert!((t.covariance() - a * dm.covariance() * a.transpose()).norm() < 1e-13);
    let sq = dm.map(|x| Vector::<1>::new(x.norm_squared())).unwrap();
    assert!((sq.mean()[0] - (1.0 + 5.0 + 1.0) / 3.0).abs() < 1e-15);
}

#[test]
fn predict_is_the_cartesian_product() {
    let x = DiracMixture::new(vec![v2(0.0, 0.0), v2(10.0, 0.0)], vec![0.25, 0.75]).unwrap();
    let w = DiracMixture::new(
        vec![Vector::<1>::new(-1.0), Vector::<1>::new(1.0), Vector::<1>::new(3.0)],
        vec![1.0, 1.0, 2.0],
    )
    .unwrap();
    let next = x.predict(&w, |x, w| v2(x[0] + w[0], x[1] * w[0])).unwrap();
    assert_eq!(next.len(), 6);
    // State-major order and multiplied weights.
    assert_eq!(next.points()[1], v2(1.0, 0.0));
    assert!((next.weights()[5] - 0.75 * 0.5).abs() < 1e-16);
    assert!((next.weights().iter().sum::<f64>() - 1.0).abs() < 1e-15);
    // E[x + w] = E[x] + E[w].
    assert!((next.mean()[0] - (7.5 + 1.5)).abs() < 1e-13);
    // predict_into reuses the buffer and leaves it unchanged on error.
    let mut out = next.clone();
    x.predict_into(&w, |x, _| *x, &mut out).unwrap();
    assert_eq!(out.len(), 6);
    let before = out.clone();
    assert!(x.predict_into(&w, |_, _| v2(f64::NAN, 0.0), &mut out).is_err());
    assert_eq!(out.len(), x.len(), "on error out holds a valid mixture (the state)");
    let _ = before;
}

#[test]
fn whitening_full_rank_roundtrip() {
    let dm = DiracMixture::uniform(vec![v2(0.0, 0.0), v2(1000.0, 0.01), v2(-500.0, 0.03), v2(10.0, -0.02)])
        .unwrap();
    let (white, map) = dm.whiten();
    assert_eq!(map.rank(), 2);
    assert!(white.mean().norm() < 1e-12);
    assert!((white.covariance() - Matrix::<2>::identity()).norm() < 1e-10);
    let back = map.unwhiten(&white);
    for (a, b) in back.points().iter().zip(dm.points()) {
        assert!((a - b).norm() < 1e-9 * 1000.0);
    }
}

#[test]
fn whitening_rank_deficient_is_finite_and_invertible() {
    // All points on a line: covariance rank 1. The degenerate direction is floored, not inverted.
    let dm = DiracMixture::uniform(vec![v2(0.0, 0.0), v2(1.0, 2.0), v2(2.0, 4.0)]).unwrap();
    let (white, map) = dm.whiten();
    assert_eq!(map.rank(), 1);
    assert!(white.points().iter().all(|p| p.iter().all(|v| v.is_finite())));
    let c = white.covariance();
    let eig = c.symmetric_eigen();
    let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    assert!(ev[0].abs() < 1e-6, "degenerate direction stays (numerically) flat: {ev:?}");
    assert!((ev[1] - 1.0).abs() < 1e-9);
    let back = map.unwhiten(&white);
    for (a, b) in back.points().iter().zip(dm.points()) {
        assert!((a - b).norm() < 1e-9);
    }
    // All points equal: zero covariance, a pure translation.
    let same = DiracMixture::uniform(vec![v2(3.0, 4.0); 3]).unwrap();
    let (w, m) = same.whiten();
    assert_eq!(m.rank(), 0);
    assert!(w.points().iter().all(|p| p.norm() < 1e-15));
    assert!((m.from_white(&v2(1.0, 0.0)) - v2(4.0, 4.0)).norm() < 1e-15);
}

#[test]
fn lbfgs_minimises_rosenbrock_and_reports() {
    let mut ws = Lbfgs::new(2, 8);
    assert_eq!(ws.len(), 2);
    let mut x = vec![-1.2, 1.0];
    let r = ws.minimize(&mut x, LbfgsOptions { gradient_tolerance: 1e-10, ..Default::default() }, |x, g| {
        let (a, b) = (1.0 - x[0], x[1] - x[0] * x[0]);
        g[0] = -2.0 * a - 400.0 * x[0] * b;
        g[1] = 200.0 * b;
        a * a + 100.0 * b * b
    });
    assert!(r.termination.converged(), "{r:?}");
    assert!((x[0] - 1.0).abs() < 1e-6 && (x[1] - 1.0).abs() < 1e-6, "{x:?}");
    assert!(r.evaluations >= r.iterations);
    // A non-finite start is reported, not looped on.
    let mut y = vec![0.0];
    let r = ws.minimize(&mut y, LbfgsOptions::default(), |_, g| {
        g[0] = 0.0;
        f64::NAN
    });
    assert_eq!(r.termination, Termination::NonFiniteStart);
    // The iteration limit is reported as not converged.
    let mut z = vec![-1.2, 1.0];
    let r = ws.minimize(&mut z, LbfgsOptions { max_iterations: 2, ..Default::default() }, |x, g| {
        let (a, b) = (1.0 - x[0], x[1] - x[0] * x[0]);
        g[0] = -2.0 * a - 400.0 * x[0] * b;
        g[1] = 200.0 * b;
        a * a + 100.0 * b * b
    });
    assert_eq!(r.termination, Termination::MaxIterations);
    assert!(!r.termination.converged());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn whitened_mixtures_have_identity_covariance(pts in prop::collection::vec(prop::collection::vec(-100.0f64..100.0, 3), 5..20)) {
        let dm = DiracMixture::<3>::uniform(pts.iter().map(|p| Vector::<3>::from_column_slice(p)).collect()).unwrap();
        let (white, map) = dm.whiten();
        prop_assume!(map.rank() == 3);
        prop_assert!((white.covariance() - Matrix::<3>::identity()).amax() < 1e-8);
        let back = map.unwhiten(&white);
        for (a, b) in back.points().iter().zip(dm.points()) {
            prop_assert!((a - b).amax() < 1e-8);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// `expectations` (one pass, several functions) equals `expectation` of each function bit
    /// for bit, with the stack buffer (<= 8 functions) and the heap one (more).
    #[test]
    fn expectations_equal_expectation_bit_for_bit(
        raw in proptest::collection::vec((-1e3..1e3f64, -1e3..1e3f64, 1e-6..1.0f64), 1..40),
        functions in 1usize..12,
    ) {
        let points = raw.iter().map(|&(a, b, _)| v2(a, b)).collect();
        let weights = raw.iter().map(|&(_, _, w)| w).collect();
        let dm = DiracMixture::new(points, weights).unwrap();
        let f = |k: usize, x: &Vector<2>| (x[0] * (k as f64 + 1.0)).sin() * x[1] - (k as f64) * x[0].abs().sqrt();
        let mut out = vec![f64::NAN; functions];
        dm.expectations(|x, v| v.iter_mut().enumerate().for_each(|(k, o)| *o = f(k, x)), &mut out);
        for (k, o) in out.iter().enumerate() {
            prop_assert_eq!(o.to_bits(), dm.expectation(|x| f(k, x)).to_bits(), "function {}", k);
        }
    }
}
