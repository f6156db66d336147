"""Shared fixtures: the `pds-bench` CLI (for the equivalence tests) and test inputs."""

import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


def _find_cli():
    """`pds-bench`: $PDS_BENCH, else a build in the workspace's target directory, else PATH."""
    env = os.environ.get("PDS_BENCH")
    if env:
        return env
    for target in (ROOT / "target",):
        for profile in ("release", "debug"):
            p = target / profile / "pds-bench"
            if p.exists():
                return str(p)
    return shutil.which("pds-bench")


class Cli:
    """Runs `pds-bench` and reads/writes the `dm` tools' JSON."""

    def __init__(self, path, tmp):
        self.path = path
        self.tmp = tmp
        self.n = 0

    def run(self, *args, check=True):
        r = subprocess.run([self.path, *map(str, args)], capture_output=True, text=True)
        if check and r.returncode != 0:
            raise AssertionError(f"pds-bench {' '.join(map(str, args))} failed ({r.returncode}): {r.stderr}")
        return r

    def write(self, points, weights=None):
        """A mixture file; json writes floats with repr, which round-trips exactly."""
        self.n += 1
        path = self.tmp / f"mixture_{self.n}.json"
        doc = {"points": np.asarray(points, dtype=np.float64).tolist()}
        if weights is not None:
            doc["weights"] = np.asarray(weights, dtype=np.float64).tolist()
        path.write_text(json.dumps(doc))
        return path

    @staticmethod
    def mixture(stdout):
        doc = json.loads(stdout)
        return np.array(doc["points"], dtype=np.float64), doc.get("weights")


@pytest.fixture(scope="session")
def cli(tmp_path_factory):
    path = _find_cli()
    if path is None:
        message = "pds-bench not found: `cargo build -p bench-harness` or set PDS_BENCH"
        if os.environ.get("PDS_NMPC_REQUIRE_CLI"):
            pytest.fail(message)
        pytest.skip(message)
    return Cli(path, tmp_path_factory.mktemp("cli"))


def banana(n, seed, weighted=True):
    """A weighted, banana-shaped 3-D particle set in (mm, mm, rad) with duplicates, like a
    resampled particle filter's posterior."""
    rng = np.random.default_rng(seed)
    t = rng.normal(size=n)
    x = np.column_stack([300.0 + 40.0 * t, 20.0 * t**2 + 5.0 * rng.normal(size=n), 0.3 * t + 0.05 * rng.normal(size=n)])
    k = n // 10
    x[-k:] = x[:k]  # resampling copies
    w = rng.uniform(0.2, 1.0, size=n) if weighted else None
    return x, w


def bits(a):
    """The float64 bit patterns (equality of these is bit-for-bit equality)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def interrupt(script, *args, ready, wait):
    """Runs `python -c script *args`, waits for its line `ready`, then `wait` seconds (it must
    still be running: else the test proves nothing), sends SIGINT, and returns its stdout,
    stderr, exit code and the seconds it took to exit after the signal."""
    child = subprocess.Popen([sys.executable, "-c", script, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == ready
    time.sleep(wait)
    assert child.poll() is None, "finished before the signal: the test proves nothing"
    sent = time.monotonic()
    child.send_signal(signal.SIGINT)
    try:
        out, err = child.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        child.kill()
        raise
    return out, err, child.returncode, time.monotonic() - sent
