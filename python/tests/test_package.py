"""The Python package `millsim` (python/millsim_py, installed by python/setup.sh): its runs
are the CLI's bit for bit, its arrays describe the run, and `millsim sweep --engine ray`
gives the rows of the local pool.

The binary is `target/release/millsim` (built by `cargo test --release`, which the README's
test command runs first)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import millsim
from conftest import free_port

REPO = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
BINARY = TARGET / "release" / "millsim"
SHORT = {"timing.duration_s": 0.2, "timing.transient_s": 0.05}


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    if not BINARY.exists():
        subprocess.run(["cargo", "build", "--release"], cwd=REPO, check=True)
    return subprocess.run([str(BINARY), *args], capture_output=True, text=True, cwd=cwd)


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


def test_two_threads_may_make_the_first_run_at_once(tmp_path):
    # In a fresh interpreter: the first run checks the environment once, and the thread
    # that waits for that check must not hold the GIL (they hung for good).
    script = (
        "import sys, threading, millsim\n"
        "out = sys.argv[1]\n"
        "def go(i):\n"
        "    millsim.run(overrides={'timing.duration_s': 0.05, 'timing.transient_s': 0.0},\n"
        "                out=f'{out}/t{i}', log=None)\n"
        "threads = [threading.Thread(target=go, args=(i,)) for i in range(2)]\n"
        "[t.start() for t in threads]\n"
        "[t.join() for t in threads]\n"
    )
    done = subprocess.run([sys.executable, "-c", script, str(tmp_path)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    for i in range(2):
        assert (tmp_path / f"t{i}" / "metrics.json").is_file()


def test_a_log_named_dir_is_that_file(tmp_path, monkeypatch):
    # "dir" is the native call's word for compare's one log per controller.
    monkeypatch.chdir(tmp_path)
    millsim.run(overrides=SHORT, out=tmp_path / "o", log="dir")
    assert (tmp_path / "dir").is_file()
    assert not (tmp_path / "o" / "idpd-hc.mcap").exists()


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


def test_a_urdf_arm_along_a_part_program_by_name_equals_the_cli(tmp_path):
    root = Path(sys.prefix) / "lib/python3.11/site-packages/cmeel.prefix/share"
    ur10 = root / "example-robot-data/robots/ur_description/urdf/ur10_robot.urdf"
    if not ur10.exists():
        pytest.skip(f"{ur10} missing: python/setup.sh --test installs example-robot-data")
    pocket = REPO / "tests/fixtures/gcode/pocket.nc"
    overrides = {"timing.duration_s": 0.3}
    r = millsim.run(controller="idpd-hc", overrides=overrides, out=tmp_path / "py",
                    robot=ur10, tool_link="tool0", path=pocket)
    done = cli("run", "--controller", "idpd-hc", "--no-log", "--robot", str(ur10),
               "--tool-link", "tool0", "--path", str(pocket), "--set", "timing.duration_s=0.3",
               "--out", str(tmp_path / "cli"))
    assert done.returncode == 0, done.stdout + done.stderr
    assert r.metrics_json == (tmp_path / "cli" / "metrics.json").read_text()
    # The path is the program's (its N numbers) and the plant is MuJoCo's import of UR10.
    assert r.metrics["path_lines"][0]["line"] == 30  # N30, the plunge after the rapid
    assert (tmp_path / "py" / "ur10_plant.xml").exists()
    with pytest.raises(TypeError, match="tool_link: expected a str, got int"):
        millsim.run(robot=ur10, tool_link=0, out=tmp_path / "bad")


def test_refusals_name_the_key(tmp_path):
    with pytest.raises(millsim.MillsimError, match="timing.duration"):
        millsim.run(overrides={"timing.duration": 1.0}, out=tmp_path)
    with pytest.raises(millsim.MillsimError, match="unknown controller"):
        millsim.run(controller="pid", out=tmp_path)


@pytest.mark.parametrize("overrides,words", [
    ([("timing.duration_s", 1.0)], "overrides: expected a mapping of dotted scenario keys"),
    ({1: 2.0}, "overrides: keys are dotted scenario keys (str), got 1"),
    ({"timing.duration_s": "fast"},
     "overrides['timing.duration_s']: expected a float, got string \"fast\""),
    ({"timing.control_period_steps": 1.5},
     "overrides['timing.control_period_steps']: expected an int, got floating point `1.5`"),
])
def test_a_wrong_override_type_is_a_type_error_in_python_words(tmp_path, overrides, words):
    with pytest.raises(TypeError) as error:
        millsim.run(overrides=overrides, out=tmp_path)
    assert words in str(error.value), str(error.value)
    assert "--set" not in str(error.value)


def grid_spec(tmp_path: Path, periods: str,
              controllers: str = '"idpd", "idpd-hc"') -> Path:
    spec = tmp_path / "spec.toml"
    spec.write_text(
        f'[sweep]\nscenario = "{REPO / "models/paper_scenario.toml"}"\ncontrollers = [{controllers}]\n'
        "[set]\ntiming.duration_s = 0.2\ntiming.transient_s = 0.05\n"
        f"[grid]\ntiming.control_period_steps = [{periods}]\n"
    )
    return spec


@pytest.mark.xdist_group("ray")
def test_a_grid_sweep_gives_the_same_rows_on_ray_as_on_the_local_pool(tmp_path, ray_address):
    """A controller written in Python among them: its module imports from the sweep's
    directory in every worker, Ray's included."""
    python_idpd = "python:examples.python_controller:Idpd"
    spec = grid_spec(tmp_path, "1, 5", f'"idpd", "idpd-hc", "{python_idpd}"')
    tables = {}
    for engine, join in (("local", []), ("ray", ["--address", ray_address])):
        out = tmp_path / engine
        done = cli("sweep", str(spec), "--engine", engine, "--jobs", "2", *join, "--out", str(out),
                   cwd=REPO)
        assert done.returncode == 0, done.stdout + done.stderr
        tables[engine] = (out / "results.csv").read_text()
    assert tables["ray"] == tables["local"]
    lines = tables["local"].splitlines()
    assert len(lines) == 7
    assert sum(python_idpd in line for line in lines) == 2, lines


