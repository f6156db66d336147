"""PDS-SNMPC on a system written in numpy: :class:`System`, :class:`Controller`, :func:`experiment`.

The model, sensor and value function are Python callables over whole arrays: a tree node of
the search costs one call per input (all Diracs of its belief at once), a particle-filter step
one call for all particles. The planners, the estimators and the experiment are the Rust
library's (``nmpc_tree``, ``estimators``, ``bench_harness``), with the settings names of the
scenario files' ``[controllers]`` table.
"""

from __future__ import annotations

import hashlib
import json
import math
import operator
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, SupportsIndex, Tuple, Union

import numpy as np

from . import _native
from ._code import code_digests
from ._types import (
    BASELINES,
    PLANNERS,
    DecisionStats,
    Estimator,
    ExperimentResult,
    BranchingDepth,
    ExplainedBranch,
    ExplainedStep,
    Explanation,
    Planner,
)

_METHODS: Tuple[Planner, ...] = PLANNERS + BASELINES
_METHOD_LIST = ", ".join(repr(m) for m in _METHODS)

# The order `_System` takes the callables in (pysystem.rs's `CALLBACKS`).
_CALLBACK_ORDER = tuple(_native.CALLBACKS)


def _index(value: Any, name: str, minimum: int = 0) -> int:
    if isinstance(value, bool):
        raise TypeError(f"{name} must be an integer, got bool")
    try:
        i = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}") from None
    if i < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {i}")
    return i


def _seed(value: Any, name: str = "seed") -> int:
    i = _index(value, name)
    if i >= 2**64:
        raise ValueError(f"{name} must be below 2**64, got {i}")
    return i


def _array(value: Any, name: str) -> np.ndarray:
    if value is None:
        raise TypeError(f"{name} must be an array, got None")
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise type(e)(f"{name}: {e}") from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains non-finite values")
    return a


def _covariance(value: Any, name: str, dim: int, definite: bool) -> np.ndarray:
    """A (dim, dim) covariance from (dim, dim) or (dim,) variances, checked."""
    a = _array(value, name)
    if a.shape == (dim,):
        a = np.diag(a)
    elif a.shape != (dim, dim):
        raise ValueError(f"{name} must have shape ({dim}, {dim}) or ({dim},) (variances), got shape {a.shape}")
    if not np.array_equal(a, a.T):
        raise ValueError(f"{name} is not symmetric")
    eigenvalues = np.linalg.eigvalsh(a)
    if definite and eigenvalues.min() <= 0:
        raise ValueError(f"{name} is not positive definite (smallest eigenvalue {eigenvalues.min():.6g})")
    if eigenvalues.min() < -1e-12 * max(1.0, eigenvalues.max()):
        raise ValueError(f"{name} is not positive semi-definite (smallest eigenvalue {eigenvalues.min():.6g})")
    return a


def _implied_dimension(a: np.ndarray, name: str, mean_dim: int) -> int:
    """The state dimension a covariance argument implies: ``d`` of ``(d, d)`` or ``(d,)``
    (a shape of neither form is refused, expecting ``initial_mean``'s dimension)."""
    if a.ndim == 1 or (a.ndim == 2 and a.shape[0] == a.shape[1]):
        return int(a.shape[0])
    d = mean_dim
    raise ValueError(f"{name} must have shape ({d}, {d}) or ({d},) (variances), got shape {a.shape}")


def _entries(n: int) -> str:
    return "1 entry" if n == 1 else f"{n} entries"


def _state_dimension(mean: np.ndarray, cov: np.ndarray, q: np.ndarray) -> int:
    """The state dimension that ``initial_mean``, ``initial_cov`` and ``process_noise`` agree on;
    a ``ValueError`` naming the one that disagrees with the other two (or all three)."""
    sizes = {
        "initial_mean": (int(mean.shape[0]), _entries(int(mean.shape[0]))),
        "initial_cov": (_implied_dimension(cov, "initial_cov", mean.shape[0]), f"shape {cov.shape}"),
        "process_noise": (_implied_dimension(q, "process_noise", mean.shape[0]), f"shape {q.shape}"),
    }
    dims = {d for d, _ in sizes.values()}
    if len(dims) == 1:
        return dims.pop()
    if len(dims) == 3:
        listed = ", ".join(f"{name} has {what}" for name, (_, what) in sizes.items())
        raise ValueError(f"initial_mean, initial_cov and process_noise disagree on the state dimension: {listed}")
    for name, (d, what) in sizes.items():
        others = [(n, dd, w) for n, (dd, w) in sizes.items() if n != name]
        if others[0][1] == others[1][1] != d:
            agreed = others[0][1]
            # The expected form of the odd one out, in the words of its own argument.
            want = _entries(agreed) if name == "initial_mean" else f"shape ({agreed}, {agreed}) or ({agreed},)"
            raise ValueError(
                f"{name} has {what}, but {others[0][0]} ({others[0][2]}) and {others[1][0]} ({others[1][2]}) "
                f"are of a {agreed}-D state: {name} must have {want}"
            )
    raise AssertionError("unreachable")  # two distinct sizes among three: one is the odd one out


def _measurement_outputs(measurement: Callable[..., Any], mean: np.ndarray) -> int:
    """The number of outputs of the sensor: ``measurement`` called once on the initial mean."""
    probe = mean.reshape(1, -1).copy()
    z = measurement(probe)
    expected = "a float64 array of shape (1, m)"
    if not isinstance(z, np.ndarray):
        raise ValueError(f"measurement returned a {type(z).__name__} for initial_mean[None, :]; expected {expected}")
    if z.dtype != np.float64 or z.ndim != 2 or z.shape[0] != 1 or z.shape[1] == 0:
        raise ValueError(
            f"measurement returned an array of dtype {z.dtype} and shape {z.shape} for initial_mean[None, :]; "
            f"expected {expected}"
        )
    if not np.all(np.isfinite(z)):
        raise ValueError("measurement returned a non-finite value at initial_mean; values must be finite")
    return int(z.shape[1])


