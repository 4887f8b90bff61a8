"""Controllers written in Python in the closed loop (docs/controllers.md).

- `examples/python_controller.py`'s IDPD and IDPD-HC, built from the model services,
  reproduce the built-in `idpd` and `idpd-hc` metrics to 1e-9 relative. Both sides add the
  same terms in double precision; they differ by the rounding of a sum (IDPD: the load added
  after RNEA instead of inside it; IDPD-HC: numpy's LAPACK solve of J^T instead of ours), and
  the closed loop is stable, so measured differences are ~1e-13: 1e-9 is the issue's bound
  and four decades of margin, not a hiding place.
- `millsim run --controller python:MODULE:CLASS` runs the class as the API runs the object.
- Every way a controller can fail stops the run with one line that names the controller
  class, the plant step, the time and the cause.
- A controller without `load_estimate` is logged without one, and `report` reproduces it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import millsim

REPO = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
BINARY = TARGET / "release" / "millsim"
SHORT = {"timing.duration_s": 0.2, "timing.transient_s": 0.05}

sys.path.insert(0, str(REPO))
from examples.python_controller import Idpd, IdpdHc, Pd  # noqa: E402


def cli(*args: str) -> subprocess.CompletedProcess:
    """The binary, from the repository (where `examples.python_controller` imports)."""
    return subprocess.run([str(BINARY), *args], capture_output=True, text=True, cwd=REPO)


def worst_relative_difference(builtin, python, where: str = "") -> float:
    """The largest |a - b| / |a| over every number of two metrics trees of the same shape."""
    if isinstance(builtin, dict):
        assert builtin.keys() == python.keys(), where
        return max([worst_relative_difference(builtin[k], python[k], f"{where}.{k}")
                    for k in builtin if k != "controller"] + [0.0])
    if isinstance(builtin, list):
        assert len(builtin) == len(python), where
        return max([worst_relative_difference(a, b, where) for a, b in zip(builtin, python)]
                   + [0.0])
    if isinstance(builtin, float):
        assert isinstance(python, float), f"{where}: {python!r}"
        return abs(builtin - python) / abs(builtin) if builtin != 0.0 else abs(python)
    assert builtin == python, f"{where}: {builtin!r} != {python!r}"
    return 0.0


@pytest.mark.parametrize("name,controller", [("idpd", Idpd), ("idpd-hc", IdpdHc)])
def test_the_paper_controllers_in_python_reproduce_the_built_in_ones(tmp_path, name, controller):
    builtin = millsim.run(controller=name, overrides=SHORT, out=tmp_path / "builtin")
    python = millsim.run(controller=controller(), overrides=SHORT, out=tmp_path / "python")
    assert python.controller == f"python:examples.python_controller:{controller.__name__}"
    ours, theirs = dict(builtin.metrics), dict(python.metrics)
    # The loop's self-check of the reconstruction reads a built-in's reconstructed load; a
    # Python controller reports only what it compensates.
    check = theirs.pop("reconstruction_rel_error_max")
    assert check is None
    ours.pop("reconstruction_rel_error_max")
    assert ours["wrench_force_error_rms_n"] > 0.0
    worst = worst_relative_difference(ours, theirs)
    assert worst <= 1e-9, worst


def test_the_cli_runs_a_python_class_by_name_as_the_api_runs_the_object(tmp_path):
    done = cli("run", "--controller", "python:examples.python_controller:IdpdHc",
               "--set", "timing.duration_s=0.2", "--set", "timing.transient_s=0.05",
               "--out", str(tmp_path / "cli"))
    assert done.returncode == 0, done.stderr
    millsim.run(controller=IdpdHc(), overrides=SHORT, out=tmp_path / "api")
    assert (tmp_path / "cli" / "metrics.json").read_bytes() == \
        (tmp_path / "api" / "metrics.json").read_bytes()


class WrongLength(Idpd):
    def update(self, m):
        return np.zeros(5)


class Complex(Idpd):
    def update(self, m):
        return super().update(m).astype(complex)


class Matrix(Idpd):
    def update(self, m):
        return super().update(m).reshape(2, 3)


class NanAtStep3(Idpd):
    def update(self, m):
        u = super().update(m)
        if m.time >= 3e-4 - 1e-12:
            u[1] = float("nan")
        return u


class AString(Idpd):
    def update(self, m):
        return "fast"


class Raises(Idpd):
    def update(self, m):
        raise ValueError("gain table empty")


class ResetRaises(Idpd):
    def reset(self, robot):
        raise RuntimeError("no robot for me")


class WrongService(Idpd):
    def update(self, m):
        return self.robot.rnea(m.q[:4], m.qd, m.qd)


@pytest.mark.parametrize("controller,words", [
    (WrongLength, ["update(m) returned an array of shape [5], the robot has 6 joints",
                   "plant step 0", "t = 0.000000 s"]),
    (NanAtStep3, ["update(m) returned U[1] = NaN (joint 2)", "plant step 3", "t = 0.000300 s"]),
    (AString, ["update(m) returned a str, not 6 numbers", "plant step 0"]),
    (Complex, ["update(m) returned an array of dtype complex128, not 6 real numbers"]),
    (Matrix, ["update(m) returned an array of shape [2, 3], not a vector of 6 numbers"]),
    (Raises, ["update(m) raised ValueError: gain table empty (", "test_python_controllers.py:",
              "plant step 0"]),
    (ResetRaises, ["reset(robot) raised RuntimeError: no robot for me"]),
    (WrongService, ["ValueError: q: an array of shape [4], the robot has 6 joints"]),
])
def test_a_failing_python_controller_stops_the_run_in_one_line(tmp_path, controller, words):
    with pytest.raises(millsim.MillsimError) as error:
        millsim.run(controller=controller(), overrides=SHORT, out=tmp_path)
    message = str(error.value)
    assert "\n" not in message, message
    assert f"python:test_python_controllers:{controller.__name__}" in message, message
    for word in words:
        assert word in message, message


def test_an_object_without_update_is_a_type_error(tmp_path):
    class NotAController:
        def reset(self, robot):
            pass

    with pytest.raises(TypeError, match="NotAController has no update"):
        millsim.run(controller=NotAController(), overrides=SHORT, out=tmp_path)


def test_a_controller_without_a_load_estimate_is_logged_without_one(tmp_path):
    from mcap.reader import make_reader

    log = tmp_path / "pd.mcap"
    run = millsim.run(controller=Pd(), overrides=SHORT, out=tmp_path, log=log)
    assert run.metrics["wrench_force_error_rms_n"] is None
    assert run.metrics["rms_error_rad"][0] > 0.0
    assert np.isnan(run.estimated_load).all()
    with open(log, "rb") as f:
        metadata = {k: v for m in make_reader(f).iter_metadata() for k, v in m.metadata.items()}
    assert metadata["load_estimate"].startswith("not reported by the controller")
    # The log reproduces the run's metrics, the missing estimate included.
    done = cli("report", "--json", str(tmp_path / "report.json"), str(log))
    assert done.returncode == 0, done.stderr
    reported = json.loads((tmp_path / "report.json").read_text())["runs"]
    recomputed = next(iter(reported.values()))
    assert recomputed["wrench_force_error_rms_n"] is None
    assert recomputed["rms_error_rad"] == run.metrics["rms_error_rad"]


def test_compare_runs_an_object_beside_the_built_ins_and_logs_it(tmp_path):
    both = millsim.compare(controllers=["idpd", Idpd()], overrides=SHORT, out=tmp_path,
                           logs=True, plot=tmp_path / "fig7.png")
    key = "python:examples.python_controller:Idpd"
    assert list(both.runs) == ["idpd", key]
    assert both.runs[key].log == str(tmp_path / "python-examples.python_controller-Idpd.mcap")
    ours = dict(both.runs["idpd"].metrics)
    theirs = dict(both.runs[key].metrics)
    assert worst_relative_difference(ours, theirs) <= 1e-9
    assert (tmp_path / "fig7.png").stat().st_size > 0

