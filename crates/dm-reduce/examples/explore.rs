//! Dev tool: distance reached after a given number of L-BFGS iterations, per init.
//! `cargo run --release -p dm-reduce --example explore`
use dirac_mixture::lbfgs::LbfgsOptions;
use dm_reduce::{Init, Reduce, Reducer, ReducerOptions, Solver, synthetic::posterior_like};

fn main() -> Result<(), dm_reduce::Error> {
    for (m, l) in [(500usize, 25usize), (250, 20), (40, 8)] {
        let input = posterior_like(m, 1000 + m as u64);
        for (name, init) in [("strided", Init::Strided), ("kmeans", Init::KMeansPlusPlus { seed: 1, lloyd_iterations: 3 })] {
            for solver in [Solver::Lbfgs, Solver::Hybrid { lbfgs_iterations: 10, rounds: 40 }, Solver::Hybrid { lbfgs_iterations: 15, rounds: 40 }, Solver::Hybrid { lbfgs_iterations: 25, rounds: 40 }] {
                let mut line = format!("{m}->{l} {name} {solver:?}:");
                for it in [10, 20, 40, 60, 80, 120, 200, 1000] {
                    let opts = ReducerOptions {
                        init,
                        solver,
                        lbfgs: LbfgsOptions { max_iterations: it, ..ReducerOptions::default().lbfgs },
                        newton_iterations: 10,
                        ..Default::default()
                    };
                    let r = Reducer::<3>::new(opts)?.reduce(&input, l)?;
                    line += &format!(" {it}:{:.6e}({})", r.report.distance, r.report.evaluations);
                }
                println!("{line}");
            }
        }
    }
    Ok(())
}