def _particles(points: Any, weights: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``initial_particles`` (n, dim) and ``initial_weights`` (n,) (uniform when None), checked,
    with their weighted mean and covariance."""
    x = _array(points, "initial_particles")
    if x.ndim != 2 or x.shape[0] == 0 or x.shape[1] == 0:
        raise ValueError(f"initial_particles must be a non-empty array of shape (n, dim), got shape {x.shape}")
    n = x.shape[0]
    w = np.full(n, 1.0 / n) if weights is None else _array(weights, "initial_weights")
    if w.shape != (n,):
        raise ValueError(f"initial_weights must have shape ({n},) (one per particle), got shape {w.shape}")
    if np.any(w < 0) or not w.sum() > 0:
        raise ValueError("initial_weights must be >= 0 with a positive sum")
    w = w / w.sum()
    mean = w @ x
    d = x - mean
    cov = (d * w[:, None]).T @ d
    return x, w, mean, 0.5 * (cov + cov.T)


def _callable(value: Any, name: str, required: bool) -> Optional[Callable[..., Any]]:
    if value is None:
        if required:
            raise TypeError(f"{name} must be a callable, got None")
        return None
    if not callable(value):
        raise TypeError(f"{name} must be a callable, got {type(value).__name__}")
    f: Callable[..., Any] = value
    return f


def _bound(value: Any, name: str) -> List[float]:
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        values = [float(value)]
    else:
        if isinstance(value, (str, bytes)):
            raise TypeError(f"{name} must be a number or a sequence of numbers (one per depth), got {type(value).__name__}")
        try:
            values = [float(v) for v in value]
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be a number or a sequence of numbers (one per depth)") from None
        if not values:
            raise ValueError(f"{name} must not be empty")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name} must be finite")
    return values


class System:
    """A system for :class:`Controller` and :func:`experiment`, written as numpy callables.

    The planners' model is ``x' = transition(x, u) + w`` with ``w ~ N(0, process_noise)``, the
    sensor ``z = measurement(x) + v`` with ``v ~ N(0, measurement_noise)``; the search maximises
    ``E{terminal_value(x_H) + sum_i value(x_i, u_i, i)}`` (the Rust ``ValueFunction``
    convention: ``value`` at the state before input ``u`` at depth ``i``).

    Every callable works on whole arrays of float64 states, shape ``(n, dim)``, and must return
    float64 arrays of the documented shape with finite values (a ``ValueError`` naming the
    callable otherwise; an exception it raises propagates as it is, with its traceback). The
    input ``u`` is one of ``inputs`` as a read-only 1-D float64 array.

    Parameters
    ----------
    transition : callable ``(points (n, dim), u) -> (n, dim)``
        The noise-free motion ``f(x, u)``.
    process_noise : array_like, ``(dim, dim)`` or ``(dim,)`` variances
        Covariance of the additive process noise (positive semi-definite).
    measurement : callable ``(points (n, dim)) -> (n, m)``
        The measurement function ``h(x)``. The constructor calls it once, on
        ``initial_mean[None, :]``, to learn the sensor's output count ``m`` (it must return a
        finite float64 array of shape ``(1, m)``).
    measurement_noise : array_like, ``(m, m)`` or ``(m,)`` variances
        Covariance of the additive measurement noise (positive definite), of the size of the
        sensor's output.
    value : callable ``(points (n, dim), u, depth: int) -> (n,)``
        The stage value (a reward; costs are negative).
    terminal_value : callable ``(points (n, dim)) -> (n,)``
        The value of the state after the horizon's last input.
    inputs : sequence of array_like
        The finite input set (each a 1-D array; all of the same length).
    initial_mean, initial_cov : array_like, optional
        The estimators' initial Gaussian belief (``(dim,)`` and ``(dim, dim)`` or ``(dim,)``).
        ``initial_mean``, ``initial_cov`` and ``process_noise`` must agree on ``dim`` (1..=6).
        Required unless ``initial_particles`` is given.
    initial_particles : array_like ``(n, dim)``, optional
        A weighted set of states instead of the Gaussian (uniform, multi-modal, ...): the particle
        filter starts from draws of it, the truth's start is one of it (drawn by weight), the EKF
        starts at its mean and covariance. Not together with ``initial_mean``/``initial_cov``.
    initial_weights : array_like ``(n,)``, optional
        The weights of ``initial_particles`` (>= 0, a positive sum; uniform when omitted).
    stage_bound : float or sequence of float
        An upper bound of ``value`` over all states and inputs (one, or one per depth, the last
        repeating beyond the list): branch and bound prunes with it, and an expected value
        above it makes the decision raise ``ValueError`` naming ``stage_bound``.
    terminal_bound : float
        An upper bound of ``terminal_value`` (a value above it: ``ValueError`` naming
        ``terminal_bound``).
    state_only : bool
        ``value`` ignores ``u``: then the search calls it once per node instead of once per
        input (with the first input).
    residual : callable ``(z (m,), predicted (n, m)) -> (n, m)``, optional
        The innovation ``z - h(x)`` (default: the plain difference); e.g. wrap bearings.
    transition_jacobian : callable ``(x (dim,), u) -> (dim, dim)``, optional
        ``d f / d x`` for the EKF and the EKF planner; default: central differences with the
        Rust models' step ``cbrt(eps) * max(|x_j|, 1)``, all ``2 dim`` states in one call of
        ``transition``.
    measurement_jacobian : callable ``(x (dim,)) -> (m, dim)``, optional
        ``d h / d x`` for the EKF; default: central differences as above.
    measurement_std : callable ``(points (n, dim)) -> (n, m)``, optional
        Measurement noise that depends on the state: independent normals with these (positive)
        standard deviations at each state. The particle filter weighs each particle with its own
        noise, the EKF updates with the noise at its mean, the truth and the POMCPOW baseline
        draw from the noise at the state measured; ``measurement_noise`` stays the
        representative noise (it sizes the planners' measurement branches).
    is_terminal : callable ``(points (n, dim)) -> bool (n,)``, optional
        Absorbing states (an input that ends the episode: a stop, a goal reached): the model must
        keep such a state where it is and ``value``/``terminal_value`` must be 0 there; the
        searches then stop expanding a belief that is terminal throughout, and POMCPOW ends its
        simulations there.
    value_to_go_estimate : callable ``(points (n, dim), depth: int) -> (n,)``, optional
        An estimate of the value still to come from each state at ``depth`` (discounted as
        ``value`` is), e.g. the value of the problem with the state known: the POMCPOW
        baseline's leaf estimate with ``settings={"pomcpow.rollout": "value"}``, and the tree
        searches' with ``settings={"pds.leaf": "estimate"}`` (``det``, ``ekf``, ``dm`` the same),
        which needs ``estimate_bound``.
    belief_value_to_go_estimate : callable ``(points (n, dim), weights (n,), depth: int) -> float``, optional
        An estimate of the value still to come from a whole belief at ``depth`` (its states and
        their weights, summing to 1, none terminal), discounted as ``value`` is: unlike the mean
        of ``value_to_go_estimate`` over the states, it can charge for what the belief does not
        know (e.g. the best of a few simple policies acting on the belief as it is). The tree
        searches' leaf with ``settings={"pds.leaf": "belief"}`` (which needs
        ``value_to_go_estimate`` and ``estimate_bound`` too; without this callable that leaf is
        the ``estimate`` leaf); it must stay within ``estimate_bound``.
    estimate_bound : float or sequence of float, optional
        An upper bound of ``value_to_go_estimate`` over all states (one, or one per depth, the
        last repeating beyond the list): a search with the leaf ``estimate`` prunes with it at
        its horizon and refuses to run without it; an expected estimate above it makes the
        decision raise ``ValueError`` naming ``estimate_bound``.
    measures_start : bool
        ``True`` (default): the experiment measures the true start before the first decision;
        ``False``: the POMDP order, act first, then measure the state reached.
    name : str
        The system's name (tables, ``meta.json``).

    Raises
    ------
    TypeError
        A required callable missing or not callable, an array argument that is not numeric,
        a flag or name of the wrong type.
    ValueError
        Shapes that disagree (``initial_mean``, ``initial_cov`` and ``process_noise`` on the
        state dimension, ``measurement_noise`` with the sensor's output count, the ``inputs``
        with each other), non-finite values, a covariance that is not symmetric positive
        (semi-)definite, a ``measurement`` that does not return a float64 array of shape
        ``(1, m)`` for the initial mean.
    Exception
        What ``measurement`` raises when called on the initial mean, as it is.

    Examples
    --------
    >>> import numpy as np, pds_nmpc
    >>> walk = pds_nmpc.System(
    ...     transition=lambda x, u: x + u,
    ...     process_noise=[1e-4],
    ...     measurement=lambda x: x.copy(),
    ...     measurement_noise=[1e-2],
    ...     value=lambda x, u, depth: -np.abs(x[:, 0] - 1.0),
    ...     terminal_value=lambda x: -np.abs(x[:, 0] - 1.0),
    ...     inputs=[[-0.1], [0.0], [0.1]],
    ...     initial_mean=[0.0], initial_cov=[1e-2],
    ...     stage_bound=0.0, terminal_bound=0.0, state_only=True,
    ... )
    >>> walk.dim, walk.measurement_dim, len(walk.inputs)
    (1, 1, 3)
    """

    def __init__(
        self,
        *,
        transition: Callable[[np.ndarray, np.ndarray], np.ndarray],
        process_noise: Any,
        measurement: Callable[[np.ndarray], np.ndarray],
        measurement_noise: Any,
        value: Callable[[np.ndarray, np.ndarray, int], np.ndarray],
        terminal_value: Callable[[np.ndarray], np.ndarray],
        inputs: Sequence[Any],
        initial_mean: Any = None,
        initial_cov: Any = None,
        stage_bound: Union[float, Sequence[float]] = 0.0,
        terminal_bound: float = 0.0,
        state_only: bool = False,
        residual: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None,
        transition_jacobian: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None,
        measurement_jacobian: Optional[Callable[[np.ndarray], np.ndarray]] = None,
        measurement_std: Optional[Callable[[np.ndarray], np.ndarray]] = None,
        is_terminal: Optional[Callable[[np.ndarray], np.ndarray]] = None,
        value_to_go_estimate: Optional[Callable[[np.ndarray, int], np.ndarray]] = None,
        belief_value_to_go_estimate: Optional[Callable[[np.ndarray, np.ndarray, int], float]] = None,
        estimate_bound: Union[None, float, Sequence[float]] = None,
        initial_particles: Any = None,
        initial_weights: Any = None,
        measures_start: bool = True,
        name: str = "python-system",
    ) -> None:
        functions = {
            "transition": _callable(transition, "transition", True),
            "transition_jacobian": _callable(transition_jacobian, "transition_jacobian", False),
            "measurement": _callable(measurement, "measurement", True),
            "measurement_jacobian": _callable(measurement_jacobian, "measurement_jacobian", False),
            "residual": _callable(residual, "residual", False),
            "value": _callable(value, "value", True),
            "terminal_value": _callable(terminal_value, "terminal_value", True),
            "measurement_std": _callable(measurement_std, "measurement_std", False),
            "is_terminal": _callable(is_terminal, "is_terminal", False),
            "value_to_go_estimate": _callable(value_to_go_estimate, "value_to_go_estimate", False),
            "belief_value_to_go_estimate": _callable(
                belief_value_to_go_estimate, "belief_value_to_go_estimate", False
            ),
        }
        if not isinstance(measures_start, (bool, np.bool_)):
            raise TypeError(f"measures_start must be a bool, got {type(measures_start).__name__}")
        particles: Optional[Tuple[np.ndarray, np.ndarray]] = None
        if initial_particles is not None:
            if initial_mean is not None or initial_cov is not None:
                raise ValueError("give initial_mean and initial_cov, or initial_particles, not both")
            points, weights, initial_mean, initial_cov = _particles(initial_particles, initial_weights)
            particles = (points, weights)
        elif initial_weights is not None:
            raise ValueError("initial_weights belongs to initial_particles, which is not given")
        elif initial_mean is None or initial_cov is None:
            missing = "initial_mean" if initial_mean is None else "initial_cov"
            raise TypeError(f"{missing} must be an array (or give initial_particles instead), got None")
        mean = _array(initial_mean, "initial_mean")
        if mean.ndim != 1:
            raise ValueError(f"initial_mean must be a 1-D array, got shape {mean.shape}")
        cov_in = _array(initial_cov, "initial_cov")
        q_in = _array(process_noise, "process_noise")
        dim = _state_dimension(mean, cov_in, q_in)
        if not 1 <= dim <= _native.MAX_STATE_DIM:
            raise ValueError(f"the state dimension (len(initial_mean)) is {dim}; supported dimensions are 1..={_native.MAX_STATE_DIM}")
        cov = _covariance(cov_in, "initial_cov", dim, definite=False)
        q = _covariance(q_in, "process_noise", dim, definite=False)
        r_in = _array(measurement_noise, "measurement_noise")
        if r_in.ndim not in (1, 2) or r_in.shape[0] == 0:
            raise ValueError(f"measurement_noise must have shape (m, m) or (m,) (variances), got shape {r_in.shape}")
        m = r_in.shape[0]
        r = _covariance(r_in, "measurement_noise", m, definite=True)
        assert functions["measurement"] is not None  # required above
        outputs = _measurement_outputs(functions["measurement"], mean)
        if outputs != m:
            given = f"shape {r_in.shape}" if r_in.ndim == 2 else f"{_entries(m)} (variances)"
            returns = "1 output" if outputs == 1 else f"{outputs} outputs"
            raise ValueError(
                f"measurement_noise has {given}, but measurement returns {returns} "
                f"(measurement(initial_mean[None, :]) has shape (1, {outputs})): measurement_noise must have "
                f"shape ({outputs}, {outputs}) or ({outputs},)"
            )
        if isinstance(inputs, (str, bytes)) or inputs is None:
            raise TypeError("inputs must be a sequence of 1-D arrays")
        arrays: List[np.ndarray] = []
        for i, u in enumerate(inputs):
            a = _array(u, f"inputs[{i}]")
            if a.ndim != 1:
                raise ValueError(f"inputs[{i}] must be a 1-D array, got shape {a.shape}")
            if arrays and a.shape != arrays[0].shape:
                raise ValueError(f"inputs[{i}] has shape {a.shape}, inputs[0] has shape {arrays[0].shape}")
            a = a.copy()
            a.setflags(write=False)
            arrays.append(a)
        if not arrays:
            raise ValueError("inputs must not be empty")
        if not isinstance(state_only, (bool, np.bool_)):
            raise TypeError(f"state_only must be a bool, got {type(state_only).__name__}")
        if not isinstance(name, str):
            raise TypeError(f"name must be a str, got {type(name).__name__}")
        stage = _bound(stage_bound, "stage_bound")
        terminal = _bound(terminal_bound, "terminal_bound")
        if len(terminal) != 1:
            raise TypeError("terminal_bound must be a number")
        estimate = None if estimate_bound is None else _bound(estimate_bound, "estimate_bound")
        if estimate is not None and functions["value_to_go_estimate"] is None:
            raise ValueError("estimate_bound bounds value_to_go_estimate, which is not given")
        if functions["belief_value_to_go_estimate"] is not None and functions["value_to_go_estimate"] is None:
            raise ValueError(
                "belief_value_to_go_estimate needs value_to_go_estimate (and estimate_bound) as well: "
                "the leaf \"belief\" is bounded by estimate_bound"
            )
        diagonal = bool(np.array_equal(r, np.diag(np.diag(r))))
        noise = np.sqrt(np.diag(r)) if diagonal else r
        definition = json.dumps(
            {
                "dim": dim,
                "callables": {k: getattr(f, "__qualname__", repr(f)) for k, f in functions.items() if f is not None},
                "process_noise": q.tolist(),
                "measurement_noise": r.tolist(),
                "inputs": [a.tolist() for a in arrays],
                "initial_mean": mean.tolist(),
                "initial_cov": cov.tolist(),
                "initial_particles": None
                if particles is None
                else hashlib.sha256(particles[0].tobytes() + particles[1].tobytes()).hexdigest(),
                "measures_start": bool(measures_start),
                "bounds": [stage, terminal[0]],
                "state_only": bool(state_only),
                # Only when given, so the fingerprints of systems without it stay as they were.
                **({} if estimate is None else {"estimate_bound": estimate}),
            },
            sort_keys=True,
        )
        self.dim: int = dim
        self.measurement_dim: int = m
        self.inputs: List[np.ndarray] = arrays
        self.name: str = name
        self._functions: Dict[str, Optional[Callable[..., Any]]] = functions
        self.process_noise: np.ndarray = q
        self.measurement_noise: np.ndarray = r
        self.initial_mean: np.ndarray = mean
        self.initial_cov: np.ndarray = cov
        self.initial_particles: Optional[np.ndarray] = None if particles is None else particles[0]
        self.initial_weights: Optional[np.ndarray] = None if particles is None else particles[1]
        self.measures_start: bool = bool(measures_start)
        self._native = _native._System(
            dim,
            m,
            [functions[k] for k in _CALLBACK_ORDER],
            [(a, a.tolist()) for a in arrays],
            q.ravel().tolist(),
            np.ravel(noise).tolist(),
            not diagonal,
            mean.tolist(),
            cov.ravel().tolist(),
            None if particles is None else (particles[0].ravel().tolist(), particles[1].tolist()),
            stage,
            terminal[0],
            estimate,
            bool(state_only),
            bool(measures_start),
            definition,
        )

    def callback_stats(self) -> Dict[str, Tuple[int, float]]:
        """Calls and seconds spent in each callable since the system was built."""
        return {name: (calls, seconds) for name, calls, seconds in self._native.callback_stats()}

    def __repr__(self) -> str:
        return f"System(name={self.name!r}, dim={self.dim}, measurement_dim={self.measurement_dim}, inputs={len(self.inputs)})"


@dataclass(frozen=True)
class Decision:
    """What :meth:`Controller.decide` chose, and why.

    Attributes
    ----------
    index : int
        Index of the chosen input in ``system.inputs``.
    input : numpy.ndarray
        The chosen input (the first of the plan).
    plan : list of int
        The best input sequence, as indices.
    value : float
        Its expected value under the planner's prediction.
    complete : bool
        Whether the search ran to the end (False: an anytime budget stopped it).
    time : float
        Wall-clock seconds of the decision.
    stats : DecisionStats
        ``nodes_expanded``, ``nodes_pruned``, ``leaves_evaluated``, ``propagations``,
        ``reductions``.
    """

    index: int
    input: np.ndarray
    plan: List[int]
    value: float
    complete: bool
    time: float
    stats: DecisionStats


def _settings_json(settings: Optional[Mapping[str, Any]]) -> str:
    """A ``[controllers]`` table as JSON: nested dicts, or dotted keys (``"pds.schedule"``)."""
    if settings is None:
        return "{}"
    if not isinstance(settings, Mapping):
        raise TypeError(f"settings must be a mapping, got {type(settings).__name__}")
    tree: Dict[str, Any] = {}
    for key, value in settings.items():
        if not isinstance(key, str):
            raise TypeError(f"settings keys must be strings, got {type(key).__name__}")
        parts = key.split(".")
        node = tree
        for p in parts[:-1]:
            child = node.setdefault(p, {})
            if not isinstance(child, dict):
                raise ValueError(f"settings: {key!r} conflicts with {p!r}")
            node = child
        if isinstance(value, Mapping):
            node.setdefault(parts[-1], {}).update(value)
        else:
            node[parts[-1]] = value.tolist() if isinstance(value, np.ndarray) else value
    try:
        return json.dumps(tree, default=lambda o: o.item() if isinstance(o, np.generic) else str(o))
    except (TypeError, ValueError) as e:
        raise ValueError(f"settings: {e}") from None


class Controller:
    """The closed loop of stochastic NMPC on a :class:`System`: an estimator and a planner.

    The same as the Rust ``nmpc_tree::Controller``: ``observe(z)`` updates the estimator,
    ``decide()`` searches the input tree from its belief, ``apply(u)`` predicts the estimator
    with the applied input; ``step(z)`` does all three.

    Parameters
    ----------
    system : System
    planner : {"pds", "det", "ekf", "dm", "pomcpow", "pomcpow_2x", "pomcpow_4x"}
        PDS-SNMPC, deterministic NMPC on the estimate, EKF-NMPC, constant-DM NMPC, or the
        POMCPOW baseline (Monte-Carlo tree search simulating the system's measurement, with
        ``pomcpow.iterations`` per decision, times 2 or 4; ``max_expansions`` replaces that
        count). ``pomcpow.cpu_budget`` is for :func:`experiment`, which calibrates it.
        (The type ``pds_nmpc.Planner``.)
    settings : mapping, optional
        The scenario files' ``[controllers]`` table, nested or with dotted keys, e.g.
        ``{"pds.schedule": [15, 10, 6, 1, 1, 1], "noise_components": 5}`` (docs/scenarios.md);
        unset keys keep the paper's values. An unknown key raises ``ValueError`` naming the
        valid ones. ``pds.schedule`` is the number of Diracs at each depth; its length is the
        horizon. It is accepted when it is non-empty, every entry is an integer >= 1 (at most
        10000), it never increases (a reduction cannot add Diracs), it is at most 64 long and
        ``len(inputs) ** len(schedule)`` is at most 10**8 (the search tree's leaves);
        otherwise ``ValueError`` naming ``settings["pds.schedule"]``. It need not reach 1: ``[15, 10, 6, 4, 3, 3, 3, 3]``
        keeps a mixture of three Diracs to the end (a 1 makes the tail deterministic and
        cheaper).
    particles : int
        Particle-filter size (the estimator of every planner but ``"ekf"``).
    estimator : {"auto", "particles", "ekf"}
        ``"auto"``: the EKF for ``planner="ekf"``, else the particle filter.
    seed : int
        The planner stream's seed (particle sampling and resampling, Monte-Carlo samples).
    max_expansions : int, optional
        Anytime budget: node expansions per decision.
    deadline_ms : float, optional
        Anytime budget: wall-clock milliseconds per decision.

    Raises
    ------
    TypeError
        Arguments of the wrong type (``system`` not a :class:`System`, a count that is not an
        integer, ``settings`` that is not a mapping).
    ValueError
        An unknown planner or estimator, an invalid or unknown ``settings`` entry (named as
        ``settings["KEY"]``), counts out of range. The methods raise ``ValueError`` for a
        measurement or input of the wrong shape, a callable returning the wrong shape, dtype
        or non-finite values (named), and an expected value above ``stage_bound`` or
        ``terminal_bound`` (named); what a callable raises propagates as it is.

    Examples
    --------
    >>> import numpy as np, pds_nmpc
    >>> walk = pds_nmpc.System(
    ...     transition=lambda x, u: x + u, process_noise=[1e-4],
    ...     measurement=lambda x: x.copy(), measurement_noise=[1e-2],
    ...     value=lambda x, u, depth: -np.abs(x[:, 0] - 1.0),
    ...     terminal_value=lambda x: -np.abs(x[:, 0] - 1.0),
    ...     inputs=[[-0.1], [0.0], [0.1]], initial_mean=[0.0], initial_cov=[1e-2],
    ...     stage_bound=0.0, terminal_bound=0.0, state_only=True)
    >>> c = pds_nmpc.Controller(walk, "pds", {"pds.schedule": [10, 5, 1, 1]}, particles=200, seed=3)
    >>> d = c.step([0.0])
    >>> d.index, d.plan[:2], d.complete
    (2, [2, 2], True)
    """

    def __init__(
        self,
        system: System,
        planner: Planner = "pds",
        settings: Optional[Mapping[str, Any]] = None,
        *,
        particles: SupportsIndex = 500,
        estimator: Estimator = "auto",
        seed: SupportsIndex = 0,
        max_expansions: Optional[SupportsIndex] = None,
        deadline_ms: Optional[float] = None,
    ) -> None:
        if not isinstance(system, System):
            raise TypeError(f"system must be a pds_nmpc.System, got {type(system).__name__}")
        if not isinstance(planner, str):
            raise TypeError(f"planner must be a str, got {type(planner).__name__}")
        if planner not in _METHODS:
            raise ValueError(f"planner must be one of {_METHOD_LIST}, got {planner!r}")
        if not isinstance(estimator, str):
            raise TypeError(f"estimator must be a str, got {type(estimator).__name__}")
        particles = _index(particles, "particles", 1)
        expansions = None if max_expansions is None else _index(max_expansions, "max_expansions", 1)
        if deadline_ms is not None:
            deadline_ms = float(deadline_ms)
            if not (math.isfinite(deadline_ms) and deadline_ms > 0):
                raise ValueError(f"deadline_ms must be a positive number of milliseconds, got {deadline_ms}")
        self.system = system
        self.planner: Planner = planner
        self._native = _native._Controller(
            system._native, planner, _settings_json(settings), particles, estimator, _seed(seed), expansions, deadline_ms
        )

    @property
    def horizon(self) -> int:
        """The planner's horizon."""
        return int(self._native.horizon)

    def observe(self, z: Any) -> None:
        """Updates the estimator with the measurement ``z`` (shape ``(m,)``)."""
        a = _array(z, "z")
        if a.shape != (self.system.measurement_dim,):
            raise ValueError(f"z must have shape ({self.system.measurement_dim},), got shape {a.shape}")
        self._native.observe(a.tolist())

    def decide(self) -> Decision:
        """Searches the input tree from the current belief; returns the :class:`Decision`."""
        d = self._native.decide()
        return Decision(
            index=d["index"],
            input=self.system.inputs[d["index"]],
            plan=list(d["plan"]),
            value=d["value"],
            complete=d["complete"],
            time=d["time"],
            stats=DecisionStats(
                nodes_expanded=d["stats"]["nodes_expanded"],
                nodes_pruned=d["stats"]["nodes_pruned"],
                leaves_evaluated=d["stats"]["leaves_evaluated"],
                propagations=d["stats"]["propagations"],
                reductions=d["stats"]["reductions"],
            ),
        )

    def apply(self, u: Union[int, Decision, Any]) -> None:
        """Predicts the estimator with the applied input: a :class:`Decision`, an input index, or
        one of ``system.inputs`` (matched exactly)."""
        self._native.apply(self._input_index(u))

    def step(self, z: Any) -> Decision:
        """``observe(z)``, ``decide()``, ``apply(decision)``; returns the decision."""
        self.observe(z)
        d = self.decide()
        self.apply(d)
        return d

    def explain(self) -> Explanation:
        """Why the last decision chose its input: ``root_points``/``root_weights`` (the belief
        searched from), ``root_value``, ``input_values`` (the exact best value below each first
        input), ``plan`` (per depth: ``depth``, ``input``, ``expected_value``, the predicted
        ``points`` and ``weights``), and for a planner that plans to look (``settings`` with
        ``"pds.branching"``) ``branches``: per branching depth of the plan's path, ``depth``,
        ``followed`` (the branch the plan follows) and its ``branches`` (``probability``,
        ``measurement``, the posterior's ``points`` and ``weights``, ``value``, and the
        ``input`` that follows); empty for an open-loop planner. Costs about one more search."""
        e = self._native.explain()
        dim = self.system.dim
        return Explanation(
            root_points=np.asarray(e["root_points"], dtype=np.float64).reshape(-1, dim),
            root_weights=np.asarray(e["root_weights"], dtype=np.float64),
            root_value=e["root_value"],
            input_values=list(e["input_values"]),
            plan=[
                ExplainedStep(
                    depth=d["depth"],
                    input=d["input"],
                    expected_value=d["expected_value"],
                    points=np.asarray(d["points"], dtype=np.float64).reshape(-1, dim),
                    weights=np.asarray(d["weights"], dtype=np.float64),
                )
                for d in e["plan"]
            ],
            branches=[
                BranchingDepth(
                    depth=b["depth"],
                    followed=b["followed"],
                    branches=[
                        ExplainedBranch(
                            probability=x["probability"],
                            measurement=np.asarray(x["measurement"], dtype=np.float64),
                            points=np.asarray(x["points"], dtype=np.float64).reshape(-1, dim),
                            weights=np.asarray(x["weights"], dtype=np.float64),
                            value=x["value"],
                            input=x["input"],
                        )
                        for x in b["branches"]
                    ],
                )
                for b in e["branches"]
            ],
        )

    def mean(self) -> np.ndarray:
        """The estimator's mean."""
        return np.asarray(self._native.mean())

    def covariance(self) -> np.ndarray:
        """The estimator's covariance."""
        return np.asarray(self._native.covariance()).reshape(self.system.dim, self.system.dim)

    def reset(self) -> None:
        """Back to the initial belief and the seed's planner stream."""
        self._native.reset()

    def reseed(self, seed: SupportsIndex) -> None:
        """Restarts the planner stream from ``seed``."""
        self._native.reseed(_seed(seed))

    def _input_index(self, u: Any) -> int:
        if isinstance(u, Decision):
            return u.index
        if isinstance(u, (int, np.integer)) and not isinstance(u, bool):
            i = int(u)
            if not 0 <= i < len(self.system.inputs):
                raise ValueError(f"input index {i} is not below the number of inputs {len(self.system.inputs)}")
            return i
        a = _array(u, "u")
        for i, v in enumerate(self.system.inputs):
            if a.shape == v.shape and np.array_equal(a, v):
                return i
        raise ValueError("u is none of system.inputs (pass a Decision, an index or one of the inputs)")


def _json_value(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"record: a value of type {type(o).__name__} is not JSON-serialisable")


def _points2(value: Any, name: str) -> List[List[float]]:
    a = _array(value, name)
    if a.size == 0:
        return []
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name} must have shape (k, 2), got shape {a.shape}")
    rows: List[List[float]] = a.tolist()
    return rows


