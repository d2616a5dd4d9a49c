"""What every skeleton reader must give: plausible people from the real captures in ../shared/mocap,
the joint-name rules, the registry, the overrides and `InputError` for bad input."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from naomimic.errors import InputError
from naomimic.human.skeleton import INDEX, Skeleton
from naomimic.sources import FORMATS, bvh, motion_files, read_motion
from naomimic.sources.names import canonical, side_and_part
from naomimic.sources.tracks import Options, forward_kinematics, to_skeleton
from readings import LIMB_BONES, joint, read_once

# file -> (frames, rate, how the person shows where their front is)
CLIPS = {
    "cmu/CMU_13_29.bvh": (4593, 120, "bends"),
    "cmu/131_01.bvh": (994, 120, "walks"),
    "cmu/01_01.amc": (2751, 120, "walks"),
    "bandai_namco/dataset-1_bow_normal_001.bvh": (138, 30, "bends"),
    "bandai_namco/dataset-1_kick_normal_001.bvh": (358, 30, "kicks"),
    "bandai_namco/dataset-2_wave-both-hands_normal_001.bvh": (201, 30, "reaches"),
}
LIMB_BONES = [*LIMB_BONES, ("left_hip", "right_hip")]
HEAD_CENTRE, ANKLE = 0.936, 0.039  # heights above the floor, of the stature (Winter 2009)



@pytest.fixture(params=sorted(CLIPS))
def motion(request, shared_mocap) -> tuple[str, Skeleton]:
    return request.param, read_once(shared_mocap / request.param)


def test_frames_rate_and_source(motion, shared_mocap):
    name, skeleton = motion
    frames, rate, _ = CLIPS[name]
    assert len(skeleton) == frames
    assert skeleton.rate == pytest.approx(rate, rel=1e-9)
    assert skeleton.times[0] == 0 and np.all(np.diff(skeleton.times) > 0)
    assert skeleton.source == str(shared_mocap / name)
    assert np.isfinite(skeleton.positions).all()


def test_rigid_bones_keep_their_length(motion):
    _, skeleton = motion
    for a, b in LIMB_BONES:
        length = np.linalg.norm(joint(skeleton, a) - joint(skeleton, b), axis=-1)
        assert np.ptp(length) < 1e-3, (a, b)


def test_person_is_upright_and_human_sized(motion):
    _, skeleton = motion

    def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.linalg.norm(a - b, axis=-1)

    hips = (joint(skeleton, "left_hip") + joint(skeleton, "right_hip")) / 2
    leg = np.median(distance(joint(skeleton, "left_hip"), joint(skeleton, "left_knee"))
                    + distance(joint(skeleton, "left_knee"), joint(skeleton, "left_foot")))
    trunk = np.percentile(distance(joint(skeleton, "head"), hips), 95)  # upright
    assert 1.4 < (leg + trunk) / (HEAD_CENTRE - ANKLE) < 2.0  # the stature
    z = skeleton.positions[..., 2]
    ankles = np.maximum(z[:, INDEX["left_foot"]], z[:, INDEX["right_foot"]])
    assert np.mean((z[:, INDEX["head"]] > hips[:, 2]) & (hips[:, 2] > ankles)) > 0.9
    assert np.mean(z[:, INDEX["neck"]] > z[:, INDEX["torso"]]) > 0.9


def test_feet_stand_on_the_floor(motion):
    _, skeleton = motion
    lowest_ankle = np.minimum(joint(skeleton, "left_foot")[:, 2], joint(skeleton, "right_foot")[:, 2])
    assert 0.02 < np.median(lowest_ankle) < 0.15  # ankle height above the sole
    assert np.percentile(lowest_ankle, 5) > -0.02


def test_torso_lies_between_hips_and_neck(motion):
    _, skeleton = motion
    hips = (joint(skeleton, "left_hip") + joint(skeleton, "right_hip")) / 2
    spine = joint(skeleton, "neck") - hips
    along = np.einsum("nd,nd->n", joint(skeleton, "torso") - hips, spine) / np.einsum("nd,nd->n", spine, spine)
    assert np.all((along > 0.3) & (along < 0.7))


def test_left_is_on_the_persons_left(motion):
    """(left shoulder - right shoulder) x (neck - torso) points to the front, as the motion shows."""
    name, skeleton = motion
    front = np.cross(joint(skeleton, "left_shoulder") - joint(skeleton, "right_shoulder"),
                     joint(skeleton, "neck") - joint(skeleton, "torso"))
    front[:, 2] = 0
    front /= np.linalg.norm(front, axis=-1, keepdims=True)
    hips = (joint(skeleton, "left_hip") + joint(skeleton, "right_hip")) / 2

    def forward(name: str) -> np.ndarray:
        return np.einsum("nd,nd->n", joint(skeleton, name) - hips, front)

    evidence = CLIPS[name][2]
    if evidence == "walks":
        velocity = np.gradient(hips[:, :2], axis=0) * skeleton.rate
        moving = np.linalg.norm(velocity, axis=-1) > 0.5
        assert np.mean(np.einsum("nd,nd->n", velocity[moving], front[moving, :2]) > 0) > 0.8
    elif evidence == "bends":
        assert forward("head").max() > 2 * -forward("head").min()
    elif evidence == "kicks":
        for foot in ("left_foot", "right_foot"):
            height = joint(skeleton, foot)[:, 2]
            if height.max() > 0.5:  # a kicking foot: in front at the top of its kicks
                assert forward(foot)[np.argmax(height)] > 0.3 and np.median(forward(foot)[height > 0.8]) > 0.3
    else:
        assert np.median((forward("left_hand") + forward("right_hand")) / 2) > 0.05


@pytest.mark.parametrize(
    ("name", "side", "part"),
    [
        ("LeftUpLeg", "left", "upleg"),
        ("mixamorig:LeftForeArm", "left", "forearm"),
        ("RightShoulder", "right", "shoulder"),
        ("UpperArm_L", "left", "upperarm"),
        ("LowerLeg_R", "right", "lowerleg"),
        ("lfemur", "left", "femur"),
        ("rhumerus", "right", "humerus"),
        ("LHipJoint", "left", "hipjoint"),
        ("Bip01 L Forearm", "left", "bip01forearm"),
        ("HandLeft", "left", "hand"),
        ("hand.R", "right", "hand"),
        ("LEFT_WRIST", "left", "wrist"),
        ("lowerback", None, "lowerback"),
        ("lowerneck", None, "lowerneck"),
        ("root", None, "root"),
        ("Spine1", None, "spine1"),
        ("Head", None, "head"),
    ],
)
def test_side_and_part_of_joint_names(name, side, part):
    assert side_and_part(name) == (side, part)


def _tree_positions(offsets: dict[str, tuple[str | None, tuple[float, float, float]]], frames: int = 2):
    """A still joint tree of {name: (parent, offset)}, z up, as (names, parents, positions)."""
    names = list(offsets)
    parents = [names.index(parent) if parent else -1 for parent, _ in offsets.values()]
    translations = np.tile(np.array([offset for _, offset in offsets.values()], float), (frames, 1, 1))
    return names, parents, forward_kinematics(parents, translations, [Rotation.identity(frames)] * len(names))


@pytest.mark.parametrize(
    ("clavicle", "upper_arm", "forearm"), [("Collar", "Shoulder", "Elbow"), ("Shoulder", "Arm", "ForeArm")]
)
def test_tree_rules_tell_a_clavicle_named_shoulder_from_an_upper_arm(clavicle, upper_arm, forearm):
    """3dsMax: Collar -> Shoulder (the upper arm) -> Elbow; MotionBuilder: Shoulder (a clavicle) -> Arm -> ForeArm."""
    tree = {
        "Hips": (None, (0, 0, 1.0)), "Spine": ("Hips", (0, 0, 0.2)), "Chest": ("Spine", (0, 0, 0.2)),
        "Neck": ("Chest", (0, 0, 0.15)), "Head": ("Neck", (0, 0, 0.1)), "Head End Site": ("Head", (0, 0, 0.2)),
    }
    for side, sign in (("Left", 1), ("Right", -1)):
        tree |= {
            f"{side}UpLeg": ("Hips", (sign * 0.1, 0, -0.05)), f"{side}Leg": (f"{side}UpLeg", (0, 0, -0.45)),
            f"{side}Foot": (f"{side}Leg", (0, 0, -0.42)), f"{side}Toe": (f"{side}Foot", (0.12, 0, -0.07)),
            f"{side}{clavicle}": ("Chest", (0, 0, 0.1)),
            f"{side}{upper_arm}": (f"{side}{clavicle}", (sign * 0.18, 0, 0.05)),
            f"{side}{forearm}": (f"{side}{upper_arm}", (sign * 0.3, 0, 0)),
            f"{side}Hand": (f"{side}{forearm}", (sign * 0.25, 0, 0)),
        }
    names, parents, positions = _tree_positions(tree)
    body, feet = canonical(Path("test"), names, parents, positions)
    assert np.allclose(body[:, INDEX["left_shoulder"]], positions[:, names.index(f"Left{upper_arm}")])
    assert np.allclose(body[:, INDEX["right_elbow"]], positions[:, names.index(f"Right{forearm}")])
    assert np.allclose(body[:, INDEX["head"]], [0, 0, 1.75])  # the head bone's middle
    assert np.allclose(body[:, INDEX["torso"]], [0, 0, 1.25])  # half of 0.25 + 0.2 + 0.15 above the hip centre
    assert feet.shape == (2, 4, 3)  # the ankles and the toes


def test_a_skeleton_without_hand_and_head_joints_ends_its_forearms_and_neck_in_end_sites():
    """Blender's metarig names: no hand joint (forearm.L ends in an end site), and the head is "face"."""
    tree = {
        "pelvis": (None, (0, 0, 1.0)), "spine": ("pelvis", (0, 0, 0.1)), "spine.001": ("spine", (0, 0, 0.3)),
        "neck": ("spine.001", (0, 0, 0.1)), "face": ("neck", (0, 0, 0.1)), "face End Site": ("face", (0, 0, 0.2)),
    }
    for side, sign in (("L", 1), ("R", -1)):
        tree |= {
            f"shoulder.{side}": ("spine.001", (sign * 0.02, 0, 0.05)),
            f"upper_arm.{side}": (f"shoulder.{side}", (sign * 0.16, 0, 0)),
            f"forearm.{side}": (f"upper_arm.{side}", (sign * 0.28, 0, 0)),
            f"forearm.{side} End Site": (f"forearm.{side}", (sign * 0.25, 0, 0)),
            f"thigh.{side}": ("pelvis", (sign * 0.1, 0, 0)), f"shin.{side}": (f"thigh.{side}", (0, 0, -0.45)),
            f"foot.{side}": (f"shin.{side}", (0, 0, -0.42)),
            f"foot.{side} End Site": (f"foot.{side}", (0.12, 0, -0.07)),
        }
    names, parents, positions = _tree_positions(tree)
    body, _ = canonical(Path("test"), names, parents, positions)
    at = lambda joint: positions[:, names.index(joint)]
    assert np.allclose(body[:, INDEX["left_hand"]], at("forearm.L End Site"))
    assert np.allclose(body[:, INDEX["left_elbow"]], at("forearm.L"))
    assert np.allclose(body[:, INDEX["right_shoulder"]], at("upper_arm.R"))
    assert np.allclose(body[:, INDEX["head"]], [0, 0, 1.7])  # midway along the face bone
    assert np.allclose(body[:, INDEX["left_foot"]], at("foot.L"))



