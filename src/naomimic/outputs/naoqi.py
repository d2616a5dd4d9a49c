"""A real NAO through NAOqi (the ``qi`` Python 3 SDK): connect, check, wake, measure, stream, stop.

Everything the robot is told goes through `NaoqiRobot`; the closed loop around it is `robot_loop.run`.
What comes from Aldebaran's documentation (NAOqi 2.x, "doc." below) and what is assumed:

- doc.: ALMotion is the motion module (50 Hz cycle, 20 ms). ``wakeUp()`` sets the motors on and, on
  NAO, keeps the current posture; ``rest()`` goes to the relax posture (Crouch) and sets the motors
  off. ``setAngles(names, angles, fractionMaxSpeed)`` is the "reactive" joint call: non-blocking,
  meant to be changed every ALMotion cycle. ``angleInterpolation`` is an "animation" call: time fixed
  and blocking. ``getRobotConfig()`` is ``[[key...], [value...]]`` with "Model Type" ("naoH25", ...)
  and "Body Version" ("VERSION_40", "VERSION_50", ...); ``getBodyNames("Body")`` the joint names.
  Joint calls take a joint, a list of joints, a chain or "Body" (all joints, getBodyNames order).
- doc.: ALMemory keys ``Device/SubDeviceList/<Joint>/Position/Sensor/Value`` (rad), the inertial
  ``InertialSensor/AngleX|AngleY`` (rad, filtered torso roll and pitch), ``GyroscopeX..Z`` (rad/s),
  ``AccelerometerX..Z`` (m/s^2), and ``<L|R>Foot/FSR/<FrontLeft|FrontRight|RearLeft|RearRight>``,
  documented in kilograms (1.14 docs; the sensor's range is 0-25 N): `measure` converts with g.
  ``getListData(keys)`` reads them all in one call.
- doc.: the fall manager raises the memory events ``ALMotion/RobotIsFalling`` (start) and
  ``robotHasFallen`` (end), read through ``ALMemory.subscriber(key).signal``; it then sets the
  stiffness off itself. ALRobotPosture ``goToPosture(name, speed)`` is blocking and balanced.
- doc.: the whole-body balancer: ``wbEnable(bool)``, ``wbFootState(state, supportLeg)`` with states
  "Fixed", "Plane", "Free" and legs "Legs", "LLeg", "RLeg", ``wbEnableBalanceConstraint(bool, leg)``,
  ``wbGoToBalance(leg, duration)`` (blocking). ``ALAutonomousLife.getState()``: "disabled" when
  Autonomous Life cannot move the robot (naomimic warns otherwise, and changes nothing).
- assumed: "RobotConfig/Body/Type" reads "Nao" (as NAOqi's own simulator logs it); V6 reports
  "VERSION_60"; the torso rotation is Ry(AngleY) Rx(AngleX) with yaw 0 (yaw is not observable and the
  balancer needs none).
- verified with qi 3.1.5 (its stand-in here): ``session.connect(url, _async=True).value(ms)`` raises
  ``RuntimeError`` ("Future timeout.", "Connect error: ...") ; ``session.disconnected`` fires when the
  robot goes; calls then raise ``RuntimeError`` ("Socket is not connected") and posted ones
  (``_async=True``) return a future in error; numpy scalars are not accepted (``tolist()`` first).

The streaming call: one ``setAngles("Body", angles, 1.0)`` per cycle for all 26 joints, posted (the
next one waits for its reply: one in flight), at a fixed rate (50 Hz: ALMotion's cycle), with targets
that the safety layer has already limited in speed and acceleration. ``fractionMaxSpeed`` =
`STREAM_FRACTION` (1.0) never cuts a step short: each target is at most 0.8 x the maximum speed x one period away, so ALMotion
reaches it within its cycle instead of re-planning, every call, a move it cannot finish (the stutter
and lag users report with small fast ``setAngles`` updates). Measured against the stand-in's ALMotion
model (`bench/latency.py`, the wave, one run): fraction 1.0 follows the commands ~32 ms late with 0.04 deg
RMS error and no added roughness; fraction 0.5 lags ~44 ms with 1.1 deg error; ``angleInterpolation``
blocks its caller for the whole interpolation (37 ms for a 20 ms move), so it must be posted, and each
post starts and ends at rest: 2.8x the commands' roughness. (The model is this project's reading of the
documentation, not NAOqi's code: confirm on a robot.)
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..balance.state import Estimator
from ..balance.support import Support
from ..errors import InputError
from ..robot.description import DEFAULT_VERSION, GRAVITY, load_robot
from ..robot.kinematics import kinematics
from ..robot.limits import within_limits
from ..sim.simulation import Measurement

STREAM_FRACTION = 1.0  # setAngles' fractionMaxSpeed while streaming (see the module docstring)
ACK_TIMEOUT = 1.0  # s: a command not taken by then means the robot is lost
POSTURE_SPEED = 0.4  # fraction of the maximum speed for ALRobotPosture moves
FALL_LEAN = math.radians(45.0)  # CoM lean over the lower sole beyond which the robot has fallen
FALL_EVENTS = ("ALMotion/RobotIsFalling", "robotHasFallen")
SIDES = {Support.LEFT: ("LLeg", "RLeg"), Support.RIGHT: ("RLeg", "LLeg")}  # stance, swing

JOINT_KEY = "Device/SubDeviceList/{}/Position/Sensor/Value"
INERTIAL_KEY = "Device/SubDeviceList/InertialSensor/{}/Sensor/Value"
FSR_KEY = "Device/SubDeviceList/{}/FSR/{}/Sensor/Value"
INERTIAL = ("AngleX", "AngleY", "GyroscopeX", "GyroscopeY", "GyroscopeZ",
            "AccelerometerX", "AccelerometerY", "AccelerometerZ")
FSR_CORNERS = ("FrontLeft", "FrontRight", "RearLeft", "RearRight")


class RobotLost(Exception):
    """The connection to the robot is gone; ``str(error)`` is the one line the CLI prints."""


def sensor_keys(joint_names: tuple[str, ...]) -> list[str]:
    """The ALMemory keys `measure` reads, in `Measurement` order: joints, inertial, 8 FSRs."""
    return ([JOINT_KEY.format(j) for j in joint_names] + [INERTIAL_KEY.format(k) for k in INERTIAL]
            + [FSR_KEY.format(foot, c) for foot in ("LFoot", "RFoot") for c in FSR_CORNERS])


def torso_rotation(roll: float, pitch: float) -> np.ndarray:
    """Torso -> world rotation from the IMU's AngleX (roll) and AngleY (pitch), rad, yaw 0."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    return np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])


