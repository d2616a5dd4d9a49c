"""Which joints of a file's tree are the 15 canonical joints: a few name patterns, then the tree.

A joint name is split into lower-case words (at camelCase, digits, ``_ . - :`` and spaces; a
namespace such as ``mixamorig:`` is dropped). Its side is a word left/l/right/r (``LeftArm``,
``Hand_L``, ``Bip01 L Hand``, ``HandLeft``) or an l/r glued to a limb word (``lfemur``, ``rhand``);
the other words, joined, are its part. Helpers (a word end, site, nub, roll, twist or ik) never match.
Only the limb ends, the head and the neck are found by name; the tree gives the rest:

- hand (= wrist) / foot (= ankle): the joint nearest the root on that side whose part contains
  hand or wrist / foot or ankle (3dsMax ``LeftWrist`` before its child ``lhand``; ASF ``lwrist``);
  without one, the only child (often an end site) of the forearm / shin joint nearest the root (Blender's
  metarig ends ``forearm.L`` in an end site);
- elbow, shoulder / knee, hip: walking up from the hand / foot, the next joints that are not
  helpers and not at the same place as the joint they are found from (zero-length bones such as
  CMU's ``LeftCollar`` or ``LHipJoint`` are skipped). So the upper arm is the parent of the elbow,
  whatever its name: the 3dsMax ``LeftShoulder`` (parent of ``LeftElbow``) is an upper arm, the
  MotionBuilder ``LeftShoulder`` (parent of ``LeftArm``) a clavicle.
- neck: the neck joint nearest the root (the base of the neck, as the Kinect reports it); without
  one, the midpoint of the shoulders, as the TRC, C3D and video readers take it (PyMO's demo walk:
  ``Spine`` -> ``Head`` and the clavicles, no neck);
- head: the head's centre, midway between the head joint nearest the root and its farthest
  descendant (the head-top end site); the head joint itself where that is missing or has length 0;
  without a head joint, the neck's only child on no side (the metarig's ``face``);
- torso: the point halfway along the spine, the polyline from the hip centre through the joints
  between the pelvis (the hips' nearest common ancestor) and the neck (without a neck joint: up to
  the shoulders' nearest common ancestor, then to the neck).

For other skeletons, an override file maps canonical joints to the file's joint names, in TOML
(``left_hand = "Bone23"``) or JSON (``{"left_hand": "Bone23"}``). Its entries replace the rules
for those joints; the rest still follow, e.g. from an overridden hand to its elbow and shoulder.
"""

from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from naomimic.errors import InputError, UnknownJoints
from naomimic.human.skeleton import JOINTS

SIDES = {"left": "left", "l": "left", "right": "right", "r": "right"}
LIMB_WORDS = (
    "arm", "forearm", "elbow", "hand", "wrist", "humerus", "radius", "ulna", "clavicle", "collar", "shoulder",
    "finger", "thumb", "leg", "upleg", "thigh", "femur", "hip", "knee", "shin", "tibia", "calf", "foot",
    "ankle", "toe", "heel",
)
HELPERS = {"end", "site", "nub", "roll", "twist", "ik"}  # ik: the targets beside a rig's limbs (Unreal's ik_foot_l)
# per limb end: its names, the joints found above it, and the names of the segment it ends
LIMBS = {"hand": (("hand", "wrist"), ("elbow", "shoulder"), ("forearm", "lowerarm", "radius")),
         "foot": (("foot", "ankle"), ("knee", "hip"), ("shin", "lowerleg", "calf", "tibia"))}
ZERO = 1e-3  # bones shorter than this fraction of the longest are taken as zero-length


