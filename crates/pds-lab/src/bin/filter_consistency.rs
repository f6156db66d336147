//! The particle filter's consistency (ANEES over seeded open-loop runs against the chi-square
//! band, per-component error-to-variance ratios) on the walker (paper-fig2 landmarks) and the
//! unicycle (`bench_harness::systems::unicycle`, its shipped map's noise and beacons), with and
//! without regularisation after resampling.
//!
//! Run from the workspace root: `cargo run --release -p pds-lab --bin filter_consistency [RUNS] [SEED]`
//! (defaults 100 runs, seed 1). Prints the Markdown table of `docs/filters.md`.
#![allow(missing_docs)]

#[allow(dead_code)]
#[path = "../../../../tests/common/filter_consistency.rs"]
mod consistency;

use pds_nmpc::estimators::{ParticleFilterOptions, Regularisation};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let runs: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(100);
    let seed: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(1);
    let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper-fig2.toml");
    let filters = [
        ("SIR", ParticleFilterOptions::default()),
        (
            "regularised (h_opt)",
            ParticleFilterOptions { regularisation: Regularisation::gaussian(), ..Default::default() },
        ),
        (
            "regularised (2 h_opt)",
            ParticleFilterOptions {
                regularisation: Regularisation::GaussianKernel { bandwidth_factor: 2.0 },
                ..Default::default()
            },
        ),
    ];
    println!("filter_consistency: {runs} runs, seed {seed}\n");
    print!("{}", consistency::MARKDOWN_HEADER);
    for (label, options) in filters {
        print!(
            "{}",
            consistency::markdown_rows(label, &consistency::walker(&scenario, runs, seed, options)?)
        );
    }
    for (label, options) in filters {
        print!("{}", consistency::markdown_rows(label, &consistency::unicycle(runs, seed, options)?));
    }
    Ok(())
}
