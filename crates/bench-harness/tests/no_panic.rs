//! No-panic property tests of the harness's input files, through the functions the CLI calls:
//! Dirac-mixture JSON (`MixtureJson::read`, then `dm reduce`/`dm distance` on what parses),
//! `runs.jsonl` (`load_runs`, `RunLog::open` for `--resume`, `load_shard_runs` for `merge`) and
//! `meta.json` (`read_meta`, `load_dir`). Arbitrary bytes and mutations of valid files return
//! `Ok` or `Err`, never panic, and finish within a time limit per case.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use bench_harness::dmtools::{MixtureJson, distance_json, reduce_json};
use bench_harness::meta::{load_dir, read_meta};
use bench_harness::records::{RunLog, load_runs, load_shard_runs};
use proptest::prelude::*;

const LIMIT: Duration = Duration::from_secs(20);

fn within_limit(f: impl FnOnce() + Send + 'static) -> Result<(), TestCaseError> {
    let (tx, rx) = mpsc::channel();
    let worker = std::thread::spawn(move || {
        f();
        let _ = tx.send(());
    });
    match rx.recv_timeout(LIMIT) {
        Ok(()) => Ok(()),
        Err(mpsc::RecvTimeoutError::Timeout) => {
            Err(TestCaseError::fail(format!("no answer within {LIMIT:?}")))
        }
        Err(mpsc::RecvTimeoutError::Disconnected) => {
            let panic = worker.join().err().map(|p| {
                p.downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            });
            Err(TestCaseError::fail(format!("panicked: {panic:?}")))
        }
    }
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/bad")
}

static CASE: AtomicUsize = AtomicUsize::new(0);

/// A fresh directory per case.
fn case_dir() -> PathBuf {
    let n = CASE.fetch_add(1, Ordering::Relaxed);
    let d = std::env::temp_dir().join(format!("pds-bench-no-panic-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const TOKENS: &[&[u8]] = &[
    b"0",
    b"-1",
    b"1e308",
    b"-1e308",
    b"NaN",
    b"1000000000000",
    b"99999999999999999999",
    b"null",
    b"[",
    b"]",
    b"{",
    b"}",
    b",",
    b":",
    b"\"",
    b"\n",
    b"[[0.0]]",
    b"\"points\"",
    b"\"weights\"",
    b"\"run\"",
    b"\"pds\"",
    b"true",
    b"\xff",
];

fn mutate(mut bytes: Vec<u8>, edits: &[(usize, u8, usize)]) -> Vec<u8> {
    for &(at, kind, t) in edits {
        let at = at % (bytes.len() + 1);
        match kind % 4 {
            0 => {
                bytes.splice(at..at, TOKENS[t % TOKENS.len()].iter().copied());
            }
            1 => {
                let end = (at + 1 + t % 16).min(bytes.len());
                bytes.drain(at..end);
            }
            2 => bytes.truncate(at),
            _ => {
                let end = (at + 1 + t % 4).min(bytes.len());
                bytes.splice(at..end, TOKENS[t % TOKENS.len()].iter().copied());
            }
        }
    }
    bytes
}

fn edits() -> impl Strategy<Value = Vec<(usize, u8, usize)>> {
    proptest::collection::vec((any::<usize>(), any::<u8>(), any::<usize>()), 1..6)
}

fn mixture_case(bytes: Vec<u8>) {
    let dir = case_dir();
    let p = dir.join("m.json");
    std::fs::write(&p, &bytes).unwrap();
    if let Ok(m) = MixtureJson::read(&p) {
        let _ = reduce_json(&m, 1);
        let _ = distance_json(&m, &m, None);
        let _ = distance_json(&m, &m, Some(2.0));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn runs_case(bytes: Vec<u8>) {
    let dir = case_dir();
    let p = dir.join("runs.jsonl");
    std::fs::write(&p, &bytes).unwrap();
    let _ = load_runs(&p);
    let _ = load_shard_runs(&p);
    // `--resume` repairs the file or refuses it; if it accepted it, the result loads cleanly.
    if RunLog::open(&p, true).is_ok() {
        let again = load_runs(&p).unwrap();
        assert!(!again.dropped_partial_line);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn meta_case(meta: Vec<u8>, runs: Vec<u8>) {
    let dir = case_dir();
    std::fs::write(dir.join("meta.json"), &meta).unwrap();
    std::fs::write(dir.join("runs.jsonl"), &runs).unwrap();
    let _ = read_meta(&dir);
    let _ = load_dir(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

fn good(name: &str) -> Vec<u8> {
    std::fs::read(fixtures().join(name)).unwrap()
}

proptest! {
    // Budget: 4 x 128 + 2 x 64 cases of small files, a few ms each (file system included).
    #![proptest_config(ProptestConfig { cases: 128, max_shrink_iters: 100, ..ProptestConfig::default() })]

    #[test]
    fn mixture_json_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
        within_limit(move || mixture_case(bytes))?;
    }

    #[test]
    fn mixture_json_mutations(seed in 0usize..3, e in edits()) {
        let base = good(["dm-ok-1d.json", "dm-ok-2d.json", "dm-negative-weight.json"][seed]);
        within_limit(move || mixture_case(mutate(base, &e)))?;
    }

    #[test]
    fn runs_jsonl_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        within_limit(move || runs_case(bytes))?;
    }

    #[test]
    fn runs_jsonl_mutations(e in edits()) {
        let base = good("runs-good/runs.jsonl");
        within_limit(move || runs_case(mutate(base, &e)))?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, max_shrink_iters: 100, ..ProptestConfig::default() })]

    #[test]
    fn meta_json_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let runs = good("runs-good/runs.jsonl");
        within_limit(move || meta_case(bytes, runs))?;
    }

    #[test]
    fn meta_json_mutations(e in edits(), r in edits()) {
        let meta = mutate(good("runs-good/meta.json"), &e);
        let runs = mutate(good("runs-good/runs.jsonl"), &r);
        within_limit(move || meta_case(meta, runs))?;
    }
}
