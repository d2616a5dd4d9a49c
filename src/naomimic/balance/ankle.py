"""The ankle strategy (METHOD.md sections 4-2, 4-3), and what it takes never to fall.

The robot is a linear inverted pendulum on its ankles. The pendulum's tilt from the reference is
theta = atan2(GCoM - reference, h), h the CoM height above the stance sole, per axis in the torso's
heading frame; the reference is the centre of the support polygon. The feedback acts on the tilt of
the pendulum's capture point, theta + theta_dot / omega with omega = sqrt(g / h) (the LIPM point over
which the CoM would come to rest), which brakes a CoM that is still inside the polygon but moving out. Two parts:
- feedforward (`solve`): the commanded pose's own GCoM, computed with its stance sole flat on the
  floor, is moved over the reference by moving the feet targets the other way along the floor before
  the IK (`contact.place_feet`), so each leg is solved for it within its own limits; the torso leans
  at most `MAX_TILT` from the vertical (`contact.upright`);
- feedback (`correct`): a PID per axis on the *measured* theta, which then carries only what the model
  misses (servo sag, dynamics), gives an ankle rotation, pitch b (> 0 moves the CoM back) and roll
  a (> 0 moves it left).
Each correction is applied to the loaded legs' ankles and undone at their hips (AnklePitch += b,
HipPitch -= b; AnkleRoll += a, HipRoll -= a), so the legs lean as rigid bodies about the ankles while
the torso keeps the person's orientation; in double support both legs do it (a parallelogram: the
feet stay flat). With the feedback, the loaded hips also damp the torso's swing on their compliant
servos: HipPitch += d_pitch w_y, HipRoll += d_roll w_x (`AxisGains.damping`), w the torso's angular rate
(rad/s, torso axes) measured by the IMU's gyro minus the rate the solved poses ask for: it resists
only the motion that was not commanded, and is zero at rest, so it moves no steady state.

Beyond the seed, the phases that keep the robot up when the person stands on one leg:
  DOUBLE  both feet planted, reference = the centre of both soles' polygon;
  SHIFT   the person put their weight on one foot or lifted the other: the robot keeps both feet
          planted and moves its CoM over the stance sole (the feet stay at their starting stance: the
          robot does not step); the swing foot is released only once the GCoM is inside the stance
          sole's polygon by ``margin``, the person has lifted that foot, the robot is still (|theta
          rate| small) and the swing foot's FSRs say it carries (almost) nothing;
The reference moves between the centre of both soles and the stance sole's centre smoothly, as
(1 - w) double + w stance with w ramping at 1 / ``shift_time`` (towards 1 while a foot is, or is about
to be, off the floor), so the weight shifts at a pace the servos follow; a shift to the other foot
first brings w back to 0 (the reference never jumps from one sole towards the other).
  SINGLE  the swing foot follows the person, but its sole's lowest corner stays `SWING_CLEARANCE`
          above the stance sole's plane: where the person spreads or bends a leg beyond what NAO's
          ankle can flatten, a foot brought down would touch on its edge (its FSRs loaded, its
          centre 4 cm up), hand over to DOUBLE, and tip the robot over onto it; roll and pitch
          PIDs on the stance ankle;
  LAND    the person put the foot down: it is lowered to the floor while the CoM stays over the
          stance sole, until its FSRs carry load and the encoders put its sole on the stance sole's
          plane (its lowest corner within `LANDED`); then DOUBLE.
Anti-windup is in the PID; the state comes from encoders, IMU and FSRs only (`state`), the torso's
orientation from the IMU's fused with its gyro (`attitude`); the command finally compensates the
servos' static sag under the load (`compliance`). With a ``stance_mode`` (`stance.StanceMode`), a pose the
person holds on both feet or on one is balanced by a model-predictive controller instead of the PIDs, for
as long as it holds.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numba
import numpy as np

from ..human.filters import OneEuro
from ..robot.description import GRAVITY, Robot
from ..robot.ik import Solver, solve_frame
from ..robot.kinematics import kinematics, link_frames, rotate
from .attitude import Attitude
from .compliance import Compliance, compensate
from .contact import MIN_KNEE, place, upright
from .pid import PID, Gains
from .stance import StanceMode
from .state import BodyState, Estimator, clearance, ground
from .support import Hull, Support, margin

if TYPE_CHECKING:
    from ..sim.simulation import Measurement

# largest ankle correction per axis (rad), within which the joints' ranges bound it (`_room`): at 25 deg the
# pitch correction sat at its bound while CMU 13_29, 1.3 x faster on the NAOqi loop, tipped forwards (the CoM 17 ->
# 30 deg ahead) and fell at 18.5 s; at 30, 35 or 45 deg it stands, and the other 311 runs of bench/balance.py's
# clips and variants fall or stand as they did (at 35 deg the unseen clips of bench/clips.py too)
LIMIT = math.radians(35.0)
# While balancing, the torso leans at most this from the vertical: a person's deep or diagonal bend
# (CMU 13_29's windmill toe touches lean the trunk 70 deg), imitated fully with the feet planted, drives
# a hip roll to its limit, where the roll correction has no room left, and the robot tips over sideways.
MAX_TILT = math.radians(35.0)
# and tilts at most this fast (rad/s) on both feet, and once the weight goes onto one (SHIFT, SINGLE,
# LAND): the kick's trunk, imitated 35 deg to the side of the stance leg, swung back upright at 100 deg/s
# as the person put the foot down, and the robot rolled over its stance sole's edge (1.15 x faster, on
# the NAOqi loop). Of the 312 runs of bench/balance.py's clips and variants under its four conditions,
# 15 fell without a limit; one limit on all phases of 60 / 75 / 90 deg/s: 12 / 12 / 11 (at 90 the kick
# itself fell on the NAOqi loop with a NAO's sensors; at 60 BalancingTrial's single support went from
# 93 to 74 %); 60 or 75 on one foot with none on two: 12 / 10; 180 on two and 75 on one: 10, none of
# them the kick's (the rest CMU 131_01's squat, see `correct`; all before the hips' pitch bound, `_room`).
MAX_TILT_RATE = (math.radians(180.0), math.radians(75.0))
# The body can follow the person only as fast as its balance allows: in a closed loop the skeleton is
# low-passed at 1 Hz (a One Euro filter with beta = 0). Measured on the real clips (jumps, kicks, jumping
# jacks), the faster default filter lets the posture change faster than the ankles can keep the CoM over
# the feet, while this one keeps the robot up with a better direction similarity (bench/balance.py).
BALANCED_SMOOTHING = OneEuro(min_cutoff=1.0, beta=0.0, d_cutoff=2.0)
SHIFT_TIME = 0.8  # s to move the reference from the centre of both soles to one sole's centre
SHIFT_MARGIN = 0.012  # m inside the stance sole's polygon before the swing foot may lift
STILL = math.radians(5.0)  # rad/s: pendulum rate below which the robot counts as still
RATE_FILTER = 0.03  # s, time constant of the tilt-rate filter
STANCE_X = 0.02  # m: the feet's fore-aft offset is kept within this (the robot does not step)
STANCE_Y = (0.09, 0.14)  # m: and their lateral distance within this (hip joints are 0.10 m apart)
SWING_CLEARANCE = 0.01  # m: a released foot's lowest sole corner stays this far above the stance sole's plane
LIFT_TOLERANCE = 0.001  # m: a change of the swing ankle's raise that takes one more IK solve
# A landing foot counts as down once its FSRs carry load and the encoders put its sole's lowest corner this close
# to the stance sole's plane: the FSRs alone took a foot 8-11 cm up that touched the other shin (47-80 N) for a
# planted one, and the weight began to shift onto it (bvhTools' running clip, at 74.1 s).
LANDED = 0.01  # m
UNLOADED = 0.3  # share of the weight on a foot's FSRs below which it may lift, and does not bound the corrections
SHIFT_ITERATIONS = 3  # rounds of IK and feedforward per tick (each leaves ~1/4 of the shift's change)
LEANING = ("AnklePitch", "HipPitch", "AnkleRoll", "HipRoll")  # the joints a correction moves, per leg
BOTH, LEFT_ONLY, RIGHT_ONLY = np.array([True, True]), np.array([True, False]), np.array([False, True])


class Phase(enum.IntEnum):
    DOUBLE = 0
    SHIFT = 1
    SINGLE = 2
    LAND = 3


@dataclass(frozen=True)
class AxisGains:
    """One axis's feedback: the PID on the capture point's tilt (rad -> rad of ankle correction) and
    the torso damping d (s: rad of hip command per rad/s of uncommanded torso rate)."""

    pid: Gains
    damping: float = 0.0

    @classmethod
    def of(cls, values) -> AxisGains:
        """From nao.toml's [kp, ki, kd, d]."""
        kp, ki, kd, d = values
        return cls(Gains(kp, ki, kd), d)