def ray_sweep_until(spec: Path, out: Path, rows: int, address: str) -> subprocess.Popen:
    """A `millsim sweep --engine ray --address ADDRESS` of `spec` into `out` (a cluster of
    two CPUs: two actors, as `--jobs 2` on a local Ray), once at least `rows`
    points have their `result.json` (the table, rewritten at most once a second, exists from
    the first: waiting for its rows let points that reuse one planned path all finish
    before the first rewrite)."""
    sweep = subprocess.Popen(
        [str(BINARY), "sweep", str(spec), "--engine", "ray", "--address", address,
         "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    table = out / "results.csv"
    deadline = time.monotonic() + 120
    while not (table.is_file() and len(list(out.glob("points/*/result.json"))) >= rows):
        assert time.monotonic() < deadline and sweep.poll() is None, "no rows from Ray"
        time.sleep(0.005)
    return sweep


@pytest.mark.xdist_group("ray")
def test_a_ray_sweep_that_cannot_join_its_cluster_says_so_in_one_line(tmp_path):
    """An address where nothing listens (a port just bound and released): refused at once,
    where Ray alone would retry it for minutes."""
    pytest.importorskip("ray")
    spec = grid_spec(tmp_path, "1, 5")
    address = f"127.0.0.1:{free_port()}"
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    started = time.monotonic()
    done = subprocess.run(
        [str(BINARY), "sweep", str(spec), "--engine", "ray", "--address", address,
         "--out", str(tmp_path / "out")],
        capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 1, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert f"cannot join the Ray cluster at '{address}': nothing answers at {address}" in lines[0]
    # Well inside millsim_ray's 60 s connect timeout, the other way a join gives up.
    assert time.monotonic() - started < 30, lines[0]
    assert "4 runs unfinished" in lines[0]
    # Nothing was recorded: the same sweep on the local pool computes every point.
    local = cli("sweep", str(spec), "--out", str(tmp_path / "out"))
    assert local.returncode == 0, local.stdout + local.stderr
    assert "4 computed now, 0 finished before" in local.stdout


@pytest.mark.xdist_group("ray")
def test_ctrl_c_on_a_ray_sweep_keeps_a_consistent_table(tmp_path, ray_address):
    # 16 points, 32 runs: enough that the interrupt after 3 rows lands mid-sweep (the rest
    # takes seconds on two workers), few enough that the two local sweeps below are short.
    points = 16
    runs = 2 * points
    spec = grid_spec(tmp_path, ", ".join(str(k) for k in range(1, points + 1)))
    out = tmp_path / "out"
    sweep = ray_sweep_until(spec, out, rows=3, address=ray_address)
    table = out / "results.csv"
    sweep.send_signal(signal.SIGINT)
    stdout, stderr = sweep.communicate(timeout=120)
    assert sweep.returncode == 130, stdout + stderr
    rows = table.read_text().splitlines()[1:]
    assert 3 <= len(rows) < runs, stderr
    finished = [p for p in (out / "points").iterdir() if (p / "result.json").is_file()]
    assert len(finished) == len(rows)
    for row in rows:
        point = out / "points" / row.split(",")[0]
        assert (point / "metrics.json").is_file(), row
        assert ",completed," in row
    # The local pool computes the rest, and the whole table is a fresh local sweep's.
    rest = cli("sweep", str(spec), "--out", str(out))
    assert rest.returncode == 0, rest.stdout + rest.stderr
    assert f"{runs - len(rows)} computed now, {len(rows)} finished before" in rest.stdout
    fresh = cli("sweep", str(spec), "--out", str(tmp_path / "fresh"))
    assert fresh.returncode == 0, fresh.stdout + fresh.stderr
    assert table.read_text() == (tmp_path / "fresh" / "results.csv").read_text()


def test_the_example_script_runs(tmp_path):
    done = subprocess.run([sys.executable, str(REPO / "examples" / "python_run.py")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert any(line.startswith("idpd-hc  tool rms") for line in lines), done.stdout
    table = lines[lines.index("coefficient scale   idpd [mm]   idpd-hc [mm]") + 1:]
    assert [float(line.split()[0]) for line in table] == [0.5, 1.0, 1.5], done.stdout
    # IDPD-HC does not read the coefficients: its error is the same at every scale.
    assert len({line.split()[2] for line in table}) == 1, done.stdout


@pytest.mark.xdist_group("ray")
def test_a_killed_ray_actor_is_a_crashed_row_and_the_sweep_goes_on(tmp_path, ray_address):
    # 12 points, 24 runs: the kill after 3 rows leaves about 20 queued behind the actor.
    points = 12
    runs = 2 * points
    spec = grid_spec(tmp_path, ", ".join(str(k) for k in range(1, points + 1)))
    out = tmp_path / "out"
    sweep = ray_sweep_until(spec, out, rows=3, address=ray_address)
    table = out / "results.csv"
    actors = subprocess.run(["pgrep", "-f", "ray::Runner"], capture_output=True, text=True)
    pids = [int(p) for p in actors.stdout.split()]
    assert pids, "no Ray actor process found"
    os.kill(pids[0], signal.SIGKILL)
    stdout, stderr = sweep.communicate(timeout=300)
    assert sweep.returncode == 0, stdout + stderr
    rows = table.read_text().splitlines()[1:]
    assert len(rows) == runs
    outcomes = [next(o for o in ("completed", "crashed") if f",{o}," in row) for row in rows]
    # The runs the actor held crashed: the one running and the one queued behind it
    # (millsim_ray.DEPTH = 2 calls per actor) when Ray had already pushed it to the actor,
    # which depends on timing; every other run completed on the restarted actor.
    assert outcomes.count("crashed") <= 2, rows
    rerun = cli("sweep", str(spec), "--out", str(out))
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    crashed = outcomes.count("crashed")
    if crashed:
        message = next(row for row in rows if ",crashed," in row)
        assert "the Ray actor died during this run" in message, message
    assert f"{crashed} computed now, {runs - crashed} finished before" in rerun.stdout


def test_the_notebook_runs_headless(tmp_path):
    import nbclient
    import nbformat

    notebook = nbformat.read(REPO / "examples" / "python_study.ipynb", as_version=4)
    client = nbclient.NotebookClient(notebook, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError naming the cell on any error
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "idpd-hc  tool rms" in text, text
    assert any("image/png" in o.get("data", {}) for o in outputs), "Fig. 7 is not shown"
    assert (tmp_path / "fig7.png").is_file()
    table = text[text.index("scale   idpd [mm]   idpd-hc [mm]"):].splitlines()[1:]
    assert [float(line.split()[0]) for line in table] == [0.5, 0.75, 1.0, 1.25, 1.5], text
    # IDPD-HC does not read the coefficients: the same error at every scale.
    assert len({line.split()[2] for line in table}) == 1, text
    # IDPD's error grows as its coefficients leave the plant's (scale 1).
    idpd = [float(line.split()[1]) for line in table]
    assert idpd[2] == min(idpd), text
