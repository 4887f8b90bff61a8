"""What the Python tests share: one Ray cluster for the whole test session.

Each `millsim sweep --engine ray` without `--address` starts a Ray of its own, 3-5 s here
before its first run. The Ray tests instead join one head node started once, the first time
a test asks for `ray_address`, and stopped when the session ends. The Ray tests are one
xdist group (`@pytest.mark.xdist_group("ray")`, python/tests/pytest.ini runs
`--dist loadgroup`), so they run on one worker and that worker's session starts the only
Ray of the run.

The head is `ray start --head --block`: it holds its processes in the foreground and stops
them on SIGTERM, so no other cluster of the machine is touched (`ray stop` would stop them
all). Its token (RAY_AUTH_TOKEN) is in the environment of the session's processes. Its
workers get OPENBLAS_NUM_THREADS=1, what the millsim parent gives a local Ray's (docs/sweep.md:
a running cluster's workers have the environment of its `ray start`).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest

# How long the head may take to listen (it took 2-4 s here).
RAY_START_TIMEOUT_S = 60.0
# The cluster's CPUs: one actor each, as a local Ray started by `--jobs 2`.
RAY_CPUS = 2


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


# How `millsim ... --live` announces its address on stderr, before the run starts.
LIVE_ANNOUNCED = re.compile(r"live view on ws://127\.0\.0\.1:(\d+)")


def start_live(binary: Path, *args: str, announce_timeout_s: float = 60.0) -> tuple[subprocess.Popen, int]:
    """`BINARY ARGS --live 127.0.0.1:0 --realtime`, a paced live run on a free port: the process
    and the port it announced."""
    process = subprocess.Popen(
        [str(binary), *args, "--live", "127.0.0.1:0", "--realtime"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )
    assert process.stderr is not None
    deadline = time.monotonic() + announce_timeout_s
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        found = LIVE_ANNOUNCED.search(line)
        if found:
            return process, int(found.group(1))
        if not line and process.poll() is not None:
            break
    process.kill()
    pytest.fail(f"millsim announced no live view: {process.stderr.read()}")


@pytest.fixture(scope="session")
def ray_address():
    """The address (`HOST:PORT`) of this session's Ray head node, for `--address`."""
    pytest.importorskip("ray")
    ray_command = Path(sys.executable).parent / "ray"
    port = free_port()
    # Short and under /tmp: Ray's socket paths live under its temp dir (a path limit of
    # about 100 characters).
    temp_dir = tempfile.mkdtemp(prefix="ray-", dir="/tmp")
    log = open(Path(temp_dir) / "head.log", "w")
    # Ray 2.60 starts a head with token authentication: its drivers (the sweeps' millsim_ray,
    # children of the tests) must present the head's token, which without these variables
    # they did not (the GCS refused them with InvalidAuthToken until the 60 s timeout).
    auth = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": uuid.uuid4().hex}
    saved = {name: os.environ.get(name) for name in auth}
    os.environ.update(auth)
    head = subprocess.Popen(
        [str(ray_command), "start", "--head", "--block", f"--port={port}",
         f"--num-cpus={RAY_CPUS}", "--include-dashboard=false", "--disable-usage-stats",
         f"--temp-dir={temp_dir}"],
        stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    try:
        deadline = time.monotonic() + RAY_START_TIMEOUT_S
        while not listening(port):
            if head.poll() is not None or time.monotonic() > deadline:
                pytest.fail("the session's Ray head did not start: "
                            f"{(Path(temp_dir) / 'head.log').read_text()}")
            time.sleep(0.1)
        yield f"127.0.0.1:{port}"
    finally:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()
        # Whatever of the head's session outlived it (its own session: nothing else is in it).
        try:
            os.killpg(head.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        log.close()
        shutil.rmtree(temp_dir, ignore_errors=True)
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
