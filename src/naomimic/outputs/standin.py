"""A stand-in NAO that speaks the real protocol: a libqi service process on 127.0.0.1.

    python -m naomimic.outputs.standin --port PORT [--simulate [--sensors noisy]] [--log CALLS.jsonl] [--version v6]

It listens on tcp://127.0.0.1:PORT (``--port 0``: a free port; the first stdout line is
``ready tcp://127.0.0.1:PORT``) and registers ALMotion, ALMemory and ALRobotPosture with the methods
`naoqi.NaoqiRobot` uses, with NAOqi's signatures, plus ``StandIn`` for the tests: ``calls()`` (the
call log as JSON), ``fall()`` (a fall manager fall), ``fallen()``, ``lifted()`` (the largest sole
height difference so far, m) and ``references()`` (the servo references of the last minute). Every
call is recorded as ``{"t", "service", "method", "args"}``, ``t`` in ``time.perf_counter()`` seconds
(CLOCK_MONOTONIC, shared by the processes of one machine), and with ``--log`` written as one JSON
line each as it happens.

The body (this module's model of NAOqi, not NAOqi's code):
- servo references move every tick (~10 ms, the DCM's cycle). ``setAngles`` targets are planned once
  per ALMotion cycle (20 ms, documented): each cycle's intention moves towards the latest target by at
  most ``fractionMaxSpeed`` x the joint's maximum speed x 20 ms, and the references interpolate linearly
  between intentions. Timed moves (``angleInterpolation``, ``goToPosture``, ``rest``) follow a
  minimum-jerk profile (zero speed at both ends) and block their caller;
- a joint moves only while its stiffness is above 0 (``wakeUp``, ``setStiffnesses``; ``rest`` ends at 0);
  without it, its servo holds (the simulated NAO has no joint friction to rest on);
- with ``--simulate`` the references drive `Simulation` (MuJoCo) in real time (late ticks are caught
  up, as a robot's physics does not wait for a busy host) and ALMemory serves its
  encoders, AngleX/AngleY from the torso orientation, gyro, accelerometer and FSRs in kg; a fall (the
  simulator's own judge) raises ``ALMotion/RobotIsFalling``, sets the stiffness off and raises
  ``robotHasFallen``, as the fall manager is documented to; ``--sensors noisy`` serves those readings
  through `sim.sensors.NOISY` (the encoders' resolution, IMU, gyro and FSR noise, a tick's latency)
  instead of MuJoCo's exact ones. Without ``--simulate``, the encoders read the references, the IMU
  level, and the FSRs share the robot's weight;
- the whole-body balancer calls are recorded and acknowledged, not emulated;
- Crouch and StandInit are approximations of NAOqi's postures (its library does not publish them).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import qi

from ..cli import Parser, number_in
from ..errors import Diverged
from ..robot.description import DEFAULT_VERSION, GRAVITY, VERSIONS, load_robot
from ..sim.sensors import IDEAL, MODELS, SensorModel
from .naoqi import FSR_CORNERS, FSR_KEY, INERTIAL_KEY, JOINT_KEY, inertial_angles

TICK = 0.01  # s: the servo reference update (the DCM's cycle)
CYCLE = 0.02  # s: ALMotion's cycle (documented: 50 Hz)
HISTORY = 6000  # ticks of servo references kept for ``StandIn.references()``
BACKLOG = 0.25  # s: late ticks are caught up to keep real time, unless the physics is more behind than this
HOST = "127.0.0.1"
_ARMS = {"ShoulderPitch": 1.40, "ShoulderRoll": 0.30, "ElbowYaw": -1.39, "ElbowRoll": -1.00, "WristYaw": 0.0,
         "Hand": 0.25}
_LEGS = {"HipYawPitch": 0.0, "HipRoll": 0.0, "HipPitch": -0.45, "KneePitch": 0.70, "AnklePitch": -0.35,
         "AnkleRoll": 0.0}
_CROUCH = {"ShoulderPitch": 0.95, "ShoulderRoll": 0.10, "ElbowYaw": -1.20, "ElbowRoll": -0.50,
           "HipPitch": -0.87, "KneePitch": 2.09, "AnklePitch": -1.18}
MIRRORED = ("ShoulderRoll", "ElbowYaw", "ElbowRoll", "WristYaw", "HipRoll", "AnkleRoll")


def posture(name: str, joint_names: tuple[str, ...]) -> np.ndarray:
    """The stand-in's "StandInit" or "Crouch" joint vector (rad, NAOqi order)."""
    values = {**_ARMS, **_LEGS, **(_CROUCH if name == "Crouch" else {})}
    q = []
    for joint in joint_names:
        side, base = joint[0], joint[1:]
        value = values.get(base, 0.0)
        q.append(-value if side == "R" and base in MIRRORED else value)
    return np.array(q)


