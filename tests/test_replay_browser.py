"""The exported page in a real browser: headless Chromium, from file://, no network.

Outside CI a missing Chromium skips these tests (saying why); with CI=true it
fails them, since CI installs Debian's ``chromium``.
"""

from __future__ import annotations

import asyncio
import base64
import io
import json
import os
import re
import shutil
import signal
import subprocess
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from replay_helpers import synthetic_run

from stsmc_pin.replay import export_html
from stsmc_pin.robot import RobotModel

pytestmark = pytest.mark.browser

#: Flags under which headless Chromium renders meshcat's WebGL from file://
#: (software GL); --virtual-time-budget waits for the page's own timers.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--no-first-run",
    "--disable-dev-shm-usage",
    "--window-size=800,600",
)
#: Hang guard for one Chromium run [s] (generous: a loaded machine).
CHROMIUM_WAIT = 300.0

#: Collects script errors from the start, and after the scene has loaded
#: writes every network resource the page fetched (Resource Timing lists
#: http(s) fetches, failed ones included) into a <pre id="probe">.
_ERRORS = "<script>window.__errors = []; window.addEventListener('error', function (e) { window.__errors.push(String(e.message)); });</script>"
_PROBE = """<script>setTimeout(function () {
  var p = document.createElement("pre"); p.id = "probe";
  p.textContent = JSON.stringify({
    resources: performance.getEntriesByType("resource").map(function (e) { return e.name; }),
    errors: window.__errors,
    canvas: document.getElementsByTagName("canvas").length});
  document.body.appendChild(p);
}, 1500);</script>"""


@pytest.fixture(scope="module")
def chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        reason = "headless Chromium not found (apt-get install chromium)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but {reason}")
        pytest.skip(reason)
    return found


