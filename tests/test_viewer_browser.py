"""``anticipate view``'s page in headless Chromium (Debian's ``chromium``, driven over the DevTools
protocol on a pipe: ``--remote-debugging-pipe``, no browser download, no WebGL).

On the first 45 s of the short demo (its ``ticks.jsonl`` and ``run.mcap``): the page loads without
a console error; the slider at a time shows the tree ``anticipate replay --at`` prints for that
time; the robot drawn at two slider times moves, in pixels, by what ``run.mcap`` says it moved; a
click on an event moves the slider to it; play runs the clock.
Without Chromium the tests skip with the reason, except under CI (``CI`` set), where they fail.
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import io
import json
import math
import os
import select
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import py_trees
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from PIL import Image
from py_trees.common import Status

from anticipate.app.cli import main
from anticipate.app.commands.demo import run_demo
from anticipate.app.provenance import read_picture_provenance
from anticipate.app.replay import load_recording, state_at
from anticipate.app.viewer.browser import chromium_command, find_chromium
from anticipate.app.viewer.data import build_timeline
from anticipate.app.viewer.page import write_page
from anticipate.geometry import se2_compose
from anticipate.scenario import load_scenario

pytestmark = [pytest.mark.sim, pytest.mark.slow]

TIMEOUT = 60.0
"""Bound on each answer of the browser, s (a loaded machine)."""

WINDOW = (1400, 900)

SMALL = Path(__file__).parent / "data" / "demo_small.yaml"


class Chromium:
    """Headless Chromium with one page, driven over the DevTools protocol on a pipe (fds 3 and 4 of
    the browser: JSON messages ended by a NUL byte)."""

    def __init__(self) -> None:
        self.profile = tempfile.TemporaryDirectory(prefix="viewer-test-chromium-")
        child_in, self._out = os.pipe()
        self._in, child_out = os.pipe()
        # the browser's ends at fds >= 10 here, moved to 3 and 4 in the child (no other fd is inherited:
        # Python opens every file close-on-exec)
        high_in = fcntl.fcntl(child_in, fcntl.F_DUPFD_CLOEXEC, 10)
        high_out = fcntl.fcntl(child_out, fcntl.F_DUPFD_CLOEXEC, 10)
        os.close(child_in)
        os.close(child_out)

        def to_3_and_4() -> None:
            os.dup2(high_in, 3)
            os.dup2(high_out, 4)

        cmd = chromium_command(self.profile.name, WINDOW) + ["--remote-debugging-pipe", "about:blank"]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, close_fds=False, preexec_fn=to_3_and_4)
        os.close(high_in)
        os.close(high_out)
        self._buffer = b""
        self._id = 0
        self.events: list[dict] = []
        target = self.send("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.send("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for method in ("Runtime.enable", "Log.enable", "Page.enable"):
            self.send(method, self.session)
        self.send("Emulation.setDeviceMetricsOverride", self.session, width=WINDOW[0], height=WINDOW[1],
                  deviceScaleFactor=1, mobile=False)

    def _message(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"Chromium did not answer within {TIMEOUT} s")
            if select.select([self._in], [], [], left)[0]:
                chunk = os.read(self._in, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"Chromium closed the pipe (exit {self.proc.poll()})")
                self._buffer += chunk
        message, _, self._buffer = self._buffer.partition(b"\0")
        return json.loads(message)

    def send(self, method: str, session: str | None = None, **params) -> dict:
        self._id += 1
        message: dict = {"id": self._id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        os.write(self._out, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + TIMEOUT
        while True:
            reply = self._message(deadline)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]
            self.events.append(reply)

    def wait_for(self, method: str) -> dict:
        for i, event in enumerate(self.events):
            if event.get("method") == method:
                return self.events.pop(i)
        deadline = time.monotonic() + TIMEOUT
        while True:
            event = self._message(deadline)
            if event.get("method") == method:
                return event
            self.events.append(event)

    def open(self, path: Path) -> None:
        self.events.clear()
        self.send("Page.navigate", self.session, url=path.resolve().as_uri())
        self.wait_for("Page.loadEventFired")

    def js(self, expression: str):
        result = self.send("Runtime.evaluate", self.session, expression=expression, returnByValue=True,
                           awaitPromise=True)
        if "exceptionDetails" in result:
            raise AssertionError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def errors(self) -> list[str]:
        """The console's errors and the uncaught exceptions since the page was opened."""
        self.send("Runtime.evaluate", self.session, expression="0")  # gathers the events sent so far
        out = []
        for event in self.events:
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.exceptionThrown":
                out.append(json.dumps(params["exceptionDetails"])[:500])
            elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
                out.append(json.dumps(params.get("args"))[:500])
            elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
                out.append(params["entry"].get("text", "")[:500])
        return out

    def screenshot(self, selector: str | None = None) -> np.ndarray:
        """The page (or the box of the element ``selector``) as an ``(H, W, 3)`` uint8 array."""
        clip = {}
        if selector is not None:
            box = self.js(f"(() => {{ const r = document.querySelector({json.dumps(selector)}).getBoundingClientRect();"
                          " return {x: r.x + window.scrollX, y: r.y + window.scrollY, width: r.width,"
                          " height: r.height}; })()")
            clip = {"clip": {**box, "scale": 1}}
        data = self.send("Page.captureScreenshot", self.session, format="png", **clip)["data"]
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.send("Browser.close")
        try:
            self.proc.wait(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._out)
        os.close(self._in)
        self.profile.cleanup()


