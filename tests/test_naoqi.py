"""`naomimic run` against the stand-in robot: a libqi process speaking NAOqi's protocol on 127.0.0.1.

Every test starts its own stand-in (`naomimic.outputs.standin`) on a free port and the command line
in another process, then reads the stand-in's call log: the order of the calls, every streamed
command within the joint, coupled, speed and acceleration limits, the rate, the closed loop on the
simulated robot, a killed robot, Ctrl-C, a fall, a wrong body.
"""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

qi = pytest.importorskip("qi", reason="the NAOqi Python SDK is not installed (pip install qi)")
qi.logging.setLevel(qi.logging.ERROR)

from naomimic.errors import InputError  # noqa: E402
from naomimic.outputs.naoqi import (INERTIAL_KEY, inertial_angles, parse_version, sensor_keys,  # noqa: E402
                                    torso_rotation)
from naomimic.outputs.naoqi_cli import read_source  # noqa: E402
from naomimic.human.tracking import standing  # noqa: E402
from naomimic.robot.description import load_robot  # noqa: E402
from naomimic.robot.limits import coupled_tables, within_limits  # noqa: E402
from naomimic.safety import MAX_ACCELERATION, SPEED_FRACTION  # noqa: E402
from naomimic.sources.builtin import builtin_motion  # noqa: E402

RATE = 50.0
ROBOT = load_robot("v6")
MOTION = ("setAngles", "angleInterpolation", "angleInterpolationWithSpeed", "goToPosture")


@contextmanager
def standin(tmp_path: Path, *flags: str):
    """A stand-in robot process: yields (url, call log path, process)."""
    log = tmp_path / "calls.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "naomimic.outputs.standin", "--port", "0", "--log", str(log),
                             *flags], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("ready tcp://127.0.0.1:"), f"the stand-in did not start: {line!r}"
        yield line.split()[1], log, proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(10)


def cli(url: str, source: str, *args: str, sigint_ignored: bool = False) -> subprocess.Popen:
    """``naomimic run``; ``sigint_ignored``: started as a shell starts a background job, SIGINT ignored."""
    command = [sys.executable, "-m", "naomimic.outputs.naoqi_cli", "--source", source, "--robot", url, *args]
    if sigint_ignored:
        command = ["sh", "-c", 'trap "" INT; exec "$@"', "sh", *command]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def record_arg(tmp_path: Path) -> tuple[str, str]:
    return "--record", str(tmp_path / "run.json")


def calls(log: Path) -> list[dict]:
    return [json.loads(line) for line in log.read_text().splitlines() if line.strip()]


def wait_for_streaming(log: Path, commands: int = 25, timeout: float = 30.0) -> None:
    end = time.monotonic() + timeout
    while sum(c["method"] == "setAngles" for c in calls(log)) < commands:
        assert time.monotonic() < end, "the robot was never streamed to"
        time.sleep(0.1)


def ask(url: str, method: str, *args):
    """Call the stand-in's test service."""
    session = qi.Session()
    session.connect(url)
    try:
        return getattr(session.service("StandIn"), method)(*args)
    finally:
        session.close()


def index(log: list[dict], method: str, *args, last: bool = False) -> int:
    found = [i for i, c in enumerate(log) if c["method"] == method and tuple(c["args"][:len(args)]) == args]
    assert found, f"no {method}{args} call"
    return found[-1] if last else found[0]


