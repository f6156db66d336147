"""Type stubs of pds_nmpc (see the docstrings for the behaviour)."""

import os
from typing import Any, Iterable, Literal, Mapping, Optional, SupportsIndex, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

from ._controller import Controller as Controller
from ._controller import Decision as Decision
from ._controller import System as System
from ._controller import experiment as experiment
from ._types import BASELINES as BASELINES
from ._types import PLANNERS as PLANNERS
from ._types import BranchingDepth as BranchingDepth
from ._types import CompareResult as CompareResult
from ._types import CompareRow as CompareRow
from ._types import DecisionStats as DecisionStats
from ._types import Estimator as Estimator
from ._types import ExperimentResult as ExperimentResult
from ._types import ExplainedBranch as ExplainedBranch
from ._types import ExplainedStep as ExplainedStep
from ._types import Explanation as Explanation
from ._types import Measure as Measure
from ._types import Method as Method
from ._types import PairedDifference as PairedDifference
from ._types import Planner as Planner
from ._types import ReduceReport as ReduceReport
from ._types import ReferenceRow as ReferenceRow
from ._types import Table as Table

__version__: str
MAX_DIM: int
DEFAULT_SCENARIO_TOML: str
METHODS: Tuple[Method, ...]

_Kind = Literal["moment-matched", "moment_matched", "optimal"]
_Array = npt.NDArray[np.float64]
_ArrayLike = npt.ArrayLike
_Path = Union[str, os.PathLike[str]]

def sample_gaussian(
    mean: _ArrayLike,
    cov: _ArrayLike,
    count: SupportsIndex,
    kind: _Kind = "moment-matched",
    set_file: Optional[_Path] = None,
) -> _Array: ...
def standard_normal_set(
    dim: SupportsIndex,
    count: SupportsIndex,
    kind: _Kind = "moment-matched",
    set_file: Optional[_Path] = None,
) -> _Array: ...
@overload
def reduce(
    points: _ArrayLike,
    count: SupportsIndex,
    weights: Optional[_ArrayLike] = None,
    *,
    thorough: bool = False,
    return_report: Literal[False] = False,
) -> _Array: ...
@overload
def reduce(
    points: _ArrayLike,
    count: SupportsIndex,
    weights: Optional[_ArrayLike] = None,
    *,
    thorough: bool = False,
    return_report: Literal[True],
) -> Tuple[_Array, ReduceReport]: ...
@overload
def reduce(
    points: _ArrayLike,
    count: SupportsIndex,
    weights: Optional[_ArrayLike] = None,
    *,
    thorough: bool = False,
    return_report: bool,
) -> Union[_Array, Tuple[_Array, ReduceReport]]: ...
def distance(
    a: _ArrayLike,
    b: _ArrayLike,
    weights_a: Optional[_ArrayLike] = None,
    weights_b: Optional[_ArrayLike] = None,
    b_max: Optional[float] = None,
) -> float: ...
def compare(
    scenario: Optional[_Path] = None,
    runs: Optional[SupportsIndex] = None,
    methods: Union[Method, Iterable[Method], None] = None,
    seed: Optional[SupportsIndex] = None,
    threads: Optional[SupportsIndex] = None,
    out: Optional[_Path] = None,
    *,
    plots: bool = False,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
    settings: Optional[Mapping[str, Any]] = None,
) -> CompareResult: ...
