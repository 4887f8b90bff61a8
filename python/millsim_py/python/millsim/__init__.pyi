import os
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

__version__: str
GIT_COMMIT: str

class MillsimError(Exception): ...

@dataclass(frozen=True)
class Run:
    controller: str
    outcome: str
    metrics: dict[str, Any]
    metrics_json: str
    out: str
    log: str | None
    time: np.ndarray
    q: np.ndarray
    e: np.ndarray
    U: np.ndarray
    true_load: np.ndarray
    estimated_load: np.ndarray
    every: int = ...

@dataclass(frozen=True)
class Comparison:
    runs: dict[str, Run]
    diverged: dict[str, str]
    metrics_json: str
    out: str
    plot: str | None

def run(
    scenario: str | os.PathLike[str] | None = ...,
    controller: str = ...,
    overrides: Mapping[str, Any] | None = ...,
    log: str | os.PathLike[str] | None = ...,
    out: str | os.PathLike[str] | None = ...,
    every: int = ...,
    bridge: str = ...,
    *,
    robot: str | os.PathLike[str] | None = ...,
    tool_link: str | None = ...,
    path: str | os.PathLike[str] | None = ...,
) -> Run: ...
def compare(
    scenario: str | os.PathLike[str] | None = ...,
    controllers: Sequence[str] = ...,
    overrides: Mapping[str, Any] | None = ...,
    logs: bool = ...,
    plot: str | os.PathLike[str] | None = ...,
    out: str | os.PathLike[str] | None = ...,
    every: int = ...,
    bridge: str = ...,
    *,
    robot: str | os.PathLike[str] | None = ...,
    tool_link: str | None = ...,
    path: str | os.PathLike[str] | None = ...,
) -> Comparison: ...
def crosscheck(
    model: str | os.PathLike[str] | None = ...,
    urdf: str | os.PathLike[str] | None = ...,
    tool: str | None = ...,
    samples: int = ...,
    seed: int = ...,
    tolerance: float = ...,
    pinocchio: bool = ...,
) -> dict[str, Any]: ...
