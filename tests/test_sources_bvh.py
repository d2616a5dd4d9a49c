"""The BVH reader: channel semantics, the three CMU/Bandai-Namco skeleton styles, bad files."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from naomimic.errors import InputError
from naomimic.human.skeleton import INDEX
from naomimic.sources import bvh, read_motion
from naomimic.sources.names import canonical

BOW = "bandai_namco/dataset-1_bow_normal_001.bvh"
SMALL = """HIERARCHY
ROOT Base
{
  OFFSET 1 2 3
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Arm
  {
    OFFSET 0 1 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    JOINT Slider
    {
      OFFSET 5 5 5
      CHANNELS 4 Zrotation Xposition Yposition Zposition
      End Site
      {
        OFFSET 0 0 2
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 0 0 0 0 0 0 0 0 0 1 0 0
10 20 30 90 0 0 0 90 0 0 1 0 0
"""


def test_channels_are_intrinsic_euler_angles_and_positions(tmp_path):
    path = tmp_path / "small.bvh"
    path.write_text(SMALL)
    tracks = bvh.parse(path)
    assert tracks.names == ("Base", "Arm", "Slider", "Slider End Site")
    assert tracks.parents == (-1, 0, 1, 2)
    assert np.allclose(tracks.times, [0, 1 / 30])  # 0.0333333 s is 30 Hz
    # frame 0: no rotation; the root's position channels (0) replace its OFFSET, Slider's (1 0 0) its 5 5 5
    assert np.allclose(tracks.positions[0], [[0, 0, 0], [0, 1, 0], [1, 1, 0], [1, 1, 2]])
    # frame 1: root at (10, 20, 30) turned 90 deg about z; Arm turned 90 deg about its x
    root, arm = Rotation.from_euler("z", 90, degrees=True), Rotation.from_euler("x", 90, degrees=True)
    base = np.array([10.0, 20, 30])
    arm_at = base + root.apply([0, 1, 0])
    slider_at = arm_at + (root * arm).apply([1, 0, 0])
    end_at = slider_at + (root * arm).apply([0, 0, 2])
    assert np.allclose(tracks.positions[1], [base, arm_at, slider_at, end_at])


def test_world_positions_match_bvhio(shared_mocap):
    """An independent implementation agrees, on per-joint channel orders ZXY/ZYX and 6-channel joints."""
    bvhio = pytest.importorskip("bvhio")
    for name in ("cmu/131_01.bvh", BOW):
        path = shared_mocap / name
        assert name != "cmu/131_01.bvh" or {"Zrotation Yrotation Xrotation", "Zrotation Xrotation Yrotation"} <= set(
            re.findall(r"CHANNELS 3 (\w+ \w+ \w+)", path.read_text()))
        tracks = bvh.parse(path)
        root = bvhio.readAsHierarchy(str(path))
        for frame in (0, 50, 137):
            root.loadPose(frame)
            for joint, _, _ in root.layout():
                ours = tracks.positions[frame, tracks.names.index(joint.Name)]
                assert np.allclose(joint.PositionWorld, ours, atol=1e-3)


@pytest.mark.parametrize(
    ("name", "shoulder", "elbow", "hand", "hip", "knee", "foot"),
    [
        ("cmu/CMU_13_29.bvh", "LeftArm", "LeftForeArm", "LeftHand", "LeftUpLeg", "LeftLeg", "LeftFoot"),
        ("cmu/131_01.bvh", "LeftShoulder", "LeftElbow", "LeftWrist", "LeftHip", "LeftKnee", "LeftAnkle"),
        (BOW, "UpperArm_L", "LowerArm_L", "Hand_L", "UpperLeg_L", "LowerLeg_L", "Foot_L"),
    ],
)
def test_limb_joints_of_the_three_skeleton_styles(shared_mocap, name, shoulder, elbow, hand, hip, knee, foot):
    tracks = bvh.parse(shared_mocap / name)
    body, _ = canonical(tracks.source, tracks.names, tracks.parents, tracks.positions)
    for canonical_joint, file_joint in zip(("shoulder", "elbow", "hand", "hip", "knee", "foot"),
                                           (shoulder, elbow, hand, hip, knee, foot), strict=True):
        expected = tracks.positions[:, tracks.names.index(file_joint)]
        assert np.array_equal(body[:, INDEX[f"left_{canonical_joint}"]], expected)


def test_cmu_bvh_is_in_cmu_units(shared_mocap):
    path = shared_mocap / "cmu/131_01.bvh"
    assert np.allclose(read_motion(path).positions, read_motion(path, units="cmu").positions)


@pytest.fixture(scope="module")
def bow_text(shared_mocap) -> str:
    return (shared_mocap / BOW).read_text()


def _broken(text: str, tmp_path: Path, name: str = "broken.bvh") -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8", errors="surrogateescape"))
    return path


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        (lambda text: text[: len(text) - 200], r"frame 138: \d+ values, but the joints have 132 channels \(truncated"),
        (lambda text: text[: text.rindex("\n", 0, len(text) - 2)], "frames, but the header says"),  # a frame short
        (lambda text: text[: text.index("MOTION") - 30], "truncated"),  # cut in the hierarchy
        (lambda text: text[: text.index("Frame Time")], "MOTION header"),
        (lambda text: text.replace("Frame Time:\t0.0333333", "Frame Time:\t-1"), "not positive"),
        (lambda text: re.sub(r"Frames:\t\d+", "Frames:\t0", text), "no frames"),
        (lambda text: text.replace("-0 0.0408292 93.9915", "-0 0.0408292 nan", 1), "NaN"),  # in frame 1
        (lambda text: text.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                                   "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation", 1), "channel count"),
        (lambda text: text.replace("Zrotation", "Wrotation", 1), "unknown channel"),
        (lambda text: text.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                                   "CHANNELS 5 Xposition Yposition Zposition Zrotation Xrotation", 1),
         "132 values per frame, but the joints have 131 channels"),
        (lambda text: text.replace("-0 0.0408292 93.9915", "-0 0.0408292 9x.9915", 1), "frame 1: expected 132 finite"),
        (lambda text: text.replace("-0 0.0408292 93.9915", "-0 0.0408292 93.9915 1", 1), "frame 1: 133 values"),
        (lambda text: text.replace("JOINT Spine\n    {", "JOINT Spine\n", 1), "expected {"),
        (lambda text: text.replace("OFFSET 15.7357 0 0", "OFFSET 15.7357 0", 1), "3 finite numbers"),
        (lambda text: text[:-3000] + "\udcff\udcfe garbled \x00 bytes " + text[-2900:], r"frame \d+: \d+ values"),
        (lambda text: text.replace("HIERARCHY", "HIERARCH", 1), "HIERARCHY"),
    ],
)
def test_bad_files_raise_input_error_naming_the_file(bow_text, tmp_path, change, problem):
    path = _broken(change(bow_text), tmp_path)
    with pytest.raises(InputError, match=problem) as error:
        read_motion(path, format="bvh")
    assert error.value.source == str(path)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0, 1), junk=st.binary(max_size=20), where=st.floats(0, 1))
def test_truncated_or_corrupted_files_raise_only_input_error(bow_text, tmp_path, cut, junk, where):
    data = bow_text.encode()
    at = int(where * len(data))
    for broken in (data[: int(cut * len(data))], data[:at] + junk + data[at + len(junk):]):
        path = tmp_path / "broken.bvh"
        path.write_bytes(broken)
        try:
            read_motion(path)
        except InputError as error:
            assert error.source == str(path)
