"""The Python package `millsim` (python/millsim_py, installed by python/setup.sh): its runs
are the CLI's bit for bit, its arrays describe the run, and `millsim sweep --engine ray`
gives the rows of the local pool.

The binary is `target/release/millsim` (built by `cargo test --release`, which the README's
test command runs first)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import millsim

REPO = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
BINARY = TARGET / "release" / "millsim"
SHORT = {"timing.duration_s": 0.2, "timing.transient_s": 0.05}


def cli(*args: str) -> subprocess.CompletedProcess:
    if not BINARY.exists():
        subprocess.run(["cargo", "build", "--release"], cwd=REPO, check=True)
    return subprocess.run([str(BINARY), *args], capture_output=True, text=True)


@pytest.mark.parametrize("controller,extra", [
    ("idpd-hc", {}),
    ("idpd-rls", {"sensing.mode": "encoder", "sensing.counts_per_rev": 4096}),
])
def test_run_equals_the_cli_metrics_json_bit_for_bit(tmp_path, controller, extra):
    overrides = {**SHORT, **extra}
    r = millsim.run(controller=controller, overrides=overrides, out=tmp_path / "py")
    sets = [a for k, v in overrides.items() for a in ("--set", f"{k}={millsim._toml(v, k)}")]
    done = cli("run", "--controller", controller, "--no-log", *sets, "--out", str(tmp_path / "cli"))
    assert done.returncode == 0, done.stdout + done.stderr
    cli_text = (tmp_path / "cli" / "metrics.json").read_text()
    assert r.metrics_json == cli_text
    assert (tmp_path / "py" / "metrics.json").read_text() == cli_text


def test_arrays_describe_the_run(tmp_path):
    r = millsim.run(controller="idpd-hc", overrides=SHORT, out=tmp_path, every=10)
    assert r.outcome == "completed" and r.every == 10
    assert r.time.shape == (200,) and r.q.shape == r.e.shape == r.U.shape == (200, 6)
    # Step k at k * dt: every tenth of the 2000 steps of 0.1 ms (to rounding of k * dt).
    np.testing.assert_allclose(r.time, np.arange(200) * 10 * 1e-4, rtol=1e-12, atol=1e-18)
    # The initial error is the scenario's offset: e(0) = q_d(0) - q(0) = offset.
    np.testing.assert_allclose(r.e[0], [0.002, -0.002] * 3, rtol=0, atol=1e-15)
    # The max |e| after the transient in the arrays is at most the metric's (sampled).
    after = r.time >= 0.05
    assert np.all(np.abs(r.e[after]).max(axis=0) <= np.array(r.metrics["max_error_rad"]))
    # IDPD-HC's estimate follows the true load once a tooth is in cut.
    assert np.abs(r.true_load).max() > 1.0
    assert np.abs(r.estimated_load[after] - r.true_load[after]).max() < 0.5 * np.abs(r.true_load).max()


def test_compare_records_a_divergence_and_crosscheck_passes(tmp_path):
    c = millsim.compare(overrides={**SHORT, "controller.kp_per_s2": [1e13, 22500.0, 22500.0, 22500.0, 16900.0, 16900.0]},
                        out=tmp_path)
    assert set(c.diverged) == {"idpd", "idpd-hc"} and c.runs == {}
    report = millsim.crosscheck(samples=5, pinocchio=False)
    assert report["pass"] and report["samples"] == 5


def test_refusals_name_the_key(tmp_path):
    with pytest.raises(millsim.MillsimError, match="timing.duration"):
        millsim.run(overrides={"timing.duration": 1.0}, out=tmp_path)
    with pytest.raises(millsim.MillsimError, match="unknown controller"):
        millsim.run(controller="pid", out=tmp_path)


def test_a_grid_sweep_gives_the_same_rows_on_ray_as_on_the_local_pool(tmp_path):
    pytest.importorskip("ray")
    spec = tmp_path / "spec.toml"
    spec.write_text(
        f'[sweep]\nscenario = "{REPO / "models/paper_scenario.toml"}"\ncontrollers = ["idpd", "idpd-hc"]\n'
        "[set]\ntiming.duration_s = 0.2\ntiming.transient_s = 0.05\n"
        "[grid]\ntiming.control_period_steps = [1, 5]\n"
    )
    tables = {}
    for engine in ("local", "ray"):
        out = tmp_path / engine
        done = cli("sweep", str(spec), "--engine", engine, "--jobs", "2", "--out", str(out))
        assert done.returncode == 0, done.stdout + done.stderr
        tables[engine] = (out / "results.csv").read_text()
    assert tables["ray"] == tables["local"]
    assert len(tables["local"].splitlines()) == 5
