//! Dev tool: distance, iterations and time per initialisation strategy and solver.
//! `cargo run --release -p dm-reduce --example explore`
use dm_reduce::{Init, Reduce, Reducer, ReducerOptions, Solver, synthetic::posterior_like};
use std::time::Instant;

const SIZES: [(usize, usize); 6] = [(500, 25), (250, 20), (125, 20), (100, 14), (70, 8), (40, 8)];

fn main() -> Result<(), dm_reduce::Error> {
    let inits = [
        ("strided", Init::Strided),
        ("kmeans++", Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 3 }),
        ("stdnormal", Init::StandardNormal),
    ];
    let solvers = [Solver::Hybrid { lbfgs_iterations: 15, rounds: 40 }];
    for (solver, coarse_factor) in [(solvers[0], 0), (solvers[0], 3), (solvers[0], 4), (solvers[0], 6)] {
        for (name, init) in inits {
            let mut reducer =
                Reducer::<3>::new(ReducerOptions { init, solver, coarse_factor, ..Default::default() })?;
            let mut line = format!("coarse {coarse_factor} {name:>9}:");
            for (m, l) in SIZES {
                let input = posterior_like(m, 1000 + m as u64);
                let r = reducer.reduce(&input, l)?;
                let reps = (20_000 / m).max(5);
                let t = Instant::now();
                for _ in 0..reps {
                    std::hint::black_box(reducer.reduce(&input, l)?);
                }
                let dt = t.elapsed().as_secs_f64() / reps as f64;
                line += &format!(
                    " | {m}->{l} {:.5e} {}ev {:.2}ms",
                    r.report.distance,
                    r.report.evaluations,
                    dt * 1e3
                );
            }
            println!("{line}");
        }
    }
    Ok(())
}
