"""The safety layer: every command to every output passes here, and leaves within NAO's limits.

Per joint and per command interval dt, from the last command (q, v) towards a target q* (clipped into the
joint and coupled ranges), in one of two ways:
- stopping (the default): each target is a point to stop at,
      v_des = sign(e) min(v_brake(|e|), |e| / dt),   e = q* - q.
  The command never passes a point the target did not reach, but it follows a target that moves faster
  than ~2 a_max dt (0.6 rad/s at 100 Hz) late: a 1 Hz elbow sine of 0.5 rad by up to 7 deg;
- tracking (``track=True``, for commands a controller planned within the limits): the target's own velocity
  w = clip((q* - q*_last) / dt, +-v_max) carries the command along, and a closing speed brings it onto the
  target as it was, moving with it:
      v_des = w + sign(e) min(v_brake(|e|), |e| / dt),   e = q* - w dt - q,
      clipped to [-v_brake(q - lower), v_brake(upper - q)]   (it can still brake before the range).
  A target that moves within the speed and acceleration limits is followed exactly; one that outruns them
  and turns is overshot by up to v^2 / (2 a_max) (README, Limitations), hence not the default.
Then, either way:
    v_brake(e) = (n + f) a_max dt, the fastest speed from which steps of decreasing speed
                 (v, v - a_max dt, ..., f a_max dt, 0) cover exactly e: with x = e / (a_max dt^2),
                 n = floor(sqrt(1/4 + 2x) - 1/2) and f = (x - n(n+1)/2) / (n+1);
                 where the steps to come are known and uneven (a clip's frame times), the fastest v
                 from which braking over them stops within e, bisected (a long step followed by
                 shorter ones cannot otherwise stop in time)
    v      = clip(clip(v_des, +-v_max), v - a_max dt, v + a_max dt)   (speed and acceleration limits)
    q     <- clip(q + v dt) to the joint range, then to the coupled range (AnkleRoll(AnklePitch),
              HeadPitch(HeadYaw)); RHipYawPitch = LHipYawPitch (one motor).
A coupled range moves with its leader (AnklePitch, HeadYaw). So that it never has to push its follower
(AnkleRoll, HeadPitch) faster than the follower may move, each step keeps the pair able to stop within it:
the range over the leader's stopping path (braking at a_max from the new (q, v): q + sign(v) (v^2 /
(2 a_max) + |v| h / 2), h the longest step to come) must hold the follower's whole stopping path. Where
the two joints' steps would break that, both are moved from their steps towards braking (the speeds
nearest zero their acceleration limits allow), on a 9 x 9 grid, as little as keeps it. Braking both
from a pair that kept it keeps it, so there is always a way out, except after a `reset` to a moving pair
that had none or when a step longer than those foreseen comes (its stopping paths are longer); then
position limits come first and the follower is put in the range.
v_max is the description's no-load speed times ``speed_fraction`` (the no-load speed is not reachable
under load, nao_facts.md section 3); a_max is a project choice (NAOqi documents none): 30 rad/s^2
reaches the fastest joint's speed in ~0.2 s.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .robot.description import Robot
from .robot.limits import clamp, clip_to_limits, clip_vector, coupled_range, couplings

SPEED_FRACTION = 0.8
MAX_ACCELERATION = 30.0  # rad/s^2, all joints
BRAKING_STEPS = 160  # frame times ahead that braking looks at (the fastest joint stops from full speed in 0.66 s)


@numba.njit(cache=True)
def stop(q, v, amax, dt, lower, upper):
    """Where a joint at ``q`` moving at ``v`` comes to rest braking at ``amax`` in steps of ``dt``, within
    [lower, upper]."""
    return clamp(q + math.copysign(v * v / (2.0 * amax) + abs(v) * dt / 2.0, v), lower, upper)


@numba.njit(cache=True)
def narrowest(table, a, b):
    """(lo, hi): the intersection of the coupled ranges at the leader's positions from ``a`` to ``b`` (at
    the two and at the table's rows between them: the bounds are linear in between)."""
    lo, hi = coupled_range(table, a)
    lo_b, hi_b = coupled_range(table, b)
    lo, hi = max(lo, lo_b), min(hi, hi_b)
    for row in range(table.shape[0]):
        if min(a, b) < table[row, 0] < max(a, b):
            lo, hi = max(lo, table[row, 1]), min(hi, table[row, 2])
    return lo, hi


