"""pds_nmpc.System / Controller / experiment: a system written in numpy on the Rust planners.

The numpy unicycle (examples/unicycle_numpy.py) gives the Rust unicycle's decisions and records;
the EKF is the Kalman filter on a linear-Gaussian system; a callback that raises surfaces as its
own exception, one that returns the wrong shape, dtype or non-finite values as a ValueError
naming it; Ctrl-C stops a long decision or experiment within a second.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import pds_nmpc
from conftest import ROOT, interrupt

EXAMPLES = ROOT / "crates" / "pds-nmpc-py" / "examples"
UNICYCLE_TOML = ROOT / "scenarios" / "unicycle-lane.toml"
TIMINGS = {"decision_ms", "decision_cpu_ms", "config"}
# numpy's AVX-512 arctan2 differs from the C library's (which Rust calls) by an ulp in some
# arguments; without those kernels numpy's functions are the C library's.
NO_AVX512 = "AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL X86_V4"


def walk(**changes):
    """x' = x + u + w in 1-D, measured directly; the value rewards being near x = 1."""
    args = dict(
        transition=lambda x, u: x + u,
        process_noise=[1e-4],
        measurement=lambda x: x.copy(),
        measurement_noise=[1e-2],
        value=lambda x, u, depth: -np.abs(x[:, 0] - 1.0),
        terminal_value=lambda x: -np.abs(x[:, 0] - 1.0),
        inputs=[[-0.1], [0.0], [0.1]],
        initial_mean=[0.0],
        initial_cov=[1e-2],
        stage_bound=0.0,
        terminal_bound=0.0,
        state_only=True,
    )
    args.update(changes)
    return pds_nmpc.System(**args)


def unicycle_module():
    sys.path.insert(0, str(EXAMPLES))
    try:
        import unicycle_numpy
    finally:
        sys.path.pop(0)
    return unicycle_numpy


def test_numpy_unicycle_makes_the_rust_unicycles_decisions():
    """Same seeds, same planner streams: the same true trajectories (so the same inputs), stop
    reasons and progress for every planner; the EKF's estimates (through numpy's arctan2) to
    1e-9."""
    u = unicycle_module()
    planners = ["pds", "det", "ekf", "dm"]
    ours = u.run_experiment(u.unicycle_system(), runs=1, planners=tuple(planners))
    rust = pds_nmpc.compare(scenario=UNICYCLE_TOML, runs=1, methods=planners)
    assert [r["method"] for r in ours["runs"]] == planners
    for a, b in zip(ours["runs"], rust["runs"]):
        assert a["truth"] == b["truth"], a["method"]
        for key in ("steps", "stop", "progress_m", "collided", "cumulative_value", "collision_at", "planner_seed"):
            assert a[key] == b[key], (a["method"], key)
        assert np.allclose(a["estimate"], b["estimate"], rtol=0, atol=1e-9)
    assert [r["failures"] for r in ours["rows"]] == [r["failures"] for r in rust["rows"]]


def test_numpy_unicycle_records_equal_the_rust_unicycles_bit_for_bit():
    """With numpy on the C library's functions, every field of every record but the timings."""
    script = f"""
import json, sys
sys.path.insert(0, {str(EXAMPLES)!r})
import pds_nmpc, unicycle_numpy as u
ours = u.run_experiment(u.unicycle_system(), runs=1, planners=("pds", "ekf"))
rust = pds_nmpc.compare(scenario={str(UNICYCLE_TOML)!r}, runs=1, methods=["pds", "ekf"])
print(json.dumps([ours["runs"], rust["runs"]]))
"""
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=NO_AVX512)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    ours, rust = json.loads(r.stdout.splitlines()[-1])
    assert len(ours) == len(rust) == 2
    for a, b in zip(ours, rust):
        keys = set(a) | set(b)
        assert {k: a.get(k) for k in keys - TIMINGS} == {k: b.get(k) for k in keys - TIMINGS}


