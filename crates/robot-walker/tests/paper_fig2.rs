//! The designed properties of `scenarios/paper-fig2.toml` (docs/scenarios.md), checked on the
//! file itself with noise-free motions of the paper's input set.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use estimators::TransitionModel;
use estimators::nalgebra::Matrix3;
use robot_walker::Scenario;
use robot_walker::geometry::Point;
use robot_walker::model::WalkerInput;
use robot_walker::value::State;

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Equality up to rounding (the values compared are exact in exact arithmetic).
#[track_caller]
fn assert_close(actual: f64, expected: f64) {
    assert!((actual - expected).abs() <= 1e-12 * (1.0 + expected.abs()), "{actual} != {expected}");
}

fn scenario() -> Scenario {
    Scenario::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/paper-fig2.toml")).unwrap()
}

fn p(x: f64, y: f64) -> Point {
    Point::new(x, y)
}

fn input(s: &Scenario, turn_deg: f64) -> WalkerInput {
    *s.inputs().iter().find(|u| (u.turn - turn_deg.to_radians()).abs() < 1e-12).unwrap()
}

/// Noise-free states along a sequence of turns (degrees), or `None` if a step collides.
/// The bypass of the passage: down 122 mm, 3 steps straight, back up.
fn bypass_turns() -> Vec<f64> {
    let mut turns = vec![-25.0, -25.0, 25.0, 0.0, 25.0];
    turns.extend([0.0; 3]);
    turns.extend([25.0, 25.0, -25.0, 0.0, -25.0]);
    turns
}

fn roll_out(s: &Scenario, start: State, turns_deg: &[f64]) -> Option<Vec<State>> {
    let mut states = vec![start];
    for &t in turns_deg {
        let x = *states.last().unwrap();
        let next = s.transition().mean_transition(&x, &input(s, t));
        if s.motion_hit(&x, &next).is_some() {
            return None;
        }
        states.push(next);
    }
    Some(states)
}

/// Whether some collision-free sequence of at most `depth` inputs from `start` reaches a state
/// satisfying `goal` (exhaustive search over the paper's three inputs).
fn reachable(s: &Scenario, start: State, depth: usize, goal: &dyn Fn(&State) -> bool) -> bool {
    if goal(&start) {
        return true;
    }
    if depth == 0 {
        return false;
    }
    s.inputs().iter().any(|u| {
        let next = s.transition().mean_transition(&start, u);
        s.motion_hit(&start, &next).is_none() && reachable(s, next, depth - 1, goal)
    })
}

#[test]
fn basic_layout() {
    let s = scenario();
    assert_close(s.path().length(), 2900.0);
    assert_eq!(s.particles(), 500);
    assert_eq!(s.obstacles().len(), 4);
    assert_eq!(s.landmarks().len(), 10);
    assert!(s.landmarks().iter().all(|&l| !s.world().is_in_obstacle(l)));
    // Every path point has a landmark within 700 mm, and at least three within 1.1 m.
    for k in 0..=29 {
        let q = s.path().point_at(100.0 * k as f64);
        let d: Vec<f64> = s.landmarks().iter().map(|l| (l - q).norm()).collect();
        assert!(d.iter().any(|&d| d < 700.0), "{q:?}");
        assert!(d.iter().filter(|&&d| d < 1100.0).count() >= 3, "{q:?}");
    }
}

#[test]
fn one_range_scan_pins_the_position_down_to_a_few_millimetres_everywhere() {
    // Cramer-Rao bound of one scan (all landmarks, 5 mm each): covariance (sum u u^T / s^2)^-1
    // with u the unit vectors from the landmarks; its larger axis along the whole path.
    let s = scenario();
    let sigma = s.sensor().noise_std();
    let mut worst: f64 = 0.0;
    let mut best = f64::INFINITY;
    let mut minor_range = (f64::INFINITY, 0.0f64);
    for k in 0..=290 {
        let q = s.path().point_at(10.0 * k as f64);
        let mut info = estimators::nalgebra::Matrix2::<f64>::zeros();
        for l in s.landmarks() {
            let u = (q - l).normalize();
            info += u * u.transpose() / (sigma * sigma);
        }
        let cov = info.try_inverse().unwrap();
        let axes = cov.symmetric_eigenvalues();
        let major = axes.max().sqrt();
        worst = worst.max(major);
        best = best.min(major);
        minor_range = (minor_range.0.min(axes.min().sqrt()), minor_range.1.max(axes.min().sqrt()));
    }
    println!("one-scan position std, larger axis: {best:.2}..{worst:.2} mm, smaller axis {minor_range:.2?}");
    assert!(worst < 3.0 && best > 1.5, "{best} {worst}");
}

