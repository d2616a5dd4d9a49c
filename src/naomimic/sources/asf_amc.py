"""Acclaim skeleton (ASF) and motion (AMC) files, as the CMU motion-capture database has them.

The ASF lists bones, each with a ``direction`` (a unit vector in the rest pose's world frame), a
``length``, an ``axis`` (Euler angles and their order: the bone's local frame C in the rest
frame) and its ``dof`` (rx ry rz, in the order of its AMC values); a ``:hierarchy`` of them under
``root``, whose ``order`` lists its AMC values (tx ty tz rx ry rz) and whose ``axis`` and
``orientation`` give its C; ``:units length L`` (1 unit = 1/L inch: CMU's 0.45 gives 0.056444 m)
and ``angle deg|rad``. The AMC gives, per frame, a frame number and one line ``bone value ...``
for each bone with dofs, every frame all of them; ``:DEGREES`` / ``:RADIANS`` (else the ASF's
unit) for its angles. Euler angles are extrinsic in their listed order (axis XYZ: C = Rz Ry Rx).

World pose, as in CMU's own viewer: with M_b the rotation of bone b's AMC values, b turns the
frame at its start by L_b = C_b M_b C_b^-1, so R_b = R_parent L_b, and it ends at
start_b + R_b length_b direction_b. The root is a bone of length 0 at its AMC translation (the
ASF ``position`` is not added). For `tracks.forward_kinematics` every bone is a joint at its
start (lfemur at the hip, ltibia at the knee, lfoot at the ankle), placed by its parent bone's
vector, and every bone without children ends in a joint ``<bone> End Site``.

No maintained ASF/AMC parser is on PyPI (the packages named asf or amc are unrelated), so this is a
small one. Frames are `RATE` Hz apart unless ``rate`` says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from naomimic.errors import InputError
from naomimic.human.skeleton import Skeleton
from naomimic.sources.tracks import Options, Tracks, forward_kinematics, frame_times, numbers, read_text, to_skeleton

RATE = 120.0  # Hz, the CMU database's
INCH = 0.0254  # m
HEADERS = (":FULLY-SPECIFIED", ":DEGREES", ":RADIANS")
DOFS = ("tx", "ty", "tz", "rx", "ry", "rz")


def sniff(head: str) -> bool:
    """Whether a file starting with ``head`` looks like AMC: its first line is a header or a frame number."""
    lines = [line.strip() for line in head.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    return bool(lines) and (lines[0].upper() in HEADERS or lines[0].isdecimal())


def read(path: Path, options: Options) -> Skeleton:
    """The canonical skeleton of an AMC file with its ASF (``options.skeleton``, else found beside it)."""
    return to_skeleton(parse(path, options.skeleton, options.rate), options)


@dataclass(frozen=True)
class _Bone:
    vector: np.ndarray  # length x direction, in the rest frame and ASF units
    axis: Rotation  # C
    dof: tuple[str, ...]  # of DOFS, in the order of the AMC values


@dataclass(frozen=True)
class _Asf:
    bones: dict[str, _Bone]  # "root" first, parents before children
    parents: dict[str, str]  # bone -> parent bone, for all but the root
    metres_per_unit: float | None
    degrees: bool


def parse(path: Path, skeleton: Path | None = None, rate: float | None = None) -> Tracks:
    """The joint tracks of an AMC file in its ASF's units and axes; ``rate`` (Hz) overrides `RATE`."""
    text = read_text(path)
    asf = _read_asf(Path(skeleton) if skeleton else _find_asf(path))
    frames, values, degrees = _read_amc(path, text, asf)
    if not np.all(np.diff(frames) > 0):
        raise InputError(path, "frame numbers do not increase")

    count, names = len(frames), list(asf.bones)
    translations, rotations = [], []
    for name, bone in asf.bones.items():  # a joint at each bone's start, at the end of its parent bone
        shift, rotation = _motion(bone, values[name], degrees)
        translations.append(shift + (asf.bones[asf.parents[name]].vector if name in asf.parents else 0))
        rotations.append(rotation)
    parents = [names.index(asf.parents[name]) if name in asf.parents else -1 for name in names]
    for name in [name for name in asf.bones if name not in asf.parents.values()]:
        names.append(f"{name} End Site")
        parents.append(names.index(name))
        translations.append(np.broadcast_to(asf.bones[name].vector, (count, 3)))
        rotations.append(Rotation.identity(count))

    return Tracks(
        source=path,
        times=frame_times(path, frames, rate or RATE),
        names=tuple(names),
        parents=tuple(parents),
        positions=forward_kinematics(parents, np.stack(translations, axis=1), rotations),
        metres_per_unit=asf.metres_per_unit,
    )


