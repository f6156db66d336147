"""The typed structures pds_nmpc returns, and the names it takes as ``Literal`` types.

One module for the runtime classes and the stubs (``__init__.pyi`` re-exports them), so a key
is declared once. The tests compare these keys with what the functions return.
"""

from __future__ import annotations

from typing import Any, Dict, List, Literal, Optional, Tuple, TypedDict

import numpy as np

Planner = Literal["pds", "det", "ekf", "dm", "pomcpow", "pomcpow_2x", "pomcpow_4x"]
"""A planner of :class:`Controller` and :func:`experiment`: the paper's four and the POMCPOW
baseline at one, two and four times its budget."""

Method = Literal["pds", "det", "ekf", "dm"]
"""A method of :func:`compare` (the paper's Table I)."""

Estimator = Literal["auto", "particles", "ekf"]
"""The estimator of a :class:`Controller`."""

PLANNERS: Tuple[Method, ...] = ("pds", "det", "ekf", "dm")
# The Monte-Carlo tree search baseline at one, two and four times its budget.
BASELINES: Tuple[Planner, ...] = ("pomcpow", "pomcpow_2x", "pomcpow_4x")


class ReduceReport(TypedDict):
    """The report of ``reduce(..., return_report=True)``."""

    distance: float
    iterations: int
    evaluations: int
    converged: bool
    time: float
    input_components: int
    count: int
    weights: "np.ndarray[Any, np.dtype[np.float64]]"


class ReferenceRow(TypedDict):
    """Published figures of a method shown beside the measured ones (``CompareRow["reference"]``;
    the paper's Table I on its scenario): progress in the table's unit, failures, relative time."""

    progress: float
    failures: int
    relative_time: float


class PairedDifference(TypedDict):
    """A method against the table's first on the runs both have (``CompareRow["vs_first"]``)."""

    reference: str
    pairs: int
    failure_difference: int
    only_reference_failed: int
    only_this_failed: int
    mcnemar_p: float
    mcnemar_p_holm: Optional[float]
    mean_progress_difference: Optional[float]
    progress_difference_ci: Optional[List[float]]


class CompareRow(TypedDict):
    """One row of ``table.json``: a method's summary over its runs (``None``: not recorded)."""

    method: str
    runs: int
    mean_progress: float
    std_progress: float
    sem_progress: float
    failures: int
    failure_rate_ci: Optional[List[float]]
    mean_steps: float
    mean_cumulative_value: Optional[float]
    mean_decision_ms: float
    median_decision_ms: float
    p95_decision_ms: float
    median_decision_cpu_ms: Optional[float]
    max_decision_ms: float
    p95_decision_cpu_ms: Optional[float]
    max_decision_cpu_ms: Optional[float]
    median_expansions: Optional[float]
    incomplete_decisions: int
    decisions: int
    relative_time: Optional[float]
    reference: Optional[ReferenceRow]
    vs_first: Optional[PairedDifference]


class CompareResult(TypedDict):
    """What ``compare`` returns."""

    scenario: str
    seed: int
    rows: List[CompareRow]
    runs: List[Dict[str, Any]]
    meta: Dict[str, Any]
    out: Optional[str]


class Measure(TypedDict):
    """What a table's progress or failure columns measure (``Table["progress"]``)."""

    key: str
    label: str
    unit: str


class _TableOptional(TypedDict, total=False):
    presentation: Dict[str, Any]


class Table(_TableOptional):
    """``table.json`` of an experiment: its rows and what they measure (``presentation``, the
    titles and reference columns, only when it has some)."""

    scenario: str
    seed: int
    progress: Measure
    failure: Measure
    rows: List[CompareRow]


class ExperimentResult(TypedDict):
    """What ``experiment`` returns: ``rows`` (one per planner, as ``compare``'s), ``runs`` (the
    per-run records of ``runs.jsonl``: the library's fields and those ``record`` returned),
    ``markdown`` (the table), ``table`` (``table.json``), ``meta`` (``meta.json``) and ``out``
    (the output directory, ``None`` in memory)."""

    rows: List[CompareRow]
    runs: List[Dict[str, Any]]
    markdown: str
    table: Table
    meta: Dict[str, Any]
    out: Optional[str]


class DecisionStats(TypedDict):
    """``Decision.stats``: the work of one decision."""

    nodes_expanded: int
    nodes_pruned: int
    leaves_evaluated: int
    propagations: int
    reductions: int


class ExplainedStep(TypedDict):
    """One depth of ``Controller.explain()["plan"]``."""

    depth: int
    input: int
    expected_value: float
    points: "np.ndarray[Any, np.dtype[np.float64]]"
    weights: "np.ndarray[Any, np.dtype[np.float64]]"


class ExplainedBranch(TypedDict):
    """One measurement branch of ``Controller.explain()["branches"][i]["branches"]``."""

    probability: float
    measurement: "np.ndarray[Any, np.dtype[np.float64]]"
    points: "np.ndarray[Any, np.dtype[np.float64]]"
    weights: "np.ndarray[Any, np.dtype[np.float64]]"
    value: float
    input: int


class BranchingDepth(TypedDict):
    """The measurement branches at one branching depth of the plan's path."""

    depth: int
    followed: int
    branches: List[ExplainedBranch]


class Explanation(TypedDict):
    """What ``Controller.explain()`` returns."""

    root_points: "np.ndarray[Any, np.dtype[np.float64]]"
    root_weights: "np.ndarray[Any, np.dtype[np.float64]]"
    root_value: float
    input_values: List[float]
    plan: List[ExplainedStep]
    branches: List[BranchingDepth]


__all__ = [
    "BASELINES",
    "BranchingDepth",
    "CompareResult",
    "CompareRow",
    "DecisionStats",
    "Estimator",
    "ExperimentResult",
    "ExplainedBranch",
    "ExplainedStep",
    "Explanation",
    "Measure",
    "Method",
    "PLANNERS",
    "PairedDifference",
    "Planner",
    "ReduceReport",
    "ReferenceRow",
    "Table",
]
