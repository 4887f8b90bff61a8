"""millsim's MCAP run logs, read with the official `mcap` package and its protobuf decoder.

`millsim compare --duration 0.3` writes `idpd.mcap`, `idpd-hc.mcap` and `metrics.json`;
here, independently of the Rust reader:

- every channel decodes with the schema embedded in the file (protobuf descriptors), and
  /step has one message per plant step, steps 0, 1, 2, ... in order, each with all five
  groups (joints, reference, control, cutting, tool);
- the metrics recomputed in Python from the logged messages alone (per-joint RMS and max of
  e after the transient and overall, convergence time, tool position and orientation errors
  from the logged poses, the load-estimate errors, the IDPD-HC self-check) equal those
  millsim wrote to metrics.json;
- the metadata, attachments and 3D topics are there;
- a run stopped with SIGINT midway exits non-zero without a panic, and its file (written as
  `idpd-hc.mcap.incomplete-<pid>` while the run goes on) is renamed to `idpd-hc.mcap`, opens,
  reads to its last message and says it was interrupted;
- a run killed with SIGKILL leaves `idpd-hc.mcap.incomplete-<pid>` (and no `idpd-hc.mcap`), a
  file without summary whose closed chunks still read back, /step from step 0 without a gap.

The binary is `target/release/millsim` (built by `cargo test --release`, which the README's
test command runs first); it is built here when missing.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from collections import defaultdict
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

REPO = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
BINARY = TARGET / "release" / "millsim"

STEP_TOPIC = "/step"
STEP_SCHEMA = "millsim.Step"
GROUPS = ("joints", "reference", "control", "cutting", "tool")
DURATION_S = 0.3
# The same numbers summed in another order (Python's float loop against the Rust
# accumulator; numpy is not used so the order is the file's): a few ulps of 1e-16 per
# term over 3000 terms. 1e-12 relative is far above that and far below any real change.
REL_TOL = 1e-12
# The convergence time picks one logged time: it must be equal exactly.


def millsim() -> Path:
    if not BINARY.exists():
        subprocess.run(["cargo", "build", "--release"], cwd=REPO, check=True)
    return BINARY


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("compare")
    run = subprocess.run(
        [str(millsim()), "compare", "--duration", str(DURATION_S), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    return out


def read(path: Path) -> dict:
    """Every message decoded, by topic, plus metadata, attachments and the summary."""
    messages = defaultdict(list)
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
            messages[channel.topic].append((schema.name, message.log_time, decoded))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    return {
        "messages": messages,
        "metadata": metadata,
        "attachments": attachments,
        "summary": summary,
    }


def logs(compare_dir: Path) -> dict:
    return {name: read(compare_dir / f"{name}.mcap") for name in ("idpd", "idpd-hc")}


@pytest.fixture(scope="module")
def decoded(compare_dir) -> dict:
    return logs(compare_dir)


@pytest.fixture(scope="module")
def metrics(compare_dir) -> dict:
    return json.loads((compare_dir / "metrics.json").read_text())


def check_steps(log: dict, steps: int) -> None:
    entries = log["messages"][STEP_TOPIC]
    assert len(entries) == steps
    for k, (name, log_time, m) in enumerate(entries):
        assert name == STEP_SCHEMA
        assert m.step == k, k
        # Log time is the simulated time in ns.
        assert log_time == round(m.time * 1e9), k
        assert all(m.HasField(group) for group in GROUPS), k


def group(log: dict, name: str) -> list:
    """One group of every /step message, in step order."""
    return [getattr(m, name) for _, _, m in log["messages"][STEP_TOPIC]]


def test_every_channel_decodes_with_one_message_per_step(decoded, metrics):
    for controller, log in decoded.items():
        steps = metrics["runs"][controller]["steps"]
        assert steps == round(DURATION_S / 1e-4)
        check_steps(log, steps)
        summary = log["summary"]
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {STEP_TOPIC, "/run/status", "/tf", "/scene"}
        assert len(summary.chunk_indexes) > 1
        # The default: uncompressed chunks (see docs/benchmarks.md).
        assert all(c.compression == "" for c in summary.chunk_indexes)
        assert summary.statistics.message_count == sum(
            len(v) for v in log["messages"].values()
        )
        # 3D topics: /tf at 50 Hz of simulated time, one scene.
        tf = log["messages"]["/tf"]
        assert len(tf) == math.ceil(steps / 200)
        assert tf[0][0] == "foxglove.FrameTransforms"
        frames = {t.child_frame_id for t in tf[0][2].transforms}
        assert {f"link{i}" for i in range(1, 7)} | {"tool_tip", "tool_tip_desired"} <= frames
        assert all(t.parent_frame_id == "base_link" for t in tf[0][2].transforms)
        (scene,) = log["messages"]["/scene"]
        assert scene[0] == "foxglove.SceneUpdate"
        ids = {e.id for e in scene[2].entities}
        assert {"link1", "link6", "tool", "workpiece", "tool_path"} <= ids
        (status,) = log["messages"]["/run/status"]
        assert status[2].outcome == "completed" and status[2].steps == steps
        check_frames_follow_the_plant(log)


# Our forward kinematics (the /tf frames, from the logged q) against MuJoCo's tool site
# (the tool pose the plant reported): two double-precision implementations of the same
# chain of 7 transforms, O(1 m), agree to ~1e-15 m; 1e-12 still catches any wrong frame.
FRAME_TOL = 1e-12


def check_frames_follow_the_plant(log: dict) -> None:
    tool = {m.step: m.tool for _, _, m in log["messages"][STEP_TOPIC]}
    step_at = {round(m.time * 1e9): m.step for _, _, m in log["messages"][STEP_TOPIC]}
    for _, log_time, tf in log["messages"]["/tf"]:
        step = step_at[log_time]
        frames = {t.child_frame_id: t for t in tf.transforms}
        for name, pose in (
            ("tool_tip", tool[step].actual),
            ("tool_tip_desired", tool[step].desired),
        ):
            t, p, q = frames[name], pose.position, pose.orientation
            for a, b in zip(
                (t.translation.x, t.translation.y, t.translation.z), (p.x, p.y, p.z)
            ):
                assert abs(a - b) < FRAME_TOL, (name, step, a, b)
            # q and -q are the same rotation.
            r = t.rotation
            dot = r.x * q.x + r.y * q.y + r.z * q.z + r.w * q.w
            assert abs(abs(dot) - 1.0) < FRAME_TOL, (name, step, dot)


def test_metadata_and_attachments_describe_the_run(decoded):
    for controller, log in decoded.items():
        run = log["metadata"]["millsim"]
        assert run["controller"] == controller
        for key in ("millsim_version", "mujoco_version", "git_commit", "scenario", "seed"):
            assert run[key], key
        assert run["mujoco_version"] == "4.0.1"
        assert log["metadata"]["outcome"]["outcome"] == "completed"
        for name in (
            "table1_milling_robot.xml",
            "table1_milling_robot.urdf",
            "table1_robot.toml",
            "scenario.toml",
        ):
            assert log["attachments"][name], name
        assert b"<mujoco" in log["attachments"]["table1_milling_robot.xml"]


def rms(values: list[float]) -> float:
    total = 0.0
    for v in values:
        total += v * v
    return math.sqrt(total / len(values)) if values else math.nan


def quaternion_angle(a, b) -> float:
    """2 atan2(|v|, |w|) of a * conj(b), as millsim defines the orientation error."""
    aw, ax, ay, az = a.w, a.x, a.y, a.z
    bw, bx, by, bz = b.w, -b.x, -b.y, -b.z
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    return 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))


def close(a: float, b: float) -> bool:
    return abs(a - b) <= REL_TOL * max(abs(a), abs(b))


def recomputed_metrics(log: dict, transient_s: float) -> dict:
    times = [m.time for _, _, m in log["messages"][STEP_TOPIC]]
    joints, reference, control, cutting, tool = (group(log, name) for name in GROUPS)
    dof = len(joints[0].error)
    after = [k for k, t in enumerate(times) if t >= transient_s]
    for j, r in zip(joints, reference):
        # The logged e is q_d - q of the logged q and q_d.
        assert list(j.error) == [d - q for d, q in zip(r.position, j.position)]

    def norm(a, b) -> float:
        return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))

    def xyz(v) -> tuple:
        return (v.x, v.y, v.z)

    position = [norm(xyz(t.actual.position), xyz(t.desired.position)) for t in tool]
    orientation = [quaternion_angle(t.actual.orientation, t.desired.orientation) for t in tool]
    force = [
        norm(xyz(c.wrench_estimate_base.force), xyz(w.wrench_base.force))
        for c, w in zip(control, cutting)
    ]
    moment = [
        norm(xyz(c.wrench_estimate_base.moment), xyz(w.wrench_base.moment))
        for c, w in zip(control, cutting)
    ]
    worst = [max(abs(e) for e in j.error) for j in joints]
    unconverged = [t for t, w in zip(times, worst) if w > 0.05 * worst[0]]
    last = unconverged[-1] if unconverged else 0.0
    reconstruction = [
        c.reconstruction_rel_error for c in control if c.HasField("reconstruction_rel_error")
    ]
    return {
        "steps": len(joints),
        "rms_error_rad": [rms([joints[k].error[i] for k in after]) for i in range(dof)],
        "max_error_rad": [max(abs(joints[k].error[i]) for k in after) for i in range(dof)],
        "rms_error_overall_rad": [rms([j.error[i] for j in joints]) for i in range(dof)],
        "max_error_overall_rad": [max(abs(j.error[i]) for j in joints) for i in range(dof)],
        "convergence_time_s": None if last >= times[-1] else last,
        "tool_position_rms_mm": 1e3 * rms([position[k] for k in after]),
        "tool_position_max_mm": 1e3 * max(position[k] for k in after),
        "tool_orientation_rms_mrad": 1e3 * rms([orientation[k] for k in after]),
        "tool_orientation_max_mrad": 1e3 * max(orientation[k] for k in after),
        "wrench_force_error_rms_n": rms([force[k] for k in after]),
        "wrench_moment_error_rms_nm": rms([moment[k] for k in after]),
        "reconstruction_rel_error_max": max(reconstruction) if reconstruction else None,
    }


def test_metrics_recomputed_from_the_file_equal_millsims(decoded, metrics):
    for controller, log in decoded.items():
        written = metrics["runs"][controller]
        transient = float(log["metadata"]["millsim"]["transient_s"])
        assert transient == written["transient_s"]
        ours = recomputed_metrics(log, transient)
        assert ours["steps"] == written["steps"]
        for key, value in ours.items():
            theirs = written[key]
            if isinstance(value, list):
                assert len(value) == len(theirs)
                for i, (a, b) in enumerate(zip(value, theirs)):
                    assert close(a, b), f"{controller} {key}[{i}]: {a!r} vs {b!r}"
            elif value is None or key in ("steps", "convergence_time_s"):
                assert value == theirs, f"{controller} {key}: {value!r} vs {theirs!r}"
            else:
                assert close(value, theirs), f"{controller} {key}: {value!r} vs {theirs!r}"


def incomplete(log: Path, process) -> Path:
    """Where `process` writes `log` until the log is finished."""
    return log.with_name(f"{log.name}.incomplete-{process.pid}")


def wait_for_log(process, log: Path, ready, what: str) -> None:
    """Polls the running `process` every 20 ms until `ready(size of log)`, 120 s at most."""
    deadline = time.monotonic() + 120
    while not (log.exists() and ready(log.stat().st_size)):
        assert process.poll() is None, f"the run ended before it was {what}"
        assert time.monotonic() < deadline, "the log never grew"
        time.sleep(0.02)


def test_an_interrupted_run_finishes_its_file(tmp_path):
    out = tmp_path / "interrupted"
    log = out / "idpd-hc.mcap"
    process = subprocess.Popen(
        [str(millsim()), "run", "--duration", "30", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # Midway: once the file exists and has grown twice (whole chunks are on disk).
        sizes = []

        def grown_twice(size: int) -> bool:
            if not sizes or size > sizes[-1]:
                sizes.append(size)
            return len(sizes) >= 3

        wait_for_log(process, incomplete(log, process), grown_twice, "interrupted")
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode != 0, stdout + stderr
    # Finished, so under its final name.
    assert not incomplete(log, process).exists()
    assert "interrupted" in stderr, stderr
    assert "panicked" not in stdout + stderr
    result = read(log)
    (status,) = result["messages"]["/run/status"]
    steps = status[2].steps
    assert status[2].outcome == "interrupted"
    assert 0 < steps < status[2].planned_steps == 300_000
    assert result["metadata"]["outcome"]["outcome"] == "interrupted"
    check_steps(result, steps)
    # Read to the last message: the last step is there.
    assert result["messages"][STEP_TOPIC][-1][2].step == steps - 1
    written = json.loads((out / "metrics.json").read_text())
    assert written["runs"]["idpd-hc"]["outcome"] == "interrupted"
    assert written["runs"]["idpd-hc"]["steps"] == steps


def test_a_hard_kill_loses_at_most_the_open_chunk(tmp_path):
    """SIGKILL: no summary, but every chunk closed before the kill reads back whole."""
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    out = tmp_path / "killed"
    process = subprocess.Popen(
        [str(millsim()), "run", "--duration", "30", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    # Never finished: left under the name that says so.
    log = incomplete(out / "idpd-hc.mcap", process)
    try:
        # Several chunks (1 MiB uncompressed each, ~0.1 s of simulated time) on disk.
        wait_for_log(process, log, lambda size: size > 4 << 20, "killed")
        process.kill()
        process.wait(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert not (out / "idpd-hc.mcap").exists()
    steps = defaultdict(list)
    with log.open("rb") as f:
        try:
            # Chunks are decompressed into their messages as they come.
            for record in StreamReader(f).records:
                if isinstance(record, Message):
                    steps[record.channel_id].append(record.log_time)
        except Exception:  # the open chunk: its header is still a placeholder
            pass
    # /step from step 0 without a gap through the last closed chunk (more than 4 MiB of
    # ~1 kB steps); /tf has one message per 200 steps, /scene one.
    per_step = [times for times in steps.values() if len(times) > 100]
    assert len(per_step) == 1
    (times,) = per_step
    assert len(times) > 3000
    # Simulated time in ns: steps of 0.1 ms (MuJoCo's summed time rounds to the ns).
    assert all(abs(t - k * 100_000) <= 1 for k, t in enumerate(times))