POSTURES = ("StandInit", "Crouch")


def final(values, n: int) -> np.ndarray:
    """The last value per joint of an angleInterpolation argument: one value, one per joint, one
    list per joint, or (for one joint) its list."""
    values = values if isinstance(values, list) else [values]
    if n == 1 and not isinstance(values[0], list):
        values = [values]
    return np.broadcast_to(np.array([v[-1] if isinstance(v, list) else v for v in values], float), (n,))


def minimum_jerk(u: float) -> float:
    u = min(1.0, max(0.0, u))
    return u**3 * (10.0 + u * (6.0 * u - 15.0))


class Body:
    """The stand-in's servos and sensors; every method is thread-safe."""

    def __init__(self, version: str, simulate: bool, sensors: SensorModel = IDEAL):
        self.robot = load_robot(version)
        self.names = self.robot.joint_names
        self.lock = threading.RLock()
        self.reference = posture("Crouch", self.names)
        self.target = self.reference.copy()
        self.speed = np.zeros(len(self.names))  # rad/s towards target (reactive moves)
        self.previous, self.intention = self.reference.copy(), self.reference.copy()  # ALMotion's last two
        self.cycle = time.perf_counter()  # start of the current ALMotion cycle
        self.history: deque = deque(maxlen=HISTORY)
        self.timed: dict[int, tuple[float, float, float, float]] = {}  # joint -> (t0, t1, q0, q1)
        self.stiffness = np.zeros(len(self.names))
        self.fall_manager = True
        self.fallen = False
        self.lifted = 0.0  # m: the largest sole height difference so far (simulated)
        self.events: dict[str, list] = {}  # key -> subscribers
        self.sim = None
        if simulate:
            from ..sim.simulation import Simulation

            self.sim = Simulation(version, sensors)
            self.reading = self.sim.reset(self.reference)  # what the sensors say
            self.steps = max(1, round(TICK / self.sim.timestep))
            self.tick = self.steps * self.sim.timestep
        else:
            self.tick = TICK
        self.memory = {"RobotConfig/Body/Type": "Nao", "robotHasFallen": False}
        self._sense()

    def indices(self, names) -> list[int]:
        """Joint indices of a name, a list of names, or "Body"."""
        if isinstance(names, str):
            names = list(self.names) if names in ("Body", "Joints", "JointActuators") else [names]
        return [self.names.index(n) for n in names]

    # -- motion ---------------------------------------------------------------------------------------
    def set_targets(self, joints: list[int], angles, fraction: float) -> None:
        with self.lock:
            for j, a in zip(joints, np.broadcast_to(np.asarray(angles, float), (len(joints),))):
                if self.timed.pop(j, None) is not None:
                    self.previous[j] = self.intention[j] = self.reference[j]
                self.target[j] = a
                self.speed[j] = fraction * self.robot.max_velocity[j]

    def move(self, joints: list[int], goals: np.ndarray, duration: float) -> None:
        """A timed move of ``joints`` to ``goals`` over ``duration`` s; blocks until it ends."""
        now = time.perf_counter()
        with self.lock:
            for j, goal in zip(joints, goals):
                self.timed[j] = (now, now + duration, self.reference[j], float(goal))
                self.target[j], self.speed[j] = float(goal), 0.0
        time.sleep(duration + self.tick)

    def duration(self, joints: list[int], goals: np.ndarray, fraction: float) -> float:
        """The minimum-jerk time whose peak speed (1.875 x mean) is ``fraction`` x the maximum speed."""
        with self.lock:
            distance = np.abs(np.asarray(goals) - self.reference[joints])
        return max(0.2, float(np.max(1.875 * distance / (fraction * self.robot.max_velocity[joints]))))

    def step(self, now: float) -> None:
        """The tick due at ``now`` (perf_counter s): references forward, then the physics (when
        simulated) and the sensors.

        Reactive targets are planned once per ALMotion cycle: the new intention moves towards the
        latest target by at most fraction x maximum speed x 20 ms; between intentions the DCM
        interpolates linearly, so a target is followed one cycle late. Timed moves follow their profile.
        """
        with self.lock:
            hold = self.stiffness <= 0
            self.target[hold] = self.previous[hold] = self.intention[hold] = self.reference[hold]
            if now - self.cycle >= CYCLE:
                self.cycle = now - (now - self.cycle) % CYCLE
                limit = self.speed * CYCLE
                self.previous = self.intention.copy()
                self.intention = self.intention + np.clip(self.target - self.intention, -limit, limit)
            moved = self.previous + (self.intention - self.previous) * min(1.0, (now - self.cycle) / CYCLE)
            for j, (t0, t1, q0, q1) in list(self.timed.items()):
                moved[j] = q0 + (q1 - q0) * minimum_jerk((now - t0) / max(t1 - t0, 1e-9))
                if now >= t1:
                    del self.timed[j]
                    self.previous[j] = self.intention[j] = q1
            self.reference = np.where(hold, self.reference, moved)
            self.history.append([now, *self.reference.tolist()])
            if self.sim is not None:
                self.reading = self.sim.step(self.reference, self.tick)
                if not self.fallen and self.sim.fallen():
                    self._fall()
                self.lifted = max(self.lifted, float(np.ptp(self.sim.sole_heights())))
            self._sense()

    def _measured(self) -> np.ndarray:
        return self.reading.q if self.sim is not None else self.reference

    def _fall(self) -> None:
        """What the fall manager is documented to do: events at start and end, stiffness off."""
        self.fallen = True
        if self.fall_manager:
            self.raise_event("ALMotion/RobotIsFalling", True)
            self.stiffness[:] = 0.0
            self.memory["robotHasFallen"] = True
            self.raise_event("robotHasFallen", True)

    def _sense(self) -> None:
        if self.sim is not None:
            m = self.reading
            q, (roll, pitch), gyro, accel, fsr = m.q, inertial_angles(m.torso), m.gyro, m.accel, m.fsr / GRAVITY
        else:
            q, roll, pitch = self.reference, 0.0, 0.0
            gyro, accel, fsr = np.zeros(3), np.array([0.0, 0.0, GRAVITY]), np.full(8, self.robot.total_mass / 8)
        values = dict(zip((JOINT_KEY.format(n) for n in self.names), q))
        values |= dict(zip((INERTIAL_KEY.format(k) for k in ("AngleX", "AngleY")), (roll, pitch)))
        values |= dict(zip((INERTIAL_KEY.format(f"Gyroscope{a}") for a in "XYZ"), gyro))
        values |= dict(zip((INERTIAL_KEY.format(f"Accelerometer{a}") for a in "XYZ"), accel))
        values |= dict(zip((FSR_KEY.format(f, c) for f in ("LFoot", "RFoot") for c in FSR_CORNERS), fsr))
        self.memory |= {k: float(v) for k, v in values.items()}

    def raise_event(self, key: str, value) -> None:
        for subscriber in self.events.get(key, []):
            subscriber.signal(value)

    def run(self, stop: threading.Event) -> None:
        """Tick in real time until ``stop``. Ticks are due every ``tick`` s, and late ones are caught up at
        once, so that the physics keeps the wall clock's time as a robot's does even when this process is
        starved of CPU (a clip played in real time would otherwise run faster than the physics); a backlog
        over `BACKLOG` is dropped, with one line on stderr. A diverged simulation stops the stand-in, with
        one line on stderr: its clients then lose the robot, as they would a crashed NAOqi."""
        due = time.perf_counter()
        while not stop.is_set():
            try:
                self.step(due)
            except Diverged as e:
                print(f"stand-in: {e}; stopping", file=sys.stderr, flush=True)
                stop.set()
                return
            due += self.tick
            behind = time.perf_counter() - due
            if behind > BACKLOG:
                print(f"stand-in: the physics fell {behind:.2f} s behind real time (a busy host); skipped",
                      file=sys.stderr, flush=True)
                due += behind
            time.sleep(max(0.0, due - time.perf_counter()))


