"""Tracking loss: what the robot imitates while the tracker has lost joints, or the whole person.

A joint the tracker lost (NaN, after `cleanup`) holds its last position for ``hold`` s (a short
dropout is bridged without a twitch), then eases in ``ease`` s, with the smoothstep
w = 3 s^2 - 2 s^3 of s = (lost - hold) / ease, to where it would be on a person standing at ease
(`standing`: the built-in standing pose at the body's place, heading and size). A person who has
left the view thus ends with the robot standing, feet down, arms by its sides; a joint back in view
is taken as soon as the cleaner accepts it (after a loss of over 1 s, once it has been there for 0.5 s:
`cleanup`'s returns; the One Euro filter downstream smooths the step). A joint never seen starts at
the standing pose. `hold_lost` does it for one frame from a streaming `Cleaner`'s memory of each
joint (its last accepted position and time), `fill_lost` for a whole clip; both compute the same thing.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from .cleanup import last_seen, lost_for
from .skeleton import INDEX, JOINTS, Skeleton

HOLD = 1.0  # s a lost joint holds its last position
EASE = 2.0  # s it then takes to reach the standing pose
HIPS, FEET = (INDEX["left_hip"], INDEX["right_hip"]), (INDEX["left_foot"], INDEX["right_foot"])


@functools.cache
def _stand() -> np.ndarray:
    from ..sources.builtin import builtin_motion  # sources build on human: imported when first needed

    return builtin_motion(1.0, segments=("stand",)).positions[0]


def standing(joints: np.ndarray) -> np.ndarray:
    """The built-in standing person (15, 3) at the place, heading and size of ``joints`` (their hips and
    feet; the built-in pose as it is where those are missing)."""
    return _standing(np.asarray(joints, dtype=float), _stand())


def hold_lost(last: np.ndarray, lost: np.ndarray, hold: float = HOLD, ease: float = EASE) -> np.ndarray:
    """The joints (15, 3) to imitate, from each one's ``last`` position (15, 3; NaN: never seen) and the
    seconds ``lost`` (15,) since it was there (0: it is)."""
    return _held(np.asarray(last, dtype=float), np.asarray(lost, dtype=float), _stand(), hold, ease)


@numba.njit(cache=True)
def _held(last, lost, stand, hold, ease):
    """`hold_lost` compiled: each joint eased from ``last`` towards the standing pose by the smoothstep
    of its time lost beyond ``hold``; a joint never seen (NaN) is at the standing pose. ``last`` itself
    while no joint has been lost for longer than ``hold``."""
    held = False
    for j in range(len(lost)):
        held |= lost[j] > hold
    if not held:
        return last
    rest = _standing(last, stand)
    out = np.empty_like(last)
    for j in range(len(last)):
        s = min(max((lost[j] - hold) / ease, 0.0), 1.0)
        w = s * s * (3.0 - 2.0 * s)
        for k in range(3):
            out[j, k] = rest[j, k] if np.isnan(last[j, k]) else last[j, k] + w * (rest[j, k] - last[j, k])
    return out


@numba.njit(cache=True)
def _standing(joints, stand):
    """`standing` compiled, ``stand`` the built-in standing frame: that frame turned about z by the
    change of heading of the right-to-left hip vector, scaled by the ratio of the mean hip-to-ankle
    lengths, its hips' midpoint put on the person's and its lower foot on the person's lower foot."""
    for j in HIPS + FEET:
        if not np.isfinite(joints[j]).all():
            return stand.copy()
    turn = _heading(joints) - _heading(stand)
    c, s = np.cos(turn), np.sin(turn)
    scale = _leg(joints) / _leg(stand)
    hips, centre = 0.5 * (stand[HIPS[0]] + stand[HIPS[1]]), 0.5 * (joints[HIPS[0]] + joints[HIPS[1]])
    body = np.empty_like(stand)
    for j in range(len(stand)):
        x, y, z = (stand[j] - hips) * scale
        body[j, 0], body[j, 1], body[j, 2] = c * x - s * y, s * x + c * y, z
    lift = min(joints[FEET[0], 2], joints[FEET[1], 2]) - min(body[FEET[0], 2], body[FEET[1], 2])
    body[:, 0] += centre[0]
    body[:, 1] += centre[1]
    body[:, 2] += lift
    return body


@numba.njit(cache=True)
def _leg(p):
    """Mean hip-to-ankle length of a skeleton frame (m)."""
    return 0.5 * (np.linalg.norm(p[HIPS[0]] - p[FEET[0]]) + np.linalg.norm(p[HIPS[1]] - p[FEET[1]]))


@numba.njit(cache=True)
def _heading(p):
    """Direction (rad, about z) of the right-to-left hip vector of a skeleton frame."""
    d = p[HIPS[0]] - p[HIPS[1]]
    return np.arctan2(d[1], d[0])


def fill_lost(skeleton: Skeleton, hold: float = HOLD, ease: float = EASE) -> Skeleton:
    """`hold_lost` over a whole clip."""
    there = ~np.isnan(skeleton.positions).any(axis=-1)
    if there.all():
        return skeleton
    lost, last = lost_for(skeleton), last_seen(skeleton)
    held = np.where((last >= 0)[..., None], skeleton.positions[np.maximum(last, 0), np.arange(len(JOINTS))], np.nan)
    out = np.array([hold_lost(frame, since, hold, ease) for frame, since in zip(held, lost)])
    return Skeleton(skeleton.times, out, skeleton.source)