def assert_safe(log: list[dict], record: Path) -> np.ndarray:
    """Every setAngles is one batched call for all joints, within the joint and coupled ranges, and
    the very command the loop recorded; the recorded commands keep, for the tick times they were made
    for, the safety layer's speed and acceleration limits. Returns the wire times."""
    sent = [c for c in log if c["method"] == "setAngles"]
    assert sent and all(c["args"][0] == "Body" and len(c["args"][1]) == 26 for c in sent)
    q = np.array([c["args"][1] for c in sent])
    assert np.all(within_limits(q, ROBOT, 1e-9)), "a command outside the joint or coupled ranges"
    assert np.array_equal(q[:, ROBOT.index("LHipYawPitch")], q[:, ROBOT.index("RHipYawPitch")])
    run = json.loads(record.read_text())
    assert np.array_equal(q, np.array(run["commands"])), "the wire carried other commands than the loop's"
    dt = np.diff(run["times"])
    assert np.all(np.abs(dt * run["rate"] - np.round(dt * run["rate"])) < 1e-6) and dt.min() > 0
    v = np.diff(q, axis=0) / dt[:, None]
    assert np.all(np.abs(v) <= ROBOT.max_velocity * SPEED_FRACTION * (1 + 1e-9)), "over the speed limit"
    followers = [ROBOT.index(f) for _, f in coupled_tables(ROBOT)]  # their range may outrun acceleration
    leaders = [j for j in range(26) if j not in followers]
    a = np.diff(v, axis=0) / dt[1:, None]
    assert np.abs(a[:, leaders]).max() <= MAX_ACCELERATION * (1 + 1e-6), "over the acceleration limit"
    return np.array([c["t"] for c in sent])


def assert_call_order(log: list[dict]) -> None:
    """Stiffness on before any motion; the safe posture after the last command and before rest()."""
    methods = [c["method"] for c in log]
    first_motion = min(i for i, m in enumerate(methods) if m in MOTION)
    assert index(log, "wakeUp") < first_motion and index(log, "setStiffnesses", "Body", 1.0) < first_motion
    crouch, rest = index(log, "goToPosture", "Crouch", last=True), index(log, "rest", last=True)
    assert index(log, "setAngles", last=True) < crouch < rest
    assert not any(m in MOTION for m in methods[rest:]), "motion after rest()"


def finish(proc: subprocess.Popen, timeout: float = 60.0) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


# -- closed loop on the simulated robot ---------------------------------------------------------------


def test_wave_closed_loop_order_limits_rate(tmp_path):
    with standin(tmp_path, "--simulate") as (url, log_path, _):
        rc, out, err = finish(cli(url, "builtin:wave", *record_arg(tmp_path)))
        assert rc == 0, err
        assert not ask(url, "fallen")
    log = calls(log_path)
    assert_call_order(log)
    t = assert_safe(log, tmp_path / "run.json")
    assert abs(np.median(np.diff(t)) - 1 / RATE) < 0.1 / RATE
    summary = json.loads(out)
    assert summary["ended"] == "end of input" and summary["frames"] > 100


@pytest.mark.parametrize("sensors", ["ideal", "noisy"])
def test_one_leg_closed_loop_keeps_balance(tmp_path, sensors):
    """On one leg through NAOqi, with MuJoCo's exact sensors and with a NAO's (`sim.sensors.NOISY`)."""
    with standin(tmp_path, "--simulate", "--sensors", sensors) as (url, log_path, _):
        rc, out, err = finish(cli(url, "builtin:one_leg_left", *record_arg(tmp_path)))
        assert rc == 0, err
        assert not ask(url, "fallen")
        assert ask(url, "lifted") > 0.02, "the robot never stood on one leg"
    assert_safe(calls(log_path), tmp_path / "run.json")