def test_numpy_unicycle_pomcpow_records_equal_the_rust_unicycles_bit_for_bit():
    """The POMCPOW baseline simulates the system's measurement: with numpy on the C library's
    functions, the numpy unicycle's records are the Rust unicycle's, field for field."""
    script = f"""
import json, sys
sys.path.insert(0, {str(EXAMPLES)!r})
import pds_nmpc, unicycle_numpy as u
settings = dict(u.SETTINGS, **{{"pomcpow.iterations": 60}})
ours = pds_nmpc.experiment(u.unicycle_system(), begin=u.begin, step=u.step, record=u.record, max_steps=u.MAX_STEPS,
    progress_key="progress_m", failure_key="collided", heading=2, planners=("pomcpow", "pomcpow_2x"),
    settings=settings, particles=u.PARTICLES, runs=1)
rust = pds_nmpc.compare(scenario={str(UNICYCLE_TOML)!r}, runs=1, methods=["pomcpow", "pomcpow_2x"],
    settings={{"controllers.pomcpow.iterations": 60}})
print(json.dumps([ours["runs"], rust["runs"]]))
"""
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=NO_AVX512)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    ours, rust = json.loads(r.stdout.splitlines()[-1])
    assert [x["method"] for x in ours] == [x["method"] for x in rust] == ["pomcpow", "pomcpow_2x"]
    assert ours[0]["steps"] > 1
    for a, b in zip(ours, rust):
        keys = set(a) | set(b)
        assert {k: a.get(k) for k in keys - TIMINGS} == {k: b.get(k) for k in keys - TIMINGS}


def test_pomcpow_controller_is_seeded_and_budgeted():
    system = walk()
    settings = {"pomcpow.iterations": 150, "pomcpow.horizon": 4}
    runs = []
    for _ in range(2):
        c = pds_nmpc.Controller(system, "pomcpow", settings, particles=100, seed=4)
        runs.append([(d.index, d.value, d.plan) for d in (c.step([0.1 * k]) for k in range(4))])
    assert runs[0] == runs[1]
    # Walks towards x = 1 (input +0.1) from x = 0.
    assert [index for index, _, _ in runs[0]].count(2) >= 3
    # One iteration per expansion: `pomcpow.iterations`, twice as many for the 2x baseline,
    # `max_expansions` in their place.
    for planner, budget, iterations in (("pomcpow", None, 150), ("pomcpow_2x", None, 300), ("pomcpow", 40, 40)):
        d = pds_nmpc.Controller(system, planner, settings, particles=100, seed=4, max_expansions=budget).step([0.0])
        assert d.stats["nodes_expanded"] == iterations and not d.complete, planner
    with pytest.raises(ValueError, match=r"cannot explain"):
        c.explain()
    with pytest.raises(ValueError, match=r'^settings\["pomcpow\.cpu_budget"\]: a CPU budget is calibrated'):
        pds_nmpc.Controller(system, "pomcpow", {"pomcpow.cpu_budget": "pds"})
    with pytest.raises(ValueError, match=r"^planner must be one of 'pds', 'det', 'ekf', 'dm', 'pomcpow', 'pomcpow_2x', 'pomcpow_4x', got 'mcts'$"):
        pds_nmpc.Controller(system, "mcts")


def test_pomcpow_at_equal_cpu_on_a_python_system(tmp_path):
    """`pomcpow.cpu_budget` calibrates the baseline's iterations as `pds-bench compare` does."""
    system = walk()
    settings = {"det.horizon": 3, "pomcpow.horizon": 3, "pomcpow.cpu_budget": 1.5}
    result = pds_nmpc.experiment(system, **hooks(6), planners=("det", "pomcpow"), settings=settings, particles=50, runs=3, out=tmp_path)
    budget = json.loads((tmp_path / "pomcpow-budget.json").read_text())
    assert budget["target_cpu_ms"] == 1.5 and len(budget["calibration"]) == 3 and budget["iterations"] >= 1
    assert f"POMCPOW at {budget['iterations']} iterations per decision (target 1.50 ms CPU" in (tmp_path / "equal-cpu.md").read_text()
    assert result["meta"]["settings"]["controllers"]["pomcpow"]["iterations"] == budget["iterations"]
    assert [r["method"] for r in result["rows"]] == ["det", "pomcpow"] and result["rows"][1]["runs"] == 3
    with pytest.raises(ValueError, match=r"needs an output directory"):
        pds_nmpc.experiment(system, **hooks(6), planners=("det", "pomcpow"), settings=settings, particles=50, runs=3)


