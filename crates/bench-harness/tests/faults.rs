//! Fault tests of `pds-bench compare` through the built binary: SIGKILL at random moments
//! followed by `--resume` loses nothing; a write failing mid-run (a real file-size limit,
//! `ulimit -f`) exits 4 with a message and leaves a `runs.jsonl` that `--resume` completes.
//! (A cut-off or foreign shard file under `merge` is in the bad-input corpus, `bad_corpus.rs`.)
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use bench_harness::records::{RunRecord, load_runs};

const BIN: &str = env!("CARGO_BIN_EXE_pds-bench");

fn corpus_scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/bad/ok-small.toml")
        .canonicalize()
        .unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pds-bench-faults-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn compare_args(out: &Path, runs: u64) -> Vec<String> {
    [
        "compare",
        "--scenario",
        &corpus_scenario().display().to_string(),
        "--runs",
        &runs.to_string(),
        "--threads",
        "2",
        "--quiet",
        "--no-plots",
        "--out",
        &out.display().to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn records(dir: &Path) -> Vec<RunRecord> {
    let loaded = load_runs(&dir.join("runs.jsonl")).unwrap();
    assert!(!loaded.dropped_partial_line);
    let mut r: Vec<RunRecord> = loaded.records.iter().map(RunRecord::without_timings).collect();
    r.sort_by_key(|a| (a.method.clone(), a.run));
    r
}

/// xorshift64*: a seeded delay sequence without a dependency.
fn next(state: &mut u64) -> u64 {
    *state ^= *state >> 12;
    *state ^= *state << 25;
    *state ^= *state >> 27;
    state.wrapping_mul(0x2545_f491_4f6c_dd1d)
}

#[test]
fn sigkill_at_random_moments_then_resume_equals_an_uninterrupted_run() {
    const RUNS: u64 = 60;
    let root = temp_dir("kill");
    let reference = root.join("reference");
    let started = std::time::Instant::now();
    let status = Command::new(BIN).args(compare_args(&reference, RUNS)).status().unwrap();
    assert!(status.success());
    // Kill moments scale with how long the whole comparison takes on this machine (a fixed
    // range let fast machines finish between kills): 20 delays summing to about half of it.
    let span_ms = (started.elapsed().as_millis() as u64 / 20).max(4);
    let expected = records(&reference);
    assert_eq!(expected.len(), 4 * RUNS as usize);

    let out = root.join("killed");
    let mut args = compare_args(&out, RUNS);
    args.push("--resume".into());
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut interrupted = 0;
    for _ in 0..20 {
        let mut child = Command::new(BIN).args(&args).stderr(Stdio::null()).spawn().unwrap();
        let delay = Duration::from_millis(1 + next(&mut state) % span_ms);
        std::thread::sleep(delay);
        if child.try_wait().unwrap().is_none() {
            interrupted += 1;
        }
        child.kill().unwrap(); // SIGKILL
        let _ = child.wait().unwrap();
        // Whatever the kill left, the records so far are complete and consistent.
        let loaded = load_runs(&out.join("runs.jsonl"));
        assert!(loaded.is_ok(), "after a kill: {:?}", loaded.err());
    }
    assert!(
        interrupted >= 10,
        "only {interrupted} of 20 kills hit a running compare; the test proves nothing"
    );
    let status = Command::new(BIN).args(&args).status().unwrap();
    assert!(status.success());
    assert_eq!(records(&out), expected, "resumed runs differ from the uninterrupted ones");
    // The file holds each run once: resume never duplicates.
    assert_eq!(load_runs(&out.join("runs.jsonl")).unwrap().records.len(), expected.len());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_write_failing_mid_run_exits_4_and_resume_completes_the_file() {
    const RUNS: u64 = 20;
    let root = temp_dir("efbig");
    let reference = root.join("reference");
    assert!(Command::new(BIN).args(compare_args(&reference, RUNS)).status().unwrap().success());
    let expected = records(&reference);

    // A real limit: `ulimit -f` (bash: 1024-byte blocks) caps the size of every file the
    // process writes, so the append that crosses 8 kB fails with EFBIG. SIGXFSZ, which would
    // kill the process instead, is ignored by the shell and stays ignored across exec.
    let out = root.join("limited");
    let quoted: Vec<String> = compare_args(&out, RUNS).iter().map(|a| format!("'{a}'")).collect();
    let script = format!("trap '' XFSZ; ulimit -f 8; exec '{BIN}' {}", quoted.join(" "));
    let output = Command::new("bash").arg("-c").arg(&script).output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("runs.jsonl") && stderr.contains("os error 27"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let runs_file = out.join("runs.jsonl");
    let size = std::fs::metadata(&runs_file).unwrap().len();
    assert!(size <= 8 * 1024, "{size}");
    // The failed line was cut away: every line is complete, so even `merge` would accept it.
    let loaded = bench_harness::records::load_shard_runs(&runs_file).unwrap();
    assert!(!loaded.records.is_empty() && loaded.records.len() < expected.len(), "{}", loaded.records.len());
    assert_eq!(loaded.valid_len, size);

    let mut args = compare_args(&out, RUNS);
    args.push("--resume".into());
    assert!(Command::new(BIN).args(&args).status().unwrap().success());
    assert_eq!(records(&out), expected);
    let _ = std::fs::remove_dir_all(&root);
}
