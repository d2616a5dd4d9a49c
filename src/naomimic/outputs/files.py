"""Trajectory files: CSV (a ``time`` column in s, then one column per NAOqi joint in rad) or JSON.

Files are written whole or not at all (`naomimic.atomic`).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ..atomic import check_suffix, write_atomically
from ..pipeline import Trajectory

SUFFIXES = (".csv", ".json")


def write_trajectory(trajectory: Trajectory, path: str | Path) -> Path:
    """Write ``trajectory`` as CSV or JSON, chosen by the suffix of ``path``."""
    path = Path(path)
    check_suffix(path, SUFFIXES)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        def write(f):
            out = csv.writer(f)
            out.writerow(("time",) + trajectory.joint_names)
            for t, q in zip(trajectory.times, trajectory.q):
                out.writerow([f"{t:.6f}"] + [f"{x:.6f}" for x in q])
    else:
        def write(f):
            json.dump({"joint_names": list(trajectory.joint_names), "summary": trajectory.summary(),
                       "time": np.round(trajectory.times, 6).tolist(),
                       "angles": np.round(trajectory.q, 6).tolist()}, f)
    write_atomically(path, write)
    return path


def read_trajectory_csv(path: str | Path) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """(times, joint names, angles) back from a CSV written by `write_trajectory`."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], float)
    return data[:, 0], tuple(rows[0][1:]), data[:, 1:]
