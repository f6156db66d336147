//! Dev tool: repeat one reduction for profiling (`perf record`).
//! `cargo run --release -p pds-lab --bin profile_one -- 500 25 200`
use dm_reduce::{Reduce, Reducer};
use pds_lab::synthetic::posterior_like;

fn main() -> Result<(), dm_reduce::Error> {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let (m, l, reps) = (
        args.first().copied().unwrap_or(500),
        args.get(1).copied().unwrap_or(25),
        args.get(2).copied().unwrap_or(200),
    );
    let seed: u64 = std::env::var("SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(1000);
    let input = posterior_like(m, seed + m as u64);
    let mut reducer = Reducer::<3>::default();
    let mut d = 0.0;
    for _ in 0..reps {
        d += reducer.reduce(&input, l)?.report.distance;
    }
    let r = reducer.reduce(&input, l)?.report;
    println!("{} {:?}", d / reps as f64, r);
    Ok(())
}
