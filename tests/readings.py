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
