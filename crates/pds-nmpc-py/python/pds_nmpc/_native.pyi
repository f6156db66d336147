"""Type stubs of the native halves of pds_nmpc.System / Controller / experiment (private)."""

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

MAX_STATE_DIM: int
CALLBACKS: List[str]

class _System:
    def __init__(
        self,
        dim: int,
        measurement_dim: int,
        functions: Sequence[Optional[Callable[..., Any]]],
        inputs: Sequence[Tuple[Any, List[float]]],
        process_noise: List[float],
        measurement_noise: List[float],
        measurement_noise_full: bool,
        initial_mean: List[float],
        initial_cov: List[float],
        initial_particles: Optional[Tuple[List[float], List[float]]],
        stage_bound: List[float],
        terminal_bound: float,
        estimate_bound: Optional[List[float]],
        state_only: bool,
        measures_start: bool,
        definition: str,
    ) -> None: ...
    def callback_stats(self) -> List[Tuple[str, int, float]]: ...

class _Controller:
    horizon: int
    dim: int
    def __init__(
        self,
        system: _System,
        planner: str,
        settings_json: str,
        particles: int,
        estimator: str,
        seed: int,
        max_expansions: Optional[int],
        deadline_ms: Optional[float],
    ) -> None: ...
    def observe(self, z: List[float]) -> None: ...
    def decide(self) -> Dict[str, Any]: ...
    def apply(self, index: int) -> None: ...
    def explain(self) -> Dict[str, Any]: ...
    def mean(self) -> List[float]: ...
    def covariance(self) -> List[float]: ...
    def reset(self) -> None: ...
    def reseed(self, seed: int) -> None: ...

def _experiment(
    system: _System,
    begin: Callable[..., Any],
    step: Callable[..., Any],
    record: Callable[..., Any],
    schema: Tuple[str, str, str, str, str, str, int, int, Optional[int]],
    max_steps: int,
    name: str,
    planners: Sequence[str],
    settings_json: str,
    particles: int,
    runs: int,
    seed: int,
    threads: int,
    out: Optional[str],
    resume: bool,
    progress: bool,
    record_runs: Optional[str],
    max_expansions: Optional[int],
    deadline_ms: Optional[float],
    view_json: Optional[str],
    plots: bool,
    overwrite: bool,
    code_json: str,
) -> str: ...