def test_the_ekf_is_the_kalman_filter_on_a_linear_gaussian_system():
    a, q, r, m0, p0 = 0.9, 0.04, 0.25, 0.3, 0.5
    system = walk(transition=lambda x, u: a * x + u, process_noise=[q], measurement_noise=[r], initial_mean=[m0], initial_cov=[p0])
    c = pds_nmpc.Controller(system, "ekf", {"ekf.horizon": 2, "ekf.mc_samples": 10})
    z = 0.8
    c.observe([z])
    k = p0 / (p0 + r)
    m, p = m0 + k * (z - m0), (1 - k) * p0
    assert np.allclose(c.mean(), [m], rtol=0, atol=1e-12) and np.allclose(c.covariance(), [[p]], rtol=0, atol=1e-12)
    d = c.decide()
    c.apply(d)
    m, p = a * m + system.inputs[d.index][0], a * a * p + q
    assert np.allclose(c.mean(), [m], rtol=0, atol=1e-9) and np.allclose(c.covariance(), [[p]], rtol=0, atol=1e-9)


@pytest.mark.parametrize("planner", pds_nmpc.PLANNERS)
def test_decisions_are_reproducible_and_explained(planner):
    system = walk()
    settings = {"pds.schedule": [10, 5, 1, 1], "det.horizon": 4, "dm.horizon": 3, "dm.components": 6, "ekf.horizon": 3}
    runs = []
    for _ in range(2):
        c = pds_nmpc.Controller(system, planner, settings, particles=200, seed=5)
        runs.append([(d.index, d.value, d.plan) for d in (c.step([0.1 * k]) for k in range(4))])
    assert runs[0] == runs[1]
    d = c.decide()
    assert d.complete and d.stats["nodes_expanded"] > 0 and d.time > 0
    assert np.array_equal(d.input, system.inputs[d.index]) and d.plan[0] == d.index
    e = c.explain()
    assert int(np.argmax(e["input_values"])) == d.index
    assert e["input_values"][d.index] == pytest.approx(d.value, abs=1e-9)
    assert len(e["plan"]) == c.horizon and e["plan"][0]["points"].shape[1] == 1


def test_a_node_costs_one_call_per_input_not_one_per_dirac():
    calls = {"value": 0}

    def value(x, u, depth):
        calls["value"] += 1
        return -np.abs(x[:, 0] - 1.0)

    system = walk(value=value, state_only=False)
    c = pds_nmpc.Controller(system, "pds", {"pds.schedule": [20, 10, 1]}, particles=300, seed=1)
    c.observe([0.0])
    d = c.decide()
    # Stage values of every evaluated node, one call per input: at most (expanded + 1) * 3.
    assert 0 < calls["value"] <= (d.stats["nodes_expanded"] + 1) * 3
    stats = system.callback_stats()
    assert stats["value"][0] == calls["value"]
    assert stats["transition"][0] <= d.stats["propagations"] + 1  # + the particle filter's


def test_a_callback_that_raises_surfaces_as_its_own_exception_with_traceback():
    def transition(x, u):
        raise ZeroDivisionError("boom in the user's model")

    c = pds_nmpc.Controller(walk(transition=transition), "pds", {"pds.schedule": [5, 1]}, particles=50)
    c.observe([0.0])
    with pytest.raises(ZeroDivisionError, match="boom in the user's model") as info:
        c.decide()
    assert any(entry.name == "transition" for entry in info.traceback)
    # The controller is still usable once the callback is fixed... and the error is not sticky.
    c2 = pds_nmpc.Controller(walk(), "pds", {"pds.schedule": [5, 1]}, particles=50)
    assert c2.step([0.0]).complete


