"""pds_nmpc: deterministic Dirac mixtures from numpy, and the PDS-SNMPC comparison.

The Rust core of the pds-nmpc workspace (crates ``dirac-mixture``, ``dm-reduce`` and
``bench-harness``) as numpy functions:

- :func:`sample_gaussian`, :func:`standard_normal_set`: deterministic (LCD) samples of Gaussians;
- :func:`reduce`: mean-preserving Dirac-mixture reduction (modified Cramér-von Mises distance);
- :func:`distance`: the modified Cramér-von Mises distance between two Dirac mixtures;
- :func:`compare`: the paper's Table I closed-loop comparison on a scenario file;
- :class:`System`, :class:`Controller`, :func:`experiment`: PDS-SNMPC (and the other planners,
  the particle filter, the EKF, the seeded closed-loop experiment) on a system written as numpy
  callables (crates ``estimators``, ``nmpc-tree``).

Arrays are float64 of shape ``(count, dim)`` with ``dim`` in 1..=6, in any memory layout;
lists are converted with ``numpy.asarray``. The GIL is released while Rust computes. Results are
bit for bit those of the ``pds-bench dm`` command-line tools on the same inputs. Errors follow
Python's conventions: ``ValueError`` for bad values (with the Rust library's message, naming the
Python argument), ``TypeError`` for wrong types, ``FileNotFoundError`` and the other ``OSError``
subclasses for files, ``KeyboardInterrupt`` on Ctrl-C during a long call. See ``docs/python.md``.

>>> import numpy as np, pds_nmpc
>>> x = np.random.default_rng(1).normal(size=(250, 3))
>>> pds_nmpc.reduce(x, 20).shape
(20, 3)
"""

from __future__ import annotations

import json
import math
import numbers
import os
import tempfile
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, SupportsIndex, Tuple, Union

import numpy as np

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
from ._controller import Controller, Decision, System, experiment
from ._types import (
    BASELINES,
    PLANNERS,
    BranchingDepth,
    CompareResult,
    CompareRow,
    DecisionStats,
    Estimator,
    ExperimentResult,
    ExplainedBranch,
    ExplainedStep,
    Explanation,
    Measure,
    Method,
    PairedDifference,
    Planner,
    ReduceReport,
    ReferenceRow,
    Table,
)

__all__ = [
    "BASELINES",
    "BranchingDepth",
    "CompareResult",
    "CompareRow",
    "Controller",
    "DEFAULT_SCENARIO_TOML",
    "Decision",
    "DecisionStats",
    "Estimator",
    "ExperimentResult",
    "ExplainedBranch",
    "ExplainedStep",
    "Explanation",
    "MAX_DIM",
    "Measure",
    "Method",
    "PLANNERS",
    "PairedDifference",
    "Planner",
    "ReduceReport",
    "ReferenceRow",
    "System",
    "Table",
    "__version__",
    "compare",
    "distance",
    "experiment",
    "reduce",
    "sample_gaussian",
    "standard_normal_set",
]

METHODS: Tuple[Method, ...] = PLANNERS


def _toml_value(value: Any, where: str) -> str:
    """``value`` as a TOML value (what the scenario file would hold), for ``settings``."""
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        value = value.tolist()  # numpy scalars and arrays
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        x = float(value)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(value, Mapping):
        items = []
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: keys must be strings, got {type(k).__name__}")
            items.append(f"{json.dumps(k)} = {_toml_value(v, f'{where}[{k!r}]')}")
        return "{" + ", ".join(items) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v, f"{where}[{i}]") for i, v in enumerate(value)) + "]"
    raise TypeError(
        f"{where}: a setting is a bool, number, string, list or mapping (as in the scenario file), "
        f"got {type(value).__name__}"
    )


def _settings_pairs(settings: Optional[Mapping[str, Any]]) -> List[Tuple[str, str]]:
    if settings is None:
        return []
    if not isinstance(settings, Mapping):
        raise TypeError(f"settings must be a mapping of dotted scenario keys to values, got {type(settings).__name__}")
    pairs = []
    for key, value in settings.items():
        if not isinstance(key, str):
            raise TypeError(f"settings keys must be dotted scenario keys (str), got {type(key).__name__}")
        pairs.append((key, _toml_value(value, f"settings[{key!r}]")))
    return pairs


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


def _fspath(value: Any, name: str) -> str:
    """A ``str`` or ``os.PathLike`` argument as a ``str``."""
    if isinstance(value, (str, os.PathLike)):
        path = os.fspath(value)
        return path if isinstance(path, str) else os.fsdecode(path)
    raise TypeError(f"{name} must be a path (str or os.PathLike), got {type(value).__name__}")


