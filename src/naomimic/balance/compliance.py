"""Sag compensation: position servos yield under load, so command where the joint *should* end up.

A position servo of stiffness k holding a static torque tau settles at q = q_cmd - tau / k; with NAO's
soft servos (nao.toml [servo]) the stance ankle alone sags by several degrees under the body's weight,
enough to tip the robot when it leans or stands on one leg. For a desired pose q (feet flat on the
floor, world axes from the stance sole), each leg joint j's static torque is the moment, about its axis
a_j at its origin p_j, of what acts on its distal side (the links below it, and the ground under that
foot), which the servo must balance:
    tau_j = -a_j . [ (c_below - p_j) x (0, 0, -M_below g) + (cop - p_j) x (0, 0, share M g) ]
with the foot's share of the weight M g (both feet: split by where the CoM lies between the sole
centres; one foot: all of it; a swing foot: none) and its centre of pressure: the CoM's ground
projection, held within the sole, on a lone support foot; at the CoM's x and the sole centre's y on
each of two (their forces then add up to the weight over the CoM). Then q_cmd = q + tau / k. Only
the legs are compensated: they carry the weight.
"""

from __future__ import annotations

import numba
import numpy as np

from ..robot.description import GRAVITY
from ..robot.kinematics import Kinematics, link_frames

LEG = ("HipYawPitch", "HipRoll", "HipPitch", "KneePitch", "AnklePitch", "AnkleRoll")


class Compliance:
    """``compliance.compensate(q, stance)`` -> the command whose servos settle at ``q``."""

    def __init__(self, kin: Kinematics):
        robot = kin.robot
        self.kin, self.robot = kin, robot
        self.stiffness = robot.servo["stiffness"]
        self.weight = robot.total_mass * GRAVITY
        self.joints = np.array([[robot.index(s + j) for j in LEG] for s in "LR"])
        children = {j.parent: [] for j in robot.joints}
        for j in robot.joints:
            children.setdefault(j.parent, []).append(j.child)

        def below(link: str) -> list[str]:
            return [link] + [l for c in children.get(link, []) for l in below(c)]

        masses = {l.name: l.mass for l in robot.links}
        # per leg and joint: the child link's frame index (2, 6) and which links lie below it (2, 6, L)
        moved = [[robot.joint(robot.joint_names[j]).child for j in side] for side in self.joints]
        self.moved = np.array([[kin.link_index(link) for link in side] for side in moved])
        self.masks = np.zeros(self.moved.shape + (len(kin.link_names),))
        for s, side in enumerate(moved):
            for k, link in enumerate(side):
                self.masks[s, k, [kin.link_index(l) for l in below(link) if l in masses]] = 1.0
        self.axes = np.array([[robot.joint(robot.joint_names[j]).axis for j in side] for side in self.joints])
        self.feet = np.array([kin.link_index(robot.joint(f"{s}AnkleRoll").child) for s in "LR"])
        self.centres = np.array([np.append(robot.sole_corners(s).mean(axis=0), -robot.sole_height) for s in "LR"])
        self.half = np.array([np.ptp(robot.sole_x) / 2, np.ptp(robot.sole_y) / 2])
        # the compiled `compensate`'s per-robot arguments, after the pose and the stance
        self.arrays = (kin.chain, kin.coms, kin.masses, self.moved, self.masks, self.axes, self.feet, self.centres,
                       self.half, self.weight, self.joints, self.stiffness)

    def compensate(self, q: np.ndarray, stance: int) -> np.ndarray:
        """The command that makes the loaded servos settle at ``q``: q + tau / stiffness."""
        out = np.array(q, dtype=float)
        compensate(out, stance, *self.arrays)
        return out


@numba.njit(cache=True)
def compensate(q, stance, chain, coms, masses, moved, masks, axes, feet, centres, half, weight, joints, stiffness):
    """`Compliance.compensate` in place on ``q`` (26,), in compiled code: q[j] += tau_j / stiffness on the legs'
    ``joints`` (2, 6)."""
    tau = _leg_torques(q[None], chain, coms, masses, moved, masks, axes, feet, centres, half, weight, stance)
    for s in range(2):
        for k in range(joints.shape[1]):
            q[joints[s, k]] += tau[s, k] / stiffness


