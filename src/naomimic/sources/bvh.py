"""Biovision Hierarchy (BVH) motion files: a joint tree with offsets and channels, then frames.

Each joint's channels may be any of X/Y/Z position and X/Y/Z rotation, in any number and order
(CMU: 6 on the root and 3 rotations, ZYX or ZXY, elsewhere; Bandai-Namco: 6 on every joint). The
rotation channels, in degrees, are intrinsic Euler angles in their listed order (ZXY:
r = Rz Rx Ry); position channels replace the joint's OFFSET along their axes, so a root's are its
world position. End Sites become joints without channels named ``<parent> End Site``.

Why not the `bvhio` library (1.5.4), measured on the clips in ../shared/mocap: ``readAsBvh``
loops forever on an empty file or one truncated at a line end (its line reader never sees the end
of the file), and it builds one Python pose object per joint and frame: 0.5 s for CMU_13_29.bvh
(4593 frames x 31 joints) and 6 s for ``readAsHierarchy``, before any world positions. Its world
positions agree with ours (tests/test_sources_bvh.py). The format is a few keywords per line, so
this module parses the hierarchy itself, reads all frames with one `numpy.loadtxt` and computes
world positions with `tracks.forward_kinematics`, vectorised over frames: 0.29 s for that file,
to the canonical skeleton.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from naomimic.errors import InputError
from naomimic.human.skeleton import Skeleton
from naomimic.sources.tracks import Options, Tracks, forward_kinematics, frame_times, numbers, read_text, to_skeleton

# channel name -> (kind, axis)
CHANNELS = {f"{axis}{kind}": (kind, axis.upper()) for axis in "xyz" for kind in ("position", "rotation")}


def sniff(head: str) -> bool:
    """Whether a file starting with ``head`` looks like BVH: its first word is HIERARCHY."""
    return head.lstrip().upper().startswith("HIERARCHY")


def read(path: Path, options: Options) -> Skeleton:
    """The canonical skeleton of a BVH file."""
    return to_skeleton(parse(path, options.rate), options)


@dataclass
class _Joint:
    name: str
    parent: int
    end_site: bool
    offset: np.ndarray | None = None
    channels: list[tuple[str, str]] = field(default_factory=list)  # (kind, axis): ("rotation", "Z")


def parse(path: Path, rate: float | None = None) -> Tracks:
    """The joint tracks of a BVH file in its own units and axes; ``rate`` (Hz) overrides its frame time."""
    lines = read_text(path).splitlines()
    joints, motion = _hierarchy(path, lines)
    width = sum(len(joint.channels) for joint in joints)
    frame_time, data = _motion(path, lines[motion:], width)
    count = len(data)

    translations = np.tile(np.array([joint.offset for joint in joints]), (count, 1, 1))
    rotations, first = [], 0
    for j, joint in enumerate(joints):
        values, first = data[:, first:first + len(joint.channels)], first + len(joint.channels)
        for k, (kind, axis) in enumerate(joint.channels):
            if kind == "position":
                translations[:, j, "XYZ".index(axis)] = values[:, k]
        rotations.append(_rotation(path, joint, values))

    parents = tuple(joint.parent for joint in joints)
    return Tracks(
        source=path,
        times=frame_times(path, np.arange(count), rate or _whole_rate(1.0 / frame_time)),
        names=tuple(joint.name for joint in joints),
        parents=parents,
        positions=forward_kinematics(parents, translations, rotations),
    )


def _rotation(path: Path, joint: _Joint, values: np.ndarray) -> Rotation:
    """The rotations of a joint's (N, channels) values: intrinsic Euler angles in channel order."""
    turns = [k for k, (kind, _) in enumerate(joint.channels) if kind == "rotation"]
    if not turns:
        return Rotation.identity(len(values))
    axes = "".join(joint.channels[k][1] for k in turns)
    try:
        return Rotation.from_euler(axes, values[:, turns], degrees=True)
    except ValueError:
        raise InputError(path, f"joint {joint.name}: unusable rotation channels {axes}") from None


