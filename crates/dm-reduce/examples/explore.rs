//! Dev tool: distance, evaluations and time per solver setting on two input seeds.
//! `cargo run --release -p dm-reduce --example explore`
use dirac_mixture::lbfgs::LbfgsOptions;
use dm_reduce::{Reduce, Reducer, ReducerOptions, Solver, synthetic::posterior_like};
use std::time::Instant;

const SIZES: [(usize, usize); 3] = [(500, 25), (250, 20), (125, 20)];

fn main() -> Result<(), dm_reduce::Error> {
    for memory in [10usize] {
        for k in [10usize, 15] {
            let solver = Solver::Hybrid { lbfgs_iterations: k, rounds: 40 };
            let lbfgs = LbfgsOptions { memory, ..ReducerOptions::default().lbfgs };
            let mut reducer = Reducer::<3>::new(ReducerOptions { solver, lbfgs, ..Default::default() })?;
            for seed in [1000u64, 2000] {
                let mut line = format!("mem {memory} k {k} seed {seed}:");
                for (m, l) in SIZES {
                    let input = posterior_like(m, seed + m as u64);
                    let r = reducer.reduce(&input, l)?;
                    let reps = (10_000 / m).max(5);
                    let t = Instant::now();
                    for _ in 0..reps {
                        std::hint::black_box(reducer.reduce(&input, l)?);
                    }
                    let dt = t.elapsed().as_secs_f64() / reps as f64;
                    line += &format!(
                        " | {m}->{l} {:.5e} {}it {}ev {:.2}ms",
                        r.report.distance,
                        r.report.iterations,
                        r.report.evaluations,
                        dt * 1e3
                    );
                }
                println!("{line}");
            }
        }
    }
    Ok(())
}
