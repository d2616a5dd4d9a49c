"""The recording the viewer shows (against MuJoCo's ground truth), the viser page in headless Chromium,
its timeline, live mode, and the ``view`` command line."""

from __future__ import annotations

import argparse
import functools
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from naomimic.human.skeleton import INDEX, Skeleton
from naomimic.sim.loop import simulate
from naomimic.sim.simulation import Simulation
from naomimic.sources.builtin import builtin_motion
from naomimic.viewer.live import Placement, Recorder, Recording, torso_pose

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
needs_chromium = pytest.mark.skipif(CHROMIUM is None or CHROMEDRIVER is None,
                                    reason="no Chromium (Debian packages chromium and chromium-driver)")
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--no-first-run", "--window-size=1200,800")


def clip(start: float, end: float) -> Skeleton:
    """A part of the built-in motion, its time starting at 0."""
    s = builtin_motion()
    keep = (s.times >= start) & (s.times < end)
    return Skeleton(s.times[keep] - s.times[keep][0], s.positions[keep], "builtin")


@functools.cache
def simulated(start: float = 28.0, end: float = 30.0):
    """(skeleton, recording, result) of a part of the built-in motion (28-30 s: on one leg, then down)."""
    skeleton = clip(start, end)
    recording = Recording(source=skeleton.source)
    result = simulate(skeleton, on_tick=Recorder(recording, skeleton))
    recording.finish(result)
    return skeleton, recording, result


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium (the system's, driven by the system's chromedriver), empty profile, software GL."""
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    with tempfile.TemporaryDirectory() as profile:
        for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={profile}"):
            options.add_argument(flag)
        driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
        yield driver
        driver.quit()


def screenshot(browser, url: str, path: Path, ready=lambda image: True, timeout: float = 90.0) -> np.ndarray:
    """The screenshot (RGB floats (h, w, 3), also saved to ``path``) of ``url`` once ``ready(image)`` holds,
    or the last one after ``timeout`` s (software WebGL on a busy machine can take a while)."""
    import matplotlib.image

    browser.get(url)
    end = time.monotonic() + timeout
    while True:
        browser.save_screenshot(str(path))
        image = matplotlib.image.imread(path)[..., :3]
        if ready(image) or time.monotonic() > end:
            return image
        time.sleep(0.5)


def colours(image: np.ndarray) -> int:
    """The number of distinct colours (5 bits per channel) in an RGB float image."""
    q = (image * 31).astype(int)
    return len(np.unique(q[..., 0] * 1024 + q[..., 1] * 32 + q[..., 2]))


def test_ticks_are_the_simulators_ground_truth():
    sim = Simulation()
    m = sim.reset(np.zeros(26))
    rng = np.random.default_rng(1)
    for _ in range(20):
        m = sim.step(m.q + rng.uniform(-0.05, 0.05, 26), 0.01)
    recording = Recording()
    tick = recording.add(0.0, m.q, sim.command, torso_pose(sim), (True, True))
    for link in ("Head", "LForeArm", "r_ankle", "LTibia"):
        np.testing.assert_allclose(tick.links[recording.kin.link_index(link)][:3, 3], sim.data.body(link).xpos,
                                   atol=1e-5)
    np.testing.assert_allclose(tick.com, sim.data.subtree_com[sim.model.body("torso").id], atol=1e-5)
    assert tick.margin > 0.01  # standing still on both feet: the GCoM well inside
    assert len(recording) == 1 and recording.at(5.0) == 0


def test_a_real_robots_tick_from_imu_and_fsrs():
    sim = Simulation()
    m = sim.reset(np.zeros(26))
    for _ in range(30):
        m = sim.step(m.q, 0.01)
    recording = Recording()
    truth = recording.add(0.0, m.q, m.q, torso_pose(sim), (True, True))
    tick = Recorder(recording).measured(m.time, m, m.q)
    shift = tick.links[0][:3, 3] - truth.links[0][:3, 3]
    np.testing.assert_allclose(tick.links[:, :3, 3] - shift, truth.links[:, :3, 3], atol=1e-6)
    assert abs(shift[2]) < 0.003 and tick.feet == (True, True)  # the soles on the floor, both loaded
    assert abs(tick.margin - truth.margin) < 1e-6


def test_the_person_is_scaled_to_the_robot_and_stands_on_its_feet():
    skeleton, recording, result = simulated()
    assert len(recording) == len(result.times) and recording.times == list(result.times)
    first = recording[0]
    robot = recording.robot
    legs = first.human[INDEX["left_hip"], 2] - first.human[INDEX["left_foot"], 2]
    assert 0.7 < legs / (-robot.joint("LKneePitch").origin[2] - robot.joint("LAnklePitch").origin[2]) < 1.1
    feet = first.human[[INDEX["left_foot"], INDEX["right_foot"]]]
    soles = np.mean([recording.sole_corners(first.links, s).mean(axis=0) for s in (0, 1)], axis=0)
    np.testing.assert_allclose(feet[:, :2].mean(axis=0), soles, atol=0.03)
    assert feet[:, 2].min() < 0.03  # a foot on the floor
    # the person faces +x, as the robot: the left hip on the +y side
    assert first.human[INDEX["left_hip"], 1] > first.human[INDEX["right_hip"], 1]
    assert all(t.status is not None and t.person is not None for t in recording)
    assert all(t.phase.startswith("balance ") for t in recording)
    assert len({t.status.phase for t in recording}) > 1  # the person stands on one leg, then on both


def test_placement_turns_a_person_facing_y():
    frames = clip(0.0, 0.5).positions
    turned = frames @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]).T * 2.0 + (5.0, -3.0, 0.0)  # faces +y, 2x
    a = Placement.fit(frames, Recording().robot, np.zeros(2))
    b = Placement.fit(turned, Recording().robot, np.zeros(2))
    np.testing.assert_allclose(a(frames), b(turned), atol=1e-9)


@pytest.fixture(scope="module")
def viewer():
    from naomimic.viewer.scene import Viewer

    _, recording, _ = simulated()
    v = Viewer(recording, port=0, verbose=False)
    yield v
    v.close()


def test_binds_to_localhost_by_default(viewer):
    from naomimic.viewer.cli import HOST

    assert viewer.server.get_host() == "127.0.0.1" == HOST and viewer.url.startswith("http://127.0.0.1:")


@pytest.mark.parametrize("host", ["10.9.9.9", "example.invalid", "999.1.1.1"])
def test_a_host_it_cannot_listen_on_is_refused_at_once(host):
    """viser waits for ever on an address it cannot bind, and a name's lookup waits for DNS: the
    command refuses such a --host in one line, exit 2, before it simulates."""
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-m", "naomimic.cli", "view", "--builtin", "--host", host],
                         capture_output=True, text=True, timeout=60)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and host in lines[0] and "--host" in lines[0]


def test_timeline_shows_and_plays(viewer):
    n = len(viewer.recording)
    viewer.show(n // 2)
    assert viewer.index == n // 2 and f"t = {viewer.recording[n // 2].time:.2f} s" in viewer._status.content
    assert "LKneePitch" in viewer._angles.content
    viewer.done()  # plays from the start
    time.sleep(0.5)
    viewer.pause()
    k = viewer.index
    assert 0 < k < n // 2
    time.sleep(0.2)
    assert viewer.index == k  # paused


def person_pixels(image: np.ndarray) -> int:
    """Pixels of the stick figure's blue."""
    return int(np.sum((image[..., 2] > 0.6) & (image[..., 0] < 0.35) & (image[..., 1] < 0.6)))


