#!/usr/bin/env python3
"""Standard-normal Dirac sets, ours vs KIT's C++ library, side by side in one run.

Dev tool, not part of `cargo test`. From the workspace root, with KIT's wheel installed
(`pip install deterministic-gaussian-sampling`):

    python3 crates/pds-lab/gaussian_vs_kit.py [--dims 2,3,6] [--sizes 25,50,100,250,500,1000]
        [--dir DIR] [--three-starts-max N] [--markdown]

For every (dim, size), alternating: KIT's `GaussianToDiracApproximation.approximate_snd_double`
(its default options, the random normal start of `kit_gaussian_sets.py`) is timed (wall and
process CPU, which includes its OpenMP threads) and its set written to DIR; then
`cargo run --release -p pds-lab --bin gaussian_vs_kit` computes ours (first computation, both
kinds) and measures every set with our exact distance at b_max = 100 (KIT's as returned vs our
optimal kind; KIT's after covariance correction vs our moment-matched kind). Sizes up to
`--three-starts-max` also run the three-start solver (all sizes' solver before the large-set
solver). One JSON line per size goes to DIR/results.jsonl; `--markdown` prints the table.
"""
import argparse, json, os, subprocess, sys, time
import numpy as np
from deterministic_gaussian_sampling import GaussianToDiracApproximation

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


def ours(dir_, dim, count, three_starts):
    env = dict(os.environ)
    env.setdefault("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    cmd = ["cargo", "run", "--quiet", "--release", "-p", "pds-lab", "--bin", "gaussian_vs_kit", "--",
           dir_, str(dim), str(count)] + (["--three-starts"] if three_starts else [])
    out = subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dims", default="2,3,6")
    ap.add_argument("--sizes", default="25,50,100,250,500,1000")
    ap.add_argument("--dir", default=os.path.join(ROOT, "target", "gaussian_vs_kit"))
    ap.add_argument("--three-starts-max", type=int, default=100)
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--three-start-reference", default="",
                    help="D:L:distance,... three-start values of sizes not run with it here (for the ratio columns)")
    a = ap.parse_args()
    os.makedirs(a.dir, exist_ok=True)
    kit = GaussianToDiracApproximation()
    rows = []
    with open(os.path.join(a.dir, "results.jsonl"), "a") as log:
        for dim in map(int, a.dims.split(",")):
            for count in map(int, a.sizes.split(",")):
                x0 = np.random.default_rng(1).standard_normal((count, dim))
                t, c = time.perf_counter(), time.process_time()
                res = kit.approximate_snd_double(count, dim, x0)
                kit_wall, kit_cpu = time.perf_counter() - t, time.process_time() - c
                np.savetxt(os.path.join(a.dir, f"kit_{dim}_{count}.txt"), np.asarray(res.x).reshape(count, dim), fmt="%.17g")
                r = ours(a.dir, dim, count, count <= a.three_starts_max)
                r.update(kit_wall=kit_wall, kit_cpu=kit_cpu, kit_iterations=res.result.iterations,
                         kit_success=bool(res.success), when=time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()))
                log.write(json.dumps(r) + "\n")
                log.flush()
                rows.append(r)
                print(json.dumps(r), file=sys.stderr, flush=True)
    if a.markdown:
        # Three-start values of sizes it was not run at in this run (--three-start-reference).
        reference = {}
        for item in filter(None, a.three_start_reference.split(",")):
            d, l, v = item.split(":")
            reference[(int(d), int(l))] = float(v)
        print("| D | L | KIT wall | KIT CPU | KIT it. | ours wall (matched) | ours CPU (matched) | ours CPU (optimal) "
              "| KIT / ours, wall | KIT / ours, CPU | D ours optimal / D KIT | D ours matched / D KIT corrected "
              "| D ours matched / three-start | before: CPU (matched) | before: D / three-start |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for r in rows:
            old = r.get("d_old_mm", reference.get((r["dim"], r["count"])))
            ratio = lambda d: "-" if old is None or d is None else f"{d / old:.4f}"
            plain_cpu = "-" if "plain_mm_cpu" not in r else f"{r['plain_mm_cpu']:.2f} s"
            print(f"| {r['dim']} | {r['count']} | {r['kit_wall']:.1f} s | {r['kit_cpu']:.1f} s | {r['kit_iterations']} "
                  f"| {r['mm_wall']:.2f} s | {r['mm_cpu']:.2f} s | {r['opt_cpu']:.2f} s "
                  f"| {r['kit_wall'] / r['mm_wall']:.1f}x | **{r['kit_cpu'] / r['mm_cpu']:.1f}x** "
                  f"| {r['d_opt'] / r['d_kit']:.4f} | {r['d_mm'] / r['d_kit_corrected']:.4f} "
                  f"| {ratio(r['d_mm'])} | {plain_cpu} | {ratio(r.get('d_plain_mm'))} |")

if __name__ == "__main__":
    main()