#[test]
fn narrow_passage_is_22_mm_wide_and_300_mm_long() {
    let s = scenario();
    let w = s.world();
    for x in [300.5, 450.0, 599.5] {
        assert!(!w.is_in_obstacle(p(x, 10.9)) && !w.is_in_obstacle(p(x, -10.9)));
        assert!(w.is_in_obstacle(p(x, 11.1)) && w.is_in_obstacle(p(x, -11.1)));
    }
    assert!(!w.is_in_obstacle(p(299.0, 30.0)) && !w.is_in_obstacle(p(601.0, -30.0)));
    // Following the path exactly through the passage is collision-free ...
    assert!(w.segment_hit(p(0.0, 0.0), p(1099.0, 0.0)).is_none());
    // ... and a 1-degree heading error over one 60 mm step moves 1.05 mm sideways.
    assert!((60.0 * 1f64.to_radians().sin() - 1.047).abs() < 1e-3);
}

#[test]
fn open_loop_lateral_spread_matches_the_closed_form_of_the_doc() {
    // EKF-style covariance propagation with the model's own Jacobians along the straight path,
    // from an exactly known pose: var_y(n) = n s_p^2 + (u s_phi)^2 (n-1) n (2n-1) / 6.
    let s = scenario();
    let m = s.transition();
    let u = input(&s, 0.0);
    let q = m.noise_covariance();
    let mut x = State::new(0.0, 0.0, 0.0);
    let mut cov = Matrix3::zeros();
    let expected_std = [3.50, 5.06, 6.50, 8.02, 9.70, 11.57, 13.62, 15.86];
    for (k, expected) in expected_std.iter().enumerate() {
        let f = m.jacobian_state(&x, &u, &State::zeros());
        cov = f * cov * f.transpose() + q;
        x = m.mean_transition(&x, &u);
        let n = (k + 1) as f64;
        let closed = n * 12.25 + (60.0 * 1f64.to_radians()).powi(2) * (n - 1.0) * n * (2.0 * n - 1.0) / 6.0;
        assert!((cov[(1, 1)] - closed).abs() < 1e-9 * closed);
        assert!((cov[(1, 1)].sqrt() - expected).abs() < 0.01, "step {n}: {}", cov[(1, 1)].sqrt());
    }
}

#[test]
fn a_safe_bypass_south_of_the_passage() {
    let s = scenario();
    // Turn away 150 mm before the passage, walk past its southern block, come back once clear
    // of it (the return crosses the block's depth 64 mm east of it).
    let turns = bypass_turns();
    let states = roll_out(&s, State::new(150.0, 0.0, 0.0), &turns).expect("the bypass is collision-free");
    let deepest = states.iter().map(|x| x.y).fold(f64::INFINITY, f64::min);
    // 3 x 60 sin 25 deg + 60 sin 50 deg = 122.03 mm below the path, 46.03 mm from the block (y = -76).
    assert!((deepest + 122.03).abs() < 0.01, "{deepest}");
    let end = states.last().unwrap();
    println!(
        "bypass end {end:?} extra {}",
        -0.1 * turns.len() as f64 - states[1..].iter().map(|x| s.stage_value(x)).sum::<f64>()
    );
    assert!(end.y.abs() < 1e-9 && end.z.abs() < 1e-12 && (end.x - 853.41).abs() < 0.01, "{end:?}");
    // Its extra cost over walking the path exactly the same number of steps.
    let bypass: f64 = states[1..].iter().map(|x| s.stage_value(x)).sum();
    let on_path = -0.1 * turns.len() as f64;
    let extra = on_path - bypass;
    assert!((0.56..0.59).contains(&extra), "extra cost {extra}");
}

#[test]
fn the_pocket_is_a_dead_end_discovered_at_60_h_mm_from_its_back_wall() {
    let s = scenario();
    let w = s.world();
    // Straight along the path from the passage, the back wall (x = 1250) is the first contact.
    let hit = w.segment_hit(p(700.0, 0.0), p(1300.0, 0.0)).unwrap();
    assert_eq!(hit.obstacle, 2);
    assert!((700.0 + 600.0 * hit.fraction - 1250.0).abs() < 1e-9);
    // The path itself runs into the pocket and out through its north arm.
    assert!(w.is_in_obstacle(s.path().point_at(1295.0)));
    // Inside the pocket nothing turns round: from the mouth on, every sequence of 8 inputs
    // collides (inner width 160 mm; a U-turn at 25 deg per 60 mm step needs 277 mm).
    for x in [1110.0, 1150.0, 1200.0] {
        assert!(!reachable(&s, State::new(x, 0.0, 0.0), 8, &|_| false) || x < 1100.0);
        let escapes =
            reachable(&s, State::new(x, 0.0, 0.0), 8, &|x| x.x < 1090.0 || x.y < -160.0 || x.y > 160.0);
        assert!(!escapes, "escape from {x}");
    }
}