def test_a_skeleton_without_a_neck_joint_takes_the_shoulders_midpoint():
    """PyMO's demo walk: Spine -> Head and Spine -> the clavicles, no neck joint."""
    tree = {"Hips": (None, (0, 0, 1.0)), "Spine": ("Hips", (0, 0, 0.2)), "Head": ("Spine", (0, 0, 0.4)),
            "Head End Site": ("Head", (0, 0, 0.2))}
    for side, sign in (("Left", 1), ("Right", -1)):
        tree |= {
            f"{side}Shoulder": ("Spine", (0, 0, 0.3)), f"{side}Arm": (f"{side}Shoulder", (sign * 0.18, 0, 0)),
            f"{side}ForeArm": (f"{side}Arm", (sign * 0.3, 0, 0)),
            f"{side}Hand": (f"{side}ForeArm", (sign * 0.25, 0, 0)),
            f"{side}UpLeg": ("Hips", (sign * 0.1, 0, 0)), f"{side}Leg": (f"{side}UpLeg", (0, 0, -0.45)),
            f"{side}Foot": (f"{side}Leg", (0, 0, -0.42)),
        }
    names, parents, positions = _tree_positions(tree)
    body, _ = canonical(Path("test"), names, parents, positions)
    assert np.allclose(body[:, INDEX["neck"]], [0, 0, 1.5])  # between LeftArm and RightArm
    assert np.allclose(body[:, INDEX["torso"]], [0, 0, 1.25])  # half of hips -> Spine -> neck
    assert np.allclose(body[:, INDEX["head"]], [0, 0, 1.7])  # the head bone's middle
    assert np.allclose(body[:, INDEX["left_shoulder"]], positions[:, names.index("LeftArm")])


