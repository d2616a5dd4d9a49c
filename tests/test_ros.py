"""ROS 1: openni frame names and users (no ROS needed), and the ``naomimic ros`` node on a real roscore
(127.0.0.1, a free port) fed with openni TF replaying a real clip, with robot_state_publisher on the URDF.

The ROS processes run under a Python that imports rospy (Debian's, for /usr/bin/python3): $NAOMIMIC_ROS_PYTHON,
else this one, else .venv-ros/bin/python (made by ``/usr/bin/python3 -m venv --system-site-packages``);
they import naomimic from this checkout's src. Without ROS the ROS tests skip and say what to install.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path

import numpy as np
import pytest

from naomimic.human.skeleton import JOINTS, Skeleton
from naomimic.pipeline import retarget
from naomimic.robot.description import load_robot
from naomimic.robot.urdf import export_urdf
from naomimic.ros import openni
from naomimic.sources import read_motion
from openni_replay import openni_view

ROOT = Path(__file__).resolve().parents[1]
REPLAY = Path(__file__).with_name("openni_replay.py")
CLIP = "bandai_namco/dataset-1_kick_normal_001.bvh"
ROBOT = load_robot()
ROBOT_STATE_PUBLISHER = Path("/usr/lib/robot_state_publisher/robot_state_publisher")
ROS_PACKAGES = "ros-core python3-rospy python3-tf2-ros python3-sensor-msgs python3-geometry-msgs"
NAOQI_MESSAGE = """Header header
string[] joint_names
float32[] joint_angles
float32 speed
uint8 relative
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
"""


# ---- openni frames: no ROS needed ----

def test_frames_undo_the_mirroring():
    assert openni.FRAMES[JOINTS.index("right_hand")] == "left_hand"
    assert openni.FRAMES[JOINTS.index("left_knee")] == "right_knee"
    assert openni.FRAMES[JOINTS.index("head")] == "head"
    assert sorted(openni.FRAMES) == sorted(JOINTS)  # the same 15 names, each side swapped


def test_frame_names_parse_back_with_users():
    for user in ("", "1", "12"):
        assert [openni.parse(name) for name in openni.frame_names(user)] == [(user, i) for i in range(len(JOINTS))]
    assert openni.frame_names("3")[JOINTS.index("left_shoulder")] == "right_shoulder_3"
    assert openni.parse("/left_hand_2") == ("2", JOINTS.index("right_hand"))  # tf1's leading slash
    for name in ("camera_link", "left_hand_x", "left_hands", "hand", openni.PARENT, "head_"):
        assert openni.parse(name) is None


def test_complete_users_need_all_fifteen_frames():
    frames = [*openni.frame_names("2"), *openni.frame_names(""), *openni.frame_names("10"),
              *openni.frame_names("1")[:-1], "camera_link"]
    assert openni.complete_users(frames) == ["", "2", "10"]


def test_choose_user_keeps_the_imitated_person_while_tracked():
    now = 100.0
    assert openni.choose_user({"1": 99.99, "2": 100.0}, None, now) == "2"  # the freshest
    assert openni.choose_user({"1": 99.99, "2": 100.0}, "1", now) == "1"  # no switching while tracked
    assert openni.choose_user({"1": 99.0, "2": 100.0}, "1", now) == "2"  # "1" is lost (stale)
    assert openni.choose_user({"1": 99.0}, "1", now) is None
    assert openni.choose_user({}, None, now) is None


# ---- the node on a real roscore ----

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ros_python() -> str | None:
    """The first Python that imports rospy, tf2_ros and sensor_msgs, or None."""
    candidates = [os.environ.get("NAOMIMIC_ROS_PYTHON"), sys.executable, str(ROOT / ".venv-ros/bin/python")]
    probe = "import rospy, tf2_ros, sensor_msgs.msg, geometry_msgs.msg"
    for python in filter(None, candidates):
        if Path(python).exists() and subprocess.run([python, "-c", probe], capture_output=True).returncode == 0:
            return python
    return None


@pytest.fixture(scope="module")
def ros_python() -> str:
    """A Python with rospy that imports this checkout's naomimic (skips without ROS, fails where that
    Python lacks naomimic's dependencies)."""
    if shutil.which("roscore") is None:
        pytest.skip(f"ROS 1 is not installed (no roscore on PATH): apt-get install {ROS_PACKAGES}")
    if (python := _ros_python()) is None:
        pytest.skip("no Python imports rospy: /usr/bin/python3 -m venv --system-site-packages .venv-ros && "
                    ".venv-ros/bin/pip install -e . (or set NAOMIMIC_ROS_PYTHON)")
    probe = subprocess.run([python, "-c", "import naomimic.pipeline, naomimic.sources"], capture_output=True, text=True,
                           env={**os.environ, "PYTHONPATH": str(ROOT / "src")})
    if probe.returncode:
        pytest.fail(f"{python} imports rospy but not naomimic's dependencies (pip install -e . there): "
                    f"{probe.stderr.strip().splitlines()[-1]}")
    return python


