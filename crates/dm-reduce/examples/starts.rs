//! Dev tool: per solver/start configuration and input seed, our distance and CPU time relative to
//! KIT's (results and times saved by `benches/compare_kit.py` under
//! `target-dm-reduce/compare_kit/seed<S>`), and how many (seed, size) cases meet the targets
//! (D_ours/D_KIT <= 1; >= 500x on 500->25 and 250->20, >= 100x on the smaller sizes, CPU time).
//! Configurations: the default (trust-region Newton, strided start), the previous default (hybrid
//! L-BFGS/Newton), and both with a full three-start race (`race_starts`: strided, k-means++,
//! standard-normal set).
//! `cargo run --release -p dm-reduce --example starts -- 1000 2000 3000 4000 5000`
use dirac_mixture::distance::{Form, distance};
use dirac_mixture::{DiracMixture, Vector};
use dm_reduce::{Init, Reduce, Reducer, ReducerOptions, Solver, synthetic::posterior_like};

const SIZES: [(usize, usize); 6] = [(500, 25), (250, 20), (125, 20), (100, 14), (70, 8), (40, 8)];

fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

/// KIT's CPU seconds for size (m, l) from kit_times.json (a flat list of objects).
fn kit_cpu(json: &str, m: usize, l: usize) -> Option<f64> {
    let key = format!("\"m\": {m}, \"l\": {l},");
    let rest = &json[json.find(&key)? + key.len()..];
    let cpu = &rest[rest.find("\"cpu\": ")? + 7..];
    cpu[..cpu.find(',')?].trim().parse().ok()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seeds: Vec<u64> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let default = ReducerOptions::default();
    let hybrid = ReducerOptions {
        solver: Solver::Hybrid { lbfgs_iterations: 15, rounds: 40 },
        newton_iterations: 20,
        ..default.clone()
    };
    let starts = vec![Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 3 }, Init::StandardNormal];
    let configs = [
        ("default", default.clone()),
        ("hybrid", hybrid.clone()),
        ("default+3", ReducerOptions { race_starts: starts.clone(), ..default.clone() }),
        ("hybrid+3", ReducerOptions { race_starts: starts, ..hybrid }),
    ];
    let mut score = vec![(0usize, 0usize, 0usize, 0.0f64); configs.len()];
    for seed in &seeds {
        let dir = format!("target-dm-reduce/compare_kit/seed{seed}");
        let times = std::fs::read_to_string(format!("{dir}/kit_times.json"))?;
        for (m, l) in SIZES {
            let dm = posterior_like(m, seed + m as u64);
            let (white, _) = dm.whiten();
            let kit_text = std::fs::read_to_string(format!("{dir}/kit_{m}_{l}.txt"))?;
            let values: Vec<f64> = kit_text.split_whitespace().map(str::parse).collect::<Result<_, _>>()?;
            let kit = DiracMixture::uniform(values.chunks(3).map(Vector::<3>::from_column_slice).collect())?;
            let d_kit = distance(&kit, &white, Form::MeanMatched)?;
            let kit_s = kit_cpu(&times, m, l).ok_or("kit_times.json")?;
            let need = if m >= 250 { 500.0 } else { 100.0 };
            let mut line = format!("{seed} {m:>3}->{l:<2}");
            for (c, (name, options)) in configs.iter().enumerate() {
                let mut r = Reducer::<3>::new(options.clone())?;
                let out = r.reduce(&dm, l)?;
                let whitening = dirac_mixture::Whitening::of(&dm);
                let ratio = distance(&whitening.whiten(&out.mixture), &white, Form::MeanMatched)? / d_kit;
                let reps = (20_000 / m).max(20);
                let c0 = cpu_ns();
                for _ in 0..reps {
                    std::hint::black_box(r.reduce(&dm, l)?);
                }
                let dt = (cpu_ns() - c0) as f64 * 1e-9 / reps as f64;
                let speed = kit_s / dt;
                let (dist_ok, speed_ok) = (ratio <= 1.0, speed >= need);
                score[c].0 += dist_ok as usize;
                score[c].1 += speed_ok as usize;
                score[c].2 += (dist_ok && speed_ok) as usize;
                score[c].3 = score[c].3.max(ratio);
                line += &format!(
                    " | {name} {ratio:.7}{} {:>3}ev {:.3}ms {speed:>4.0}x{}",
                    if dist_ok { ' ' } else { '!' },
                    out.report.evaluations,
                    dt * 1e3,
                    if speed_ok { ' ' } else { '!' }
                );
            }
            println!("{line}");
        }
    }
    for ((name, _), (d, s, b, worst)) in configs.iter().zip(&score) {
        println!(
            "{name}: distance ok {d}, speed ok {s}, both {b} of {}; worst ratio {worst:.7}",
            seeds.len() * 6
        );
    }
    Ok(())
}
