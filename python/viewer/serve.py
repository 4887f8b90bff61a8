"""A small static HTTP server for the Foxglove Studio page, with byte ranges (stdlib only).

Studio's remote-file source reads an MCAP file by HTTP range requests (its summary at the end
first, then the chunks it needs) and refuses a server that does not answer them; Python's
`http.server` ignores `Range`. This one serves a few directories under URL prefixes, answers
`Range: bytes=a-b` (also `a-` and `-n`) with 206 and `Content-Range`, and runs one thread per
request (the page fetches the 56 MB bundle, its chunks, its workers and the log in parallel).

    python/viewer/serve.py LOG.mcap [--port N]
    python/viewer/serve.py --live ws://127.0.0.1:8765 [--port N]

serves python/viewer/ at /, <repo>/.viewer/node_modules at /node_modules/, models/ at
/models/ and the log's directory at /logs/, on 127.0.0.1 only, and prints the URL that opens
the log (or the live run of `millsim run --live` at that address) with the layout
models/foxglove_layout.json (Ctrl-C stops it). The browser test uses `start(...)`.
"""

from __future__ import annotations

import argparse
import mimetypes
import re
import threading
import urllib.parse
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

VIEWER_DIR = Path(__file__).resolve().parent
REPO = VIEWER_DIR.parents[1]
# Where python/setup.sh --test installs python/viewer/package-lock.json (git ignores it).
NODE_MODULES = REPO / ".viewer" / "node_modules"

_RANGE = re.compile(r"bytes=(\d*)-(\d*)$")
# Types the browser insists on: module workers and wasm streaming check them.
mimetypes.add_type("application/javascript", ".js")
mimetypes.add_type("application/wasm", ".wasm")
mimetypes.add_type("application/json", ".json")
mimetypes.add_type("application/octet-stream", ".mcap")


def parse_range(header: str, size: int) -> tuple[int, int] | None:
    """The inclusive byte span of a single `bytes=` range, None when it is not satisfiable."""
    match = _RANGE.match(header.strip())
    if not match or size == 0:
        return None
    first, last = match.groups()
    if first == "" and last == "":
        return None
    if first == "":  # the last N bytes
        start, end = max(size - int(last), 0), size - 1
    else:
        start = int(first)
        end = min(int(last), size - 1) if last else size - 1
    return (start, end) if start <= end < size else None


def make_handler(mounts: dict[str, Path], cacheable: tuple[str, ...] = ()) -> type[BaseHTTPRequestHandler]:
    """A request handler class serving `mounts` (URL prefix ending in '/' -> directory);
    files under the prefixes in `cacheable` are sent as cacheable."""
    # Longest prefix first, so that "/" does not shadow the others.
    ordered = sorted(mounts.items(), key=lambda kv: -len(kv[0]))

    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"  # keep-alive: the page makes many requests (bundle chunks, workers, log ranges)

        def log_message(self, format, *args):  # noqa: A002 - the base class's name
            pass  # quiet: the test reports failures itself

        def resolve(self) -> Path | None:
            path = urllib.parse.unquote(urllib.parse.urlsplit(self.path).path)
            for prefix, root in ordered:
                if path.startswith(prefix):
                    rel = path[len(prefix):] or "index.html"
                    target = (root / rel).resolve()
                    # No escaping the mounted directory with "..".
                    if target.is_relative_to(root.resolve()) and target.is_file():
                        return target
                    return None
            return None

        def do_HEAD(self):
            self.respond(send_body=False)

        def do_GET(self):
            self.respond(send_body=True)

        def respond(self, send_body: bool):
            target = self.resolve()
            if target is None:
                self.send_error(HTTPStatus.NOT_FOUND)
                return
            size = target.stat().st_size
            header = self.headers.get("Range")
            # A header that is not one `bytes=` range (several ranges, another unit) is
            # ignored, as HTTP allows: the whole file follows with 200.
            if header is None or not _RANGE.match(header.strip()):
                status, (start, end) = HTTPStatus.OK, (0, size - 1)
            elif (span := parse_range(header, size)) is None:
                self.send_unsatisfiable(size)
                return
            else:
                status, (start, end) = HTTPStatus.PARTIAL_CONTENT, span
            length = max(end - start + 1, 0)
            self.send_response(status)
            self.send_header("Content-Type", mimetypes.guess_type(target.name)[0] or "application/octet-stream")
            self.send_header("Content-Length", str(length))
            self.send_header("Accept-Ranges", "bytes")
            if status == HTTPStatus.PARTIAL_CONTENT:
                self.send_header("Content-Range", f"bytes {start}-{end}/{size}")
            self.send_header("Cache-Control", self.cache_control())
            self.end_headers()
            if send_body and length:
                with target.open("rb") as f:
                    f.seek(start)
                    self.copy(f, length)

        def send_unsatisfiable(self, size: int):
            self.send_response(HTTPStatus.REQUESTED_RANGE_NOT_SATISFIABLE)
            self.send_header("Content-Range", f"bytes */{size}")
            self.send_header("Content-Length", "0")
            self.end_headers()

        def cache_control(self) -> str:
            # The npm packages are pinned, so the browser may keep them (a second page load
            # then skips the download and V8 reuses its compiled code of the 56 MB bundle);
            # anything else (the page, the layout, a log rewritten under the same name) is
            # read afresh each time.
            if any(self.path.startswith(prefix) for prefix in cacheable):
                return "max-age=86400, immutable"
            return "no-store"

        def copy(self, f, length: int):
            try:
                remaining = length
                while remaining:
                    block = f.read(min(remaining, 1 << 20))
                    if not block:
                        break
                    self.wfile.write(block)
                    remaining -= len(block)
            except (BrokenPipeError, ConnectionResetError):
                pass  # the page cancelled a read it no longer needs (it does, on a seek)

    return Handler


