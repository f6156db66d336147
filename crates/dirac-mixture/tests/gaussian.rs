//! Standard-normal Dirac sets: the Gaussian distance against quadrature of its definition,
//! moments, determinism, KIT comparison figures, errors.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use dirac_mixture::gaussian::{
    SampleKind, SetOptions, distance_to_standard_normal, sample, sample_with, standard_normal,
    standard_normal_set,
};
use dirac_mixture::{DiracMixture, Error, Matrix, Vector};

mod common;
use common::quad;

/// The b-integrand of the Gaussian-vs-Dirac distance from its definition: with F_G the LCD of
/// N(0, I) and F_D that of the mixture, int (F_G - F_D)^2 dm in closed form per term.
fn distance_by_quadrature<const D: usize>(dm: &DiracMixture<D>, b_max: f64) -> f64 {
    let n = D as f64;
    let integrand = |b: f64| {
        if b <= 0.0 {
            return 0.0;
        }
        let b2 = b * b;
        let gg = (b2 / (1.0 + b2)).powf(n / 2.0);
        let gd: f64 = dm
            .iter()
            .map(|(y, w)| {
                w * (2.0 * b2 / (1.0 + 2.0 * b2)).powf(n / 2.0)
                    * (-y.norm_squared() / (2.0 * (1.0 + 2.0 * b2))).exp()
            })
            .sum();
        let dd: f64 = dm
            .iter()
            .flat_map(|(x, wx)| {
                dm.iter().map(move |(y, wy)| wx * wy * (-(x - y).norm_squared() / (4.0 * b2)).exp())
            })
            .sum();
        std::f64::consts::PI.powf(n / 2.0) * b * (gg - 2.0 * gd + dd)
    };
    // Split at 1 and integrate the tail in s = ln b, where the integrand is tame.
    quad(&integrand, 0.0, 1.0, 1e-14) + quad(&|s: f64| integrand(s.exp()) * s.exp(), 0.0, b_max.ln(), 1e-14)
}

#[test]
fn gaussian_distance_matches_quadrature_of_the_definition() {
    let sets: Vec<DiracMixture<3>> = vec![
        DiracMixture::point(Vector::<3>::zeros()).unwrap(),
        DiracMixture::new(
            vec![
                Vector::<3>::new(0.3, -1.0, 0.2),
                Vector::<3>::new(-0.5, 0.7, 1.9),
                Vector::<3>::new(1.2, 0.1, -0.4),
            ],
            vec![0.2, 0.5, 0.3],
        )
        .unwrap(),
        standard_normal::<3>(10, SetOptions::default()).unwrap(),
    ];
    for dm in &sets {
        for b in [3.0, 100.0] {
            let ours = distance_to_standard_normal(dm, b).unwrap();
            let q = distance_by_quadrature(dm, b);
            // The reference integrand cancels at large b, which limits it to about 1e-10.
            assert!((ours - q).abs() <= 1e-9 * q.abs(), "b={b}: {ours} vs quadrature {q}");
        }
    }
    let dm2 = DiracMixture::uniform(vec![Vector::<2>::new(1.0, 0.0), Vector::<2>::new(-1.0, 0.5)]).unwrap();
    let (ours, q) = (distance_to_standard_normal(&dm2, 50.0).unwrap(), distance_by_quadrature(&dm2, 50.0));
    assert!((ours - q).abs() <= 1e-8 * q, "{ours} vs {q}");
    let dm1 = DiracMixture::uniform(vec![Vector::<1>::new(1.0), Vector::<1>::new(-1.0)]).unwrap();
    let (ours, q) = (distance_to_standard_normal(&dm1, 50.0).unwrap(), distance_by_quadrature(&dm1, 50.0));
    assert!((ours - q).abs() <= 1e-8 * q, "{ours} vs {q}");
}

fn moments(set: &DiracMixture<3>) -> (f64, f64) {
    (set.mean().amax(), (set.covariance() - Matrix::<3>::identity()).amax())
}

#[test]
fn standard_normal_sets_have_exact_moments() {
    for l in [6, 7, 10, 20, 25] {
        let mm = standard_normal::<3>(l, SetOptions::default()).unwrap();
        let (m, c) = moments(&mm);
        assert!(m < 1e-12 && c < 1e-12, "L={l}: mean {m}, cov error {c}");
        let sym =
            standard_normal::<3>(l, SetOptions { kind: SampleKind::MomentMatched, symmetric: true }).unwrap();
        let (m, c) = moments(&sym);
        assert!(m < 1e-12 && c < 1e-12, "symmetric L={l}: mean {m}, cov error {c}");
        let opt =
            standard_normal::<3>(l, SetOptions { kind: SampleKind::Optimal, symmetric: false }).unwrap();
        assert!(opt.mean().amax() < 1e-12, "optimal L={l}: mean {}", opt.mean().amax());
        // The unconstrained optimum is a little narrower than the Gaussian.
        let tr = opt.covariance().trace() / 3.0;
        assert!(tr > 0.5 && tr < 1.0, "optimal L={l}: mean variance {tr}");
    }
}

#[test]
fn symmetric_sets_are_point_symmetric() {
    for l in [6, 7] {
        let s = standard_normal::<2>(l, SetOptions { kind: SampleKind::Optimal, symmetric: true }).unwrap();
        for p in s.points() {
            assert!(s.points().iter().any(|q| (p + q).norm() < 1e-14), "L={l}: {p:?} has no mirror");
        }
    }
}