def _motion(bone: _Bone, values: np.ndarray, degrees: bool) -> tuple[np.ndarray, Rotation]:
    """The translation (N, 3) and the rotation L = C M C^-1 of a bone's (N, dofs) AMC values."""
    shift = np.zeros((len(values), 3))
    turns = [k for k, dof in enumerate(bone.dof) if dof[0] == "r"]
    for k, dof in enumerate(bone.dof):
        if dof[0] == "t":
            shift[:, "xyz".index(dof[1])] = values[:, k]
    if not turns:
        return shift, Rotation.identity(len(values))
    turn = Rotation.from_euler("".join(bone.dof[k][1] for k in turns), values[:, turns], degrees=degrees)
    return shift, bone.axis * turn * bone.axis.inv()


def _find_asf(amc: Path) -> Path:
    """The ASF beside an AMC: 11_01.amc -> 11.asf, else 11_01.asf, else the folder's only .asf."""
    asfs = {file.name.lower(): file for file in amc.parent.iterdir() if file.suffix.lower() == ".asf"}
    wanted = (f"{amc.stem.split('_')[0]}.asf", f"{amc.stem}.asf")
    for name in wanted:
        if name.lower() in asfs:
            return asfs[name.lower()]
    if len(asfs) == 1:
        return next(iter(asfs.values()))
    raise InputError(amc, f"no ASF skeleton beside it (no {wanted[0]}, no single .asf in its folder);"
                          " give skeleton= (--skeleton)")


def _read_asf(path: Path) -> _Asf:
    """The skeleton of an ASF file."""
    sections: dict[str, list[list[str]]] = {}
    current: list[list[str]] | None = None
    for line in read_text(path).splitlines():
        words = line.partition("#")[0].split()
        if words and words[0].startswith(":"):
            current = sections.setdefault(words[0][1:].lower(), [])
            words = words[1:]
        if words and current is None:
            raise InputError(path, "not an ASF file (text before its first :section)")
        if words:
            current.append(words)
    if "bonedata" not in sections or "hierarchy" not in sections:
        raise InputError(path, "not an ASF skeleton (no :bonedata or no :hierarchy section)")

    units = {words[0].lower(): words[1:] for words in sections.get("units", [])}
    angle = units.get("angle", ["deg"])[0].lower()
    if angle not in ("deg", "rad"):
        raise InputError(path, f"unknown angle unit {angle!r}")
    degrees = angle == "deg"
    unit = numbers(path, "units length", units["length"], 1)[0] if "length" in units else None
    if unit is not None and unit <= 0:
        raise InputError(path, "units length is not positive")

    root = {words[0].lower(): words[1:] for words in sections.get("root", [])}
    bones = {"root": _Bone(
        vector=np.zeros(3),
        axis=_axis(path, "root", [*root.get("orientation", ["0", "0", "0"]), *root.get("axis", ["XYZ"])], degrees),
        dof=_dof(path, "root", root.get("order", list(DOFS)), translations=True),
    )}
    for name, fields in _bone_blocks(path, sections["bonedata"]):
        direction = numbers(path, f"bone {name} direction", fields.get("direction", []), 3)
        length = numbers(path, f"bone {name} length", fields.get("length", []), 1)[0]
        if name in bones or np.linalg.norm(direction) == 0 or length < 0:
            raise InputError(path, f"bone {name}: repeated, or without direction or length")
        bones[name] = _Bone(
            vector=length * direction / np.linalg.norm(direction),
            axis=_axis(path, name, fields.get("axis", ["0", "0", "0", "XYZ"]), degrees),
            dof=_dof(path, name, fields.get("dof", []), translations=False),
        )

    parents: dict[str, str] = {}
    for words in sections["hierarchy"]:
        if words[0].lower() in ("begin", "end"):
            continue
        for child in words[1:]:
            if words[0] not in bones or child not in bones or child == "root" or child in parents:
                raise InputError(path, f"hierarchy: bad line {' '.join(words)[:60]!r}")
            parents[child] = words[0]
    order = ["root"]
    for name in order:  # grows as it goes: breadth first, parents before children
        order += [child for child, parent in parents.items() if parent == name]
    if len(order) < len(bones):
        outside = ", ".join(sorted(set(bones) - set(order)))[:60]
        raise InputError(path, f"hierarchy: bones {outside} are not under the root")
    return _Asf({name: bones[name] for name in order}, parents, INCH / unit if unit else None, degrees)