@numba.njit(cache=True)
def _leg_torques(q, chain, coms, masses, moved, masks, axes, feet, centres, half, weight, stance):
    """Both legs' joint torques (2, 6) (see the module doc) for ``q`` (1, 26): ``chain`` the
    `Kinematics.chain`, ``coms`` (L, 3) link CoMs in the link frames, per leg and joint ``moved`` the
    child links, ``masks`` the links below, ``axes`` the axes in the child frames; the feet's links and
    sole centres, half the sole's size, the robot's ``weight`` (N) and the ``stance`` foot carrying it
    (-1: both, split by the CoM). Scalar loops: no arrays are made per link or joint."""
    F = link_frames(q, *chain)[0]
    W = F[feet[max(stance, 0)], :3, :3]  # world axes = the stance sole's: v_world = W^T v_torso
    L = len(masses)
    r = np.zeros((L, 3))  # link CoMs, world axes
    com = np.zeros(3)
    for l in range(L):
        for i in range(3):
            p = F[l, i, 0] * coms[l, 0] + F[l, i, 1] * coms[l, 1] + F[l, i, 2] * coms[l, 2] + F[l, i, 3]
            for j in range(3):
                r[l, j] += W[i, j] * p
        for j in range(3):
            com[j] += masses[l] * r[l, j]
    com /= masses.sum()
    c = np.zeros((2, 3))  # sole centres
    for s in range(2):
        for i in range(3):
            f = feet[s]
            p = F[f, i, 0] * centres[s, 0] + F[f, i, 1] * centres[s, 1] + F[f, i, 2] * centres[s, 2] + F[f, i, 3]
            for j in range(3):
                c[s, j] += W[i, j] * p
    if stance >= 0:
        share = 1.0 if stance == 0 else 0.0
    else:  # where the CoM lies between the sole centres
        dx, dy = c[0, 0] - c[1, 0], c[0, 1] - c[1, 1]
        share = min(max(((com[0] - c[1, 0]) * dx + (com[1] - c[1, 1]) * dy) / (dx * dx + dy * dy), 0.0), 1.0)
    tau = np.empty(moved.shape)
    for s in range(2):
        part = share if s == 0 else 1.0 - share
        support = part * weight
        if part >= 1.0:  # the lone support: the CoP under the CoM, within the sole
            cop_x = c[s, 0] + min(max(com[0] - c[s, 0], -half[0]), half[0])
            cop_y = c[s, 1] + min(max(com[1] - c[s, 1], -half[1]), half[1])
        else:
            cop_x, cop_y = com[0], c[s, 1]
        for k in range(moved.shape[1]):
            j = moved[s, k]
            px = W[0, 0] * F[j, 0, 3] + W[1, 0] * F[j, 1, 3] + W[2, 0] * F[j, 2, 3]
            py = W[0, 1] * F[j, 0, 3] + W[1, 1] * F[j, 1, 3] + W[2, 1] * F[j, 2, 3]
            ax, ay = 0.0, 0.0  # the axis in world axes (only x, y matter)
            for i in range(3):
                a = F[j, i, 0] * axes[s, k, 0] + F[j, i, 1] * axes[s, k, 1] + F[j, i, 2] * axes[s, k, 2]
                ax += W[i, 0] * a
                ay += W[i, 1] * a
            mass, bx, by = 0.0, 0.0, 0.0
            for l in range(L):
                if masks[s, k, l]:
                    mass += masses[l]
                    bx += masses[l] * r[l, 0]
                    by += masses[l] * r[l, 1]
            bx, by = bx / mass - px, by / mass - py
            # moment about p of the weight below, (0, 0, -mass g), and of the ground's (0, 0, support)
            mx = -by * mass * GRAVITY + (cop_y - py) * support
            my = bx * mass * GRAVITY - (cop_x - px) * support
            tau[s, k] = -(ax * mx + ay * my)
    return tau
