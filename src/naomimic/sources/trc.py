"""TRC marker/keypoint files (OpenSim), e.g. OpenPose or HALPE keypoints triangulated by Pose2Sim.

A TRC file is tab-separated: ``PathFileType``; a row of header keys (``DataRate``, ``NumFrames``,
``NumMarkers``, ``Units`` ...) and a row of their values; ``Frame#  Time  Name1  (2 blanks)
Name2 ...``; ``X1 Y1 Z1 X2 ...``; then one row per frame: frame number, time, then x y z of each
marker (a row without tabs is split at spaces). A blank field (or a row ending early) is a missing
marker: NaN. Frame times are the frame numbers over ``DataRate`` (``rate=`` overrides), from 0 s;
the units are the header's ``Units`` (m, mm, cm) unless implausible for a person (then detected,
see `tracks`); the up axis (y in OpenSim files) is detected like every format's (``up=`` overrides).

Keypoints become canonical joints by the name rules of `names` (``LWrist`` -> left, wrist), with
the same override file (``left_hand = "LWrist"``: that keypoint's track). Without a tree, every
joint is found by name, and the names file may name any keypoint:

- hand = the wrist keypoint (else hand), foot = the ankle (else foot); elbow, shoulder, knee, hip
  by those words;
- neck: a ``Neck`` keypoint (OpenPose BODY_25 and Pose2Sim's BODY_25B/HALPE: the base of the neck),
  else the shoulders' midpoint;
- head: the head's centre, midway between a ``Head`` keypoint (the top of the head) and the neck,
  else the ears' midpoint, else the nose;
- torso: the midpoint of the hip centre and the neck.

Points that are not keypoints by these rules may be a marker set: with the header's ``Units``, they
follow the C3D rules of `markers` (Plug-in Gait names: ``LASI``, ``LKNE``, ``LANK`` ...; no subject
measurements, so Bell's hips where the file has no modelled centres).

Foot points for the floor: the ankles and the keypoints of a side named toe, heel or foot
(``LBigToe``, ``LHeel``, ``left_foot_index``). `keypoints` and `finish` serve the other point
formats too (Kinect, C3D).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from naomimic.errors import InputError, UnknownJoints
from naomimic.human.skeleton import INDEX, JOINTS, Skeleton
from naomimic.sources import markers, names
from naomimic.sources.tracks import UNITS, Options, first, frame_times, midpoint, normalise, read_text

LIMB_KEYS = {"shoulder": ("shoulder",), "elbow": ("elbow",), "hand": ("wrist", "hand"),
             "hip": ("hip",), "knee": ("knee",), "foot": ("ankle", "foot")}
FOOT_WORDS = ("toe", "heel", "foot")
MAX_COORDINATE = 1e6  # file units; beyond it (or not finite) a value is garbage: missing


def sniff(head: str) -> bool:
    """Whether a file starting with ``head`` looks like TRC: its first word is PathFileType."""
    return head.lstrip().startswith("PathFileType")


def read(path: Path, options: Options) -> Skeleton:
    """The canonical skeleton of a TRC file."""
    lines = read_text(path).splitlines()
    if len(lines) < 5 or not sniff(lines[0]):
        raise InputError(path, "not a TRC file (expected PathFileType, two header rows, marker names and axes)")
    header = dict(zip(lines[1].split("\t"), lines[2].split("\t")))
    labels = [label.strip() for label in lines[3].split("\t")[2:] if label.strip()]
    if not labels:
        raise InputError(path, "no marker names in the 4th row")
    rows = [(number, line.split("\t") if "\t" in line else line.split())  # a row without tabs: by spaces
            for number, line in enumerate(lines[5:], 6) if line.strip()]
    if not rows:
        raise InputError(path, "no frames")
    data = np.array([_row(path, number, words, 2 + 3 * len(labels)) for number, words in rows])
    frames, positions = data[:, 0], valid(data[:, 2:].reshape(len(data), len(labels), 3))
    if not np.isfinite(frames).all():
        raise InputError(path, "a frame number is missing")
    if "NumFrames" in header and _number(header["NumFrames"]) != len(rows):
        raise InputError(path, f"{len(rows)} frames, but the header says {header['NumFrames']} (truncated?)")
    rate = options.rate or _number(header.get("DataRate", ""))
    if rate is None:
        raise InputError(path, "no DataRate in the header; give rate= (--input-rate)")
    declared = UNITS.get(header.get("Units", "").strip().lower())
    override = names.load_override(options.names) if options.names else None
    try:
        body, feet = keypoints(path, labels, positions, override)
    except UnknownJoints as unnamed:  # not keypoints: a marker set, whose rules work in metres
        metres = UNITS[options.units] if options.units else declared
        if metres is None:
            raise
        body, feet = _marker_set(path, labels, positions * metres, override, unnamed)
        declared, options = 1.0, replace(options, units="m")
    return finish(path, frame_times(path, frames, rate), body, feet, declared, options)


def _marker_set(source: Path, labels: Sequence[str], positions: np.ndarray, override: Mapping[str, str] | None,
                unnamed: UnknownJoints) -> tuple[np.ndarray, np.ndarray]:
    """The joint centres of markers (``positions`` (N, M, 3) in metres) by the rules of `markers`, without
    the subject's measurements; refused: the keypoints' error ``unnamed`` and this one's."""
    points: dict[str, np.ndarray] = {}
    for k, label in enumerate(labels):
        points.setdefault(markers.key(label), positions[:, k])
    try:
        return markers.joint_centres(source, points, lambda name: None, override or {})
    except UnknownJoints as error:
        missing = error.problem.split(" (")[0]  # "no markers for JOINTS", without the labels listed already
        raise UnknownJoints(source,
                            f"{unnamed.problem}; nor are they a Plug-in Gait-style marker set ({missing})") from None