def _environment(port: int, home: Path, *paths: Path) -> dict[str, str]:
    return {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
            "ROS_HOSTNAME": "127.0.0.1", "ROS_HOME": str(home), "PYTHONUNBUFFERED": "1",
            "PYTHONPATH": os.pathsep.join(map(str, (ROOT / "src", *paths)))}


class Processes:
    """The processes of one test against the master at ``port``, each in its own session, logging to
    ``home``; all are ended (by their ids) at the end. ``paths`` go on their PYTHONPATH."""

    def __init__(self, port: int, home: Path):
        self.port, self.logs = port, home
        self.started: dict[str, subprocess.Popen] = {}

    def start(self, name: str, *command, paths: tuple[Path, ...] = ()) -> subprocess.Popen:
        with (self.logs / f"{name}.log").open("w") as log:
            self.started[name] = subprocess.Popen(list(map(str, command)), stdout=log, stderr=subprocess.STDOUT,
                                                  env=_environment(self.port, self.logs, *paths), start_new_session=True)
        return self.started[name]

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text()

    def report(self) -> str:
        """The end of every process's log."""
        return "\n".join(f"--- {name}:\n{self.log(name)[-1500:]}" for name in self.started)

    def end(self) -> None:
        for process in reversed(self.started.values()):
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGINT)
        for process in reversed(self.started.values()):
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


@pytest.fixture
def roscore(ros_python, tmp_path):
    """(`Processes` on a running roscore, its XML-RPC proxy, a folder with a fake naoqi_bridge_msgs)."""
    port = _free_port()
    fake = tmp_path / "fake"  # naoqi_bridge_msgs/JointAnglesWithSpeed, generated from its definition
    (fake / "naoqi_bridge_msgs/msg").mkdir(parents=True)
    (fake / "naoqi_bridge_msgs/__init__.py").write_text("")
    (fake / "naoqi_bridge_msgs/msg/__init__.py").write_text(
        "from genpy.dynamic import generate_dynamic\n"
        f"JointAnglesWithSpeed = generate_dynamic('naoqi_bridge_msgs/JointAnglesWithSpeed', {NAOQI_MESSAGE!r})"
        "['naoqi_bridge_msgs/JointAnglesWithSpeed']\n")
    processes = Processes(port, tmp_path)
    processes.start("roscore", "roscore", "-p", port)
    master = xmlrpc.client.ServerProxy(f"http://127.0.0.1:{port}")
    deadline = time.monotonic() + 20
    while True:
        try:
            master.getPid("/test")
            break
        except OSError:
            assert time.monotonic() < deadline, processes.log("roscore")
            time.sleep(0.2)
    yield processes, master, fake
    processes.end()


