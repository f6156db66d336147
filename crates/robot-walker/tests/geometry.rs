//! World geometry and reference path with hand-computed values, plus property tests against
//! independent brute-force references.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use robot_walker::GeometryError;
use robot_walker::geometry::{Point, Polygon, World};
use robot_walker::path::{PathTracker, ReferencePath};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

/// Equality up to rounding (the values compared are exact in exact arithmetic).
#[track_caller]
fn assert_close(actual: f64, expected: f64) {
    assert!((actual - expected).abs() <= 1e-12 * (1.0 + expected.abs()), "{actual} != {expected}");
}

fn p(x: f64, y: f64) -> Point {
    Point::new(x, y)
}

/// L shape: a 200 x 200 square without its upper-right 100 x 100 quarter.
fn l_shape() -> Polygon {
    Polygon::new(vec![
        p(0.0, 0.0),
        p(200.0, 0.0),
        p(200.0, 100.0),
        p(100.0, 100.0),
        p(100.0, 200.0),
        p(0.0, 200.0),
    ])
    .unwrap()
}

#[test]
fn l_shape_inside_and_outside() {
    let l = l_shape();
    assert_close(l.area(), 30000.0);
    let world = World::new(vec![l.clone()]).unwrap();
    for (q, inside) in [
        (p(50.0, 50.0), true),
        (p(150.0, 50.0), true),
        (p(50.0, 150.0), true),
        (p(99.0, 199.0), true),
        (p(150.0, 150.0), false), // the missing quarter
        (p(101.0, 101.0), false),
        (p(250.0, 50.0), false),
        (p(-1.0, 50.0), false),
        (p(50.0, 201.0), false),
    ] {
        assert_eq!(world.is_in_obstacle(q), inside, "{q:?}");
        assert_eq!(world.obstacle_at(q).is_some(), inside, "{q:?}");
        assert_eq!(l.contains(q), inside, "{q:?}");
    }
}

#[test]
fn clockwise_input_is_reoriented() {
    let cw = Polygon::new(vec![p(0.0, 0.0), p(0.0, 10.0), p(10.0, 10.0), p(10.0, 0.0)]).unwrap();
    assert_close(cw.area(), 100.0);
    assert_eq!(cw.vertices()[0], p(10.0, 0.0));
}

#[test]
fn collinear_vertices_are_fine() {
    // A square with an extra vertex in the middle of its bottom edge.
    let sq = Polygon::new(vec![p(0.0, 0.0), p(5.0, 0.0), p(10.0, 0.0), p(10.0, 10.0), p(0.0, 10.0)]).unwrap();
    let world = World::new(vec![sq]).unwrap();
    assert!(world.is_in_obstacle(p(5.0, 1.0)));
    assert!(!world.is_in_obstacle(p(5.0, -1.0)));
}

#[test]
fn obstacle_index_is_reported() {
    let a = Polygon::new(vec![p(0.0, 0.0), p(10.0, 0.0), p(10.0, 10.0), p(0.0, 10.0)]).unwrap();
    let b = l_shape();
    let b = Polygon::new(b.vertices().iter().map(|v| v + p(1000.0, 0.0)).collect()).unwrap();
    let world = World::new(vec![a, b]).unwrap();
    assert_eq!(world.obstacle_at(p(5.0, 5.0)), Some(0));
    assert_eq!(world.obstacle_at(p(1050.0, 150.0)), Some(1));
    assert_eq!(world.obstacle_at(p(500.0, 5.0)), None);
    assert_eq!(world.triangle_count(), 2 + 4);
}

