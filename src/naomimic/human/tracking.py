"""Tracking loss: what the robot imitates while the tracker has lost joints, or the whole person.

A joint the tracker lost (NaN, after `cleanup`) holds its last position for ``hold`` s (a short
dropout is bridged without a twitch), then eases in ``ease`` s, with the smoothstep
w = 3 s^2 - 2 s^3 of s = (lost - hold) / ease, to where it would be on a person standing at ease
(`standing`: the built-in standing pose at the body's place, heading and size). A person who has
left the view thus ends with the robot standing, feet down, arms by its sides; a joint back in view
is taken at once (the One Euro filter downstream smooths the step). A joint never seen starts at
the standing pose. `hold_lost` does it for one frame from a streaming `Cleaner`'s memory of each
joint (its last accepted position and time), `fill_lost` for a whole clip; both compute the same thing.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .cleanup import last_seen, lost_for
from .skeleton import INDEX, JOINTS, Skeleton

HOLD = 1.0  # s a lost joint holds its last position
EASE = 2.0  # s it then takes to reach the standing pose
HIPS, FEET = [INDEX["left_hip"], INDEX["right_hip"]], [INDEX["left_foot"], INDEX["right_foot"]]


@functools.cache
def _stand() -> np.ndarray:
    from ..sources.builtin import builtin_motion  # sources build on human: imported when first needed

    return builtin_motion(1.0, segments=("stand",)).positions[0]


def _leg(p: np.ndarray) -> float:
    """Mean hip-to-ankle length of a skeleton frame (m)."""
    return float(np.mean(np.linalg.norm(p[HIPS] - p[FEET], axis=1)))


def _heading(p: np.ndarray) -> float:
    """Direction (rad, about z) of the right-to-left hip vector of a skeleton frame."""
    left, right = p[HIPS]
    return math.atan2(left[1] - right[1], left[0] - right[0])


def standing(joints: np.ndarray) -> np.ndarray:
    """The built-in standing person (15, 3) at the place, heading and size of ``joints`` (their hips and
    feet; the built-in pose as it is where those are missing)."""
    stand = _stand()
    if not np.all(np.isfinite(joints[HIPS + FEET])):
        return stand
    turn = _heading(joints) - _heading(stand)
    c, s = math.cos(turn), math.sin(turn)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    body = (stand - stand[HIPS].mean(axis=0)) * (_leg(joints) / _leg(stand)) @ rotation.T
    centre = joints[HIPS].mean(axis=0)
    return body + np.array([centre[0], centre[1], joints[FEET, 2].min() - body[FEET, 2].min()])


def hold_lost(last: np.ndarray, lost: np.ndarray, hold: float = HOLD, ease: float = EASE) -> np.ndarray:
    """The joints (15, 3) to imitate, from each one's ``last`` position (15, 3; NaN: never seen) and the
    seconds ``lost`` (15,) since it was there (0: it is)."""
    if not (lost > hold).any():
        return last
    s = np.clip((lost - hold) / ease, 0.0, 1.0)
    w = (s * s * (3.0 - 2.0 * s))[:, None]
    rest = standing(last)
    return np.where(np.isnan(last), rest, last + w * (rest - last))


def fill_lost(skeleton: Skeleton, hold: float = HOLD, ease: float = EASE) -> Skeleton:
    """`hold_lost` over a whole clip."""
    there = ~np.isnan(skeleton.positions).any(axis=-1)
    if there.all():
        return skeleton
    lost, last = lost_for(skeleton), last_seen(skeleton)
    held = np.where((last >= 0)[..., None], skeleton.positions[np.maximum(last, 0), np.arange(len(JOINTS))], np.nan)
    out = np.array([hold_lost(frame, since, hold, ease) for frame, since in zip(held, lost)])
    return Skeleton(skeleton.times, out, skeleton.source)
