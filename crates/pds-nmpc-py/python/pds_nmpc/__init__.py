"""pds_nmpc: deterministic Dirac mixtures from numpy, and the PDS-SNMPC comparison.

The Rust core of the pds-nmpc workspace (crates ``dirac-mixture``, ``dm-reduce`` and
``bench-harness``) as numpy functions:

- :func:`sample_gaussian`, :func:`standard_normal_set`: deterministic (LCD) samples of Gaussians;
- :func:`reduce`: mean-preserving Dirac-mixture reduction (modified Cramér-von Mises distance);
- :func:`distance`: the modified Cramér-von Mises distance between two Dirac mixtures;
- :func:`compare`: the paper's Table I closed-loop comparison on a scenario file.

Arrays are float64 of shape ``(count, dim)`` with ``dim`` in 1..=6, in any memory layout;
lists are converted with ``numpy.asarray``. The GIL is released while Rust computes. Results are
bit for bit those of the ``pds-bench dm`` command-line tools on the same inputs. Bad input raises
``ValueError`` / ``TypeError`` carrying the Rust library's message. See ``docs/python.md``.

>>> import numpy as np, pds_nmpc
>>> x = np.random.default_rng(1).normal(size=(250, 3))
>>> pds_nmpc.reduce(x, 20).shape
(20, 3)
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Union

from ._native import (
    DEFAULT_SCENARIO_TOML,
    MAX_DIM,
    __version__,
    _compare,
    distance,
    reduce,
    sample_gaussian,
    standard_normal_set,
)
from ._controller import PLANNERS, Controller, Decision, System, experiment

__all__ = [
    "Controller",
    "DEFAULT_SCENARIO_TOML",
    "Decision",
    "PLANNERS",
    "System",
    "experiment",
    "MAX_DIM",
    "__version__",
    "compare",
    "distance",
    "reduce",
    "sample_gaussian",
    "standard_normal_set",
]

METHODS = ("pds", "det", "ekf", "dm")


def _read_outputs(out: Path) -> Dict[str, Any]:
    table = json.loads((out / "table.json").read_text())
    meta = json.loads((out / "meta.json").read_text())
    configs = meta.get("configs", {})
    methods = set(meta.get("methods", []))
    runs: List[Dict[str, Any]] = []
    with open(out / "runs.jsonl") as f:
        for line in f:
            if not line.strip():
                continue
            r = json.loads(line)
            # The records the table summarises (as bench-harness selects them): this
            # configuration's methods and run indices only (a resumed directory may hold others).
            if r.get("method") in methods and r.get("run", 0) < meta["runs"] and r.get("config") == configs.get(r.get("method")):
                runs.append(r)
    order = {m: i for i, m in enumerate(meta.get("methods", []))}
    runs.sort(key=lambda r: (order.get(r["method"], len(order)), r["run"]))
    return {
        "scenario": table["scenario"],
        "seed": table["seed"],
        "rows": table["rows"],
        "runs": runs,
        "meta": meta,
    }


def compare(
    scenario: Union[str, os.PathLike, None] = None,
    runs: Optional[int] = None,
    methods: Union[str, Iterable[str], None] = None,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
    out: Union[str, os.PathLike, None] = None,
    *,
    plots: bool = False,
    resume: bool = False,
    progress: bool = False,
    settings: Optional[Mapping[str, Any]] = None,
) -> Dict[str, Any]:
    """Runs the paper's Table I comparison: closed-loop Monte-Carlo runs of the controllers.

    The same computation as ``pds-bench compare`` (``bench_harness::compare::run_compare``):
    ``runs`` runs per method on the scenario file, each run seeded from ``(seed, method, run)``
    so the records do not depend on ``threads``. The GIL is released while it runs (Ctrl-C is
    seen only when it returns).

    Parameters
    ----------
    scenario : path, optional
        Scenario TOML file; ``None``: the default map ``scenarios/paper-fig2.toml`` (compiled
        into the package and written into ``out`` as ``paper-fig2.toml``; a different file of
        that name there raises ``ValueError`` instead of being overwritten).
    runs : int, optional
        Runs per method; ``None``: the command line's default (100).
    methods : str or iterable of str, optional
        Any of ``"pds"``, ``"det"``, ``"ekf"``, ``"dm"``, in table order; ``None``: all four.
    seed : int, optional
        Base seed; ``None``: 1.
    threads : int, optional
        Worker threads, 0 for all cores; ``None``: 0. The defaults are those of
        ``pds-bench compare`` (``bench_harness::compare::CompareOptions::default()``), taken
        from there, not repeated here.
    out : path, optional
        Output directory (``table.json/md/csv``, ``runs.jsonl``, ``meta.json``, SVGs with
        ``plots``); ``None``: a temporary directory, removed before returning.
    plots : bool
        Also draw the Fig. 3 SVGs into ``out``.
    resume : bool
        Keep and skip the runs already in ``out/runs.jsonl`` (same scenario, seed and settings).
    progress : bool
        Print progress lines on standard error.
    settings : mapping, optional
        Any key of the scenario file by its dotted name, e.g.
        ``{"controllers.pds.schedule": [25, 14, 8, 4, 1, 1, 1], "particles": 300}``: the same
        keys as ``pds-bench compare --set KEY=VALUE``, read and checked exactly as in the file
        (docs/scenarios.md). An unknown key raises ``ValueError`` listing the valid ones.

    Returns
    -------
    dict
        ``rows``: the rows of ``table.json`` (one dict per method: ``method``, ``runs``,
        ``mean_progress`` (the walker's distance in mm), ``failures`` (its collisions),
        ``median_decision_ms``, ``relative_time``, ...);
        ``runs``: the per-run records of ``runs.jsonl`` (dicts); ``scenario``, ``seed``;
        ``meta``: ``meta.json``; ``out``: the output directory (``None`` for a temporary one).

    Raises
    ------
    ValueError
        Unknown method, ``runs == 0``, an invalid scenario file (with the file's line and
        field), I/O errors.

    Examples
    --------
    >>> import pds_nmpc
    >>> result = pds_nmpc.compare(runs=1, methods=["det"])
    >>> [(row["method"], row["runs"]) for row in result["rows"]]
    [('det', 1)]
    >>> len(result["runs"])
    1
    """
    if isinstance(methods, str):
        methods = [methods]
    if methods is not None:
        methods = list(methods)
        if not all(isinstance(m, str) for m in methods):
            raise TypeError("methods must be strings such as 'pds', 'det', 'ekf', 'dm'")
    scenario_arg = None if scenario is None else os.fspath(scenario)
    overrides = [f"{key}={json.dumps(value)}" for key, value in (settings or {}).items()]

    def run(directory: Path) -> Dict[str, Any]:
        _compare(scenario_arg, runs, methods, seed, threads, str(directory), plots, resume, progress, overrides)
        return _read_outputs(directory)

    if out is None:
        with tempfile.TemporaryDirectory(prefix="pds_nmpc_compare_") as tmp:
            result = run(Path(tmp))
        result["out"] = None
        return result
    result = run(Path(out))
    result["out"] = str(out)
    return result
