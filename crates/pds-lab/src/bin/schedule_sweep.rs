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
#![allow(missing_docs)]

use std::collections::BTreeMap;
use std::process::Command;
use std::sync::Mutex;

use pds_lab::exact::{discordant, fisher_less, mcnemar_less, mcnemar_two_sided};

type Error = Box<dyn std::error::Error + Send + Sync>;
/// What one invocation of the example gave: its set-up line and its rows.
type Outcome = (String, Vec<Row>);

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

/// One planner's line of the example's `--tsv` output.
#[derive(Debug, Clone)]
struct Row {
    name: String,
    schedule: String,
    horizon: usize,
    collisions: u64,
    progress: f64,
    wall_ms: f64,
    cpu_ms: Option<f64>,
    collided: Vec<bool>,
}

fn parse(out: &str) -> Result<Outcome, Error> {
    let mut setup = String::new();
    let mut rows = Vec::new();
    for line in out.lines() {
        if let Some(s) = line.strip_prefix("# ") {
            setup = s.to_string();
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != 10 {
            return Err(format!("unexpected line from the example: {line}").into());
        }
        rows.push(Row {
            name: f[0].to_string(),
            schedule: f[1].to_string(),
            horizon: f[2].parse()?,
            collisions: f[4].parse()?,
            progress: f[5].parse()?,
            wall_ms: f[7].parse()?,
            cpu_ms: f[8].parse().ok(),
            collided: f[9].chars().map(|c| c == '1').collect(),
        });
    }
    Ok((setup, rows))
}

fn run(schedule: &str, runs: u64, example_bin: Option<&str>) -> Result<Outcome, Error> {
    let args = [runs.to_string(), "--schedule".into(), schedule.into(), "--tsv".into()];
    let output = match example_bin {
        Some(bin) => Command::new(bin).args(args).output()?,
        None => {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.toml");
            Command::new(cargo)
                .args([
                    "run",
                    "--release",
                    "--quiet",
                    "--manifest-path",
                    manifest,
                    "--example",
                    "unicycle_beacons",
                    "--",
                ])
                .args(args)
                .output()?
        }
    };
    if !output.status.success() {
        return Err(format!("schedule {schedule}: {}", String::from_utf8_lossy(&output.stderr)).into());
    }
    parse(&String::from_utf8(output.stdout)?)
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
    let mut example_bin = None;
    let mut schedules = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--runs" => runs = args.next().ok_or("--runs needs a number")?.parse()?,
            "--jobs" => jobs = args.next().ok_or("--jobs needs a number")?.parse::<usize>()?.max(1),
            "--example-bin" => example_bin = Some(args.next().ok_or("--example-bin needs a path")?),
            _ if a.starts_with('-') => return Err(format!("unknown option {a}").into()),
            _ => schedules.push(a),
        }
    }
    if schedules.is_empty() {
        schedules = DEFAULT_SCHEDULES.iter().map(|s| s.to_string()).collect();
    }

    // Schedules are independent programs; `jobs` of them at a time.
    let results: Mutex<Vec<Option<Result<Outcome, String>>>> = Mutex::new(vec![None; schedules.len()]);
    let next = Mutex::new(0usize);
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(schedules.len()) {
            scope.spawn(|| {
                loop {
                    let i = {
                        let Ok(mut n) = next.lock() else { return };
                        let i = *n;
                        *n += 1;
                        i
                    };
                    let Some(schedule) = schedules.get(i) else { return };
                    let result = run(schedule, runs, example_bin.as_deref()).map_err(|e| e.to_string());
                    eprintln!("done: {schedule}");
                    if let Ok(mut r) = results.lock() {
                        r[i] = Some(result);
                    }
                }
            });
        }
    });

    let mut setup = String::new();
    let mut pds = Vec::new();
    let mut det: BTreeMap<usize, Row> = BTreeMap::new();
    for result in results.into_inner().map_err(|_| "a worker panicked")? {
        let (s, rows) = result.ok_or("a schedule was not run")??;
        setup = s;
        for row in rows {
            if row.name == "deterministic" {
                // The deterministic planner's runs do not depend on the PDS schedule.
                if let Some(seen) = det.get(&row.horizon)
                    && seen.collided != row.collided
                {
                    return Err(
                        format!("deterministic H = {} differs between invocations", row.horizon).into()
                    );
                }
                det.insert(row.horizon, row);
            } else {
                pds.push(row);
            }
        }
    }

    println!("Unicycle schedule sweep: {setup}");
    println!("machine: {}", machine());
    let shown: Vec<String> = std::env::args().skip(1).collect();
    println!("command: schedule_sweep {} (pds-lab)\n", shown.join(" "));
    println!(
        "| planner | schedule | H | mixture steps | collisions | p vs det., Fisher | p vs det., McNemar | p vs first, McNemar 2-sided | mean progress [m] | median decision CPU [ms] | median decision wall [ms] |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let cpu = |r: &Row| r.cpu_ms.map_or_else(|| "-".to_string(), |c| format!("{c:.2}"));
    let first = pds.first().cloned();
    for r in &pds {
        let n = r.collided.len() as u64;
        let mixture_steps = r.schedule.split(',').filter(|c| c.trim() != "1").count();
        let (fisher, mcnemar) = match det.get(&r.horizon) {
            Some(d) => {
                let (only_pds, only_det) = discordant(&r.collided, &d.collided);
                (
                    p(fisher_less(r.collisions, n, d.collisions, d.collided.len() as u64)),
                    p(mcnemar_less(only_pds, only_det)),
                )
            }
            None => ("-".into(), "-".into()),
        };
        let vs_first = match &first {
            Some(f) if f.schedule != r.schedule => {
                let (a, b) = discordant(&r.collided, &f.collided);
                p(mcnemar_two_sided(a, b))
            }
            _ => "-".into(),
        };
        println!(
            "| PDS-SNMPC | [{}] | {} | {} | {} of {} | {} | {} | {} | {:.2} | {} | {:.2} |",
            r.schedule,
            r.horizon,
            mixture_steps,
            r.collisions,
            n,
            fisher,
            mcnemar,
            vs_first,
            r.progress,
            cpu(r),
            r.wall_ms
        );
    }
    for (h, d) in &det {
        println!(
            "| deterministic | - | {} | 0 | {} of {} | - | - | - | {:.2} | {} | {:.2} |",
            h,
            d.collisions,
            d.collided.len(),
            d.progress,
            cpu(d),
            d.wall_ms
        );
    }
    Ok(())
}