class Recorder:
    """The call log: in memory, and as JSON lines in ``path`` when given."""

    def __init__(self, path: str | None):
        self.calls: list[dict] = []
        self.file = open(path, "w") if path else None
        self.lock = threading.Lock()

    def __call__(self, service: str, method: str, *args) -> None:
        record = {"t": time.perf_counter(), "service": service, "method": method, "args": list(args)}
        with self.lock:
            self.calls.append(record)
            if self.file:
                self.file.write(json.dumps(record) + "\n")
                self.file.flush()


def recorded(service: str) -> Callable:
    """Method decorator: log the call with the object's recorder before running it."""
    def wrap(method):
        def call(self, *args):
            self.record(service, method.__name__, *args)
            return method(self, *args)
        call.__name__ = method.__name__
        return call
    return wrap


@qi.multiThreaded()
class ALMotion:
    def __init__(self, body: Body, record: Recorder):
        self.body, self.record = body, record

    @qi.bind("v", [])
    @recorded("ALMotion")
    def wakeUp(self):
        with self.body.lock:
            self.body.stiffness[:] = 1.0

    @qi.bind("v", [])
    @recorded("ALMotion")
    def rest(self):
        body = self.body
        joints = body.indices("Body")
        crouch = posture("Crouch", body.names)
        body.move(joints, crouch, body.duration(joints, crouch, 0.4))
        with body.lock:
            body.stiffness[:] = 0.0

    @qi.bind("v", ["m", "m"])
    @recorded("ALMotion")
    def setStiffnesses(self, names, stiffnesses):
        joints = self.body.indices(names)
        with self.body.lock:
            self.body.stiffness[joints] = np.broadcast_to(np.asarray(stiffnesses, float), (len(joints),))

    @qi.bind("[f]", ["m"])
    @recorded("ALMotion")
    def getStiffnesses(self, names):
        with self.body.lock:
            return self.body.stiffness[self.body.indices(names)].tolist()

    @qi.bind("v", ["m", "m", "f"])
    @recorded("ALMotion")
    def setAngles(self, names, angles, fractionMaxSpeed):
        self.body.set_targets(self.body.indices(names), angles, fractionMaxSpeed)

    @qi.bind("v", ["m", "m", "m", "b"])
    @recorded("ALMotion")
    def angleInterpolation(self, names, angleLists, timeLists, isAbsolute):
        """Each joint to the last angle of its list, at the last time (a timed move)."""
        joints = self.body.indices(names)
        goals, times = final(angleLists, len(joints)), final(timeLists, len(joints))
        if not isAbsolute:
            goals = goals + self.body.reference[joints]
        self.body.move(joints, goals, float(np.max(times)))

    @qi.bind("v", ["m", "m", "f"])
    @recorded("ALMotion")
    def angleInterpolationWithSpeed(self, names, targetAngles, maxSpeedFraction):
        joints = self.body.indices(names)
        goals = np.broadcast_to(np.asarray(targetAngles, float), (len(joints),))
        self.body.move(joints, goals, self.body.duration(joints, goals, maxSpeedFraction))

    @qi.bind("[f]", ["m", "b"])
    @recorded("ALMotion")
    def getAngles(self, names, useSensors):
        joints = self.body.indices(names)
        with self.body.lock:
            values = self.body._measured() if useSensors else self.body.reference
            return [float(values[j]) for j in joints]

    @qi.bind("[s]", ["s"])
    @recorded("ALMotion")
    def getBodyNames(self, name):
        return [self.body.names[j] for j in self.body.indices(name)]

    @qi.bind("m", [])
    @recorded("ALMotion")
    def getRobotConfig(self):
        version = f"VERSION_{self.body.robot.version[1]}0"
        config = {"Model Type": "naoH25", "Head Version": version, "Body Version": version, "Laser": "True",
                  "Legs": "True", "Arms": "True", "Extended Arms": "True", "Hands": "True",
                  "Arm Version": version, "Number of Legs": "2", "Number of Arms": "2", "Number of Hands": "2"}
        return [list(config), list(config.values())]

    @qi.bind("v", ["b"])
    @recorded("ALMotion")
    def setFallManagerEnabled(self, enable):
        self.body.fall_manager = bool(enable)

    @qi.bind("v", ["b"])
    @recorded("ALMotion")
    def wbEnable(self, isEnabled):
        pass

    @qi.bind("v", ["s", "s"])
    @recorded("ALMotion")
    def wbFootState(self, stateName, supportLeg):
        pass

    @qi.bind("v", ["b", "s"])
    @recorded("ALMotion")
    def wbEnableBalanceConstraint(self, isEnable, supportLeg):
        pass

    @qi.bind("v", ["s", "f"])
    @recorded("ALMotion")
    def wbGoToBalance(self, supportLeg, duration):
        time.sleep(duration)


