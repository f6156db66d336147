//! Prints our standard-normal sets' distances (and first-computation times), and evaluates sets
//! from another library given in a text file (see `crates/pds-lab/kit_gaussian_sets.py`) with the
//! same exact distance. Usage: `cargo run --release -p pds-lab --bin gaussian_sets [FILE]`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use dirac_mixture::gaussian::{SampleKind, SetOptions, distance_to_standard_normal, standard_normal_set};
use dirac_mixture::{DiracMixture, Vector};
use std::time::Instant;

fn dist_dyn(dim: usize, pts: &[f64]) -> f64 {
    fn go<const D: usize>(pts: &[f64]) -> f64 {
        let p = pts.chunks_exact(D).map(Vector::<D>::from_column_slice).collect();
        distance_to_standard_normal(&DiracMixture::<D>::uniform(p).unwrap(), 100.0).unwrap()
    }
    match dim {
        1 => go::<1>(pts),
        2 => go::<2>(pts),
        3 => go::<3>(pts),
        4 => go::<4>(pts),
        _ => panic!("dimension {dim} not supported by this tool"),
    }
}

fn main() {
    println!("{:<16} {:>3} {:>3} {:>12} {:>10}", "set", "D", "L", "distance", "time");
    for &(dim, count) in &[(3usize, 25usize), (3, 20), (3, 10), (3, 5), (2, 12)] {
        for (name, kind, symmetric) in [
            ("ours-optimal", SampleKind::Optimal, false),
            ("ours-matched", SampleKind::MomentMatched, false),
            ("ours-sym-match", SampleKind::MomentMatched, true),
        ] {
            let t = Instant::now();
            let Ok(set) = standard_normal_set(dim, count, SetOptions { kind, symmetric }) else {
                println!("{name:<16} {dim:>3} {count:>3}   (impossible)");
                continue;
            };
            let dt = t.elapsed();
            let d = dist_dyn(dim, set.coordinates());
            println!("{name:<16} {dim:>3} {count:>3} {d:>12.4e} {:>8.2}ms", dt.as_secs_f64() * 1e3);
        }
    }
    if let Some(file) = std::env::args().nth(1) {
        let text = std::fs::read_to_string(&file).unwrap();
        let mut lines = text.lines();
        while let Some(head) = lines.next() {
            let f: Vec<&str> = head.split_whitespace().collect();
            let (name, dim, count): (&str, usize, usize) =
                (f[0], f[1].parse().unwrap(), f[2].parse().unwrap());
            let mut pts = Vec::new();
            for _ in 0..count {
                pts.extend(lines.next().unwrap().split_whitespace().map(|v| v.parse::<f64>().unwrap()));
            }
            let d = dist_dyn(dim, &pts);
            println!(
                "{name:<16} {dim:>3} {count:>3} {d:>12.4e} {:>8.2}ms  (KIT optimisation time)",
                f[3].parse::<f64>().unwrap() * 1e3
            );
        }
    }
}
