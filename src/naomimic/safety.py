"""The safety layer: every command to every output passes here, and leaves within NAO's limits.

Per joint and per command interval dt, from the last command (q, v) towards a target q*:
    e      = q* - q
    v_des  = sign(e) min(v_max, v_brake(|e|), |e| / dt)        (can still brake to a stop at q*)
    v_brake(e) = (n + f) a_max dt, the fastest speed from which steps of decreasing speed
                 (v, v - a_max dt, ..., f a_max dt, 0) cover exactly e: with x = e / (a_max dt^2),
                 n = floor(sqrt(1/4 + 2x) - 1/2) and f = (x - n(n+1)/2) / (n+1)
    v      = clip(v_des, v - a_max dt, v + a_max dt)             (acceleration limit)
    q     <- clip(q + v dt) to the joint range, then to the coupled range (AnkleRoll(AnklePitch),
              HeadPitch(HeadYaw)); RHipYawPitch = LHipYawPitch (one motor).
Position limits come first: a coupled range moves with its leader, and where it pushes the follower
(HeadPitch, AnkleRoll) that follower's acceleration limit yields to its range.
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


@numba.njit(cache=True)
def limit_step(target, q, v, dt, lower, upper, vmax, amax, couplings, tables, hips, out_q, out_v):
    """One command: (q, v) -> (out_q, out_v) towards ``target``, which is first clipped to the joint and
    coupled ranges (braking towards the range, not into it) with RHipYawPitch = LHipYawPitch (``hips``);
    couplings rows [leader, follower, table]."""
    goal = clip_vector(target, lower, upper, couplings, tables)
    goal[hips[1]] = goal[hips[0]]
    for i in range(q.shape[0]):
        e = goal[i] - q[i]
        x = abs(e) / (amax[i] * dt * dt)
        n = math.floor(math.sqrt(0.25 + 2.0 * x) - 0.5)
        brake = (n + (x - 0.5 * n * (n + 1)) / (n + 1)) * amax[i] * dt
        speed = min(vmax[i], brake, abs(e) / dt)
        vi = clamp(math.copysign(speed, e), v[i] - amax[i] * dt, v[i] + amax[i] * dt)
        out_q[i] = clamp(q[i] + vi * dt, lower[i], upper[i])
    for c in range(couplings.shape[0]):
        leader, follower, table = couplings[c, 0], couplings[c, 1], couplings[c, 2]
        lo, hi = coupled_range(tables[table], out_q[leader])
        out_q[follower] = clamp(out_q[follower], lo, hi)
    for i in range(q.shape[0]):
        out_v[i] = (out_q[i] - q[i]) / dt


class SafetyLayer:
    """Streaming limiter: ``layer(target, dt)`` -> the next safe command (rad, NAOqi order)."""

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

    def reset(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Start from the robot's actual state (a measured posture, at rest unless ``v`` is given)."""
        self.q = clip_to_limits(np.array(q, float), self.robot)
        self.q[self._hips[1]] = self.q[self._hips[0]]
        self.v = np.zeros_like(self.q) if v is None else np.array(v, float)

    def __call__(self, target: np.ndarray, dt: float) -> np.ndarray:
        if self.q is None:
            self.reset(target)
            return self.q.copy()
        q, v = np.empty_like(self.q), np.empty_like(self.q)
        limit_step(np.asarray(target, float), self.q, self.v, max(dt, 1e-6), self.lower, self.upper, self.vmax,
                   self.amax, self.couplings, self.tables, self._hips, q, v)
        self.q, self.v = q, v
        return q.copy()


def limit_trajectory(targets: np.ndarray, times: np.ndarray, robot: Robot, **kwargs) -> np.ndarray:
    """Batch form: target joint vectors (N, 26) at ``times`` (N,) -> safe commands (N, 26)."""
    layer = SafetyLayer(robot, **kwargs)
    out = np.empty_like(targets)
    for k in range(len(targets)):
        out[k] = layer(targets[k], times[k] - times[k - 1] if k else 0.0)
    return out
