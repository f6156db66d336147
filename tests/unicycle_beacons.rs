//! The second system (examples/unicycle_beacons.rs), short: PDS-SNMPC must collide less often
//! than deterministic NMPC, and the loop must take the heading past +-180 deg.

#[allow(dead_code, unreachable_pub)]
#[path = "../examples/unicycle_beacons.rs"]
mod unicycle;

#[test]
fn pds_collides_less_than_the_deterministic_planner() -> Result<(), Box<dyn std::error::Error>> {
    let setup = unicycle::Setup { runs: 12, steps: 40, seed: 3, particles: 200, ..Default::default() };
    let summaries = unicycle::compare(&setup)?;
    let (pds, det) = (&summaries[0], &summaries[1]);
    eprint!("{}", unicycle::table(&setup, &summaries));
    assert_eq!((pds.name, det.name), ("PDS-SNMPC", "deterministic"));
    assert!(pds.collisions < det.collisions, "pds {} vs det {} collisions", pds.collisions, det.collisions);
    // Collisions end runs early: the planner that avoids them gets further along the lane.
    assert!(
        pds.mean_progress > det.mean_progress,
        "pds {} vs det {} m",
        pds.mean_progress,
        det.mean_progress
    );
    // The loop is driven through the top of the lane, where the heading passes 180 deg.
    assert!(pds.max_heading_deg > 185.0, "heading only reached {}", pds.max_heading_deg);
    Ok(())
}

#[test]
fn bearings_wrap_and_residuals_are_wrapped() {
    use pds_nmpc::estimators::nalgebra::DVector;
    use pds_nmpc::nmpc_tree::prelude::*;
    use std::f64::consts::PI;
    assert!((unicycle::wrap(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
    assert!((unicycle::wrap(-PI) - PI).abs() < 1e-12);
    let sensor = unicycle::Bearings { beacons: vec![[-1.0, 0.0]], std: 0.01 };
    // Facing +x with the beacon behind: bearing +-pi; an unwrapped heading of 2 pi is the same pose.
    let z = sensor.measure(&Vector::<3>::new(0.0, 0.0, 2.0 * PI));
    assert!((z[0].abs() - PI).abs() < 1e-9);
    let mut r = DVector::zeros(1);
    sensor.residual_into(&DVector::from_element(1, PI - 0.01), &DVector::from_element(1, -PI + 0.01), &mut r);
    assert!((r[0] + 0.02).abs() < 1e-12, "residual {}", r[0]);
}
