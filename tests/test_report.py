"""The HTML report of a real clip: every file it references exists, plots and video hold pictures, the page
works offline in headless Chromium; the video's frames; progress bars stay quiet off a terminal."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from naomimic.sim.loop import simulate
from naomimic.sources import read_motion
from naomimic.viewer.cli import Session
from naomimic.viewer.live import Recorder, Recording
from naomimic.viewer.report import write_report

from test_viewer import browser, clip, colours, needs_chromium, person_pixels, robot_pixels, screenshot  # noqa: F401

CLIP = "bandai_namco/dataset-1_bow_normal_001.bvh"  # 4.6 s, a bow


@pytest.fixture(scope="module")
def report(shared_mocap, tmp_path_factory):
    """(index.html, recording, result) of the real clip's report."""
    skeleton = read_motion(shared_mocap / CLIP)
    recording = Recording(source=skeleton.source)
    result = simulate(skeleton, on_tick=Recorder(recording, skeleton))
    recording.finish(result)
    summary = {"source": skeleton.source} | result.summary()
    return write_report(tmp_path_factory.mktemp("report"), recording, result, skeleton, summary), recording, result


def referenced(index) -> list[str]:
    return re.findall(r'(?:src|href)="([^"]+)"', index.read_text())


def test_every_referenced_file_exists_and_nothing_is_fetched(report):
    index, _, result = report
    files = referenced(index)
    assert {"robot.mp4", "plots/joints.png", "plots/gcom.png", "plots/pid.png", "plots/phases.png",
            "plots/similarity.png"} <= set(files)
    for name in files:
        assert not re.match(r"^[a-z]+:|^/", name), f"{name}: not a relative link"
        assert (index.parent / name).is_file() and (index.parent / name).stat().st_size > 1000, name
    assert "http" not in index.read_text()
    summary = json.loads((index.parent / "summary.json").read_text())
    assert summary["frames"] == len(result.times) and CLIP.split("/")[-1] in summary["source"]
    assert f"<td>{summary['mean_direction_similarity']}</td>" in index.read_text()


def test_plots_are_pictures(report):
    import matplotlib.image

    index, _, _ = report
    for name in referenced(index):
        if name.endswith(".png"):
            image = matplotlib.image.imread(index.parent / name)[..., :3]
            assert image.shape[0] > 200 and image.shape[1] > 800 and colours(image) > 30, name


def test_the_video_shows_robot_and_person(report):
    import imageio_ffmpeg

    index, recording, _ = report
    video = index.parent / "robot.mp4"
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(video))
    assert abs(seconds - (recording.times[-1] - recording.times[0])) < 0.2 and frames >= 25 * seconds - 2
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    assert meta["size"] == (640, 360)
    frame = np.frombuffer(next(reader), np.uint8).reshape(360, 640, 3) / 255.0
    reader.close()
    assert colours(frame) > 200 and person_pixels(frame) > 100 and robot_pixels(frame) > 1000


@needs_chromium
def test_the_report_page_loads_offline(report, browser, tmp_path):
    import matplotlib.image

    index, _, _ = report
    screenshot(browser, index.as_uri(), tmp_path / "top.png")  # the summary's table fills the first screen
    browser.execute_script("document.images[0].scrollIntoView()")  # the first plot
    browser.save_screenshot(str(tmp_path / "report.png"))
    assert colours(matplotlib.image.imread(tmp_path / "report.png")[..., :3]) > 50
    loaded = browser.execute_script(
        "return [...document.images].every(i => i.complete && i.naturalWidth > 0)")
    assert loaded and len(browser.find_elements("tag name", "img")) == 5
    size = browser.execute_script(
        "const v = document.querySelector('video'); return new Promise(ok => v.readyState >= 1 ?"
        " ok([v.videoWidth, v.videoHeight]) : v.addEventListener('loadedmetadata', () => ok([v.videoWidth,"
        " v.videoHeight])))")
    assert size == [640, 360]  # the MP4 plays in a browser


def test_progress_bars_are_quiet_off_a_terminal(capsys):
    skeleton = clip(0.0, 0.3)
    session = Session(skeleton)
    result = simulate(skeleton, on_tick=session.on_tick)
    session.finish(result)
    assert session.progress.disable and len(session.recording) == len(result.times)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("output", [["--video", "robot.mp4", "--json", "s.json"], ["--report", "report"]])
def test_without_a_renderer_a_video_fails_at_once_and_writes_nothing(tmp_path, output):
    """glfw with no display cannot render offscreen: the command says so in one line, exit 2, before it
    simulates, and writes neither the video nor the JSON summary."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"} | {"MUJOCO_GL": "glfw"}
    run = subprocess.run([sys.executable, "-m", "naomimic.cli", "simulate", "--builtin", *output], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=120)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and "MUJOCO_GL=glfw" in lines[0] and "render" in lines[0]
    assert not any(tmp_path.iterdir())


def test_ctrl_c_while_the_video_encodes_leaves_nothing(tmp_path):
    """`simulate --video`, interrupted while the MP4 encodes (its temporary file is there, beside where it
    goes): exit 130, and neither the video nor its temporary file is left."""
    video = tmp_path / "s.mp4"
    process = subprocess.Popen([sys.executable, "-m", "naomimic.cli", "simulate", "--builtin", "--video", str(video)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while not list(tmp_path.glob(".s.*.mp4")) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # some frames in
    assert process.poll() is None, "the video was written before it could be interrupted"
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130 and "interrupted" in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())
