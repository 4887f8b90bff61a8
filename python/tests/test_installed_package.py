"""The wheel installs anywhere: into a fresh venv outside the checkout, it gives `import
millsim` and a `millsim` command on PATH that run the default scenario with the checkout
gone.

"Gone" without a second compile: the wheel is the one `python/setup.sh --package` built
(the very package these tests import), installed with its pinned dependencies into a venv
in a temporary directory; then every command runs in a mount namespace where an empty
tmpfs hides the checkout (`unshare --user --map-root-user --mount`, no privilege needed).
Any path into the checkout that the package kept would fail there.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

import millsim

# One worker runs this module (pytest-xdist): its venv with the installed wheel (a module
# fixture, 28 s) is made once, not once per worker.
pytestmark = pytest.mark.xdist_group("installed")

REPO = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
WHEELS = TARGET / "wheels"
BASE_PYTHON = "/usr/bin/python3.11"


def the_wheel() -> Path:
    wheels = sorted(WHEELS.glob("millsim-*.whl"))
    if len(wheels) != 1:
        pytest.fail(f"expected one wheel in {WHEELS} (python/setup.sh --package builds it), "
                    f"found {[w.name for w in wheels]}")
    return wheels[0]


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A venv outside the checkout holding the runtime pins and the wheel."""
    root = tmp_path_factory.mktemp("elsewhere")
    venv = root / "venv"
    subprocess.run([BASE_PYTHON, "-m", "venv", str(venv)], check=True)
    pip = subprocess.run(
        [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet",
         "--disable-pip-version-check", "-r", str(REPO / "python" / "requirements.txt"),
         str(the_wheel())],
        capture_output=True, text=True,
    )
    assert pip.returncode == 0, pip.stderr
    return venv


def without_checkout(command: str, cwd: Path) -> subprocess.CompletedProcess:
    """`command` (sh) with the checkout hidden under an empty tmpfs, from `cwd`."""
    script = f"mount -t tmpfs millsim-hidden {REPO} && test -z \"$(ls -A {REPO})\" && {command}"
    done = subprocess.run(
        ["unshare", "--user", "--map-root-user", "--mount", "sh", "-c", script],
        capture_output=True, text=True, cwd=cwd,
        # Nothing may point back into the checkout: not the venv, not PYTHONPATH.
        env={"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp")},
    )
    if "unshare failed" in done.stderr or "mount:" in done.stderr:
        pytest.fail(f"cannot hide the checkout in a mount namespace: {done.stderr.strip()}")
    return done


def test_the_wheel_carries_its_files_and_the_command(installed):
    """What the package runs with is inside it: the models, the adapters, the header."""
    site = next((installed / "lib").glob("python3.*/site-packages/millsim"))
    for name in ["models/paper_scenario.toml", "models/table1_robot.toml",
                 "models/foxglove_layout.json", "models/studies/robustness",
                 "include/millsim_controller.h"]:
        assert (site / "data" / name).exists(), name
    # Every adapter the plant, the references and the Ray engine import.
    for adapter in (REPO / "python").glob("*.py"):
        assert (site / "data" / "python" / adapter.name).is_file(), adapter.name
    assert (installed / "bin" / "millsim").is_file()


def test_the_command_and_the_api_run_with_the_checkout_gone(installed, tmp_path):
    bin_dir = installed / "bin"
    version = without_checkout(f"{bin_dir}/millsim --version", tmp_path)
    assert version.returncode == 0, version.stderr
    assert version.stdout.strip() == f"millsim {millsim.__version__} (commit {millsim.GIT_COMMIT})"

    compare = without_checkout(f"{bin_dir}/millsim compare --duration 0.3", tmp_path)
    assert compare.returncode == 0, compare.stderr
    out = tmp_path / "logs" / "paper"
    for name in ["metrics.json", "idpd.mcap", "idpd-hc.mcap", "fig7_joint_errors.png"]:
        assert (out / name).is_file(), (name, compare.stderr)

    api = without_checkout(
        f"{bin_dir}/python -c 'import millsim; "
        "r = millsim.run(controller=\"idpd\", overrides={\"timing.duration_s\": 0.2}); "
        "print(r.outcome, r.out, millsim.DATA_DIR)'",
        tmp_path,
    )
    assert api.returncode == 0, api.stderr
    outcome, out_dir, data_dir = api.stdout.split()
    assert outcome == "completed"
    assert (tmp_path / out_dir / "metrics.json").is_file()
    assert data_dir.startswith(str(installed)), data_dir


def test_a_sweep_runs_its_workers_as_the_package(installed, tmp_path):
    """Local workers are `python -m millsim sweep-worker` of the venv, not the checkout's
    binary."""
    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\ncontrollers = ["idpd"]\n'
                    "[set]\ntiming.duration_s = 0.1\ntiming.transient_s = 0.05\n"
                    "[grid]\ntiming.control_period_steps = [1, 2]\n")
    sweep = without_checkout(
        f"{installed}/bin/millsim sweep {spec} --jobs 2 --out {tmp_path / 'sweep'}", tmp_path)
    assert sweep.returncode == 0, sweep.stderr
    with open(tmp_path / "sweep" / "results.csv", newline="") as table:
        rows = list(csv.DictReader(table))
    assert [(r["timing.control_period_steps"], r["outcome"]) for r in rows] == [
        ("1", "completed"), ("2", "completed")], rows


def test_this_interpreter_runs_the_package_it_imports():
    """The tests above install the wheel the package in this venv came from."""
    assert Path(millsim.DATA_DIR).is_dir()
    assert str(Path(millsim.__file__).resolve()).startswith(sys.prefix)
