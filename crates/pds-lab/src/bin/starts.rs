//! Dev tool: per solver/start configuration and input set, our distance and CPU time relative to
//! KIT's (results and times saved by `crates/pds-lab/compare_kit.py` under
//! `target-dm-reduce/compare_kit/`), and how many (input set, size) cases meet the targets
//! (D_ours/D_KIT <= 1; >= 500x on 500->25 and 250->20, >= 100x on the smaller sizes, CPU time).
//!
//! `cargo run --release -p pds-lab --bin starts -- [CONFIG,CONFIG,...] SET...`
//! where a SET is `SEED` (posterior-like inputs, directory `seed<SEED>`) or `KIND:SEED`
//! (directory `<KIND>-seed<SEED>`, KIND a `synthetic::by_kind` name), and the optional first
//! argument lists configurations by name (see `configs` below; default: `default`).
//! `-q` as the first argument prints only the summary.
use dirac_mixture::distance::{Form, distance};
use dirac_mixture::{DiracMixture, Vector};
use dm_reduce::{Init, Reduce, Reducer, ReducerOptions, Solver};
use pds_lab::{cpu_ns, synthetic::by_kind};

const SIZES: [(usize, usize); 6] = [(500, 25), (250, 20), (125, 20), (100, 14), (70, 8), (40, 8)];

/// KIT's CPU seconds for size (m, l) from kit_times.json (a flat list of objects).
fn kit_cpu(json: &str, m: usize, l: usize) -> Option<f64> {
    let key = format!("\"m\": {m}, \"l\": {l},");
    let rest = &json[json.find(&key)? + key.len()..];
    let cpu = &rest[rest.find("\"cpu\": ")? + 7..];
    cpu[..cpu.find(',')?].trim().parse().ok()
}

/// The named configurations this tool knows.
fn config(name: &str) -> Option<ReducerOptions> {
    let default = ReducerOptions::default();
    let hybrid = ReducerOptions {
        solver: Solver::Hybrid { lbfgs_iterations: 15, rounds: 40 },
        newton_iterations: 20,
        ..default.clone()
    };
    let three = vec![Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 3 }, Init::StandardNormal];
    Some(match name {
        "default" => default,
        "hybrid" => hybrid,
        "default+3" => ReducerOptions { race_starts: three, ..default },
        "hybrid+3" => ReducerOptions { race_starts: three, ..hybrid },
        "sn" => ReducerOptions { init: Init::StandardNormal, ..default },
        "km" => ReducerOptions { init: Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 3 }, ..default },
        "thorough" => ReducerOptions::thorough(),
        "race2" => ReducerOptions {
            race_starts: vec![Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 0 }],
            ..default
        },
        "km0" => ReducerOptions { init: Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 0 }, ..default },
        _ => {
            if let Some(k) = name.strip_prefix("lbfgs") {
                let memory = if k.is_empty() { 10 } else { k.parse().ok()? };
                ReducerOptions {
                    solver: Solver::LbfgsThenNewton,
                    lbfgs: dirac_mixture::lbfgs::LbfgsOptions { memory, ..default.lbfgs },
                    ..default
                }
            } else if let Some(k) = name.strip_prefix("coarse") {
                ReducerOptions { coarse_factor: k.parse().ok()?, ..default }
            } else {
                return None;
            }
        }
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let quiet = args.first().is_some_and(|a| a == "-q");
    if quiet {
        args.remove(0);
    }
    let is_set = |a: &str| a.contains(':') || a.parse::<u64>().is_ok();
    let names: Vec<String> = match args.first() {
        Some(a) if !is_set(a) => a.split(',').map(str::to_owned).collect(),
        _ => vec!["default".into()],
    };
    if args.first().is_some_and(|a| !is_set(a)) {
        args.remove(0);
    }
    let mut configs = Vec::new();
    for n in &names {
        configs.push((n.clone(), config(n).ok_or_else(|| format!("unknown configuration {n}"))?));
    }
    let sets: Vec<(String, u64)> = args
        .iter()
        .map(|a| match a.split_once(':') {
            Some((k, s)) => s.parse().map(|s| (k.to_owned(), s)),
            None => a.parse().map(|s| ("posterior".to_owned(), s)),
        })
        .collect::<Result<_, _>>()?;
    // Per configuration: distance ok, speed ok, both, worst ratio, sum of ln(ratio) (a
    // geometric-mean distance figure), sum of ln(speed-up).
    let mut score = vec![(0usize, 0usize, 0usize, 0.0f64, 0.0f64, 0.0f64); configs.len()];
    for (kind, seed) in &sets {
        let dir = if kind == "posterior" {
            format!("target-dm-reduce/compare_kit/seed{seed}")
        } else {
            format!("target-dm-reduce/compare_kit/{kind}-seed{seed}")
        };
        let times = std::fs::read_to_string(format!("{dir}/kit_times.json"))?;
        for (m, l) in SIZES {
            let dm = by_kind(kind, m, seed + m as u64).ok_or("unknown kind")?;
            let (white, _) = dm.whiten();
            let kit_text = std::fs::read_to_string(format!("{dir}/kit_{m}_{l}.txt"))?;
            let values: Vec<f64> = kit_text.split_whitespace().map(str::parse).collect::<Result<_, _>>()?;
            let kit = DiracMixture::uniform(values.chunks(3).map(Vector::<3>::from_column_slice).collect())?;
            let d_kit = distance(&kit, &white, Form::MeanMatched)?;
            let kit_s = kit_cpu(&times, m, l).ok_or("kit_times.json")?;
            let need = if m >= 250 { 500.0 } else { 100.0 };
            let mut line = format!("{kind}:{seed} {m:>3}->{l:<2}");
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
                let s = &mut score[c];
                s.0 += dist_ok as usize;
                s.1 += speed_ok as usize;
                s.2 += (dist_ok && speed_ok) as usize;
                s.3 = s.3.max(ratio);
                s.4 += ratio.ln();
                s.5 += speed.ln();
                line += &format!(
                    " | {name} {ratio:.7}{} {:>3}ev {:.3}ms {speed:>4.0}x{}",
                    if dist_ok { ' ' } else { '!' },
                    out.report.evaluations,
                    dt * 1e3,
                    if speed_ok { ' ' } else { '!' }
                );
            }
            if !quiet {
                println!("{line}");
            }
        }
    }
    let cases = sets.len() * SIZES.len();
    for ((name, _), (d, s, b, worst, lnr, lns)) in configs.iter().zip(&score) {
        println!(
            "{name}: distance ok {d}, speed ok {s}, both {b} of {cases}; worst ratio {worst:.5}, \
             geo-mean ratio {:.6}, geo-mean speed-up {:.0}x",
            (lnr / cases as f64).exp(),
            (lns / cases as f64).exp()
        );
    }
    Ok(())
}
