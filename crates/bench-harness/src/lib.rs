//! `bench-harness`: the `pds-bench` binary and the library behind it.
#![deny(missing_docs)]

pub mod cli;
pub mod compare;
pub mod config;
pub mod dmtools;
mod error;
pub mod plot;
pub mod progress;
pub mod records;
pub mod seeds;
pub mod sim;
pub mod table;

pub use error::{HarnessError, Result};

/// The summary `scenario check` prints.
pub fn scenario_summary(file: &config::ScenarioFile) -> String {
    use std::fmt::Write as _;
    let s = &file.scenario;
    let mut out = String::new();
    let start = s.start();
    let _ = writeln!(out, "scenario {} ({}): OK", s.name(), file.path.display());
    if !s.description().is_empty() {
        let _ = writeln!(out, "  {}", s.description());
    }
    let _ = writeln!(
        out,
        "  start: ({:.1}, {:.1}) mm, heading {:.1} deg",
        start[0],
        start[1],
        start[2].to_degrees()
    );
    let _ = writeln!(out, "  path: {} points, {:.0} mm long", s.path_points().len(), s.path().length());
    let _ = writeln!(out, "  obstacles: {}; landmarks: {}; inputs: {}", s.obstacles().len(), s.landmarks().len(), s.inputs().len());
    let p = s.value_params();
    let _ = writeln!(out, "  budget {} , max steps {}, particles {}", p.budget, p.max_steps, s.particles());
    let c = &file.controllers;
    let _ = writeln!(
        out,
        "  controllers: pds {:?}, det H={}, ekf H={} ({} MC), dm H={} L={}, L_w={}",
        c.pds.schedule, c.det.horizon, c.ekf.horizon, c.ekf.mc_samples, c.dm.horizon, c.dm.components, c.noise_components
    );
    out
}