def _view_json(view: Mapping[str, Any], system: System, px: int, py: int, hd: Optional[int]) -> str:
    """``view`` (see :func:`experiment`) as the JSON of ``bench_harness::view::MapView``."""
    if not isinstance(view, Mapping):
        raise TypeError(f"view must be a mapping, got {type(view).__name__}")
    known = {"obstacles", "path", "landmarks", "unit", "start"}
    unknown = sorted(set(view) - known)
    if unknown:
        raise ValueError(f"view: unknown key {unknown[0]!r}; keys are {', '.join(sorted(known))}")
    obstacles = [_points2(p, f"view['obstacles'][{i}]") for i, p in enumerate(view.get("obstacles", []))]
    unit = view.get("unit", "")
    if not isinstance(unit, str):
        raise TypeError(f"view['unit'] must be a str, got {type(unit).__name__}")
    m = system.initial_mean
    start = view.get("start", [m[px], m[py], 0.0 if hd is None else m[hd]])
    s = _array(start, "view['start']")
    if s.shape != (3,):
        raise ValueError(f"view['start'] must be [x, y, heading], got shape {s.shape}")
    return json.dumps(
        {
            "name": system.name,
            "unit": unit,
            "obstacles": obstacles,
            "path": _points2(view.get("path", []), "view['path']"),
            "start": s.tolist(),
            "landmarks": _points2(view.get("landmarks", []), "view['landmarks']"),
        }
    )


