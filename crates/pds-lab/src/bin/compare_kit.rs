//! The Rust half of the side-by-side comparison with KIT's C++ library
//! (`crates/pds-lab/compare_kit.py` drives it; see `docs/benchmarks.md`).
//!
//! `compare_kit write DIR [SEED [KIND]]` writes the benchmark inputs (the controller's sizes, 3-D) as JSON:
//! the input mixture in its own whitened coordinates (the problem both libraries solve).
//! `compare_kit evaluate DIR [SEED [KIND]]` times our reducer on the same inputs and measures both our result
//! and KIT's (read from `DIR/kit_M_L.txt`, one point per line, whitened coordinates) with our
//! distance, printing one JSON object per size. KIND is a [`pds_lab::synthetic::by_kind`] name
//! (default `posterior`); the input of size `M` is drawn with seed `SEED + M`.
use dirac_mixture::distance::{Form, distance};
use dirac_mixture::{DiracMixture, Vector};
use dm_reduce::{Reduce, Reducer};
use pds_lab::{cpu_ns, synthetic::by_kind};
use std::fmt::Write as _;
use std::time::Instant;

/// The controller's sizes (input M -> reduced L).
const SIZES: [(usize, usize); 6] = [(500, 25), (250, 20), (125, 20), (100, 14), (70, 8), (40, 8)];

fn input(kind: &str, m: usize, seed: u64) -> Result<DiracMixture<3>, String> {
    by_kind(kind, m, seed + m as u64).ok_or_else(|| format!("unknown input kind {kind:?}"))
}

fn json_points(points: &[Vector<3>]) -> String {
    let rows: Vec<String> = points.iter().map(|p| format!("[{:?},{:?},{:?}]", p[0], p[1], p[2])).collect();
    format!("[{}]", rows.join(","))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (mode, dir) = match (args.get(1), args.get(2)) {
        (Some(m), Some(d)) => (m.as_str(), std::path::PathBuf::from(d)),
        _ => return Err("usage: compare_kit write|evaluate DIR [SEED [KIND]]".into()),
    };
    // Seed base of the inputs (1000 is what the criterion benches use).
    let seed: u64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(1000);
    let kind = args.get(4).map_or("posterior", String::as_str);
    std::fs::create_dir_all(&dir)?;
    for (m, l) in SIZES {
        let dm = input(kind, m, seed)?;
        let (white, _) = dm.whiten();
        match mode {
            "write" => {
                let weights: Vec<String> = white.weights().iter().map(|w| format!("{w:?}")).collect();
                let json = format!(
                    "{{\"m\":{m},\"l\":{l},\"n\":3,\"points\":{},\"weights\":[{}]}}\n",
                    json_points(white.points()),
                    weights.join(",")
                );
                std::fs::write(dir.join(format!("input_{m}_{l}.json")), json)?;
            }
            "evaluate" => {
                let mut reducer = Reducer::<3>::default();
                let ours = reducer.reduce(&dm, l)?;
                let reps = (40_000 / m).max(5);
                let mut wall = Vec::with_capacity(reps);
                // The scheduler's CPU-time counter advances in ticks: measure the whole batch.
                let c = cpu_ns();
                for _ in 0..reps {
                    let t = Instant::now();
                    std::hint::black_box(reducer.reduce(std::hint::black_box(&dm), l)?);
                    wall.push(t.elapsed().as_secs_f64());
                }
                let cpu = (cpu_ns() - c) as f64 * 1e-9 / reps as f64;
                wall.sort_by(f64::total_cmp);
                let whitening = dirac_mixture::Whitening::of(&dm);
                let d_ours = distance(&whitening.whiten(&ours.mixture), &white, Form::MeanMatched)?;
                let kit_text = std::fs::read_to_string(dir.join(format!("kit_{m}_{l}.txt")))?;
                let values: Vec<f64> =
                    kit_text.split_whitespace().map(str::parse).collect::<Result<_, _>>()?;
                let kit =
                    DiracMixture::uniform(values.chunks(3).map(Vector::<3>::from_column_slice).collect())?;
                let kit_mean_error = (kit.mean() - white.mean()).norm();
                let d_kit = distance(&kit, &white, Form::MeanMatched)?;
                let d_kit_large_b = distance(&kit, &white, Form::LargeB { b_max: 100.0 })?;
                let mut line = String::new();
                write!(
                    line,
                    "{{\"m\":{m},\"l\":{l},\"ours_wall_s\":{:?},\"ours_cpu_s\":{:?},\"d_ours\":{:?},\"d_kit\":{:?},\
                     \"d_kit_large_b100\":{:?},\"kit_mean_error\":{:?},\"ours_iterations\":{},\"ours_evaluations\":{}}}",
                    wall[reps / 2],
                    cpu,
                    d_ours,
                    d_kit,
                    d_kit_large_b,
                    kit_mean_error,
                    ours.report.iterations,
                    ours.report.evaluations
                )?;
                println!("{line}");
            }
            _ => return Err(format!("unknown mode {mode}").into()),
        }
    }
    Ok(())
}