@pytest.mark.parametrize(
    "changes,message",
    [
        (dict(transition=lambda x, u: x[:, :0]), r"^transition returned an array of dtype float64 and shape \(\d+, 0\); expected a float64 array of shape \(\d+, 1\)$"),
        (dict(transition=lambda x, u: x.astype(np.float32)), r"^transition returned an array of dtype float32 and shape \(\d+, 1\); expected a float64"),
        (dict(transition=lambda x, u: (x + u).tolist()), r"^transition returned a list; expected a float64 array of shape \(\d+, 1\)$"),
        (dict(transition=lambda x, u: x * np.nan), r"^transition returned a non-finite value \(NaN\) at row 0, column 0; values must be finite$"),
        (dict(value=lambda x, u, depth: np.zeros(len(x), dtype=np.int64)), r"^value returned an array of dtype int64 and shape \(\d+,\); expected a float64 array of shape \(\d+,\)$"),
        (dict(value=lambda x, u, depth: -np.ones((len(x), 1))), r"^value returned an array of dtype float64 and shape \(\d+, 1\); expected a float64 array of shape \(\d+,\)$"),
        (dict(terminal_value=lambda x: np.full(len(x), -np.inf)), r"^terminal_value returned a non-finite value \(-inf\) at index 0"),
        (dict(measurement=lambda x: np.zeros((len(x), 1 if len(x) == 1 else 2))), r"^measurement returned an array of dtype float64 and shape \(\d+, 2\); expected a float64 array of shape \(\d+, 1\)$"),
        (dict(residual=lambda z, p: (z - p)[:, 0]), r"^residual returned an array of dtype float64 and shape \(\d+,\); expected a float64 array of shape \(\d+, 1\)$"),
        (dict(value=lambda x, u, depth: np.full(len(x), 0.5)), r"bound"),
    ],
)
def test_a_callback_returning_the_wrong_thing_raises_a_value_error_naming_it(changes, message):
    c = pds_nmpc.Controller(walk(**changes), "pds", {"pds.schedule": [5, 1]}, particles=50)
    with pytest.raises(ValueError, match=message):
        c.step([0.0])


@pytest.mark.parametrize(
    "call,exc,message",
    [
        (lambda: walk(transition=None), TypeError, r"^transition must be a callable, got None$"),
        (lambda: walk(value=3), TypeError, r"^value must be a callable, got int$"),
        (lambda: walk(initial_mean=None), TypeError, r"^initial_mean must be an array \(or give initial_particles instead\), got None$"),
        (lambda: walk(initial_mean=np.zeros(7), initial_cov=np.ones(7), process_noise=np.ones(7)), ValueError, r"state dimension .* is 7; supported dimensions are 1\.\.=6"),
        (lambda: walk(process_noise=[[1.0, 0.0]]), ValueError, r"^process_noise must have shape \(1, 1\) or \(1,\)"),
        (lambda: walk(measurement_noise=[0.0]), ValueError, r"^measurement_noise is not positive definite"),
        (lambda: walk(initial_cov=[-1.0]), ValueError, r"^initial_cov is not positive semi-definite"),
        (lambda: walk(inputs=[]), ValueError, r"^inputs must not be empty$"),
        (lambda: walk(inputs=[[0.1], [0.1, 0.2]]), ValueError, r"^inputs\[1\] has shape \(2,\), inputs\[0\] has shape \(1,\)$"),
        (lambda: walk(inputs=[[np.nan]]), ValueError, r"^inputs\[0\] contains non-finite values$"),
        (lambda: walk(stage_bound="high"), TypeError, r"^stage_bound must be a number or a sequence"),
        (lambda: pds_nmpc.Controller(walk(), "mpc"), ValueError, r"^planner must be one of 'pds', 'det', 'ekf', 'dm', 'pomcpow', 'pomcpow_2x', 'pomcpow_4x', got 'mpc'$"),
        (lambda: pds_nmpc.Controller(walk(), "pds", {"pds.horizon": 3}), ValueError, r'^settings\["pds\.horizon"\]: unknown field `horizon`, expected one of `schedule`, `branching`, `leaf`, `tail_points`$'),
        (lambda: pds_nmpc.Controller(walk(), "pds", {"pds.schedule": [3, 0]}), ValueError, r'^settings\["pds\.schedule"\]: invalid schedule: entry 1 is 0'),
        (lambda: pds_nmpc.Controller(walk(), "det", {"det.horizon": 40}), ValueError, r"det\.horizon"),
        (lambda: pds_nmpc.Controller(walk(), "pds", particles=0), ValueError, r"^particles must be an integer >= 1, got 0$"),
        (lambda: pds_nmpc.Controller(walk(), "pds", particles=2.5), TypeError, r"^particles must be an integer, got float$"),
        (lambda: pds_nmpc.Controller(walk(), "pds", seed=-1), ValueError, r"^seed must be an integer >= 0, got -1$"),
        (lambda: pds_nmpc.Controller(walk(), "pds", estimator="ukf"), ValueError, r"^estimator must be"),
        (lambda: pds_nmpc.Controller(walk(), "pds").observe([0.0, 1.0]), ValueError, r"^z must have shape \(1,\), got shape \(2,\)$"),
        (lambda: pds_nmpc.Controller(walk(), "pds").apply(7), ValueError, r"^input index 7 is not below the number of inputs 3$"),
        (lambda: pds_nmpc.Controller(walk(), "pds").apply([0.3]), ValueError, r"^u is none of system\.inputs"),
        (lambda: pds_nmpc.Controller(walk(), "pds").explain(), ValueError, r"^nothing to explain: call decide\(\) first$"),
        (lambda: pds_nmpc.Controller(object(), "pds"), TypeError, r"^system must be a pds_nmpc\.System, got object$"),
    ],
)
def test_bad_arguments_raise_python_errors_naming_the_argument(call, exc, message):
    with pytest.raises(exc, match=message):
        call()