# Rigs by their joint names: root, spine joints, neck, head, then per side (a function of "Left"/"Right")
# clavicle, upper arm, forearm, hand, thigh, shin, foot, toe; and other joints, {name: (parent, offset)}.
def _words(*names: str):
    return lambda side: [name.format(side=side, s=side[0], lower=side[0].lower()) for name in names]


RIGS = {
    "Daz / Second Life": ("hip", ["abdomen", "chest"], "neck", "head",
                          _words("{lower}Collar", "{lower}Shldr", "{lower}ForeArm", "{lower}Hand", "{lower}Thigh",
                                 "{lower}Shin", "{lower}Foot", "{lower}Toe")),
    "SMPL": ("pelvis", ["spine1", "spine2", "spine3"], "neck", "head",
             lambda side: [f"{side.lower()}_{part}" for part in
                           ("collar", "shoulder", "elbow", "wrist", "hip", "knee", "ankle", "foot")]),
    "Xsens MVN": ("Pelvis", ["L5", "L3", "T12", "T8"], "Neck", "Head",
                  _words("{side}Shoulder", "{side}UpperArm", "{side}ForeArm", "{side}Hand", "{side}UpperLeg",
                         "{side}LowerLeg", "{side}Foot", "{side}Toe")),
    "OptiTrack Motive": ("Skeleton:Hip", ["Skeleton:Ab", "Skeleton:Chest"], "Skeleton:Neck", "Skeleton:Head",
                         _words("Skeleton:{s}Shoulder", "Skeleton:{s}UArm", "Skeleton:{s}FArm", "Skeleton:{s}Hand",
                                "Skeleton:{s}Thigh", "Skeleton:{s}Shin", "Skeleton:{s}Foot", "Skeleton:{s}Toe")),
    "3ds Max Biped": ("Bip01 Pelvis", ["Bip01 Spine", "Bip01 Spine1"], "Bip01 Neck", "Bip01 Head",
                      _words("Bip01 {s} Clavicle", "Bip01 {s} UpperArm", "Bip01 {s} Forearm", "Bip01 {s} Hand",
                             "Bip01 {s} Thigh", "Bip01 {s} Calf", "Bip01 {s} Foot", "Bip01 {s} Toe0")),
    "MMD (English)": ("Center", ["UpperBody", "UpperBody2"], "Neck", "Head",
                      _words("Shoulder_{s}", "Arm_{s}", "Elbow_{s}", "Wrist_{s}", "Leg_{s}", "Knee_{s}", "Ankle_{s}",
                             "Toe_{s}")),
    # its ik_ targets hang from the root, nearer it than foot_l and hand_l
    "Unreal mannequin": ("pelvis", ["spine_01", "spine_02", "spine_03"], "neck_01", "head",
                         _words("clavicle_{lower}", "upperarm_{lower}", "lowerarm_{lower}", "hand_{lower}",
                                "thigh_{lower}", "calf_{lower}", "foot_{lower}", "ball_{lower}"),
                         {"ik_foot_root": ("pelvis", (0, 0, -1.0)), "ik_foot_l": ("ik_foot_root", (0.1, 0, 0.13)),
                          "ik_foot_r": ("ik_foot_root", (-0.1, 0, 0.13)), "ik_hand_root": ("pelvis", (0, 0, -1.0)),
                          "ik_hand_gun": ("ik_hand_root", (0, 0, 1.4)), "ik_hand_l": ("ik_hand_gun", (0.5, 0, 0)),
                          "ik_hand_r": ("ik_hand_gun", (-0.5, 0, 0))}),
}


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_rigs_of_other_tools_map_by_their_names(rig):
    """Each rig's upper arm, forearm and hand, thigh, shin and foot are its shoulders, elbows, hands,
    hips, knees and feet, whatever their names."""
    root, spine, neck, head, limbs, *others = RIGS[rig]
    tree = {root: (None, (0, 0, 1.0))}
    for parent, child in zip([root, *spine], spine):
        tree[child] = (parent, (0, 0, 0.15))
    tree |= {neck: (spine[-1], (0, 0, 0.1)), head: (neck, (0, 0, 0.1)), head + " End Site": (head, (0, 0, 0.2))}
    for side, sign in (("Left", 1), ("Right", -1)):
        clavicle, upper, fore, hand, thigh, shin, foot, toe = limbs(side)
        tree |= {clavicle: (spine[-1], (sign * 0.03, 0, 0.05)), upper: (clavicle, (sign * 0.15, 0, 0)),
                 fore: (upper, (sign * 0.3, 0, 0)), hand: (fore, (sign * 0.25, 0, 0)),
                 thigh: (root, (sign * 0.1, 0, 0)), shin: (thigh, (0, 0, -0.45)), foot: (shin, (0, 0, -0.42)),
                 toe: (foot, (0.12, 0, -0.07))}
    names, parents, positions = _tree_positions(tree | (others[0] if others else {}))
    body, _ = canonical(Path(rig), names, parents, positions)
    for side in ("Left", "Right"):
        _, upper, fore, hand, thigh, shin, foot, _ = limbs(side)
        for part, name in zip(("shoulder", "elbow", "hand", "hip", "knee", "foot"),
                              (upper, fore, hand, thigh, shin, foot)):
            assert np.allclose(body[:, INDEX[f"{side.lower()}_{part}"]], positions[:, names.index(name)]), name
    assert np.allclose(body[:, INDEX["neck"]], positions[:, names.index(neck)])