def inertial_angles(rotation: np.ndarray) -> tuple[float, float]:
    """(AngleX, AngleY) rad of a torso -> world rotation: the inverse of `torso_rotation`."""
    return math.atan2(rotation[2, 1], rotation[2, 2]), math.asin(max(-1.0, min(1.0, -rotation[2, 0])))


def parse_version(body_version: str) -> str | None:
    """"VERSION_60" -> "v6" (getRobotConfig's "Body Version"); None when it cannot be read."""
    digits = "".join(c for c in body_version if c.isdigit())
    return f"v{digits[0]}" if digits and f"v{digits[0]}" in ("v4", "v5", "v6") else None


@dataclass(frozen=True)
class RobotInfo:
    """What `NaoqiRobot.check` found: "Nao", "naoH25", "v6"."""

    body_type: str
    model: str
    version: str


class NaoqiRobot:
    """One NAO over a qi session. Call order: `connect`, `check`, `start`, then `measure`/`send`
    every cycle, then `stop` (or nothing, when `RobotLost` was raised)."""

    def __init__(self, version: str = DEFAULT_VERSION, *, fraction: float = STREAM_FRACTION):
        import qi  # the NAOqi SDK is only needed here

        self.qi = qi
        self.robot = load_robot(version)
        self.version = version
        self.fraction = fraction
        self.names = list(self.robot.joint_names)
        self.keys = sensor_keys(self.robot.joint_names)
        self.url = ""
        self.session = None
        self.balance = "ankle"
        self.fall_reason: str | None = None
        self._lost = threading.Event()
        self._pending = None  # the last posted setAngles future
        self._subscribers = []  # keep them alive, or their signals die
        self._links = []  # (signal, link id) of the Python callbacks, disconnected before the session closes
        self._estimator = Estimator(kinematics(version))

    # -- connection ---------------------------------------------------------------------------------
    def connect(self, url: str, timeout: float = 5.0) -> None:
        """Open the session to ``url`` (tcp://HOST:9559) within ``timeout`` s; `RobotLost` if not."""
        self.qi.logging.setLevel(self.qi.logging.ERROR)  # libqi's own warnings are not for users
        self.url, self.session = url, self.qi.Session()
        try:
            self.session.connect(url, _async=True).value(int(timeout * 1000))
        except RuntimeError as e:
            raise RobotLost(f"cannot reach the robot at {url}: {_message(e)}") from None
        self._links.append((self.session.disconnected,
                            self.session.disconnected.connect(lambda reason: self._lost.set())))
        self.motion = self._service("ALMotion")
        self.memory = self._service("ALMemory")
        self.posture = self._service("ALRobotPosture")
        for key in FALL_EVENTS:
            subscriber = self.memory.subscriber(key)
            self._links.append((subscriber.signal, subscriber.signal.connect(lambda value, key=key: self._fall(key))))
            self._subscribers.append(subscriber)

    def _service(self, name: str):
        try:
            return self.session.service(name)
        except RuntimeError as e:
            raise RobotLost(f"the robot at {self.url} has no {name} service: {_message(e)}") from None

    def _call(self, service, method: str, *args):
        """``service.method(*args)``; a lost session becomes `RobotLost`."""
        try:
            return getattr(service, method)(*args)
        except RuntimeError as e:
            if self._lost.is_set() or not self.session.isConnected():
                raise RobotLost(self._lost_message(_message(e))) from None
            raise

    @property
    def lost(self) -> bool:
        return self._lost.is_set()

    def _lost_message(self, reason: str) -> str:
        return f"lost the robot at {self.url} ({reason}): nothing more was sent; check the robot now"

    def _fall(self, key: str) -> None:
        if self.fall_reason is None:
            self.fall_reason = f"the robot's fall manager raised {key}"

    # -- set-up -------------------------------------------------------------------------------------
    def check(self) -> RobotInfo:
        """Body type, model and version; `InputError` if it is not the NAO H25 of ``version``."""
        body_type = str(self._call(self.memory, "getData", "RobotConfig/Body/Type"))
        keys, values = self._call(self.motion, "getRobotConfig")
        config = dict(zip(keys, values))
        model, body = str(config.get("Model Type", "?")), str(config.get("Body Version", "?"))
        version = parse_version(body)
        if body_type.lower() != "nao" or model.lower() != "naoh25":
            raise InputError(self.url, f"is a {body_type} {model}, not a NAO H25 (the model naomimic drives)")
        names = list(self._call(self.motion, "getBodyNames", "Body"))
        if names != self.names:
            raise InputError(self.url, f"reports joints {names}, not NAO H25's {self.names}")
        if version is None:
            print(f"naomimic: cannot tell the body version from {body!r}; assuming {self.version}", file=sys.stderr)
        life = self._autonomous_life()
        if life not in (None, "disabled"):
            print(f"naomimic: Autonomous Life is {life!r}: its moves will fight the imitation; disable it first "
                  "(ALAutonomousLife.setState('disabled'))", file=sys.stderr)
        elif version != self.version:
            raise InputError(self.url, f"is a NAO {version}, not {self.version}: give --robot-version {version}")
        return RobotInfo(body_type, model, version or self.version)

    def _autonomous_life(self) -> str | None:
        """ALAutonomousLife's state ("solitary", "disabled", ...), None where the robot has none."""
        try:
            return str(self.session.service("ALAutonomousLife").getState())
        except RuntimeError:
            return None

    def start(self, balance: str = "ankle") -> Measurement:
        """Stiffness on, stand (StandInit), and for ``balance="naoqi"`` NAOqi's whole-body balancer
        with both feet fixed; returns the first measurement."""
        self.balance = balance
        self._call(self.motion, "wakeUp")
        self._call(self.motion, "setStiffnesses", "Body", 1.0)
        self._call(self.posture, "goToPosture", "StandInit", POSTURE_SPEED)
        if balance == "naoqi":
            self._call(self.motion, "wbEnable", True)
            self._call(self.motion, "wbFootState", "Fixed", "Legs")
            self._call(self.motion, "wbEnableBalanceConstraint", True, "Legs")
        return self.measure()

    # -- every cycle --------------------------------------------------------------------------------
    def measure(self) -> Measurement:
        """Encoders, IMU and FSRs from one ``ALMemory.getListData`` call."""
        values = np.asarray(self._call(self.memory, "getListData", self.keys), float)
        n = len(self.names)
        roll, pitch = values[n], values[n + 1]
        gyro, accel, fsr = values[n + 2:n + 5], values[n + 5:n + 8], values[n + 8:n + 16] * GRAVITY
        return Measurement(time.perf_counter(), values[:n], torso_rotation(roll, pitch), gyro, accel, fsr)

    def send(self, q: np.ndarray) -> None:
        """All joints to ``q`` (rad, NAOqi order, already through the safety layer): one ``setAngles``
        for "Body" (getBodyNames order, checked), posted once the previous post has returned, so that at
        most one is in flight: commands reach ALMotion in their order (a multi-threaded service may run
        two posted calls out of order) and never queue up behind a slow link. The previous post's error
        is raised here. A command outside the joint or coupled ranges is refused (`ValueError`): the
        last guard."""
        if not within_limits(q, self.robot):
            raise ValueError("refusing a command outside NAO's joint ranges: it did not pass the safety layer")
        pending, self._pending = self._pending, None
        if pending is not None:
            if pending.wait(int(ACK_TIMEOUT * 1000)) == self.qi.FutureState.Running:
                raise RobotLost(f"the robot at {self.url} did not take a command within {ACK_TIMEOUT:g} s")
            if pending.hasError():
                self._raise(pending.error())
        self._pending = self.motion.setAngles("Body", q.tolist(), self.fraction, _async=True)
        if self._lost.is_set():
            self._raise("the session was disconnected")

    def _raise(self, error: str):
        if self._lost.is_set() or not self.session.isConnected():
            raise RobotLost(self._lost_message(error))
        raise RuntimeError(f"ALMotion.setAngles failed: {error}")

    def support(self, support: Support) -> None:
        """In ``naoqi`` balance mode, hand the person's support to the whole-body balancer: the weight
        over the stance leg (``wbGoToBalance``, posted) and the swing foot free; both fixed again."""
        if self.balance != "naoqi":
            return
        if support == Support.DOUBLE:
            self._call(self.motion, "wbFootState", "Fixed", "Legs")
            self._call(self.motion, "wbEnableBalanceConstraint", True, "Legs")
            return
        stance, swing = SIDES[support]
        self.motion.wbGoToBalance(stance, 1.0, _async=True)
        self._call(self.motion, "wbFootState", "Fixed", stance)
        self._call(self.motion, "wbFootState", "Free", swing)
        self._call(self.motion, "wbEnableBalanceConstraint", True, stance)

    def fallen(self, m: Measurement) -> str | None:
        """Why the robot counts as fallen (the fall manager's events, or the measured CoM more than
        45 deg off the vertical over the lower sole), or None."""
        if self.fall_reason is None:
            state = self._estimator(m.q, m.torso, m.fsr)
            lean = state.com - state.soles[np.argmin(state.soles[:, 2])]
            if math.atan2(math.hypot(lean[0], lean[1]), lean[2]) > FALL_LEAN:
                self.fall_reason = "the measured CoM leans more than 45 deg over the soles"
        return self.fall_reason

    # -- the end --------------------------------------------------------------------------------------
    def stop(self) -> None:
        """Safe stop: wait for the last command, leave the whole-body balancer, go to Crouch
        (ALRobotPosture, balanced and blocking), and only then ``rest()`` (stiffness off). After a fall
        the robot is not moved: the fall manager has it, and only the stiffness is set off."""
        if self._pending is not None:
            self._pending.wait(int(ACK_TIMEOUT * 1000))
        if self.balance == "naoqi":
            self._call(self.motion, "wbEnable", False)
        if self.fall_reason is None:
            self._call(self.posture, "goToPosture", "Crouch", POSTURE_SPEED)
            self._call(self.motion, "rest")
        else:
            self._call(self.motion, "setStiffnesses", "Body", 0.0)

    def close(self) -> None:
        """Disconnect the callbacks, then the session: a callback that libqi's threads run while the
        interpreter exits (``disconnected`` fires as the session closes) aborts the process ("FATAL:
        exception not rethrown", exit -6 instead of the run's status; seen once in ~400 runs of the tests)."""
        for signal, link in self._links:
            try:
                signal.disconnect(link)
            except RuntimeError:  # the session is already gone
                pass
        self._links.clear()
        self._subscribers.clear()
        if self.session is not None and self.session.isConnected():
            self.session.close()


def _message(error: Exception) -> str:
    return str(error).strip().splitlines()[-1] if str(error).strip() else type(error).__name__
