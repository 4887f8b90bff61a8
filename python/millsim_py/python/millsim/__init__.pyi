import os
from dataclasses import dataclass
from typing import Any, Mapping, Protocol, Sequence

import numpy as np

__version__: str
GIT_COMMIT: str

class MillsimError(Exception): ...

class Gains(Protocol):
    kp: np.ndarray
    kd: np.ndarray

class Robot:
    """``robot`` of ``reset(self, robot)``: the size, the gains and the model services."""
    n: int
    dt: float
    gains: Gains
    def rnea(self, q: Any, qd: Any, qdd: Any) -> np.ndarray: ...
    def mass_matrix(self, q: Any) -> np.ndarray: ...
    def bias(self, q: Any, qd: Any) -> np.ndarray: ...
    def gravity(self, q: Any) -> np.ndarray: ...
    def tool_jacobian(self, q: Any) -> np.ndarray: ...
    def tool_pose(self, q: Any) -> np.ndarray: ...
    def empirical_load(self, m: Measurement) -> np.ndarray: ...

class LastStep:
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    torque: np.ndarray

class Desired:
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    cutting: bool

class Measurement:
    """``m`` of ``update(self, m)``: refilled in place at every call."""
    time: float
    q: np.ndarray
    qd: np.ndarray
    last: LastStep | None
    desired: Desired

class Controller(Protocol):
    def reset(self, robot: Robot) -> None: ...
    def update(self, m: Measurement) -> Any: ...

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
    controller: str | Controller = ...,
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
    controllers: Sequence[str | Controller] = ...,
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
