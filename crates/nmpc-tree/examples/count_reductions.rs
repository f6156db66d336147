#![allow(missing_docs, clippy::unwrap_used)]
#[path = "../benches/toy.rs"]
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
    let prior = toy::start_belief(25);
    let mut p = DiracMixturePropagator::new(
        toy::model(),
        Counting(Reducer::default(), Default::default()),
        ComponentSchedule::pds(),
        5,
    )
    .unwrap();
    let t = Instant::now();
    let plan = TreeSearch::new(SearchOptions { horizon: 7, warm_start: false })
        .unwrap()
        .plan(&mut p, &value, &inputs, &prior)
        .unwrap();
    println!("{:?} total {:.2} ms", plan.stats, t.elapsed().as_secs_f64() * 1e3);
    for (k, v) in &p.reducer().1 {
        println!("{k:?}: {} calls, {:.2} ms", v.0, v.1);
    }
}
