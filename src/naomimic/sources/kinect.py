"""Kinect body tracking: Kinect v2's KinectReader CSV and a JSON form of it; Azure Kinect's JSON.

**CSV** (Microsoft's Labanotation KinectReader): one row per frame, comma-separated: the time in
100 ns ticks, then for each of the 25 `JOINTS` (in that order) X, Y, Z and the tracking state, and a
trailing comma (101 values).

**JSON**, for recordings made or converted by other tools; ``joints`` may list any of the 25 names
in any order (default: all, in `JOINTS` order), ``states`` is optional (default: all tracked)::

    {"joints": ["SpineBase", "SpineMid", ...],
     "frames": [{"time": 0.0, "positions": [[x, y, z], ...], "states": [2, 2, 1, ...]}, ...]}

with ``time`` in seconds and one position and one state per joint of ``joints``.

**Azure Kinect JSON**, as the Body Tracking SDK's ``offline_processor`` sample writes it (k4abt, 32
joints; Azure-Kinect-Samples/body-tracking-samples): ``joint_names``, and ``frames`` of
``timestamp_usec`` and ``bodies``, each with a ``body_id`` and ``joint_positions`` in mm in the depth
camera's frame (x right, y down, z forward). The body seen in most frames is the person (a frame
without it: every joint missing). Its joints that Kinect v2 also tracks are taken under v2's names
(`AZURE`: NECK, the base of the neck, as SpineShoulder; SPINE_NAVEL as SpineMid), turned to v2's axes
(x and y negated) in metres, all tracked (the file has no states); from there on it is read as v2 data.

Positions are in camera space, metres: X to the sensor's left, Y up (of the sensor, which may be
tilted), Z away from the sensor, towards the person, who faces it; Left/Right are the person's own
sides. Tracking states: 2 tracked, 1 inferred, 0 not tracked. Not tracked joints are missing (NaN);
inferred ones are the sensor's guess for an occluded joint and are kept as uncertain samples: the
cleanup (`naomimic.human.cleanup`) rejects those that jump or break a bone.

The file has no floor plane, so the up direction comes from the data: u = the median direction of
the spine (SpineBase -> SpineShoulder) over the frames (a median of unit vectors, per coordinate,
so that bows and squats do not tilt it), less its component along the median direction between
the feet (FootRight -> FootLeft), which lies on the floor while both feet stand: this takes the
sensor's roll from the feet and its pitch from the spine (a standing person's spine is within a
few degrees of vertical). The camera frame is turned so that u is z and the camera's X
stays horizontal: x' = X - (X . u) u (normalised), z' = u, y' = z' x x' (towards the sensor); the
floor is then the feet's low level (`tracks.normalise`). ``up="y"`` takes the sensor's Y as up.

Canonical joints: head = Head, neck = SpineShoulder (the base of the neck), torso = SpineMid, hands
= the wrists, feet = the ankles; the rest by name (`trc.keypoints`), which a names file overrides.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from naomimic.errors import InputError
from naomimic.human.skeleton import Skeleton
from naomimic.sources import names
from naomimic.sources.tracks import Options, frame_times, read_text, unit
from naomimic.sources.trc import finish, keypoints, valid, with_defaults

JOINTS = (
    "SpineBase", "SpineMid", "Neck", "Head", "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight", "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight", "SpineShoulder", "HandTipLeft", "ThumbLeft",
    "HandTipRight", "ThumbRight",
)
CANONICAL = {"head": "Head", "neck": "SpineShoulder", "torso": "SpineMid"}  # the rest follow the name rules
# Azure Kinect's joints (k4abt_joint_id_t names) that Kinect v2 has, by their v2 names
AZURE = {"PELVIS": "SpineBase", "SPINE_NAVEL": "SpineMid", "NECK": "SpineShoulder", "HEAD": "Head"} | {
    f"{azure}_{side.upper()}": f"{v2}{side}" for side in ("Left", "Right") for azure, v2 in (
        ("SHOULDER", "Shoulder"), ("ELBOW", "Elbow"), ("WRIST", "Wrist"), ("HAND", "Hand"), ("HANDTIP", "HandTip"),
        ("THUMB", "Thumb"), ("HIP", "Hip"), ("KNEE", "Knee"), ("ANKLE", "Ankle"), ("FOOT", "Foot"))}
AZURE_TO_V2 = np.array([-1e-3, -1e-3, 1e-3])  # mm, x right, y down -> m, x to the sensor's left, y up
TICK = 1e-7  # s, the CSV's time unit
TRACKED, INFERRED, NOT_TRACKED = 2, 1, 0
CSV_VALUES = 1 + 4 * len(JOINTS)


def sniff(head: str) -> bool:
    """Whether a file starting with ``head`` looks like Kinect data: a JSON object with frames of
    positions or Azure Kinect's bone list or bodies, or a first row of a tick count and 25 x (x, y, z,
    state)."""
    text = head.lstrip()
    if text.startswith("{"):
        return ('"frames"' in text and '"positions"' in text) or '"bone_list"' in text or '"bodies"' in text
    first = text.split("\n", 1)[0].strip().rstrip(",").split(",")
    return len(first) == CSV_VALUES and first[0].isdecimal() and all(s.strip() in ("0", "1", "2") for s in first[4::4])


def read(path: Path, options: Options) -> Skeleton:
    """The canonical skeleton of a Kinect v2 CSV or JSON file, or of an Azure Kinect JSON file."""
    text = read_text(path)
    labels, times, positions, states = _json(path, text) if text.lstrip().startswith("{") else _csv(path, text)
    positions = valid(np.where((states == NOT_TRACKED)[..., None], np.nan, positions))
    override = CANONICAL | (names.load_override(options.names) if options.names else {})
    if options.rate:
        times = frame_times(path, np.arange(len(times)), options.rate)
    if options.up is None:
        positions = positions @ _level(path, labels, positions).T
    body, feet = keypoints(path, labels, positions, override)
    return finish(path, times - times[0], body, feet, None, with_defaults(options, units="m", up="z"))


def _csv(path: Path, text: str) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """Joint names, times (s), positions (N, 25, 3) and states (N, 25) of the CSV layout."""
    rows = []
    for number, line in enumerate(text.splitlines(), 1):
        words = line.strip().removesuffix(",").split(",")
        if not line.strip():
            continue
        if len(words) != CSV_VALUES:
            raise InputError(path, f"line {number}: {len(words)} values, expected {CSV_VALUES} "
                                   "(time, then x, y, z, state of 25 joints)")
        try:
            rows.append([float(word) for word in words])
        except ValueError:
            raise InputError(path, f"line {number}: a value is not a number") from None
    data = np.array(rows)
    joints = data[:, 1:].reshape(len(data), len(JOINTS), 4)
    return JOINTS, data[:, 0] * TICK, joints[..., :3], _states(path, joints[..., 3])


def _json(path: Path, text: str) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """Joint names, times (s), positions (N, J, 3) and states (N, J) of the JSON form (or Azure Kinect's)."""
    try:
        document = json.loads(text)
        if "joint_names" in document:
            return _azure(path, document)
        labels = tuple(document.get("joints", JOINTS))
        frames = document["frames"]
        if not (frames and all(isinstance(label, str) for label in labels)):
            raise ValueError
        times = np.array([float(frame["time"]) for frame in frames])
        positions = np.array([frame["positions"] for frame in frames], dtype=float)
        states = np.array([frame.get("states", [TRACKED] * len(labels)) for frame in frames], dtype=float)
    except (ValueError, TypeError, KeyError, AttributeError, OverflowError, RecursionError):
        raise InputError(path, 'not a Kinect JSON file: expected {"joints": [names], "frames": '
                               '[{"time": s, "positions": [[x, y, z], ...], "states": [0|1|2, ...]}, ...]}') from None
    if unknown := sorted(set(labels) - set(JOINTS)):
        raise InputError(path, f"unknown Kinect v2 joints: {', '.join(unknown[:5])}")
    if positions.shape != (len(frames), len(labels), 3) or states.shape != (len(frames), len(labels)):
        raise InputError(path, f"every frame needs {len(labels)} positions [x, y, z] and states")
    return labels, times, positions, _states(path, states)


def _azure(path: Path, document: dict) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """`_json` for Azure Kinect's layout (see the module doc), under v2's joint names and axes."""
    try:
        names, frames = document["joint_names"], document["frames"]
        seen = Counter(body["body_id"] for frame in frames for body in frame["bodies"])
        keep = [k for k, name in enumerate(names) if name in AZURE]
        times = np.array([float(frame["timestamp_usec"]) for frame in frames]) * 1e-6
        positions = np.full((len(frames), len(keep), 3), np.nan)
        person = seen.most_common(1)[0][0] if seen else None
        for n, frame in enumerate(frames):
            for body in frame["bodies"]:
                if body["body_id"] == person:
                    points = np.asarray(body["joint_positions"], dtype=float)
                    if points.shape != (len(names), 3):
                        raise InputError(path, f"frame {n}: {len(points)} joint positions for {len(names)} joint_names")
                    positions[n] = points[keep] * AZURE_TO_V2
    except (ValueError, TypeError, KeyError, IndexError, AttributeError, OverflowError):
        raise InputError(path, 'not an Azure Kinect JSON file: expected "joint_names" and "frames" of '
                               '{"timestamp_usec": us, "bodies": [{"body_id": n, "joint_positions": [[x, y, z] ...]}]}'
                         ) from None
    if person is None:
        raise InputError(path, "no body is tracked in any frame")
    if missing := sorted(set(AZURE) - set(names)):
        raise InputError(path, f"joint_names lack {', '.join(missing[:5])}")
    states = np.where(np.isnan(positions[..., 0]), NOT_TRACKED, TRACKED)
    return tuple(AZURE[names[k]] for k in keep), times, positions, states


def _states(path: Path, states: np.ndarray) -> np.ndarray:
    if not np.isin(states, (NOT_TRACKED, INFERRED, TRACKED)).all():
        raise InputError(path, "a tracking state is not 0, 1 or 2")
    return states.astype(int)


def _level(path: Path, labels: tuple[str, ...], positions: np.ndarray) -> np.ndarray:
    """The rotation (rows x', y', z') that turns the camera frame to z up (see the module doc)."""
    def track(name: str) -> np.ndarray:
        return positions[:, labels.index(name)] if name in labels else np.full((len(positions), 3), np.nan)

    spine = unit(track("SpineShoulder") - track("SpineBase"))
    feet = unit(track("FootLeft") - track("FootRight"))
    spine, feet = spine[~np.isnan(spine).any(axis=1)], feet[~np.isnan(feet).any(axis=1)]
    if not len(spine):
        raise InputError(path, "the spine (SpineBase, SpineShoulder) is never tracked, so up is unknown;"
                               " give up= (--up)")
    up = np.median(spine, axis=0)
    if len(feet):
        across = unit(np.median(feet, axis=0))
        up = up - (up @ across) * across
    up = unit(up)
    x = unit(np.array([1.0, 0, 0]) - up[0] * up)
    return np.array([x, np.cross(up, x), up])
