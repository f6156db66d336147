//! Every public constructor and entry point of the crate returns an error, never panics, on
//! NaN/inf, empty input, mismatched sizes, non-SPD covariances and zero weights.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use dirac_mixture::distance::{Form, distance, distance_with_gradient, self_term};
use dirac_mixture::gaussian::{
    SetOptions, distance_to_standard_normal, sample, sample_with, standard_normal, standard_normal_set,
};
use dirac_mixture::{DiracMixture, Matrix, Vector, Whitening};

fn v2(x: f64, y: f64) -> Vector<2> {
    Vector::<2>::new(x, y)
}

fn ok() -> DiracMixture<2> {
    DiracMixture::uniform(vec![v2(0.0, 0.0), v2(1.0, 1.0)]).unwrap()
}

#[test]
fn mixture_constructors_refuse_bad_input() {
    assert!(DiracMixture::<2>::uniform(Vec::new()).is_err());
    assert!(DiracMixture::<2>::new(Vec::new(), Vec::new()).is_err());
    assert!(DiracMixture::new(vec![v2(0.0, 0.0)], vec![1.0, 1.0]).is_err());
    assert!(DiracMixture::new(vec![v2(0.0, 0.0), v2(1.0, 0.0)], vec![0.0, 0.0]).is_err());
    assert!(DiracMixture::new(vec![v2(0.0, 0.0), v2(1.0, 0.0)], vec![1.0, -1.0]).is_err());
    assert!(DiracMixture::new(vec![v2(0.0, 0.0), v2(1.0, 0.0)], vec![1.0, f64::NAN]).is_err());
    assert!(DiracMixture::new(vec![v2(0.0, 0.0), v2(1.0, 0.0)], vec![1.0, f64::INFINITY]).is_err());
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(DiracMixture::uniform(vec![v2(bad, 0.0)]).is_err());
        assert!(DiracMixture::point(v2(0.0, bad)).is_err());
        assert!(ok().map(|p| Vector::<1>::new(p[0] * bad)).is_err());
    }
}

#[test]
fn gaussian_sampling_refuses_bad_moments() {
    let nspd = Matrix::<2>::new(1.0, 2.0, 2.0, 1.0);
    let singular = Matrix::<2>::zeros();
    let nan = Matrix::<2>::new(1.0, 0.0, 0.0, f64::NAN);
    for cov in [nspd, singular, nan, -Matrix::<2>::identity()] {
        assert!(sample(&v2(0.0, 0.0), &cov, 5).is_err(), "{cov}");
        assert!(Whitening::new(&v2(0.0, 0.0), &cov).is_err() || cov == singular, "{cov}");
    }
    assert!(sample(&v2(f64::NAN, 0.0), &Matrix::<2>::identity(), 5).is_err());
    assert!(sample(&v2(0.0, 0.0), &Matrix::<2>::identity(), 0).is_err());
    assert!(
        sample_with(&v2(0.0, f64::INFINITY), &Matrix::<2>::identity(), 3, SetOptions::default()).is_err()
    );
    assert!(standard_normal::<2>(0, SetOptions::default()).is_err());
    assert!(standard_normal_set(0, 3, SetOptions::default()).is_err());
    for b in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(distance_to_standard_normal(&ok(), b).is_err(), "{b}");
    }
}

#[test]
fn distances_refuse_bad_kernel_widths() {
    for b_max in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let form = Form::Exact { b_max };
        assert!(distance(&ok(), &ok(), form).is_err(), "{b_max}");
        assert!(self_term(&ok(), form).is_err(), "{b_max}");
        let mut grad = vec![Vector::<2>::zeros(); 2];
        assert!(distance_with_gradient(&ok(), &ok(), form, &mut grad).is_err(), "{b_max}");
        // A gradient buffer of the wrong length is an error too.
        let mut short = vec![Vector::<2>::zeros(); 1];
        assert!(distance_with_gradient(&ok(), &ok(), Form::Exact { b_max: 1.0 }, &mut short).is_err());
    }
}