def hooks(steps=12):
    """A run of the walk: progress is the final position, failure going below -0.5."""

    def begin(x0):
        return {"x": float(x0[0])}

    def step(state, x, u, nxt):
        state["x"] = float(nxt[0])
        return ("fell", True) if nxt[0] < -0.5 else None

    def record(state):
        return {"progress": state["x"], "failed": np.bool_(state["x"] < -0.5), "where": np.array([state["x"]])}

    return dict(begin=begin, step=step, record=record, max_steps=steps)


def test_experiment_records_are_seeded_and_thread_independent(tmp_path):
    system = walk()
    settings = {"pds.schedule": [8, 4, 1], "det.horizon": 3}
    one = pds_nmpc.experiment(system, **hooks(), planners=("pds", "det"), settings=settings, particles=100, runs=4, threads=1, out=tmp_path / "a")
    two = pds_nmpc.experiment(system, **hooks(), planners=("pds", "det"), settings=settings, particles=100, runs=4, threads=2)
    strip = lambda runs: [{k: v for k, v in r.items() if k not in TIMINGS} for r in runs]
    assert strip(one["runs"]) == strip(two["runs"])
    assert [r["method"] for r in one["rows"]] == ["pds", "det"] and one["rows"][0]["runs"] == 4
    assert all(r["progress"] > 0.5 for r in one["runs"])  # walked towards x = 1
    assert {"runs.jsonl", "meta.json", "table.json", "table.md", "table.csv"} <= {p.name for p in (tmp_path / "a").iterdir()}
    assert len((tmp_path / "a" / "runs.jsonl").read_text().splitlines()) == 8
    # Resuming the same configuration simulates nothing new and gives the same table.
    again = pds_nmpc.experiment(system, **hooks(), planners=("pds", "det"), settings=settings, particles=100, runs=4, out=tmp_path / "a", resume=True)
    assert again["meta"]["runs_simulated"] == 0 and strip(again["runs"]) == strip(one["runs"])


@pytest.mark.parametrize(
    "change,exc,message",
    [
        (dict(record=lambda s: {"failed": False}), ValueError, r"progress"),
        (dict(record=lambda s: ["not", "a", "dict"]), TypeError, r"^record must return a dict, got list$"),
        (dict(step=lambda s, x, u, n: "stop"), TypeError, r"^step must return None or \(reason, failed\[, last\]\), got str$"),
        (dict(begin=lambda x0: 1 / 0), ZeroDivisionError, r"division by zero"),
        (dict(max_steps=0), ValueError, r"^max_steps must be an integer >= 1, got 0$"),
    ],
)
def test_experiment_errors(change, exc, message):
    args = hooks()
    args.update(change)
    with pytest.raises(exc, match=message):
        pds_nmpc.experiment(walk(), **args, planners="det", settings={"det.horizon": 2}, particles=50, runs=2)


