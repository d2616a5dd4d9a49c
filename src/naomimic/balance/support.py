"""Support: which feet carry the person (and the robot), and the support polygon.

Support-foot detection from the skeleton (METHOD.md section 4-1), with hysteresis: a foot is lifted
when it is higher than the other by more than ``lift_on`` x the leg length (hip to ankle) and the
body centre (mid-hips) leans towards the other foot (its ground projection past ``lean`` of the way
from the lifted foot to the other), and it is down again below ``lift_off`` x the leg length.
The detector also reports where the weight is (`SupportDetector.weight`): on one foot once the body
centre is past ``shift`` of the way to it (a person shifts the weight before lifting the other foot,
so a balancer can start its own shift early), with hysteresis back to both at ``lean``. Relative to
leg length, the rule works for any person and any unit. The support polygon is the convex hull of
the sole corners on the ground (scipy.spatial.ConvexHull); `Hull` reuses the last hull's vertex order
while it still is the hull (planted feet: almost always), which a compiled check tells.
"""

from __future__ import annotations

import enum

import numba
import numpy as np
from scipy.spatial import ConvexHull

from ..human.skeleton import INDEX

LIFT_ON = 0.10  # x leg length: ~8 cm for an adult, ~2 cm at NAO's size
LIFT_OFF = 0.05
LEAN = 0.6  # share of the way from the lifted foot to the stance foot the body centre must be
SHIFT = 0.8  # ... for the weight to count as on that foot


_LEGS = tuple(INDEX[j] for j in ("left_hip", "right_hip", "left_foot", "right_foot"))


class Support(enum.IntEnum):
    """Which feet are on the ground: both, or the named stance foot."""

    DOUBLE = 0
    LEFT = 1
    RIGHT = 2


class SupportDetector:
    """Streaming human support detection with hysteresis: ``detector(joints (15, 3))`` -> `Support`."""

    def __init__(self, lift_on: float = LIFT_ON, lift_off: float = LIFT_OFF, lean: float = LEAN,
                 shift: float = SHIFT):
        self.lift_on, self.lift_off, self.lean, self.shift = lift_on, lift_off, lean, shift
        self.state = Support.DOUBLE
        self.weight = Support.DOUBLE  # the foot carrying the weight, or both

    def __call__(self, joints: np.ndarray) -> Support:
        found, leg, rise, to_left = _stance_geometry(np.ascontiguousarray(joints, dtype=float), *_LEGS)
        if not found:
            return self.state  # hold through tracking loss
        if to_left >= self.shift or (self.weight == Support.LEFT and to_left >= self.lean):
            self.weight = Support.LEFT
        elif 1.0 - to_left >= self.shift or (self.weight == Support.RIGHT and 1.0 - to_left >= self.lean):
            self.weight = Support.RIGHT
        else:
            self.weight = Support.DOUBLE
        if self.state == Support.DOUBLE:
            if rise > self.lift_on * leg and 1.0 - to_left >= self.lean:
                self.state = Support.RIGHT
            elif -rise > self.lift_on * leg and to_left >= self.lean:
                self.state = Support.LEFT
        elif self.state == Support.RIGHT and rise < self.lift_off * leg:
            self.state = Support.DOUBLE
        elif self.state == Support.LEFT and -rise < self.lift_off * leg:
            self.state = Support.DOUBLE
        return self.state


@numba.njit(cache=True)
def _stance_geometry(joints, left_hip, right_hip, left_foot, right_foot):
    """(all four joints tracked, mean leg length (hip to foot), how much higher the left foot is than
    the right, where the body centre (mid-hips) lies from the right foot (0) to the left one (1),
    along the line between the feet)."""
    for j in (left_hip, right_hip, left_foot, right_foot):
        for k in range(3):
            if not np.isfinite(joints[j, k]):
                return False, 0.0, 0.0, 0.0
    hl, hr, fl, fr = joints[left_hip], joints[right_hip], joints[left_foot], joints[right_foot]
    leg = 0.5 * (np.sqrt(((hl - fl) ** 2).sum()) + np.sqrt(((hr - fr) ** 2).sum()))
    ax, ay = fl[0] - fr[0], fl[1] - fr[1]
    cx, cy = 0.5 * (hl[0] + hr[0]) - fr[0], 0.5 * (hl[1] + hr[1]) - fr[1]
    return True, leg, fl[2] - fr[2], (cx * ax + cy * ay) / max(ax * ax + ay * ay, 1e-12)


def detect_support(positions: np.ndarray, **kwargs) -> np.ndarray:
    """Batch form: skeleton positions (N, 15, 3) -> `Support` values (N,)."""
    detector = SupportDetector(**kwargs)
    return np.array([detector(frame) for frame in positions], dtype=int)


def support_polygon(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull vertices (k, 2) of ground points (n, 2)."""
    return points[ConvexHull(points).vertices]


class Hull:
    """``hull(points (n, 2))`` -> `support_polygon` of points that move a little from call to call.

    The vertex order found last for n points is kept while every point still lies on the inner side
    of (or on) each of its edges: then that polygon is convex, counter-clockwise and encloses all the
    points, so it is their hull. Only when that fails does scipy compute it again."""

    def __init__(self):
        self.orders: dict[int, np.ndarray] = {}

    def __call__(self, points: np.ndarray) -> np.ndarray:
        points = np.ascontiguousarray(points, dtype=float)
        order = self.orders.get(len(points))
        if order is None or not _encloses(points, order):
            order = self.orders[len(points)] = ConvexHull(points).vertices
        return points[order]


@numba.njit(cache=True)
def _encloses(points, order):
    """Whether the polygon ``points[order]`` has every one of ``points`` on its left or on its edges."""
    k = len(order)
    for e in range(k):
        a, b = points[order[e]], points[order[(e + 1) % k]]
        ex, ey = b[0] - a[0], b[1] - a[1]
        length = np.hypot(ex, ey)
        if length < 1e-9:
            return False
        for p in points:
            if (ex * (p[1] - a[1]) - ey * (p[0] - a[0])) / length < -1e-12:
                return False
    return True


@numba.njit(cache=True)
def _margin(polygon, p):
    worst = -np.inf
    k = len(polygon)
    for e in range(k):
        a, b = polygon[e], polygon[(e + 1) % k]
        ex, ey = b[0] - a[0], b[1] - a[1]
        worst = max(worst, (ey * (p[0] - a[0]) - ex * (p[1] - a[1])) / np.hypot(ex, ey))  # outward distance
    return -worst


def margin(polygon: np.ndarray, p: np.ndarray) -> float:
    """Signed distance (m) from ``p`` to the edges of convex ``polygon`` (ccw): > 0 inside."""
    return float(_margin(np.ascontiguousarray(polygon, dtype=float), np.asarray(p, dtype=float)))
