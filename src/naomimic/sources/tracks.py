"""What the skeleton readers share: joint tracks of a file, and their normalisation to a `Skeleton`.

A reader parses its file into `Tracks`: the file's joint tree with world positions over time, in
the file's units and axes, computed for tree formats by `forward_kinematics`. `to_skeleton` then
finds the 15 canonical joints (`names`) and `normalise` turns the up axis to z, scales to metres
and puts the floor at z = 0:

- **up axis**: y, z, -y or -z, whichever the head is highest along above the ankles, on average over
  the clip (-y: a camera's frame, y down, as video-to-BVH tools such as TRAM export it). The file is
  turned by the proper rotation about x that takes that axis to z ((x, y, z) -> (x, -z, y) for y
  up), keeping handedness, so the person's left stays on the left.
- **units**: the file's own statement where it has one (ASF ``:units length``) and it gives a
  plausible person; otherwise the unit of `UNITS` that makes the person's stature nearest
  1.7 m (the candidates are at least 2.2x apart, so this only needs the size to within ~+-40 %).
  Stature = (ankle -> knee -> hip + hip centre -> torso -> neck + neck -> head centre) / 0.9,
  median over frames: these segments span 0.90 H, from the ankle (0.039 H) to the head centre
  (at eye level, 0.936 H; D. A. Winter, Biomechanics and Motor Control of Human Movement, 2009).
  Bone lengths do not depend on the pose, so a bow or a squat sizes the person as well as a T-pose.
- **floor**: z = 0 at the 5th percentile over frames of each frame's lowest foot point, the foot
  points being the ankles and everything the tree has below them (toes, toe end sites). With
  ankles only, the floor is at the ankles' low level, the sole (~0.04 H lower) being unknown.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from naomimic.errors import InputError
from naomimic.human.skeleton import INDEX, Skeleton
from naomimic.sources import names

# Metres per unit of the `units` options.
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}
UPS = ("y", "z", "-y", "-z")
STATURE = 1.7  # m, the typical adult the unit detection aims at
PLAUSIBLE_STATURE = (0.5, 3.0)  # m
SPAN = 0.936 - 0.039  # of the stature, from the ankle to the head centre
FLOOR_PERCENTILE = 5.0


@dataclass(frozen=True)
class Options:
    """What the caller says about a file, overriding what the readers find themselves."""

    skeleton: Path | None = None  # the skeleton file of a motion-only format (AMC -> ASF)
    names: Path | None = None  # joint-name override file, see `names.load_override`
    units: str | None = None  # a key of `UNITS`
    up: str | None = None  # "y" or "z"
    rate: float | None = None  # frames per second, for files that do not say or say wrongly


@dataclass(frozen=True)
class Tracks:
    """A file's joint tree over N frames, in the file's own units and axes.

    ``parents[j]`` is the index of joint j's parent (-1 for a root); parents come before children.
    ``positions`` (N, J, 3) are world positions; ``metres_per_unit`` is set where the file says it.
    """

    source: Path
    times: np.ndarray
    names: tuple[str, ...]
    parents: tuple[int, ...]
    positions: np.ndarray
    metres_per_unit: float | None = None


def read_text(path: Path) -> str:
    """The text of a file; unreadable or empty files raise `InputError`."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise InputError(path, f"cannot read the file ({error.strerror or error})") from None
    if not data.strip():
        raise InputError(path, "empty file")
    return data.decode("utf-8-sig", errors="replace")


def frame_times(path: Path, frames: np.ndarray, rate: float) -> np.ndarray:
    """The times (s) of frame numbers ``frames`` at ``rate`` Hz, the first at 0 s."""
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(path, f"frame rate {rate} Hz is not positive")
    return (frames - frames[0]) / rate


def numbers(path: Path, what: str, words: Sequence[str], count: int) -> np.ndarray:
    """``count`` finite numbers from ``words``; ``what`` says where they are for the error."""
    try:
        values = np.array([float(word) for word in words])
    except ValueError:
        values = np.array([])
    if len(values) != count or not np.isfinite(values).all():
        raise InputError(path, f"{what}: expected {count} finite number{'s' * (count > 1)}")
    return values


def forward_kinematics(parents: Sequence[int], translations: np.ndarray, rotations: Sequence[Rotation]) -> np.ndarray:
    """World positions (N, J, 3) of a joint tree over N frames, vectorised over frames.

    Joint j sits at p_j = p_parent + R_parent t_j and carries the frame R_j = R_parent r_j, where
    t_j = ``translations[:, j]`` (N, 3) is its place in its parent's frame and r_j = ``rotations[j]``
    (N rotations) its rotation relative to that frame; a root's parent frame is the world.
    """
    positions = np.empty_like(translations)
    world: list[Rotation] = []
    for j, parent in enumerate(parents):
        if parent < 0:
            positions[:, j] = translations[:, j]
            world.append(rotations[j])
        else:
            positions[:, j] = positions[:, parent] + world[parent].apply(translations[:, j])
            world.append(world[parent] * rotations[j])
    return positions


