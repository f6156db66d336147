//! The Rust in-process time of the reductions `benches/bench_vs_kit.py` times from Python, on
//! the same input files (`input_M_L.json` written by dm-reduce's `compare_kit write`): the
//! mixture built as `pds_nmpc.reduce` builds it, one reused `Reducer`, median wall time of
//! `Reducer::reduce` over many repetitions. One JSON object per size on standard output.
//!
//! `cargo run --release --manifest-path crates/pds-nmpc-py/Cargo.toml --example reduce_timing -- DIR`
use std::time::Instant;

use dirac_mixture::{DiracMixture, Vector};
use dm_reduce::{Reduce, Reducer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).ok_or("usage: reduce_timing DIR")?;
    let mut names: Vec<_> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .filter(|n| n.starts_with("input_") && n.ends_with(".json"))
        .collect();
    names.sort();
    let mut reducer = Reducer::<3>::default();
    for name in names {
        let spec: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(format!("{dir}/{name}"))?)?;
        let m = spec["m"].as_u64().ok_or("m")? as usize;
        let l = spec["l"].as_u64().ok_or("l")? as usize;
        let points: Vec<Vector<3>> = spec["points"]
            .as_array()
            .ok_or("points")?
            .iter()
            .map(|p| {
                let c: Vec<f64> =
                    p.as_array().map(|a| a.iter().filter_map(|v| v.as_f64()).collect()).unwrap_or_default();
                Vector::<3>::from_column_slice(&c)
            })
            .collect();
        let weights: Vec<f64> =
            spec["weights"].as_array().ok_or("weights")?.iter().filter_map(|v| v.as_f64()).collect();
        let dm = DiracMixture::new(points, weights)?;
        let first = reducer.reduce(&dm, l)?;
        let reps = (20_000 / m).max(20);
        let mut wall = Vec::with_capacity(reps);
        for _ in 0..reps {
            let t = Instant::now();
            std::hint::black_box(reducer.reduce(std::hint::black_box(&dm), l)?);
            wall.push(t.elapsed().as_secs_f64());
        }
        wall.sort_by(f64::total_cmp);
        println!(
            "{{\"m\":{m},\"l\":{l},\"rust_wall_s\":{:?},\"iterations\":{},\"distance\":{:?}}}",
            wall[reps / 2],
            first.report.iterations,
            first.report.distance
        );
    }
    Ok(())
}
