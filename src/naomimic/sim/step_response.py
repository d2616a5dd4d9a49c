"""The seed's step-response experiment in the simulator (METHOD.md section 4, Table 5).

The robot stands, in double support or on its left foot (reached through the balancer's own weight
shift), holding one posture. The pendulum is tilted by ``tilt`` (an ankle offset on the tested axis,
held for ``hold`` s with the feedback output frozen, so it stays tilted) and released: from then on
the measured tilt theta(t) of the CoM from the reference is recorded, with the feedback running
(closed loop) or still frozen (open loop: only the position servos pull the ankle back). Reported, on
theta relative to its final value theta_f and its initial deviation d0 = theta(0) - theta_f:
    settling time: the last time |theta - theta_f| > 2 % |d0|;
    overshoot: the largest excursion past theta_f against the initial deviation, / |d0|;
    steady-state error: theta_f (the reference is 0).
The push (`StepExperiment.push`): from the same settled state, with the feedback running, a horizontal
force on the torso for `PUSH_TIME` along the tested axis, of the impulse J = M omega s r that moves the
LIPM's capture point (x + v / omega, omega = sqrt(g / h)) by the share s = `PUSH_SHARE` of the way r
from the reference to the support polygon's edge in that direction (M the robot's mass, h its CoM's
height; r and h of the robot's starting stance, so every set of gains gets the same push): a push the
robot can take without a step only if the feedback is stiff enough. Reported:
the peak excursion of theta from its final value and the recovery time, the last time it lies more
than `RECOVERY_BAND` of that peak away.
Both run on one of two control loops (`LOOPS`): the simulator's own, or `naomimic run`'s through
NAOqi, slower and with later readings; and on exact readings or a NAO's (`sensors`). theta is the
balancer's own estimate on exact readings (what `naomimic tune` scores). On a NAO's readings that estimate's
noise alone exceeds a 2 % band of a 4 deg tilt (0.08 deg), and theta is the tilt of the simulator's exact
reading instead, as late as the balancer's, against the balancer's reference.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from ..balance.ankle import AnkleStrategy, BalanceGains, Phase
from ..balance.state import Estimator
from ..pipeline import Retargeter
from ..robot.description import DEFAULT_VERSION, GRAVITY
from ..robot.kinematics import kinematics
from ..sources.builtin import builtin_motion, timeline
from .loop import LOOPS, ankle_strategy, start
from .sensors import IDEAL, SensorModel
from .simulation import Measurement, Simulation

PHASES = {"double": (Phase.DOUBLE, 0), "double-roll": (Phase.DOUBLE, 1), "single-pitch": (Phase.SINGLE, 0),
          "single-roll": (Phase.SINGLE, 1)}
BAND = 0.02
PUSH_SHARE = 0.8
PUSH_TIME = 0.1  # s
RECOVERY_BAND = 0.1


def _last_outside(times: np.ndarray, deviation: np.ndarray, band: float) -> float:
    """s from which ``deviation`` stays within ``band`` (the end if it never does, 0 if it always does)."""
    outside = np.flatnonzero(np.abs(deviation) > band)
    if not len(outside):
        return 0.0
    return float(times[outside[-1] + 1]) if outside[-1] + 1 < len(times) else float(times[-1])


class _Recorded:
    """A response's theta (rad) recorded each tick at ``times`` (s): its final value, the mean of its
    last 0.5 s."""

    times: np.ndarray
    theta: np.ndarray

    @property
    def final(self) -> float:
        return float(np.mean(self.theta[self.times > self.times[-1] - 0.5 + 1e-9]))


@dataclass(frozen=True)
class StepResponse(_Recorded):
    """theta (rad) of the tested axis at ``times`` (s) from the release, and its figures of merit."""

    phase: str
    closed_loop: bool
    tilt: float  # rad
    times: np.ndarray
    theta: np.ndarray
    fell: bool

    @property
    def settling_time(self) -> float:
        """s until theta stays within 2 % of the initial deviation around its final value."""
        return _last_outside(self.times, self.theta - self.final, BAND * abs(self.theta[0] - self.final))

    @property
    def overshoot(self) -> float:
        """Largest excursion past the final value, as a share of the initial deviation."""
        d0 = self.theta[0] - self.final
        past = -(self.theta - self.final) * math.copysign(1.0, d0)
        return float(max(past.max(), 0.0) / abs(d0)) if d0 else 0.0

    def summary(self) -> dict:
        return {"phase": self.phase, "loop": "closed" if self.closed_loop else "open",
                "tilt_deg": round(math.degrees(self.tilt), 2), "settling_time_s": round(self.settling_time, 3),
                "overshoot": round(self.overshoot, 3), "steady_state_error_deg": round(math.degrees(self.final), 3),
                "fell": self.fell}


@dataclass(frozen=True)
class PushResponse(_Recorded):
    """theta (rad) of the tested axis at ``times`` (s) from the start of a push of ``impulse`` (N s,
    signed: > 0 towards +x for pitch, +y for roll, heading frame)."""

    phase: str
    impulse: float
    times: np.ndarray
    theta: np.ndarray
    fell: bool

    @property
    def peak(self) -> float:
        """rad, the largest excursion of theta from its final value."""
        return float(np.abs(self.theta - self.final).max())

    @property
    def recovery_time(self) -> float:
        """s until theta stays within `RECOVERY_BAND` of the peak around its final value."""
        return _last_outside(self.times, self.theta - self.final, RECOVERY_BAND * self.peak)

    def summary(self) -> dict:
        return {"phase": self.phase, "impulse_Ns": round(self.impulse, 3),
                "peak_deg": round(math.degrees(self.peak), 2), "recovery_time_s": round(self.recovery_time, 3),
                "fell": self.fell}


def _reach(polygon: np.ndarray, point: np.ndarray, direction: np.ndarray) -> float:
    """m from ``point`` along the unit ``direction`` to the edge of the convex ``polygon`` (k, 2)."""
    edges = ConvexHull(polygon).equations  # rows (n, c): n . x + c <= 0 inside
    normals, offsets = edges[:, :2], edges[:, 2]
    towards = normals @ direction
    return float(np.min(-(normals @ point + offsets)[towards > 0] / towards[towards > 0]))


def _stance_pose(phase: str) -> np.ndarray:
    """A held human posture: standing (double) or the built-in one-leg stand on the left foot."""
    single = phase.startswith("single")
    motion = builtin_motion(segments=("one_leg_left",) if single else ("stand",))
    if single:
        span = timeline(("one_leg_left",))[0]
        pick = np.argmin(np.abs(motion.times - (span.start + span.end) / 2))  # foot up, mid-segment
    else:
        pick = 0
    return motion.positions[pick]


class Unsettled(RuntimeError):
    """The robot, with the gains given, fell or did not reach the experiment's phase while settling."""


