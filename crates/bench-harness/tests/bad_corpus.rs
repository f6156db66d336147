//! The bad-input corpus (`tests/fixtures/bad/cases.txt` at the workspace root) through the
//! built `pds-bench` binary: every case exits with its documented code (2 usage, 3 invalid
//! input, 4 I/O), prints a message with the expected fragment, never panics or aborts, never
//! hangs, and names its file at most once.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/bad").canonicalize().unwrap()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

struct Case {
    line: usize,
    code: i32,
    fragment: String,
    args: Vec<String>,
}

fn cases() -> Vec<Case> {
    let text = std::fs::read_to_string(corpus_dir().join("cases.txt")).unwrap();
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|(i, l)| {
            let mut parts = l.splitn(3, " | ");
            let code = parts.next().unwrap().trim().parse().unwrap();
            let fragment = parts.next().unwrap().trim().to_string();
            let args = parts.next().unwrap().split_whitespace().map(str::to_string).collect();
            Case { line: i + 1, code, fragment, args }
        })
        .collect()
}

/// Runs the binary with a time limit; returns (exit code or None for a signal, stderr).
fn run(args: &[String], cwd: &Path, limit: Duration) -> (Option<i32>, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_pds-bench"))
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("pds-bench {} did not finish within {limit:?}", args.join(" "));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
    )
}

#[test]
fn every_bad_input_fails_cleanly_with_its_exit_code_and_message() {
    let bad = corpus_dir();
    let all = cases();
    assert!(all.len() >= 60, "the corpus has {} cases", all.len());
    let root = std::env::temp_dir().join(format!("pds-bench-bad-corpus-{}", std::process::id()));
    let mut failures = Vec::new();
    for (n, case) in all.iter().enumerate() {
        let tmp = root.join(format!("case-{n}"));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).unwrap();
        let args: Vec<String> = case
            .args
            .iter()
            .map(|a| {
                if let Some(name) = a.strip_prefix("{copy:").and_then(|r| r.strip_suffix('}')) {
                    let to = tmp.join(name);
                    copy_dir(&bad.join(name), &to);
                    return to.display().to_string();
                }
                a.replace("{bad}", &bad.display().to_string()).replace("{tmp}", &tmp.display().to_string())
            })
            .collect();
        // The corpus directory is the working directory, as the recorded scenario paths are
        // relative to it.
        let (code, stderr, _) = run(&args, &bad, Duration::from_secs(60));
        let mut problems = Vec::new();
        if code != Some(case.code) {
            problems.push(format!("exit {code:?}, expected {}", case.code));
        }
        if !stderr.contains(&case.fragment) {
            problems.push(format!("message lacks `{}`", case.fragment));
        }
        if stderr.contains("panicked") || stderr.contains("RUST_BACKTRACE") {
            problems.push("panicked".into());
        }
        // One file name per message: no path printed twice in a row (`error: F: F: ...`).
        for a in &args {
            if a.starts_with('/') && stderr.matches(a.as_str()).count() > 1 {
                problems.push(format!("names {a} more than once"));
            }
        }
        if !problems.is_empty() {
            failures.push(format!(
                "cases.txt:{}: {}\n  {}\n  stderr: {}",
                case.line,
                problems.join("; "),
                args.join(" "),
                stderr.trim()
            ));
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        all.len(),
        failures.join("\n")
    );
}

#[test]
fn an_oversized_scenario_file_is_refused_before_parsing() {
    let tmp = std::env::temp_dir().join(format!("pds-bench-bad-big-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let p = tmp.join("big.toml");
    let size = robot_walker::limits::MAX_FILE_BYTES as usize + 10;
    std::fs::write(&p, "#".repeat(size)).unwrap();
    let (code, stderr, _) =
        run(&["scenario".into(), "check".into(), p.display().to_string()], &tmp, Duration::from_secs(60));
    assert_eq!(code, Some(3), "{stderr}");
    assert!(stderr.contains("at most") && stderr.contains("bytes"), "{stderr}");
    let _ = std::fs::remove_dir_all(&tmp);
}