def test_registry_lists_readers_with_extensions_and_descriptions():
    assert {"bvh", "amc"} <= set(FORMATS)
    for name, format in FORMATS.items():
        assert format.name == name and format.extensions and format.description and callable(format.read)


def test_motion_files_finds_files_of_known_formats(shared_mocap):
    found = {file.relative_to(shared_mocap).as_posix() for file in motion_files(shared_mocap)}
    assert set(CLIPS) <= found and not any(name.endswith((".asf", ".md", ".txt")) for name in found)
    assert {name for name in found if name.endswith(".csv")} == {
        f"kinect_v2/{name}.csv" for name in ("Ges01_wavehand", "Ges03_drawlines", "Ges06_chickenwing")}  # by content


def test_format_is_detected_by_content_or_forced(shared_mocap, tmp_path):
    text = tmp_path / "motion.txt"
    text.write_bytes((shared_mocap / "bandai_namco/dataset-1_bow_normal_001.bvh").read_bytes())
    expected = read_once(shared_mocap / "bandai_namco/dataset-1_bow_normal_001.bvh").positions
    assert np.allclose(read_motion(text).positions, expected)
    assert np.allclose(read_motion(text, format="bvh").positions, expected)
    with pytest.raises(InputError, match="unknown format"):
        read_motion(text, format="fbx")
    with pytest.raises(InputError, match=re.escape(str(text))):
        read_motion(text, format="amc")


