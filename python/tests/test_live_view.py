"""The live view: `millsim run --live` and `compare --live` serve the run over the Foxglove
WebSocket protocol while it runs. A client (Python's `websockets`, subprotocol
`foxglove.sdk.v1`) checks the advertised channels and decodes messages of each with the
schemas the server advertises, and reads the server's clock (`Time` messages: the server
declares the `time` capability, so Foxglove stamps every message with that clock); after the
run no port is left open; a port in use is a one-line error before anything is written.

The binary is `target/release/millsim` (built by `cargo test --release`)."""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from conftest import listening, start_live

REPO = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
BINARY = TARGET / "release" / "millsim"
SUBPROTOCOL = "foxglove.sdk.v1"
# The longest a client watches a run (they end within a few seconds).
WATCH_LIMIT_S = 30.0


def start(tmp_path: Path, *args: str) -> tuple[subprocess.Popen, int]:
    return start_live(BINARY, *args, "--out", str(tmp_path / "out"), announce_timeout_s=30)


def decoder(channel: dict):
    """A protobuf class of the channel's advertised schema (a FileDescriptorSet, base64)."""
    assert channel["encoding"] == "protobuf" and channel["schemaEncoding"] == "protobuf"
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


@dataclass
class Watched:
    channels: dict[str, dict]  # by topic
    received: dict[str, list]  # by topic: (log time, decoded message, the clock when it came)
    clock: list[int]  # the server's Time messages, ns, in order
    capabilities: list[str]


def watch(port: int, seconds: float = WATCH_LIMIT_S) -> Watched:
    """Subscribes to every channel until the server closes (the run ended) or for `seconds`;
    the channels, the decoded messages and the server's clock.
    Watching to the end, not for a fixed time: on a loaded machine (the tests run on every
    core) the client may subscribe a second late, and still sees the rest of the run."""
    channels: dict[int, dict] = {}
    received: dict[str, list] = {}
    clock: list[int] = []
    capabilities: list[str] = []
    with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL]) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        while not channels:
            message = json.loads(ws.recv(timeout=10))
            if message["op"] == "serverInfo":
                capabilities = message["capabilities"]
            if message["op"] == "advertise":
                channels = {c["id"]: c for c in message["channels"]}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": k, "channelId": c} for k, c in enumerate(channels)]}))
        by_subscription = dict(enumerate(channels.values()))
        classes = {c["topic"]: decoder(c) for c in channels.values()}
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                frame = ws.recv(timeout=max(end - time.monotonic(), 0.01))
            except (TimeoutError, ConnectionClosed):
                break
            if not isinstance(frame, bytes):
                continue
            if frame[0] == 2:  # Time
                assert len(frame) == 9
                clock.append(struct.unpack_from("<Q", frame, 1)[0])
                continue
            opcode, subscription, log_time = struct.unpack_from("<BIQ", frame)
            assert opcode == 1  # MessageData
            topic = by_subscription[subscription]["topic"]
            decoded = classes[topic].FromString(frame[13:])
            received.setdefault(topic, []).append((log_time, decoded, clock[-1] if clock else None))
    return Watched({c["topic"]: c for c in channels.values()}, received, clock, capabilities)


