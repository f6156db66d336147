//! Motion model, range sensor (values and Jacobians against central differences) and the value
//! function at hand-computed poses.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use estimators::nalgebra::{DMatrix, DVector, Matrix3};
use estimators::{MeasurementModel, TransitionModel, Vector};
use nmpc_tree::ValueFunction;
use proptest::prelude::*;
use robot_walker::geometry::{Point, Polygon, World};
use robot_walker::model::{RangeSensor, WalkerInput, WalkerTransition};
use robot_walker::path::ReferencePath;
use robot_walker::value::{PathSearch, State, ValueParams, WalkerValue, wrap_angle};
use std::f64::consts::PI;

/// Equality up to rounding (the values compared are exact in exact arithmetic).
#[track_caller]
fn assert_close(actual: f64, expected: f64) {
    assert!((actual - expected).abs() <= 1e-12 * (1.0 + expected.abs()), "{actual} != {expected}");
}

fn paper_transition() -> WalkerTransition {
    WalkerTransition::new(Vector::<3>::new(3.5, 3.5, 1f64.to_radians())).unwrap()
}

#[test]
fn transition_at_a_hand_computed_point() {
    let m = paper_transition();
    let x = Vector::<3>::new(10.0, 20.0, 0.3);
    let u = WalkerInput::new(60.0, 0.2);
    let w = Vector::<3>::new(1.0, -1.0, 0.01);
    // heading 0.5: cos 0.5 = 0.8775825618903728, sin 0.5 = 0.479425538604203
    let next = m.transition(&x, &u, &w);
    let expected =
        Vector::<3>::new(10.0 + 60.0 * 0.8775825618903728 + 1.0, 20.0 + 60.0 * 0.479425538604203 - 1.0, 0.51);
    assert!((next - expected).amax() < 1e-12, "{next} vs {expected}");
    // Noise covariance is the paper's diagonal.
    let q = m.noise_covariance();
    assert_eq!((q[(0, 0)], q[(1, 1)]), (12.25, 12.25));
    assert!((q[(2, 2)] - 1f64.to_radians().powi(2)).abs() < 1e-18);
    assert_close(q[(0, 1)], 0.0);
}

#[test]
fn model_errors() {
    assert!(WalkerTransition::new(Vector::<3>::new(3.5, 0.0, 0.1)).is_err());
    assert!(WalkerTransition::new(Vector::<3>::new(3.5, f64::NAN, 0.1)).is_err());
    assert!(RangeSensor::new(vec![], 5.0).is_err());
    assert!(RangeSensor::new(vec![Point::new(0.0, 0.0)], 0.0).is_err());
    assert!(RangeSensor::new(vec![Point::new(f64::INFINITY, 0.0)], 5.0).is_err());
}

#[test]
fn ranges_and_likelihood() {
    let s = RangeSensor::new(vec![Point::new(3.0, 4.0), Point::new(-6.0, -8.0)], 5.0).unwrap();
    let x = Vector::<3>::new(0.0, 0.0, 2.0);
    let z = s.measure(&x);
    assert_eq!(z, DVector::from_vec(vec![5.0, 10.0]));
    assert_eq!(s.measurement_dim(), 2);
    // ln p = sum over ranges of ln N(residual; 0, 25).
    let observed = DVector::from_vec(vec![7.0, 9.0]);
    let ll = s.log_likelihood(&x, &observed).unwrap();
    let norm = -(5f64.ln()) - 0.5 * (2.0 * PI).ln();
    let expected = 2.0 * norm - 0.5 * (4.0 + 1.0) / 25.0;
    assert!((ll - expected).abs() < 1e-12);
    // At a landmark the gradient is taken as zero (range not differentiable there).
    let at = s.jacobian(&Vector::<3>::new(3.0, 4.0, 0.0));
    assert_eq!((at[(0, 0)], at[(0, 1)]), (0.0, 0.0));
}

fn central_difference_state(f: impl Fn(&Vector<3>) -> DVector<f64>, x: &Vector<3>) -> DMatrix<f64> {
    let m = f(x).len();
    let mut jac = DMatrix::zeros(m, 3);
    for j in 0..3 {
        let h = 1e-5 * x[j].abs().max(1.0);
        let (mut xp, mut xm) = (*x, *x);
        xp[j] += h;
        xm[j] -= h;
        let col = (f(&xp) - f(&xm)) / (2.0 * h);
        jac.set_column(j, &col);
    }
    jac
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn transition_jacobians_match_central_differences(
        x in -2000.0..2000.0f64, y in -2000.0..2000.0f64, phi in -7.0..7.0f64,
        step in 0.0..100.0f64, turn in -1.0..1.0f64,
        wx in -10.0..10.0f64, wy in -10.0..10.0f64, wphi in -0.1..0.1f64,
    ) {
        let m = paper_transition();
        let (x, u, w) = (Vector::<3>::new(x, y, phi), WalkerInput::new(step, turn), Vector::<3>::new(wx, wy, wphi));
        let analytic = m.jacobian_state(&x, &u, &w);
        let numeric = central_difference_state(|xp| DVector::from_column_slice(m.transition(xp, &u, &w).as_slice()), &x);
        for i in 0..3 { for j in 0..3 {
            prop_assert!((analytic[(i, j)] - numeric[(i, j)]).abs() < 1e-5 * (1.0 + step), "{} {}", i, j);
        }}
        let analytic_w = m.jacobian_noise(&x, &u, &w);
        let numeric_w = central_difference_state(|wp| DVector::from_column_slice(m.transition(&x, &u, wp).as_slice()), &w);
        for i in 0..3 { for j in 0..3 {
            prop_assert!((analytic_w[(i, j)] - numeric_w[(i, j)]).abs() < 1e-6);
        }}
        prop_assert_eq!(analytic_w, Matrix3::identity());
    }

    #[test]
    fn range_jacobian_matches_central_differences(
        x in -2000.0..2000.0f64, y in -2000.0..2000.0f64, phi in -3.0..3.0f64,
    ) {
        let landmarks = vec![Point::new(0.0, 500.0), Point::new(700.0, -300.0), Point::new(-1200.0, 50.0)];
        prop_assume!(landmarks.iter().all(|l| (l - Point::new(x, y)).norm() > 1.0));
        let s = RangeSensor::new(landmarks, 5.0).unwrap();
        let x = Vector::<3>::new(x, y, phi);
        let analytic = s.jacobian(&x);
        let numeric = central_difference_state(|xp| s.measure(xp), &x);
        prop_assert!((analytic - numeric).amax() < 1e-6);
    }
}

