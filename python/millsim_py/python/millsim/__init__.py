"""millsim from Python: closed-loop milling runs on the MuJoCo plant, compare, crosscheck.

The functions call millsim's run API (the Rust crate, through the extension module
``millsim._native``) in this interpreter, stepping the ``mujoco`` module imported here; the
numbers are those of the ``millsim`` command line bit for bit (``metrics.json`` included).

    >>> import millsim
    >>> r = millsim.run(controller="idpd-hc", overrides={"timing.duration_s": 0.2})
    >>> r.metrics["tool_position_rms_mm"], r.e.shape            # doctest: +SKIP
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from . import _native
from ._native import Desired, LastStep, Measurement, MillsimError, Robot

__all__ = ["run", "compare", "crosscheck", "Run", "Comparison", "MillsimError", "Robot",
           "Measurement", "LastStep", "Desired", "__version__"]

__version__, GIT_COMMIT = _native.version()

# The package carries its own models, adapters and examples (``millsim/data``): runs,
# defaults and the ``millsim`` command use them, never the checkout it was built from.
DATA_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
_native.use_installed(DATA_DIR, sys.executable)


def _toml(value: Any, key: str) -> str:
    """A Python value as the TOML text ``--set KEY=VALUE`` takes."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return {True: "inf", False: "-inf"}[value > 0] if not math.isnan(value) else "nan"
        return repr(value)  # shortest round-trip form: the same bits as the CLI's
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v, key) for v in value) + "]"
    raise MillsimError(f"overrides: `{key}` = {value!r}: not a number, bool, string or list")


def _settings(
    overrides: Mapping[str, Any] | None,
    robot: str | os.PathLike[str] | None = None,
    tool_link: str | None = None,
    path: str | os.PathLike[str] | None = None,
) -> list[str]:
    """``--set`` arguments: the named ones first (as the CLI's ``--robot``, ``--tool-link``
    and ``--path``, which ``--set`` can still change), then the overrides. Paths are taken
    relative to the current directory, as on the command line."""
    settings = {}
    for name, key, value, types in [
        ("robot", "robot.file", robot, (str, os.PathLike)),
        ("tool_link", "robot.tool_link", tool_link, (str,)),
        ("path", "path.file", path, (str, os.PathLike)),
    ]:
        if value is None:
            continue
        if not isinstance(value, types):
            expected = "a str or os.PathLike" if len(types) > 1 else "a str"
            raise TypeError(f"{name}: expected {expected}, got {type(value).__name__} ({value!r})")
        settings[key] = os.fspath(value)
    if overrides is not None and not isinstance(overrides, Mapping):
        raise TypeError("overrides: expected a mapping of dotted scenario keys to values, such "
                        f"as {{'timing.duration_s': 1.0}}, got {type(overrides).__name__}")
    for key in overrides or {}:
        if not isinstance(key, str):
            raise TypeError(f"overrides: keys are dotted scenario keys (str), got {key!r}")
    return [f"{k}={_toml(v, k)}" for k, v in {**settings, **(overrides or {})}.items()]


# serde's names of the scenario's value types, as Python names them.
_PYTHON_TYPES = {"f64": "a float", "u32": "an int", "u64": "an int", "usize": "an int",
                 "i64": "an int", "a boolean": "a bool", "a string": "a str",
                 "a sequence": "a list"}
_INVALID_TYPE = re.compile(r"with --set: `([^`]+)` = .*?: invalid type: (.+?), expected (.+)$")


# The command line's words in the library's messages, and a Python caller's.
_PYTHON_WORDS = [("with --set:", "with overrides:"), ("(--scenario takes", "(scenario= takes")]


def _native_run(*args: Any) -> dict[str, Any]:
    """``_native.run``, with a wrong type in ``overrides`` raised as Python's ``TypeError``
    naming the key and the Python type it takes, and the other refusals in a Python caller's
    words (``overrides``, ``scenario=``; the command line's are ``--set``, ``--scenario``)."""
    try:
        return _native.run(*args)
    except MillsimError as error:
        text = str(error)
        found = _INVALID_TYPE.search(text)
        if found is None:
            for cli, python in _PYTHON_WORDS:
                text = text.replace(cli, python)
            raise MillsimError(text) from None
        key, got, expected = found.groups()
        expected = _PYTHON_TYPES.get(expected, expected)
        raise TypeError(f"overrides[{key!r}]: expected {expected}, got {got}") from None