class StepExperiment:
    """The robot settled in ``phase`` with given gains, snapshotted, so that many responses start from
    one state: each set of gains settles on its own (its PIDs' integrals are its own), from the same
    start, and the last one's snapshot is kept for the responses that follow. ``held``: the balancer as
    shipped (`loop.ankle_strategy`: on the simulator's loop, the held pose's MPC engages while it settles
    and takes the responses); else the PIDs alone (what `naomimic tune` tunes). ``sensors``: the controller's
    readings (`Loop.readings`)."""

    def __init__(self, phase: str = "double", version: str = DEFAULT_VERSION, settle: float = 4.0,
                 loop: str = "simulator", gains: BalanceGains | None = None, held: bool = False,
                 sensors: SensorModel = IDEAL):
        self.phase, self.version, self.settle, self.loop, self.held = phase, version, settle, loop, held
        self.wanted, self.axis = PHASES[phase]
        self.rate = LOOPS[loop].rate
        self.frame = _stance_pose(phase)
        self.sim = Simulation(version, LOOPS[loop].readings(sensors))
        self._exact = None if sensors.ideal else Estimator(kinematics(version))  # for theta on a NAO's readings
        # `run`'s and `push`'s default: the gains given, else those tuned for the loop
        self.gains = gains or BalanceGains.of(self.sim.robot, loop)
        self._size_pushes()
        self._settled = self._settle(self.gains)

    def _size_pushes(self) -> None:
        """``direction`` (world, the tested axis) and ``impulses`` (N s, towards - then +), from the robot
        as it starts, so that they are the same for every set of gains: the reach from the phase's
        reference (the stance sole's centre on one leg, the left one) to the edge of its support polygon,
        and the CoM's height above the soles (read exactly: the push is the experiment's, not the robot's)."""
        balancer = AnkleStrategy(self.sim.robot)
        start(self.sim, Retargeter(self.version, balancer=balancer), self.frame)
        m = self.sim.measure()
        state = balancer.estimate(m.q, m.torso, m.fsr)
        if self.wanted == Phase.SINGLE:
            polygon, reference = state.corners[0], state.centres[0]
        else:
            polygon, reference = state.corners.reshape(-1, 2), state.centres.mean(axis=0)
        c, s = math.cos(state.heading), math.sin(state.heading)
        self.direction = np.array([c, s]) if self.axis == 0 else np.array([-s, c])
        omega = math.sqrt(GRAVITY / (state.com[2] - state.soles[:, 2].min()))
        self.impulses = tuple(sign * self.sim.robot.total_mass * omega * PUSH_SHARE
                              * _reach(polygon, reference, sign * self.direction) for sign in (-1, 1))

    def _settle(self, gains: BalanceGains) -> tuple:
        """(gains, snapshot): the robot started in the posture and held there with ``gains`` for
        ``settle`` s, and as long as it takes (up to 6 s more) to reach the phase."""
        balancer = ankle_strategy(self.sim.robot, self.loop, self.sim.sensors.model, gains, self.held)
        retargeter = Retargeter(self.version, balancer=balancer)
        self.m = start(self.sim, retargeter, self.frame)
        self.t = 0.0
        while self.t < self.settle or (balancer.phase != self.wanted and self.t < self.settle + 6.0):
            self.tick(retargeter)
            if self.sim.fallen():
                break
        if balancer.phase != self.wanted or self.sim.fallen():
            raise Unsettled(f"the robot did not settle in {self.wanted.name} support in the simulator")
        return gains, (copy.deepcopy(retargeter), self.sim.save(), self.m, self.t)

    def tick(self, retargeter: Retargeter) -> None:
        """One control tick of the held posture: ``retargeter``'s command for it, simulated."""
        dt = 1.0 / self.rate
        self.t += dt
        self.m = self.sim.step(retargeter(self.t, self.frame, self.m), dt)

    def restore(self, gains: BalanceGains | None = None) -> Retargeter:
        """The simulator back in the state settled with ``gains`` (default: the robot's); a copy of its
        retargeter. Raises `Unsettled` for gains that cannot hold the posture."""
        gains = gains or self.gains
        if self._settled[0] != gains:
            self._settled = self._settle(gains)
        retargeter, saved, self.m, self.t = self._settled[1]
        self.sim.load(saved)
        return copy.deepcopy(retargeter)

    def tilted(self, gains: BalanceGains | None = None, tilt_deg: float = 4.0, hold: float = 1.0) -> Retargeter:
        """A response's start: the state settled with ``gains`` (default: the robot's), tilted by an ankle
        offset of ``tilt_deg`` on the tested axis held for ``hold`` s with the feedback frozen. Returns the
        retargeter there, the offset gone and its feedback still frozen: the next `tick` is the release."""
        retargeter = self.restore(gains)
        balancer = retargeter.balancer
        offset = np.zeros(2)
        offset[self.axis] = math.radians(tilt_deg)
        balancer.feedback, balancer.disturbance = False, offset
        for _ in range(round(hold * self.rate)):
            self.tick(retargeter)
        balancer.disturbance = np.zeros(2)
        return retargeter

    def run(self, gains: BalanceGains | None = None, tilt_deg: float = 4.0, closed_loop: bool = True,
            hold: float = 1.0, duration: float = 4.0) -> StepResponse:
        """One response from the state settled with ``gains`` (default: the robot's)."""
        retargeter = self.tilted(gains, tilt_deg, hold)
        retargeter.balancer.feedback = closed_loop
        return StepResponse(self.phase, closed_loop, math.radians(tilt_deg), *self._record(retargeter, duration))

    def push(self, gains: BalanceGains | None = None, side: int = 1, closed_loop: bool = True,
             duration: float = 3.0) -> PushResponse:
        """The push along the tested axis, towards + (``side`` 1) or - (0), from the state settled with
        ``gains`` (default: the robot's)."""
        retargeter = self.restore(gains)
        retargeter.balancer.feedback = closed_loop
        impulse = self.impulses[side]
        force = self.sim.data.xfrc_applied[self.sim.model.body("torso").id]

        def pushing(k: int) -> None:
            force[:2] = impulse / PUSH_TIME * self.direction if k < round(PUSH_TIME * self.rate) else 0.0

        recorded = self._record(retargeter, duration, pushing)
        force[:] = 0.0
        return PushResponse(self.phase, impulse, *recorded)

    def _record(self, retargeter: Retargeter, duration: float,
                before: Callable[[int], None] | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
        """(times, theta of the tested axis, fell) over ``duration`` s of ticks, ``before(k)`` ahead of
        tick k; stops at a fall. On a NAO's readings theta is that of the exact reading the balancer's stands
        for (module docstring): the one before the tick, as many ticks late as its sensors'."""
        times, theta = [], []
        late = None if self._exact is None else deque([self.sim.measure()] * self.sim.sensors.model.latency)
        for k in range(round(duration * self.rate)):
            if before is not None:
                before(k)
            if late is not None:
                late.append(self.sim.measure())
            self.tick(retargeter)
            times.append(k / self.rate)
            theta.append(self._theta(retargeter.balancer, None if late is None else late.popleft()))
            if self.sim.fallen():
                return np.array(times), np.array(theta), True
        return np.array(times), np.array(theta), False

    def _theta(self, balancer: AnkleStrategy, exact: Measurement | None) -> float:
        """The tested axis' theta this tick: the balancer's, or that of the ``exact`` reading its own stands for."""
        if exact is None:
            return float(balancer.status.theta[self.axis])
        return float(balancer.pendulum(self._exact(exact.q, exact.torso, exact.fsr))[self.axis])


def step_response(phase: str = "double", tilt_deg: float = 4.0, *, closed_loop: bool = True,
                  version: str = DEFAULT_VERSION, gains: BalanceGains | None = None,
                  loop: str = "simulator", held: bool = True, sensors: SensorModel = IDEAL) -> StepResponse:
    """Run the experiment once for ``phase`` ("double", "single-pitch", "single-roll") on ``loop`` with
    ``sensors``, with the balancer as shipped (as `naomimic step-response` does) or, ``held=False``, the PIDs
    alone."""
    return StepExperiment(phase, version, loop=loop, held=held, sensors=sensors).run(gains, tilt_deg, closed_loop)
