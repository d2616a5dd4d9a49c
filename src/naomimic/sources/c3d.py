"""C3D motion-capture files (Vicon, Qualisys, Motion Analysis ...): marker trajectories -> joint centres.

The points are read with the `c3d` package (pure Python). Why not ezc3d (1.7.2): on the real file
in ../shared/mocap with a few bytes of its header or parameters changed, it crashed the process
(segmentation fault) 4 times in 160 tries and looped for over 30 s once; `c3d` raised a Python
exception for every such file (tests/test_sources_fuzz.py), and reads the file as fast (50 ms).

Units are POINT:UNITS (``units=`` overrides), frames POINT:RATE Hz apart (``rate=`` overrides), the
up axis POINT:Y_SCREEN (+Z or +Y; else detected, ``up=`` overrides); invalid samples (negative
residual) are missing (NaN). The joint centres come from the markers by the rules of `markers`,
with the subject's measurements of the PROCESSING group (Plug-in Gait's LLegLength, LKneeWidth,
MarkerDiameter ... in mm).
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import c3d as c3d_library
import numpy as np

from naomimic.errors import InputError
from naomimic.human.skeleton import Skeleton
from naomimic.sources import names
from naomimic.sources.markers import joint_centres, key
from naomimic.sources.tracks import UNITS, Options, frame_times
from naomimic.sources.trc import finish, valid


def sniff(head: str) -> bool:
    """Whether a file starting with ``head`` looks like C3D: a parameter block number, then 0x50."""
    return len(head) > 1 and "\x01" <= head[0] < " " and head[1] == "P"


def read(path: Path, options: Options) -> Skeleton:
    """The canonical skeleton of a C3D file (see the module doc)."""
    reader, markers = load(path, options.units)
    override = names.load_override(options.names) if options.names else {}
    body, feet = joint_centres(path, markers, measurements(reader), override)
    rate = options.rate or _number(reader, "POINT:RATE")
    if rate is None:
        raise InputError(path, "no POINT:RATE; give rate= (--input-rate)")
    up = options.up or {"+Z": "z", "+Y": "y"}.get(_text(reader, "POINT:Y_SCREEN").upper())
    times = frame_times(path, np.arange(len(body)), rate)
    return finish(path, times, body, feet, 1.0, replace(options, units="m", up=up))


def load(path: Path, units: str | None = None) -> tuple[c3d_library.Reader, dict[str, np.ndarray]]:
    """The file's reader and its points (N, 3) in metres by `markers.key` (the first of equal keys),
    NaN where invalid; ``units`` overrides POINT:UNITS."""
    reader, labels, points = _load(path)
    unit = units or _text(reader, "POINT:UNITS").lower()
    if unit not in UNITS:
        raise InputError(path, f"unknown point units {unit!r} (POINT:UNITS); give units= (--units)")
    markers: dict[str, np.ndarray] = {}
    for k, label in enumerate(labels[:points.shape[1]]):
        markers.setdefault(key(label), points[:, k] * UNITS[unit])
    return reader, markers


def _load(path: Path) -> tuple[c3d_library.Reader, list[str], np.ndarray]:
    """The file's reader, point labels and points (N, M, 3) in file units, NaN where invalid (or
    beyond `trc.MAX_COORDINATE`)."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise InputError(path, f"cannot read the file ({error.strerror or error})") from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader = c3d_library.Reader(io.BytesIO(data))
            count, used = reader.frame_count, reader.point_used
            if used == 0 or count <= 0:
                raise InputError(path, "no 3-D points in the file")
            frame_bytes = 4 * used * (2 if reader.point_scale >= 0 else 4)
            if count * frame_bytes > len(data):
                raise InputError(path, f"truncated: {count} frames of {used} points do not fit in the file")
            frames = [points[:, :4].copy() for _, points, _ in reader.read_frames(copy=False)]
            labels = [str(label) for label in reader.point_labels]
    except InputError:
        raise
    except Exception as error:  # the library's many ways (struct, assertion, index ...) to say "bad bytes"
        raise InputError(path, f"not a readable C3D file ({type(error).__name__}: {str(error)[:80]})") from None
    if len(frames) < count:
        raise InputError(path, f"truncated: {len(frames)} of {count} frames")
    points = np.array(frames, dtype=float)
    return reader, labels, valid(np.where(points[..., 3:] < 0, np.nan, points[..., :3]))


def _text(reader: c3d_library.Reader, key: str) -> str:
    try:
        return reader.get(key).string_value.strip()
    except Exception:  # absent or garbled: not stated
        return ""


def _number(reader: c3d_library.Reader, key: str) -> float | None:
    try:
        value = float(reader.get(key).float_value)
    except Exception:  # absent or garbled: not stated
        return None
    return value if np.isfinite(value) and value > 0 else None


def measurements(reader: c3d_library.Reader) -> Callable[[str], float | None]:
    """The subject's measurement by name (PROCESSING, mm in Plug-in Gait) in metres, None where absent."""
    def measure(name: str) -> float | None:
        value = _number(reader, f"PROCESSING:{name}")
        return None if value is None else value / 1000
    return measure
