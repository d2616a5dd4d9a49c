"""The canonical human skeleton: the 15 openni/Kinect joints as time-stamped 3-D points.

Every source (BVH, ASF/AMC, Kinect, TRC, C3D, camera, ROS) produces a `Skeleton`; everything after
works on it alone. Positions are in metres in a world frame with z up (the floor at z = 0 where the
source knows it); the horizontal axes are whatever the source used. A missing joint is NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# openni_tracker's frame names; "hand" is the wrist and "foot" the ankle, as the Kinect reports them.
JOINTS = (
    "head", "neck", "torso",
    "left_shoulder", "left_elbow", "left_hand",
    "right_shoulder", "right_elbow", "right_hand",
    "left_hip", "left_knee", "left_foot",
    "right_hip", "right_knee", "right_foot",
)
INDEX = {name: i for i, name in enumerate(JOINTS)}


def other_side(joint: str) -> str:
    """The joint's name on the body's other side ("left_knee" <-> "right_knee"; "torso" is itself)."""
    side, _, part = joint.partition("_")
    return {"left": f"right_{part}", "right": f"left_{part}"}.get(side, joint)


@dataclass(frozen=True)
class Skeleton:
    """N frames of the 15 `JOINTS`: ``times`` (N,) s, increasing; ``positions`` (N, 15, 3) m, z up."""

    times: np.ndarray
    positions: np.ndarray
    source: str = ""

    def __post_init__(self):
        if self.positions.shape != (len(self.times), len(JOINTS), 3):
            raise ValueError(f"positions {self.positions.shape} do not match {len(self.times)} frames x 15 joints x 3")

    def __len__(self) -> int:
        return len(self.times)

    def joint(self, name: str) -> np.ndarray:
        """The (N, 3) track of one joint."""
        return self.positions[:, INDEX[name]]

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if len(self.times) else 0.0

    @property
    def rate(self) -> float:
        """Median frame rate (Hz)."""
        return float(1.0 / np.median(np.diff(self.times))) if len(self.times) > 1 else 0.0