def test_experiment_argument_errors():
    with pytest.raises(ValueError, match=r"^planners: 'pomcpow_8x' is none of 'pds', 'det', 'ekf', 'dm', 'pomcpow', 'pomcpow_2x', 'pomcpow_4x'$"):
        pds_nmpc.experiment(walk(), **hooks(), planners=["pomcpow_8x"])
    with pytest.raises(ValueError, match=r"^runs must be an integer >= 1, got 0$"):
        pds_nmpc.experiment(walk(), **hooks(), runs=0)
    with pytest.raises(ValueError, match=r"^heading = 1 is not below the state dimension 1$"):
        pds_nmpc.experiment(walk(), **hooks(), heading=1)
    with pytest.raises(ValueError, match=r"^resume=True needs an out directory$"):
        pds_nmpc.experiment(walk(), **hooks(), resume=True)


INTERRUPTED = r"""
import signal, sys, time
import numpy as np, pds_nmpc
signal.signal(signal.SIGINT, signal.default_int_handler)
sys.path.insert(0, sys.argv[2])
from test_controller import walk, hooks
system = walk()
try:
    if sys.argv[1] == "decide":
        # Bounds far above every value: nothing is pruned, 3^14 leaves (minutes of callbacks).
        loose = walk(stage_bound=10.0, terminal_bound=10.0)
        c = pds_nmpc.Controller(loose, "det", {"det.horizon": 14}, particles=50)
        c.observe([0.0])
        print("computing", flush=True)
        c.decide()
    else:
        print("computing", flush=True)
        pds_nmpc.experiment(system, **hooks(12), planners="pds", settings={"pds.schedule": [8, 4, 1]},
                            runs=1000, threads=int(sys.argv[3]), out=sys.argv[4])
except KeyboardInterrupt:
    print("KeyboardInterrupt", flush=True)
    sys.exit(130)
print("finished", flush=True)
"""


@pytest.mark.parametrize("what,threads", [("decide", 1), ("experiment", 1), ("experiment", 2)])
def test_ctrl_c_stops_a_long_decision_or_experiment_within_a_second(what, threads, tmp_path):
    tests = str(ROOT / "crates" / "pds-nmpc-py" / "tests")
    out, err, code, took = interrupt(INTERRUPTED, what, tests, threads, tmp_path / "out", ready="computing", wait=3.0)
    assert "KeyboardInterrupt" in out and code == 130, (out, err)
    assert took < 1.0, f"took {took:.2f} s after SIGINT"
    if what == "experiment":
        lines = (tmp_path / "out" / "runs.jsonl").read_text().splitlines()
        assert lines and all(json.loads(line)["method"] == "pds" for line in lines)  # finished runs kept


def test_the_typed_example_runs():
    """tests/typed_controller.py (checked by mypy --strict in .ci/run) runs as written."""
    r = subprocess.run([sys.executable, str(ROOT / "crates" / "pds-nmpc-py" / "tests" / "typed_controller.py")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[1:] == ["['pds',", "'det']"], r.stdout


def test_experiment_with_a_view_draws_plots_and_replays(tmp_path):
    u = unicycle_module()
    out = tmp_path / "out"
    result = u.run_experiment(u.unicycle_system(), runs=2, planners=("det",), out=out, view=u.lane_view(),
                              plots=True, record_runs="det:0")
    assert result["meta"]["view"]["unit"] == "m" and len(result["meta"]["view"]["obstacles"]) == 3
    names = {p.name for p in out.iterdir()}
    assert {"fig3-all.svg", "fig3-det.svg", "replays"} <= names, names
    replays = {p.name for p in (out / "replays").iterdir()}
    assert any(n.startswith("det-0") for n in replays), replays
    with pytest.raises(ValueError, match=r"^view\['obstacles'\]\[0\] must have shape \(k, 2\), got shape \(4,\)$"):
        u.run_experiment(u.unicycle_system(), runs=1, planners=("det",), view={"obstacles": [[1, 2, 3, 4]]})
    with pytest.raises(ValueError, match=r"^view: unknown key 'walls'"):
        u.run_experiment(u.unicycle_system(), runs=1, planners=("det",), view={"walls": []})
    with pytest.raises(ValueError, match=r"^plots=True needs a view and an out directory$"):
        u.run_experiment(u.unicycle_system(), runs=1, planners=("det",), plots=True)
