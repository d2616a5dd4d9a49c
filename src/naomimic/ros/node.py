"""The ``naomimic ros`` node: openni_tracker's TF -> NAO joint commands, live, on ROS 1.

Every 1/~rate s the node looks up the imitated user's 15 openni joint frames (`naomimic.ros.openni`:
mirrored names, ``_<user>`` suffixes) in ~fixed_frame with tf2, at their newest transforms; a skeleton
newer than the last one goes through `Retargeter` (One Euro smoothing, mapping, IK, speed and
acceleration limits) and the command is published, stamped now:

- ``joint_states`` (sensor_msgs/JointState): the 26 NAOqi joint names and angles (rad; LHand/RHand the
  0..1 open fraction). robot_state_publisher with naomimic's URDF turns them into TF for RViz.
- ``joint_angles`` (naoqi_bridge_msgs/JointAnglesWithSpeed, naoqi_driver's command topic), where that
  message package is importable and ~publish_naoqi_commands is true.

While nobody is tracked the last command is held (published again). Private parameters, which the
command line's options override: ~robot_version (v4, v5, v6; v6), ~rate (Hz; 30), ~user (openni user
id; default: the tracked user with the freshest complete set of frames, kept while tracked),
~smoothing (true), ~publish_naoqi_commands (true), ~speed (naoqi_driver's fraction of the maximum
joint speeds; 0.5), ~fixed_frame (openni_depth_frame; a level frame above it, where the sensor is
tilted, makes z vertical). Exit status 0 after Ctrl-C or a ROS shutdown, 2 for bad parameters,
3 where no ROS master answers.
"""

from __future__ import annotations

import re
import socket
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import rosgraph
import rospy
import tf2_ros
from sensor_msgs.msg import JointState

from naomimic.human.filters import OneEuro
from naomimic.pipeline import Retargeter
from naomimic.robot.description import DEFAULT_VERSION, VERSIONS
from naomimic.ros import openni

EXIT_BAD_PARAMETER, EXIT_NO_MASTER = 2, 3
MASTER_TIMEOUT = 3.0  # s
_FRAME = re.compile(r"^Frame (\S+) exists", re.MULTILINE)  # a line of tf2's all_frames_as_string


class Tracker:
    """The newest skeleton of the imitated openni user in a tf2 buffer."""

    def __init__(self, buffer: tf2_ros.Buffer, fixed_frame: str, user: openni.User | None):
        self.buffer, self.fixed_frame, self.fixed_user = buffer, fixed_frame, user
        self.user: openni.User | None = None

    def skeleton(self, now: float) -> tuple[float, np.ndarray] | None:
        """(time, s: that of its oldest frame; joints (15, 3) m in the fixed frame) of the imitated
        user, or None where nobody is tracked."""
        if self.fixed_user is not None:
            users = [self.fixed_user]
        else:
            users = openni.complete_users(_FRAME.findall(self.buffer.all_frames_as_string()))
        found = {user: skeleton for user in users if (skeleton := self._lookup(user)) is not None}
        user = openni.choose_user({user: skeleton[0] for user, skeleton in found.items()}, self.user, now)
        if user != self.user:
            rospy.loginfo("naomimic: nobody tracked, holding the last command" if user is None
                          else f"naomimic: imitating openni user {user or '(default)'}")
            self.user = user
        return found.get(user)

    def _lookup(self, user: openni.User) -> tuple[float, np.ndarray] | None:
        try:
            transforms = [self.buffer.lookup_transform(self.fixed_frame, frame, rospy.Time(0))
                          for frame in openni.frame_names(user)]
        except tf2_ros.TransformException:
            return None
        joints = np.array([(t.translation.x, t.translation.y, t.translation.z)
                           for t in (transform.transform for transform in transforms)])
        return min(transform.header.stamp.to_sec() for transform in transforms), joints


def unanswered_master(argv: Sequence[str]) -> str | None:
    """The ROS master's URI where it does not answer within `MASTER_TIMEOUT`, else None."""
    uri = rosgraph.get_master_uri(argv=list(argv))
    previous = socket.getdefaulttimeout()
    socket.setdefaulttimeout(MASTER_TIMEOUT)
    try:
        rosgraph.Master("/naomimic", master_uri=uri).getPid()
        return None
    except (OSError, rosgraph.MasterException):
        return uri
    finally:
        socket.setdefaulttimeout(previous)