def _bone_blocks(path: Path, lines: list[list[str]]) -> list[tuple[str, dict[str, list[str]]]]:
    """The (name, {key: values}) of the begin ... end blocks of :bonedata."""
    blocks: list[tuple[str, dict[str, list[str]]]] = []
    fields: dict[str, list[str]] | None = None
    for words in lines:
        key = words[0].lower()
        if key == "begin" and fields is None:
            fields = {}
        elif key == "end" and fields is not None:
            if "name" not in fields or len(fields["name"]) != 1:
                raise InputError(path, "bonedata: a bone without a name")
            blocks.append((fields.pop("name")[0], fields))
            fields = None
        elif fields is None:
            raise InputError(path, f"bonedata: {' '.join(words)[:40]!r} outside begin ... end")
        elif not key.startswith("("):  # the continuation lines of limits
            fields[key] = words[1:]
    if fields is not None:
        raise InputError(path, "bonedata: truncated (begin without end)")
    return blocks


def _axis(path: Path, bone: str, words: list[str], degrees: bool) -> Rotation:
    """C from ``a b c ORDER``: extrinsic rotations by a, b, c about the axes of ORDER, in turn."""
    angles = numbers(path, f"bone {bone} axis", words[:-1], 3)
    order = words[-1].lower() if words else ""
    if sorted(order) != ["x", "y", "z"]:
        raise InputError(path, f"bone {bone}: axis order {order.upper()!r} is not a permutation of XYZ")
    return Rotation.from_euler(order, angles, degrees=degrees)


def _dof(path: Path, bone: str, words: list[str], translations: bool) -> tuple[str, ...]:
    """A bone's dofs, checked: known, not repeated, translations only on the root."""
    dof = tuple(word.lower() for word in words)
    allowed = DOFS if translations else DOFS[3:]
    if not set(dof) <= set(allowed) or len(set(dof)) < len(dof):
        raise InputError(path, f"bone {bone}: unsupported dof {' '.join(words)[:40]!r} (allowed: {' '.join(allowed)})")
    return dof


def _read_amc(path: Path, text: str, asf: _Asf) -> tuple[np.ndarray, dict[str, np.ndarray], bool]:
    """Frame numbers (N,), each bone's (N, dofs) values and whether angles are in degrees."""
    expected = {name: len(bone.dof) for name, bone in asf.bones.items() if bone.dof}
    rows: dict[str, list[list[str]]] = {name: [] for name in expected}
    frames: list[int] = []
    seen: set[str] = set()
    degrees = asf.degrees

    def check_frame() -> None:
        if frames and seen != set(expected):
            missing = ", ".join(sorted(set(expected) - seen))[:60]
            raise InputError(path, f"frame {frames[-1]} has no values for {missing} (truncated?)")

    for number, line in enumerate(text.splitlines(), 1):
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        if words[0].startswith(":") and not frames:
            degrees = {":DEGREES": True, ":RADIANS": False}.get(words[0].upper(), degrees)
        elif len(words) == 1 and words[0].isdecimal():
            check_frame()
            frames.append(int(words[0]))
            seen = set()
        elif not frames or words[0] not in expected or words[0] in seen or len(words) - 1 != expected[words[0]]:
            problem = "is no frame number, nor an ASF bone and its values"
            raise InputError(path, f"line {number}: {line.strip()[:40]!r} {problem}")
        else:
            rows[words[0]].append(words[1:])
            seen.add(words[0])
    check_frame()
    if not frames:
        raise InputError(path, "no frames")
    try:
        values = {name: np.array(rows[name], dtype=float) for name in expected}
    except ValueError:
        raise InputError(path, "garbled frame values (not numbers)") from None
    if not all(np.isfinite(value).all() for value in values.values()):
        raise InputError(path, "NaN or infinite values in the frames")
    empty = np.empty((len(frames), 0))
    return np.array(frames, dtype=float), {name: values.get(name, empty) for name in asf.bones}, degrees
