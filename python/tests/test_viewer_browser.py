"""The Foxglove Studio web app plays a millsim log, checked in a real headless browser.

A 2 s IDPD-HC run is logged, served by python/viewer/serve.py (with HTTP range requests, which
Studio's remote-file source needs) and opened in python/viewer/index.html, the page that
mounts the prebuilt Studio 1.48 bundle, with the layout models/foxglove_layout.json
(`?ds=remote-file&ds.url=...&layoutUrl=...&time=...`). Debian's Chromium renders it headless
(WebGL through SwiftShader), driven by selenium through Debian's chromedriver. From the
screenshots' pixels:

- the 3D panel draws the robot (enough pixels of the links' orange) at 0.2 s and 1.8 s;
- the robot moved between the two (pixels of the 3D panel changed, far above the difference
  between two screenshots of the same moment);
- the joint-error Plot draws its series across the log (line pixels of the series' colours
  over most of the plot's width);
- the browser console holds no error (SEVERE entry).

The robot check can fail: the same log rewritten without its `/scene` channel (the links,
tool and boxes) is loaded the same way, and the same check finds no robot.

The live view is opened the same way (`?ds=foxglove-websocket&ds.url=ws://...`) on a paced
`millsim run --live`: the robot is drawn and moves, and the joint-error plot's series spread
along its time axis as the run goes on. That needs the server's clock: before it sent one,
Studio stamped every live message with time 0, the plots drew them in one column at x = 0
and the robot stood still (seen in this browser; the test then fails on its plot wait).

Skipped, saying why, when /usr/bin/chromium, /usr/bin/chromedriver or the npm install of the
bundle (<repo>/.viewer, `python/setup.sh --test`) is missing. The binary is
`target/release/millsim` (or under $CARGO_TARGET_DIR). Screenshots are kept in a temporary
directory whose path the tests print (`pytest -s` shows it) and put in every failure message.

    .venv/bin/python -m pytest -q -s python/tests/test_viewer_browser.py
"""

from __future__ import annotations

import base64
import json
import os
import struct
import subprocess
import sys
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from selenium import webdriver
from selenium.common.exceptions import TimeoutException
from selenium.webdriver.chrome.service import Service

REPO = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
BINARY = TARGET / "release" / "millsim"
sys.path.insert(0, str(REPO / "python" / "viewer"))
import serve  # noqa: E402  (python/viewer/serve.py, not a package)
from conftest import start_live  # noqa: E402

# One worker runs this module (pytest-xdist): its fixtures (the logs, the server, the browser)
# are made once, and two Chromiums loading Studio at once on two cores took 87 s and 73 s
# where one after the other took 65 s and 23 s.
pytestmark = pytest.mark.xdist_group("browser")

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
BUNDLE = serve.NODE_MODULES / "@foxglove" / "studio-base" / "assets" / "index.js"
LAYOUT = REPO / "models" / "foxglove_layout.json"

CHROME_FLAGS = (
    "--headless=new",
    "--no-sandbox",  # root in a container: Chromium's sandbox cannot start
    "--disable-dev-shm-usage",  # a small /dev/shm in containers
    "--use-angle=swiftshader",  # WebGL on the CPU: there is no GPU
    "--enable-unsafe-swiftshader",
    "--window-size=1600,1000",  # fixed: the regions and pixel counts below depend on it
)
DURATION_S = 2.0
TIMES_S = (0.2, 1.8)  # after the transient (0.04 s), and near the end
PANEL_3D = "3D!millsim"
PANEL_PLOT = "Plot!jointerrors"
# The joint-error Plot's series colours (models/foxglove_layout.json sets them).
PLOT_COLOURS = [p["color"] for p in json.loads(LAYOUT.read_text())["configById"][PANEL_PLOT]["paths"]]

# Bounded waits. Loading the 56 MB bundle takes 5-30 s on two busy cores, preloading the
# log's 20 000 /step messages for the plots 10-40 s more.
PAGE_LOAD_TIMEOUT_S = 120
DRAW_TIMEOUT_S = 90
POLL_S = 1.0