/// Distances measured with KIT's C++ library (deterministic-gaussian-sampling 0.0.3,
/// `approximate_snd_double`, evaluated with our exact distance at b_max = 100; see
/// `crates/pds-lab/kit_gaussian_sets.py` in the repository): (D, L, distance-optimal, after
/// KIT-style covariance correction).
const KIT: [(usize, usize, f64, f64); 5] = [
    (3, 25, 1.835e-2, 2.153e-2),
    (3, 20, 2.634e-2, 3.092e-2),
    (3, 10, 8.216e-2, 9.847e-2),
    (3, 5, 2.629e-1, 3.375e-1),
    (2, 12, 1.271e-2, 1.519e-2),
];

fn set_distance(dim: usize, count: usize, kind: SampleKind) -> f64 {
    let opts = SetOptions { kind, symmetric: false };
    match dim {
        2 => distance_to_standard_normal(&standard_normal::<2>(count, opts).unwrap(), 100.0).unwrap(),
        3 => distance_to_standard_normal(&standard_normal::<3>(count, opts).unwrap(), 100.0).unwrap(),
        _ => unreachable!(),
    }
}

#[test]
fn sets_are_no_worse_than_kits() {
    for (dim, count, kit_opt, kit_corrected) in KIT {
        // KIT's figures are rounded to 4 digits: allow that rounding, nothing more.
        let d_opt = set_distance(dim, count, SampleKind::Optimal);
        assert!(d_opt <= kit_opt * (1.0 + 5e-4), "D={dim} L={count}: optimal {d_opt} vs KIT {kit_opt}");
        let d_mm = set_distance(dim, count, SampleKind::MomentMatched);
        assert!(
            d_mm <= kit_corrected * (1.0 + 5e-4),
            "D={dim} L={count}: matched {d_mm} vs KIT {kit_corrected}"
        );
        // The cached set reports the same distance it has.
        let set = standard_normal_set(dim, count, SetOptions::default()).unwrap();
        assert!((set.distance() - d_mm).abs() <= 1e-12 * d_mm);
    }
}

#[test]
fn sets_are_deterministic_and_cached() {
    let a = standard_normal_set(3, 8, SetOptions::default()).unwrap();
    let b = standard_normal_set(3, 8, SetOptions::default()).unwrap();
    assert!(std::sync::Arc::ptr_eq(&a, &b));
    // Recomputed on another thread from scratch (different key first, then the same) it is equal.
    let c = std::thread::spawn(|| standard_normal_set(3, 8, SetOptions::default()).unwrap()).join().unwrap();
    assert_eq!(a.coordinates(), c.coordinates());
}

#[test]
fn sample_maps_through_the_cholesky_factor() {
    let mean = Vector::<3>::new(100.0, -20.0, 0.5);
    let cov = Matrix::<3>::new(12.25, 3.0, 0.0, 3.0, 12.25, 0.01, 0.0, 0.01, 0.0003);
    let dm = sample(&mean, &cov, 20).unwrap();
    assert_eq!(dm.len(), 20);
    assert!((dm.mean() - mean).amax() < 1e-12 * 100.0);
    assert!((dm.covariance() - cov).amax() < 1e-12 * 12.25);
    let opt =
        sample_with(&mean, &cov, 20, SetOptions { kind: SampleKind::Optimal, symmetric: false }).unwrap();
    assert!((opt.mean() - mean).amax() < 1e-11);
}

#[test]
fn errors() {
    let mean = Vector::<2>::zeros();
    assert_eq!(
        sample(&mean, &Matrix::<2>::new(1.0, 2.0, 2.0, 1.0), 5).unwrap_err(),
        Error::NotPositiveDefinite
    );
    assert!(matches!(
        sample(&Vector::<2>::new(f64::NAN, 0.0), &Matrix::<2>::identity(), 5),
        Err(Error::NonFiniteArgument { .. })
    ));
    assert!(matches!(
        sample(&mean, &Matrix::<2>::identity(), 0),
        Err(Error::InvalidParameter { name: "count", .. })
    ));
    assert!(matches!(
        standard_normal_set(0, 5, SetOptions::default()),
        Err(Error::InvalidParameter { name: "dimension", .. })
    ));
    let set = standard_normal_set(2, 3, SetOptions::default()).unwrap();
    assert!(matches!(set.to_mixture::<3>(), Err(Error::InvalidParameter { name: "dimension", .. })));
    let dm = DiracMixture::point(Vector::<1>::zeros()).unwrap();
    assert!(distance_to_standard_normal(&dm, -1.0).is_err());
}

#[test]
fn degenerate_sizes() {
    // One point: the origin, for every kind.
    let one = standard_normal::<3>(1, SetOptions::default()).unwrap();
    assert_eq!(one.points()[0], Vector::<3>::zeros());
    // Too few points for identity covariance: an error naming the count, not a wrong set.
    assert!(matches!(
        standard_normal::<3>(3, SetOptions::default()),
        Err(Error::InvalidParameter { name: "count", .. })
    ));
    let sym = SetOptions { kind: SampleKind::MomentMatched, symmetric: true };
    assert!(matches!(standard_normal::<3>(5, sym), Err(Error::InvalidParameter { name: "count", .. })));
    assert!(standard_normal::<3>(6, sym).is_ok());
    let two = standard_normal::<3>(2, SetOptions { kind: SampleKind::Optimal, symmetric: false }).unwrap();
    assert!(two.mean().amax() < 1e-12);
}
