//! Every public constructor of the crate returns an error, never panics, on NaN/inf, empty
//! input and non-positive standard deviations.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use robot_walker::geometry::{Point, Polygon, World};
use robot_walker::model::{RangeSensor, WalkerTransition};
use robot_walker::path::ReferencePath;

fn square() -> Vec<Point> {
    vec![Point::new(0.0, 0.0), Point::new(1.0, 0.0), Point::new(1.0, 1.0), Point::new(0.0, 1.0)]
}

#[test]
fn geometry_constructors_refuse_bad_input() {
    assert!(Polygon::new(Vec::new()).is_err());
    assert!(Polygon::new(square()[..2].to_vec()).is_err());
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut v = square();
        v[2] = Point::new(bad, 1.0);
        assert!(Polygon::new(v).is_err(), "{bad}");
        assert!(ReferencePath::new(vec![Point::new(0.0, 0.0), Point::new(0.0, bad)]).is_err(), "{bad}");
    }
    assert!(ReferencePath::new(Vec::new()).is_err());
    assert!(ReferencePath::new(vec![Point::new(0.0, 0.0)]).is_err());
    assert!(ReferencePath::new(vec![Point::new(0.0, 0.0), Point::new(0.0, 0.0)]).is_err());
    // An empty world is a valid world (no obstacles).
    assert!(World::new(Vec::new()).is_ok());
    assert!(World::new(vec![Polygon::new(square()).unwrap()]).is_ok());
}

#[test]
fn model_constructors_refuse_bad_noise_and_landmarks() {
    use robot_walker::value::State;
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(WalkerTransition::new(State::new(bad, 1.0, 0.01)).is_err(), "{bad}");
        assert!(WalkerTransition::new(State::new(1.0, 1.0, bad)).is_err(), "{bad}");
        assert!(RangeSensor::new(vec![Point::new(0.0, 500.0)], bad).is_err(), "{bad}");
    }
    assert!(RangeSensor::new(Vec::new(), 5.0).is_err());
    assert!(RangeSensor::new(vec![Point::new(f64::NAN, 0.0)], 5.0).is_err());
}