def test_the_viewer_follows_every_command_sent(tmp_path):
    """`run --view`'s recording: one tick per command on the wire, the person beside the robot, and the
    robot seen from its own sensors standing inside its support polygon."""
    from naomimic.outputs.naoqi import NaoqiRobot
    from naomimic.outputs.robot_loop import play, run
    from naomimic.viewer.cli import Session

    skeleton = builtin_motion(segments=("wave",))
    session = Session(skeleton, clocked=False)  # the recording, without the page
    with standin(tmp_path, "--simulate") as (url, _, _):
        robot = NaoqiRobot("v6")
        try:
            robot.connect(url, 5.0)
            robot.check()
            result = run(play(skeleton), robot, rate=RATE, on_tick=session.on_robot_tick)
        finally:
            robot.close()
    session.finish()  # every queued tick recorded
    ticks = session.recording
    assert result.ended == "end of input" and len(ticks) == len(result.times)
    np.testing.assert_array_equal(ticks.times, result.times)
    np.testing.assert_array_equal(ticks.array("command"), result.commands)
    assert all(t.human is not None and t.status is not None for t in ticks)
    assert min(t.margin for t in ticks) > 0.0 and all(t.feet == (True, True) for t in ticks)


@pytest.mark.parametrize("sigint_ignored", [False, True])
def test_run_view_serves_the_page_then_stops_on_ctrl_c(tmp_path, sigint_ignored):
    """Also when started with SIGINT ignored, as a shell starts a background job: the replay used to
    ignore the Ctrl-C and play on (this test hung whenever make test itself ran in the background)."""
    with standin(tmp_path, "--simulate") as (url, _, _):
        proc = cli(url, "builtin:wave", "--view", "--port", "0", sigint_ignored=sigint_ignored)
        lines = []
        for line in proc.stderr:
            lines.append(line)
            if "Ctrl-C to stop" in line:
                break
        page = lines[-1].split()[1]
        assert page.startswith("http://127.0.0.1:"), lines
        with urllib.request.urlopen(page, timeout=10) as response:
            assert response.status == 200 and b"<html" in response.read().lower()
        proc.send_signal(signal.SIGINT)
        rc, out, _ = finish(proc, 30)
    assert rc == 0 and json.loads(out)["ended"] == "end of input"


# -- stopping -------------------------------------------------------------------------------------------


def test_ctrl_c_settles_crouches_then_rests(tmp_path):
    with standin(tmp_path) as (url, log_path, _):
        proc = cli(url, "builtin", *record_arg(tmp_path))
        wait_for_streaming(log_path)
        interrupted = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        rc, out, err = finish(proc, 30)
        assert rc == 130, err
        assert json.loads(out)["ended"] == "interrupted"
    log = calls(log_path)
    assert_call_order(log)
    assert_safe(log, tmp_path / "run.json")
    after = [c["method"] for c in log if c["t"] > interrupted]
    assert after.count("setAngles") >= 2 * RATE, "no settling into the standing pose"


def test_disconnect_mid_run_exits_3_with_one_line(tmp_path):
    with standin(tmp_path) as (url, log_path, robot):
        proc = cli(url, "builtin")
        wait_for_streaming(log_path)
        robot.kill()
        rc, out, err = finish(proc, 20)
    assert rc == 3
    lines = err.strip().splitlines()
    assert len(lines) == 2 and lines[1].startswith("naomimic: lost the robot at tcp://127.0.0.1:"), err


@pytest.mark.parametrize("source, problem", [("camera:0", "camera:0: "), ("camera:front", "is not a camera")])
def test_a_camera_that_is_not_there_exits_2_before_any_motion(tmp_path, source, problem):
    with standin(tmp_path) as (url, log_path, _):
        rc, _, err = finish(cli(url, source), 60)
    lines = err.strip().splitlines()
    assert rc == 2 and lines[-1].startswith(f"naomimic: {source}") and problem in lines[-1], err
    assert "Traceback" not in err
    assert not any(c["method"] in MOTION for c in calls(log_path))  # no camera here: nothing moved