#[test]
fn a_step_cannot_tunnel_through_a_thin_wall() {
    // 1 mm wall at x in [100, 101]; a 60 mm step from x = 70 to x = 130 has both ends free.
    let wall = Polygon::new(vec![p(100.0, -50.0), p(101.0, -50.0), p(101.0, 50.0), p(100.0, 50.0)]).unwrap();
    let world = World::new(vec![wall]).unwrap();
    assert!(!world.is_in_obstacle(p(70.0, 0.0)) && !world.is_in_obstacle(p(130.0, 0.0)));
    let hit = world.segment_hit(p(70.0, 0.0), p(130.0, 0.0)).unwrap();
    assert_eq!(hit.obstacle, 0);
    assert!((hit.fraction - 0.5).abs() < 1e-9, "{}", hit.fraction);
    // Diagonal crossing: from (70, -30) to (130, 30) meets x = 100 at half way.
    let hit = world.segment_hit(p(70.0, -30.0), p(130.0, 30.0)).unwrap();
    assert!((hit.fraction - 0.5).abs() < 1e-9);
    // Backwards as well: first contact at x = 101, 29/60 of the way.
    let hit = world.segment_hit(p(130.0, 0.0), p(70.0, 0.0)).unwrap();
    assert!((hit.fraction - 29.0 / 60.0).abs() < 1e-9);
    // Passing beside the wall's end, or stopping short, is free.
    assert!(world.segment_hit(p(70.0, 60.0), p(130.0, 60.0)).is_none());
    assert!(world.segment_hit(p(40.0, 0.0), p(99.0, 0.0)).is_none());
    // Starting inside.
    assert_close(world.segment_hit(p(100.5, 0.0), p(160.0, 0.0)).unwrap().fraction, 0.0);
    // A zero-length "step".
    assert!(world.segment_hit(p(100.5, 0.0), p(100.5, 0.0)).is_some());
    assert!(world.segment_hit(p(10.0, 0.0), p(10.0, 0.0)).is_none());
}

#[test]
fn a_segment_through_the_notch_of_the_l_is_free() {
    let world = World::new(vec![l_shape()]).unwrap();
    assert!(world.segment_hit(p(150.0, 110.0), p(150.0, 300.0)).is_none());
    assert!(world.segment_hit(p(150.0, 150.0), p(150.0, 50.0)).is_some());
    let hit = world.segment_hit(p(150.0, 150.0), p(150.0, 50.0)).unwrap();
    assert!((hit.fraction - 0.5).abs() < 1e-9);
}

#[test]
fn polygon_errors() {
    assert_eq!(Polygon::new(vec![p(0.0, 0.0), p(1.0, 0.0)]), Err(GeometryError::TooFewVertices { count: 2 }));
    assert_eq!(
        Polygon::new(vec![p(0.0, 0.0), p(1.0, f64::NAN), p(0.0, 1.0)]),
        Err(GeometryError::NonFinite { index: 1 })
    );
    assert_eq!(
        Polygon::new(vec![p(0.0, 0.0), p(1.0, 0.0), p(0.0, 0.0), p(0.0, 1.0)]),
        Err(GeometryError::RepeatedVertex { first: 0, second: 2 })
    );
    assert_eq!(Polygon::new(vec![p(0.0, 0.0), p(1.0, 1.0), p(2.0, 2.0)]), Err(GeometryError::ZeroArea));
    // An edge folding back onto its predecessor (a spike) is a self-intersection.
    assert_eq!(
        Polygon::new(vec![p(0.0, 0.0), p(10.0, 0.0), p(10.0, 10.0), p(10.0, 5.0), p(0.0, 10.0)]),
        Err(GeometryError::SelfIntersecting { first_edge: 1, second_edge: 3 })
    );
    // A vertex touching a non-adjacent edge.
    assert!(matches!(
        Polygon::new(vec![p(0.0, 0.0), p(10.0, 0.0), p(5.0, 5.0), p(5.0, 0.0), p(0.0, 5.0)]),
        Err(GeometryError::SelfIntersecting { .. }) | Err(GeometryError::RepeatedVertex { .. })
    ));
}

fn elbow() -> ReferencePath {
    ReferencePath::new(vec![p(0.0, 0.0), p(100.0, 0.0), p(100.0, 100.0)]).unwrap()
}