@dataclass(frozen=True)
class BalanceGains:
    """The feedback's gains per axis in double and single support."""

    double_pitch: AxisGains
    double_roll: AxisGains
    single_pitch: AxisGains
    single_roll: AxisGains

    @classmethod
    def of(cls, robot: Robot, loop: str = "simulator") -> BalanceGains:
        """The gains tuned for ``robot``'s version on ``loop`` ("simulator" or "naoqi", the control loops
        of `sim.loop.LOOPS`; nao.toml [balance.LOOP], by `naomimic tune`)."""
        return cls(**{f.name: AxisGains.of(robot.balance[loop][f.name]) for f in fields(cls)})


@dataclass(frozen=True)
class BalanceStatus:
    """What the balancer saw and did on one tick (ground plane, heading frame, metres and radians)."""

    phase: Phase
    stance: int  # 0 left, 1 right, -1 both
    gcom: np.ndarray  # (2,) world axes about the torso origin
    reference: np.ndarray  # (2,)
    polygon: np.ndarray  # (k, 2) the support polygon
    margin: float  # GCoM distance inside the support polygon (< 0: outside)
    theta: np.ndarray  # (2,) the pendulum's (CoM's) tilt from the reference, (x, y)
    capture: np.ndarray  # (2,) the capture point's tilt: the PIDs' input
    correction: np.ndarray  # (2,) ankle pitch b, roll a
    terms: np.ndarray  # (2, 3) the feedback's P, I and D terms per axis (rad, the corrections' signs)
    planned: bool = False  # the legs followed the held pose's MPC: the PIDs' correction and terms were not sent


