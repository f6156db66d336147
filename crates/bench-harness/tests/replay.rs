//! `compare --record` and `pds-bench replay`: the recording leaves the runs unchanged, the HTML
//! holds every recorded step with the records' coordinates, stays small, and works in a real
//! browser (headless Chromium, when installed: `.ci/run` installs it).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::Command;

use bench_harness::cli::main_with_args;
use bench_harness::plot::MapView;
use bench_harness::records::{RunRecord, load_runs};
use bench_harness::replay::{Cloud, Replay, ReplayDepth, ReplayStep, replay_html};

/// A small map with small controllers, so a debug-build run takes milliseconds.
const SCENARIO: &str = r#"
name = "replay-small"
particles = 80
landmarks_mm = [[0.0, 300.0], [400.0, -300.0], [800.0, 300.0]]

[start]
position_mm = [0.0, 0.0]
heading_deg = 0.0

[path]
points_mm = [[0.0, 0.0], [1200.0, 0.0]]

[[obstacles]]
name = "block"
vertices_mm = [[250.0, 20.0], [350.0, 20.0], [350.0, 120.0], [250.0, 120.0]]

[value]
max_steps = 8

[controllers.pds]
schedule = [6, 3, 1]

[controllers.det]
horizon = 3

[controllers.ekf]
horizon = 2
mc_samples = 10

[controllers.dm]
horizon = 2
components = 4
"#;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pds-bench-replay-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> i32 {
    main_with_args(std::iter::once("pds-bench").chain(args.iter().copied()))
}

/// Compares into `dir/<out>`, optionally recording.
fn compare(dir: &Path, out: &str, record: Option<&str>) -> PathBuf {
    compare_scenario(dir, out, record, SCENARIO)
}

/// [`compare`] on the scenario `text`.
fn compare_scenario(dir: &Path, out: &str, record: Option<&str>, text: &str) -> PathBuf {
    let scenario = dir.join(format!("{out}.toml"));
    std::fs::write(&scenario, text).unwrap();
    let out = dir.join(out);
    let (s, o) = (scenario.display().to_string(), out.display().to_string());
    let mut args = vec![
        "compare",
        "--scenario",
        &s,
        "--out",
        &o,
        "--runs",
        "2",
        "--quiet",
        "--no-plots",
        "--threads",
        "1",
    ];
    if let Some(r) = record {
        args.extend(["--record", r]);
    }
    assert_eq!(run(&args), 0);
    out
}

/// The JSON embedded in a replay page.
fn page_data(html: &str) -> serde_json::Value {
    let open = r#"<script type="application/json" id="replay-data">"#;
    let start = html.find(open).unwrap() + open.len();
    let end = start + html[start..].find("</script>").unwrap();
    serde_json::from_str(&html[start..end].replace("<\\/", "</")).unwrap()
}

fn records(out: &Path) -> Vec<RunRecord> {
    let mut r = load_runs(&out.join("runs.jsonl")).unwrap().records;
    r.sort_by_key(|r| (r.method.clone(), r.run));
    r
}