def _hierarchy(path: Path, lines: list[str]) -> tuple[list[_Joint], int]:
    """The joints of the HIERARCHY section, parents first, and the index of the line after MOTION."""
    start = next((i for i, line in enumerate(lines) if line.strip()), len(lines))
    if start == len(lines) or lines[start].split()[0].upper() != "HIERARCHY":
        raise InputError(path, "not a BVH file (it does not start with HIERARCHY)")
    joints: list[_Joint] = []
    open_: list[int] = []  # the joints whose { is open, innermost last
    awaiting = False  # the last joint declared waits for its {
    for number, line in enumerate(lines[start + 1:], start + 2):
        words = line.split()
        if not words:
            continue
        key = " ".join(words[:2]).upper() if words[0].upper() == "END" else words[0].upper()
        at = f"line {number}: "
        if awaiting != (words == ["{"]):
            raise InputError(path, f"{at}expected {{ after {joints[-1].name!r}" if awaiting else f"{at}unexpected {{")
        if key in ("ROOT", "JOINT", "END SITE"):
            if len(words) < 2 or (key == "ROOT") == bool(open_) or (open_ and joints[open_[-1]].end_site):
                raise InputError(path, f"{at}misplaced {' '.join(words)[:40]!r}")
            parent = open_[-1] if open_ else -1
            name = f"{joints[parent].name} End Site" if key == "END SITE" else " ".join(words[1:])
            joints.append(_Joint(name, parent, end_site=key == "END SITE"))
            awaiting = True
        elif key == "{":
            open_.append(len(joints) - 1)
            awaiting = False
        elif key == "}" and open_:
            joint = joints[open_.pop()]
            if joint.offset is None:
                raise InputError(path, f"{at}joint {joint.name!r} has no OFFSET")
        elif key == "OFFSET" and open_:
            joints[open_[-1]].offset = numbers(path, f"line {number}", words[1:], 3)
        elif key == "CHANNELS" and open_ and not joints[open_[-1]].end_site:
            joints[open_[-1]].channels = _channels(path, number, words[1:])
        elif key == "MOTION" and joints and not open_:
            return joints, number
        else:
            raise InputError(path, f"{at}unexpected {' '.join(words)[:40]!r}")
    raise InputError(path, "truncated: the hierarchy does not end with MOTION")


def _channels(path: Path, number: int, words: list[str]) -> list[tuple[str, str]]:
    """The (kind, axis) channels of a CHANNELS line, from its words after the keyword."""
    if not words or not words[0].isdecimal() or int(words[0]) != len(words) - 1:
        raise InputError(path, f"line {number}: the channel count does not match the channels")
    try:
        return [CHANNELS[word.lower()] for word in words[1:]]
    except KeyError as error:
        raise InputError(path, f"line {number}: unknown channel {error.args[0]!r}") from None


def _motion(path: Path, lines: list[str], width: int) -> tuple[float, np.ndarray]:
    """The frame time (s) and the (frames, ``width`` values) array of the lines after MOTION."""
    lines = [line for line in lines if line.strip()]
    frames = re.fullmatch(r"\s*frames\s*:\s*(\d+)\s*", lines[0], re.IGNORECASE) if lines else None
    timing = re.fullmatch(r"\s*frame\s+time\s*:\s*(\S+)\s*", lines[1], re.IGNORECASE) if len(lines) > 1 else None
    if not (frames and timing):
        raise InputError(path, "truncated or garbled MOTION header (expected 'Frames:' and 'Frame Time:')")
    frame_time = numbers(path, "Frame Time", [timing[1]], 1)[0]
    if frame_time <= 0:
        raise InputError(path, f"frame time {timing[1]} s is not positive")
    if int(frames[1]) == 0:
        raise InputError(path, "no frames")
    if len(lines) - 2 != int(frames[1]):
        raise InputError(path, f"{len(lines) - 2} frames, but the header says {frames[1]} (truncated?)")
    try:
        data = np.loadtxt(lines[2:], ndmin=2, comments=None)
    except ValueError as error:  # found and said: a row of another length, or a word that is no number
        for k, line in enumerate(lines[2:], 1):
            words = line.split()
            if len(words) != width:
                end = " (truncated?)" if k == len(lines) - 2 else ""
                raise InputError(path, f"frame {k}: {len(words)} values, but the joints have {width} "
                                       f"channels{end}") from None
            numbers(path, f"frame {k}", words, width)
        raise InputError(path, f"garbled frame values ({error})") from None
    if data.shape[1] != width:
        raise InputError(path, f"{data.shape[1]} values per frame, but the joints have {width} channels")
    if not np.isfinite(data).all():
        raise InputError(path, "NaN or infinite values in the frames")
    return float(frame_time), data


def _whole_rate(rate: float) -> float:
    """``rate`` rounded to whole Hz when within 0.01 %: BVH frame times are printed short (0.0083333 s)."""
    return float(round(rate)) if abs(rate - round(rate)) < 1e-4 * rate else rate