def _path(p: str | os.PathLike[str] | None, name: str = "path") -> str | None:
    """A path argument as text; a wrong type is a ``TypeError`` naming the argument."""
    if p is None:
        return None
    if not isinstance(p, (str, os.PathLike)):
        raise TypeError(f"{name}: expected a str or os.PathLike, got {type(p).__name__} ({p!r})")
    return os.fspath(p)


def _every(every: Any) -> int:
    """``every`` checked: a whole number of plant steps, at least 1."""
    if isinstance(every, bool) or not isinstance(every, int):
        raise TypeError(f"every: expected an int, got {type(every).__name__} ({every!r})")
    if every < 1:
        raise ValueError(f"every = {every}: keep every N-th step with N at least 1 (1: all)")
    return every


@dataclass(frozen=True)
class Run:
    """One controller's run.

    ``metrics`` holds the numbers of ``metrics.json`` (``runs[controller]``); the arrays have
    one row per kept step (every ``every``-th plant step) and, but ``time``, one column per
    joint: ``q`` (rad), ``e = q_d - q`` (rad), ``U`` (N*m), ``true_load`` and
    ``estimated_load`` (the paper's Q, N*m).
    """

    controller: str
    outcome: str
    metrics: dict[str, Any]
    metrics_json: str
    out: str
    log: str | None
    time: np.ndarray = field(repr=False)
    q: np.ndarray = field(repr=False)
    e: np.ndarray = field(repr=False)
    U: np.ndarray = field(repr=False)
    true_load: np.ndarray = field(repr=False)
    estimated_load: np.ndarray = field(repr=False)
    every: int = 1


@dataclass(frozen=True)
class Comparison:
    """Several controllers on one scenario: their runs by name, the diverged ones' messages."""

    runs: dict[str, Run]
    diverged: dict[str, str]
    metrics_json: str
    out: str
    plot: str | None


def _arrays(series: dict[str, Any] | None) -> dict[str, np.ndarray]:
    names = ["time", "q", "e", "U", "true_load", "estimated_load"]
    if series is None:
        return {n: np.empty((0,) if n == "time" else (0, 0)) for n in names}
    dof = series["dof"]
    out = {}
    for n in names:
        a = np.frombuffer(series[n], dtype="<f8").copy()
        out[n] = a if n == "time" else a.reshape(-1, dof)
    return out


def _runs(report: dict[str, Any]) -> dict[str, Run]:
    metrics = json.loads(report["metrics_json"])["runs"]
    runs = {}
    for r in report["runs"]:
        series = r.get("series")
        runs[r["controller"]] = Run(
            controller=r["controller"],
            outcome=r["outcome"],
            metrics=metrics[r["controller"]],
            metrics_json=report["metrics_json"],
            out=report["out"],
            log=r["log"],
            every=series["every"] if series else 1,
            **_arrays(series),
        )
    return runs


