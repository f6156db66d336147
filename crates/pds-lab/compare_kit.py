#!/usr/bin/env python3
"""Side-by-side comparison of dm-reduce with KIT's C++ library (deterministic_gaussian_sampling).

Dev tool, not part of `cargo test`. Run from the workspace root:

    python3 crates/pds-lab/compare_kit.py [--reps N] [--seed S] [--kind K] [--dir DIR] [--reuse-kit]

1. `cargo run --release -p pds-lab --bin compare_kit -- write DIR` writes the inputs (the controller's
   sizes, 3-D, each in its own whitened coordinates: the problem both libraries solve).
2. KIT's `DiracToDiracApproximation.approximate_double` reduces each input (its default options
   and its own default initialisation); its result is written to DIR/kit_M_L.txt.
3. `cargo run --release -p pds-lab --bin compare_kit -- evaluate DIR` times our reducer on the same
   inputs (median of many runs, including whitening and mapping back) and measures both results
   with our distance (Form::MeanMatched in the whitened coordinates).
   `--reuse-kit` skips step 2 and reuses KIT's results and times saved by an earlier run in DIR
   (KIT is deterministic; its runs dominate the script's time).
4. This script prints, per size, both times (wall and CPU), the ratios and both distances.
"""
import argparse, json, os, subprocess, sys, time
import numpy as np
from deterministic_gaussian_sampling import DiracToDiracApproximation

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


def cargo_bin(*args):
    env = dict(os.environ)
    env.setdefault("CARGO_TARGET_DIR", os.path.join(ROOT, "target-dm-reduce"))
    cmd = ["cargo", "run", "--quiet", "--release", "-p", "pds-lab", "--bin", "compare_kit", "--", *args]
    return subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True, text=True).stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=3, help="KIT runs per size (median reported)")
    ap.add_argument("--dir", default=None, help="default: target-dm-reduce/compare_kit/seed<S>")
    ap.add_argument("--seed", type=int, default=1000, help="seed base of the inputs (benches use 1000)")
    ap.add_argument("--kind", default="posterior", help="input kind: posterior, gaussian, bimodal, tree")
    ap.add_argument("--reuse-kit", action="store_true", help="reuse KIT results saved in DIR")
    a = ap.parse_args()
    if a.dir is None:
        sub = f"seed{a.seed}" if a.kind == "posterior" else f"{a.kind}-seed{a.seed}"
        a.dir = os.path.join(ROOT, "target-dm-reduce", "compare_kit", sub)
    if a.reuse_kit:
        saved = json.load(open(os.path.join(a.dir, "kit_times.json")))
        report(a, {(r["m"], r["l"]): (r["wall"], r["cpu"], r["it"]) for r in saved})
        return
    cargo_bin("write", a.dir, str(a.seed), a.kind)
    kit = DiracToDiracApproximation()
    kit_times = {}
    sizes = []
    for name in sorted(os.listdir(a.dir)):
        if not (name.startswith("input_") and name.endswith(".json")):
            continue
        spec = json.load(open(os.path.join(a.dir, name)))
        m, l, n = spec["m"], spec["l"], spec["n"]
        y = np.ascontiguousarray(spec["points"], dtype=np.float64)
        wy = np.ascontiguousarray(spec["weights"], dtype=np.float64)
        wall, cpu = [], []
        for _ in range(a.reps):
            x = np.zeros((l, n))  # ignored: KIT initialises itself unless options.initialX is set
            t, c = time.perf_counter(), time.thread_time()
            res = kit.approximate_double(y, m, l, n, x, None, wy)
            wall.append(time.perf_counter() - t)
            cpu.append(time.thread_time() - c)
        if not res.success:
            print(f"warning: KIT reports failure on {m}->{l}", file=sys.stderr)
        with open(os.path.join(a.dir, f"kit_{m}_{l}.txt"), "w") as f:
            for p in np.asarray(res.x):
                f.write(" ".join(repr(float(v)) for v in p) + "\n")
        kit_times[(m, l)] = (float(np.median(wall)), float(np.median(cpu)), res.result.iterations)
        sizes.append((m, l))
    with open(os.path.join(a.dir, "kit_times.json"), "w") as f:
        json.dump([{"m": m, "l": l, "wall": w, "cpu": c, "it": i} for (m, l), (w, c, i) in kit_times.items()], f)
    report(a, kit_times)


def report(a, kit_times):
    rows = [json.loads(line) for line in cargo_bin("evaluate", a.dir, str(a.seed), a.kind).splitlines() if line.strip()]
    print(f"{'size':>9} | {'KIT wall':>10} {'KIT cpu':>10} {'it':>5} | {'ours wall':>10} {'ours cpu':>10} {'it':>4} |"
          f" {'wall x':>7} {'cpu x':>7} | {'D_KIT':>11} {'D_ours':>11} {'ratio':>10}")
    for r in rows:
        kw, kc, kit_it = kit_times[(r["m"], r["l"])]
        print(f"{r['m']:>4}->{r['l']:<4} | {kw*1e3:>8.2f}ms {kc*1e3:>8.2f}ms {kit_it:>5} |"
              f" {r['ours_wall_s']*1e3:>8.3f}ms {r['ours_cpu_s']*1e3:>8.3f}ms {r['ours_iterations']:>4} |"
              f" {kw/r['ours_wall_s']:>7.0f} {kc/max(r['ours_cpu_s'],1e-12):>7.0f} |"
              f" {r['d_kit']:>11.5e} {r['d_ours']:>11.5e} {r['d_ours']/r['d_kit']:>10.7f}")
    worst = max(abs(r["kit_mean_error"]) for r in rows)
    print(f"(KIT's largest mean error in whitened coordinates: {worst:.1e}; distances: ours, Form::MeanMatched, whitened)")


if __name__ == "__main__":
    main()
