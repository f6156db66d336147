//! Research and profiling tools of the pds-nmpc workspace. Not published, and no library crate
//! depends on it: what the shipped crates' docs cite as measured comes from these binaries
//! (`src/bin/`), run from the workspace root with `cargo run --release -p pds-lab --bin NAME`.
//!
//! - `compare_kit` (driven by `crates/pds-lab/compare_kit.py`): dm-reduce side by side with
//!   KIT's C++ library on the controller's reduction sizes.
//! - `gaussian_sets` (driven by `crates/pds-lab/kit_gaussian_sets.py`): dirac-mixture's
//!   standard-normal sets against KIT's, all measured with our exact distance.
//! - `starts`: solver/start configurations of dm-reduce against KIT's saved results.
//! - `kernel_speed`: cost of one objective evaluation (value + gradient, Hessian, fused) of
//!   dm-reduce against dirac-mixture's generic distance.
//! - `profile_one`: one reduction repeated, for `perf record`.
//! - `noise_components_study`: the study behind nmpc-tree's `DEFAULT_NOISE_COMPONENTS`.
//! - `reduction_profile`: reducer calls and time per size in PDS-SNMPC decisions.
//! - `filter_consistency`: NEES of the particle filter with and without regularisation on the
//!   walker and the unicycle (the table of `docs/filters.md`).
//! - `regularised_closed_loop`: closed-loop failures and progress of the unicycle and the walker
//!   (paper-fig2) with and without regularisation (`docs/filters.md`).
//! - `schedule_sweep`: PDS-SNMPC component schedules on the unicycle
//!   (`bench_harness::systems::unicycle`, closed loops of [`unicycle`]), with exact tests
//!   ([`exact`]) against the deterministic planner.
//!
//! The commands and the figures they gave are in the project's `docs/benchmarks.md` and
//! `docs/nmpc-tree.md`; the filter figures in `docs/filters.md`.
#![deny(missing_docs)]

pub mod exact;
pub mod unicycle;

#[path = "../../dm-reduce/tests/support/synthetic.rs"]
pub mod synthetic;

/// CPU time of this thread in ns (the scheduler's run time from `/proc/self/schedstat`, robust
/// against the shared machine's time slicing); `0` where that file does not exist.
pub fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}
