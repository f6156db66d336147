//! Particle-filter consistency (NEES over seeded runs, chi-square band) on the walking robot
//! and on the unicycle (`bench_harness::systems::unicycle`), with and without regularisation after
//! resampling. The full table, with more runs, is in docs/filters.md (pds-lab's
//! `filter_consistency`).

#[allow(dead_code)]
#[path = "common/filter_consistency.rs"]
mod consistency;

use consistency::{Consistency, MARKDOWN_HEADER, chi_square_quantile, markdown_rows};
use pds_nmpc::estimators::{ParticleFilterOptions, Regularisation};

const RUNS: usize = 50;
const SEED: u64 = 1;

fn regularised() -> ParticleFilterOptions {
    ParticleFilterOptions { regularisation: Regularisation::gaussian(), ..Default::default() }
}

fn scenario() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper-fig2.toml")
}

fn report(plain: &Consistency, kernel: &Consistency) {
    eprint!("{MARKDOWN_HEADER}{}{}", markdown_rows("SIR", plain), markdown_rows("regularised", kernel));
}

#[test]
fn chi_square_quantiles_match_tables() {
    // Published values for 100 degrees of freedom.
    assert!((chi_square_quantile(100.0, 0.025) - 74.222).abs() < 0.05);
    assert!((chi_square_quantile(100.0, 0.975) - 129.561).abs() < 0.05);
    assert!((chi_square_quantile(100.0, 0.5) - 99.334).abs() < 0.05);
}

#[test]
fn walker_filter_consistency() -> Result<(), Box<dyn std::error::Error>> {
    let plain = consistency::walker(&scenario(), RUNS, SEED, ParticleFilterOptions::default())?;
    let kernel = consistency::walker(&scenario(), RUNS, SEED, regularised())?;
    report(&plain, &kernel);
    assert_regularised_consistent(&plain, &kernel);
    // Plain SIR is overconfident here (ANEES 7.5 for 50 runs, seed 1), mostly in the heading:
    // resampling every step with 500 particles and 10 precise ranges leaves too few distinct
    // headings (squared error 2.2 times the filter's heading variance).
    let (_, hi) = plain.band();
    assert!(plain.mean_anees() > hi, "SIR ANEES {} not above the band", plain.mean_anees());
    assert!(plain.ratios[2] > 1.5, "SIR heading ratio {}", plain.ratios[2]);
    Ok(())
}

#[test]
fn unicycle_filter_consistency() -> Result<(), Box<dyn std::error::Error>> {
    let plain = consistency::unicycle(RUNS, SEED, ParticleFilterOptions::default())?;
    let kernel = consistency::unicycle(RUNS, SEED, regularised())?;
    report(&plain, &kernel);
    assert_regularised_consistent(&plain, &kernel);
    Ok(())
}

/// The regularised filter's step-averaged ANEES lies inside the 95 % band, it is inside the band
/// at more steps than plain SIR, and no component's error is more than 1.25 times (or less than
/// 0.6 times) its claimed variance.
fn assert_regularised_consistent(plain: &Consistency, kernel: &Consistency) {
    assert_eq!((plain.degenerate, kernel.degenerate), (0, 0), "a filter lost all diversity");
    let (lo, hi) = kernel.band();
    let anees = kernel.mean_anees();
    assert!((lo..=hi).contains(&anees), "regularised ANEES {anees} outside [{lo}, {hi}]");
    assert!(anees < plain.mean_anees(), "regularised {anees} vs SIR {}", plain.mean_anees());
    assert!(kernel.fraction_inside() > plain.fraction_inside());
    assert!(kernel.ratios.iter().all(|r| (0.6..1.25).contains(r)), "ratios {:?}", kernel.ratios);
}
