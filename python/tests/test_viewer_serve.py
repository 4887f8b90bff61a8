"""python/viewer/serve.py's command line: it prints the page's URL for a log or for a live
run, and refuses what it cannot serve in one line (exit 2). The pages themselves are opened in
a browser by test_viewer_browser.py."""

from __future__ import annotations

import subprocess
import sys
import urllib.parse
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SERVE = REPO / "python" / "viewer" / "serve.py"
NODE_MODULES = REPO / ".viewer" / "node_modules"

pytestmark = pytest.mark.skipif(not NODE_MODULES.is_dir(), reason=f"{NODE_MODULES} missing: run python/setup.sh --test")


def first_line(*args: str) -> str:
    """The URL the server prints first; the server is stopped after it."""
    process = subprocess.Popen([sys.executable, str(SERVE), *args], stdout=subprocess.PIPE, text=True)
    try:
        assert process.stdout is not None
        return process.stdout.readline().strip()
    finally:
        process.kill()
        process.wait()


def test_the_url_of_a_live_run_and_of_a_log(tmp_path):
    url = urllib.parse.urlsplit(first_line("--live", "ws://127.0.0.1:8765"))
    params = urllib.parse.parse_qs(url.query)
    assert url.path == "/index.html"
    assert params["ds"] == ["foxglove-websocket"] and params["ds.url"] == ["ws://127.0.0.1:8765"]
    assert params["layoutUrl"][0].endswith("/models/foxglove_layout.json")

    log = tmp_path / "a run.mcap"
    log.write_bytes(b"")
    params = urllib.parse.parse_qs(urllib.parse.urlsplit(first_line(str(log))).query)
    assert params["ds"] == ["remote-file"] and params["ds.url"][0].endswith("/logs/a%20run.mcap")


@pytest.mark.parametrize("args, message", [
    ((), "give a log, or --live WS_URL: one of the two"),
    (("--live", "localhost:8765"), "--live localhost:8765: expected a WebSocket address such as ws://127.0.0.1:8765"),
    (("missing.mcap",), "missing.mcap: no such file"),
])
def test_what_it_cannot_serve_is_one_line(args, message):
    done = subprocess.run([sys.executable, str(SERVE), *args], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == f"serve.py: error: {message}"