@pytest.fixture(scope="module")
def browser():
    if find_chromium() is None:
        reason = "no Chromium on PATH (Debian's 'chromium' package): the viewer's browser tests need it"
        if os.environ.get("CI"):
            pytest.fail(reason + " (CI is set: .ci/run installs it)")
        print(f"skipping: {reason}")
        pytest.skip(reason)
    chromium = Chromium()
    yield chromium
    chromium.close()


@pytest.fixture(scope="module")
def run(browser, tmp_path_factory):
    """The first 45 s of the short demo (tests/data/demo_small.yaml: the table carried to its slot),
    its ticks.jsonl and run.mcap, and its page."""
    out = tmp_path_factory.mktemp("viewer-browser") / "run"
    run_demo(load_scenario(SMALL), seed=0, out=out, max_time=45.0, on_event=None, write_files=False)
    assert (out / "run.mcap").is_file()
    timeline = build_timeline(out)
    write_page(timeline, out / "view.html")
    return out, timeline


@pytest.fixture(scope="module")
def page(browser, run):
    out, _ = run
    browser.open(out / "view.html")
    assert browser.errors() == []
    return browser


def _at(browser: Chromium, t: float) -> float:
    """Moves the slider as a user does (its value, then an input event) to the grid time at or after
    ``t``; the time the page then shows."""
    grid = browser.js("JSON.parse(document.getElementById('timeline').textContent).grid")
    k = min(len(grid["tick"]) - 1, max(0, math.ceil((t - grid["t0"]) / grid["step"] - 1e-6)))
    browser.js(f"""(() => {{ const s = document.getElementById('slider'); s.value = '{k}';
        s.dispatchEvent(new Event('input')); }})()""")
    assert browser.js("viewer.index()") == k
    return browser.js("viewer.time()")


def test_the_page_loads_without_console_errors(page, run):
    assert page.js("typeof viewer") == "object"
    nodes = sum(1 for _ in load_recording(run[0]).depth_first())
    assert page.js("document.querySelectorAll('#tree li').length") == nodes
    assert page.js("document.getElementById('note').textContent") == ""
    page.js("viewer.setTime(1e9)")
    page.js("viewer.setTime(-1e9)")
    assert page.errors() == []


def test_the_slider_shows_what_replay_at_prints(page, run):
    out, timeline = run
    rec = load_recording(out)
    symbols = py_trees.display.ascii_symbols
    status_of = {symbols[s]: s.value for s in Status}
    for wanted in (rec.ticks[0]["time"], 2.85, 6.0, 11.4, 27.25, rec.ticks[-1]["time"]):
        t = _at(page, wanted)
        assert abs(t - wanted) < 1e-6
        rows = page.js("""[...document.querySelectorAll('#tree li')].map(li => [li.dataset.id,
            li.querySelector(':scope > .row .name').textContent, li.dataset.status, li.dataset.feedback,
            li.classList.contains('ran')])""")
        state = state_at(rec, at=t)
        assert [(r[0], r[2], r[3]) for r in rows] == [(i, *state.nodes[i]) for i, _ in rec.depth_first(state.tree)]
        assert {r[0] for r in rows if r[4]} == set(state.ran)
        assert page.js("viewer.tick()") == state.tick
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            assert main(["replay", str(out), "--at", repr(t), "--ascii"]) == 0
        lines = printed.getvalue().splitlines()
        assert lines[0].startswith(f"{rec.path}: tick {state.tick} ")
        for (_, name, status, feedback, ran), line in zip(rows, lines[1:], strict=False):
            head, _, rest = line.partition(f" {name} [")
            assert rest, (line, name)
            assert status_of[rest[0]] == status and rest[1:] == "]" + (f" -- {feedback}" if feedback else "")
            assert head.startswith("* ") == ran
        board = dict(page.js("[...document.querySelectorAll('#blackboard tr')].map(tr => [tr.dataset.key, "
                             "JSON.parse(tr.dataset.value)])"))
        assert board == json.loads(json.dumps(state.blackboard))
    assert page.errors() == []