def to_skeleton(tracks: Tracks, options: Options) -> Skeleton:
    """The canonical `Skeleton` of ``tracks``: its canonical joints (`names`), then `normalise`d."""
    if not np.isfinite(tracks.positions).all():
        raise InputError(tracks.source, "joint positions overflow (values too large)")
    override = names.load_override(options.names) if options.names else None
    body, feet = names.canonical(tracks.source, tracks.names, tracks.parents, tracks.positions, override)
    return normalise(tracks.source, tracks.times, body, feet, tracks.metres_per_unit, options)


def normalise(
    source: Path, times: np.ndarray, body: np.ndarray, feet: np.ndarray, metres_per_unit: float | None, options: Options
) -> Skeleton:
    """The `Skeleton` of canonical joints ``body`` (N, 15, 3) and foot points ``feet`` (N, K, 3) in a
    file's units and axes: z up, metres, floor at z = 0 (see the module doc). Readers of formats
    without a joint tree map their joints themselves and finish here."""
    transform = _metres_per_unit(source, body, metres_per_unit, options.units) * _z_up(_up(source, body, options.up))
    body, feet = body @ transform.T, feet @ transform.T
    body[..., 2] -= np.percentile(feet[..., 2].min(axis=1), FLOOR_PERCENTILE)
    return Skeleton(times, body, str(source))


def _up(source: Path, body: np.ndarray, up: str | None) -> str:
    """The up axis: the option, else that of `UPS` the head (the neck if the head is never seen: a
    marker set without head markers) is highest along above the ankles."""
    if up is not None:
        if up not in UPS:
            raise InputError(source, f"up axis {up!r} is not one of {', '.join(UPS)}")
        return up
    top = body[:, INDEX["neck"] if np.isnan(body[:, INDEX["head"]]).all() else INDEX["head"]]
    rise = np.mean(top - (body[:, INDEX["left_foot"]] + body[:, INDEX["right_foot"]]) / 2, axis=0)
    heights = {"y": rise[1], "z": rise[2], "-y": -rise[1], "-z": -rise[2]}
    if not max(heights.values()) > 0:
        raise InputError(source, "cannot tell the up axis (the head is not above the feet along +-y or +-z);"
                                 " give up= (--up)")
    return max(heights, key=heights.get)


def _z_up(up: str) -> np.ndarray:
    """The proper rotation about x taking the ``up`` axis to z: y up maps (x, y, z) to (x, -z, y)."""
    c, s = {"z": (1, 0), "y": (0, 1), "-z": (-1, 0), "-y": (0, -1)}[up]  # cos, sin of the turn about x
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _metres_per_unit(source: Path, body: np.ndarray, declared: float | None, units: str | None) -> float:
    """The scale to metres: the ``units`` option, else the file's own if plausible, else by size."""
    if units is not None:
        if units not in UNITS:
            raise InputError(source, f"units {units!r} are not one of {', '.join(UNITS)}")
        return UNITS[units]
    size = _stature(body)
    low, high = PLAUSIBLE_STATURE
    if declared is not None and low <= size * declared <= high:
        return declared
    if size > 0:
        best = min(UNITS.values(), key=lambda scale: abs(np.log(size * scale / STATURE)))
        if low <= size * best <= high:
            return best
    raise InputError(source, f"no units make this skeleton a person ({size:.3g} file units tall);"
                             " give units= (--units)")


def _stature(body: np.ndarray) -> float:
    """The person's stature in the file's units from their bone lengths (see the module doc)."""
    def length(*joints: str) -> np.ndarray:
        points = [body[:, INDEX[joint]] for joint in joints]
        return sum(np.linalg.norm(b - a, axis=-1) for a, b in pairwise(points))

    legs = (length("left_foot", "left_knee", "left_hip") + length("right_foot", "right_knee", "right_hip")) / 2
    hips = (body[:, INDEX["left_hip"]] + body[:, INDEX["right_hip"]]) / 2
    trunk = np.linalg.norm(body[:, INDEX["torso"]] - hips, axis=-1) + length("torso", "neck", "head")
    return float(np.median(legs + trunk)) / SPAN


def midpoint(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
    """The midpoint of two tracks, None if one is."""
    return None if a is None or b is None else (a + b) / 2


def first(*tracks: np.ndarray | None) -> np.ndarray | None:
    """The first track that is not None."""
    return next((track for track in tracks if track is not None), None)


def unit(v: np.ndarray) -> np.ndarray:
    """Vectors (..., 3) scaled to length 1 (NaN for zero ones)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)
