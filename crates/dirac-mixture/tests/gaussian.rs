//! Standard-normal Dirac sets: the Gaussian distance against quadrature of its definition,
//! moments, determinism, KIT comparison figures, errors.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use dirac_mixture::gaussian::{
    LARGE_SET_MIN, MAX_SET_COUNT, SampleKind, SetOptions, SetSolver, compute_uncached_with,
    distance_to_standard_normal, sample, sample_with, standard_normal, standard_normal_set,
    standard_normal_set_cancellable,
};
use dirac_mixture::{DiracMixture, Error, Matrix, Vector};
use std::sync::atomic::{AtomicUsize, Ordering};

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

/// FNV-1a over the bits of every coordinate.
fn fingerprint(coordinates: &[f64]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in coordinates {
        for byte in v.to_bits().to_le_bytes() {
            h ^= u64::from(byte);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// Fingerprints of sets computed before the large-set solver existed (the three-start solver,
/// unchanged since): the planners' sizes (5 to 25 points) and the largest count below
/// `LARGE_SET_MIN`. A change here changes every closed-loop record.
const GOLDEN: [(usize, usize, SampleKind, bool, u64); 33] = [
    (3, 5, SampleKind::MomentMatched, false, 0x0123fd50ac6f1e22),
    (3, 5, SampleKind::Optimal, false, 0x3bd85d6f4ae4bede),
    (3, 5, SampleKind::Optimal, true, 0x1d5bd501c9e5470d),
    (3, 8, SampleKind::MomentMatched, false, 0x2eb9de676eb92624),
    (3, 8, SampleKind::Optimal, false, 0x24a669f1237fafcc),
    (3, 8, SampleKind::MomentMatched, true, 0x8a568521e5c3e4cc),
    (3, 8, SampleKind::Optimal, true, 0x2a0f3638797f40e5),
    (3, 14, SampleKind::MomentMatched, false, 0x17fb8828e5a5fee8),
    (3, 14, SampleKind::Optimal, false, 0xc634a81daa2c0eee),
    (3, 14, SampleKind::MomentMatched, true, 0xd6313452fce1b33e),
    (3, 14, SampleKind::Optimal, true, 0x1c430354426c8bd1),
    (3, 20, SampleKind::MomentMatched, false, 0xe95765e680fc762d),
    (3, 20, SampleKind::Optimal, false, 0xe0beeb036b9a8171),
    (3, 20, SampleKind::MomentMatched, true, 0xd9d6dad5b8ed3427),
    (3, 20, SampleKind::Optimal, true, 0x4f188de1ea9fda7d),
    (3, 25, SampleKind::MomentMatched, false, 0x6f7ec3e91b4fe7a4),
    (3, 25, SampleKind::Optimal, false, 0x5ac68b7b13770d21),
    (3, 25, SampleKind::MomentMatched, true, 0x779131b91f4884a9),
    (3, 25, SampleKind::Optimal, true, 0xcc9af2fb4c31fb05),
    (2, 12, SampleKind::MomentMatched, false, 0x769461d1d75089cd),
    (2, 12, SampleKind::Optimal, false, 0xafeb86be37123b21),
    (2, 12, SampleKind::MomentMatched, true, 0xc8c8a73a38c2a32f),
    (2, 12, SampleKind::Optimal, true, 0x887dbb08d84c6835),
    (2, 25, SampleKind::MomentMatched, false, 0x3164ee95ca1f5ac6),
    (2, 25, SampleKind::Optimal, false, 0x4725f77f6b2ade7a),
    (2, 25, SampleKind::MomentMatched, true, 0xe51691c23daa32bc),
    (2, 25, SampleKind::Optimal, true, 0xb8381ee8ae2336e1),
    (3, 64, SampleKind::MomentMatched, false, 0x3e3e6b0c58879005),
    (3, 64, SampleKind::Optimal, false, 0x5d3f017a62f0856e),
    (6, 25, SampleKind::MomentMatched, false, 0xd012e7a2c7a88686),
    (6, 25, SampleKind::Optimal, false, 0x8ab4ed0eb847a644),
    (6, 25, SampleKind::MomentMatched, true, 0x1a91ba36b8fe94fb),
    (6, 25, SampleKind::Optimal, true, 0x893201c54686f081),
];

#[test]
fn sets_below_the_large_solver_threshold_are_bit_identical_to_the_three_start_solver() {
    assert!(GOLDEN.iter().all(|g| g.1 < LARGE_SET_MIN));
    for (dim, count, kind, symmetric, expected) in GOLDEN {
        let set = standard_normal_set(dim, count, SetOptions { kind, symmetric }).unwrap();
        assert_eq!(
            fingerprint(set.coordinates()),
            expected,
            "D={dim} L={count} {kind:?} symmetric={symmetric} changed"
        );
    }
}

#[test]
fn large_solver_sets_match_quadrature_and_the_three_start_solver() {
    // Just above the threshold, so the three-start solver still finishes quickly in a test.
    let (dim, count) = (2, LARGE_SET_MIN + 5);
    let opts = SetOptions::default();
    let large = compute_uncached_with(dim, count, opts, SetSolver::Large).unwrap();
    let small = compute_uncached_with(dim, count, opts, SetSolver::ThreeStarts).unwrap();
    assert!(
        large.distance() <= small.distance() * 1.005,
        "large solver {} vs three-start solver {}",
        large.distance(),
        small.distance()
    );
    let dm = large.to_mixture::<2>().unwrap();
    let (m, c) = (dm.mean().amax(), (dm.covariance() - Matrix::<2>::identity()).amax());
    assert!(m < 1e-12 && c < 1e-12, "mean {m}, cov error {c}");
    let q = distance_by_quadrature(&dm, 100.0);
    assert!((large.distance() - q).abs() <= 1e-8 * q, "{} vs quadrature {q}", large.distance());
    // The cached entry point takes the large solver from the threshold on.
    let cached = standard_normal_set(dim, count, opts).unwrap();
    assert_eq!(cached.coordinates(), large.coordinates());
}

#[test]
fn preconditioned_large_sets_keep_their_moments_and_beat_plain_lbfgs() {
    // Beyond 200 points the large solver preconditions (one start) sets that are not
    // point-symmetric; both kinds.
    let (dim, count) = (2, 211);
    for (kind, symmetric) in [(SampleKind::MomentMatched, false), (SampleKind::Optimal, false)] {
        let opts = SetOptions { kind, symmetric };
        let set = compute_uncached_with(dim, count, opts, SetSolver::Large).unwrap();
        let plain = compute_uncached_with(dim, count, opts, SetSolver::LargePlain).unwrap();
        assert!(
            set.distance() <= plain.distance() * 1.002,
            "{kind:?} symmetric={symmetric}: preconditioned {} vs plain {}",
            set.distance(),
            plain.distance()
        );
        let dm = set.to_mixture::<2>().unwrap();
        assert!(dm.mean().amax() < 1e-12, "{kind:?} symmetric={symmetric}: mean {}", dm.mean().amax());
        if kind == SampleKind::MomentMatched {
            let c = (dm.covariance() - Matrix::<2>::identity()).amax();
            assert!(c < 1e-12, "{kind:?} symmetric={symmetric}: cov error {c}");
        }
        // The definition's integrand cancels O(1) terms down to the distance (7e-5 here), so its
        // quadrature is good to about 1e-7 relative at this size.
        let q = distance_by_quadrature(&dm, 100.0);
        assert!(
            (set.distance() - q).abs() <= 1e-6 * q,
            "{kind:?} symmetric={symmetric}: {} vs quadrature {q}",
            set.distance()
        );
    }
}

#[test]
fn cancellation_stops_the_computation_and_caches_nothing() {
    let calls = AtomicUsize::new(0);
    let cancel = || calls.fetch_add(1, Ordering::Relaxed) >= 5;
    let opts = SetOptions { kind: SampleKind::Optimal, symmetric: true };
    let r = standard_normal_set_cancellable(3, 300, opts, &cancel);
    assert_eq!(r.unwrap_err(), Error::Cancelled);
    assert_eq!(calls.load(Ordering::Relaxed), 6, "the hook is polled once per iteration");
    // Small sets poll between their starts.
    let r = standard_normal_set_cancellable(2, 9, opts, &|| true);
    assert_eq!(r.unwrap_err(), Error::Cancelled);
    // Nothing was cached: the same request without cancellation computes the set.
    assert_eq!(standard_normal_set(2, 9, opts).unwrap().count(), 9);
}

#[test]
fn counts_beyond_the_limit_are_refused_up_front_with_an_estimate() {
    let t = std::time::Instant::now();
    let e = standard_normal_set(3, 10_000_000, SetOptions::default()).unwrap_err();
    assert!(t.elapsed().as_secs_f64() < 1.0);
    match &e {
        Error::CountTooLarge { count, dim, limit, estimate } => {
            assert_eq!((*count, *dim, *limit), (10_000_000, 3, MAX_SET_COUNT));
            assert!(estimate.starts_with("about") && estimate.contains("year"), "{estimate}");
        }
        other => panic!("expected CountTooLarge, got {other:?}"),
    }
    let text = e.to_string();
    assert!(text.contains(&MAX_SET_COUNT.to_string()) && text.contains("estimated"), "{text}");
    assert!(standard_normal_set(3, MAX_SET_COUNT + 1, SetOptions::default()).is_err());
    assert!(matches!(
        sample(&Vector::<2>::zeros(), &Matrix::<2>::identity(), MAX_SET_COUNT + 1),
        Err(Error::CountTooLarge { .. })
    ));
}