def experiment(
    system: System,
    *,
    begin: Callable[[np.ndarray], Any],
    step: Callable[[Any, np.ndarray, np.ndarray, np.ndarray], Any],
    record: Callable[[Any], Mapping[str, Any]],
    max_steps: SupportsIndex,
    progress_key: str = "progress",
    progress_label: str = "progress",
    progress_unit: str = "",
    failure_key: str = "failed",
    failure_label: str = "failures",
    position: Optional[Tuple[SupportsIndex, SupportsIndex]] = None,
    heading: Optional[SupportsIndex] = None,
    planners: Union[Planner, Sequence[Planner]] = PLANNERS,
    settings: Optional[Mapping[str, Any]] = None,
    particles: SupportsIndex = 500,
    runs: SupportsIndex = 100,
    seed: SupportsIndex = 1,
    threads: SupportsIndex = 0,
    out: Union[str, "os.PathLike[str]", None] = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
    record_runs: Optional[str] = None,
    max_expansions: Optional[SupportsIndex] = None,
    deadline_ms: Optional[float] = None,
    view: Optional[Mapping[str, Any]] = None,
    plots: bool = False,
    show_progress: Optional[bool] = None,
) -> ExperimentResult:
    """The library's closed-loop Monte-Carlo experiment on a :class:`System`.

    The Rust experiment layer (``bench_harness::experiment``, what ``pds-bench compare`` runs):
    ``runs`` runs per planner, run ``r`` drawing its true start and truth noise from the
    truth stream of ``(seed, r)`` and its planner stream from ``(seed, planner, r)``, so every
    planner meets the same start and noise (common random numbers) and the records do not
    depend on ``threads``. The truth moves with ``system.transition`` plus a draw of
    ``process_noise``, and is measured with ``system.measurement`` plus a draw of
    ``measurement_noise`` (the same draws as the Rust systems make). Each run: the start
    ``x0 = initial_mean + N(0, initial_cov)``; then up to ``max_steps`` times: measure, observe,
    decide, move the truth, ``step(...)``.

    Parameters
    ----------
    system : System
    begin : callable ``(x0 (dim,)) -> state``
        A run's bookkeeping at its true start (any Python object).
    step : callable ``(state, x (dim,), u (k,), next (dim,)) -> None | (reason, failed) | (reason, failed, last)``
        The truth moved from ``x`` to ``next``: update ``state``; return ``None`` to go on, or
        end the run with a short snake-case ``reason`` (``"collision"``), whether it ``failed``,
        and optionally the last true state to record (e.g. a contact point).
    record : callable ``(state) -> dict``
        The run's own fields of its record: at least ``progress_key`` (a finite number) and
        ``failure_key`` (a bool); any other JSON-serialisable fields.
    max_steps : int
        The longest run.
    progress_key, progress_label, progress_unit, failure_key, failure_label : str
        How the records and the table name the progress (larger is better) and the failure.
    position : (int, int), optional
        Where the plane position is in the state, for replays (default: the first two
        coordinates, or the first twice for a 1-D state).
    heading : int, optional
        Where the heading (rad) is in the state, if it has one.
    planners : str or sequence of str
        Any of ``"pds"``, ``"det"``, ``"ekf"``, ``"dm"`` and the POMCPOW baseline
        ``"pomcpow"``, ``"pomcpow_2x"``, ``"pomcpow_4x"`` (the type ``pds_nmpc.Planner``), in
        table order. With ``settings={"pomcpow.cpu_budget": "pds"}`` (a planner among
        ``planners``, or a CPU time in ms) the baseline's iterations are calibrated to that
        median CPU time per decision, as ``pds-bench compare`` does (docs/cli.md); that needs
        ``out``, which then also gets ``pomcpow-budget.json`` and ``equal-cpu.md``.
    settings : mapping, optional
        As for :class:`Controller` (which says what ``pds.schedule`` accepts).
    particles : int
        Particle-filter size of every planner but ``"ekf"``.
    runs, seed : int
        Runs per planner; base seed.
    threads : int
        Worker threads; 0 (the default, as for :func:`compare`): all cores. The callables run
        one at a time (they hold the GIL); the Rust work between them (reductions, the
        search) runs in parallel. The records do not depend on it.
    out : path, optional
        Output directory: ``runs.jsonl`` (appended run by run, so an interrupted experiment
        keeps its finished runs), ``meta.json``, ``table.md/csv/json``; ``None``: in memory.
    resume : bool
        Keep and skip the runs already in ``out/runs.jsonl``. Only runs of the same
        configuration are kept: the same system (its arrays, bounds and the code of its
        callables), the same ``begin``, ``step`` and ``record`` code, seed and settings; runs
        made otherwise raise ``ValueError`` (naming the callables whose code changed). The
        code is compared by its compiled form (bytecode, constants, names, defaults, the
        values a closure captured and the module-level functions it calls), so a comment or
        a formatting change keeps the runs, while another Python version, which compiles
        differently, does not.
    overwrite : bool
        Replace the runs already in ``out/runs.jsonl``; with neither ``resume`` nor
        ``overwrite`` an ``out`` that holds runs is refused (``ValueError``).
    progress : bool
        Progress lines on standard error (the name ``compare`` uses; ``show_progress`` is
        its deprecated spelling).
    record_runs : str, optional
        Runs whose every decision is recorded for replay, e.g. ``"pds:0,det:0"``.
    max_expansions, deadline_ms : optional
        Anytime budgets of every decision.
    view : mapping, optional
        The map in the plane, for plots and replays: ``obstacles`` (a list of polygons, each
        ``(k, 2)``), ``path`` (a ``(k, 2)`` polyline, may be empty), ``landmarks`` (``(k, 2)``),
        ``unit`` (the length unit, e.g. ``"m"``), ``start`` (``[x, y, heading]``; default: the
        initial mean at ``position``/``heading``). ``out`` then gets the replays of
        ``record_runs`` (``replays/``) and, with ``plots``, the trajectory SVGs
        (``fig3-*.svg``). A view needs ``out`` (where else would it be drawn): without one it
        raises ``ValueError``.
    plots : bool
        Draw the trajectory SVGs into ``out`` (needs ``view``).
    show_progress : bool, optional
        Deprecated: ``progress``. Still accepted, with a ``DeprecationWarning``.

    Returns
    -------
    ExperimentResult
        A dict: ``rows`` (``CompareRow``, one per planner, as ``compare``'s), ``runs`` (the
        records, dicts), ``markdown`` (the table), ``table`` (``table.json``), ``meta``
        (``meta.json``), ``out`` (the output directory, ``None`` in memory).

    Raises
    ------
    TypeError
        An argument of the wrong type (a callable that is not one, a count that is not an
        integer, a path that is not ``str`` / ``os.PathLike``); ``record`` or ``step``
        returning the wrong type.
    ValueError
        Bad values (an unknown planner, ``runs == 0``, an invalid ``settings`` entry, a
        ``record_runs`` naming a planner not among ``planners``, a ``view`` without ``out``);
        a callable returning the wrong shape, dtype or non-finite values (named); an expected
        value above ``stage_bound`` / ``terminal_bound`` (named); a record without its
        progress or failure field; an ``out`` that holds runs, with neither ``resume`` nor
        ``overwrite``; ``resume=True`` on runs of another configuration or code.
    OSError
        ``out`` cannot be created or written, as its subclass, with ``errno`` and ``filename``
        (the path): ``FileExistsError`` (``out`` is a file), ``NotADirectoryError`` (a parent
        of ``out`` is a file), ``PermissionError``, ``FileNotFoundError``.
    KeyboardInterrupt
        Ctrl-C: the experiment stops within a fraction of a second; finished runs stay in
        ``out/runs.jsonl``.
    Exception
        What a callable raises, as it is, with its traceback.

    Examples
    --------
    >>> import numpy as np, pds_nmpc
    >>> walk = pds_nmpc.System(
    ...     transition=lambda x, u: x + u, process_noise=[1e-4],
    ...     measurement=lambda x: x.copy(), measurement_noise=[1e-2],
    ...     value=lambda x, u, depth: -np.abs(x[:, 0] - 1.0),
    ...     terminal_value=lambda x: -np.abs(x[:, 0] - 1.0),
    ...     inputs=[[-0.1], [0.0], [0.1]], initial_mean=[0.0], initial_cov=[1e-2],
    ...     stage_bound=0.0, terminal_bound=0.0, state_only=True)
    >>> def step(state, x, u, nxt):
    ...     state["x"] = float(nxt[0])
    ...     return ("overshot", True) if nxt[0] > 1.5 else None
    >>> result = pds_nmpc.experiment(
    ...     walk, begin=lambda x0: {"x": float(x0[0])}, step=step, max_steps=12,
    ...     record=lambda s: {"progress": s["x"], "failed": s["x"] > 1.5},
    ...     planners=("pds", "det"), settings={"pds.schedule": [8, 4, 1]}, particles=100, runs=3)
    >>> [(row["method"], row["runs"], row["failures"]) for row in result["rows"]]
    [('pds', 3, 0), ('det', 3, 0)]
    >>> len(result["runs"])
    6
    """
    if not isinstance(system, System):
        raise TypeError(f"system must be a pds_nmpc.System, got {type(system).__name__}")
    for name, f in (("begin", begin), ("step", step), ("record", record)):
        _callable(f, name, True)
    names = [planners] if isinstance(planners, str) else list(planners)
    for p in names:
        if not isinstance(p, str):
            raise TypeError(f"planners must be strings such as 'pds', got {type(p).__name__}")
        if p not in _METHODS:
            raise ValueError(f"planners: {p!r} is none of {_METHOD_LIST}")
    if not names:
        raise ValueError("planners must not be empty")
    for key_name, key in (
        ("progress_key", progress_key),
        ("progress_label", progress_label),
        ("progress_unit", progress_unit),
        ("failure_key", failure_key),
        ("failure_label", failure_label),
    ):
        if not isinstance(key, str):
            raise TypeError(f"{key_name} must be a str, got {type(key).__name__}")
    if position is None:
        position = (0, min(1, system.dim - 1))
    px, py = (_index(position[0], "position[0]"), _index(position[1], "position[1]"))
    hd = None if heading is None else _index(heading, "heading")
    for what, i in (("position[0]", px), ("position[1]", py), ("heading", hd)):
        if i is not None and i >= system.dim:
            raise ValueError(f"{what} = {i} is not below the state dimension {system.dim}")
    runs = _index(runs, "runs", 1)
    max_steps = _index(max_steps, "max_steps", 1)
    particles = _index(particles, "particles", 1)
    threads = _index(threads, "threads", 0)
    expansions = None if max_expansions is None else _index(max_expansions, "max_expansions", 1)
    if deadline_ms is not None:
        deadline_ms = float(deadline_ms)
        if not (math.isfinite(deadline_ms) and deadline_ms > 0):
            raise ValueError(f"deadline_ms must be a positive number of milliseconds, got {deadline_ms}")
    if record_runs is not None and not isinstance(record_runs, str):
        raise TypeError(f"record_runs must be a str such as 'pds:0,det:0', got {type(record_runs).__name__}")
    if show_progress is not None:
        warnings.warn(
            "experiment(show_progress=) is deprecated: use progress= (the name compare uses)",
            DeprecationWarning,
            stacklevel=2,
        )
        progress = show_progress
    for name, flag in (("resume", resume), ("overwrite", overwrite), ("progress", progress), ("plots", plots)):
        if not isinstance(flag, (bool, np.bool_)):
            raise TypeError(f"{name} must be a bool, got {type(flag).__name__}")
    out_path = None if out is None else _fspath(out, "out")
    inputs = system.inputs
    view_json = None if view is None else _view_json(view, system, px, py, hd)
    if view is not None and out_path is None:
        raise ValueError("view is drawn into the output directory (replays, plots): pass out= too, or leave view out")
    if plots and (view is None or out_path is None):
        raise ValueError("plots=True needs a view and an out directory")
    if resume and out_path is None:
        raise ValueError("resume=True needs an out directory")
    code = code_digests({**system._functions, "begin": begin, "step": step, "record": record})

    def step_hook(state: Any, x: np.ndarray, u: int, nxt: np.ndarray) -> Any:
        r = step(state, x, inputs[u], nxt)
        if r is None:
            return None
        if not isinstance(r, tuple) or len(r) not in (2, 3):
            raise TypeError(f"step must return None or (reason, failed[, last]), got {type(r).__name__}")
        reason, failed = r[0], r[1]
        if not isinstance(reason, str) or not reason:
            raise TypeError("step: the reason must be a non-empty str")
        if not isinstance(failed, (bool, np.bool_)):
            raise TypeError(f"step: failed must be a bool, got {type(failed).__name__}")
        last = None if len(r) == 2 or r[2] is None else np.asarray(r[2], dtype=np.float64)
        return (reason, bool(failed), last)

    def record_hook(state: Any) -> str:
        fields = record(state)
        if not isinstance(fields, Mapping):
            raise TypeError(f"record must return a dict, got {type(fields).__name__}")
        return json.dumps(dict(fields), default=_json_value)

    try:
        text = _native._experiment(
            system._native,
            begin,
            step_hook,
            record_hook,
            (system.name, progress_key, progress_label, progress_unit, failure_key, failure_label, px, py, hd),
            max_steps,
            system.name,
            names,
            _settings_json(settings),
            particles,
            runs,
            _seed(seed),
            threads,
            out_path,
            bool(resume),
            bool(progress),
            record_runs,
            expansions,
            deadline_ms,
            view_json,
            bool(plots),
            bool(overwrite),
            json.dumps(code, sort_keys=True),
        )
    except ValueError as e:
        if resume and out_path is not None and _OTHER_CONFIGURATION in str(e):
            changed = _changed_code(Path(out_path), code)
            if changed:
                message, advice = str(e), "; use a fresh output directory or do not resume"
                if message.endswith(advice):
                    message = message[: -len(advice)]
                raise ValueError(
                    f"{message}: the code of {', '.join(changed)} differs from the code these runs were made "
                    "with; use a fresh output directory, overwrite=True, or do not resume"
                ) from None
        raise
    outcome = json.loads(text)
    return ExperimentResult(
        rows=outcome["table"]["rows"],
        runs=outcome["records"],
        markdown=outcome["markdown"],
        table=outcome["table"],
        meta=outcome["meta"],
        out=out_path,
    )


# What the experiment layer says of runs of another configuration in the output directory.
_OTHER_CONFIGURATION = "made with another scenario, seed or setting"


def _changed_code(out: Path, code: Mapping[str, str]) -> List[str]:
    """The callables whose digest differs from the one ``out/meta.json`` recorded (empty when
    it recorded none)."""
    try:
        meta = json.loads((out / "meta.json").read_text())
        before = meta["settings"]["python_code"]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    if not isinstance(before, dict):
        return []
    return sorted(k for k in set(before) | set(code) if before.get(k) != code.get(k))


def _fspath(value: Any, name: str) -> str:
    """A ``str`` or ``os.PathLike`` argument as a ``str``."""
    if isinstance(value, (str, os.PathLike)):
        path = os.fspath(value)
        return path if isinstance(path, str) else os.fsdecode(path)
    raise TypeError(f"{name} must be a path (str or os.PathLike), got {type(value).__name__}")


__all__ = ["BASELINES", "Controller", "Decision", "PLANNERS", "System", "experiment"]