def run(
    scenario: str | os.PathLike[str] | None = None,
    controller: str | Any = "idpd-hc",
    overrides: Mapping[str, Any] | None = None,
    log: str | os.PathLike[str] | None = None,
    out: str | os.PathLike[str] | None = None,
    every: int = 1,
    bridge: str = "direct",
    *,
    robot: str | os.PathLike[str] | None = None,
    tool_link: str | None = None,
    path: str | os.PathLike[str] | None = None,
) -> Run:
    """Run one controller in lockstep with the MuJoCo plant, as ``millsim run`` does.

    scenario: a scenario file (default: the paper's, ``models/paper_scenario.toml``).
    controller: idpd, idpd-hc, idpd-hc-plus, idpd-dob or idpd-rls; ``python:MODULE:CLASS``
        or ``plugin:PATH.so``; or a controller object of one's own, with ``reset(self,
        robot)`` and ``update(self, m)`` (docs/controllers.md), run as
        ``python:<its module>:<its class>``.
    overrides: dotted scenario keys to values, as ``--set`` (``{"timing.duration_s": 1.0}``).
    robot: a URDF or xacro arm instead of the scenario's robot (``--robot``); tool_link: the
        link the tool is mounted on (``--tool-link``); path: a G-code program or a CSV of
        tool poses instead of the spiral (``--path``). Paths relative to the current
        directory; they are the keys ``robot.file``, ``robot.tool_link``, ``path.file``.
    log: the MCAP log of every step (None: no log).
    out: the output directory (``metrics.json``, the emitted MJCF); default
        ``logs/<scenario name>/python`` of the current directory: a directory of its own,
        apart from the command line's ``logs/<scenario name>``. A run replaces the files an
        earlier run wrote into its directory.
    every: keep every N-th step in the arrays (1: all).
    bridge: "direct" (Rust calls MuJoCo's C step) or "python" (``mujoco.mj_step1/2``).

    Raises MillsimError on a refused scenario, a failure or a diverged run (the message
    names the step and the value).
    """
    log_path = _path(log, "log")
    if log_path == "dir":
        # The native call reads "dir" as compare's one log per controller; a file named so
        # is this one.
        log_path = os.path.join(".", "dir")
    report = _native_run(
        _path(scenario, "scenario"), [controller], _settings(overrides, robot, tool_link, path),
        _path(out, "out"), log_path,
        _every(every), bridge, False, None,
    )
    (only,) = _runs(report).values()
    return only


def compare(
    scenario: str | os.PathLike[str] | None = None,
    controllers: Sequence[str | Any] = ("idpd", "idpd-hc"),
    overrides: Mapping[str, Any] | None = None,
    logs: bool = False,
    plot: str | os.PathLike[str] | None = None,
    out: str | os.PathLike[str] | None = None,
    every: int = 1,
    bridge: str = "direct",
    *,
    robot: str | os.PathLike[str] | None = None,
    tool_link: str | None = None,
    path: str | os.PathLike[str] | None = None,
) -> Comparison:
    """Run several controllers on one scenario, as ``millsim compare`` does.

    A controller that diverges does not stop the others: it is in ``diverged`` with its
    message. logs: write ``DIR/<controller>.mcap`` for each; plot: draw Fig. 7 from those
    logs (needs ``logs=True``) after checking that they reproduce the metrics. robot,
    tool_link, path: as in :func:`run`. controllers: names or controller objects, as
    :func:`run`'s ``controller``.
    """
    if isinstance(controllers, (str, bytes)):
        raise TypeError(
            "controllers: expected a sequence of controller names or objects, such as "
            f"['idpd', 'idpd-hc'], got {type(controllers).__name__} ({controllers!r})"
        )
    if plot is not None and not logs:
        raise MillsimError("compare: plot is drawn from the logs: pass logs=True")
    report = _native_run(
        _path(scenario, "scenario"), list(controllers), _settings(overrides, robot, tool_link, path),
        _path(out, "out"),
        "dir" if logs else None, _every(every), bridge, True, _path(plot, "plot"),
    )
    return Comparison(
        runs=_runs(report),
        diverged=dict(report["diverged"]),
        metrics_json=report["metrics_json"],
        out=report["out"],
        plot=report["plot"],
    )


def crosscheck(
    model: str | os.PathLike[str] | None = None,
    urdf: str | os.PathLike[str] | None = None,
    tool: str | None = None,
    samples: int = 100,
    seed: int = 1,
    tolerance: float = 1e-10,
    pinocchio: bool = True,
) -> dict[str, Any]:
    """Our kinematics and dynamics against MuJoCo (and Pinocchio when installed), as
    ``millsim crosscheck --json`` reports them: robot, samples, pass, rows."""
    text, used = _native.crosscheck(
        _path(model, "model"), _path(urdf, "urdf"), tool, samples, seed, tolerance, pinocchio
    )
    report = json.loads(text)
    report["pinocchio_used"] = used
    return report