/// Path along the x axis, one block above it: x in [400, 500], y in [100, 200].
fn corridor() -> (World, ReferencePath) {
    let block = Polygon::new(vec![
        Point::new(400.0, 100.0),
        Point::new(500.0, 100.0),
        Point::new(500.0, 200.0),
        Point::new(400.0, 200.0),
    ])
    .unwrap();
    let world = World::new(vec![block]).unwrap();
    let path =
        ReferencePath::new(vec![Point::new(0.0, 0.0), Point::new(1000.0, 0.0), Point::new(1000.0, 1000.0)])
            .unwrap();
    (world, path)
}

#[test]
fn value_at_known_poses() {
    let (world, path) = corridor();
    let g = WalkerValue::new(&world, &path, ValueParams::default());
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    // On the path, aligned: only the motion cost.
    assert!(close(g.stage_value(&State::new(200.0, 0.0, 0.0)), -0.1));
    // 100 mm off: -0.1 - 0.1 * 100 / 200.
    assert!(close(g.stage_value(&State::new(200.0, -100.0, 0.0)), -0.15));
    // Heading error pi/2: -0.1 - 0.1 * (pi/2)^2 / pi = -0.1 - 0.025 pi.
    assert!(close(g.stage_value(&State::new(200.0, 0.0, PI / 2.0)), -0.1 - 0.025 * PI));
    // Heading 3pi/2 + 2pi wraps to -pi/2: the same cost.
    assert!(close(g.stage_value(&State::new(200.0, 0.0, 3.5 * PI)), -0.1 - 0.025 * PI));
    // Facing backwards, 50 mm off: -0.1 - 0.025 - 0.1 pi.
    assert!(close(g.stage_value(&State::new(200.0, 50.0, PI)), -0.1 - 0.025 - 0.1 * PI));
    // On the second segment the path direction is pi/2.
    assert!(close(g.stage_value(&State::new(1020.0, 500.0, PI / 2.0)), -0.1 - 0.01));
    // Inside the block: the collision value, whatever the heading.
    assert_close(g.stage_value(&State::new(450.0, 150.0, 1.0)), -4.0);
    assert_close(g.terminal_value(&State::new(450.0, 150.0, 1.0)), -4.0);
    let b = g.breakdown(&State::new(450.0, 150.0, 0.0));
    assert!(b.collides && close(b.projection.distance, 150.0));
    // A non-finite state is never valid.
    assert_close(g.stage_value(&State::new(f64::NAN, 0.0, 0.0)), -4.0);
    // The admissible bound and the trait view agree.
    assert_close(g.stage_upper_bound(), -0.1);
    let u = WalkerInput::new(60.0, 0.0);
    assert!(close(ValueFunction::stage_value(&g, 3, &State::new(200.0, -100.0, 0.0), &u), -0.15));
    assert!(close(ValueFunction::terminal_value(&g, &State::new(200.0, -100.0, 0.0)), -0.15));
    assert_eq!((ValueFunction::stage_upper_bound(&g, 0), g.terminal_upper_bound()), (-0.1, -0.1));
}

#[test]
fn windowed_value_measures_against_the_near_branch() {
    let (world, path) = corridor();
    let params = ValueParams::default();
    // (950, 900) is 50 mm from the second segment but far from the first.
    let global = WalkerValue::new(&world, &path, params);
    let window = global.clone().with_search(PathSearch::Window { from: 0.0, to: 800.0 });
    let x = State::new(700.0, 900.0, 0.0);
    assert!((global.stage_value(&x) - (-0.1 - 0.1 * 300.0 / 200.0 - 0.025 * PI)).abs() < 1e-12);
    assert!((window.stage_value(&x) - (-0.1 - 0.1 * 900.0 / 200.0)).abs() < 1e-12);
}

#[test]
fn wrap_angle_edges() {
    assert_close(wrap_angle(PI), PI);
    assert_close(wrap_angle(-PI), -PI);
    assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12 || (wrap_angle(3.0 * PI) + PI).abs() < 1e-12);
    assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn stage_value_never_exceeds_its_bound(x in -500.0..1500.0f64, y in -500.0..1500.0f64, phi in -20.0..20.0f64) {
        let (world, path) = corridor();
        let g = WalkerValue::new(&world, &path, ValueParams::default());
        let v = g.stage_value(&State::new(x, y, phi));
        prop_assert!(v.is_finite() && v <= g.stage_upper_bound());
        let a = wrap_angle(phi);
        prop_assert!((-PI..=PI).contains(&a) && ((a - phi) / (2.0 * PI)).fract().abs().min(1.0 - ((a - phi) / (2.0 * PI)).fract().abs()) < 1e-9);
    }
}
