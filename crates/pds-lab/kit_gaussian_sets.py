#!/usr/bin/env python3
"""Side-by-side of standard-normal Dirac sets: KIT's C++ library vs ours.

Writes KIT's sets (distance-optimal, and after KIT-style covariance correction with the Cholesky
factor of the set's covariance) to a text file that the Rust tool `gaussian_sets` (pds-lab) reads,
then runs it: the tool evaluates every set with OUR exact distance (b_max = 100) and prints both.

    pip install deterministic-gaussian-sampling
    python3 crates/pds-lab/kit_gaussian_sets.py
"""
import pathlib, subprocess, sys, time
import numpy as np
from deterministic_gaussian_sampling import GaussianToDiracApproximation, ApproximateOptionsPy

SIZES = [(3, 25), (3, 20), (3, 10), (3, 5), (2, 12)]
out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "target/kit_gaussian_sets.txt")
out.parent.mkdir(parents=True, exist_ok=True)
g = GaussianToDiracApproximation()
lines = []
for dim, count in SIZES:
    x0 = np.random.default_rng(1).standard_normal((count, dim))
    t = time.perf_counter()
    res = g.approximate_snd_double(count, dim, x0)
    dt = time.perf_counter() - t
    x = np.array(res.x if hasattr(res, "x") else res.points).reshape(count, dim)
    x = x - x.mean(axis=0)
    cov = (x.T @ x) / count
    corrected = (np.linalg.inv(np.linalg.cholesky(cov)) @ x.T).T
    # (The wrapper's own distance function has a broken signature in 0.0.3; we measure with ours.)
    kit_d = float("nan")
    for kind, pts in (("kit-optimal", x), ("kit-corrected", corrected)):
        lines.append(f"{kind} {dim} {count} {dt:.6f} {kit_d:.6e}")
        lines += [" ".join(f"{v:.17g}" for v in p) for p in pts]
out.write_text("\n".join(lines) + "\n")
subprocess.run(["cargo", "run", "--release", "-q", "-p", "pds-lab", "--bin", "gaussian_sets", "--", str(out)], check=True)
