//! `pds-bench dm sample` through the built binary: Ctrl-C (SIGINT) stops a long set computation
//! within a second with exit code 130; a count beyond the limit is refused at once with the
//! limit and an estimate; a standard-normal set file is written, read back, and refused with a
//! message naming it when it does not match the request or was changed.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_pds-bench");

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pds-bench-dm-sample-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn sigint_stops_a_long_computation_within_a_second_with_exit_code_130() {
    let dir = temp_dir("sigint");
    let out = dir.join("out.json");
    let mut child = Command::new(BIN)
        .args(["dm", "sample", "--dim", "3", "--count", "1500", "-o"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Well into the computation (which takes minutes at this size).
    std::thread::sleep(Duration::from_millis(1500));
    assert!(child.try_wait().unwrap().is_none(), "finished before the signal: the test proves nothing");
    let sent = Instant::now();
    let kill = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if sent.elapsed() > Duration::from_secs(30) {
            child.kill().unwrap();
            panic!("still running 30 s after SIGINT");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = sent.elapsed();
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(130), "stderr: {stderr}");
    assert!(took < Duration::from_secs(1), "took {took:?} after SIGINT");
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(!out.exists(), "no output is written after an interruption");
}

#[test]
fn counts_beyond_the_limit_are_refused_with_the_limit_and_an_estimate() {
    let t = Instant::now();
    let o = Command::new(BIN).args(["dm", "sample", "--dim", "3", "--count", "10000000"]).output().unwrap();
    assert!(t.elapsed() < Duration::from_secs(5));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    let limit = dirac_mixture::gaussian::MAX_SET_COUNT.to_string();
    assert!(
        stderr.contains("--count") && stderr.contains(&limit) && stderr.contains("estimated"),
        "{stderr}"
    );
}

#[test]
fn set_files_are_written_read_back_and_checked() {
    let dir = temp_dir("set-file");
    let set = dir.join("set.json");
    let run = |args: &[&str]| {
        let o = Command::new(BIN).args(args).output().unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let s = set.to_str().unwrap();
    let first = run(&["dm", "sample", "--dim", "2", "--count", "70", "--mean", "1,2", "--set-file", s]);
    assert_eq!(first.0, Some(0), "{}", first.2);
    let text = std::fs::read_to_string(&set).unwrap();
    assert!(
        text.contains("\"standard_normal_set\"") && text.contains("\"kind\": \"moment-matched\""),
        "{text}"
    );
    // Read back: the same samples (a fresh process, so they come from the file).
    let again = run(&["dm", "sample", "--dim", "2", "--count", "70", "--mean", "1,2", "--set-file", s]);
    assert_eq!((again.0, &again.1), (Some(0), &first.1), "{}", again.2);
    // The file is a mixture file too.
    let d = run(&["dm", "distance", s, s]);
    assert_eq!(d.0, Some(0), "{}", d.2);
    // A request the file does not hold.
    let other = run(&["dm", "sample", "--dim", "2", "--count", "71", "--set-file", s]);
    assert_eq!(other.0, Some(3), "{}", other.2);
    assert!(other.2.contains(s) && other.2.contains("requested 71 points"), "{}", other.2);
    let kind = run(&["dm", "sample", "--dim", "2", "--count", "70", "--kind", "optimal", "--set-file", s]);
    assert_eq!(kind.0, Some(3), "{}", kind.2);
    assert!(kind.2.contains("moment-matched set") && kind.2.contains("optimal"), "{}", kind.2);
    // A changed point: the moments (or the recorded distance) no longer hold.
    let first_value = text.split("[\n      ").nth(1).unwrap().split(',').next().unwrap().to_string();
    let edited = text.replacen(&first_value, "0.123", 1);
    assert_ne!(edited, text);
    std::fs::write(&set, edited).unwrap();
    let bad = run(&["dm", "sample", "--dim", "2", "--count", "70", "--set-file", s]);
    assert_eq!(bad.0, Some(3), "{}", bad.2);
    assert!(bad.2.contains(s) && bad.2.contains("not a moment-matched standard-normal set"), "{}", bad.2);
}