def _recorded_pose(mcap: Path, t: float) -> np.ndarray:
    """The robot's pose in map at ``t`` s as the recording has it: the latest ``map -> odom`` and
    ``odom -> base_link`` of ``/tf`` logged at or before ``t``, composed."""
    latest: dict[str, np.ndarray] = {}
    factory = DecoderFactory()
    with mcap.open("rb") as f:
        reader = make_reader(f, decoder_factories=[factory])
        for _, _, _, msg in reader.iter_decoded_messages(topics=["/tf"], ending_at=int(round(t * 1e9))):
            for ts in msg.transforms:
                q, p = ts.transform.rotation, ts.transform.translation
                latest[ts.child_frame_id] = np.array([p.x, p.y, math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z)])
    return se2_compose(latest["odom"], latest["base_link"])


def _robot_centre(browser: Chromium, colour: str) -> np.ndarray:
    """The centre (x, y) in pixels of the pixels of the robot's colour in a screenshot of the scene."""
    rgb = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)], dtype=np.uint8)
    image = browser.screenshot("#scene")
    ys, xs = np.nonzero(np.all(image == rgb, axis=2))
    assert len(xs) > 50, "the robot's footprint is on the screen"
    return np.array([(xs.min() + xs.max()) / 2.0, (ys.min() + ys.max()) / 2.0])


def test_the_robot_moves_on_the_screen_by_what_the_recording_says(page, run):
    out, _ = run
    colour, scale = page.js("viewer.robotColour"), page.js("viewer.scale")
    times = (1.0, 10.0)
    centres, poses = [], []
    for wanted in times:
        t = _at(page, wanted)
        centres.append(_robot_centre(page, colour))
        poses.append(_recorded_pose(out / "run.mcap", t))
    moved = poses[1][:2] - poses[0][:2]
    assert np.hypot(*moved) > 2.0, "the recording has the robot drive"
    on_screen = (centres[1] - centres[0]) * np.array([1.0, -1.0]) / scale  # the screen's y points down
    tolerance = 1.5 / scale  # pixels, in metres
    assert np.all(np.abs(on_screen - moved) <= tolerance), (on_screen, moved, tolerance)
    assert page.errors() == []


def test_a_click_on_an_event_moves_the_slider_to_it(page, run):
    _, timeline = run
    placement = next(k for k, ev in enumerate(timeline["events"]) if ev["kind"] == "placement")
    _at(page, 0.0)
    page.js(f"document.querySelectorAll('#events li')[{placement}].click()")
    event = timeline["events"][placement]
    assert page.js("viewer.tick()") == timeline["ticks"]["tick"][event["i"]]
    assert page.js(f"document.querySelectorAll('#events li')[{placement}].classList.contains('current')")
    assert page.errors() == []


def test_play_runs_the_clock_and_a_subtree_collapses(page):
    _at(page, 0.0)
    page.js("document.getElementById('speed').value = '10'; document.getElementById('play').click()")
    deadline = time.monotonic() + TIMEOUT
    while page.js("viewer.index()") < 10:  # 0.5 s of the run: 0.05 s of wall time at 10x
        assert time.monotonic() < deadline, "play did not move the slider"
        time.sleep(0.05)
    page.js("viewer.pause()")
    toggle = "document.querySelector('#tree li > .row .toggle')"
    page.js(f"{toggle}.click()")
    assert page.js("getComputedStyle(document.querySelector('#tree li > ul')).display") == "none"
    page.js(f"{toggle}.click()")
    assert page.js("getComputedStyle(document.querySelector('#tree li > ul')).display") != "none"
    assert page.errors() == []


def test_a_run_without_mcap_shows_the_tree_and_says_so(browser, run, tmp_path):
    out, _ = run
    (tmp_path / "ticks.jsonl").write_text((out / "ticks.jsonl").read_text())
    write_page(build_timeline(tmp_path), tmp_path / "view.html")
    browser.open(tmp_path / "view.html")
    assert "no run.mcap" in browser.js("document.getElementById('note').textContent")
    assert browser.js("document.querySelectorAll('#tree li').length") > 10
    _at(browser, 10.0)
    assert browser.js("document.querySelectorAll('#tree li[data-status=\"RUNNING\"]').length") > 0
    assert browser.errors() == []


def test_view_picture_is_a_screenshot_of_the_page_at_a_time(browser, run, tmp_path, capsys):
    out, _ = run
    png = tmp_path / "viewer.png"
    assert main(["view", str(out), "--out", str(tmp_path / "view.html"), "--picture", str(png), "--at", "5"]) == 0
    assert str(png) in capsys.readouterr().out
    with Image.open(png) as image:
        assert image.size == WINDOW
        pixels = np.asarray(image.convert("RGB"))
    colour = browser.js("viewer.robotColour")
    rgb = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)], dtype=np.uint8)
    assert np.all(pixels == rgb, axis=2).sum() > 50, "the robot is drawn"
    stamped = read_picture_provenance(png)
    assert stamped is not None and stamped["format"] == "anticipate.picture" and stamped["at"] == 5.0
    assert stamped["view_of"] == load_recording(out).provenance
