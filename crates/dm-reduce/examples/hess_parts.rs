//! Dev tool: Hessian cost split (target-size dependent part vs the rest).
use dm_reduce::{objective::Objective, synthetic::posterior_like};
use std::time::Instant;
fn main() {
    for m in [500usize, 8] {
        let (white, _) = posterior_like(m, 42).whiten();
        let (white500, _) = posterior_like(500, 42).whiten();
        let mut obj = Objective::<3>::new();
        obj.set_target(&white);
        let x: Vec<f64> =
            (0..25).flat_map(|i| white500.points()[i * 20].iter().copied().collect::<Vec<_>>()).collect();
        let mut h = vec![0.0; 75 * 75];
        let mut g = vec![0.0; 75];
        let t = Instant::now();
        for _ in 0..2000 {
            obj.hessian(std::hint::black_box(&x), &mut h);
        }
        let th = t.elapsed().as_secs_f64() / 2000.0;
        let t = Instant::now();
        for _ in 0..2000 {
            obj.value_gradient(std::hint::black_box(&x), &mut g);
        }
        let tg = t.elapsed().as_secs_f64() / 2000.0;
        println!("M={m}: hessian {:.1} us, value_gradient {:.1} us", th * 1e6, tg * 1e6);
    }
}