# The links' colour in /scene (src/log/scene.rs LINK_RGBA: 0.93, 0.55, 0.16, hue 30 degrees,
# saturation 0.83). Lighting scales the channels (the hue stays) and adds white highlights
# (less saturation): a pixel is "link orange" when red is the largest channel, at least 90
# of 255 (lit, not in deep shadow), the saturation (r - b) / r at least 0.5 and the hue
# 60 * (g - b) / (r - b) between 15 and 45 degrees. Nothing else in the scene is near that:
# the joints, the platform and the workpiece are blue-greys (blue the largest channel), the
# desired tip green, the path blue, the grid and Studio's dark theme grey.
MIN_RED = 90
MIN_SATURATION = 0.5
HUE_RANGE_DEG = (15.0, 45.0)
# Drawn, the six links cover 2.6% of the 3D panel's pixels in this view (measured: 16 620
# of 639 000); 0.5% is a fifth of that, so a link hidden behind the platform or
# a smaller window still passes, while a few stray orange pixels (anti-aliasing) cannot.
MIN_ROBOT_FRACTION = 0.005
# A pixel "changed" when a channel moved by more than 24 of 255: the same moment rendered
# twice gives identical pixels here (PNG is lossless), while where an edge moved the colour
# changes by far more (the links' orange differs from the background by about 200 in red,
# the grey joints by about 70).
CHANGED_LEVEL = 24
# Between 0.2 s and 1.8 s the wrist moves 8.7 mm (the /tf of this log), a few pixels in this
# view: 1 492 pixels changed (measured; 1 288 of them within 3 px of the links' orange, the
# rest on the joints and the spindle), while two page loads at the same time differed by 0.
# 300 is a fifth of the measured count, far above that zero.
MIN_MOVED_PIXELS = 300
# A series pixel: within 40 (Euclidean, of 255) of one of the series' colours (or of its
# points' colour, see series_colours). Measured on the finished plot: the drawn series are
# within 17 of their colour (anti-aliasing), while the background, the grid and the axis text
# are 95 or more away from every series colour.
COLOUR_TOLERANCE = 40.0
# Drawn across the log, the series cover the plot's data area: 92% of the chart canvas's
# columns (the rest holds the y axis labels; the legend is beside the canvas, outside it),
# 90% counted on the finished plot. While Studio preloads the log the series grow from the
# left (9% and 32% were seen): 80% means the series reach at least 87% of the log's length.
MIN_PLOT_COLUMNS = 0.80
# The live run: paced to the wall clock, longer than any wait below (it is stopped after).
LIVE_DURATION_S = 300
# Live, the plot's time axis starts at 0 and the series at the moment Studio connected
# (about 5-10 s into the run): they cover (t - t_connect) / t of the axis at time t, and
# grow toward all of it. Half is reached at twice the connection time; without the
# server's clock the series stayed in one column (under 1%).
MIN_LIVE_PLOT_COLUMNS = 0.5
# Wall (= simulated) time between the two live screenshots compared for motion, s: the
# wrist moves about 5 mm a second on the spiral (8.7 mm in the 1.6 s above).
LIVE_MOTION_S = 2.0


# ---------------------------------------------------------------------------------------------
# Pixels


