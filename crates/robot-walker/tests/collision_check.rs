//! The planner's collision check: pose (the paper's g) or motion segment (default).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::float_cmp)] // -4 is returned exactly

use nmpc_tree::ValueFunction;
use robot_walker::Scenario;
use robot_walker::model::WalkerInput;
use robot_walker::value::{CollisionCheck, State};

fn scenario_with(check: Option<&str>) -> Result<Scenario, robot_walker::Error> {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/paper-fig2.toml"))
            .unwrap();
    let text = match check {
        Some(c) if text.contains("[value]") => {
            text.replacen("[value]", &format!("[value]\ncollision_check = \"{c}\""), 1)
        }
        Some(c) => format!("{text}\n[value]\ncollision_check = \"{c}\"\n"),
        None => text,
    };
    Scenario::from_toml_str(&text, "test.toml")
}

#[test]
fn default_is_motion_and_pose_can_be_chosen() {
    assert_eq!(scenario_with(None).unwrap().value_params().collision_check, CollisionCheck::Motion);
    assert_eq!(scenario_with(Some("pose")).unwrap().value_params().collision_check, CollisionCheck::Pose);
    let err = scenario_with(Some("sometimes")).unwrap_err().to_string();
    assert!(err.contains("test.toml:") && err.contains("sometimes"), "{err}");
}

#[test]
fn motion_check_sees_a_step_into_an_obstacle_that_the_pose_check_misses_only_at_the_pose() {
    let motion = scenario_with(None).unwrap();
    let pose = scenario_with(Some("pose")).unwrap();
    let (gm, gp) = (motion.value_function(), pose.value_function());
    let obstacle = &motion.obstacles()[0];
    let v = obstacle.vertices();
    // Aim from outside straight at the obstacle's first vertex region: find a free state whose
    // 60 mm step ends inside or crosses the obstacle.
    let target = v[0];
    let mut found = false;
    for k in 0..360 {
        let a = (k as f64).to_radians();
        let x = State::new(target.x - 40.0 * a.cos(), target.y - 40.0 * a.sin(), a);
        let u = WalkerInput::new(60.0, 0.0);
        if motion.world().is_in_obstacle(robot_walker::geometry::Point::new(x.x, x.y)) {
            continue;
        }
        let end = robot_walker::model::nominal_step(&x, &u);
        if motion.motion_hit(&x, &end).is_some() {
            assert_eq!(ValueFunction::stage_value(&gm, 0, &x, &u), -4.0);
            assert!(ValueFunction::stage_value(&gp, 0, &x, &u) > -4.0, "the pose check only looks at x");
            assert!(!ValueFunction::stage_value_is_state_only(&gm));
            assert!(ValueFunction::stage_value_is_state_only(&gp));
            found = true;
            break;
        }
    }
    assert!(found, "no free state found whose step hits obstacle 0");
}

/// The search takes a node's stage values for all inputs at once (`stage_values`: one path
/// projection per state); it must equal `stage_value` per input bit for bit, under both
/// collision checks, near and far from obstacles, and for non-finite states.
#[test]
fn stage_values_for_all_inputs_equal_stage_value_per_input() {
    for check in [None, Some("pose")] {
        let scenario = scenario_with(check).unwrap();
        let g = scenario.value_function();
        let inputs = scenario.inputs().to_vec();
        let mut out = vec![f64::NAN; inputs.len()];
        let mut collisions = 0;
        for i in 0..4000 {
            let t = i as f64;
            let x = State::new(
                -200.0 + 2400.0 * (0.618_033_988_7 * t).fract(),
                -600.0 + 1800.0 * (0.754_877_666_2 * t).fract(),
                -7.0 + 14.0 * (0.569_840_290_9 * t).fract(),
            );
            g.stage_values(0, &x, &inputs, &mut out);
            for (o, u) in out.iter().zip(&inputs) {
                let one = ValueFunction::stage_value(&g, 0, &x, u);
                assert_eq!(o.to_bits(), one.to_bits(), "{x:?} {u:?}");
                collisions += usize::from(one == g.collision_value());
            }
        }
        assert!(collisions > 0, "the states must reach the obstacles");
        let bad = State::new(f64::NAN, 0.0, 0.0);
        g.stage_values(0, &bad, &inputs, &mut out);
        assert!(
            out.iter()
                .zip(&inputs)
                .all(|(o, u)| o.to_bits() == ValueFunction::stage_value(&g, 0, &bad, u).to_bits())
        );
    }
}