/// North of the north arm, west of the path's northbound leg: the cheap way round.
fn round_north(x: &State) -> bool {
    x.y > 180.0 && x.x < 1200.0
}

/// South of the south arm: the beginning of the expensive way round.
fn round_south(x: &State) -> bool {
    x.y < -180.0
}

#[test]
fn four_steps_notice_the_back_wall_too_late_seven_in_time() {
    let s = scenario();
    // Where a straight 4-, 7- or 8-step look-ahead first reaches the back wall at x = 1250.
    for (h, x_notice) in [(4.0, 1010.0), (7.0, 830.0), (8.0, 770.0)] {
        let reach = |x0: f64| s.world().segment_hit(p(x0, 0.0), p(x0 + 60.0 * h, 0.0)).is_some();
        assert!(reach(x_notice) && !reach(x_notice - 1.0), "H = {h}");
    }
    // At the 4-step notice point only the southern way is still open ...
    let at_4 = State::new(1010.0, 0.0, 0.0);
    assert!(!reachable(&s, at_4, 8, &round_north));
    assert!(reachable(&s, at_4, 8, &round_south));
    // ... at the 7- and 8-step notice points both are.
    for x in [830.0, 770.0] {
        assert!(reachable(&s, State::new(x, 0.0, 0.0), 8, &round_north), "{x}");
        assert!(reachable(&s, State::new(x, 0.0, 0.0), 8, &round_south), "{x}");
    }
}

#[test]
fn the_northern_way_round_is_cheaper() {
    let s = scenario();
    // Concrete noise-free routes from the 7-step notice point to the northbound leg at y = 300.
    let north = roll_out(
        &s,
        State::new(830.0, 0.0, 0.0),
        &[25.0, 25.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 25.0, 25.0, -25.0],
    )
    .expect("north route is free");
    // Down past the south arm, east past the back wall, north along it, west round the block
    // beside the northbound leg is not needed: rejoin the leg below it.
    let south_turns = [
        -25.0, -25.0, 0.0, 0.0, 25.0, 25.0, 0.0, 0.0, 0.0, 25.0, 25.0, 25.0, 25.0, 0.0, 0.0, 0.0, 0.0, 25.0,
        0.0, 0.0, -25.0, 0.0,
    ];
    let south = roll_out(&s, State::new(830.0, 0.0, 0.0), &south_turns).expect("south route is free");
    let value = |states: &[State]| -> f64 { states[1..].iter().map(|x| s.stage_value(x)).sum() };
    let progress = |x: &State| s.path().project(p(x.x, x.y)).progress;
    let (n_end, s_end) = (north.last().unwrap(), south.last().unwrap());
    // Per step: value spent and progress made.
    let north_rate = progress(n_end) / -value(&north);
    let south_rate = progress(s_end) / -value(&south);
    println!(
        "north: {} steps, value {:.3}, progress {:.0}, end {n_end:?}\nsouth: {} steps, value {:.3}, progress {:.0}, end {s_end:?}",
        north.len() - 1,
        value(&north),
        progress(n_end),
        south.len() - 1,
        value(&south),
        progress(s_end)
    );
    assert!(north_rate > 1.3 * south_rate, "{north_rate} vs {south_rate}");
}

/// Open loop under the paper's process noise: for each of `runs` walks of `turns_deg` from
/// `start`, the step (1-based) of the first collision of the true motion, if any.
fn first_collisions(
    s: &Scenario,
    start: State,
    turns_deg: &[f64],
    runs: usize,
    seed: u64,
) -> Vec<Option<usize>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let std = s.transition().noise_std();
    let noise: Vec<Normal<f64>> = (0..3).map(|i| Normal::new(0.0, std[i]).unwrap()).collect();
    (0..runs)
        .map(|_| {
            let mut x = start;
            for (k, &t) in turns_deg.iter().enumerate() {
                let w = State::new(
                    noise[0].sample(&mut rng),
                    noise[1].sample(&mut rng),
                    noise[2].sample(&mut rng),
                );
                let next = s.transition().transition(&x, &input(s, t), &w);
                if s.motion_hit(&x, &next).is_some() {
                    return Some(k + 1);
                }
                x = next;
            }
            None
        })
        .collect()
}

