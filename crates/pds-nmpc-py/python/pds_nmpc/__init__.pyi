"""Type stubs of pds_nmpc (see the docstrings for the behaviour)."""

import os
from typing import Any, Dict, Iterable, Literal, Optional, Sequence, Tuple, TypedDict, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str
MAX_DIM: int
DEFAULT_SCENARIO_TOML: str
METHODS: Tuple[str, str, str, str]

_Kind = Literal["moment-matched", "moment_matched", "optimal"]
_Array = npt.NDArray[np.float64]
_ArrayLike = npt.ArrayLike

class ReduceReport(TypedDict):
    distance: float
    iterations: int
    evaluations: int
    converged: bool
    time: float
    input_components: int
    count: int
    weights: _Array

def sample_gaussian(
    mean: _ArrayLike, cov: _ArrayLike, count: int, kind: _Kind = "moment-matched", set_file: str | os.PathLike[str] | None = None
) -> _Array: ...
def standard_normal_set(
    dim: int, count: int, kind: _Kind = "moment-matched", set_file: str | os.PathLike[str] | None = None
) -> _Array: ...
@overload
def reduce(
    points: _ArrayLike,
    count: int,
    weights: Optional[_ArrayLike] = None,
    *,
    thorough: bool = False,
    return_report: Literal[False] = False,
) -> _Array: ...
@overload
def reduce(
    points: _ArrayLike,
    count: int,
    weights: Optional[_ArrayLike] = None,
    *,
    thorough: bool = False,
    return_report: Literal[True],
) -> Tuple[_Array, ReduceReport]: ...
def distance(
    a: _ArrayLike,
    b: _ArrayLike,
    weights_a: Optional[_ArrayLike] = None,
    weights_b: Optional[_ArrayLike] = None,
    b_max: Optional[float] = None,
) -> float: ...
def compare(
    scenario: Union[str, os.PathLike[str], None] = None,
    runs: Optional[int] = None,
    methods: Union[str, Iterable[str], None] = None,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
    out: Union[str, os.PathLike[str], None] = None,
    *,
    plots: bool = False,
    resume: bool = False,
    progress: bool = False,
    settings: Optional[Mapping[str, Any]] = None,
) -> Dict[str, Any]: ...