def test_a_run_is_served_live_and_its_port_closes(tmp_path):
    started = time.monotonic()
    process, port = start(tmp_path, "run", "--controller", "idpd-hc", "--duration", "2.5")
    watched = watch(port)
    channels, received = watched.channels, watched.received
    process.wait(timeout=60)
    wall = time.monotonic() - started
    assert process.returncode == 0, process.stderr.read()
    assert {t: c["schemaName"] for t, c in channels.items()} == {
        "/step": "millsim.Step", "/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate"}
    # 50 Hz of simulated time, paced to the wall clock: 125 in the run's 2.5 s, of which the
    # client sees those after it subscribed (at least 0.9 s of them).
    steps = received["/step"]
    assert len(steps) > 45, len(steps)
    times = [m.time for _, m, _ in steps]
    assert times == sorted(times) and times[-1] > times[0]
    log_time, first, _ = steps[0]
    assert log_time == round(first.time * 1e9)
    # The clock is the simulated time, sent before each batch: every message comes at a
    # clock equal to its log time (what Foxglove then takes as its receive time), and the
    # clock advances with the run.
    assert "time" in watched.capabilities
    assert all(log == at for messages in received.values() for log, _, at in messages)
    assert watched.clock == sorted(watched.clock) and len(set(watched.clock)) >= len(steps)
    assert watched.clock[-1] - watched.clock[0] >= 0.9e9
    assert len(first.joints.position) == 6 and len(first.joints.error) == 6
    assert first.cutting.spindle_angle != 0.0 or first.step == 0
    transforms = received["/tf"][-1][1].transforms
    assert {"tool_tip", "tool_tip_desired"} <= {t.child_frame_id for t in transforms}
    assert {t.parent_frame_id for t in transforms} == {"base_link"}
    # The scene goes out again every second of wall time for viewers that join late.
    scene = received["/scene"][0][1]
    assert len(scene.entities) > 5 and all(e.frame_id for e in scene.entities)
    # Paced: 2.5 s of simulated time took at least that long.
    assert wall >= 2.5
    # The log is written as without --live.
    assert (tmp_path / "out" / "idpd-hc.mcap").stat().st_size > 0
    assert not listening(port)


def test_compare_serves_one_channel_set_per_controller(tmp_path):
    # 1.5 s paced per controller: the client has over a second to connect and subscribe (a
    # loaded CI machine took 0.46 s of a 0.6 s run) and still sees more than ten messages.
    process, port = start(tmp_path, "compare", "--controllers", "idpd,idpd-hc", "--duration",
                          "1.5", "--no-log")
    watched = watch(port)
    channels, received = watched.channels, watched.received
    process.wait(timeout=60)
    assert process.returncode == 0, process.stderr.read()
    assert set(channels) == {f"/{c}/{t}" for c in ["idpd", "idpd-hc"] for t in ["step", "tf", "scene"]} | {
        "/step", "/tf", "/scene"}
    # The first controller runs while the client watches, the second after it; both are seen.
    assert len(received.get("/idpd/step", [])) > 10
    assert len(received.get("/idpd-hc/step", [])) > 50
    # The plain topics carry the controller running now (what the layout of one run shows):
    # each of its messages is the same as the running controller's own.
    own = sorted((log, m.SerializeToString()) for c in ["idpd", "idpd-hc"] for log, m, _ in received[f"/{c}/step"])
    plain = sorted((log, m.SerializeToString()) for log, m, _ in received["/step"])
    assert plain == own
    assert len(received["/scene"]) >= 2  # each run sends its scene on them at its start
    # Each run's clock starts again at 0: the clock goes back once, where the second begins.
    backs = [k for k in range(1, len(watched.clock)) if watched.clock[k] < watched.clock[k - 1]]
    assert len(backs) == 1, backs
    assert all(log == at for messages in received.values() for log, _, at in messages)
    assert not listening(port)


def test_a_port_in_use_is_one_line_and_nothing_is_written(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        done = subprocess.run(
            [str(BINARY), "run", "--duration", "0.3", "--live", f"127.0.0.1:{port}",
             "--out", str(tmp_path / "out")],
            capture_output=True, text=True,
        )
    assert done.returncode == 1
    assert done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith(f"error: --live 127.0.0.1:{port}: cannot serve there: ")
    assert "Address already in use" in done.stderr
    assert not (tmp_path / "out").exists()


def test_a_malformed_address_is_a_usage_error():
    done = subprocess.run([str(BINARY), "run", "--live", "localhost"], capture_output=True,
                          text=True)
    assert done.returncode == 2
    assert done.stderr == "error: --live localhost: expected HOST:PORT, such as 127.0.0.1:8765\n"
    realtime_alone = subprocess.run([str(BINARY), "run", "--realtime"], capture_output=True,
                                    text=True)
    assert realtime_alone.returncode == 2 and "--live" in realtime_alone.stderr


def test_a_bad_scenario_is_refused_before_a_live_view_is_announced(tmp_path):
    done = subprocess.run(
        [str(BINARY), "run", "--duration", "-1", "--live", "127.0.0.1:0", "--out", str(tmp_path / "out")],
        capture_output=True, text=True,
    )
    assert done.returncode == 1, done.stderr
    assert "live view on" not in done.stderr, done.stderr
    assert done.stderr.count("\n") == 1 and "duration_s" in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()