def words(name: str) -> list[str]:
    """The lower-case words of a joint name, without its namespace: 'mixamorig:LeftUpLeg' -> left up leg."""
    name = re.split(r"[:|]", name)[-1]
    return [word.lower() for word in re.findall(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+", name)]


def side_and_part(name: str) -> tuple[str | None, str]:
    """The side ('left', 'right' or None) and the part of a joint name: 'UpperArm_L' -> ('left', 'upperarm')."""
    rest = words(name)
    for i, word in enumerate(rest):
        if word in SIDES:
            return SIDES[word], "".join(rest[:i] + rest[i + 1:])
    for prefix in ("left", "right", "l", "r"):
        if rest and rest[0].startswith(prefix) and rest[0][len(prefix):].startswith(LIMB_WORDS):
            return SIDES[prefix], "".join([rest[0][len(prefix):], *rest[1:]])
    return None, "".join(rest)


def load_override(path: Path) -> dict[str, str]:
    """The canonical joint -> file joint mapping of a TOML or JSON override file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
        mapping = json.loads(text) if Path(path).suffix.lower() == ".json" else tomllib.loads(text)
    except OSError as error:
        raise InputError(path, f"cannot read the names file ({error.strerror or error})") from None
    except ValueError as error:  # JSON, TOML and UTF-8 decoding errors
        raise InputError(path, f"not a TOML/JSON names file ({error})") from None
    if not isinstance(mapping, dict) or not all(isinstance(value, str) for value in mapping.values()):
        raise InputError(path, 'names file must map canonical joints to joint names (left_hand = "Bone23")')
    if unknown := sorted(set(mapping) - set(JOINTS)):
        raise InputError(path, f"not canonical joints: {', '.join(unknown)} (known: {', '.join(JOINTS)})")
    return mapping


def canonical(
    source: Path,
    names: Sequence[str],
    parents: Sequence[int],
    positions: np.ndarray,
    override: Mapping[str, str] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The canonical joints (N, 15, 3) of a joint tree and its foot points (N, K, 3) for the floor.

    ``positions`` (N, J, 3) are the world positions of the joints ``names`` with ``parents``.
    """
    tree = _Tree(names, parents, positions)
    found: dict[str, int | None] = {}

    def choose(joint: str, rule: Callable[..., int | None], *args) -> int | None:
        """The override's joint for ``joint``, else ``rule(*args)``."""
        if override and joint in override:
            if override[joint] not in names:
                raise InputError(source, f"names file: no joint {override[joint]!r} in this file")
            found[joint] = names.index(override[joint])
        else:
            found[joint] = rule(*args)
        return found[joint]

    neck = choose("neck", tree.topmost, ("neck",), None)
    choose("head", tree.end, ("head",), (), None, neck)
    for side in ("left", "right"):
        for end, (keywords, above, segment) in LIMBS.items():
            joint = choose(f"{side}_{end}", tree.end, keywords, segment, side)
            for name in above:
                joint = choose(f"{side}_{name}", tree.up, joint)
    choose("torso", lambda: None)  # only from the override; else computed on the spine below
    if missing := [joint for joint in JOINTS if found[joint] is None and joint not in ("torso", "neck")]:
        sample = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
        raise UnknownJoints(
            source,
            f"unknown skeleton: no joint found for {', '.join(missing)} (joints: {sample}); "
            "map them in a names file (TOML/JSON, canonical joint = file joint) given as names=",
        )

    track = {joint: positions[:, index] for joint, index in found.items() if index is not None}
    if (head_end := tree.farthest_below(found["head"])) is not None:
        track["head"] = (track["head"] + positions[:, head_end]) / 2
    top, past = found["neck"], None
    if top is None:
        track["neck"] = past = (track["left_shoulder"] + track["right_shoulder"]) / 2
        top = tree.common(found["left_shoulder"], found["right_shoulder"])
    if "torso" not in track:
        track["torso"] = tree.spine_middle(source, found["left_hip"], found["right_hip"], top, past)
    feet = [j for ankle in (found["left_foot"], found["right_foot"]) for j in (ankle, *tree.below(ankle))]
    return np.stack([track[joint] for joint in JOINTS], axis=1), positions[:, feet]


class _Tree:
    """A joint tree with its world positions (N, J, 3), for the name and structure rules."""

    def __init__(self, names: Sequence[str], parents: Sequence[int], positions: np.ndarray):
        self.parents, self.positions = parents, positions
        self.labels = [side_and_part(name) for name in names]
        self.helper = [bool(HELPERS & set(words(name))) for name in names]
        self.depth: list[int] = []
        self.children: list[list[int]] = [[] for _ in names]
        for j, parent in enumerate(parents):
            self.depth.append(self.depth[parent] + 1 if parent >= 0 else 0)
            if parent >= 0:
                self.children[parent].append(j)
        bones = [self.distance(j, parent) for j, parent in enumerate(parents) if parent >= 0]
        self.zero = ZERO * max(bones, default=0.0)

    def distance(self, a: int, b: int) -> float:
        """Median distance between joints a and b over the frames."""
        return float(np.median(np.linalg.norm(self.positions[:, a] - self.positions[:, b], axis=-1)))

    def topmost(self, keywords: Sequence[str], side: str | None) -> int | None:
        """The joint nearest the root on ``side`` whose part contains one of ``keywords``."""
        matches = [
            j for j, (joint_side, part) in enumerate(self.labels)
            if joint_side == side and not self.helper[j] and any(keyword in part for keyword in keywords)
        ]
        return min(matches, key=lambda j: (self.depth[j], j), default=None)

    def end(self, keywords: Sequence[str], segment: Sequence[str], side: str | None,
            parent: int | None = None) -> int | None:
        """The `topmost` joint of ``keywords`` on ``side``; else the only child on ``side`` (an end site
        included) of the ``parent`` joint, or of the `topmost` joint of ``segment``."""
        found = self.topmost(keywords, side)
        if found is None:
            parent = self.topmost(segment, side) if parent is None and segment else parent
            children = [] if parent is None else [k for k in self.children[parent] if self.labels[k][0] == side]
            found = children[0] if len(children) == 1 else None
        return found

    def up(self, joint: int | None) -> int | None:
        """The nearest ancestor of ``joint`` that is no helper and not at the joint's place."""
        if joint is None:
            return None
        ancestor = self.parents[joint]
        while ancestor >= 0 and (self.helper[ancestor] or self.distance(ancestor, joint) <= self.zero):
            ancestor = self.parents[ancestor]
        return ancestor if ancestor >= 0 else None

    def below(self, joint: int) -> list[int]:
        """All descendants of ``joint``."""
        found, stack = [], list(self.children[joint])
        while stack:
            found.append(stack.pop())
            stack += self.children[found[-1]]
        return found

    def farthest_below(self, joint: int) -> int | None:
        """The descendant of ``joint`` farthest from it, or None without descendants."""
        return max(self.below(joint), key=lambda k: self.distance(joint, k), default=None)

    def common(self, a: int, b: int) -> int:
        """The nearest common ancestor of joints ``a`` and ``b`` (one of them if it is the other's)."""
        while a >= 0 and b != a and b not in self.below(a):
            a = self.parents[a]
        return a

    def spine_middle(self, source: Path, left_hip: int, right_hip: int, top: int,
                     past: np.ndarray | None = None) -> np.ndarray:
        """The point (N, 3) halfway along the polyline from the hip centre up the spine to the joint ``top``
        (the neck joint, or what the shoulders hang from), then to the point ``past`` (N, 3) if given (a
        neck computed beyond it)."""
        path = [top]
        while path[-1] >= 0 and not {left_hip, right_hip} <= {path[-1], *self.below(path[-1])}:
            path.append(self.parents[path[-1]])
        if path[-1] < 0:
            raise InputError(source, "the neck is not above the hips in the joint tree")
        hips = (self.positions[:, left_hip] + self.positions[:, right_hip]) / 2
        spine = [self.positions[:, j] for j in path[-2::-1]] + ([] if past is None else [past])
        chain = np.stack([hips, *spine], axis=1)  # (N, K, 3)
        arc = np.concatenate([[0.0], np.cumsum(np.median(np.linalg.norm(np.diff(chain, axis=1), axis=-1), axis=0))])
        weights = [np.interp(arc[-1] / 2, arc, one) for one in np.eye(len(arc))]
        return np.einsum("k,nkd->nd", weights, chain)