def test_unreachable_robot_exits_3(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rc, _, err = finish(cli(f"tcp://127.0.0.1:{port}", "builtin:wave"), 20)
    assert rc == 3 and err.strip().startswith("naomimic: cannot reach the robot"), err


def test_fall_stops_without_moving_and_exits_4(tmp_path):
    with standin(tmp_path) as (url, log_path, _):
        proc = cli(url, "builtin")
        wait_for_streaming(log_path)
        fell = time.perf_counter()
        ask(url, "fall")
        rc, out, err = finish(proc, 20)
        assert rc == 4, err
    assert "fell" in err and json.loads(out)["ended"] == "fell"
    after = [c for c in calls(log_path) if c["t"] > fell]
    assert not any(c["method"] in ("goToPosture", "rest") for c in after)
    assert after[-1]["method"] == "setStiffnesses" and after[-1]["args"] == ["Body", 0.0]


def test_wrong_body_version_is_refused_before_any_motion(tmp_path):
    with standin(tmp_path, "--version", "v5") as (url, log_path, _):
        rc, _, err = finish(cli(url, "builtin:wave", "--robot-version", "v6"), 20)
    assert rc == 2 and "is a NAO v5, not v6" in err
    assert not any(c["method"] in ("wakeUp", "setStiffnesses", *MOTION) for c in calls(log_path))


def test_naoqi_balance_mode_uses_the_whole_body_balancer(tmp_path):
    with standin(tmp_path) as (url, log_path, _):
        rc, _, err = finish(cli(url, "builtin:one_leg_left", "--balance", "naoqi", *record_arg(tmp_path)))
        assert rc == 0, err
    log = calls(log_path)
    assert index(log, "wbEnable", True) < index(log, "wbFootState", "Fixed", "Legs") < index(log, "setAngles")
    assert index(log, "wbGoToBalance", "LLeg") < index(log, "wbFootState", "Free", "RLeg")
    assert index(log, "wbEnable", False) < index(log, "goToPosture", "Crouch", last=True)
    assert_safe(log, tmp_path / "run.json")


# -- pieces ---------------------------------------------------------------------------------------------


def test_imu_angles_round_trip():
    for roll, pitch in [(0.0, 0.0), (0.1, -0.3), (-0.5, 0.7)]:
        R = torso_rotation(roll, pitch)
        assert np.allclose(R @ R.T, np.eye(3)) and np.allclose(inertial_angles(R), (roll, pitch))
    assert torso_rotation(0.0, 0.2)[0, 2] > 0  # AngleY > 0: the torso's z axis leans forward (+x)


def test_a_diverged_simulation_stops_the_stand_in(capsys, monkeypatch, tmp_path):
    """The simulated body's ticker ends with one line instead of dying in its thread while the stand-in
    serves a frozen robot: the stand-in stops, so its clients lose the robot."""
    from naomimic.outputs.standin import Body

    monkeypatch.chdir(tmp_path)  # MuJoCo writes the warning to MUJOCO_LOG.TXT
    body = Body("v6", simulate=True)
    body.sim.data.qvel[:] = 1e12  # what an unstable integration produces
    stop = threading.Event()
    body.run(stop)  # returns: a raise would end the ticker's thread and leave the stand-in running
    assert stop.is_set()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("stand-in: the simulation diverged") and err[0].endswith("stopping")


def test_the_simulated_body_keeps_real_time_through_a_stall():
    """Ticks held up (here by the body's lock, taken for 100 ms as a busy host would starve the ticker)
    are caught up: the physics stays on the wall clock, so a motion played in real time cannot outrun it."""
    from naomimic.outputs.standin import Body

    body = Body("v6", simulate=True)
    stop = threading.Event()
    ticker = threading.Thread(target=body.run, args=(stop,))
    start, physics = time.perf_counter(), body.sim.data.time
    ticker.start()
    time.sleep(0.3)
    with body.lock:
        time.sleep(0.1)
    time.sleep(0.3)
    stop.set()
    ticker.join()
    assert abs((body.sim.data.time - physics) - (time.perf_counter() - start)) < 0.04


def test_the_simulated_body_serves_what_its_sensors_read():
    """With a sensor model, ALMemory's encoders take whole steps of 12 bits a turn and AngleX/AngleY
    stray from the simulated torso's; without one, they are MuJoCo's."""
    from naomimic.outputs.standin import Body
    from naomimic.sim.sensors import ENCODER_RESOLUTION, IDEAL, NOISY

    keys = sensor_keys(ROBOT.joint_names)
    for model, exact in ((NOISY, False), (IDEAL, True)):
        body = Body("v6", simulate=True, sensors=model)
        start = time.perf_counter()  # the ticks' due times are on the clock the body's moves use
        for k in range(5):
            body.step(start + k * body.tick)
        angles = inertial_angles(body.sim.measure().torso)
        served = [body.memory[INERTIAL_KEY.format(k)] for k in ("AngleX", "AngleY")]
        steps = np.array([body.memory[k] for k in keys[:26]]) / ENCODER_RESOLUTION
        assert np.allclose(steps, np.round(steps), atol=1e-6) != exact
        assert np.allclose(served, angles, atol=1e-9) == exact


def test_sensors_need_the_simulation():
    proc = subprocess.run([sys.executable, "-m", "naomimic.outputs.standin", "--port", "0", "--sensors", "noisy"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--sensors needs --simulate" in proc.stderr


def test_sensor_keys_and_versions():
    keys = sensor_keys(ROBOT.joint_names)
    assert len(keys) == 26 + 8 + 8 and keys[0] == "Device/SubDeviceList/HeadYaw/Position/Sensor/Value"
    assert keys[-1] == "Device/SubDeviceList/RFoot/FSR/RearRight/Sensor/Value"
    assert [parse_version(v) for v in ("VERSION_40", "VERSION_50", "VERSION_60", "?")] == ["v4", "v5", "v6", None]


def test_standing_pose_keeps_place_heading_and_size():
    person = builtin_motion(segments=("one_leg_left",)).positions[200] * 0.9
    c, s = math.cos(2.0), math.sin(2.0)
    person = person @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + (1.0, -2.0, 0.0)
    stand = standing(person)
    hips, feet = [9, 12], [11, 14]
    assert np.allclose(stand[hips].mean(0)[:2], person[hips].mean(0)[:2])
    assert np.isclose(stand[feet, 2].min(), person[feet, 2].min()) and np.ptp(stand[feet, 2]) < 1e-9
    def heading(p):
        return math.atan2(*(p[9] - p[12])[[1, 0]])
    assert math.isclose(heading(stand), heading(person), abs_tol=1e-9)


def test_sources():
    assert len(read_source("builtin:wave")) > 100
    with pytest.raises(InputError, match="unknown segments"):
        read_source("builtin:moonwalk")


def test_run_is_a_naomimic_command():
    from naomimic import cli as naomimic_cli

    choices = next(a for a in naomimic_cli.parser()._actions if a.dest == "command").choices
    if "run" not in choices:
        pytest.skip("naomimic.cli does not register `naomimic run` yet (naoqi_cli.register)")
    args = naomimic_cli.parser().parse_args(["run", "--source", "builtin", "--robot", "tcp://127.0.0.1:9559"])
    assert args.rate == RATE and args.robot_version == "v6" and args.balance == "ankle"


def test_the_last_guard_refuses_every_command_outside_the_joint_or_coupled_ranges():
    from naomimic.outputs.naoqi import NaoqiRobot

    robot, rng = NaoqiRobot("v6"), np.random.default_rng(5)
    beyond = rng.uniform(ROBOT.lower - 0.1, ROBOT.upper + 0.1, (300, 26))
    inside = rng.uniform(ROBOT.lower, ROBOT.upper, (3000, 26))
    coupled = inside[~within_limits(inside, ROBOT)]  # every joint in its range, a coupled range broken
    assert len(coupled) > 100
    for q in np.concatenate([beyond[~within_limits(beyond, ROBOT)], coupled]):
        with pytest.raises(ValueError, match="refusing"):
            robot.send(q)  # refused before anything is posted (this robot is not even connected)