def robot_pixels(image: np.ndarray) -> int:
    """Pixels of the robot's light grey (shaded)."""
    return int(np.sum((np.ptp(image, axis=-1) < 0.05) & (image.mean(axis=-1) > 0.5) & (image.mean(axis=-1) < 0.85)))


def scene_part(image: np.ndarray) -> np.ndarray:
    """The screenshot without viser's notification (top left) and GUI panel (right)."""
    return image[160:, : image.shape[1] * 2 // 3]


@needs_chromium
def test_the_page_loads_and_shows_the_scene(viewer, browser, tmp_path):
    viewer.pause()
    viewer.show(len(viewer.recording) - 1)
    shows = lambda image: person_pixels(scene_part(image)) > 200 and robot_pixels(scene_part(image)) > 2000
    image = screenshot(browser, viewer.url, tmp_path / "viewer.png", shows)
    assert shows(image), "no robot and person in the page's scene"
    assert colours(scene_part(image)) > 100
    assert "t = " in browser.find_element("tag name", "body").text  # the status panel, from the server


def test_live_mode_follows_the_run():
    """The page shows the newest tick, at most `FPS` times a second of wall-clock time: the run pauses
    for longer than that once, after tick 30 (this 0.6 s clip simulates within 1 / FPS on a fast machine,
    where the page then showed only tick 0), and the next tick must be on the page."""
    from naomimic.viewer.cli import Session
    from naomimic.viewer.scene import FPS

    skeleton = clip(10.0, 10.6)
    session = Session(skeleton, view=True, port=0)
    shown = []

    def on_tick(sim, status):
        session.on_tick(sim, status)
        shown.append(session.viewer.index)
        if len(shown) == 30:
            time.sleep(1.5 / FPS)

    try:
        result = simulate(skeleton, on_tick=on_tick)
        assert len(session.recording) == len(result.times)
        assert shown[0] == 0 and shown[30] == 30 and session.viewer._live.value  # it followed the run
        session.recording.finish(result)
        session.viewer.done()
        assert not session.viewer._live.value
    finally:
        session.viewer.close()


def test_view_command_line():
    from naomimic.cli import source_arguments
    from naomimic.viewer.cli import add_view_report_args, cmd_view, register

    robot = argparse.ArgumentParser(add_help=False)
    robot.add_argument("--robot", default="v6")
    p = argparse.ArgumentParser()
    register(p.add_subparsers(dest="command"), {"robot": robot, "source": source_arguments()})
    args = p.parse_args(["view", "--builtin"])
    assert (args.host, args.port, args.run, args.report) == ("127.0.0.1", 8080, cmd_view, None)
    s = argparse.ArgumentParser()
    add_view_report_args(s)
    args = s.parse_args(["--view", "--report", "out", "--port", "9000"])
    assert (args.view, args.report, args.port, args.host) == (True, Path("out"), 9000, "127.0.0.1")