#[test]
fn recording_changes_no_run_and_the_page_holds_every_step() {
    let dir = temp_dir("e2e");
    let plain = compare(&dir, "plain", None);
    let recorded = compare(&dir, "rec", Some("pds:0-1,det:0,ekf:0,dm:0"));
    let (a, b) = (records(&plain), records(&recorded));
    assert_eq!(
        a.iter().map(RunRecord::without_timings).collect::<Vec<_>>(),
        b.iter().map(RunRecord::without_timings).collect::<Vec<_>>()
    );
    assert!(!plain.join("replays").exists());
    for name in ["pds-0", "pds-1", "det-0", "ekf-0", "dm-0"] {
        assert!(recorded.join("replays").join(format!("{name}.json")).exists(), "{name}");
    }
    assert!(!recorded.join("replays/det-1.json").exists());

    let html_path = dir.join("run0.html");
    let (d, h) = (recorded.display().to_string(), html_path.display().to_string());
    assert_eq!(run(&["replay", "--dir", &d, "--method", "pds,det,ekf,dm", "--run", "0", "-o", &h]), 0);
    let html = std::fs::read_to_string(&html_path).unwrap();
    // Self-contained: nothing loaded from elsewhere.
    for external in ["src=", "href=", "http://", "https://", "@import", "url("] {
        let hits: Vec<&str> = html.matches(external).collect();
        let allowed =
            external == "http://" && html.matches("http://www.w3.org/2000/svg").count() == hits.len();
        assert!(hits.is_empty() || allowed, "{external} in the page");
    }
    let data = page_data(&html);
    let panels = data["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 4);
    for (panel, method) in panels.iter().zip(["pds", "det", "ekf", "dm"]) {
        assert_eq!(panel["method"], method);
        let record = b.iter().find(|r| r.method == method && r.run == 0).unwrap();
        let steps = panel["steps"].as_array().unwrap();
        assert_eq!(steps.len(), record.steps, "{method}: every decision recorded");
        assert_eq!(html.matches(&format!(r#"<section class="panel" data-method="{method}""#)).count(), 1);
        let close = |a: &serde_json::Value, b: f64, tol: f64| (a.as_f64().unwrap() - b).abs() <= tol;
        for (t, r) in panel["truth"].as_array().unwrap().iter().zip(&record.truth) {
            assert!(close(&t[0], r[0], 0.006) && close(&t[1], r[1], 0.006), "{method} truth {t} vs {r:?}");
        }
        assert_eq!(panel["truth"].as_array().unwrap().len(), record.truth.len());
        for (k, step) in steps.iter().enumerate() {
            assert_eq!(step["k"], k);
            let input = step["input"].as_u64().unwrap() as usize;
            assert_eq!(step["plan"][0].as_u64().unwrap() as usize, input);
            let values = step["input_values"].as_array().unwrap();
            assert_eq!(values.len(), 3);
            assert!(close(&values[input], step["value"].as_f64().unwrap(), 1e-4), "{method} {k}");
            assert_eq!(
                step["depths"].as_array().unwrap().len(),
                if method == "pds" || method == "det" { 3 } else { 2 }
            );
            // The estimator's belief at step k has the record's estimate as its mean.
            let est = &record.estimate[k];
            if method == "ekf" {
                let g = &step["gaussian"]["mean"];
                assert!(close(&g[0], est[0], 0.006) && close(&g[1], est[1], 0.006));
            } else {
                let cloud: Cloud = serde_json::from_value(step["particles"].clone()).unwrap();
                let n = cloud.len();
                let w = cloud.w.clone().unwrap_or_else(|| vec![1.0 / n as f64; n]);
                let mx: f64 = (0..n).map(|i| w[i] * cloud.xy[2 * i]).sum::<f64>() / w.iter().sum::<f64>();
                let my: f64 = (0..n).map(|i| w[i] * cloud.xy[2 * i + 1]).sum::<f64>() / w.iter().sum::<f64>();
                assert!(
                    (mx - est[0]).abs() < 0.5 && (my - est[1]).abs() < 0.5,
                    "{method} {k}: ({mx}, {my}) vs {est:?}"
                );
                assert!(n > 1 && n <= 80);
            }
        }
    }
    // The map: one obstacle polygon and one truth polyline per panel.
    assert_eq!(html.matches(r#"<polygon class="obstacle""#).count(), 4);
    assert_eq!(html.matches(r#"<polyline class="truth""#).count(), 4);

    // Errors: a run that was not recorded, a method without recording.
    assert_eq!(run(&["replay", "--dir", &d, "--method", "det", "--run", "1", "-o", &h]), 2);
    assert_eq!(run(&["replay", "--dir", &d, "--method", "pds", "--run", "5", "-o", &h]), 2);
    assert_eq!(run(&["compare", "--record", "pds", "--runs", "1"]), 2);

    // report links the recorded runs' pages.
    let to = dir.join("docs/results.md");
    let t = to.display().to_string();
    assert_eq!(run(&["report", "--dir", &d, "--to", &t]), 0);
    let page = std::fs::read_to_string(&to).unwrap();
    assert!(page.contains("## Replays of the recorded runs"), "{page}");
    assert!(page.contains("[run 0: pds, det, ekf, dm](figures/replay-0.html)"), "{page}");
    assert!(page.contains("[run 1: pds](figures/replay-1.html)"), "{page}");
    assert!(dir.join("docs/figures/replay-0.html").exists());

    browser_check(&html_path, &dir);
}

/// A planner that plans to look records its measurement branches: per decision, each
/// branching depth's branches with probabilities summing to 1, the followed one's next input
/// the plan's, and the page lists them (and passes the browser's self-test).
#[test]
fn a_replay_of_planning_to_look_shows_the_branches() {
    let dir = temp_dir("branches");
    let text = SCENARIO.replace(
        "schedule = [6, 3, 1]",
        "schedule = [6, 3, 1]\nbranching = { depths = 1, measurements = 2 }",
    );
    let recorded = compare_scenario(&dir, "looking", Some("pds:0"), &text);
    let replay: Replay =
        serde_json::from_str(&std::fs::read_to_string(recorded.join("replays/pds-0.json")).unwrap()).unwrap();
    assert!(!replay.steps.is_empty());
    for step in &replay.steps {
        assert_eq!(step.branches.len(), 1, "step {}", step.k);
        let b = &step.branches[0];
        assert_eq!(b.depth, 1);
        assert!(!b.branches.is_empty() && b.branches.len() <= 2);
        let total: f64 = b.branches.iter().map(|x| x.p).sum();
        assert!((total - 1.0).abs() < 1e-3, "{total}");
        assert_eq!(b.branches[b.followed].input, step.plan[1], "step {}", step.k);
        assert!(b.branches.iter().all(|x| x.z.len() == 3 && !x.posterior.is_empty()));
        assert!((step.input_values[step.input] - step.value).abs() <= 1e-4 * (1.0 + step.value.abs()));
    }
    let html_path = dir.join("looking.html");
    let (d, h) = (recorded.display().to_string(), html_path.display().to_string());
    assert_eq!(run(&["replay", "--dir", &d, "--method", "pds", "--run", "0", "-o", &h]), 0);
    let html = std::fs::read_to_string(&html_path).unwrap();
    let data = page_data(&html);
    let steps = data["panels"][0]["steps"].as_array().unwrap();
    assert_eq!(steps.len(), replay.steps.len());
    for (page, recorded) in steps.iter().zip(&replay.steps) {
        let b = &page["branches"][0];
        assert_eq!(b["depth"], 1);
        assert_eq!(b["followed"].as_u64().unwrap() as usize, recorded.branches[0].followed);
        assert_eq!(b["branches"].as_array().unwrap().len(), recorded.branches[0].branches.len());
    }
    // An open-loop recording has none.
    let open = compare(&dir, "open", Some("pds:0"));
    let plain = std::fs::read_to_string(open.join("replays/pds-0.json")).unwrap();
    assert!(!plain.contains("branches"));
    if let Some((report, dom)) = browser_selftest(&html_path, &dir) {
        assert_eq!(report["ok"], true, "{report}");
        assert!(dom.contains("depth 1: measurement"), "the branches' table is drawn");
    }
}

/// Headless Chromium at `path` (`$CHROMIUM`, default /usr/bin/chromium), or `None` with a
/// note when it is not installed.
fn chromium() -> Option<PathBuf> {
    let chromium =
        std::env::var_os("CHROMIUM").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    if !chromium.exists() {
        eprintln!(
            "SKIPPED the browser check: no Chromium at {} (apt-get install -y chromium; .ci/run installs it)",
            chromium.display()
        );
        return None;
    }
    Some(chromium)
}

/// Runs headless `chromium` with `extra` arguments and a profile of its own under `dir`; its
/// standard output.
fn run_chromium(chromium: &Path, dir: &Path, extra: &[String]) -> String {
    let profile =
        dir.join(format!("chromium-profile-{}", extra.len() + extra.iter().map(String::len).sum::<usize>()));
    let out = Command::new(chromium)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run"])
        .args(["--disable-background-networking", "--disable-component-update", "--disable-sync"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success(), "chromium failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The page's `#selftest` report (no script errors asserted) and the DOM it leaves; `None`
/// without Chromium.
fn browser_selftest(html: &Path, dir: &Path) -> Option<(serde_json::Value, String)> {
    let chromium = chromium()?;
    let dom =
        run_chromium(&chromium, dir, &["--dump-dom".into(), format!("file://{}#selftest", html.display())]);
    let start =
        dom.find(r#"<pre id="selftest">"#).expect("the self-test report") + r#"<pre id="selftest">"#.len();
    let end = start + dom[start..].find("</pre>").unwrap();
    let report: serde_json::Value = serde_json::from_str(&dom[start..end].replace("&quot;", "\"")).unwrap();
    assert_eq!(report["errors"], serde_json::json!([]), "script errors: {report}");
    Some((report, dom))
}

/// Headless Chromium loads the page with `#selftest`: the page steps through every step and
/// reports the particles drawn per step and any script errors; then two screenshots.
fn browser_check(html: &Path, dir: &Path) {
    let Some((report, dom)) = browser_selftest(html, dir) else { return };
    let Some(chromium) = chromium() else { return };
    let url = |fragment: &str| format!("file://{}#{fragment}", html.display());
    let chrome = |extra: &[String]| run_chromium(&chromium, dir, extra);
    assert_eq!(report["ok"], true, "{report}");
    assert!(dom.contains("<title>selftest ok</title>"));
    let counts = report["particles"].as_array().unwrap();
    assert_eq!(counts.len() as u64, report["steps"].as_u64().unwrap());
    // pds (panel 0) draws a particle cloud whose size changes from step to step.
    let pds: Vec<u64> = counts.iter().map(|c| c[0].as_u64().unwrap()).collect();
    assert!(pds.iter().all(|&n| n > 0) && pds.iter().any(|&n| n != pds[0]), "{pds:?}");
    let ekf: Vec<u64> = counts.iter().map(|c| c[2].as_u64().unwrap()).collect();
    assert!(ekf.iter().all(|&n| n == 0), "the EKF has no particles: {ekf:?}");
    let shots = std::env::var_os("REPLAY_SCREENSHOTS").map_or_else(|| dir.to_path_buf(), PathBuf::from);
    for step in [0, pds.len() - 1] {
        let png = shots.join(format!("replay-step{step}.png"));
        let zoom = if step == 0 { 1 } else { 4 };
        chrome(&[
            "--window-size=1400,1100".into(),
            format!("--screenshot={}", png.display()),
            url(&format!("step={step}&zoom={zoom}")),
        ]);
        let bytes = std::fs::read(&png).unwrap();
        assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000, "{}", png.display());
        eprintln!("screenshot {}", png.display());
    }
}

/// The issue's size limit: a 40-step replay of one method with 500 particles per step stays
/// under 2 MB (PDS's paper schedule at every step, coordinates of a 4 m map).
#[test]
fn a_40_step_500_particle_replay_is_under_2_mb() {
    let cloud = |n: usize, seed: usize, weighted: bool| {
        let xy =
            (0..2 * n).map(|i| ((i * 7919 + seed * 104_729) % 400_000) as f64 / 100.0 + 1000.0).collect();
        let w = weighted
            .then(|| (0..n).map(|i| ((i % 7 + 1) as f64 / (4.0 * n as f64) * 1e4).round() / 1e4).collect());
        Cloud { xy, w }
    };
    let schedule = [25usize, 20, 14, 8, 1, 1, 1];
    let steps: Vec<ReplayStep> = (0..40)
        .map(|k| ReplayStep {
            k,
            input: 1,
            plan: vec![1, 0, 0, 2, 0, 0, 0],
            value: -1.234_56,
            complete: true,
            ms: 12.34,
            stats: [120, 300, 80, 400, 90],
            particles: Some(cloud(500, k, true)),
            gaussian: None,
            root: cloud(25, k + 1, false),
            root_value: -0.123_456,
            depths: (0..7)
                .map(|d| ReplayDepth {
                    input: 0,
                    predicted: cloud(if schedule[d] == 1 { 1 } else { schedule[d] * 5 }, k + d, true),
                    reduced: (d < 6).then(|| cloud(schedule[d + 1], k + d, false)),
                    value: -0.111_111,
                })
                .collect(),
            input_values: vec![-1.5, -1.234_56, -7.891_23],
            branches: Vec::new(),
        })
        .collect();
    let replay = Replay {
        version: 1,
        method: "pds".into(),
        run: 0,
        config: "0123456789abcdef".into(),
        inputs: vec![vec![60.0, 0.0], vec![60.0, 0.436_332], vec![60.0, -0.436_332]],
        input_axes: bench_harness::systems::walker::input_axes(),
        steps,
    };
    let record = RunRecord {
        method: "pds".into(),
        run: 0,
        seed: 1,
        truth_seed: 2,
        planner_seed: 3,
        config: replay.config.clone(),
        steps: 40,
        stop: "budget".into(),
        decision_ms: vec![12.0; 40],
        decision_cpu_ms: vec![12.0; 40],
        decision_expansions: vec![120; 40],
        incomplete_decisions: 0,
        truth: (0..=40).map(|k| vec![1000.0 + 60.123_456 * k as f64, 1_000.123_456, 0.123_456_789]).collect(),
        estimate: (0..40).map(|k| vec![1000.0 + 60.1 * k as f64, 1000.1, 0.12]).collect(),
        fields: serde_json::json!({
            "distance_mm": 2400.0, "collided": false, "collision_at": null, "collision_obstacle": null,
            "collision_motion_end": null, "cumulative_value": -4.0,
        })
        .as_object()
        .unwrap()
        .clone(),
    };
    let map = MapView {
        name: "synthetic".into(),
        unit: "mm".into(),
        obstacles: vec![vec![[2000.0, 1200.0], [2400.0, 1200.0], [2400.0, 1600.0], [2000.0, 1600.0]]; 6],
        path: (0..50).map(|i| [1000.0 + 60.0 * i as f64, 1000.0]).collect(),
        start: [1000.0, 1000.0, 0.0],
        landmarks: vec![[1000.0, 3000.0], [4000.0, 1000.0]],
    };
    let titles = bench_harness::paper::presentation(&[bench_harness::config::Method::Pds], false);
    let html =
        replay_html(&map, &bench_harness::systems::walker::schema(), &titles, &[(&record, &replay)]).unwrap();
    let recording = serde_json::to_string(&replay).unwrap();
    eprintln!("40 steps x 500 particles: recording {} bytes, page {} bytes", recording.len(), html.len());
    assert!(html.len() < 2_000_000, "{} bytes", html.len());
    assert_eq!(page_data(&html)["panels"][0]["steps"].as_array().unwrap().len(), 40);
}