class Subscriber:
    """What ``ALMemory.subscriber(key)`` returns: an object with a ``signal``."""

    def __init__(self):
        self.signal = qi.Signal("(m)")


@qi.multiThreaded()
class ALMemory:
    def __init__(self, body: Body, record: Recorder):
        self.body, self.record = body, record

    def _value(self, key: str):
        if key not in self.body.memory:
            raise RuntimeError(f"ALMemory: no data for key {key!r}")
        return self.body.memory[key]

    @qi.bind("m", ["s"])
    @recorded("ALMemory")
    def getData(self, key):
        with self.body.lock:
            return self._value(key)

    @qi.bind("m", ["m"])
    @recorded("ALMemory")
    def getListData(self, keys):
        with self.body.lock:
            return [self._value(k) for k in keys]

    @qi.bind("v", ["s", "m"])
    @recorded("ALMemory")
    def raiseEvent(self, key, value):
        with self.body.lock:
            self.body.memory[key] = value
        self.body.raise_event(key, value)

    @qi.bind("o", ["s"])
    @recorded("ALMemory")
    def subscriber(self, key):
        subscriber = Subscriber()
        with self.body.lock:
            self.body.events.setdefault(key, []).append(subscriber)
        return subscriber


@qi.multiThreaded()
class ALRobotPosture:
    def __init__(self, body: Body, record: Recorder):
        self.body, self.record = body, record

    @qi.bind("b", ["s", "f"])
    @recorded("ALRobotPosture")
    def goToPosture(self, postureName, maxSpeedFraction):
        if postureName not in POSTURES:
            return False
        joints, goals = self.body.indices("Body"), posture(postureName, self.body.names)
        self.body.move(joints, goals, self.body.duration(joints, goals, maxSpeedFraction))
        return True

    @qi.bind("[s]", [])
    @recorded("ALRobotPosture")
    def getPostureList(self):
        return list(POSTURES)