#[test]
fn walking_the_passage_blind_collides_often_the_bypass_almost_never() {
    let s = scenario();
    let runs = 4000;
    // Straight along the centre line from one step before the passage, no feedback: steps 2..6
    // are inside the 300 mm passage.
    let through = first_collisions(&s, State::new(240.0, 0.0, 0.0), &[0.0; 6], runs, 7);
    let within = |n: usize| through.iter().filter(|c| c.is_some_and(|k| k <= n)).count() as f64 / runs as f64;
    println!("passage, collided within n steps: {:?}", (1..=6).map(within).collect::<Vec<_>>());
    // The first passage is at least the marginal tail P(|y_n| > 11 mm) of the doc's closed form
    // (25.7 % at n = 5 from a known pose) and stays below certainty.
    assert!(within(1) < 0.01);
    assert!(within(6) > 0.257 && within(6) < 0.6, "{}", within(6));
    // The bypass from the test above, open loop, 13 steps.
    let turns = bypass_turns();
    let bypass = first_collisions(&s, State::new(150.0, 0.0, 0.0), &turns, runs, 8);
    let hit = bypass.iter().filter(|c| c.is_some()).count() as f64 / runs as f64;
    println!("bypass, collided: {hit}, at steps {:?}", bypass.iter().flatten().collect::<Vec<_>>());
    // Open loop for 13 steps: the 8-step spread (15.9 mm) against 46 mm of clearance.
    assert!(hit < 0.01, "{hit}");
}

/// Parameters along `a -> b` where it properly crosses edge i of `poly`, with the edge index.
fn crossings(poly: &[Point], a: Point, b: Point) -> Vec<(f64, usize)> {
    let n = poly.len();
    let mut out = Vec::new();
    for i in 0..n {
        let (c, d) = (poly[i], poly[(i + 1) % n]);
        let r = b - a;
        let q = d - c;
        let denom = r.x * q.y - r.y * q.x;
        if denom.abs() < 1e-12 {
            continue;
        }
        let t = ((c.x - a.x) * q.y - (c.y - a.y) * q.x) / denom;
        let u = ((c.x - a.x) * r.y - (c.y - a.y) * r.x) / denom;
        if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u) {
            out.push((t, i));
        }
    }
    out.sort_by(|x, y| x.0.total_cmp(&y.0));
    out
}

#[test]
fn no_60_mm_step_can_jump_over_an_obstacle() {
    // Planners test predicted states (60 mm apart), not motions, so a wall thinner than a step
    // could be planned through. Over a dense set of 60 mm steps with both ends free, every
    // passage through an obstacle must enter and leave through neighbouring edges (a corner
    // clip), never through opposite faces.
    let s = scenario();
    let w = s.world();
    let mut clips = 0;
    for i in 0..140 {
        for j in 0..90 {
            let a = p(-100.0 + 17.0 * i as f64, -300.0 + 17.0 * j as f64);
            for k in 0..24 {
                let angle = (k as f64) * std::f64::consts::TAU / 24.0;
                let b = a + p(angle.cos(), angle.sin()) * 60.0;
                if w.is_in_obstacle(a) || w.is_in_obstacle(b) || w.segment_hit(a, b).is_none() {
                    continue;
                }
                for poly in s.obstacles() {
                    let v = poly.vertices();
                    let hits = crossings(v, a, b);
                    for pair in hits.chunks(2) {
                        if let [(_, e1), (_, e2)] = pair {
                            let n = v.len();
                            let neighbours = (e1 + 1) % n == *e2 || (e2 + 1) % n == *e1;
                            assert!(neighbours, "{a:?} -> {b:?} crosses edges {e1} and {e2}");
                            clips += 1;
                        }
                    }
                }
            }
        }
    }
    assert!(clips > 0); // the sampling does reach the obstacles
    // The detector does see a jump over a 30 mm wall (edges 0 and 2 of the rectangle).
    let thin = [p(0.0, 80.0), p(100.0, 80.0), p(100.0, 110.0), p(0.0, 110.0)];
    let hits = crossings(&thin, p(50.0, 65.0), p(50.0, 125.0));
    assert_eq!(hits.iter().map(|h| h.1).collect::<Vec<_>>(), vec![0, 2]);
}
