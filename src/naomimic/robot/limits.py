"""Joint limits, including NAO's coupled (anti-collision) ranges.

Aldebaran documents two coupled tables (nao.toml ``[coupled_limits]``): the HeadPitch range as a function
of HeadYaw, and the AnkleRoll range as a function of AnklePitch (right = left mirrored). Between rows the
range is interpolated linearly, as ALMotion does. The functions are numba-compiled so the IK and the
safety layer share them in their per-frame loops.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from .description import Robot, load_robot


@numba.njit(cache=True)
def coupled_range(table: np.ndarray, leader: float) -> tuple[float, float]:
    """(min, max) of the follower joint at ``leader`` from a table of rows [leader, min, max] (rad)."""
    return np.interp(leader, table[:, 0], table[:, 1]), np.interp(leader, table[:, 0], table[:, 2])


@numba.njit(cache=True)
def clamp(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def coupled_tables(robot: Robot) -> dict[tuple[str, str], np.ndarray]:
    """(leader, follower) -> table, for the head and both ankles."""
    left = robot.left_ankle_roll_table
    right = np.column_stack([left[:, 0], -left[:, 2], -left[:, 1]])
    return {
        ("HeadYaw", "HeadPitch"): robot.head_pitch_table,
        ("LAnklePitch", "LAnkleRoll"): left,
        ("RAnklePitch", "RAnkleRoll"): right,
    }


@functools.cache
def couplings(version: str) -> tuple[np.ndarray, np.ndarray]:
    """NAO ``version``'s coupled ranges as arrays for compiled loops: rows [leader, follower, k] (int)
    and the tables (K, rows, 3), padded to one length by repeating their last row (which keeps
    np.interp's result)."""
    robot = load_robot(version)
    tables = coupled_tables(robot)
    rows = max(len(t) for t in tables.values())
    padded = np.array([np.vstack([t, np.repeat(t[-1:], rows - len(t), 0)]) for t in tables.values()])
    return np.array([[robot.index(a), robot.index(b), k] for k, (a, b) in enumerate(tables)]), padded


@numba.njit(cache=True)
def clip_vector(q, lower, upper, pairs, tables):
    """`clip_to_limits` of one joint vector (26,) in compiled code: a new vector; ``pairs`` and ``tables``
    from `couplings`."""
    out = np.minimum(np.maximum(q, lower), upper)
    for c in range(pairs.shape[0]):
        lo, hi = coupled_range(tables[pairs[c, 2]], out[pairs[c, 0]])
        out[pairs[c, 1]] = clamp(out[pairs[c, 1]], lo, hi)
    return out


def clip_to_limits(q: np.ndarray, robot: Robot) -> np.ndarray:
    """Joint vectors (..., 26) clipped to the joint ranges and then to the coupled ranges."""
    pairs, tables = couplings(robot.version)
    if q.ndim == 1:
        return clip_vector(np.asarray(q, float), robot.lower, robot.upper, pairs, tables)
    q = np.clip(q, robot.lower, robot.upper)
    for i, j, k in pairs:
        q[..., j] = np.clip(q[..., j], np.interp(q[..., i], tables[k, :, 0], tables[k, :, 1]),
                            np.interp(q[..., i], tables[k, :, 0], tables[k, :, 2]))
    return q


def within_limits(q: np.ndarray, robot: Robot, tolerance: float = 1e-9) -> np.ndarray:
    """Boolean (...) : every joint within its range and its coupled range."""
    return np.all(np.abs(clip_to_limits(q, robot) - q) <= tolerance, axis=-1)