@dataclass(frozen=True)
class Settings:
    """The node's settings (see the module doc for the parameters)."""

    version: str = DEFAULT_VERSION
    rate: float = 30.0  # Hz
    user: openni.User | None = None  # None: choose
    smoothing: bool = True
    naoqi: bool = True
    speed: float = 0.5
    fixed_frame: str = openni.PARENT

    @classmethod
    def read(cls, version: str | None, rate: float | None, user: str | None) -> Settings:
        """The command line's options, else the private ROS parameters, else the defaults; bad values
        raise ValueError."""
        def get(name: str, given, field: str, kind: type = str):
            value = given if given is not None else rospy.get_param(f"~{name}", getattr(cls, field))
            try:
                return value if value is None else kind(value)
            except (TypeError, ValueError):
                raise ValueError(f"~{name} must be a {kind.__name__}, got {value!r}") from None

        user = get("user", user, "user")
        settings = cls(get("robot_version", version, "version"), get("rate", rate, "rate", float),
                       None if user in (None, "", "-1") else user, get("smoothing", None, "smoothing", bool),
                       get("publish_naoqi_commands", None, "naoqi", bool), get("speed", None, "speed", float),
                       get("fixed_frame", None, "fixed_frame"))
        if settings.version not in VERSIONS:
            raise ValueError(f"~robot_version {settings.version!r} is not one of {', '.join(VERSIONS)}")
        if not 0 < settings.rate <= 1000:  # Hz, as the command line's --rate
            raise ValueError(f"~rate must be in (0, 1000] Hz, got {settings.rate}")
        if not 0 < settings.speed <= 1:
            raise ValueError(f"~speed must be in (0, 1], got {settings.speed}")
        return settings

    def retargeter(self) -> Retargeter:
        return Retargeter(self.version, smoothing=OneEuro() if self.smoothing else None)


def _naoqi_publisher(settings: Settings) -> Callable[[list[str], list[float]], None] | None:
    """A function publishing a command on naoqi_driver's joint_angles, or None (logged why)."""
    if not settings.naoqi:
        return None
    try:
        from naoqi_bridge_msgs.msg import JointAnglesWithSpeed
    except ImportError:
        rospy.logwarn("naomimic: naoqi_bridge_msgs is not importable: not publishing joint_angles for naoqi_driver")
        return None
    publisher = rospy.Publisher("joint_angles", JointAnglesWithSpeed, queue_size=1)

    def publish(names: list[str], q: list[float]) -> None:
        publisher.publish(JointAnglesWithSpeed(header=rospy.Header(stamp=rospy.Time.now()), joint_names=names,
                                               joint_angles=q, speed=settings.speed, relative=0))
    return publish


def run(version: str | None = None, rate: float | None = None, user: str | None = None,
        ros_args: Sequence[str] = ()) -> int:
    """Run the node until ROS shuts it down (Ctrl-C); ``ros_args``: remappings and ``_param:=value``."""
    argv = ["naomimic", *ros_args]
    if (uri := unanswered_master(argv)) is not None:
        print(f"naomimic ros: no ROS master answers at {uri} (ROS_MASTER_URI): start roscore first", file=sys.stderr)
        return EXIT_NO_MASTER
    rospy.init_node("naomimic", argv=argv)
    try:
        settings = Settings.read(version, rate, user)
    except ValueError as error:
        print(f"naomimic ros: {error}", file=sys.stderr)
        return EXIT_BAD_PARAMETER
    buffer = tf2_ros.Buffer()
    tf2_ros.TransformListener(buffer)
    tracker = Tracker(buffer, settings.fixed_frame, settings.user)
    joint_states = rospy.Publisher("joint_states", JointState, queue_size=1)
    naoqi = _naoqi_publisher(settings)
    retarget = settings.retargeter()
    names = list(retarget.robot.joint_names)
    rospy.loginfo(f"naomimic: NAO {settings.version}, {settings.rate:g} Hz, openni frames in {settings.fixed_frame}, "
                  f"user {settings.user or 'auto'}")
    last, q = None, None
    clock = rospy.Rate(settings.rate, reset=True)  # reset: time may go back (a bag replayed with --clock)
    try:
        while not rospy.is_shutdown():
            if (skeleton := tracker.skeleton(rospy.get_time())) is not None and skeleton[0] != last:
                if last is not None and skeleton[0] < last:  # time went back: start afresh
                    retarget = settings.retargeter()
                last, q = skeleton[0], retarget(*skeleton).tolist()
            if q is not None:
                joint_states.publish(JointState(header=rospy.Header(stamp=rospy.Time.now()), name=names, position=q))
                if naoqi is not None:
                    naoqi(names, q)
            clock.sleep()
    except rospy.ROSInterruptException:
        pass
    return 0
