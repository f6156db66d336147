#!/usr/bin/env python3
"""pds_nmpc against KIT's C++ LCD library (pip `deterministic-gaussian-sampling`), in one process.

Dev tool (not part of the test suite). From the workspace root, with pds_nmpc installed
(`pip install ./crates/pds-nmpc-py`) and `pip install deterministic-gaussian-sampling numpy`:

    python3 crates/pds-nmpc-py/benches/bench_vs_kit.py [--seed 1000] [--kit-reps 3] [--rust] [--json FILE]

Reduction: the inputs of dm-reduce's KIT comparison (`cargo run --release -p pds-lab --bin
compare_kit -- write DIR SEED`: posterior-like 3-D particle sets, each in its own whitened
coordinates, the problem both libraries solve). The same numpy arrays go to
`DiracToDiracApproximation.approximate_double` (its default options and start) and to
`pds_nmpc.reduce`. Reported per size, medians: wall and thread-CPU time of each call; for ours
also the time spent inside the Rust reducer (the report's `time`) and the call overhead
(wall - Rust time, the conversions and the GIL hand-over); both results measured with
`pds_nmpc.distance` (b_max-free form, whitened coordinates). With `--rust`, also the Rust-only
time of the same reductions on the same arrays in a Rust process (`examples/reduce_timing.rs`,
median wall), alternating with our Python timing for `--rounds` rounds (smallest median kept).

Sampling: `GaussianToDiracApproximation.approximate_double(cov, L, N, x0)` (random normal start)
against `pds_nmpc.sample_gaussian(mean, cov, L)`: ours cold (first call of the process: the
standard-normal set is computed, median over fresh interpreters) and warm (cached set mapped).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

import pds_nmpc

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
SIZES = [(500, 25), (250, 20), (125, 20), (100, 14), (70, 8), (40, 8)]
SAMPLE_SIZES = [(3, 25), (3, 20), (3, 10), (2, 12), (6, 13)]


def cargo_example(*args):
    env = dict(os.environ)
    env.setdefault("CARGO_TARGET_DIR", os.path.join(ROOT, "target-dm-reduce"))
    cmd = ["cargo", "run", "--quiet", "--release", "-p", "pds-lab", "--bin", "compare_kit", "--", *args]
    return subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True, text=True).stdout


def timed(fn):
    t, c = time.perf_counter(), time.thread_time()
    out = fn()
    return out, time.perf_counter() - t, time.thread_time() - c


def load_inputs(a):
    if a.inputs is None:
        a.inputs = os.path.join(ROOT, "target-dm-reduce", "bench_vs_kit", f"seed{a.seed}")
        cargo_example("write", a.inputs, str(a.seed))
    inputs = {}
    for m, l in SIZES:
        spec = json.load(open(os.path.join(a.inputs, f"input_{m}_{l}.json")))
        inputs[(m, l)] = (spec["n"], np.ascontiguousarray(spec["points"], dtype=np.float64), np.ascontiguousarray(spec["weights"], dtype=np.float64))
    return inputs


def time_ours(inputs):
    """Median wall / thread CPU / in-Rust time / overhead of pds_nmpc.reduce per size."""
    med = statistics.median
    out = {}
    for (m, l), (_, y, wy) in inputs.items():
        reps = max(20, 20000 // m)
        pds_nmpc.reduce(y, l, wy)  # warm up this thread's reducer workspace
        wall, cpu, inside, overhead = [], [], [], []
        for _ in range(reps):
            (ours, report), w, c = timed(lambda: pds_nmpc.reduce(y, l, wy, return_report=True))
            wall.append(w)
            cpu.append(c)
            inside.append(report["time"])
            overhead.append(w - report["time"])
        out[(m, l)] = {"ours_wall_s": med(wall), "ours_cpu_s": med(cpu), "ours_rust_s": med(inside), "overhead_s": med(overhead),
                       "ours_iterations": report["iterations"], "ours": ours}
    return out


def time_rust_process(a):
    """examples/reduce_timing.rs on the same files: Reducer::reduce alone, in a Rust process."""
    env = dict(os.environ)
    env.setdefault("CARGO_TARGET_DIR", os.path.join(ROOT, "target", "py"))
    manifest = os.path.join(ROOT, "crates", "pds-nmpc-py", "Cargo.toml")
    cmd = ["cargo", "run", "--quiet", "--release", "--manifest-path", manifest, "--example", "reduce_timing", "--", a.inputs]
    lines = subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True, text=True).stdout.splitlines()
    return {(r["m"], r["l"]): r for r in map(json.loads, filter(str.strip, lines))}


def bench_reduce(a, kit_cls):
    inputs = load_inputs(a)
    kit = kit_cls()
    rows = []
    for (m, l), (n, y, wy) in inputs.items():
        # KIT (deterministic; its own start unless options.initialX is set).
        kit_wall, kit_cpu = [], []
        for _ in range(a.kit_reps):
            res, w, c = timed(lambda: kit.approximate_double(y, m, l, n, np.zeros((l, n)), None, wy))
            kit_wall.append(w)
            kit_cpu.append(c)
        kit_x = np.asarray(res.x, dtype=np.float64).reshape(l, n)
        rows.append({"m": m, "l": l, "kit_wall_s": statistics.median(kit_wall), "kit_cpu_s": statistics.median(kit_cpu),
                     "kit_iterations": res.result.iterations, "kit_x": kit_x,
                     "kit_mean_error": float(np.linalg.norm(kit_x.mean(axis=0) - (wy[:, None] * y).sum(axis=0) / wy.sum()))})
    # Ours, same arrays; with --rust alternating with the Rust-only process, several rounds, the
    # least disturbed (smallest) median of each kept: the machine may be shared.
    rounds = [time_ours(inputs)]
    rust_rounds = []
    if a.rust:
        for _ in range(a.rounds - 1):
            rust_rounds.append(time_rust_process(a))
            rounds.append(time_ours(inputs))
        rust_rounds.append(time_rust_process(a))
    for row in rows:
        key = (row["m"], row["l"])
        best = min((r[key] for r in rounds), key=lambda r: r["ours_wall_s"])
        row.update({k: v for k, v in best.items() if k != "ours"})
        row["overhead_s"] = statistics.median(r[key]["overhead_s"] for r in rounds)
        _, y, wy = inputs[key]
        row["d_kit"] = pds_nmpc.distance(row.pop("kit_x"), y, weights_b=wy)
        row["d_ours"] = pds_nmpc.distance(best["ours"], y, weights_b=wy)
        if rust_rounds:
            row["rust_process_wall_s"] = min(r[key]["rust_wall_s"] for r in rust_rounds)
            row["rust_process_iterations"] = rust_rounds[0][key]["iterations"]
    return rows


COLD = """
import time, numpy as np, pds_nmpc
cov = np.array({cov})
t = time.perf_counter(); pds_nmpc.sample_gaussian(np.zeros({n}), cov, {l}); print(time.perf_counter() - t)
"""


def sample_cov(n):
    rng = np.random.default_rng(n)
    q = rng.normal(size=(n, n))
    return q @ q.T / n + np.eye(n)


def bench_sample(a, kit_cls):
    kit = kit_cls()
    rows = []
    for n, l in SAMPLE_SIZES:
        cov = sample_cov(n)
        mean = np.linspace(-1.0, 1.0, n)
        kit_wall = []
        for _ in range(a.kit_reps_sample):
            x0 = np.random.default_rng(1).standard_normal((l, n))
            res, w, _ = timed(lambda: kit.approximate_double(cov, l, n, x0))
            kit_x = np.asarray(res.x).reshape(l, n) + mean
            kit_wall.append(w)
        cold = []
        for _ in range(a.cold_reps):
            code = COLD.format(cov=cov.tolist(), n=n, l=l)
            out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
            cold.append(float(out))
        pds_nmpc.sample_gaussian(mean, cov, l)
        warm = [timed(lambda: pds_nmpc.sample_gaussian(mean, cov, l))[1] for _ in range(200)]
        ours = pds_nmpc.sample_gaussian(mean, cov, l)
        cov_err = lambda x: float(np.abs((x - x.mean(axis=0)).T @ (x - x.mean(axis=0)) / l - cov).max())  # noqa: E731
        rows.append({
            "n": n, "l": l, "kit_wall_s": statistics.median(kit_wall), "ours_cold_s": statistics.median(cold),
            "ours_warm_s": statistics.median(warm), "kit_cov_error": cov_err(kit_x), "ours_cov_error": cov_err(ours),
        })
    return rows


def machine():
    model = "?"
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return {"cpu": model, "cores": os.cpu_count(), "load": os.getloadavg()[0], "python": sys.version.split()[0],
            "numpy": np.__version__, "pds_nmpc": pds_nmpc.__version__}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=1000, help="seed base of the reduction inputs (dm-reduce's benches: 1000)")
    ap.add_argument("--inputs", default=None, help="directory written by `compare_kit write` (default: written now)")
    ap.add_argument("--kit-reps", type=int, default=3, help="KIT reductions per size (median)")
    ap.add_argument("--kit-reps-sample", type=int, default=1, help="KIT Gaussian samplings per size (seconds each)")
    ap.add_argument("--cold-reps", type=int, default=3, help="fresh interpreters per size for our first-call time")
    ap.add_argument("--rust", action="store_true", help="also time the reductions in a Rust process (examples/reduce_timing.rs)")
    ap.add_argument("--rounds", type=int, default=3, help="with --rust: alternating rounds of ours and the Rust process")
    ap.add_argument("--no-sample", action="store_true", help="skip the sampling comparison")
    ap.add_argument("--json", default=None, help="write all figures to this file")
    a = ap.parse_args()
    from deterministic_gaussian_sampling import DiracToDiracApproximation, GaussianToDiracApproximation

    info = machine()
    print(f"# machine: {info}")
    rows = bench_reduce(a, DiracToDiracApproximation)
    print("\n## reduce (same whitened arrays; medians; x = KIT / ours)\n")
    rust = a.rust
    print("| size | KIT wall | KIT CPU | KIT it. | ours wall | ours CPU | in Rust | overhead | overhead % | our it. | wall x | CPU x | D_ours/D_KIT |"
          + (" Rust process | ours wall / Rust process |" if rust else ""))
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|" + ("---:|---:|" if rust else ""))
    for r in rows:
        line = (f"| {r['m']} -> {r['l']} | {r['kit_wall_s']*1e3:.1f} ms | {r['kit_cpu_s']*1e3:.1f} ms | {r['kit_iterations']} |"
                f" {r['ours_wall_s']*1e3:.3f} ms | {r['ours_cpu_s']*1e3:.3f} ms | {r['ours_rust_s']*1e3:.3f} ms |"
                f" {r['overhead_s']*1e6:.1f} µs | {100*r['overhead_s']/r['ours_rust_s']:.2f} % | {r['ours_iterations']} |"
                f" {r['kit_wall_s']/r['ours_wall_s']:.0f} | {r['kit_cpu_s']/max(r['ours_cpu_s'], 1e-9):.0f} |"
                f" {r['d_ours']/r['d_kit']:.7f} |")
        if rust:
            assert r["rust_process_iterations"] == r["ours_iterations"], "not the same computation"
            line += f" {r['rust_process_wall_s']*1e3:.3f} ms | {r['ours_wall_s']/r['rust_process_wall_s']:.3f} |"
        print(line)
    result = {"machine": info, "reduce": rows}
    if not a.no_sample:
        srows = bench_sample(a, GaussianToDiracApproximation)
        print("\n## sample_gaussian (N(mean, cov), same cov; medians; x = KIT / ours)\n")
        print("| dim, L | KIT wall | ours cold (first call) | ours warm (cached set) | cold x | warm x | max cov error KIT / ours |")
        print("|---|---:|---:|---:|---:|---:|---|")
        for r in srows:
            print(f"| {r['n']}, {r['l']} | {r['kit_wall_s']*1e3:.0f} ms | {r['ours_cold_s']*1e3:.2f} ms | {r['ours_warm_s']*1e6:.1f} µs |"
                  f" {r['kit_wall_s']/r['ours_cold_s']:.0f} | {r['kit_wall_s']/r['ours_warm_s']:.0f} |"
                  f" {r['kit_cov_error']:.1e} / {r['ours_cov_error']:.1e} |")
        result["sample"] = srows
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
