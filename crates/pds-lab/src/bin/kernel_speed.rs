//! Dev tool: cost of one objective+gradient evaluation, ours vs dirac-mixture's generic one.
//! `cargo run --release -p pds-lab --bin kernel_speed`
use dirac_mixture::distance::{Form, distance_with_gradient_cached, self_term};
use dirac_mixture::{DiracMixture, Vector};
use dm_reduce::objective::Objective;
use pds_lab::{cpu_ns, synthetic::posterior_like};
use std::time::Instant;

fn main() -> Result<(), dirac_mixture::Error> {
    for (m, l) in [(500usize, 25usize), (250, 20), (125, 20), (40, 8)] {
        let (white, _) = posterior_like(m, 42).whiten();
        let mut obj = Objective::<3>::new();
        obj.set_target(&white);
        let x: Vec<f64> =
            (0..l).flat_map(|i| white.points()[i * (m / l)].iter().copied().collect::<Vec<_>>()).collect();
        let mut g = vec![0.0; x.len()];
        let reps = 2_000_000 / (m * l);
        let (t0, c0) = (Instant::now(), cpu_ns());
        let mut acc = 0.0;
        for _ in 0..reps {
            acc += obj.value_gradient(std::hint::black_box(&x), &mut g);
        }
        let (wall, cpu) =
            (t0.elapsed().as_secs_f64() / reps as f64, (cpu_ns() - c0) as f64 * 1e-9 / reps as f64);
        let xm = DiracMixture::uniform(x.chunks(3).map(Vector::<3>::from_column_slice).collect())?;
        let c = self_term(&white, Form::MeanMatched)?;
        let mut gv = vec![Vector::<3>::zeros(); l];
        let (t1, c1) = (Instant::now(), cpu_ns());
        let mut acc2 = 0.0;
        for _ in 0..reps {
            acc2 += distance_with_gradient_cached(
                std::hint::black_box(&xm),
                &white,
                Form::MeanMatched,
                c,
                &mut gv,
            )?;
        }
        let (wall2, cpu2) =
            (t1.elapsed().as_secs_f64() / reps as f64, (cpu_ns() - c1) as f64 * 1e-9 / reps as f64);
        let (t2, c2) = (Instant::now(), cpu_ns());
        for _ in 0..20 {
            obj.set_target(std::hint::black_box(&white));
        }
        let (wall3, cpu3) = (t2.elapsed().as_secs_f64() / 20.0, (cpu_ns() - c2) as f64 * 1e-9 / 20.0);
        let n = x.len();
        let mut h = vec![0.0; n * n];
        let (t4, c4) = (Instant::now(), cpu_ns());
        let hreps = reps / 4 + 1;
        for _ in 0..hreps {
            obj.hessian(std::hint::black_box(&x), &mut h);
        }
        let (wall4, cpu4) =
            (t4.elapsed().as_secs_f64() / hreps as f64, (cpu_ns() - c4) as f64 * 1e-9 / hreps as f64);
        println!("{m}x{l}: hessian {:.1} us wall / {:.1} us cpu", wall4 * 1e6, cpu4 * 1e6);
        let (t5, c5) = (Instant::now(), cpu_ns());
        let mut bits = 0u64;
        for _ in 0..hreps {
            let v = obj.value_gradient_hessian(std::hint::black_box(&x), &mut g, &mut h);
            bits = v.to_bits();
        }
        let (wall5, cpu5) =
            (t5.elapsed().as_secs_f64() / hreps as f64, (cpu_ns() - c5) as f64 * 1e-9 / hreps as f64);
        let hash = g.iter().chain(&h).fold(bits, |a, v| a.rotate_left(5) ^ v.to_bits());
        println!("{m}x{l}: fused {:.1} us wall / {:.1} us cpu; bits {hash:016x}", wall5 * 1e6, cpu5 * 1e6);
        println!(
            "{m}x{l}: ours {:.1} us wall / {:.1} us cpu; dirac-mixture {:.1} / {:.1}; set_target {:.1} / {:.1}; values {:.12e} {:.12e}",
            wall * 1e6,
            cpu * 1e6,
            wall2 * 1e6,
            cpu2 * 1e6,
            wall3 * 1e6,
            cpu3 * 1e6,
            acc / reps as f64,
            acc2 / reps as f64
        );
    }
    Ok(())
}
