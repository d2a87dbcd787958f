"""The replay page (rwoa.replay.html) opened in a real browser, and ``rwoa replay``'s errors.

A 1 s kinematic run of the paper's scenario is written by ``run_scenario`` (which writes
``replay.html`` by default); the page is opened from disk by the system's headless
Chromium (``chromium-headless-shell``, WebGL on the CPU through SwiftShader), which must be
installed: ``.ci/run`` installs it, and without it these tests fail saying so. The page is
loaded once and driven over Chromium's DevTools protocol (a pipe, no extra package).
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rwoa.cli import main
from rwoa.replay.frames import SCENE_FILE, load_frames, read_scene_info
from rwoa.replay.html import replay_html
from rwoa.scenario_run import load, run_scenario

BROWSERS = ("chromium-headless-shell", "chromium", "chromium-browser")
WIDTH, HEIGHT, PANEL = 960, 600, 440  # window, and the side panel's width [px]


def browser() -> str:
    """The headless Chromium binary; fails (never skips) when none is installed."""
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    pytest.fail(
        "no headless Chromium on PATH (looked for " + ", ".join(BROWSERS) + "): "
        "apt-get update && apt-get install -y chromium-headless-shell (.ci/run does)"
    )


class Browser:
    """Headless Chromium driven over the DevTools protocol on a pipe (fds 3 and 4:
    ``--remote-debugging-pipe``), so that one page load serves several screenshots."""

    def __init__(self, url: str) -> None:
        flags = [
            "--headless",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--no-sandbox",
            "--hide-scrollbars",
            f"--window-size={WIDTH},{HEIGHT}",
            "--remote-debugging-pipe",
        ]
        to_browser, self._write = os.pipe()
        self._read, from_browser = os.pipe()
        # The child gets fds 3 and 4; the parent's ends are closed in the child.
        self.process = subprocess.Popen(
            [browser(), *flags, "about:blank"],
            pass_fds=(3, 4),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=lambda: (os.dup2(to_browser, 3), os.dup2(from_browser, 4)),
        )
        os.close(to_browser)
        os.close(from_browser)
        self._buffer, self._id = b"", 0
        target = self.call("Target.createTarget", url=url)["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)[
            "sessionId"
        ]

    def call(self, method: str, session: str | None = None, **params: object) -> dict:
        self._id += 1
        message = {"id": self._id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        os.write(self._write, json.dumps(message).encode() + b"\0")
        while True:
            while b"\0" not in self._buffer:
                chunk = os.read(self._read, 1 << 20)
                assert chunk, "Chromium closed the DevTools pipe"
                self._buffer += chunk
            raw, self._buffer = self._buffer.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self._id:
                assert "error" not in reply, reply["error"]
                return reply["result"]

    def evaluate(self, expression: str) -> object:
        result = self.call(
            "Runtime.evaluate",
            self.session,
            expression=expression,
            awaitPromise=True,
            returnByValue=True,
        )
        assert "exceptionDetails" not in result, result["exceptionDetails"]
        return result["result"].get("value")

    def wait_ready(self, seconds: float = 90.0) -> None:
        """Until the page says ``document.body.dataset.ready == "1"``."""
        deadline = time.monotonic() + seconds
        while self.evaluate("document.body && document.body.dataset.ready") != "1":
            assert time.monotonic() < deadline, "the page did not load: " + str(
                self.evaluate("document.body && document.body.innerText.slice(0, 300)")
            )
            time.sleep(0.25)

    def screenshot(self, out: Path, hash_: str | None = None) -> np.ndarray:
        """The 3D pane (side panel cut off) after setting the URL hash, (H, W, 3)."""
        if hash_ is not None:
            self.evaluate(f"location.hash = {json.dumps(hash_)}")
        # Two animation frames: the hash handler ran and MeshCat drew the scene.
        self.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        data = self.call("Page.captureScreenshot", self.session, format="png")["data"]
        out.write_bytes(base64.b64decode(data))
        pixels = np.asarray(Image.open(out).convert("RGB"), dtype=np.int16)
        assert pixels.shape[:2] == (HEIGHT, WIDTH), pixels.shape
        return pixels[:, : WIDTH - PANEL - 2]

    def close(self) -> None:
        self.process.kill()
        self.process.wait(timeout=30)
        os.close(self._read)
        os.close(self._write)


@pytest.fixture(scope="module")
def page(run_dir: Path) -> Browser:
    """The run's replay page, loaded once in Chromium."""
    opened = Browser((run_dir / "replay.html").resolve().as_uri() + "#t=0.5")
    try:
        opened.wait_ready()
        yield opened
    finally:
        opened.close()


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels whose colour differs by more than 24 (of 255) in some channel."""
    return float(np.mean(np.max(np.abs(a - b), axis=-1) > 24))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay") / "run"
    scenario = replace(load("paper"), duration_s=1.0)
    run_scenario(scenario, "rwoa", "kinematic", out_dir=out, progress=False, plots=False)
    return out


def test_run_scenario_writes_the_page_and_the_scene_record(run_dir: Path) -> None:
    page = (run_dir / "replay.html").read_text(encoding="utf-8")
    assert "MeshCat" in page and len(page) > 1_000_000  # the viewer and the meshes inlined
    # Self-contained: nothing is loaded from elsewhere (no src/href attribute on a tag).
    assert not re.search(r"<(script|link|img|iframe)\b[^>]*\b(src|href)\s*=", page)
    scene = read_scene_info(run_dir, 2)
    assert scene.obstacle_names == ("obstacle 1", "obstacle 2")
    np.testing.assert_allclose(scene.obstacle_margins, [[3.6] * 3, [1.2] * 3])
    np.testing.assert_allclose(scene.target_position, [0.399, 0.6, 0.295])
    assert scene.critical_distance == 0.1 and scene.influence_distance == 0.35


def test_frames_reproduce_the_metrics_clearance(run_dir: Path) -> None:
    frames = load_frames(run_dir, fps=100.0)  # the control rate: every control sample
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert frames.t.size == 101 and frames.visual_pose.shape == (101, 11, 4, 4)
    # The metrics' minimum is over physics steps, the frames' over control steps.
    assert frames.clearance.min() >= metrics["min_clearance_m"] - 1e-9
    assert frames.clearance.min() <= metrics["min_clearance_m"] + 0.01
    body = np.isfinite(frames.critical_distance)
    assert body.any()  # obstacle 2 comes within d_i of the body
    assert np.all(frames.critical_distance[body] <= 0.35 + 1e-9)
    gap = np.linalg.norm(frames.critical_point - frames.critical_obstacle_point, axis=1)
    np.testing.assert_allclose(gap[body], np.abs(frames.critical_distance[body]), atol=1e-6)


def test_page_loads_in_chromium_and_draws_the_robot(page: Browser, tmp_path: Path) -> None:
    assert page.evaluate("document.getElementById('loading') === null")  # removed when drawn
    full = page.screenshot(tmp_path / "full.png", "t=0.5")
    no_robot = page.screenshot(tmp_path / "no_robot.png", "t=0.5&hide=robot")
    assert np.std(full) > 10 and len(np.unique(full.reshape(-1, 3), axis=0)) > 200  # not blank
    robot = changed(full, no_robot)
    assert robot > 0.02, f"the robot covers {robot:.2%} of the scene"
    # Its pixels are the robot's light grey (visual meshes, MeshCat's lighting).
    grey = np.all(full > 150, axis=-1) & (np.ptp(full, axis=-1) < 30)
    assert np.mean(grey & (np.max(np.abs(full - no_robot), axis=-1) > 24)) > 0.01


def test_the_time_in_the_hash_and_the_slider_move_the_robot(page: Browser, tmp_path: Path) -> None:
    only_robot = "hide=obstacles,path,critical,margins"
    early = page.screenshot(tmp_path / "early.png", f"t=0&{only_robot}")
    late = page.screenshot(tmp_path / "late.png", f"t=1&{only_robot}")
    moved = changed(early, late)
    assert moved > 0.005, f"the robot moved over {moved:.2%} of the scene between 0 and 1 s"
    # The slider: as a user drags it back to 0, the picture is the t = 0 one again.
    page.evaluate(
        "(() => { const s = document.getElementById('slider'); s.value = 0;"
        " s.dispatchEvent(new Event('input')); })()"
    )
    assert page.evaluate("document.getElementById('time').textContent") == "t = 0.000 s"
    dragged = page.screenshot(tmp_path / "dragged.png")
    assert changed(dragged, early) < 0.2 * moved


def test_page_of_several_runs_switches_between_them(run_dir: Path) -> None:
    frames = load_frames(run_dir, fps=10.0)
    text = replay_html([frames, replace(frames, name="b")], "two runs")
    data = json.loads(re.search(r'id="rwoa-data"[^>]*>(.*?)</script>', text, re.S).group(1))
    assert [run["name"] for run in data["runs"]] == ["rwoa", "b"]
    assert len(data["runs"][1]["t"]) == 11 and data["has_margins"]
    assert data["influence_distance"] == 0.35
    with pytest.raises(ValueError, match="same obstacles"):
        replay_html([frames, replace(frames, obstacle_axes=frames.obstacle_axes[:1])], "x")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["replay", "{missing}", "--out", "x.html"], "RUN_DIR"),
        (["replay", "{run}"], "at least one of --out, --video, --gif"),
        (["replay", "{run}", "--out", "{tmp}/x.txt"], "a .html file"),
        (["replay", "{run}", "--video", "{tmp}/x.avi"], "a .mp4 or .gif file"),
        (["replay", "{run}", "--video", "{tmp}/x.mp4", "--fps", "10"], "fps"),
    ],
)
def test_replay_cli_errors_are_one_line(
    run_dir: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    message: str,
) -> None:
    names = {"run": str(run_dir), "missing": str(tmp_path / "nothing"), "tmp": str(tmp_path)}
    assert main([a.format(**names) for a in argv]) == 2
    error = capsys.readouterr().err
    assert error.startswith("rwoa: error: ") and message in error and error.count("\n") == 1


def test_a_bad_scene_record_names_the_file(run_dir: Path, tmp_path: Path) -> None:
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    (copy / SCENE_FILE).write_text('{"obstacle_names": ["only one"], "obstacle_margins": [1]}')
    with pytest.raises(ValueError, match="replay_scene.json"):
        read_scene_info(copy, 2)


def test_view_fails_with_one_line_when_the_server_cannot_start(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import meshcat.visualizer

    def no_server(*args: object, **kwargs: object) -> None:
        raise OSError("address already in use")

    monkeypatch.setattr(meshcat.visualizer, "ViewerWindow", no_server)
    argv = ["run", "paper", "--sim", "kinematic", "--view", "--out", str(tmp_path / "run")]
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert error == (
        "rwoa: error: --view: MeshCat's server could not start (address already in use)\n"
    )


def test_live_view_shows_the_run_in_the_browser(tmp_path: Path) -> None:
    from rwoa.replay.live import start_view, stop_view

    window = start_view()
    try:
        scenario = replace(load("paper"), duration_s=0.3)
        started = time.monotonic()
        result = run_scenario(scenario, "rwoa", "kinematic", progress=False, view=window)
        assert time.monotonic() - started >= 0.3  # paced to real time
        assert result.metrics["duration_s"] == 0.3
        live = Browser(window.web_url)
        try:
            robot = "Object.keys(viewer.scene_tree.find(['robot']).children).length"
            deadline = time.monotonic() + 60
            while not live.evaluate(f"typeof viewer !== 'undefined' && {robot}"):
                assert time.monotonic() < deadline, "the live page never got the robot"
                time.sleep(0.25)
            shown = live.screenshot(tmp_path / "live.png")
            live.evaluate("viewer.set_property(['robot'], 'visible', false)")
            hidden = live.screenshot(tmp_path / "live_no_robot.png")
        finally:
            live.close()
    finally:
        stop_view(window)
    assert changed(shown, hidden) > 0.002