#[test]
fn distance_progress_and_direction_on_a_known_polyline() {
    let path = elbow();
    assert_close(path.length(), 200.0);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    // On the first segment.
    let q = path.project(p(50.0, 20.0));
    assert!(close(q.distance, 20.0) && close(q.progress, 50.0) && close(q.direction, 0.0));
    assert_eq!((q.closest, q.segment), (p(50.0, 0.0), 0));
    // On the second segment.
    let q = path.project(p(120.0, 50.0));
    assert!(close(q.distance, 20.0) && close(q.progress, 150.0) && close(q.direction, FRAC_PI_2));
    // Outside the corner: the corner itself, direction half way between 0 and pi/2.
    let q = path.project(p(150.0, -50.0));
    assert!(
        close(q.distance, 50.0 * 2f64.sqrt()) && close(q.progress, 100.0) && close(q.direction, FRAC_PI_4)
    );
    // Before the start and beyond the end: end points, the end segments' directions.
    let q = path.project(p(-30.0, 40.0));
    assert!(close(q.distance, 50.0) && close(q.progress, 0.0) && close(q.direction, 0.0));
    let q = path.project(p(100.0, 150.0));
    assert!(close(q.distance, 50.0) && close(q.progress, 200.0) && close(q.direction, FRAC_PI_2));
    // point_at is the inverse of progress on the path.
    assert_eq!(path.point_at(150.0), p(100.0, 50.0));
    assert_eq!(path.point_at(-5.0), p(0.0, 0.0));
}

#[test]
fn direction_turns_continuously_around_the_outside_of_a_corner() {
    let path = elbow();
    let mut previous = path.project(p(100.0 + 30.0, -0.001)).direction;
    for k in 1..=90 {
        let a = -(k as f64).to_radians(); // from east, clockwise to south
        let q = path.project(p(100.0 + 30.0 * a.cos(), 30.0 * a.sin()));
        assert!((q.direction - previous).abs() < 0.02 + 1e-9, "jump at {k}");
        previous = q.direction;
    }
}

#[test]
fn path_errors() {
    assert_eq!(ReferencePath::new(vec![]), Err(GeometryError::EmptyPath));
    assert_eq!(ReferencePath::new(vec![p(1.0, 1.0)]), Err(GeometryError::SinglePointPath));
    assert_eq!(
        ReferencePath::new(vec![p(1.0, 1.0), p(1.0, 1.0)]),
        Err(GeometryError::RepeatedPathPoint { index: 1 })
    );
    assert_eq!(
        ReferencePath::new(vec![p(1.0, 1.0), p(f64::INFINITY, 1.0)]),
        Err(GeometryError::NonFinite { index: 1 })
    );
}

/// Out along y = 0 for 1 m, back along y = 100.
fn hairpin() -> ReferencePath {
    ReferencePath::new(vec![p(0.0, 0.0), p(1000.0, 0.0), p(1000.0, 100.0), p(0.0, 100.0)]).unwrap()
}

#[test]
fn windowed_search_stays_on_the_right_branch() {
    let path = hairpin();
    let robot = p(400.0, 70.0);
    assert_close(path.project(robot).progress, 1700.0); // globally: the way back
    let q = path.project_in_window(robot, 200.0, 600.0);
    assert_eq!((q.progress, q.distance, q.segment), (400.0, 70.0, 0));
    // A window bound exactly on a vertex admits both segments meeting there.
    assert_eq!(path.project_in_window(p(1050.0, 50.0), 0.0, 1000.0).segment, 1);
    assert_eq!(path.project_in_window(p(1050.0, 50.0), 1100.0, 2000.0).segment, 1);
    assert_close(path.project_in_window(p(1050.0, 50.0), 1100.0, 2000.0).distance, 50.0);
}

#[test]
fn tracker_follows_a_robot_that_drifts_towards_the_other_branch() {
    let path = hairpin();
    let mut tracker = PathTracker::new(0.0, PathTracker::DEFAULT_WINDOW, PathTracker::DEFAULT_WINDOW);
    // The branches are 2 (1000 - x) + 100 mm apart in arc length: beyond x = 700 + 300 / 2 the
    // default 300 mm window would reach the way back, so stop at x = 780.
    for k in 1..=13 {
        let x = 60.0 * k as f64;
        let q = tracker.update(&path, p(x, 70.0));
        assert_close(q.progress, x);
    }
    assert_close(tracker.best_progress(), 780.0);
    // Round the bend and back along the second branch: progress keeps growing.
    for (q, expected) in [(p(1000.0, 50.0), 1050.0), (p(1000.0, 100.0), 1100.0), (p(700.0, 100.0), 1400.0)] {
        assert_close(tracker.update(&path, q).progress, expected);
    }
}

