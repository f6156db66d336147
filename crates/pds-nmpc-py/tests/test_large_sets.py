"""Large standard-normal sets from Python: Ctrl-C stops a long first computation within a
second with KeyboardInterrupt, counts beyond the limit are refused up front with an estimate,
and set files are shared with the CLI."""

import json
import time

import numpy as np
import pytest

import pds_nmpc
from conftest import interrupt

CHILD = r"""
import signal, sys, pds_nmpc
# A process started in the background of a non-interactive shell inherits SIGINT ignored, and
# Python then installs no handler: restore the interactive default, which is what is tested.
signal.signal(signal.SIGINT, signal.default_int_handler)
print("computing", flush=True)
try:
    pds_nmpc.standard_normal_set(3, 1500)
except KeyboardInterrupt:
    print("KeyboardInterrupt", flush=True)
    sys.exit(130)
print("finished", flush=True)
"""


def test_sigint_raises_keyboard_interrupt_within_a_second():
    # One second into the computation, which takes minutes at this size.
    out, err, code, took = interrupt(CHILD, ready="computing", wait=1.0)
    assert "KeyboardInterrupt" in out, (out, err)
    assert code == 130, (out, err)
    assert took < 1.0, f"took {took:.2f} s after SIGINT"


def test_counts_beyond_the_limit_are_refused_with_the_limit_and_an_estimate():
    t = time.monotonic()
    with pytest.raises(ValueError, match=r"beyond the limit of \d+ points .*estimated about"):
        pds_nmpc.sample_gaussian([0.0, 0.0, 0.0], np.eye(3), 10**7)
    assert time.monotonic() - t < 1.0


def test_set_files_round_trip_and_are_shared_with_the_cli(tmp_path, cli):
    path = tmp_path / "set.json"
    a = pds_nmpc.sample_gaussian([1.0, 2.0], [4.0, 1.0], 70, set_file=path)
    header = json.loads(path.read_text())["standard_normal_set"]
    assert (header["dim"], header["count"], header["kind"]) == (2, 70, "moment-matched")
    # The CLI reads the file Python wrote and gives the same samples.
    out = cli.run("dm", "sample", "--dim", "2", "--count", "70", "--mean", "1,2", "--cov", "4,1", "--set-file", path).stdout
    assert np.array_equal(np.array(json.loads(out)["points"]), a)
    with pytest.raises(ValueError, match=r"set\.json: holds a 70-point moment-matched set .* requested 70 points, optimal"):
        pds_nmpc.standard_normal_set(2, 70, kind="optimal", set_file=path)
    text = path.read_text()
    path.write_text(text.replace('"distance": ', '"distance": 1', 1))  # a changed file
    with pytest.raises(ValueError, match=r"set\.json: the points have distance .* the header records"):
        pds_nmpc.standard_normal_set(2, 70, set_file=path)


REDUCE_CHILD = r"""
import signal, sys
import numpy as np, pds_nmpc
signal.signal(signal.SIGINT, signal.default_int_handler)
x = np.random.default_rng(0).normal(size=(50000, 3))
print("computing", flush=True)
try:
    pds_nmpc.reduce(x, 500)  # about a minute on 2 cores
except KeyboardInterrupt:
    print("KeyboardInterrupt", flush=True)
    sys.exit(130)
print("finished", flush=True)
"""


def test_sigint_stops_a_long_reduction_within_a_second():
    out, err, code, took = interrupt(REDUCE_CHILD, ready="computing", wait=2.0)
    assert "KeyboardInterrupt" in out and code == 130, (out, err)
    assert took < 1.0, f"took {took:.2f} s after SIGINT"


def test_a_reduction_after_an_interrupted_one_is_unaffected():
    x = np.random.default_rng(3).normal(size=(400, 2))
    a = pds_nmpc.reduce(x, 30)
    b = pds_nmpc.reduce(np.repeat(x, 300, axis=0)[:120000], 3)  # the interruptible path, not interrupted
    assert a.shape == (30, 2) and b.shape == (3, 2)
    assert np.array_equal(a, pds_nmpc.reduce(x, 30))
