//! PDS-SNMPC component schedules on the unicycle of `examples/unicycle_beacons.rs`: for each
//! schedule, the example's closed-loop runs (its own system code, run as a program with
//! `--schedule S --tsv`), against the deterministic planner over the same horizon on the same
//! truth streams. Prints a Markdown table: collisions with exact one-sided p-values against the
//! deterministic planner (Fisher on the counts, McNemar on the paired runs) and two-sided against
//! the first schedule, mean progress, and the decision's median thread CPU and wall clock.
//!
//! Run from the workspace root (builds the example if needed):
//! `cargo run --release -p pds-lab --bin schedule_sweep -- [--runs N] [--jobs J] [SCHEDULE ..]`
//! with schedules written `15,10,6,1,1,1`; `--example-bin PATH` runs a built example instead of
//! `cargo run`.
//! PDS-SNMPC component schedules on the unicycle (`bench_harness::systems::unicycle`, the
//! shipped map `scenarios/unicycle-lane.toml` unless `--scenario` says otherwise): for each
//! schedule, seeded closed-loop runs seeded as `pds-bench` seeds them (`pds_lab::unicycle`),
//! against the deterministic planner over the same horizon on the same truth streams. Prints a
//! Markdown table: collisions with exact one-sided p-values against the deterministic planner
//! (Fisher on the counts, McNemar on the paired runs, with the discordant pairs) and two-sided
//! against the first schedule, mean progress, and the decision's median thread CPU and wall
//! clock.
//!
//! Run from the workspace root:
//! `cargo run --release -p pds-lab --bin schedule_sweep -- [--runs N] [--jobs J] [--seed S]
//! [--scenario FILE] [SCHEDULE ..]` with schedules written `15,10,6,1,1,1`; `--jobs` runs that
//! many closed loops at a time (the figures do not depend on it, but for the timings).
#![allow(missing_docs)]

use std::collections::BTreeMap;

use estimators::ParticleFilterOptions;
use pds_lab::exact::{discordant, fisher_less, mcnemar_less, mcnemar_two_sided};
use pds_lab::unicycle::{Error, LanePlanner, LaneRuns, lane_runs, load};

const DEFAULT_SCHEDULES: &[&str] = &[
    "15,10,6,1,1,1",
    "15,1,1,1,1,1",
    "15,10,1,1,1,1",
    "15,10,6,3,1,1",
    "15,10,8,6,4,2",
    "8,4,2,1,1,1",
    "15,10,6,1",
    "20,10,5,1,1",
    "25,20,14,8,1,1,1",
    "15,10,6,1,1,1,1,1",
];

fn parse_schedule(text: &str) -> Result<Vec<usize>, Error> {
    text.split(',')
        .map(|n| n.trim().parse().map_err(|_| format!("'{n}' in schedule '{text}' is not a number").into()))
        .collect()
}

fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines().find_map(|l| {
                l.strip_prefix("model name").map(|m| m.trim_start_matches([' ', '\t', ':']).to_string())
            })
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, usize::from);
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(String::from));
    format!(
        "{model}, nproc {cores}{}",
        load.map_or(String::new(), |l| format!(", load average {l} at the end"))
    )
}

fn p(v: f64) -> String {
    if v < 1e-4 { format!("{v:.1e}") } else { format!("{v:.4}") }
}

fn main() -> Result<(), Error> {
    let mut runs = 100;
    let mut jobs = 1usize;
    let mut seed = 1u64;
    let mut scenario = None;
    let mut schedules = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--runs" => runs = args.next().ok_or("--runs needs a number")?.parse()?,
            "--jobs" => jobs = args.next().ok_or("--jobs needs a number")?.parse::<usize>()?.max(1),
            "--seed" => seed = args.next().ok_or("--seed needs a number")?.parse()?,
            "--scenario" => {
                scenario = Some(std::path::PathBuf::from(args.next().ok_or("--scenario needs a file")?))
            }
            _ if a.starts_with('-') => return Err(format!("unknown option {a}").into()),
            _ => schedules.push(parse_schedule(&a)?),
        }
    }
    if schedules.is_empty() {
        schedules = DEFAULT_SCHEDULES.iter().map(|s| parse_schedule(s)).collect::<Result<_, _>>()?;
    }
    let system = load(scenario.as_deref())?;
    let filter = ParticleFilterOptions::default();

    let mut pds: Vec<LaneRuns> = Vec::new();
    let mut det: BTreeMap<usize, LaneRuns> = BTreeMap::new();
    for schedule in &schedules {
        let horizon = schedule.len();
        pds.push(lane_runs(&system, &LanePlanner::Pds(schedule.clone()), runs, seed, filter, jobs)?);
        if let std::collections::btree_map::Entry::Vacant(e) = det.entry(horizon) {
            // The deterministic planner's runs do not depend on the PDS schedule.
            e.insert(lane_runs(&system, &LanePlanner::Det(horizon), runs, seed, filter, jobs)?);
        }
        eprintln!("done: {schedule:?}");
    }

    println!(
        "Unicycle schedule sweep: {runs} runs x {} steps per planner, seed {seed}, {} particles, scenario {}",
        system.scenario().run.max_steps,
        system.particles(),
        system.name()
    );
    println!("machine: {}", machine());
    let shown: Vec<String> = std::env::args().skip(1).collect();
    println!("command: schedule_sweep {} (pds-lab)\n", shown.join(" "));
    println!(
        "| planner | schedule | H | mixture steps | collisions | discordant (only PDS, only det.) | p vs det., Fisher | p vs det., McNemar | p vs first, McNemar 2-sided | mean progress [m] | median decision CPU [ms] | median decision wall [ms] |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let cpu = |r: &LaneRuns| r.median_cpu_ms().map_or_else(|| "-".to_string(), |c| format!("{c:.2}"));
    let names = |s: &[usize]| s.iter().map(usize::to_string).collect::<Vec<_>>().join(",");
    let first = pds.first().cloned();
    for (r, schedule) in pds.iter().zip(&schedules) {
        let n = r.collided.len() as u64;
        let mixture_steps = schedule.iter().filter(|&&c| c != 1).count();
        let (pairs, fisher, mcnemar) = match det.get(&schedule.len()) {
            Some(d) => {
                let (only_pds, only_det) = discordant(&r.collided, &d.collided);
                (
                    format!("{only_pds}, {only_det}"),
                    p(fisher_less(r.collisions(), n, d.collisions(), d.collided.len() as u64)),
                    p(mcnemar_less(only_pds, only_det)),
                )
            }
            None => ("-".into(), "-".into(), "-".into()),
        };
        let vs_first = match &first {
            Some(f) if f.planner != r.planner => {
                let (a, b) = discordant(&r.collided, &f.collided);
                p(mcnemar_two_sided(a, b))
            }
            _ => "-".into(),
        };
        println!(
            "| PDS-SNMPC | [{}] | {} | {} | {} of {} | {} | {} | {} | {} | {:.2} | {} | {:.2} |",
            names(schedule),
            schedule.len(),
            mixture_steps,
            r.collisions(),
            n,
            pairs,
            fisher,
            mcnemar,
            vs_first,
            r.mean_progress(),
            cpu(r),
            r.median_wall_ms()
        );
    }
    for (h, d) in &det {
        println!(
            "| deterministic | - | {} | 0 | {} of {} | - | - | - | - | {:.2} | {} | {:.2} |",
            h,
            d.collisions(),
            d.collided.len(),
            d.mean_progress(),
            cpu(d),
            d.median_wall_ms()
        );
    }
    Ok(())
}
