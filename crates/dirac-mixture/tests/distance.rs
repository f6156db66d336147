//! Closed forms of the distance against numerical quadrature of their definitions, gradients
//! against central differences, and the metric's basic properties.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use dirac_mixture::distance::{
    Form, distance, distance_with_gradient, large_b_constant, lcd, pair_integral, pair_integral_large_b,
};
use dirac_mixture::special::expint_e1;
use dirac_mixture::{DiracMixture, Vector};
use proptest::prelude::*;

mod common;
use common::quad;

/// Quadrature of the definition: pi^(N/2) int_0^B b [sum +- w w exp(-T/(4 b^2))] db, the
/// m-integral of (F_x - F_y)^2 done in closed form per pair (checked separately below).
fn distance_by_quadrature<const D: usize>(x: &DiracMixture<D>, y: &DiracMixture<D>, b_max: f64) -> f64 {
    let pairs = |a: &DiracMixture<D>, c: &DiracMixture<D>| -> Vec<(f64, f64)> {
        let mut v = Vec::new();
        for (p, wp) in a.iter() {
            for (q, wq) in c.iter() {
                v.push((wp * wq, (p - q).norm_squared()));
            }
        }
        v
    };
    let (xx, xy, yy) = (pairs(x, x), pairs(x, y), pairs(y, y));
    let k = std::f64::consts::PI.powf(D as f64 / 2.0);
    let integrand = |b: f64| {
        if b <= 0.0 {
            return 0.0;
        }
        let s = |ps: &[(f64, f64)]| ps.iter().map(|(w, t)| w * (-t / (4.0 * b * b)).exp()).sum::<f64>();
        k * b * (s(&xx) - 2.0 * s(&xy) + s(&yy))
    };
    // In s = ln b the transition of exp(-T/(4b^2)) sits near s = ln(sqrt(T)/2) for every T, so
    // close pairs (tiny T) are resolved as well as distant ones; [0, 1e-9] adds < 1e-17.
    quad(&|s: f64| integrand(s.exp()) * s.exp(), (1e-9f64).ln(), b_max.ln(), 1e-15)
}

fn mixture<const D: usize>(raw: &[(Vec<f64>, f64)]) -> DiracMixture<D> {
    let points = raw.iter().map(|(p, _)| Vector::<D>::from_iterator(p.iter().copied())).collect();
    DiracMixture::new(points, raw.iter().map(|(_, w)| *w).collect()).unwrap()
}

fn raw_mixture(dim: usize, max_len: usize) -> impl Strategy<Value = Vec<(Vec<f64>, f64)>> {
    prop::collection::vec((prop::collection::vec(-2.0f64..2.0, dim), 0.05f64..1.0), 1..=max_len)
}

#[test]
fn e1_matches_quadrature_of_its_definition() {
    for &x in &[1e-6, 0.01, 0.3, 0.99, 1.0, 1.5, 4.0, 20.0] {
        // E1(x) = int_x^inf e^-t / t dt = int_0^inf exp(-x e^s) ds  (t = x e^s)
        let q = quad(&|s: f64| (-x * s.exp()).exp(), 0.0, (60.0 / x).ln(), 1e-16);
        let e = expint_e1(x);
        assert!((e - q).abs() <= 1e-9 * e, "E1({x}) = {e}, quadrature {q}");
    }
    assert!(expint_e1(0.0).is_infinite());
    assert!(expint_e1(-1.0).is_nan());
}

#[test]
fn pair_integral_matches_quadrature() {
    for &b in &[0.5, 2.0, 10.0] {
        for &t in &[0.0, 1e-4, 0.3, 2.0, 17.0] {
            let q = quad(&|s: f64| s * (-t / (4.0 * s * s)).exp(), 1e-300, b, 1e-15);
            let e = pair_integral(t, b);
            assert!((e - q).abs() <= 1e-9 * e.abs().max(1e-12), "I({t}; {b}) = {e} vs {q}");
        }
    }
}