def compare(
    scenario: Union[str, "os.PathLike[str]", None] = None,
    runs: Optional[SupportsIndex] = None,
    methods: Union[Method, Iterable[Method], None] = None,
    seed: Optional[SupportsIndex] = None,
    threads: Optional[SupportsIndex] = None,
    out: Union[str, "os.PathLike[str]", None] = None,
    *,
    plots: bool = False,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
    settings: Optional[Mapping[str, Any]] = None,
) -> CompareResult:
    """Runs the paper's Table I comparison: closed-loop Monte-Carlo runs of the controllers.

    The same computation as ``pds-bench compare`` (``bench_harness::compare::run_compare``):
    ``runs`` runs per method on the scenario file, each run seeded from ``(seed, method, run)``
    so the records do not depend on ``threads``. The GIL is released while it runs; Ctrl-C
    raises ``KeyboardInterrupt`` within a second, and the runs finished before stay in
    ``out/runs.jsonl``, so the same call with ``resume=True`` goes on from there.

    Parameters
    ----------
    scenario : path, optional
        Scenario TOML file; ``None``: the default map ``scenarios/paper-fig2.toml`` (compiled
        into the package and written into ``out`` as ``paper-fig2.toml``; a different file of
        that name there raises ``ValueError`` instead of being overwritten).
    runs : int, optional
        Runs per method (any integer, e.g. ``numpy.int64``); ``None``: the command line's
        default (100).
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
    overwrite : bool
        Replace the runs already in ``out/runs.jsonl``. With neither ``resume`` nor
        ``overwrite``, an ``out`` that holds runs is refused (``ValueError``), so finished runs
        are never lost by accident.
    progress : bool
        Print progress lines on standard error.
    settings : mapping, optional
        Any key of the scenario file by its dotted name, e.g.
        ``{"controllers.pds.schedule": [25, 14, 8, 4, 1, 1, 1], "particles": 300}``: the same
        keys as ``pds-bench compare --set KEY=VALUE``, read and checked exactly as in the file
        (docs/scenarios.md). Values are what the file would hold: bools, numbers, strings, lists
        and mappings (numpy scalars and arrays too). An unknown key raises ``ValueError``
        listing the valid ones.

    Returns
    -------
    CompareResult
        A dict: ``rows``: the rows of ``table.json`` (``CompareRow``, one per method:
        ``method``, ``runs``, ``mean_progress`` (the walker's distance in mm), ``failures``
        (its collisions), ``median_decision_ms``, ``relative_time``, ``vs_first``, ...);
        ``runs``: the per-run records of ``runs.jsonl`` (dicts); ``scenario``, ``seed``;
        ``meta``: ``meta.json``; ``out``: the output directory (``None`` for a temporary one).

    Raises
    ------
    ValueError
        Unknown method, ``runs == 0``, an invalid scenario file (with the file's line and
        field), an invalid ``settings`` entry (named as ``settings['KEY']``), ``resume=True`` on
        an output directory of another configuration.
    TypeError
        A path that is not ``str`` / ``os.PathLike``, a count that is not an integer,
        ``settings`` that is not a mapping or holds a value a scenario file cannot.
    OSError
        A file that cannot be read or written, as its subclass: ``FileNotFoundError`` for a
        missing scenario file, ``IsADirectoryError``, ``NotADirectoryError``,
        ``FileExistsError`` (``out`` is a file), ``PermissionError``, with ``errno`` and
        ``filename`` (the path).
    RuntimeError
        A run that failed inside the controller (the message names method and run).
    KeyboardInterrupt
        Ctrl-C.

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
        try:
            methods = list(methods)
        except TypeError:
            raise TypeError(f"methods must be a string or an iterable of strings, got {type(methods).__name__}") from None
        if not all(isinstance(m, str) for m in methods):
            raise TypeError("methods must be strings such as 'pds', 'det', 'ekf', 'dm'")
    for name, flag in (("plots", plots), ("resume", resume), ("overwrite", overwrite), ("progress", progress)):
        if not isinstance(flag, (bool, np.bool_)):
            raise TypeError(f"{name} must be a bool, got {type(flag).__name__}")
    scenario_path = None if scenario is None else _fspath(scenario, "scenario")
    out_path = None if out is None else _fspath(out, "out")
    overrides = _settings_pairs(settings)

    def run(directory: str) -> Dict[str, Any]:
        _compare(
            scenario_path, runs, methods, seed, threads, directory, bool(plots), bool(resume), bool(progress), overrides,
            bool(overwrite),
        )
        return _read_outputs(Path(directory))

    if out_path is None:
        with tempfile.TemporaryDirectory(prefix="pds_nmpc_compare_") as tmp:
            result = run(tmp)
        result["out"] = None
    else:
        result = run(out_path)
        result["out"] = out_path
    return CompareResult(
        scenario=result["scenario"], seed=result["seed"], rows=result["rows"], runs=result["runs"],
        meta=result["meta"], out=result["out"],
    )
