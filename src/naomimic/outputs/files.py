"""Trajectory files: CSV (a ``time`` column in s, then one column per NAOqi joint in rad) or JSON.

Files are written to a temporary name beside the target and renamed into place, so a failed run
never leaves a partial file.
"""

from __future__ import annotations

import csv
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..pipeline import Trajectory

SUFFIXES = (".csv", ".json")


def write_atomically(path: Path, write) -> None:
    """Call ``write(file)`` on a temporary file in ``path``'s folder, then rename it to ``path``; a file
    system's refusal (no room, no permission) is an `InputError` naming ``path``, and leaves nothing."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as error:
        raise InputError(path, f"cannot be written: {error.strerror or error}") from None
    try:
        with os.fdopen(fd, "w", newline="") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException as error:
        os.unlink(tmp)
        if isinstance(error, OSError):
            raise InputError(path, f"cannot be written: {error.strerror or error}") from None
        raise


def write_trajectory(trajectory: Trajectory, path: str | Path) -> Path:
    """Write ``trajectory`` as CSV or JSON, chosen by the suffix of ``path``."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(path, f"unknown output type {suffix or '(none)'}: use .csv or .json")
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
