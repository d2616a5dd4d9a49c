"""The balance state, estimated only from what a real NAO measures.

Joint encoders give, through the model, the CoM and the soles in the torso frame (eq. 21); the IMU's
orientation R (torso -> world) turns them into world axes about the torso origin, where the ground
projection is simply (x, y). The FSRs say which feet carry load. Nothing here reads the simulator's
ground truth, so the same estimator runs on a real robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..robot.description import GRAVITY
from ..robot.kinematics import Kinematics, link_frames, rotate, rotated_com, transform

LOADED = 0.1  # share of the robot's weight above which a foot counts as on the ground


@dataclass(frozen=True)
class BodyState:
    """World axes, torso origin, metres: ``com`` (3,), ``soles`` (2, 3) the sole points under the ankles
    (the sole frames' origins), ground corners of each sole ``corners`` (2, 4, 2) and their means
    ``centres`` (2, 2), ``heading`` (rad, torso yaw), ``load`` the share of the weight on each foot's
    FSRs (left, right) and ``loaded`` whether each is on the ground."""

    com: np.ndarray
    soles: np.ndarray
    corners: np.ndarray
    centres: np.ndarray
    heading: float
    load: tuple[float, float]

    @property
    def loaded(self) -> tuple[bool, bool]:
        return self.load[0] > LOADED, self.load[1] > LOADED


class Estimator:
    """``estimator(q, torso_rotation, fsr)`` -> `BodyState`, for one robot's kinematics;
    ``estimator.turned(rotation)`` the same encoders' CoM, sole centres and heading under another
    torso rotation (no second forward kinematics)."""

    def __init__(self, kin: Kinematics):
        robot = kin.robot
        self.kin = kin
        self.feet = np.array([kin.link_index(robot.joint(f"{s}AnkleRoll").child) for s in "LR"])
        h = robot.sole_height
        self.corners = np.array([np.column_stack([robot.sole_corners(s), np.full(4, -h)]) for s in "LR"])
        self.origin = np.array([0.0, 0.0, -h])  # the sole frame's origin, under the ankle
        self.weight = robot.total_mass * GRAVITY
        self._frames = np.empty((0, 4, 4))  # the link frames of the last call's encoders

    def __call__(self, q: np.ndarray, torso: np.ndarray, fsr: np.ndarray) -> BodyState:
        self._frames = link_frames(np.ascontiguousarray(q, dtype=float)[None], *self.kin.chain)[0]
        com, soles, corners, centres = self._ground(torso)
        forces = fsr.tolist()
        load = (sum(forces[:4]) / self.weight, sum(forces[4:]) / self.weight)
        return BodyState(com, soles, corners, centres, math.atan2(torso[1, 0], torso[0, 0]), load)

    def clearance(self, foot: int) -> float:
        """m: the lowest corner of ``foot``'s sole (0 left, 1 right) above the other sole's plane (its frame's
        z: the sole's normal), from the last call's encoders alone: 0 for both soles flat on one floor."""
        stance = 1 - foot
        normal = np.ascontiguousarray(self._frames[self.feet[stance], :3, 2])
        return clearance(self._frames, normal, self.feet, self.corners, self.origin, stance)

    def turned(self, torso: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(com (3,), centres (2, 2), heading) of the last call's encoders under the rotation ``torso``."""
        com, _, _, centres = self._ground(torso)
        return com, centres, math.atan2(torso[1, 0], torso[0, 0])

    def _ground(self, torso: np.ndarray):
        kin = self.kin
        return ground(self._frames, np.ascontiguousarray(torso, dtype=float), kin.coms, kin.masses, self.feet,
                      self.corners, self.origin)


@numba.njit(cache=True)
def ground(F, torso, coms, masses, feet, corners, origin):
    """(com (3,), soles (2, 3), corners (2, 4, 2), centres (2, 2)) in world axes from link frames ``F``
    (L, 4, 4), the torso -> world rotation, the link CoMs and masses, the foot links (2,) and the sole
    corners (2, 4, 3) and origin (3,) in the foot frames, in compiled code."""
    soles, flat, centres = np.empty((2, 3)), np.empty((2, 4, 2)), np.zeros((2, 2))
    for s in range(2):
        soles[s] = rotate(torso, transform(F[feet[s]], origin))
        for k in range(4):
            flat[s, k] = rotate(torso, transform(F[feet[s]], corners[s, k]))[:2]
            centres[s] += 0.25 * flat[s, k]
    return rotated_com(torso, F, coms, masses), soles, flat, centres


@numba.njit(cache=True)
def clearance(F, floor, feet, corners, origin, stance):
    """m from the ``stance`` sole's plane (along the torso-frame ``floor`` normal) up to the other sole's
    lowest corner, for link frames ``F``."""
    swing = 1 - stance
    base = transform(F[feet[stance]], origin)
    low = np.inf
    for k in range(4):
        c = transform(F[feet[swing]], corners[swing, k]) - base
        low = min(low, c[0] * floor[0] + c[1] * floor[1] + c[2] * floor[2])
    return low