def test_units_and_up_overrides(shared_mocap):
    path = shared_mocap / "bandai_namco/dataset-1_bow_normal_001.bvh"
    auto = read_once(shared_mocap / "bandai_namco/dataset-1_bow_normal_001.bvh").positions
    assert np.allclose(read_motion(path, units="cm", up="y").positions, auto)
    assert np.allclose(read_motion(path, units="mm").positions, auto / 10)
    as_z_up = read_motion(path, up="z").positions  # taken as z-up: the person lies along -y
    assert np.allclose(as_z_up[..., 0], auto[..., 0])
    assert np.ptp(as_z_up[..., 2] + auto[..., 1]) < 1e-9  # y of the turned file is -z, up to the floor shift
    assert np.allclose(read_motion(path, rate=60).times, np.arange(138) / 60)
    for bad in ({"units": "furlong"}, {"up": "x"}, {"rate": -1.0}):
        with pytest.raises(InputError, match=re.escape(str(path))):
            read_motion(path, **bad)


def test_up_axis_and_units_are_detected(shared_mocap):
    """The same person, z up instead of y up, in mm or m instead of cm: the same skeleton."""
    tracks = bvh.parse(shared_mocap / "bandai_namco/dataset-1_kick_normal_001.bvh")
    expected = read_once(shared_mocap / "bandai_namco/dataset-1_kick_normal_001.bvh").positions
    z_up = tracks.positions @ np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]).T
    for positions, declared in ((z_up, None), (tracks.positions * 10, None), (z_up / 100, None), (z_up, 1e-4)):
        variant = dataclasses.replace(tracks, positions=positions, metres_per_unit=declared)
        assert np.allclose(to_skeleton(variant, Options()).positions, expected)  # an implausible unit is not taken