#[test]
fn lcd_pair_term_matches_quadrature_over_m() {
    // int (F_x - F_y)^2 dm for single Diracs in 1-D and 2-D equals the closed-form pair terms.
    let b = 0.7;
    let t1 = 0.9f64;
    let x1 = DiracMixture::point(Vector::<1>::new(0.0)).unwrap();
    let y1 = DiracMixture::point(Vector::<1>::new(t1.sqrt())).unwrap();
    let q1 = quad(
        &|m: f64| {
            let d = lcd(&x1, &Vector::<1>::new(m), b) - lcd(&y1, &Vector::<1>::new(m), b);
            d * d
        },
        -12.0,
        12.0,
        1e-14,
    );
    let pair = |t: f64, n: f64| (std::f64::consts::PI * b * b).powf(n / 2.0) * (-t / (4.0 * b * b)).exp();
    let closed1 = 2.0 * pair(0.0, 1.0) - 2.0 * pair(t1, 1.0);
    assert!((q1 - closed1).abs() < 1e-10, "{q1} vs {closed1}");

    let x2 = DiracMixture::point(Vector::<2>::new(0.0, 0.0)).unwrap();
    let y2 = DiracMixture::point(Vector::<2>::new(0.6, -0.5)).unwrap();
    let t2 = 0.61;
    let q2 = quad(
        &|m0: f64| {
            quad(
                &|m1: f64| {
                    let m = Vector::<2>::new(m0, m1);
                    let d = lcd(&x2, &m, b) - lcd(&y2, &m, b);
                    d * d
                },
                -8.0,
                8.0,
                1e-12,
            )
        },
        -8.0,
        8.0,
        1e-11,
    );
    let closed2 = 2.0 * pair(0.0, 2.0) - 2.0 * pair(t2, 2.0);
    assert!((q2 - closed2).abs() < 1e-8, "{q2} vs {closed2}");
}

#[test]
fn large_b_constant_has_the_plus_one() {
    // Without the +1 (the paper's print) the large-b form would not converge to the exact one.
    let b = 50.0;
    assert!((large_b_constant(b) - ((4.0 * b * b).ln() - 0.577_215_664_901_532_9 + 1.0)).abs() < 1e-14);
    for &t in &[0.01, 0.5, 3.0] {
        let exact = pair_integral(t, b);
        let large = pair_integral_large_b(t, b);
        // The first neglected term of the expansion is -T^2 / (64 B^2).
        let next = -t * t / (64.0 * b * b);
        assert!((exact - large - next).abs() < 1e-3 * next.abs() + 1e-12, "T={t}: {exact} vs {large}");
    }
}

fn check_against_quadrature<const D: usize>(
    x: &DiracMixture<D>,
    y: &DiracMixture<D>,
    b: f64,
) -> Result<(), TestCaseError> {
    let exact = distance(x, y, Form::Exact { b_max: b }).unwrap();
    let quad = distance_by_quadrature(x, y, b);
    prop_assert!(
        (exact - quad).abs() <= 1e-8 * quad.abs().max(1e-6),
        "D={D}: exact {exact} vs quadrature {quad}"
    );
    Ok(())
}

