"""``rwoa replay RUN_DIR --video FILE.mp4 --gif FILE.gif`` (rwoa.replay.video), end to end.

The commands run in a subprocess, as a user runs them: MuJoCo picks its OpenGL platform
when first imported, and the video module must choose the offscreen one (EGL) first.
The run: the paper's scenario cut to 1 s, kinematic simulator.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image, ImageSequence

from rwoa.sim.scenario import scenario_path


def rwoa(*args: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "rwoa.cli", *args]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    return result


@pytest.fixture(scope="module")
def videos(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    folder = tmp_path_factory.mktemp("video")
    text = scenario_path("paper").read_text()
    assert "duration_s = 5.0" in text
    scenario = folder / "paper_1s.toml"
    scenario.write_text(text.replace("duration_s = 5.0", "duration_s = 1.0"))
    run = folder / "run"
    flags = ["--sim", "kinematic", "--no-plots", "--no-replay", "--no-progress"]
    rwoa("run", str(scenario), "--out", str(run), *flags)
    mp4, gif = folder / "run.mp4", folder / "run.gif"
    printed = rwoa("replay", str(run), "--video", str(mp4), "--gif", str(gif)).stdout
    return mp4, gif, printed


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels whose colour differs by more than 24 (of 255) in some channel."""
    return float(np.mean(np.max(np.abs(a.astype(int) - b.astype(int)), axis=-1) > 24))


def test_mp4_has_30_frames_per_second_of_run_time_and_the_arm_moves(
    videos: tuple[Path, Path, str],
) -> None:
    mp4, _, printed = videos
    assert f"wrote {mp4} (31 frames at 30.0 fps of run time, 640x480" in printed
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert frames == 31  # t = 0, 1/30, ..., 1 s
    assert seconds == pytest.approx(31 / 30, abs=0.02)
    reader = imageio_ffmpeg.read_frames(str(mp4))
    meta = next(reader)
    assert meta["fps"] == pytest.approx(30.0) and tuple(meta["size"]) == (640, 480)
    pictures = [np.frombuffer(f, np.uint8).reshape(480, 640, 3) for f in reader]
    assert len(pictures) == 31
    first, last = pictures[0], pictures[-1]
    assert np.std(first) > 20  # a drawn scene, not a blank frame
    scene = slice(80, 400)  # between the text (top) and the clearance strip (bottom)
    assert changed(first[scene], last[scene]) > 0.01
    # The time is drawn on the frames: the top rows change from frame to frame.
    assert changed(pictures[0][:30], pictures[15][:30]) > 0.001


def test_gif_plays_at_the_run_speed(videos: tuple[Path, Path, str]) -> None:
    _, gif, _ = videos
    with Image.open(gif) as image:
        assert image.n_frames == 34  # 100/3 fps: t = 0, 0.03, ..., 0.99 s
        durations = {frame.info["duration"] for frame in ImageSequence.Iterator(image)}
        pictures = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(image)]
    assert durations == {30}  # ms: 33.3 frames per second of run time
    assert changed(pictures[0][80:400], pictures[-1][80:400]) > 0.01
