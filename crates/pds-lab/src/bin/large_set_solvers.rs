//! The large-set solver of `dirac_mixture::gaussian` with and without its block-Jacobi
//! preconditioner, side by side in one run: CPU time, iterations and distance per size.
//!
//! `large_set_solvers DIMS COUNTS [SOLVERS] [KIND]`, e.g.
//! `large_set_solvers 2,3,6 100,250,500,1000 large,plain matched`: one JSON line per
//! (dimension, count, solver), the solvers alternating size by size so both see the same load;
//! then per dimension and solver the least-squares exponent of CPU time and of iterations
//! against the count.
use dirac_mixture::gaussian::{SampleKind, SetOptions, SetSolver, compute_uncached_stats};
use pds_lab::cpu_ns;

fn list<T: std::str::FromStr>(text: &str) -> Result<Vec<T>, Box<dyn std::error::Error>>
where
    T::Err: std::fmt::Display,
{
    text.split(',').map(|v| v.parse::<T>().map_err(|e| format!("{v}: {e}").into())).collect()
}

/// Slope of `ln y` against `ln x` (least squares).
fn exponent(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|(x, y)| (x.ln(), y.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(dims), Some(counts)) = (args.get(1), args.get(2)) else {
        return Err(
            "usage: large_set_solvers DIMS COUNTS [large,plain,three-starts] [matched|optimal]".into()
        );
    };
    let dims: Vec<usize> = list(dims)?;
    let counts: Vec<usize> = list(counts)?;
    let solvers: Vec<(&str, SetSolver)> = args
        .get(3)
        .map_or("large,plain", String::as_str)
        .split(',')
        .map(|s| match s {
            "large" => Ok(("large", SetSolver::Large)),
            "plain" => Ok(("plain", SetSolver::LargePlain)),
            "three-starts" => Ok(("three-starts", SetSolver::ThreeStarts)),
            other => Err(format!("unknown solver {other}")),
        })
        .collect::<Result<_, _>>()?;
    let kind = match args.get(4).map_or("matched", String::as_str) {
        "matched" => SampleKind::MomentMatched,
        "optimal" => SampleKind::Optimal,
        other => return Err(format!("unknown kind {other}").into()),
    };
    let options = SetOptions { kind, symmetric: args.iter().any(|a| a == "--symmetric") };
    for &dim in &dims {
        let mut fits: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new(); solvers.len()];
        for &count in &counts {
            for (s, &(name, solver)) in solvers.iter().enumerate() {
                let c = cpu_ns();
                let (set, stats) = compute_uncached_stats(dim, count, options, solver)?;
                let cpu = (cpu_ns() - c) as f64 * 1e-9;
                println!(
                    "{{\"dim\":{dim},\"count\":{count},\"solver\":\"{name}\",\"cpu\":{cpu:.3},\"iterations\":{},\
                     \"evaluations\":{},\"starts\":{},\"distance\":{:e}}}",
                    stats.iterations,
                    stats.evaluations,
                    stats.starts,
                    set.distance()
                );
                fits[s].push((count as f64, cpu, stats.iterations as f64 / stats.starts as f64));
            }
        }
        if counts.len() > 1 {
            for (s, &(name, _)) in solvers.iter().enumerate() {
                let cpu: Vec<(f64, f64)> = fits[s].iter().map(|&(l, c, _)| (l, c)).collect();
                let its: Vec<(f64, f64)> = fits[s].iter().map(|&(l, _, i)| (l, i)).collect();
                println!(
                    "{{\"dim\":{dim},\"solver\":\"{name}\",\"cpu_exponent\":{:.2},\"iterations_per_start_exponent\":{:.2}}}",
                    exponent(&cpu),
                    exponent(&its)
                );
            }
        }
    }
    Ok(())
}