def run_chromium(chromium: str, workdir: Path, page: Path, *args: str) -> str:
    """Run headless Chromium on ``page`` (a file URL) and return its stdout."""
    profile = workdir / f"profile-{len(list(workdir.iterdir()))}"
    proc = subprocess.run(
        [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args, page.as_uri()],
        capture_output=True,
        text=True,
        timeout=CHROMIUM_WAIT,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def probe(chromium: str, workdir: Path, page: Path, extra_body: str = "") -> dict:
    """Load a copy of ``page`` with the probe scripts; return what they reported."""
    html = page.read_text(encoding="utf-8")
    html = html.replace("<body>", "<body>" + _ERRORS, 1).replace(
        "</body>", extra_body + _PROBE + "</body>", 1
    )
    copy = workdir / f"probed-{len(list(workdir.iterdir()))}.html"
    copy.write_text(html, encoding="utf-8")
    dom = run_chromium(chromium, workdir, copy, "--virtual-time-budget=2500", "--dump-dom")
    match = re.search(r'<pre id="probe">(.*?)</pre>', dom, flags=re.DOTALL)
    assert match, "the probe never ran: the page's scripts did not load"
    return json.loads(match.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def arm_pixels(image: np.ndarray) -> np.ndarray:
    """Mask of the 2-link arm's orange masses (URDF colour 0.85 0.3 0.1, lit).

    The background is a blue/grey gradient and the grid is grey, so strongly
    red pixels are the arm (the 1-pixel orange path line has far fewer).
    """
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (r > 140) & (r - g > 90) & (r - b > 110)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("browser")


@pytest.fixture(scope="module")
def two_link_page(workdir: Path, two_link: RobotModel) -> Path:
    # Alone in its folder: a page that needed a neighbouring file would break.
    folder = workdir.parent / "two-link-page"
    folder.mkdir(exist_ok=True)
    return export_html(synthetic_run(two_link, duration=6.0), folder / "replay.html")


class DevTools:
    """A minimal Chrome DevTools Protocol client over one page's WebSocket."""

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self.last_id = 0

    async def call(self, method: str, **params: Any) -> dict:
        self.last_id += 1
        await self.conn.write_message(
            json.dumps({"id": self.last_id, "method": method, "params": params})
        )
        while True:  # skip events until the reply to this call
            raw = await asyncio.wait_for(self.conn.read_message(), CHROMIUM_WAIT)
            assert raw is not None, "Chromium closed the DevTools connection"
            reply = json.loads(raw)
            if reply.get("id") == self.last_id:
                assert "error" not in reply, reply
                return dict(reply["result"])

    async def evaluate(self, expression: str) -> Any:
        result = await self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result["result"].get("value")

    async def screenshot(self) -> np.ndarray:
        data = (await self.call("Page.captureScreenshot", format="png"))["data"]
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB")).astype(int)


@contextmanager
def devtools_page(chromium: str, workdir: Path, page: Path) -> Iterator[str]:
    """Chromium showing ``page`` with DevTools on a loopback port; yields the page's WebSocket URL."""
    profile = workdir / f"profile-{len(list(workdir.iterdir()))}"
    proc = subprocess.Popen(
        [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            "--remote-debugging-port=0",
            page.as_uri(),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        # Chromium writes the port it bound (on 127.0.0.1) to this file.
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + CHROMIUM_WAIT
        while not (port_file.is_file() and port_file.read_text().strip()):
            assert proc.poll() is None and time.monotonic() < deadline, "Chromium did not start"
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=30) as listing:
            targets = json.loads(listing.read())
        yield next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page")
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def without_legend(mask: np.ndarray) -> np.ndarray:
    """The mask outside the page's legend box (top left), whose text uses the path colours."""
    mask = mask.copy()
    mask[:80, :400] = False
    return mask


def test_screenshots_show_the_arm_moving(chromium: str, workdir: Path, two_link_page: Path) -> None:
    """Two screenshots of the playing page, 2 s of its clock apart: the arm is drawn, in two poses.

    Taken over DevTools in real time: with --virtual-time-budget the
    animation clock at the screenshot turned out unrelated to the budget
    (rendered frames are rare in virtual time), so poses were not predictable.
    The shots are taken paused, at the start and once the page's own clock
    has moved on by 2 s, so a slow machine sees the same poses.
    """
    import tornado.websocket

    async def shots(ws_url: str) -> tuple[list[np.ndarray], list[float], float, float]:
        conn = await tornado.websocket.websocket_connect(ws_url, max_message_size=1 << 26)
        tools = DevTools(conn)
        deadline = time.monotonic() + CHROMIUM_WAIT
        loaded = "typeof viewer !== 'undefined' && viewer.animator.actions.length > 0"
        while not await tools.evaluate(loaded):
            assert time.monotonic() < deadline, "the page never loaded its animation"
            await asyncio.sleep(0.1)
        animator = "viewer.animator"
        clock = f"{animator}.actions[0].time"
        # The first shot at the start of the run, paused, wherever the clock
        # was after a slow load.
        await tools.evaluate(f"{animator}.pause(); {animator}.seek(0)")
        images = [await tools.screenshot()]
        times = [float(await tools.evaluate(clock))]
        # Play until the page's own clock has moved on by 2 s, then pause for
        # the second shot: the same poses however slow the machine.
        started = time.monotonic()
        await tools.evaluate(f"{animator}.play()")
        while float(await tools.evaluate(clock)) < 2.0:
            assert time.monotonic() - started < CHROMIUM_WAIT, "the animation does not play"
            await asyncio.sleep(0.05)
        await tools.evaluate(f"{animator}.pause()")
        wall = time.monotonic() - started  # the clock ran no longer than this
        images.append(await tools.screenshot())
        times.append(float(await tools.evaluate(clock)))
        duration = float(await tools.evaluate(f"{animator}.duration"))
        conn.close()
        return images, times, wall, duration

    with devtools_page(chromium, workdir, two_link_page) as ws_url:
        (early, late), (t_early, t_late), wall, duration = asyncio.run(shots(ws_url))
    for name, image in (("early", early), ("late", late)):  # kept for a look after a failure
        Image.fromarray(image.astype(np.uint8)).save(workdir / f"shot-{name}.png")
    # It plays in real time: its clock reached 2 s, no faster than the wall
    # clock, and the run lasts 6 s.
    assert t_early == 0.0 and 2.0 <= t_late <= wall + 0.1, (t_early, t_late, wall)
    assert duration == pytest.approx(6.0, abs=0.05) and t_late < duration
    masks = [without_legend(arm_pixels(image)) for image in (early, late)]
    for image, mask in zip((early, late), masks, strict=True):
        assert image.shape[1] == 800 and image.shape[0] > 300  # the viewport
        # Not a blank canvas: the arm's two orange masses are drawn (~300 px each).
        assert mask.sum() > 200
    # Two poses: the masses left the pixels they covered.
    overlap = (masks[0] & masks[1]).sum() / (masks[0] | masks[1]).sum()
    assert overlap < 0.5
    assert (np.abs(early - late).sum(axis=2) > 60).sum() > 500


@pytest.mark.parametrize("robot_name", ["two_link", "ur5"])
def test_page_fetches_no_network_resource_and_runs_cleanly(
    chromium: str, workdir: Path, robot_name: str, request: pytest.FixtureRequest
) -> None:
    robot: RobotModel = request.getfixturevalue(robot_name)
    folder = workdir.parent / f"probe-{robot_name}"
    folder.mkdir(exist_ok=True)
    page = export_html(synthetic_run(robot, duration=2.0), folder / "replay.html")
    report = probe(chromium, workdir, page)
    assert report == {"resources": [], "errors": [], "canvas": 1}


def test_probe_sees_a_network_fetch(chromium: str, workdir: Path, two_link_page: Path) -> None:
    """Control for the test above: one http image in the page shows up in the report."""
    report = probe(chromium, workdir, two_link_page, '<img src="http://127.0.0.1:9/x.png">')
    assert report["resources"] == ["http://127.0.0.1:9/x.png"]


@contextmanager
def request_recorder() -> Iterator[tuple[int, list[str]]]:
    """An HTTP server on 127.0.0.1 that records every request it gets; yields (port, requests)."""
    import http.server
    import threading

    requests: list[str] = []

    class Recorder(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 - the http.server name
            requests.append(self.path)
            self.send_response(404)
            self.end_headers()

        def log_message(self, *args: Any) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Recorder)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield server.server_address[1], requests
    finally:
        server.shutdown()
        server.server_close()


def test_pages_make_no_request_even_from_a_crafted_mesh(chromium: str, workdir: Path) -> None:
    """A server on 127.0.0.1 listens while Chromium shows the pages: it must hear nothing.

    One page has a textured COLLADA mesh (the texture embedded); the other
    robot's mesh names its texture by a URL of that server, in a document
    without the COLLADA namespace, so that Pinocchio's converter embeds no
    texture while the viewer's loader reads it: the package must refuse it
    (were it embedded as is, the page would fetch it).
    """
    from collada_helpers import textured_robot

    from stsmc_pin.errors import RobotModelError

    with request_recorder() as (port, requests):
        legit = RobotModel.from_urdf(textured_robot(workdir.parent / "textured"))
        pages = [export_html(synthetic_run(legit, duration=1.0), workdir / "textured.html")]
        crafted = textured_robot(
            workdir.parent / "crafted",
            texture=f"http://127.0.0.1:{port}/leak.png",
            namespace=False,
        )
        try:
            robot = RobotModel.from_urdf(crafted)
            pages.append(export_html(synthetic_run(robot, duration=1.0), workdir / "crafted.html"))
        except RobotModelError as exc:
            assert "is a URL" in str(exc)
        for page in pages:
            report = probe(chromium, workdir, page)
            assert report["errors"] == [] and report["canvas"] == 1
        assert requests == []
