"""The GIL is released while Rust computes."""

import os
import threading
import time

import numpy as np
import pytest

import pds_nmpc
from conftest import banana

X, W = banana(500, 41)
REPS = 8  # reductions 500 -> 25 per worker (a few ms each)


def work():
    for _ in range(REPS):
        pds_nmpc.reduce(X, 25, W)


def timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def serial():
    work()
    work()


def concurrent():
    threads = [threading.Thread(target=work) for _ in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs 2 cores")
def test_two_threads_reducing_concurrently_beat_serial():
    """Wall clock: the same work in two threads takes clearly less than one after the other
    (ideally half; with the GIL held it would take as long). Best of several interleaved
    attempts, since the machine may be shared."""
    concurrent()  # warm up: every thread's reducer workspace
    serial_times, concurrent_times = [], []
    for _ in range(8):
        serial_times.append(timed(serial))
        concurrent_times.append(timed(concurrent))
        if min(concurrent_times) < 0.75 * min(serial_times):
            break
    ratio = min(concurrent_times) / min(serial_times)
    if ratio >= 0.85 and os.getloadavg()[0] > (os.cpu_count() or 1):
        pytest.skip(f"machine busy (load {os.getloadavg()[0]:.1f}): concurrent / serial = {ratio:.2f} is not conclusive")
    assert ratio < 0.85, f"best concurrent / best serial wall time = {ratio:.2f}"


def test_python_threads_run_during_a_rust_call():
    """Independent of the core count: a pure-Python thread makes progress in the middle of one
    long Rust call of the main thread, which is impossible if the call holds the GIL. (At the
    ends of the call the interpreter may hand the GIL over for one switch interval, so only the
    middle half of the call counts.)"""
    big, wb = banana(3000, 42)
    stamps = []
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            stamps.append(time.perf_counter())

    th = threading.Thread(target=spin)
    th.start()
    try:
        time.sleep(0.01)
        windows = []
        for _ in range(3):
            t0 = time.perf_counter()
            pds_nmpc.reduce(big, 40, wb, thorough=True)
            t1 = time.perf_counter()
            windows.append((t0, t1))
            if t1 - t0 > 0.06:
                break
    finally:
        stop.set()
        th.join()
    t0, t1 = max(windows, key=lambda w: w[1] - w[0])
    quarter = (t1 - t0) / 4
    assert 4 * quarter > 0.03, f"the call took only {4 * quarter:.3f} s, too short to tell"
    inside = sum(1 for s in stamps if t0 + quarter < s < t1 - quarter)
    assert inside > 100, f"{inside} Python steps in the middle {2 * quarter:.3f} s of the call"
