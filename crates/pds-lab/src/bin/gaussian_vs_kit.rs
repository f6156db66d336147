//! The Rust half of the side-by-side of standard-normal sets with KIT's C++ library
//! (`crates/pds-lab/gaussian_vs_kit.py` drives it; results in `docs/benchmarks.md`).
//!
//! `gaussian_vs_kit DIR DIM COUNT` computes our sets of `(DIM, COUNT)` (moment-matched, the
//! default, and distance-optimal; first computation, uncached) and evaluates them and KIT's
//! set in `DIR/kit_DIM_COUNT.txt` (one point per line, as KIT returned it) with our exact
//! distance at `b_max = 100`: KIT's set as returned (compare with our optimal kind) and after
//! the KIT-style covariance correction with the Cholesky factor of its covariance (compare
//! with our moment-matched kind). Prints one JSON object. With `--three-starts` it also runs
//! the three-start solver that computed every size before the large-set solver existed (for
//! the "within 0.5 % of the former result" check; slow beyond a few hundred points). From
//! `LARGE_SET_MIN` points on it also runs the large-set solver without its preconditioner
//! (`SetSolver::LargePlain`, moment-matched), for the before/after columns.
use dirac_mixture::gaussian::{
    LARGE_SET_MIN, SampleKind, SetOptions, SetSolver, compute_uncached, compute_uncached_with,
    distance_to_standard_normal,
};
use dirac_mixture::{DiracMixture, Matrix, Vector, with_dim};
use pds_lab::cpu_ns;
use std::time::Instant;

fn kit_distances<const D: usize>(values: &[f64]) -> Result<(f64, f64), Box<dyn std::error::Error>> {
    let raw = DiracMixture::<D>::uniform(values.chunks(D).map(Vector::<D>::from_column_slice).collect())?;
    let mean = raw.mean();
    let centred = DiracMixture::<D>::uniform(raw.points().iter().map(|p| p - mean).collect())?;
    let chol = dirac_mixture::nalgebra::Cholesky::new(centred.covariance())
        .ok_or("KIT's set has a singular covariance")?;
    let inv: Matrix<D> = chol.l().try_inverse().ok_or("singular Cholesky factor")?;
    let corrected = DiracMixture::<D>::uniform(centred.points().iter().map(|p| inv * p).collect())?;
    Ok((distance_to_standard_normal(&raw, 100.0)?, distance_to_standard_normal(&corrected, 100.0)?))
}

fn timed(
    dim: usize,
    count: usize,
    kind: SampleKind,
    solver: Option<SetSolver>,
) -> Result<(f64, f64, f64), Box<dyn std::error::Error>> {
    let options = SetOptions { kind, symmetric: false };
    let (t, c) = (Instant::now(), cpu_ns());
    let set = match solver {
        None => compute_uncached(dim, count, options)?,
        Some(s) => compute_uncached_with(dim, count, options, s)?,
    };
    Ok((t.elapsed().as_secs_f64(), (cpu_ns() - c) as f64 * 1e-9, set.distance()))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(dir), Some(dim), Some(count)) = (args.get(1), args.get(2), args.get(3)) else {
        return Err("usage: gaussian_vs_kit DIR DIM COUNT [--three-starts]".into());
    };
    let (dim, count): (usize, usize) = (dim.parse()?, count.parse()?);
    let three_starts = args.iter().any(|a| a == "--three-starts");
    let kit_text = std::fs::read_to_string(std::path::Path::new(dir).join(format!("kit_{dim}_{count}.txt")))?;
    let values: Vec<f64> = kit_text.split_whitespace().map(str::parse).collect::<Result<_, _>>()?;
    let (d_kit, d_kit_corrected) =
        with_dim!(dim, D => kit_distances::<D>(&values)?, d => return Err(format!("dimension {d}").into()));
    let (mm_wall, mm_cpu, d_mm) = timed(dim, count, SampleKind::MomentMatched, None)?;
    let (opt_wall, opt_cpu, d_opt) = timed(dim, count, SampleKind::Optimal, None)?;
    let mut line = format!(
        "{{\"dim\":{dim},\"count\":{count},\"d_kit\":{d_kit:?},\"d_kit_corrected\":{d_kit_corrected:?},\
         \"mm_wall\":{mm_wall:?},\"mm_cpu\":{mm_cpu:?},\"d_mm\":{d_mm:?},\
         \"opt_wall\":{opt_wall:?},\"opt_cpu\":{opt_cpu:?},\"d_opt\":{d_opt:?}"
    );
    if count >= LARGE_SET_MIN {
        let (w, c, d) = timed(dim, count, SampleKind::MomentMatched, Some(SetSolver::LargePlain))?;
        line += &format!(",\"plain_mm_wall\":{w:?},\"plain_mm_cpu\":{c:?},\"d_plain_mm\":{d:?}");
    }
    if three_starts {
        let (w, c, d) = timed(dim, count, SampleKind::MomentMatched, Some(SetSolver::ThreeStarts))?;
        line += &format!(",\"old_mm_wall\":{w:?},\"old_mm_cpu\":{c:?},\"d_old_mm\":{d:?}");
        let (w, c, d) = timed(dim, count, SampleKind::Optimal, Some(SetSolver::ThreeStarts))?;
        line += &format!(",\"old_opt_wall\":{w:?},\"old_opt_cpu\":{c:?},\"d_old_opt\":{d:?}");
    }
    println!("{line}}}");
    Ok(())
}
