"""Decision time of the numpy unicycle (examples/unicycle_numpy.py) against the Rust unicycle
(scenarios/unicycle-lane.toml), in the same process and the same run, and the cost per callback.

    python crates/pds-nmpc-py/benches/controller_vs_rust.py [--runs 3] [--planners pds,det,ekf,dm]

Both sides run the same seeded closed-loop runs (the same decisions: tests/test_controller.py)
on one worker thread; the figures are the deciding thread's CPU time per decision (the
records' `decision_cpu_ms`), which includes the Python callbacks of the numpy side. The
callback costs: calls and time per call as `System.callback_stats()` counts them, against the
same function called directly from Python on arrays of the same size (the difference is the
binding's own cost per call: argument arrays, the call, result checks).
"""

import argparse
import sys
import time
import timeit
from pathlib import Path

import numpy as np

import pds_nmpc

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "crates" / "pds-nmpc-py" / "examples"))
import unicycle_numpy as U  # noqa: E402


def cpu(records, method):
    ms = np.concatenate([r["decision_cpu_ms"] for r in records if r["method"] == method])
    return np.median(ms), np.percentile(ms, 95), len(ms)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--planners", default="pds,det,ekf,dm")
    args = ap.parse_args()
    planners = args.planners.split(",")

    t0 = time.perf_counter()
    rust = pds_nmpc.compare(scenario=ROOT / "scenarios" / "unicycle-lane.toml", runs=args.runs, methods=planners, threads=1)
    t1 = time.perf_counter()
    system = U.unicycle_system()
    ours = U.run_experiment(system, runs=args.runs, planners=tuple(planners), threads=1)
    t2 = time.perf_counter()
    decisions = sum(r["steps"] for r in ours["runs"])
    same = all(a["truth"] == b["truth"] for a, b in zip(ours["runs"], rust["runs"]))
    print(f"{args.runs} runs per planner; Rust {t1 - t0:.1f} s, numpy {t2 - t1:.1f} s wall; same trajectories: {same}")
    print()
    print("| planner | decisions | Rust median / p95 CPU [ms] | numpy median / p95 CPU [ms] | ratio of medians |")
    print("|---|---:|---:|---:|---:|")
    for p in planners:
        rm, rp, n = cpu(rust["runs"], p)
        nm, np95, _ = cpu(ours["runs"], p)
        print(f"| {p} | {n} | {rm:.2f} / {rp:.2f} | {nm:.2f} / {np95:.2f} | {nm / rm:.1f}x |")
    print()
    stats = system.callback_stats()
    sizes = {"transition": 75, "value": 75, "terminal_value": 75, "measurement": 300, "residual": 300}
    rng = np.random.default_rng(0)
    u = system.inputs[2]
    direct = {
        "transition": lambda x: U.transition(x, u),
        "value": lambda x: U.pose_value(x),
        "terminal_value": lambda x: U.pose_value(x),
        "measurement": lambda x: U.bearings(x),
        "residual": lambda x: U.residual(np.zeros(3), U.bearings(x)),
    }
    print("| callback | calls per decision | us per call (through the controller) | us per direct call (n points) |")
    print("|---|---:|---:|---:|")
    for name, (calls, seconds) in stats.items():
        if not calls:
            continue
        n = sizes[name]
        x = np.column_stack([rng.normal(1.5, 0.5, n), rng.normal(1.0, 0.5, n), rng.normal(0, 1, n)])
        reps = 2000
        t = timeit.timeit(lambda: direct[name](x), number=reps) / reps
        print(f"| {name} | {calls / decisions:.0f} | {1e6 * seconds / calls:.1f} | {1e6 * t:.1f} (n = {n}) |")
    total = sum(s for _, s in stats.values())
    cpu_total = sum(sum(r["decision_cpu_ms"]) for r in ours["runs"]) / 1e3
    print()
    print(f"time in callbacks: {total:.1f} s of {cpu_total:.1f} s decision CPU ({100 * total / cpu_total:.0f} %; "
          f"callbacks include the particle filter's, outside the decisions)")


if __name__ == "__main__":
    main()
