"""The imitation pipeline: skeleton -> tracking loss -> filter -> mapping (eq. 1) -> IK -> safety -> commands.

`Retargeter` runs it one frame at a time (streaming, for live sources and robots); `retarget` runs the
same stages over a whole clip (batch). Both use the same compiled kernels, so they agree to rounding.
In a closed loop (simulator, robot), `Retargeter` also takes the robot's measurements and a balancer,
which plugs in around the IK: foot contact on the targets before it, ankle corrections after it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .balance.support import SupportDetector
from .human.cleanup import Cleaner
from .human.filters import OneEuro, OneEuroFilter, filter_track
from .human.mapping import mapping
from .human.skeleton import JOINTS, Skeleton
from .human.tracking import fill_lost, hold_lost
from .robot.description import DEFAULT_VERSION, load_robot
from .robot.ik import TARGETS, solver
from .robot.kinematics import kinematics
from .safety import SafetyLayer, limit_trajectory

if TYPE_CHECKING:
    from .balance import Balancer
    from .sim.simulation import Measurement

# the imitated links: the target row of their distal end, and how the robot's link direction is read
# (the upper arm's axis is its link frame's x axis; the other links run from point to point)
LINKS = {"LElbow": ("LElbow", None), "LWrist": ("LWrist", "LElbow"), "LKnee": ("LKnee", "LHip"),
         "LAnkle": ("LAnkle", "LKnee"), "RElbow": ("RElbow", None), "RWrist": ("RWrist", "RElbow"),
         "RKnee": ("RKnee", "RHip"), "RAnkle": ("RAnkle", "RKnee")}
IMITATED = ("ShoulderPitch", "ShoulderRoll", "ElbowYaw", "ElbowRoll", "HipYawPitch", "HipRoll", "HipPitch",
            "KneePitch")


@dataclass(frozen=True)
class Trajectory:
    """Joint commands ``q`` (N, 26) rad in NAOqi order at ``times`` (N,) s, with the IK targets."""

    times: np.ndarray
    q: np.ndarray
    targets: np.ndarray  # (N, 12, 3) m, torso frame, `TARGETS` order: the IK's inputs
    directions: np.ndarray  # (N, 12, 3) the human's unit limb directions in the body frame (`TARGETS` rows)
    version: str = DEFAULT_VERSION
    source: str = ""
    joint_names: tuple[str, ...] = field(default_factory=lambda: load_robot().joint_names)

    def __len__(self) -> int:
        return len(self.times)

    def direction_similarity(self) -> np.ndarray:
        """Per frame, the mean cosine between the human's and the robot's 8 limb directions (1 = same),
        the metric of Zhang et al. 2018 (Appl. Sci. 8(10):2005); NaN on a frame with no limb seen."""
        kin = kinematics(self.version)
        transforms = kin.link_transforms(self.q)
        points = kin.points(self.q, transforms)
        cos = []
        for row, (end, start) in LINKS.items():
            if start is None:  # upper arm: the ElbowYaw axis, the x axis of the link it moves
                r = transforms[kin.robot.joint(end[0] + "ElbowYaw").parent][:, :3, 0]
            else:
                r = points[end] - points[start]
            h = self.directions[:, TARGETS.index(row)]
            cos.append(np.einsum("ni,ni->n", h, r) / np.linalg.norm(r, axis=1))
        cos = np.array(cos)
        seen = np.sum(~np.isnan(cos), axis=0)
        return np.where(seen > 0, np.nansum(cos, axis=0) / np.maximum(seen, 1), np.nan)

    def clamped(self, tolerance: float = 1e-6) -> np.ndarray:
        """Per frame, whether an imitated joint sits at a limit of its range."""
        robot = load_robot(self.version)
        idx = [robot.index(s + j) for s in "LR" for j in IMITATED]
        q = self.q[:, idx]
        return np.any((q <= robot.lower[idx] + tolerance) | (q >= robot.upper[idx] - tolerance), axis=1)

    def summary(self) -> dict:
        return {
            "source": self.source,
            "robot": self.version,
            "frames": len(self),
            "duration_s": round(float(self.times[-1] - self.times[0]), 4) if len(self) else 0.0,
            "clamped_frames_share": round(float(self.clamped().mean()), 4) if len(self) else 0.0,
            "mean_direction_similarity": round(float(np.nanmean(self.direction_similarity())), 4) if len(self) else 0.0,
        }


def resample(skeleton: Skeleton, rate: float) -> Skeleton:
    """The skeleton linearly interpolated at ``rate`` Hz over its own time span (NaN where a neighbour is)."""
    if len(skeleton) < 2:
        return skeleton
    times = np.arange(skeleton.times[0], skeleton.times[-1] + 1e-9, 1.0 / rate)
    i = np.clip(np.searchsorted(skeleton.times, times, side="right") - 1, 0, len(skeleton) - 2)
    t0, t1 = skeleton.times[i], skeleton.times[i + 1]
    w = ((times - t0) / (t1 - t0))[:, None, None]
    positions = (1 - w) * skeleton.positions[i] + w * skeleton.positions[i + 1]
    return Skeleton(times, positions, skeleton.source)


def retarget(skeleton: Skeleton, version: str = DEFAULT_VERSION, *, rate: float | None = None,
             smoothing: OneEuro | None = OneEuro(), safety: bool = True) -> Trajectory:
    """Batch: a whole clip -> joint commands. ``rate`` resamples the output (Hz); ``smoothing=None``
    skips the One Euro filter; ``safety=False`` skips the speed/acceleration limits (not for robots)."""
    if rate:
        skeleton = resample(skeleton, rate)
    skeleton = fill_lost(skeleton)
    positions = skeleton.positions if smoothing is None else filter_track(skeleton.positions, skeleton.times, smoothing)
    targets, floors, directions = mapping(version).batch(positions)
    q = solver(version).solve_batch(targets, floors)
    if safety:
        q = limit_trajectory(q, skeleton.times, load_robot(version))
    return Trajectory(skeleton.times, q, targets, directions, version, skeleton.source,
                      load_robot(version).joint_names)


class Retargeter:
    """Streaming: ``retargeter(t, joints)`` with one skeleton frame (15, 3) -> a safe command (26,).

    A live frame is cleaned as `read_motion` cleans a file (`Cleaner`: outliers, swapped sides; a frame
    whose time is not after the last one's repeats the last frame), and lost joints are held, then eased
    to a standing pose (`hold_lost`, from the cleaner's memory), as `retarget` does for a clip.

    With a ``balancer`` (closed loop: a simulator or a robot), each call also takes the robot's
    `Measurement`: the person's support feet are detected, the balancer picks the planted feet, the IK
    targets put those on the floor (`place_feet`), and the balancer corrects the IK's legs.
    """

    def __init__(self, version: str = DEFAULT_VERSION, *, smoothing: OneEuro | None = OneEuro(),
                 safety: bool = True, balancer: Balancer | None = None):
        self.robot = load_robot(version)
        self.mapping, self.solver = mapping(version), solver(version)
        self.cleaner = Cleaner()
        self.filter = OneEuroFilter((len(JOINTS), 3), smoothing) if smoothing else None
        self.safety = SafetyLayer(self.robot) if safety else None
        self.balancer = balancer
        self.support = SupportDetector()
        self.previous: np.ndarray | None = None
        self.last_time: float | None = None

    def __call__(self, t: float, joints: np.ndarray, measurement: Measurement | None = None) -> np.ndarray:
        dt = 0.0 if self.last_time is None else t - self.last_time
        self.last_time = t
        self.cleaner(t, joints)
        joints = hold_lost(self.cleaner.last, self.cleaner.lost_for(t))
        if self.filter is not None:
            joints = self.filter(t, joints)
        targets, floor = self.mapping.frame(joints)
        if self.balancer is None:
            q = self.solver.solve(targets, floor, self.previous)
        else:
            human = self.support(joints)
            self.balancer.plan(human, measurement, dt, self.support.weight)
            q = self.balancer.solve(self.solver, targets, floor, self.previous)
        self.previous = q
        if self.balancer is not None:
            q = self.balancer.correct(q, dt)
        if self.safety is not None:
            q = self.safety(q, dt, track=self.balancer is not None and self.balancer.planned)
        return q