def test_node_imitates_openni_tf_and_robot_state_publisher_shows_it(roscore, ros_python, shared_mocap, tmp_path):
    processes, master, fake = roscore
    node = [ros_python, "-m", "naomimic.ros.cli"]
    processes.start("replay", ros_python, REPLAY, "replay", shared_mocap / CLIP, "--users", "1", "")
    # A: 20 Hz, user 1, naoqi_bridge_msgs importable; B: default settings, on /b, without naoqi_bridge_msgs
    a = processes.start("a", *node, "--rate", 20, "--user", 1, "_smoothing:=false",
                        paths=(fake,))
    processes.start("b", *node, "__name:=naomimic_b", "joint_states:=/b/joint_states")
    bad = processes.start("bad", *node, "__name:=naomimic_bad", "_rate:=0")
    worse = processes.start("worse", *node, "__name:=naomimic_worse", "_speed:=fast")
    if has_rsp := ROBOT_STATE_PUBLISHER.exists():
        master.setParam("/test", "/robot_description", export_urdf(tmp_path / "nao.urdf").read_text())
        processes.start("rsp", ROBOT_STATE_PUBLISHER)
    out = tmp_path / "recorded.json"
    topics = ["/joint_states:sensor_msgs/JointState", "/b/joint_states:sensor_msgs/JointState",
              "/joint_angles:naoqi_bridge_msgs/JointAnglesWithSpeed"] + ["/tf:tf2_msgs/TFMessage"] * has_rsp
    recorder = processes.start("record", ros_python, REPLAY, "record", out, *topics, "--seconds", 3,
                               paths=(fake,))
    assert recorder.wait(60) == 0, processes.report()
    recorded = json.loads(out.read_text())

    states = recorded["/joint_states"]
    q = np.array([m["position"] for m in states])
    assert all(m["name"] == list(ROBOT.joint_names) for m in states) and q.shape[1] == 26
    assert np.all(q >= ROBOT.lower - 1e-6) and np.all(q <= ROBOT.upper + 1e-6)
    assert np.ptp(q, axis=0).max() > 0.1  # it follows the kicks
    clip = read_motion(shared_mocap / CLIP)  # each command is one of the clip's poses, not of its mirror image
    batch = retarget(Skeleton(clip.times, openni_view(clip)), smoothing=None).q
    assert np.median(np.abs(q[:, None] - batch[None]).max(axis=2).min(axis=1)) < 0.3  # mirrored: > 2 rad
    rate = (len(states) - 1) / (states[-1]["received"] - states[0]["received"])
    assert 20 * 0.8 < rate < 20 * 1.2, rate
    rate_b = (len(recorded["/b/joint_states"]) - 1) / np.ptp([m["received"] for m in recorded["/b/joint_states"]])
    assert 30 * 0.8 < rate_b < 30 * 1.2, rate_b
    naoqi = recorded["/joint_angles"]
    assert naoqi and all(m["joint_names"] == list(ROBOT.joint_names) and m["speed"] == 0.5 for m in naoqi)
    assert np.all(np.array([m["joint_angles"] for m in naoqi]) <= ROBOT.upper + 1e-6)
    if has_rsp:
        children = {t["child_frame_id"] for m in recorded["/tf"] for t in m["transforms"]}
        assert {"LBicep", "RForeArm", "LThigh", "RTibia", "Head", "l_gripper"} <= children, children

    a.send_signal(signal.SIGINT)  # Ctrl-C: a clean shutdown
    assert a.wait(10) == 0, processes.log("a")
    assert "imitating openni user 1" in processes.log("a")
    assert "naoqi_bridge_msgs is not importable" in processes.log("b")
    assert "naoqi_bridge_msgs is not importable" not in processes.log("a")
    assert bad.wait(10) == 2 and "~rate must be in (0, 1000] Hz" in processes.log("bad")
    assert worse.wait(10) == 2 and "~speed must be a float, got 'fast'" in processes.log("worse")
    if not has_rsp:
        pytest.skip(f"{ROBOT_STATE_PUBLISHER} is missing (apt-get install ros-robot-state-publisher): URDF not checked")


def test_no_master_exits_3_with_one_line(ros_python, tmp_path):
    run = subprocess.run([ros_python, "-m", "naomimic.ros.cli"], env=_environment(_free_port(), tmp_path),
                         capture_output=True, text=True, timeout=30)
    assert run.returncode == 3
    assert run.stderr.strip().count("\n") == 0 and "no ROS master" in run.stderr and "roscore" in run.stderr


def test_without_rospy_the_command_says_how_to_get_it():
    if subprocess.run([sys.executable, "-c", "import rospy"], capture_output=True).returncode == 0:
        pytest.skip(f"{sys.executable} imports rospy")
    run = subprocess.run([sys.executable, "-m", "naomimic.ros.cli"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 3 and "--system-site-packages" in run.stderr


def test_naomimic_has_the_ros_command():
    from naomimic.cli import parser

    args = parser().parse_args(["ros", "--rate", "20", "--user", "2", "_smoothing:=false"])
    assert (args.rate, args.user, args.robot, args.ros_args) == (20.0, 2, None, ["_smoothing:=false"])
