//! Reducer calls and their time per (input size, target size) for PDS-SNMPC decisions (H = 7,
//! L_w = 5) from the 24 starts of the L_w study, with the workspace reducer.
//!
//! Run: `cargo run --release -p pds-lab --bin reduction_profile`
#![allow(missing_docs, clippy::unwrap_used)]
#[path = "../../../nmpc-tree/benches/support/toy.rs"]
mod toy;
use dm_reduce::{Reduce, Reducer, Reduction};
use nmpc_tree::{ComponentSchedule, DiracMixture, DiracMixturePropagator, SearchOptions, TreeSearch};
use std::time::Instant;
struct Counting(Reducer<3>, std::collections::BTreeMap<(usize, usize), (usize, f64)>);
impl Reduce<3> for Counting {
    fn reduce(&mut self, input: &DiracMixture<3>, count: usize) -> dm_reduce::Result<Reduction<3>> {
        let t = Instant::now();
        let r = self.0.reduce(input, count);
        let e = self.1.entry((input.len(), count)).or_insert((0, 0.0));
        e.0 += 1;
        e.1 += t.elapsed().as_secs_f64() * 1e3;
        r
    }
    fn reduce_from(
        &mut self,
        input: &DiracMixture<3>,
        init: &DiracMixture<3>,
    ) -> dm_reduce::Result<Reduction<3>> {
        self.0.reduce_from(input, init)
    }
}
fn main() {
    let value = toy::PathValue::default();
    let inputs = toy::inputs();
    let mut p = DiracMixturePropagator::new(
        toy::model(),
        Counting(Reducer::default(), Default::default()),
        ComponentSchedule::pds(),
        5,
    )
    .unwrap();
    let t = Instant::now();
    let mut total = nmpc_tree::SearchStats::default();
    for k in 0..24 {
        let x = 60.0 + 140.0 * ((k % 4) as f64 / 3.0);
        let y = -60.0 + 120.0 * (((k / 4) % 3) as f64 / 2.0);
        let heading = if k / 12 == 0 { -0.2 } else { 0.2 };
        let prior = toy::belief([x, y, heading], [10.0, 10.0, 2f64.to_radians()], 25);
        let plan = TreeSearch::new(SearchOptions { warm_start: false, ..SearchOptions::new(7) })
            .unwrap()
            .plan(&mut p, &value, &inputs, &prior)
            .unwrap();
        total.nodes_expanded += plan.stats.nodes_expanded;
        total.propagations += plan.stats.propagations;
        total.reductions += plan.stats.reductions;
    }
    println!("{:?} total {:.2} ms", total, t.elapsed().as_secs_f64() * 1e3);
    for (k, v) in &p.reducer().1 {
        println!("{k:?}: {} calls, {:.2} ms", v.0, v.1);
    }
}