def decode_png(data: bytes) -> np.ndarray:
    """An 8-bit RGB or RGBA, non-interlaced PNG (what Chromium writes) as an H x W x 3 array."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat = 8, []
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos : pos + 8])
        body = data[pos + 8 : pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour_type, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and colour_type in (2, 6) and interlace == 0, "unsupported PNG"
        elif kind == b"IDAT":
            idat.append(body)
        pos += 12 + length
    channels = 3 if colour_type == 2 else 4
    stride = width * channels
    raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8).reshape(height, stride + 1)
    pixels = np.zeros((height, stride), np.uint8)
    previous = np.zeros(stride, np.uint8)
    for y in range(height):
        previous = pixels[y] = unfilter(raw[y, 0], raw[y, 1:], previous, channels)
    return pixels.reshape(height, width, channels)[:, :, :3]


def unfilter(kind: int, row: np.ndarray, above: np.ndarray, bpp: int) -> np.ndarray:
    """One PNG scanline reconstructed (filters None, Sub, Up vectorised; Average and Paeth
    byte by byte: Chromium's fast screenshots use Up only, so those are rare)."""
    if kind == 0:
        return row
    if kind == 1:  # Sub: a running sum per channel, modulo 256
        return (np.cumsum(row.reshape(-1, bpp), axis=0, dtype=np.uint64) % 256).astype(np.uint8).ravel()
    if kind == 2:  # Up
        return row + above  # uint8 arithmetic wraps modulo 256
    out = np.zeros_like(row)
    up = above.tolist()
    for i in range(len(row)):
        a = int(out[i - bpp]) if i >= bpp else 0  # left, already reconstructed
        b = up[i]  # above
        if kind == 3:
            out[i] = (int(row[i]) + (a + b) // 2) & 0xFF
        else:
            c = up[i - bpp] if i >= bpp else 0  # above left
            p = a + b - c
            pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            out[i] = (int(row[i]) + pred) & 0xFF
    return out


def link_orange_mask(rgb: np.ndarray) -> np.ndarray:
    """Where the pixels have the robot links' lit orange (see MIN_RED and the rest above)."""
    r, g, b = (rgb[..., k].astype(np.float64) for k in range(3))
    orange_order = (r >= MIN_RED) & (r >= g) & (g >= b)
    saturation = (r - b) / np.maximum(r, 1.0)
    hue = 60.0 * (g - b) / np.maximum(r - b, 1e-9)
    return orange_order & (saturation >= MIN_SATURATION) & (hue >= HUE_RANGE_DEG[0]) & (hue <= HUE_RANGE_DEG[1])


@dataclass
class RobotCheck:
    orange_pixels: int
    region_pixels: int

    @property
    def drawn(self) -> bool:
        return self.orange_pixels >= MIN_ROBOT_FRACTION * self.region_pixels

    def __str__(self) -> str:
        share = self.orange_pixels / max(self.region_pixels, 1)
        return f"{self.orange_pixels} link-orange pixels of {self.region_pixels} ({share:.2%}; robot drawn at >= {MIN_ROBOT_FRACTION:.1%})"


def check_robot(region: np.ndarray) -> RobotCheck:
    """The check both tests use: does this crop of the 3D panel show the robot's links?"""
    return RobotCheck(int(link_orange_mask(region).sum()), region.shape[0] * region.shape[1])


def changed_pixels(a: np.ndarray, b: np.ndarray) -> int:
    """How many pixels differ by more than CHANGED_LEVEL in some channel."""
    return int((np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=2) > CHANGED_LEVEL).sum())


def series_colours(hex_colour: str) -> list[np.ndarray]:
    """A series' line colour and the colour of its points: in the dark theme Studio 1.48 draws
    each sample as a point in the line colour brightened by 15% (tinycolor's `brighten(15)`:
    +38 of 255 per channel, panels/Plot/datasets.js), and with 10 000 samples per second the
    points are most of what is seen."""
    line = np.array([int(hex_colour[k : k + 2], 16) for k in (1, 3, 5)], np.float64)
    return [line, np.minimum(line + round(0.15 * 255), 255)]


def plot_column_coverage(region: np.ndarray, colours: list[str]) -> float:
    """The share of the plot canvas's columns holding a pixel of one of the series' colours."""
    rgb = region.astype(np.float64)
    near = np.zeros(region.shape[:2], bool)
    for hex_colour in colours:
        for target in series_colours(hex_colour):
            near |= np.linalg.norm(rgb - target, axis=2) <= COLOUR_TOLERANCE
    return float(near.any(axis=0).mean())


# ---------------------------------------------------------------------------------------------
# The browser


def rfc3339(seconds: float) -> str:
    """A log time (ns since the epoch, millsim's run starts at 0) as Studio's `time=`."""
    ns = round(seconds * 1e9)
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(ns // 1_000_000_000))
    return f"{stamp}.{ns % 1_000_000_000:09d}Z"


def capture(driver) -> tuple[bytes, np.ndarray]:
    """A screenshot of the viewport: the PNG and its pixels. `optimizeForSpeed` makes
    Chromium encode with the Up filter only, which decodes without a per-byte loop."""
    shot = driver.execute_cdp_cmd("Page.captureScreenshot", {"format": "png", "optimizeForSpeed": True})
    png = base64.b64decode(shot["data"])
    return png, decode_png(png)


def panel_box(driver, panel_id: str) -> tuple[int, int, int, int] | None:
    """The screenshot pixel box (x0, y0, x1, y1) of the panel's largest canvas (the 3D
    scene, the chart), below its toolbar; None while the panel has not mounted it."""
    rect = driver.execute_script(
        """
        const panel = document.querySelector(`[data-testid="panel-mouseenter-container ${arguments[0]}"]`);
        if (!panel) return null;
        let best = null;
        for (const canvas of panel.querySelectorAll("canvas")) {
            const r = canvas.getBoundingClientRect();
            if (r.width * r.height > 0 && (!best || r.width * r.height > best.width * best.height)) best = r;
        }
        return best && [best.left, best.top, best.right, best.bottom, window.devicePixelRatio];
        """,
        panel_id,
    )
    if rect is None:
        return None
    *box, dpr = rect
    return tuple(int(round(v * dpr)) for v in box)


@dataclass
class Poll:
    """One look at the page: the screenshot, its pixels and the two panels' boxes."""

    png: bytes
    pixels: np.ndarray
    scene_box: tuple[int, int, int, int] | None
    plot_box: tuple[int, int, int, int] | None


# What chromedriver answered to a screenshot while a page was being replaced (a
# TimeoutException "from aborted by navigation: Not attached to an active page"): in 3 of 6
# whole pytest runs on two busy cores, in the polls after `driver.get` of the first and of the
# third log page. Such a poll counts as not settled and the wait goes on; a page that never
# settles still fails on the wait's bound.
PAGE_REPLACED = ("aborted by navigation", "Not attached to an active page")


def poll(driver) -> Poll | None:
    """A screenshot and the panels' boxes, or None while the page is being replaced."""
    try:
        png, pixels = capture(driver)
        return Poll(png, pixels, panel_box(driver, PANEL_3D), panel_box(driver, PANEL_PLOT))
    except TimeoutException as error:
        if any(text in str(error) for text in PAGE_REPLACED):
            return None
        raise


def crop(pixels: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    x0, y0, x1, y1 = box
    return pixels[max(y0, 0) : y1, max(x0, 0) : x1]


@dataclass
class Shot:
    """A settled screenshot of the layout and the crops the checks read."""

    png_path: Path
    scene: np.ndarray  # the 3D panel's canvas
    plot: np.ndarray  # the joint-error plot's canvas
    seconds_to_settle: float


def open_and_settle(driver, url: str, png_path: Path) -> Shot:
    """Loads the page and waits (bounded) until the log is on screen and still: the plot's
    series span its width (so the whole log is loaded and the 3D panel has had its messages)
    and the 3D panel is the same in two polls in a row. Nothing here looks for the robot:
    both tests wait the same way, and the checks come after."""
    start = time.monotonic()
    driver.get(url)
    previous = None
    last = None
    while True:
        look = poll(driver)
        if look is not None:
            last = look
        if look is not None and look.scene_box and look.plot_box:
            scene, plot = crop(look.pixels, look.scene_box), crop(look.pixels, look.plot_box)
            loaded = plot_column_coverage(plot, PLOT_COLOURS) >= MIN_PLOT_COLUMNS
            still = previous is not None and previous.shape == scene.shape and changed_pixels(previous, scene) == 0
            if loaded and still:
                png_path.write_bytes(look.png)
                return Shot(png_path, scene, plot, time.monotonic() - start)
            previous = scene
        if time.monotonic() - start > DRAW_TIMEOUT_S:
            if last is not None:
                png_path.write_bytes(last.png)
            pytest.fail(f"{url}: the panels were not drawn and still within {DRAW_TIMEOUT_S} s (last screenshot: {png_path})")
        time.sleep(POLL_S)


# SEVERE console entries to tolerate as noise unrelated to showing the log, each a substring
# of the message and why it is harmless. None so far: the page declares an empty favicon (no
# favicon.ico 404), and the runs of this test logged no SEVERE entry at all (only Studio's
# debug lines and warnings such as "Frame base_link not found" before /tf arrives).
ALLOWED_CONSOLE_ERRORS: list[tuple[str, str]] = []


def console_errors(driver) -> list[str]:
    """SEVERE browser-console entries since the last call, less the allowed ones."""
    entries = driver.get_log("browser")
    return [
        e["message"]
        for e in entries
        if e["level"] == "SEVERE" and not any(pattern in e["message"] for pattern, _ in ALLOWED_CONSOLE_ERRORS)
    ]


# ---------------------------------------------------------------------------------------------
# Fixtures


@pytest.fixture(scope="module")
def browser_present():
    """Skips (before the log is made) when the browser, its driver or the app is missing."""
    for path, how in (
        (CHROMIUM, "Debian: apt-get install chromium (python/setup.sh --test does, as root)"),
        (CHROMEDRIVER, "Debian: apt-get install chromium-driver (python/setup.sh --test does, as root)"),
        (BUNDLE, "run python/setup.sh --test (npm ci of python/viewer/package-lock.json)"),
    ):
        if not path.exists():
            pytest.skip(f"{path} missing: {how}")


@pytest.fixture(scope="module")
def shots_dir(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("viewer-screenshots")
    print(f"\nbrowser test screenshots: {path}")
    return path


@pytest.fixture(scope="module")
def log_dir(tmp_path_factory) -> Path:
    if not BINARY.exists():
        pytest.fail(f"{BINARY} is missing: build it with `cargo build --release`")
    out = tmp_path_factory.mktemp("viewer-log")
    run = subprocess.run(
        [str(BINARY), "run", "--controller", "idpd-hc", "--set", f"timing.duration_s={DURATION_S}",
         "--log", str(out / "run.mcap"), "--out", str(out)],
        capture_output=True, text=True,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    return out


@pytest.fixture(scope="module")
def server(browser_present, log_dir):
    srv = serve.start(log_dir)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def driver(server):
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in CHROME_FLAGS:
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    browser = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    browser.set_page_load_timeout(PAGE_LOAD_TIMEOUT_S)
    yield browser
    browser.quit()


def log_start_s(path: Path) -> float:
    with path.open("rb") as f:
        return make_reader(f).get_summary().statistics.message_start_time / 1e9


def studio_url(server, log_name: str, seconds: float) -> str:
    base = server.base_url
    return serve.studio_url(base, f"{base}/logs/{log_name}", f"{base}/models/{LAYOUT.name}", rfc3339(seconds))


def without_topic(source: Path, target: Path, topic: str):
    """Copies an MCAP log record by record (schemas, channels, messages, metadata,
    attachments) except the messages and channel of `topic`."""
    with source.open("rb") as f_in, target.open("wb") as f_out:
        reader = make_reader(f_in)
        summary = reader.get_summary()
        writer = Writer(f_out, compression=CompressionType.NONE)
        header = reader.get_header()
        writer.start(profile=header.profile, library=header.library)
        schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channel_ids = {
            cid: writer.register_channel(c.topic, c.message_encoding, schema_ids[c.schema_id], c.metadata)
            for cid, c in summary.channels.items()
            if c.topic != topic
        }
        for _, channel, message in reader.iter_messages(log_time_order=True):
            if channel.id in channel_ids:
                writer.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time, message.sequence)
        for metadata in reader.iter_metadata():
            writer.add_metadata(metadata.name, metadata.metadata)
        for attachment in reader.iter_attachments():
            writer.add_attachment(attachment.create_time, attachment.log_time, attachment.name, attachment.media_type, attachment.data)
        writer.finish()


# ---------------------------------------------------------------------------------------------
# Tests


def test_studio_draws_the_robot_moving_and_the_plots(driver, server, log_dir, shots_dir):
    start = log_start_s(log_dir / "run.mcap")
    console_errors(driver)  # empty the buffer: what follows is this test's
    shots = []
    for t in TIMES_S:
        shot = open_and_settle(driver, studio_url(server, "run.mcap", start + t), shots_dir / f"studio_{t:.1f}s.png")
        print(f"  {t:.1f} s: settled after {shot.seconds_to_settle:.1f} s, {check_robot(shot.scene)}, "
              f"plot columns {plot_column_coverage(shot.plot, PLOT_COLOURS):.0%} ({shot.png_path})")
        shots.append(shot)
    errors = console_errors(driver)

    for t, shot in zip(TIMES_S, shots):
        robot = check_robot(shot.scene)
        assert robot.drawn, f"at {t} s the 3D panel shows no robot: {robot} ({shot.png_path})"
        coverage = plot_column_coverage(shot.plot, PLOT_COLOURS)
        assert coverage >= MIN_PLOT_COLUMNS, f"at {t} s the plot's series span {coverage:.0%} of it ({shot.png_path})"

    first, last = shots
    moved = changed_pixels(first.scene, last.scene)
    print(f"  pixels of the 3D panel changed between {TIMES_S[0]} s and {TIMES_S[1]} s: {moved}")
    assert moved >= MIN_MOVED_PIXELS, (
        f"the robot did not move between {TIMES_S[0]} s and {TIMES_S[1]} s: {moved} pixels changed "
        f"(< {MIN_MOVED_PIXELS}; {first.png_path}, {last.png_path})"
    )
    assert not errors, "errors in the browser console:\n" + "\n".join(errors)


def test_studio_plays_a_live_run(driver, server, tmp_path, shots_dir):
    process, port = start_live(BINARY, "run", "--controller", "idpd-hc", "--duration", str(LIVE_DURATION_S),
                               "--no-log", "--out", str(tmp_path / "live"))
    try:
        console_errors(driver)
        start = time.monotonic()
        base = server.base_url
        driver.get(serve.live_url(base, f"ws://127.0.0.1:{port}", f"{base}/models/{LAYOUT.name}"))
        # Bounded wait until the robot is drawn and the plot's series cover half its axis.
        robot, coverage, seen = None, 0.0, None
        while True:
            look = poll(driver)
            if look is not None:
                seen = look
            if look is not None and look.scene_box and look.plot_box:
                robot = check_robot(crop(look.pixels, look.scene_box))
                coverage = plot_column_coverage(crop(look.pixels, look.plot_box), PLOT_COLOURS)
                if robot.drawn and coverage >= MIN_LIVE_PLOT_COLUMNS:
                    break
            if time.monotonic() - start > DRAW_TIMEOUT_S:
                path = shots_dir / "studio_live_timeout.png"
                if seen is not None:
                    path.write_bytes(seen.png)
                pytest.fail(f"live: after {DRAW_TIMEOUT_S} s the 3D panel shows {robot} and the plot's "
                            f"series span {coverage:.0%} of it (< {MIN_LIVE_PLOT_COLUMNS:.0%}; {path})")
            time.sleep(POLL_S)
        first = crop(look.pixels, look.scene_box)
        (shots_dir / "studio_live_1.png").write_bytes(look.png)
        print(f"  live: robot and plot drawn after {time.monotonic() - start:.1f} s, {robot}, "
              f"plot columns {coverage:.0%}")
        time.sleep(LIVE_MOTION_S)
        last_png, pixels = capture(driver)
        (shots_dir / "studio_live_2.png").write_bytes(last_png)
        last = crop(pixels, panel_box(driver, PANEL_3D))
        errors = console_errors(driver)
    finally:
        process.terminate()
        process.wait(timeout=30)
    robot = check_robot(last)
    assert robot.drawn, f"live: the 3D panel shows no robot {LIVE_MOTION_S} s later: {robot} ({shots_dir})"
    moved = changed_pixels(first, last) if first.shape == last.shape else first.size
    print(f"  live: pixels of the 3D panel changed in {LIVE_MOTION_S} s: {moved}")
    assert moved >= MIN_MOVED_PIXELS, (
        f"live: the robot did not move in {LIVE_MOTION_S} s: {moved} pixels changed (< {MIN_MOVED_PIXELS}; "
        f"{shots_dir}/studio_live_1.png, studio_live_2.png)")
    assert not errors, "errors in the browser console:\n" + "\n".join(errors)


def test_the_robot_check_fails_on_a_log_without_its_scene(driver, server, log_dir, shots_dir):
    bare = log_dir / "no_scene.mcap"
    without_topic(log_dir / "run.mcap", bare, "/scene")
    with bare.open("rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert "/scene" not in topics and {"/step", "/tf"} <= topics

    shot = open_and_settle(driver, studio_url(server, bare.name, log_start_s(bare) + TIMES_S[0]),
                           shots_dir / "studio_no_scene.png")
    robot = check_robot(shot.scene)
    print(f"  without /scene: settled after {shot.seconds_to_settle:.1f} s, {robot} ({shot.png_path})")
    # The log did load (the plot is drawn: open_and_settle waited for it), yet no robot.
    assert not robot.drawn, f"the robot check passed on a log without /scene: {robot} ({shot.png_path})"