@numba.njit(cache=True)
def stoppable(table, leader, follower, q, new_leader, new_follower, dt, next_dt, lower, upper, amax):
    """Whether the pair, stepped from ``q`` to the new positions in ``dt``, can brake to a stop in steps of
    at most ``next_dt`` (the longest to come: the longest stopping paths) with the coupled range over the
    leader's stopping path holding the follower's (to 1e-12 rad)."""
    l_speed, f_speed = (new_leader - q[leader]) / dt, (new_follower - q[follower]) / dt
    l_stop = stop(new_leader, l_speed, amax[leader], next_dt, lower[leader], upper[leader])
    f_stop = stop(new_follower, f_speed, amax[follower], next_dt, lower[follower], upper[follower])
    lo, hi = narrowest(table, new_leader, l_stop)
    return lo - 1e-12 <= min(new_follower, f_stop) and max(new_follower, f_stop) <= hi + 1e-12


@numba.njit(cache=True)
def keep_stoppable(table, leader, follower, q, v, dt, next_dt, lower, upper, amax, out_q):
    """The pair's steps in ``out_q`` moved towards braking, on a 9 x 9 grid of speeds between each
    joint's step and its braking speed (the nearest zero its acceleration limit allows), as little as
    keeps the pair `stoppable`; left as they are if they are, or if nothing on the grid is."""
    if stoppable(table, leader, follower, q, out_q[leader], out_q[follower], dt, next_dt, lower, upper, amax):
        return
    steps, brakes = np.empty(2), np.empty(2)
    for k, joint in enumerate((leader, follower)):
        steps[k] = (out_q[joint] - q[joint]) / dt
        brakes[k] = clamp(0.0, v[joint] - amax[joint] * dt, v[joint] + amax[joint] * dt)
    best, best_leader, best_follower = 1 << 30, out_q[leader], out_q[follower]
    for i in range(9):
        for j in range(9):
            if i * i + j * j >= best:
                continue
            new_leader = clamp(q[leader] + (steps[0] + (brakes[0] - steps[0]) * i / 8.0) * dt,
                               lower[leader], upper[leader])
            new_follower = clamp(q[follower] + (steps[1] + (brakes[1] - steps[1]) * j / 8.0) * dt,
                                 lower[follower], upper[follower])
            if stoppable(table, leader, follower, q, new_leader, new_follower, dt, next_dt, lower, upper, amax):
                best, best_leader, best_follower = i * i + j * j, new_leader, new_follower
    out_q[leader], out_q[follower] = best_leader, best_follower


@numba.njit(cache=True)
def braking_speed(e, amax, dt, future, even):
    """v_brake(e) for this step of ``dt`` followed by steps of the lengths ``future`` (the last one
    repeated; module docstring): the closed form where they are ``even`` (all ``dt``), else the fastest v
    (bisected) from which braking at amax over those steps stops within e."""
    if even:
        x = e / (amax * dt * dt)
        n = math.floor(math.sqrt(0.25 + 2.0 * x) - 0.5)
        return (n + (x - 0.5 * n * (n + 1)) / (n + 1)) * amax * dt
    slow, fast = 0.0, e / dt
    for _ in range(60):
        middle = 0.5 * (slow + fast)
        covered, speed, k = middle * dt, middle, 0
        while speed > 0.0 and covered <= e:
            h = future[min(k, future.shape[0] - 1)]
            speed = max(speed - amax * h, 0.0)
            covered += speed * h
            k += 1
        if covered <= e:
            slow = middle
        else:
            fast = middle
    return slow