/// A comb: non-convex with several teeth.
fn comb() -> Polygon {
    Polygon::new(vec![
        p(0.0, 0.0),
        p(300.0, 0.0),
        p(300.0, 200.0),
        p(250.0, 200.0),
        p(250.0, 50.0),
        p(175.0, 50.0),
        p(175.0, 200.0),
        p(125.0, 200.0),
        p(125.0, 50.0),
        p(50.0, 50.0),
        p(50.0, 200.0),
        p(0.0, 200.0),
    ])
    .unwrap()
}

fn cross(a: Point, b: Point, c: Point) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

fn proper_crossing(a: Point, b: Point, c: Point, d: Point) -> bool {
    let (d1, d2, d3, d4) = (cross(c, d, a), cross(c, d, b), cross(a, b, c), cross(a, b, d));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

fn distance_to_boundary(poly: &Polygon, q: Point) -> f64 {
    let v = poly.vertices();
    (0..v.len())
        .map(|i| {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            let t = ((q - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
            (q - (a + (b - a) * t)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Two obstacles 5 m apart (a coarse clearance grid) and the comb: queries from far away,
/// from outside the grid and from close by, with short and long segments.
fn spread_world() -> (World, Vec<Polygon>) {
    let wall =
        Polygon::new(vec![p(5000.0, -400.0), p(5004.0, -400.0), p(5004.0, 900.0), p(5000.0, 900.0)]).unwrap();
    let obstacles = vec![comb(), wall];
    (World::new(obstacles.clone()).unwrap(), obstacles)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The world answers point and segment queries from a grid of distance lower bounds where
    /// it can; the answers must be those of the exact predicates everywhere.
    #[test]
    fn grid_accelerated_queries_match_brute_force(
        x0 in -3000.0..8000.0f64, y0 in -3000.0..3000.0f64, angle in 0.0..std::f64::consts::TAU,
        len in prop_oneof![0.0..100.0f64, 0.0..4000.0f64],
    ) {
        let (world, obstacles) = spread_world();
        let a = p(x0, y0);
        let b = a + p(angle.cos(), angle.sin()) * len;
        let away = |q: Point| obstacles.iter().all(|o| distance_to_boundary(o, q) > 1e-6);
        prop_assume!(away(a) && away(b));
        let grazing = obstacles.iter().flat_map(|o| o.vertices()).any(|&c| {
            let t = if len > 0.0 { ((c - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
            (c - (a + (b - a) * t)).norm() < 1e-6
        });
        prop_assume!(!grazing);
        let inside = |q: Point| obstacles.iter().position(|o| o.contains(q));
        prop_assert_eq!(world.obstacle_at(a), inside(a));
        prop_assert_eq!(world.is_in_obstacle(a), inside(a).is_some());
        let crosses = obstacles.iter().any(|o| {
            let v = o.vertices();
            (0..v.len()).any(|i| proper_crossing(a, b, v[i], v[(i + 1) % v.len()]))
        });
        let expected = inside(a).is_some() || inside(b).is_some() || crosses;
        prop_assert_eq!(world.segment_hit(a, b).is_some(), expected, "{:?} -> {:?}", a, b);
        prop_assert_eq!(world.segment_collides(a, b), expected, "{:?} -> {:?}", a, b);
        prop_assert_eq!(world.segment_collides(b, a), expected, "{:?} -> {:?}", b, a);
    }
}

/// Above `DIRECT_SEGMENT_TEST_OBSTACLES` obstacles `segment_collides` uses the ray cast; both
/// paths agree with the reference on a field of many small squares.
#[test]
fn segment_collides_agrees_with_segment_hit_on_small_and_large_worlds() {
    let square = |x: f64, y: f64| {
        Polygon::new(vec![p(x, y), p(x + 20.0, y), p(x + 20.0, y + 20.0), p(x, y + 20.0)]).unwrap()
    };
    for count in [3usize, robot_walker::geometry::DIRECT_SEGMENT_TEST_OBSTACLES + 10] {
        let obstacles: Vec<Polygon> =
            (0..count).map(|i| square(60.0 * (i % 10) as f64, 60.0 * (i / 10) as f64)).collect();
        let world = World::new(obstacles).unwrap();
        let (mut hits, mut misses) = (0, 0);
        for i in 0..3000 {
            let t = i as f64;
            let (w, h) = (60.0 * count.min(10) as f64, 60.0 * count.div_ceil(10) as f64);
            let a = p(
                -30.0 + (w + 20.0) * (0.618_033_988_7 * t).fract(),
                -30.0 + (h + 20.0) * (0.754_877_666_2 * t).fract(),
            );
            let angle = std::f64::consts::TAU * (0.569_840_290_9 * t).fract();
            let b = a + p(angle.cos(), angle.sin()) * (5.0 + 80.0 * (0.347_296_355_3 * t).fract());
            let hit = world.segment_hit(a, b).is_some();
            assert_eq!(world.segment_collides(a, b), hit, "{count} obstacles: {a:?} -> {b:?}");
            if hit { hits += 1 } else { misses += 1 }
        }
        assert!(hits > 100 && misses > 100, "{hits} hits, {misses} misses");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn mesh_containment_matches_the_crossing_rule(x in -20.0..320.0f64, y in -20.0..220.0f64) {
        let comb = comb();
        let q = p(x, y);
        prop_assume!(distance_to_boundary(&comb, q) > 1e-6);
        let world = World::new(vec![comb.clone()]).unwrap();
        prop_assert_eq!(world.is_in_obstacle(q), comb.contains(q));
    }

    #[test]
    fn segment_hit_matches_brute_force(
        x0 in -20.0..320.0f64, y0 in -20.0..220.0f64, angle in 0.0..std::f64::consts::TAU, len in 1.0..80.0f64,
    ) {
        let comb = comb();
        let a = p(x0, y0);
        let b = a + p(angle.cos(), angle.sin()) * len;
        prop_assume!(distance_to_boundary(&comb, a) > 1e-6 && distance_to_boundary(&comb, b) > 1e-6);
        let v = comb.vertices();
        // Keep away from grazing a vertex, where "touch" is a matter of rounding.
        let grazing = v.iter().any(|&c| {
            let t = ((c - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
            (c - (a + (b - a) * t)).norm() < 1e-6
        });
        prop_assume!(!grazing);
        let crosses = (0..v.len()).any(|i| proper_crossing(a, b, v[i], v[(i + 1) % v.len()]));
        let expected = comb.contains(a) || comb.contains(b) || crosses;
        let world = World::new(vec![comb.clone()]).unwrap();
        let hit = world.segment_hit(a, b);
        prop_assert_eq!(hit.is_some(), expected);
        if let Some(hit) = hit {
            // The reported contact point is on the boundary (or the start, when inside).
            let contact = a + (b - a) * hit.fraction;
            prop_assert!(comb.contains(a) || distance_to_boundary(&comb, contact) < 1e-6);
        }
    }

    #[test]
    fn windowed_projection_equals_global_on_a_straight_path(x in -100.0..1100.0f64, y in -300.0..300.0f64) {
        let path = ReferencePath::new(vec![p(0.0, 0.0), p(500.0, 0.0), p(1000.0, 0.0)]).unwrap();
        let global = path.project(p(x, y));
        let window = path.project_in_window(p(x, y), -1.0e9, 1.0e9);
        prop_assert_eq!(global, window);
        let expected = if x < 0.0 {
            x.hypot(y)
        } else if x > 1000.0 {
            (x - 1000.0).hypot(y)
        } else {
            y.abs()
        };
        prop_assert!((global.distance - expected).abs() < 1e-9);
    }
}