class ViewerServer:
    """A running server on 127.0.0.1 (port 0: an ephemeral one), in a daemon thread."""

    def __init__(self, mounts: dict[str, Path], port: int = 0, cacheable: tuple[str, ...] = ()):
        self.httpd = ThreadingHTTPServer(("127.0.0.1", port), make_handler(mounts, cacheable))
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    @property
    def base_url(self) -> str:
        host, port = self.httpd.server_address[:2]
        return f"http://{host}:{port}"

    def stop(self):
        self.httpd.shutdown()
        self.httpd.server_close()


def default_mounts(log_dir: Path | None) -> dict[str, Path]:
    """The page, the app, the layouts and (unless None: a live run) the log's directory."""
    mounts = {"/": VIEWER_DIR, "/node_modules/": NODE_MODULES, "/models/": REPO / "models"}
    if log_dir is not None:
        mounts["/logs/"] = Path(log_dir)
    return mounts


def start(log_dir: Path | None, port: int = 0) -> ViewerServer:
    return ViewerServer(default_mounts(log_dir), port, cacheable=("/node_modules/",))


def studio_url(base_url: str, log_url: str, layout_url: str, time_rfc3339: str | None = None) -> str:
    """The page's URL that opens `log_url` with the layout at `layout_url` (and seeks)."""
    params = {"ds": "remote-file", "ds.url": log_url, "layoutUrl": layout_url}
    if time_rfc3339 is not None:
        params["time"] = time_rfc3339
    return f"{base_url}/index.html?{urllib.parse.urlencode(params)}"


def live_url(base_url: str, websocket_url: str, layout_url: str) -> str:
    """The page's URL that connects to a live run (`millsim run --live`) with the layout."""
    params = {"ds": "foxglove-websocket", "ds.url": websocket_url, "layoutUrl": layout_url}
    return f"{base_url}/index.html?{urllib.parse.urlencode(params)}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path, nargs="?", help="an MCAP log (its directory is served at /logs/)")
    parser.add_argument("--live", metavar="WS_URL",
                        help="instead of a log, the address `millsim run --live` printed, e.g. ws://127.0.0.1:8765")
    parser.add_argument("--port", type=int, default=0, help="port on 127.0.0.1 (default: any free one)")
    args = parser.parse_args()
    if not NODE_MODULES.is_dir():
        parser.error(f"{NODE_MODULES} missing: run python/setup.sh --test")
    if (args.log is None) == (args.live is None):
        parser.error("give a log, or --live WS_URL: one of the two")
    if args.live is not None and not re.match(r"wss?://[^/]+", args.live):
        parser.error(f"--live {args.live}: expected a WebSocket address such as ws://127.0.0.1:8765")
    if args.log is not None and not args.log.is_file():
        parser.error(f"{args.log}: no such file")
    server = start(args.log.resolve().parent if args.log is not None else None, args.port)
    base = server.base_url
    layout = f"{base}/models/foxglove_layout.json"
    if args.live is not None:
        print(live_url(base, args.live, layout), flush=True)
    else:
        log_url = f"{base}/logs/{urllib.parse.quote(args.log.name)}"
        print(studio_url(base, log_url, layout), flush=True)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        server.stop()


if __name__ == "__main__":
    main()