class AnkleStrategy:
    """Per tick: ``balancer.plan(human_support, measurement, dt)`` reads the robot, then
    ``balancer.solve(solver, targets, floor, previous)`` -> the IK's q, ``balancer.correct(q, dt)`` -> command."""

    def __init__(self, robot: Robot, gains: BalanceGains | None = None, shift_margin: float = SHIFT_MARGIN,
                 shift_time: float = SHIFT_TIME, attitude: Attitude | None = None,
                 stance_mode: StanceMode | None = None):
        gains = gains or BalanceGains.of(robot)
        self.robot, self.gains, self.shift_margin, self.shift_time = robot, gains, shift_margin, shift_time
        self.weight = 0.0  # w: the reference's share of the stance sole centre
        self.side = 0  # the stance side the weight goes to (kept while w returns to 0)
        self.estimate = Estimator(kinematics(robot.version))
        self.attitude = attitude or Attitude()
        self.compliance = Compliance(kinematics(robot.version))
        self.compensate_sag = True
        self.hull = Hull()
        self.pitch, self.roll = PID(gains.double_pitch.pid, LIMIT), PID(gains.double_roll.pid, LIMIT)
        self.damping = (gains.double_pitch.damping, gains.double_roll.damping)  # (pitch, roll) s
        self.phase, self.stance = Phase.DOUBLE, -1
        self.status: BalanceStatus | None = None
        self.stance_mode = stance_mode  # the held pose's MPC (`stance`), or None: the PIDs alone
        self.feedback = True  # False: the feedback output is frozen (open loop, for the step-response experiment)
        self.disturbance = np.zeros(2)  # (b, a) rad added to the corrections (the experiment's tilt)
        self.stance_offset: np.ndarray | None = None  # left - right sole offset (torso frame), see plan
        self._held = (0.0, 0.0)  # the last feedback output (b, a)
        self._theta = np.full(2, np.nan)  # the pendulum tilt, this tick once planned (NaN: none yet)
        self._rate = 0.0
        self._velocity = np.zeros(2)  # d theta / dt (rad/s), filtered
        self._capture = np.zeros(2)  # the capture point's tilt (rad): the PIDs' input
        self._lifting = False  # whether the person stands on the stance foot (see _advance)
        self._gyro = np.zeros(3)  # the torso's angular rate (rad/s, torso axes), from the IMU
        self._measurement: Measurement | None = None  # the last reading
        self._bearing = BOTH  # the feet carrying at least `UNLOADED` of the weight (FSRs), see `correct`
        self._posed = ((-1, np.eye(3)), (-1, np.eye(3)))  # (stance sole, torso orientation) of the last 2 poses
        self._floor: np.ndarray | None = None  # the last solved pose's floor normal (torso frame), see `solve`
        self._turn = 0.0  # rad: the most the torso may tilt this tick (`MAX_TILT_RATE` of the phase)
        self._legs = np.array([[robot.index(s + j) for j in LEANING] for s in "LR"])  # (2, 4) `LEANING` joints

    # -- phases -----------------------------------------------------------------------------------------
    def set_phase(self, phase: Phase, stance: int) -> None:
        self.phase, self.stance = phase, stance
        single = phase in (Phase.SINGLE, Phase.LAND)
        pitch = self.gains.single_pitch if single else self.gains.double_pitch
        roll = self.gains.single_roll if single else self.gains.double_roll
        self.pitch.retune(pitch.pid)
        self.roll.retune(roll.pid)
        self.damping = (pitch.damping, roll.damping)

    def _advance(self, human: Support, weight: Support, state: BodyState, inside: float) -> None:
        wanted, leaning = int(human) - 1, int(weight) - 1  # the stance side (0 left, 1 right), or -1: both
        if self.phase == Phase.DOUBLE and (wanted >= 0 or leaning >= 0):
            self.set_phase(Phase.SHIFT, wanted if wanted >= 0 else leaning)
        elif self.phase == Phase.SHIFT:
            if self.stance not in (wanted, leaning):
                self.set_phase(Phase.DOUBLE, -1)
            elif (wanted == self.stance and self.weight >= 1.0 and inside >= self.shift_margin
                  and self._rate < STILL and state.load[1 - self.stance] < UNLOADED):
                self.set_phase(Phase.SINGLE, self.stance)
        elif self.phase == Phase.SINGLE and wanted != self.stance:
            self.set_phase(Phase.LAND, self.stance)
        elif self.phase == Phase.LAND:
            if wanted == self.stance:
                self.set_phase(Phase.SINGLE, self.stance)
            elif state.loaded[1 - self.stance] and self.estimate.clearance(1 - self.stance) < LANDED:
                self.set_phase(Phase.DOUBLE, -1)
        self._lifting = wanted == self.stance  # the person has the other foot up (or is lifting it)

    @property
    def anchor(self) -> int:
        """The ankle the planted feet are placed about: the stance foot while the other lands, else -1
        (their midpoint)."""
        return self.stance if self.phase == Phase.LAND else -1

    def planted(self) -> tuple[bool, bool]:
        """Which feet the IK targets must keep on the floor in the current phase."""
        if self.phase == Phase.SINGLE:
            return (self.stance == 0, self.stance == 1)
        return (True, True)

    # -- control ----------------------------------------------------------------------------------------
    def plan(self, human: Support, measurement: Measurement, dt: float, weight: Support = Support.DOUBLE) -> None:
        """Estimate the state from the robot's ``measurement`` (encoders, IMU, FSRs); advance the phase
        from the person's support (``human``) and where their weight is (``weight``)."""
        torso = self.attitude(measurement.torso, measurement.gyro, dt)
        state = self.estimate(measurement.q, torso, measurement.fsr)
        turned = self.estimate.turned(self.attitude.propagated)  # the rate's end point (see `_sense`)
        self._gyro, self._measurement = measurement.gyro, measurement
        if self.stance_offset is None:  # the feet's placement at the start, within a safe stance, kept
            offset = torso.T @ (state.soles[0] - state.soles[1])
            self.stance_offset = np.array([np.clip(offset[0], -STANCE_X, STANCE_X),
                                           np.clip(offset[1], *STANCE_Y), offset[2]])
        step = dt / self.shift_time
        if self.stance >= 0 and (self.stance == self.side or self.weight == 0.0):
            self.side = self.stance
            self.weight = min(1.0, self.weight + step)
        else:  # both feet, or a shift to the other foot: the reference first returns through the centre
            self.weight = max(0.0, self.weight - step)
        single = self.stance if self.phase == Phase.SINGLE else -1
        self._theta, reference, self._velocity, self._capture = _sense(
            state.com, state.soles, state.centres, state.heading, self.weight, self.side, single, self._theta,
            self._velocity, dt, *turned)
        self._rate = max(abs(float(self._velocity[0])), abs(float(self._velocity[1])))
        polygon = self.hull(state.corners[single] if single >= 0 else state.corners.reshape(-1, 2))
        inside = margin(polygon, state.com[:2])
        stance = margin(state.corners[self.stance], state.com[:2]) if self.stance >= 0 else inside
        self._advance(human, weight, state, stance)
        self._turn = MAX_TILT_RATE[self.phase != Phase.DOUBLE] * dt
        self._report = (state.com[:2], reference, polygon, inside)
        self._bearing = np.array(state.load) >= UNLOADED

    def solve(self, solver: Solver, targets: np.ndarray, floor: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
        """The IK (26,) of ``targets`` (12, 3), the torso leaning at most `MAX_TILT`, and tilting from the
        last pose no faster than the phase's `MAX_TILT_RATE` (`upright`), with the planted feet on the
        floor (`place_feet`) and the feedforward: the feet moved along the floor by the shift that puts
        the pose's GCoM (stance sole flat on the floor) over the reference. The shift moves the CoM, which
        moves the shift a little: `SHIFT_ITERATIONS` rounds, in compiled code."""
        kin, e = self.estimate.kin, self.estimate
        single = self.stance if self.phase == Phase.SINGLE else -1
        stance = np.full(3, np.nan) if self.stance_offset is None else self.stance_offset
        targets, floor = upright(np.ascontiguousarray(targets, dtype=float), np.asarray(floor, dtype=float), MAX_TILT,
                                 self._floor, self._turn)
        self._floor = floor
        foot = max(self.stance, 0)
        q, torso = _balanced_ik(targets, floor, np.array(self.planted()), stance, self.anchor, MIN_KNEE,
                                solver.neutral if previous is None else previous, solver.arrays, kin.chain, kin.coms,
                                kin.masses, e.feet, e.corners, e.origin, foot, self.weight, self.side, single,
                                SHIFT_ITERATIONS)
        self._posed = self._posed[1:] + ((foot, torso),)
        return q

    def pendulum(self, state: BodyState) -> np.ndarray:
        """theta (2,) of ``state`` (another reading's, e.g. an exact one) against this tick's reference."""
        single = self.stance if self.phase == Phase.SINGLE else -1
        return _pendulum(state.com, state.soles, state.centres, state.heading, self.weight, self.side, single)[0]

    @property
    def planned(self) -> bool:
        """Whether the last command was planned within the limits (the stance mode's), so that the safety
        layer only checks it (tracking) instead of shaping it."""
        return self.stance_mode is not None and self.stance_mode.planned

    def loaded(self) -> np.ndarray:
        """(2,) bool: the legs the corrections act on, both feet's while both are planted (DOUBLE, SHIFT),
        else the stance leg's."""
        if self.phase in (Phase.DOUBLE, Phase.SHIFT):
            return BOTH
        return (LEFT_ONLY, RIGHT_ONLY)[self.stance]

    def correct(self, q: np.ndarray, dt: float) -> np.ndarray:
        """The IK's joint vector with the feedback's ankle corrections on the loaded legs. Their ranges
        bound the corrections, but not those of a planted leg whose foot carries less than `UNLOADED` of
        the weight (while another carries more): its joints stop at their limits (the safety layer's
        clipping) and the leg that bears the weight leans on. Bounded by the ankle pitch of a foot that
        carried nothing, the pitch correction stopped at 6 deg while the robot tipped backwards out of a
        deep squat (CMU 131_01 mirrored, 1.15 x faster)."""
        loaded = self.loaded()
        # b = -pid(theta_x): CoM ahead (theta_x > 0) -> b > 0 (ankles up); a = pid(theta_y): CoM left -> a < 0
        if self.feedback:
            bounding = loaded & self._bearing
            pitch_lo, pitch_hi, roll_lo, roll_hi = _room(q, self._legs, bounding if bounding.any() else loaded,
                                                         self.robot.lower, self.robot.upper, LIMIT)
            capture_x, capture_y = self._capture.tolist()
            self._held = (-self.pitch(0.0, capture_x, dt, (-pitch_hi, -pitch_lo)),
                          self.roll(0.0, capture_y, dt, (roll_lo, roll_hi)))
        b, a = self._held[0] + self.disturbance[0], self._held[1] + self.disturbance[1]
        out = _lean(q, self._legs, loaded, b, a)
        if self.compensate_sag:
            # Once the person stands on one foot, the robot's stance leg is compensated as if it carried the
            # whole weight even while both its feet are still down (SHIFT): that unloads the other foot sooner
            # (its FSRs must read < UNLOADED before it lifts). The static split by where the CoM lies is the
            # exact model there, but with it the kick fell and CMU 13_29 got 21 % of its single support
            # instead of ~50 %. A shift only because the person leans keeps the split: the lone-stance model
            # rocked the robot onto one sole (16 mm) in the Bandai bow.
            lone = self.phase in (Phase.SINGLE, Phase.LAND) or (self.phase == Phase.SHIFT and self._lifting)
            compensate(out, self.stance if lone else -1, *self.compliance.arrays)
        if self.feedback:  # the torso's damping: a rate term, added to the pose the servos hold, not part of it
            (before, R0), (now, R1) = self._posed
            _damp(out, self._legs, loaded, self.damping[0], self.damping[1], self._gyro, R0, R1,
                  before == now and dt > 0, dt)
        if self.stance_mode is not None:
            double = self.phase == Phase.DOUBLE
            settled = (double or self.phase == Phase.SINGLE) and self.weight == (0.0 if double else 1.0)
            support = (-1 if double else self.stance) if settled else None
            holdable = settled and self._rate < STILL and not self.disturbance.any()
            held = self.stance_mode(q, out, self._measurement, holdable, support, self.feedback)
            out = out if held is None else held
        gcom, reference, polygon, inside = self._report
        self.status = BalanceStatus(self.phase, self.stance, gcom, reference, polygon, inside, self._theta,
                                    self._capture, np.array([b, a]),
                                    np.array([[-t for t in self.pitch.terms], self.roll.terms]), self.planned)
        return out


@numba.njit(cache=True)
def _room(q, legs, bounding, lower, upper, limit):
    """(pitch lo, hi, roll lo, hi): the ranges of the corrections b and a within +-``limit`` that keep the
    ``bounding`` legs' ankles, for roll their hips, and for pitch their hips too while both legs bound,
    within their ranges (``legs`` (2, 4) the `LEANING` joints). The roll limits of the two hips differ
    (mirrored), so a clipped hip roll would break the legs' parallelogram and lift a foot. A clipped hip
    pitch tilts the torso with the legs, so the correction moves the CoM further than the feedback
    expects: bent 33 deg forward, both hip pitches slamming into their -88 deg limit, bvhTools' 240 s
    clip rocked fore and aft and fell on the NAOqi loop (both sensors; it stands with this bound, and
    bench/clips.py's falls went from 6 to 4 of 56). On one leg the bound is not applied: there it cost
    falls of the variants (1 / 1 / 3 / 4 of 65 on the four conditions instead of 0 / 2 / 3 / 5, one of
    them on the simulator's loop with exact sensors) and CMU 131_01's single support (81 -> 78 %);
    bounded on both feet only, 0 / 3 / 3 / 5, and 87 %."""
    pitch_lo, pitch_hi, roll_lo, roll_hi = -limit, limit, -limit, limit
    both = bounding[0] and bounding[1]
    for s in range(2):
        if bounding[s]:
            ankle, hip = legs[s, 0], legs[s, 1]  # pitch: the ankle's range, both feet down the hip's (moves by -b)
            pitch_lo, pitch_hi = max(pitch_lo, lower[ankle] - q[ankle]), min(pitch_hi, upper[ankle] - q[ankle])
            if both:
                pitch_lo, pitch_hi = max(pitch_lo, q[hip] - upper[hip]), min(pitch_hi, q[hip] - lower[hip])
            ankle, hip = legs[s, 2], legs[s, 3]  # roll: the ankle's and the hip's (which moves by -a)
            roll_lo, roll_hi = max(roll_lo, lower[ankle] - q[ankle]), min(roll_hi, upper[ankle] - q[ankle])
            roll_lo, roll_hi = max(roll_lo, q[hip] - upper[hip]), min(roll_hi, q[hip] - lower[hip])
    return pitch_lo, max(pitch_lo, pitch_hi), roll_lo, max(roll_lo, roll_hi)


@numba.njit(cache=True)
def _lean(q, legs, loaded, b, a):
    """``q`` with the ``loaded`` legs leaning as rigid bodies about their ankles: AnklePitch += b,
    HipPitch -= b, AnkleRoll += a, HipRoll -= a."""
    out = q.copy()
    for s in range(2):
        if loaded[s]:
            out[legs[s, 0]] += b
            out[legs[s, 1]] -= b
            out[legs[s, 2]] += a
            out[legs[s, 3]] -= a
    return out


@numba.njit(cache=True)
def _damp(out, legs, loaded, pitch_damping, roll_damping, gyro, before, after, posed, dt):
    """The torso's damping, in place on the loaded hips: HipPitch += d_pitch w_y, HipRoll += d_roll w_x,
    w the ``gyro``'s rate minus the rate the last two solved poses ask for (if ``posed``: the same stance
    sole), from their torso orientations: the axial part of before^T after / dt."""
    wx, wy = gyro[0], gyro[1]
    if posed:  # D = before^T after: only D[2, 1] - D[1, 2] and D[0, 2] - D[2, 0] are needed
        d21, d12, d02, d20 = 0.0, 0.0, 0.0, 0.0
        for k in range(3):
            d21 += before[k, 2] * after[k, 1]
            d12 += before[k, 1] * after[k, 2]
            d02 += before[k, 0] * after[k, 2]
            d20 += before[k, 2] * after[k, 0]
        wx -= (d21 - d12) / (2.0 * dt)
        wy -= (d02 - d20) / (2.0 * dt)
    for s in range(2):
        if loaded[s]:
            out[legs[s, 1]] += pitch_damping * wy
            out[legs[s, 3]] += roll_damping * wx


@numba.njit(cache=True)
def _sense(com, soles, centres, heading, weight, side, single, last, velocity, dt, turned_com, turned_centres,
           turned_heading):
    """(theta, reference, theta rate, capture point tilt), each (2,), for the state's ``com``, ``soles``
    and sole ``centres`` (see `_pendulum`), from the ``last`` tick's theta (NaN: none) and ``velocity``;
    the capture point theta + rate / omega with omega = sqrt(g / h) of the CoM's height h above the
    lower sole (the LIPM point over which the CoM would come to rest). The rate differentiates the tilt
    of the ``turned`` state (these encoders, the last orientation turned by the gyro: `Attitude.propagated`)
    against ``last``: the joints' motion and the gyro's, without the orientation's correction towards the
    IMU, whose noise the finite difference would amplify (/ dt). It is low-passed over `RATE_FILTER`,
    discretised exactly (gain 1 - exp(-dt / tau)): the same filter at 50 Hz (NAOqi) as at 100 Hz."""
    theta, reference = _pendulum(com, soles, centres, heading, weight, side, single)
    rate = velocity.copy()
    if not np.isnan(last[0]) and dt > 0:
        turned, _ = _pendulum(turned_com, soles, turned_centres, turned_heading, weight, side, single)
        rate += (1.0 - np.exp(-dt / RATE_FILTER)) * ((turned - last) / dt - rate)
    h = max(com[2] - min(soles[0, 2], soles[1, 2]), 0.05)
    return theta, reference, rate, theta + rate / np.sqrt(GRAVITY / h)


@numba.njit(cache=True)
def _pendulum(com, soles, centres, heading, weight, side, single):
    """The pendulum's tilt theta (2,) (heading frame) and the reference (2,): ``weight`` of the way from
    the midpoint of the sole ``centres`` (2, 2) to that of ``side``; its height is the CoM's above the
    ``single`` stance sole, or above the soles' mean height (single = -1)."""
    reference = (1.0 - weight) * 0.5 * (centres[0] + centres[1]) + weight * centres[side]
    floor = soles[single, 2] if single >= 0 else 0.5 * (soles[0, 2] + soles[1, 2])
    h = max(com[2] - floor, 0.05)
    c, s = np.cos(heading), np.sin(heading)
    dx, dy = com[0] - reference[0], com[1] - reference[1]
    return np.array([np.arctan2(c * dx + s * dy, h), np.arctan2(-s * dx + c * dy, h)]), reference


@numba.njit(cache=True)
def _balanced_ik(targets, floor, planted, stance, anchor, min_knee, previous, ik, chain, coms, masses, feet, corners,
                 origin, foot, weight, side, single, iterations):
    """`AnkleStrategy.solve` compiled: ``ik`` the `Solver.arrays`, ``chain`` the `Kinematics.chain`. In
    single support each round also raises the swing ankle by what its sole's lowest corner lacks of
    `SWING_CLEARANCE` (or lowers it by what it has in excess, to no lower than the person's), and a last
    solve takes the last round's change, on the same shift, if it exceeds `LIFT_TOLERANCE`."""
    shift, placed, q, lift = np.zeros(3), np.empty_like(targets), np.empty_like(previous), np.zeros(2)
    torso, change = np.eye(3), 0.0
    for k in range(iterations):
        F = _placed_ik(targets, floor, planted, shift, stance, anchor, min_knee, lift, previous, ik, chain, placed, q)
        move, torso = _feedforward(F, coms, masses, feet, corners, origin, foot, weight, side, single)
        if k < iterations - 1:
            shift += move
        if single >= 0:
            raised = max(0.0, lift[1 - single] + SWING_CLEARANCE - clearance(F, floor, feet, corners, origin, single))
            change, lift[1 - single] = raised - lift[1 - single], raised  # never below the person's foot
    if abs(change) > LIFT_TOLERANCE:
        F = _placed_ik(targets, floor, planted, shift, stance, anchor, min_knee, lift, previous, ik, chain, placed, q)
        torso = _feedforward(F, coms, masses, feet, corners, origin, foot, weight, side, single)[1]
    return q, torso


@numba.njit(cache=True)
def _placed_ik(targets, floor, planted, shift, stance, anchor, min_knee, lift, previous, ik, chain, placed, q):
    """The IK of the targets with the feet placed (`contact.place`), into ``q``; its link frames."""
    place(targets, floor, planted, shift, stance, anchor, min_knee, lift, placed)
    solve_frame(placed, floor, previous, *ik, q)
    return link_frames(q[None], *chain)[0]


@numba.njit(cache=True)
def _feedforward(F, coms, masses, feet, corners, origin, foot, weight, side, single):
    """The move (torso frame, m) of the feet that puts the GCoM of the pose of link frames ``F``, with
    the ``foot`` sole flat on the floor (world axes = the sole's), over the reference; and the pose's
    torso orientation (torso -> world) on that sole."""
    sole = F[feet[foot], :3, :3]  # torso -> sole
    world = np.ascontiguousarray(sole.T)
    com, soles, _, centres = ground(F, world, coms, masses, feet, corners, origin)
    _, reference = _pendulum(com, soles, centres, np.arctan2(world[1, 0], world[0, 0]), weight, side, single)
    return rotate(sole, np.array([com[0] - reference[0], com[1] - reference[1], 0.0])), world