def test_other_naming_conventions_map_alike(shared_mocap, tmp_path):
    """MotionBuilder names with a namespace and side suffixes (mixamorig:Arm_L) give the same skeleton."""
    text = (shared_mocap / "cmu/CMU_13_29.bvh").read_text()
    renamed = re.sub(r"(ROOT|JOINT) (Left|Right)?(\w+)",
                     lambda m: f"{m[1]} mixamorig:{m[3]}{'_' + m[2][0] if m[2] else ''}", text)
    assert "JOINT mixamorig:ForeArm_L" in renamed
    path = tmp_path / "renamed.bvh"
    path.write_text(renamed)
    assert np.allclose(read_motion(path).positions, read_once(shared_mocap / "cmu/CMU_13_29.bvh").positions)


@pytest.fixture
def renamed(shared_mocap, tmp_path) -> tuple[Path, dict[str, str]]:
    """A Bandai-Namco clip with its joints renamed J0, J1, ... in tmp_path, and the new name of each old one."""
    text = (shared_mocap / "bandai_namco/dataset-1_bow_normal_001.bvh").read_text()
    old = re.findall(r"(?:ROOT|JOINT) (\S+)", text)
    new = {name: f"J{i}" for i, name in enumerate(old)}
    path = tmp_path / "renamed.bvh"
    path.write_text(re.sub(r"(ROOT|JOINT) (\S+)", lambda m: f"{m[1]} {new[m[2]]}", text))
    return path, new


def test_unknown_skeleton_names_the_missing_joints(renamed):
    path, _ = renamed
    with pytest.raises(InputError, match=r"left_hand.*names=") as error:
        read_motion(path)
    assert error.value.source == str(path)


@pytest.mark.parametrize("kind", ["toml", "json"])
def test_names_override_maps_an_unknown_skeleton(shared_mocap, renamed, kind):
    path, new = renamed
    mapping = {"head": new["Head"], "neck": new["Neck"], "left_hand": new["Hand_L"], "right_hand": new["Hand_R"],
               "left_foot": new["Foot_L"], "right_foot": new["Foot_R"]}
    names = path.with_name(f"names.{kind}")
    names.write_text(json.dumps(mapping) if kind == "json" else "".join(f'{k} = "{v}"\n' for k, v in mapping.items()))
    expected = read_once(shared_mocap / "bandai_namco/dataset-1_bow_normal_001.bvh")
    assert np.allclose(read_motion(path, names=names).positions, expected.positions)


def test_bad_names_files(renamed):
    path, _ = renamed
    names = path.with_name("names.toml")
    bad = (("left_hand = ", "not a TOML"), ('left_paw = "J1"', "not canonical"), ("left_hand = 3", "must map"))
    for text, problem in bad:
        names.write_text(text)
        with pytest.raises(InputError, match=problem) as error:
            read_motion(path, names=names)
        assert error.value.source == str(names)
    names.write_text('left_hand = "Nowhere"')
    with pytest.raises(InputError, match="Nowhere"):
        read_motion(path, names=names)
    with pytest.raises(InputError, match="cannot read"):
        read_motion(path, names=path.with_name("absent.toml"))


@pytest.mark.parametrize("suffix", [".bvh", ".amc", ".xyz"])
def test_missing_empty_and_folder_inputs(tmp_path, suffix):
    for path, problem in ((tmp_path / f"absent{suffix}", "cannot read"), (tmp_path, "is not a file")):
        with pytest.raises(InputError, match=problem):
            read_motion(path)
    empty = tmp_path / f"empty{suffix}"
    empty.write_bytes(b" \n")
    with pytest.raises(InputError, match="empty") as error:
        read_motion(empty)
    assert str(empty) in str(error.value)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=2000), suffix=st.sampled_from([".bvh", ".amc", ".dat"]),
       prefix=st.sampled_from([b"", b"HIERARCHY\n", b"HIERARCHY\nROOT Hips\n{\n", b":FULLY-SPECIFIED\n:DEGREES\n1\n"]))
def test_random_garbage_raises_only_input_error(tmp_path, data, suffix, prefix):
    path = tmp_path / f"garbage{suffix}"
    path.write_bytes(prefix + data)
    with pytest.raises(InputError):
        read_motion(path)