@numba.njit(cache=True)
def limit_step(target, last_goal, track, q, v, dt, future, lower, upper, vmax, amax, couplings, tables, hips,
               out_q, out_v, out_goal):
    """One command: (q, v) -> (out_q, out_v) towards ``target``, which is first clipped to the joint and
    coupled ranges (``out_goal``; braking towards the range, not into it) with RHipYawPitch = LHipYawPitch
    (``hips``); if ``track``, carried along at the clipped target's own velocity since ``last_goal``;
    couplings rows [leader, follower, table]."""
    goal = clip_vector(target, lower, upper, couplings, tables)
    goal[hips[1]] = goal[hips[0]]
    out_goal[:] = goal
    even = True
    for h in future:
        even = even and abs(h - dt) <= 1e-9 * dt
    for i in range(q.shape[0]):
        moving = clamp((goal[i] - last_goal[i]) / dt, -vmax[i], vmax[i]) if track else 0.0
        e = goal[i] - moving * dt - q[i]  # the gap to the goal as it was, moving with it
        speed = moving + math.copysign(min(braking_speed(abs(e), amax[i], dt, future, even), abs(e) / dt), e)
        if track:
            speed = clamp(speed, -braking_speed(max(q[i] - lower[i], 0.0), amax[i], dt, future, even),
                          braking_speed(max(upper[i] - q[i], 0.0), amax[i], dt, future, even))
        vi = clamp(clamp(speed, -vmax[i], vmax[i]), v[i] - amax[i] * dt, v[i] + amax[i] * dt)
        out_q[i] = clamp(q[i] + vi * dt, lower[i], upper[i])
    for c in range(couplings.shape[0]):
        leader, follower, table = couplings[c, 0], couplings[c, 1], tables[couplings[c, 2]]
        keep_stoppable(table, leader, follower, q, v, dt, future.max(), lower, upper, amax, out_q)
        lo, hi = coupled_range(table, out_q[leader])
        out_q[follower] = clamp(out_q[follower], lo, hi)
    for i in range(q.shape[0]):
        out_v[i] = (out_q[i] - q[i]) / dt


class SafetyLayer:
    """Streaming limiter: ``layer(target, dt)`` -> the next safe command (rad, NAOqi order), stopping at
    the target or (``track=True``) tracking its motion (module docstring)."""

    def __init__(self, robot: Robot, speed_fraction: float = SPEED_FRACTION,
                 max_acceleration: float = MAX_ACCELERATION):
        self.robot = robot
        self.lower, self.upper = robot.lower, robot.upper
        self.vmax = robot.max_velocity * speed_fraction
        self.amax = np.full(len(robot.joint_names), float(max_acceleration))
        self.couplings, self.tables = couplings(robot.version)
        self._hips = np.array([robot.index("LHipYawPitch"), robot.index("RHipYawPitch")])
        self.q: np.ndarray | None = None
        self.v = np.zeros(len(robot.joint_names))
        self._step = np.empty(1)  # the default ``future``: one more step of this one's length

    def reset(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Start from the robot's actual state (a measured posture, at rest unless ``v`` is given)."""
        self.q = clip_to_limits(np.array(q, float), self.robot)
        self.q[self._hips[1]] = self.q[self._hips[0]]
        self.v = np.zeros_like(self.q) if v is None else np.array(v, float)
        self.goal = self.q.copy()  # the last target, clipped into the ranges (its motion is the goal's velocity)

    def __call__(self, target: np.ndarray, dt: float, future: np.ndarray | None = None, track: bool = False
                 ) -> np.ndarray:
        """The command ``dt`` s after the last, braking as if the steps after it had the lengths ``future``
        (s, > 0, the last repeated; default: ``dt`` each; a clip with uneven frame times knows them);
        ``track``: the target was planned within the limits, follow its motion."""
        if self.q is None:
            self.reset(target)
            return self.q.copy()
        q, v, goal = np.empty_like(self.q), np.empty_like(self.q), np.empty_like(self.q)
        dt = max(dt, 1e-6)
        if future is None or not len(future):
            self._step[0] = dt
            future = self._step
        limit_step(np.asarray(target, float), self.goal, track, self.q, self.v, dt, future, self.lower,
                   self.upper, self.vmax, self.amax, self.couplings, self.tables, self._hips, q, v, goal)
        self.q, self.v, self.goal = q, v, goal
        return q.copy()


def limit_trajectory(targets: np.ndarray, times: np.ndarray, robot: Robot, **kwargs) -> np.ndarray:
    """Batch form: target joint vectors (N, 26) at ``times`` (N,) -> safe commands (N, 26)."""
    layer = SafetyLayer(robot, **kwargs)
    out = np.empty_like(targets)
    steps = np.maximum(np.diff(times), 1e-6)
    for k in range(len(targets)):
        out[k] = layer(targets[k], steps[k - 1] if k else 0.0, steps[k:k + BRAKING_STEPS])
    return out
