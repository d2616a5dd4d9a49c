"""Helpers the reader tests share: a file read once, a joint's track, a person's limb bones."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np

from naomimic.human.skeleton import INDEX, Skeleton
from naomimic.sources import read_motion

LIMB_BONES = [(f"{side}_{a}", f"{side}_{b}") for side in ("left", "right")
              for a, b in (("shoulder", "elbow"), ("elbow", "hand"), ("hip", "knee"), ("knee", "foot"))]


@cache
def read_once(path: Path) -> Skeleton:
    """`read_motion` of ``path``, once per test run."""
    return read_motion(path)


def joint(skeleton: Skeleton, name: str) -> np.ndarray:
    """The track (N, 3) of canonical joint ``name``."""
    return skeleton.positions[:, INDEX[name]]


def write_trc(path: Path, labels: list[str], frames: np.ndarray, positions: np.ndarray, rate: float = 60.0,
              units: str = "m") -> Path:
    """A TRC file of ``positions`` (N, M, 3) of the points ``labels`` at frame numbers ``frames`` (NaN: blank)."""
    header = ["PathFileType\t4\t(X/Y/Z)\t" + path.name,
              "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
              f"{rate}\t{rate}\t{len(frames)}\t{len(labels)}\t{units}\t{rate}\t0\t{len(frames)}",
              "Frame#\tTime\t" + "\t\t\t".join(labels) + "\t\t",
              "\t\t" + "\t".join(f"{axis}{k + 1}" for k in range(len(labels)) for axis in "XYZ")]
    rows = ["\t".join([str(int(frame)), str((frame - 1) / rate)] + ["" if np.isnan(v) else repr(float(v))
                                                                     for v in p.ravel()])
            for frame, p in zip(frames, positions)]
    path.write_text("\n".join(header + rows) + "\n")
    return path