def _number(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if np.isfinite(value) else None


def _row(path: Path, number: int, words: list[str], width: int) -> list[float]:
    """The ``width`` numbers of a data row (frame, time, then x, y, z per marker); blank or absent fields
    (missing markers) are NaN, but a marker with only some of its three fields ends a row cut short."""
    if len(words) > width and any(word.strip() for word in words[width:]):
        raise InputError(path, f"line {number}: {len(words)} fields, more than the {width} of the header")
    if len(words) < width and (len(words) - 2) % 3:
        raise InputError(path, f"line {number}: {len(words)} fields: the last marker is cut short (truncated?)")
    try:
        return [float(word) if word.strip() else np.nan for word in words[:width]] + [np.nan] * (width - len(words))
    except ValueError:
        raise InputError(path, f"line {number}: a field is not a number") from None


def keypoints(
    source: Path, labels: Sequence[str], positions: np.ndarray, override: Mapping[str, str] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The canonical joints (N, 15, 3) and foot points (N, K, 3) of named points ``positions``
    (N, M, 3), by the rules of the module doc; ``override`` maps canonical joints to labels."""
    parts = [names.side_and_part(label) for label in labels]

    def find(side: str | None, *keys: str) -> np.ndarray | None:
        """The track of the first point, in the order of ``keys``, on ``side`` whose part is a key."""
        for key in keys:
            for k, (point_side, part) in enumerate(parts):
                if point_side == side and part == key:
                    return positions[:, k]
        return None

    track: dict[str, np.ndarray | None] = {}

    def choose(joint: str, rule: Callable[..., np.ndarray | None], *args) -> None:
        """The override's point for ``joint``, else ``rule(*args)``."""
        if override and joint in override:
            if override[joint] not in labels:
                raise InputError(source, f"names file: no point {override[joint]!r} in this file")
            track[joint] = positions[:, list(labels).index(override[joint])]
        else:
            track[joint] = rule(*args)

    for side in ("left", "right"):
        for joint, keys in LIMB_KEYS.items():
            choose(f"{side}_{joint}", find, side, *keys)
    choose("neck", lambda: first(find(None, "neck"), midpoint(track["left_shoulder"], track["right_shoulder"])))
    choose("head", lambda: first(midpoint(find(None, "head"), track["neck"]),
                                  midpoint(find("left", "ear"), find("right", "ear")), find(None, "nose")))
    choose("torso", lambda: midpoint(midpoint(track["left_hip"], track["right_hip"]), track["neck"]))
    if missing := [joint for joint in JOINTS if track[joint] is None]:
        sample = ", ".join(labels[:12]) + (", ..." if len(labels) > 12 else "")
        raise UnknownJoints(
            source,
            f"unknown keypoints: no point found for {', '.join(missing)} (points: {sample}); "
            "map them in a names file (TOML/JSON, canonical joint = point name) given as names=",
        )
    feet = [track["left_foot"], track["right_foot"]] + [
        positions[:, k] for k, (side, part) in enumerate(parts) if side and any(word in part for word in FOOT_WORDS)
    ]
    return np.stack([track[joint] for joint in JOINTS], axis=1), np.stack(feet, axis=1)


def finish(
    source: Path, times: np.ndarray, body: np.ndarray, feet: np.ndarray, metres_per_unit: float | None,
    options: Options,
) -> Skeleton:
    """`tracks.normalise` for points with gaps: canonical joints ``body`` (N, 15, 3) and foot points
    ``feet`` (N, K, 3) in the file's units and axes -> z up, metres, floor at z = 0.

    Values not finite or beyond `MAX_COORDINATE` are missing (NaN). The up axis, the units and the
    floor are found on the tracks with their gaps filled (linear in time, the ends held); the
    skeleton keeps the gaps. Points never seen do not count for the floor.
    """
    body, feet = valid(body), valid(feet)
    filled, feet = _filled(body), _filled(feet)
    feet = feet[:, ~np.isnan(feet).any(axis=(0, 2))]
    if not feet.shape[1]:
        raise InputError(source, "the feet are never seen (no floor)")
    seen = ~np.isnan(filled[0, :, 0])
    if options.up is None and not (seen[INDEX["left_foot"]] and seen[INDEX["right_foot"]]
                                   and (seen[INDEX["head"]] or seen[INDEX["neck"]])):
        raise InputError(source, "the head (or neck) or a foot is never seen, so the up axis is unknown;"
                                 " give up= (--up)")
    with np.errstate(invalid="ignore", over="ignore"):
        skeleton = normalise(source, times, filled, feet, metres_per_unit, options)
    skeleton.positions[np.isnan(body)] = np.nan
    return skeleton


def with_defaults(options: Options, *, units: str | None = None, up: str | None = None) -> Options:
    """``options`` with ``units`` and ``up`` where the caller gave none (a file's reliable statement)."""
    return replace(options, units=options.units or units, up=options.up or up)


def valid(points: np.ndarray) -> np.ndarray:
    """``points`` with values that are not finite or beyond `MAX_COORDINATE` (whole points) as NaN."""
    bad = ~(np.abs(points) < MAX_COORDINATE).all(axis=-1)
    return np.where(bad[..., None], np.nan, points)


def _filled(points: np.ndarray) -> np.ndarray:
    """(N, K, 3) points with each point's gaps filled linearly in time and its ends held; a point
    never seen stays NaN."""
    out = points.copy()
    frames = np.arange(len(points))
    for k in range(points.shape[1]):
        seen = ~np.isnan(points[:, k, 0])
        if seen.any() and not seen.all():
            for axis in range(3):
                out[:, k, axis] = np.interp(frames, frames[seen], points[seen, k, axis])
    return out