fn check_gradient<const D: usize>(
    x: &DiracMixture<D>,
    y: &DiracMixture<D>,
    form: Form,
) -> Result<(), TestCaseError> {
    let mut g = vec![Vector::<D>::zeros(); x.len()];
    let d0 = distance_with_gradient(x, y, form, &mut g).unwrap();
    prop_assert!((d0 - distance(x, y, form).unwrap()).abs() <= 1e-10 * d0.abs().max(1.0));
    let (points, weights) = x.clone().into_parts();
    let h = 1e-6;
    for i in 0..points.len() {
        for k in 0..D {
            let mut pp = points.clone();
            let mut pm = points.clone();
            pp[i][k] += h;
            pm[i][k] -= h;
            let dp = distance(&DiracMixture::new(pp, weights.clone()).unwrap(), y, form).unwrap();
            let dm = distance(&DiracMixture::new(pm, weights.clone()).unwrap(), y, form).unwrap();
            let fd = (dp - dm) / (2.0 * h);
            prop_assert!(
                (g[i][k] - fd).abs() <= 1e-5 * (1.0 + fd.abs()),
                "grad[{i}][{k}] {} vs fd {fd}",
                g[i][k]
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn exact_distance_matches_quadrature_1d(x in raw_mixture(1, 6), y in raw_mixture(1, 6), b in 0.3f64..6.0) {
        check_against_quadrature(&mixture::<1>(&x), &mixture::<1>(&y), b)?;
    }
    #[test]
    fn exact_distance_matches_quadrature_2d(x in raw_mixture(2, 6), y in raw_mixture(2, 6), b in 0.3f64..6.0) {
        check_against_quadrature(&mixture::<2>(&x), &mixture::<2>(&y), b)?;
    }
    #[test]
    fn exact_distance_matches_quadrature_3d(x in raw_mixture(3, 6), y in raw_mixture(3, 6), b in 0.3f64..6.0) {
        check_against_quadrature(&mixture::<3>(&x), &mixture::<3>(&y), b)?;
    }
    #[test]
    fn exact_distance_matches_quadrature_4d(x in raw_mixture(4, 5), y in raw_mixture(4, 5), b in 0.3f64..6.0) {
        check_against_quadrature(&mixture::<4>(&x), &mixture::<4>(&y), b)?;
    }

    #[test]
    fn gradients_match_central_differences(x in raw_mixture(3, 5), y in raw_mixture(3, 7), b in 0.5f64..20.0) {
        let (x, y) = (mixture::<3>(&x), mixture::<3>(&y));
        check_gradient(&x, &y, Form::Exact { b_max: b })?;
        check_gradient(&x, &y, Form::LargeB { b_max: b })?;
        check_gradient(&x, &y, Form::MeanMatched)?;
    }
    #[test]
    fn gradients_match_central_differences_1d_2d(x in raw_mixture(1, 5), y in raw_mixture(2, 5), b in 0.5f64..20.0) {
        let x1 = mixture::<1>(&x);
        check_gradient(&x1, &x1.map(|p| p * 1.3).unwrap(), Form::Exact { b_max: b })?;
        let y2 = mixture::<2>(&y);
        check_gradient(&y2, &y2.map(|p| p.map(|v| v + 0.2)).unwrap(), Form::LargeB { b_max: b })?;
    }

    #[test]
    fn metric_properties(x in raw_mixture(2, 6), y in raw_mixture(2, 6), shift in prop::collection::vec(-5.0f64..5.0, 2), b in 0.5f64..30.0) {
        let (x, y) = (mixture::<2>(&x), mixture::<2>(&y));
        let form = Form::Exact { b_max: b };
        let dxy = distance(&x, &y, form).unwrap();
        let dyx = distance(&y, &x, form).unwrap();
        prop_assert!(dxy >= -1e-12 * b * b);
        prop_assert!(distance(&x, &x, form).unwrap().abs() <= 1e-12 * b * b);
        prop_assert!((dxy - dyx).abs() <= 1e-12 * (b * b).max(dxy.abs()));
        let s = Vector::<2>::new(shift[0], shift[1]);
        let xs = x.map(|p| p + s).unwrap();
        let ys = y.map(|p| p + s).unwrap();
        let d_shift = distance(&xs, &ys, form).unwrap();
        prop_assert!((d_shift - dxy).abs() <= 1e-9 * (b * b).max(1.0));
    }

    #[test]
    fn t_terms_sum_to_minus_twice_the_mean_difference(x in raw_mixture(3, 6), y in raw_mixture(3, 6)) {
        let (x, y) = (mixture::<3>(&x), mixture::<3>(&y));
        let sum = |a: &DiracMixture<3>, c: &DiracMixture<3>| -> f64 {
            a.iter().flat_map(|(p, wp)| c.iter().map(move |(q, wq)| wp * wq * (p - q).norm_squared())).sum()
        };
        let lhs = sum(&x, &x) - 2.0 * sum(&x, &y) + sum(&y, &y);
        let rhs = -2.0 * (x.mean() - y.mean()).norm_squared();
        prop_assert!((lhs - rhs).abs() <= 1e-10 * (1.0 + rhs.abs()));
    }

    #[test]
    fn large_b_converges_to_exact_and_mean_matched_is_its_limit(x in raw_mixture(2, 5), y in raw_mixture(2, 5)) {
        let (x, y) = (mixture::<2>(&x), mixture::<2>(&y));
        let err = |b: f64| (distance(&x, &y, Form::Exact { b_max: b }).unwrap()
            - distance(&x, &y, Form::LargeB { b_max: b }).unwrap()).abs();
        let (e10, e100) = (err(10.0), err(100.0));
        prop_assert!(e100 <= 0.02 * e10 + 1e-9, "error {e10} at b=10, {e100} at b=100");
        // MeanMatched differs from LargeB by exactly pi^(N/2) C_b ||dmean||^2 / 4.
        let b = 40.0;
        let lb = distance(&x, &y, Form::LargeB { b_max: b }).unwrap();
        let mm = distance(&x, &y, Form::MeanMatched).unwrap();
        let corr = std::f64::consts::PI * large_b_constant(b) * (x.mean() - y.mean()).norm_squared() / 4.0;
        prop_assert!((lb - mm - corr).abs() <= 1e-9 * (1.0 + lb.abs()));
    }
}

#[test]
fn invalid_b_max_is_an_error() {
    let x = DiracMixture::point(Vector::<1>::new(0.0)).unwrap();
    for b in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            distance(&x, &x, Form::Exact { b_max: b }),
            Err(dirac_mixture::Error::InvalidParameter { name: "b_max", .. })
        ));
        assert!(distance(&x, &x, Form::LargeB { b_max: b }).is_err());
    }
    let mut g = vec![Vector::<1>::zeros(); 2];
    assert!(matches!(
        distance_with_gradient(&x, &x, Form::MeanMatched, &mut g),
        Err(dirac_mixture::Error::InvalidParameter { name: "grad", .. })
    ));
}