@qi.multiThreaded()
class StandIn:
    """The test's window: the call log, and a fall on demand."""

    def __init__(self, body: Body, record: Recorder):
        self.body, self.record = body, record

    @qi.bind("s", [])
    def calls(self):
        with self.record.lock:
            return json.dumps(self.record.calls)

    @qi.bind("v", [])
    def fall(self):
        with self.body.lock:
            self.body._fall()

    @qi.bind("b", [])
    def fallen(self):
        return self.body.fallen

    @qi.bind("s", [])
    def references(self):
        """The servo references of the last ticks as JSON rows [t, q (26)...]."""
        with self.body.lock:
            return json.dumps(list(self.body.history))

    @qi.bind("f", [])
    def lifted(self):
        """The largest difference of the sole heights so far (m): did the robot stand on one leg?"""
        return self.body.lifted


def main(argv: list[str] | None = None) -> None:
    p = Parser(prog="python -m naomimic.outputs.standin", description=__doc__.split("\n")[0])
    p.add_argument("--port", type=number_in(int, 0, 65535), default=9559, help="TCP port on 127.0.0.1 (0: a free one)")
    p.add_argument("--simulate", action="store_true", help="drive the MuJoCo simulation in real time")
    p.add_argument("--sensors", choices=MODELS, default="ideal",
                   help="with --simulate: the simulated sensors' model (default ideal: MuJoCo's exact readings)")
    p.add_argument("--log", help="write every call as a JSON line to this file")
    p.add_argument("--version", choices=VERSIONS, default=DEFAULT_VERSION, help="NAO version (default v6)")
    args = p.parse_args(argv)
    if args.sensors != "ideal" and not args.simulate:
        p.error("--sensors needs --simulate (without it the stand-in has no physics to sense)")
    qi.logging.setLevel(qi.logging.ERROR)
    body, record = Body(args.version, args.simulate, MODELS[args.sensors]), Recorder(args.log)
    session = qi.Session()
    session.listenStandalone(f"tcp://{HOST}:{args.port}")
    services = [cls(body, record) for cls in (ALMotion, ALMemory, ALRobotPosture, StandIn)]
    for service in services:
        session.registerService(type(service).__name__, service)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    ticker = threading.Thread(target=body.run, args=(stop,), daemon=True)
    ticker.start()
    print(f"ready {session.endpoints()[0]}", flush=True)
    while not stop.wait(0.2):
        pass
    ticker.join(1.0)
    session.close()
    if record.file:
        record.file.close()
    sys.stdout.flush()
    os._exit(0)  # libqi's threads abort the interpreter's own teardown ("terminate called ...")


if __name__ == "__main__":
    main()
