//! No-panic property tests of the scenario format: arbitrary bytes and mutations of valid
//! scenario files through `Scenario::from_toml_str` (what `pds-bench` calls on a file's text)
//! return `Ok` or `Err`, never panic, and finish within a time limit per case.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::mpsc;
use std::time::Duration;

use proptest::prelude::*;
use robot_walker::Scenario;

/// Per-case limit: a case that takes longer is a hang (a valid scenario parses in well under
/// a millisecond).
const LIMIT: Duration = Duration::from_secs(10);

fn within_limit(text: String) -> Result<(), TestCaseError> {
    let (tx, rx) = mpsc::channel();
    let worker = std::thread::spawn(move || {
        let outcome =
            Scenario::from_toml_str(&text, "case.toml").map(|s| s.particles()).map_err(|e| e.to_string());
        let _ = tx.send(outcome);
    });
    match rx.recv_timeout(LIMIT) {
        Ok(Ok(_)) => Ok(()),
        // Every error message names the source exactly once.
        Ok(Err(message)) => {
            prop_assert!(message.matches("case.toml").count() == 1, "{message}");
            Ok(())
        }
        Err(mpsc::RecvTimeoutError::Timeout) => {
            Err(TestCaseError::fail(format!("no answer within {LIMIT:?}")))
        }
        // The worker dropped the sender without sending: it panicked.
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

fn seeds() -> Vec<String> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut texts: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "toml"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap())
        .collect();
    texts.sort();
    texts.push(
        std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/bad/ok-small.toml"),
        )
        .unwrap(),
    );
    texts
}

/// Fragments a mutation inserts: numbers at and beyond every limit, signs, structure.
const TOKENS: &[&str] = &[
    "0",
    "-1",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "1000000000000",
    "99999999999999999999",
    "0.0",
    "-60.0",
    "[",
    "]",
    "[[",
    "]]",
    "{",
    "}",
    "=",
    ",",
    "\"",
    "'",
    "\n",
    "#",
    ".",
    "[]",
    "[[0.0, 0.0]]",
    "true",
    "1979-05-27",
    "x = 1\n",
    "[controllers]\n",
    "[[obstacles]]\n",
    "[[inputs]]\n",
    "\u{0}",
    "é",
];

#[derive(Debug, Clone)]
enum Edit {
    Insert(usize, usize),
    Delete(usize, usize),
    Replace(usize, usize, usize),
    DropLine(usize),
    DuplicateLine(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 0..TOKENS.len()).prop_map(|(at, t)| Edit::Insert(at, t)),
        (any::<usize>(), 1usize..16).prop_map(|(at, n)| Edit::Delete(at, n)),
        (any::<usize>(), 1usize..8, 0..TOKENS.len()).prop_map(|(at, n, t)| Edit::Replace(at, n, t)),
        any::<usize>().prop_map(Edit::DropLine),
        any::<usize>().prop_map(Edit::DuplicateLine),
    ]
}

fn char_boundary(text: &str, at: usize) -> usize {
    let mut at = at % (text.len() + 1);
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    at
}

fn apply(mut text: String, edits: &[Edit]) -> String {
    for e in edits {
        match *e {
            Edit::Insert(at, t) => {
                let at = char_boundary(&text, at);
                text.insert_str(at, TOKENS[t]);
            }
            Edit::Delete(at, n) | Edit::Replace(at, n, _) => {
                let start = char_boundary(&text, at);
                let end = char_boundary(&text, (start + n).min(text.len()));
                let end = end.max(start);
                let with = if let Edit::Replace(_, _, t) = *e { TOKENS[t] } else { "" };
                text.replace_range(start..end, with);
            }
            Edit::DropLine(i) | Edit::DuplicateLine(i) => {
                let mut lines: Vec<&str> = text.lines().collect();
                if lines.is_empty() {
                    continue;
                }
                let i = i % lines.len();
                if matches!(e, Edit::DropLine(_)) {
                    lines.remove(i);
                } else {
                    lines.insert(i, lines[i]);
                }
                text = lines.join("\n");
            }
        }
    }
    text
}

proptest! {
    // Budget: 256 + 512 cases, each well under a millisecond; the whole file runs in about a
    // second in CI's test profile.
    #![proptest_config(ProptestConfig { cases: 256, max_shrink_iters: 200, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        within_limit(String::from_utf8_lossy(&bytes).into_owned())?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, max_shrink_iters: 200, ..ProptestConfig::default() })]

    #[test]
    fn mutated_valid_files_never_panic(seed in any::<usize>(), edits in proptest::collection::vec(edit(), 1..6)) {
        let texts = seeds();
        let text = texts[seed % texts.len()].clone();
        within_limit(apply(text, &edits))?;
    }
}

#[test]
fn deeply_nested_arrays_do_not_overflow_the_stack() {
    // A recursion bomb in a small file: the parser must refuse it, not crash.
    let text = format!("name = \"x\"\nlandmarks_mm = {}{}\n", "[".repeat(100_000), "]".repeat(100_000));
    within_limit(text).unwrap();
}
