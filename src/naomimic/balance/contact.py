"""Foot contact on the IK targets: planted feet on the floor, a swing foot never below it.

The mapping gives each leg the human's directions, which need not put both robot ankles at one
height (the robot's proportions differ), so a foot would float or dig in. Before the IK, in the torso
frame with the floor normal n:

1. each planted ankle moves along n to the floor level, the *lowest* planted ankle's (a foot the
   person lifts while the robot still stands on it must come down, not pull the body down to it);
   a swing ankle below that level is lifted to it, and by ``lift`` more (the balancer's raise that
   keeps a tilted swing sole's lowest corner off the floor);
2. with both feet planted and a ``stance`` given (the robot's left-minus-right ankle offset), the
   ankles keep that offset about their human midpoint, or about one ankle (``anchor``: a foot coming
   down lands at its place beside the stance foot): the robot cannot step, so its planted feet must
   not slide relative to each other, while the body still sways over them as the person's does;
   then both ankles move by ``shift`` along the floor (balance's weight shift: the body moves the
   other way over its feet);
3. every ankle rises by one common amount (the body comes down, a swing foot keeps its height above
   the floor) as far as it takes for each planted leg to reach the floor level with its knee still
   bent by ``min_knee``, but by at most ``MAX_LOWER``; a support leg then never sits at the
   straight-knee singularity and always has room to shift the body, as NAO's own standing posture
   does, and a foot the person holds far off the floor cannot pull the robot into a deep squat (it
   touches down as far as the leg reaches);
4. the knee is re-solved for the new hip -> ankle distance d by the law of cosines,
   along = (T^2 - S^2 + d^2) / 2d and beside = sqrt(T^2 - along^2), bending forward: for a planted
   leg about the knee axis that a zero HipYawPitch gives a leg along u = unit(ankle - hip), the
   unit(x_torso x u) (NAO cannot turn its pelvis over planted feet: its one HipYawPitch motor turns
   both legs together, so a person's twist over their feet is not followed), about the human's knee
   axis for a swing leg.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy.spatial.transform import Rotation

from ..robot.ik import TARGETS

MIN_KNEE = math.radians(25.0)  # planted legs keep at least this knee bend
MAX_LOWER = 0.03  # m: the most the body comes down to let a planted leg reach the floor
_LEGS = np.array([[TARGETS.index(s + j) for j in ("Hip", "Knee", "Ankle")] for s in "LR"])


@numba.njit(cache=True)
def _norm(v: np.ndarray) -> float:
    return math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)


@numba.njit(cache=True, inline="always")
def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a . b of 3-vectors (numba's @ calls BLAS, slow for 3-vectors)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@numba.njit(cache=True)
def _knee(hip, knee, ankle, hip0, ankle0, human_axis):
    """The knee for a hip -> ``ankle`` leg of the original thigh/shin lengths, bending forward about the
    human's knee axis n = unit(thigh x shin) if ``human_axis`` (and the human leg is bent), else about
    n = unit(x x u) = unit(0, -u_z, u_y), u = unit(ankle - hip), the knee axis with HipYawPitch at 0 (the
    torso's y axis for a vertical leg): the knee moves along u x n, never backwards."""
    thigh_v, shin_v = knee - hip0, ankle0 - knee
    thigh, shin = _norm(thigh_v), _norm(shin_v)
    reach = ankle - hip
    u = reach / _norm(reach)
    d = min(_norm(reach), thigh + shin - 1e-9)
    n = np.cross(thigh_v, shin_v)
    if not (human_axis and _norm(n) > 1e-3 * thigh * shin):
        n = np.array([0.0, -u[2], u[1]])  # x x u: no yaw of the knee axis
    n = n / _norm(n)
    bend = np.cross(u, n)
    bend = bend / _norm(bend)
    along = (thigh**2 - shin**2 + d**2) / (2.0 * d)
    return hip + along * u + math.sqrt(max(thigh**2 - along**2, 0.0)) * bend


@numba.njit(cache=True)
def place(targets, floor, planted, shift, stance, anchor, min_knee, lift, out):
    """`place_feet` compiled, into ``out`` (12, 3); ``stance`` NaN: none; ``lift`` (2,) m more for each
    swing ankle along the floor normal."""
    out[:] = targets
    along = shift - _dot(shift, floor) * floor
    ankles = np.empty((2, 3))  # after steps 1-2, before the common rise
    for s in range(2):
        ankles[s] = targets[_LEGS[s, 2]]
    if planted[0] and planted[1] and not np.isnan(stance[0]):
        half = 0.5 * (stance - _dot(stance, floor) * floor)
        mid = 0.5 * (ankles[0] + ankles[1]) if anchor < 0 else ankles[anchor] + (-half if anchor == 0 else half)
        for s in range(2):  # each ankle keeps its height along the floor normal, takes its stance place
            place = mid + (half if s == 0 else -half)
            ankles[s] = place + _dot(ankles[s] - place, floor) * floor
    heights = (_dot(ankles[0], floor), _dot(ankles[1], floor))
    level = np.inf
    for s in range(2):
        if planted[s]:
            level = min(level, heights[s])
    for s in range(2):
        if (planted[s] or heights[s] < level) and level < np.inf:
            ankles[s] += (level - heights[s]) * floor
        if not planted[s]:
            ankles[s] += lift[s] * floor
        ankles[s] += along
    lower = 0.0  # the common rise that lets every planted leg keep min_knee (step 3)
    for s in range(2):
        if planted[s]:
            hip, knee, ankle = targets[_LEGS[s, 0]], targets[_LEGS[s, 1]], targets[_LEGS[s, 2]]
            thigh, shin = _norm(knee - hip), _norm(ankle - knee)
            reach = math.sqrt(thigh**2 + shin**2 + 2.0 * thigh * shin * math.cos(min_knee))
            v = ankles[s] - hip
            vn = _dot(v, floor)
            if _dot(v, v) > reach**2:  # the smallest lift l with |v + l n| = reach
                lower = max(lower, -vn - math.sqrt(max(vn**2 - (_dot(v, v) - reach**2), 0.0)))
    lower = min(lower, MAX_LOWER)
    for s in range(2):
        hip, knee, ankle = _LEGS[s]
        out[ankle] = ankles[s] + lower * floor
        if _norm(out[ankle] - targets[ankle]) > 0.0:
            out[knee] = _knee(targets[hip], targets[knee], out[ankle], targets[hip], targets[ankle], not planted[s])


_SAME = np.eye(3)  # no turn
_SAME.setflags(write=False)
_UP = np.array([0.0, 0.0, 1.0])  # the torso's z axis


def upright(targets: np.ndarray, floor: np.ndarray, max_tilt: float, last: np.ndarray | None = None,
            max_turn: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    """(targets, floor) with the torso leaning at most ``max_tilt`` (rad) from the vertical and, given
    the ``last`` tick's floor normal, tilting at most ``max_turn`` (rad) from it: the floor normal (torso
    frame) turned towards the torso's z axis, then towards ``last``, and the knees and ankles turned
    with it about the hips' midpoint, so the legs keep their pose relative to the floor (the arms theirs
    relative to the torso)."""
    lean = _within(floor, _UP, max_tilt)
    rate = _SAME if last is None else _within(lean @ floor, last, max_turn)
    if lean is _SAME and rate is _SAME:
        return targets, floor
    turn = rate @ lean
    out = targets.copy()
    centre = targets[_LEGS[:, 0]].mean(axis=0)
    moved = _LEGS[:, 1:].ravel()
    out[moved] = (targets[moved] - centre) @ turn.T + centre
    return out, turn @ floor


def _within(v: np.ndarray, centre: np.ndarray, angle: float) -> np.ndarray:
    """The rotation (3, 3) that turns the unit vector ``v`` towards the unit ``centre``, in their plane,
    until it is at most ``angle`` (rad) from it; `_SAME` where it already is (checked in scalars: once
    a tick, mostly no turn)."""
    (x, y, z), (a, b, c) = v.tolist(), centre.tolist()
    axis = (y * c - z * b, z * a - x * c, x * b - y * a)  # v x centre
    sine = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    off = math.atan2(sine, x * a + y * b + z * c)
    if off <= angle or sine == 0.0:
        return _SAME
    return Rotation.from_rotvec((off - angle) / sine * np.array(axis)).as_matrix()


def place_feet(targets: np.ndarray, floor: np.ndarray, planted: tuple[bool, bool],
               shift: np.ndarray | None = None, stance: np.ndarray | None = None, anchor: int = -1,
               min_knee: float = MIN_KNEE) -> np.ndarray:
    """IK targets (12, 3) with the (left, right) ``planted`` ankles on the floor level, kept ``stance``
    apart (left minus right ankle, torso frame, m) when both are planted (about their midpoint, or about
    the ``anchor`` ankle: 0 left, 1 right), and both moved by ``shift``; the parts of ``shift`` and
    ``stance`` along the floor normal are ignored. See the module."""
    out = np.empty_like(targets)
    place(np.ascontiguousarray(targets, float), np.asarray(floor, float), np.array(planted),
           np.zeros(3) if shift is None else np.asarray(shift, float),
           np.full(3, np.nan) if stance is None else np.asarray(stance, float), int(anchor), float(min_knee),
           np.zeros(2), out)
    return out
