"""Kinect v2 body tracking (KinectReader CSV and the JSON form): the real recordings in
../shared/mocap/kinect_v2 give upright, human-sized, correctly sided people; the sensor's tilt is
undone; tracking states, the JSON form and bad files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from naomimic.errors import InputError
from naomimic.human.skeleton import INDEX, Skeleton
from naomimic.pipeline import retarget
from naomimic.sources import kinect, motion_files, read_motion
from naomimic.sources.builtin import builtin_motion
from readings import LIMB_BONES, joint, read_once

CLIPS = {"Ges01_wavehand.csv": 154, "Ges03_drawlines.csv": 213, "Ges06_chickenwing.csv": 160}



@pytest.fixture(params=sorted(CLIPS))
def clip(request, shared_mocap) -> tuple[Path, Skeleton]:
    path = shared_mocap / "kinect_v2" / request.param
    return path, read_once(path)


def write_csv(path: Path, ticks: np.ndarray, positions: np.ndarray, states: np.ndarray) -> Path:
    """The KinectReader layout: ticks, 25 x (x, y, z, state), a trailing comma."""
    rows = [",".join([str(int(tick))] + [repr(float(v)) if k % 4 < 3 else str(int(v)) for k, v in
                                         enumerate(np.concatenate([p, s[:, None]], axis=1).ravel())]) + ","
            for tick, p, s in zip(ticks, positions, states)]
    path.write_text("\n".join(rows) + "\n")
    return path


def raw(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ticks, camera-space positions (N, 25, 3) and states (N, 25) of a KinectReader CSV."""
    data = np.loadtxt(path, delimiter=",", usecols=range(101), ndmin=2)
    joints = data[:, 1:].reshape(len(data), 25, 4)
    return data[:, 0], joints[..., :3], joints[..., 3].astype(int)


def test_frames_rate_and_times(clip):
    path, skeleton = clip
    assert len(skeleton) == CLIPS[path.name]
    assert 29.5 < skeleton.rate < 31.0  # ~30 Hz from the 100 ns ticks
    ticks, _, _ = raw(path)
    assert np.allclose(skeleton.times, (ticks - ticks[0]) * 1e-7)


def test_person_is_upright_human_sized_and_standing(clip):
    _, skeleton = clip
    hips = (joint(skeleton, "left_hip") + joint(skeleton, "right_hip")) / 2
    leg = np.nanmedian(np.linalg.norm(joint(skeleton, "left_hip") - joint(skeleton, "left_knee"), axis=-1)
                       + np.linalg.norm(joint(skeleton, "left_knee") - joint(skeleton, "left_foot"), axis=-1))
    trunk = np.nanmedian(np.linalg.norm(joint(skeleton, "head") - hips, axis=-1))
    assert 1.4 < (leg + trunk) / (0.936 - 0.039) < 2.0  # stature (Winter's heights of head centre, ankle)
    z = skeleton.positions[..., 2]
    ankles = np.maximum(z[:, INDEX["left_foot"]], z[:, INDEX["right_foot"]])
    assert np.mean((z[:, INDEX["head"]] > hips[:, 2]) & (hips[:, 2] > ankles)) > 0.95
    feet = z[:, [INDEX["left_foot"], INDEX["right_foot"]]]  # upper-body gestures: both feet stand
    assert 0.02 < np.nanmedian(feet) < 0.15 and np.nanmedian(np.abs(feet[:, 0] - feet[:, 1])) < 0.03


def test_bones_keep_their_length(clip):
    """Within the Kinect's depth noise: the middle half of each limb bone's lengths within 20 %."""
    _, skeleton = clip
    for a, b in LIMB_BONES:
        length = np.linalg.norm(joint(skeleton, a) - joint(skeleton, b), axis=-1)
        q25, q50, q75 = np.nanpercentile(length, [25, 50, 75])
        assert (q75 - q25) / q50 < 0.2, (a, b)


def test_the_person_faces_the_sensor_with_left_on_their_left(clip):
    """In camera space the front, (left shoulder - right shoulder) x (neck - torso), points to -Z, to
    the sensor; in the skeleton it is horizontal and still points to the sensor (at x = y = 0)."""
    path, skeleton = clip
    _, camera, _ = raw(path)
    names = kinect.JOINTS
    front = np.cross(camera[:, names.index("ShoulderLeft")] - camera[:, names.index("ShoulderRight")],
                     camera[:, names.index("SpineShoulder")] - camera[:, names.index("SpineMid")])
    assert np.median(-front[:, 2] / np.linalg.norm(front, axis=-1)) > 0.9
    front = np.cross(joint(skeleton, "left_shoulder") - joint(skeleton, "right_shoulder"),
                     joint(skeleton, "neck") - joint(skeleton, "torso"))
    front /= np.linalg.norm(front, axis=-1, keepdims=True)
    hips = (joint(skeleton, "left_hip") + joint(skeleton, "right_hip")) / 2
    to_sensor = -hips[:, :2] / np.linalg.norm(hips[:, :2], axis=-1, keepdims=True)
    assert np.nanmedian(np.abs(front[:, 2])) < 0.15
    assert np.nanmedian(np.einsum("nd,nd->n", front[:, :2], to_sensor)) > 0.9


def test_a_tilted_sensor_gives_the_same_person(clip, tmp_path):
    """The same recording from a sensor pitched down 20 deg and rolled 8 deg: the same heights (to
    2 mm: the medians of unit vectors, per coordinate, turn nearly but not exactly with the data)."""
    path, skeleton = clip
    ticks, camera, states = raw(path)
    tilt = Rotation.from_euler("xz", [20, 8], degrees=True)
    tilted = read_motion(write_csv(tmp_path / "tilted.csv", ticks, tilt.apply(camera.reshape(-1, 3))
                                   .reshape(camera.shape), states))
    assert np.allclose(tilted.positions[..., 2], skeleton.positions[..., 2], atol=2e-3, equal_nan=True)
    level = read_motion(path, up="y")  # the sensor's own Y as up: this sensor was nearly level
    assert np.nanmax(np.abs(level.positions[..., 2] - skeleton.positions[..., 2])) < 0.1


def test_the_up_estimate_finds_a_known_floor(tmp_path):
    """A person of known pose (the built-in motion, z up, floor at 0; it bows and squats) seen by a
    sensor 1 m up, 2.5 m away, pitched down 15 deg and rolled 5 deg: the heights come back within 3 cm."""
    person = builtin_motion(30.0)
    joints = {name: person.positions[:, INDEX[canonical]] for name, canonical in (
        ("Head", "head"), ("SpineShoulder", "neck"), ("SpineMid", "torso"), ("Neck", "neck"),
        *[(f"{part}{side.title()}", f"{side}_{canonical}") for side in ("left", "right") for part, canonical in (
            ("Shoulder", "shoulder"), ("Elbow", "elbow"), ("Wrist", "hand"), ("Hand", "hand"), ("HandTip", "hand"),
            ("Thumb", "hand"), ("Hip", "hip"), ("Knee", "knee"), ("Ankle", "foot"))])}
    joints["SpineBase"] = (joints["HipLeft"] + joints["HipRight"]) / 2
    front = np.cross(joints["ShoulderLeft"][0] - joints["ShoulderRight"][0], [0, 0, 1.0])
    front /= np.linalg.norm(front)
    for side in ("Left", "Right"):  # the foot point: on the floor, 10 cm in front of the ankle
        joints[f"Foot{side}"] = joints[f"Ankle{side}"] * (1, 1, 0) + 0.1 * front
    world = np.stack([joints[name] for name in kinect.JOINTS], axis=1)
    sensor = world[0, 0] * (1, 1, 0) + 2.5 * front + (0, 0, 1.0)
    # camera axes in the world: X = the person's left seen from the sensor, Y up, Z towards the person
    level = np.array([np.cross([0, 0, 1.0], -front), [0, 0, 1.0], -front])
    axes = Rotation.from_euler("xz", [15, 5], degrees=True).as_matrix().T @ level
    camera = (world - sensor) @ axes.T
    ticks = 333_333 * np.arange(len(person))
    path = write_csv(tmp_path / "known.csv", ticks, camera, np.full(camera.shape[:2], 2))
    seen = read_motion(path)
    assert np.allclose(seen.times, person.times, atol=1e-6)
    heights = seen.positions[..., 2] - person.positions[..., 2]
    assert np.max(np.abs(heights - np.median(heights))) < 0.03  # level to 3 cm over 2 m
    assert abs(np.median(heights)) < 0.03  # floor at the feet


def test_tracking_states_and_the_json_form(shared_mocap, tmp_path):
    """Not tracked -> missing; inferred -> kept. The JSON form (any joint order, a subset) reads alike."""
    path = shared_mocap / "kinect_v2" / "Ges01_wavehand.csv"
    ticks, camera, states = raw(path)
    states[40:45, kinect.JOINTS.index("ElbowRight")] = 0
    states[60:65, kinect.JOINTS.index("ElbowLeft")] = 1
    skeleton = read_motion(write_csv(tmp_path / "states.csv", ticks, camera, states))
    assert np.isnan(joint(skeleton, "right_elbow")[40:45]).all()
    assert np.isfinite(joint(skeleton, "left_elbow")[60:65]).all()
    order = [name for name in reversed(kinect.JOINTS) if not name.startswith(("HandTip", "Thumb"))]
    columns = [kinect.JOINTS.index(name) for name in order]
    document = {"joints": order, "frames": [
        {"time": (tick - ticks[0]) * 1e-7, "positions": p[columns].tolist(), "states": s[columns].tolist()}
        for tick, p, s in zip(ticks, camera, states)]}
    (tmp_path / "states.json").write_text(json.dumps(document))
    from_json = read_motion(tmp_path / "states.json")
    assert np.allclose(from_json.positions, skeleton.positions, equal_nan=True)
    assert np.allclose(from_json.times, skeleton.times)
    for frame in document["frames"]:
        del frame["states"]
    (tmp_path / "tracked.json").write_text(json.dumps(document))
    assert np.isfinite(joint(read_motion(tmp_path / "tracked.json"), "right_elbow")).all()


AZURE_ONLY = ("SPINE_CHEST", "CLAVICLE_LEFT", "CLAVICLE_RIGHT", "NOSE", "EYE_LEFT", "EAR_LEFT", "EYE_RIGHT",
              "EAR_RIGHT")


def test_azure_kinect_json_reads_as_the_same_motion(shared_mocap, tmp_path):
    """A Kinect v2 clip written as the Azure Kinect offline_processor writes its JSON (32 joints, mm, x right
    and y down, a second body in some frames, the joints v2 lacks placed by its head and chest) reads to
    the same skeleton; a frame without the person leaves it missing."""
    path = shared_mocap / "kinect_v2" / "Ges01_wavehand.csv"
    ticks, camera, _ = raw(path)
    azure = {name: camera[:, kinect.JOINTS.index(v2)] for name, v2 in kinect.AZURE.items()}
    azure |= {name: camera[:, kinect.JOINTS.index("Head" if name.startswith(("NOSE", "E")) else "SpineShoulder")]
              for name in AZURE_ONLY}
    names = list(reversed(azure))
    joints = np.stack([azure[name] for name in names], axis=1) * [-1000, -1000, 1000]

    def body(body_id: int, points: np.ndarray) -> dict:
        return {"body_id": body_id, "joint_orientations": [[1, 0, 0, 0]] * len(names),
                "joint_positions": points.tolist()}

    frames = [{"frame_id": n, "timestamp_usec": int(tick // 10), "num_bodies": 1 + (n % 10 == 0),
               "bodies": [body(7, p)] + [body(8, p + 900)] * (n % 10 == 0)}
              for n, (tick, p) in enumerate(zip(ticks, joints))]
    document = {"bone_list": [["SPINE_CHEST", "SPINE_NAVEL"]], "frames": frames, "joint_names": names,
                "k4abt_sdk_version": "1.1.2", "source_file": "take.mkv"}
    (tmp_path / "take.json").write_text(json.dumps(document, indent=4))
    skeleton, expected = read_motion(tmp_path / "take.json", clean=False), read_motion(path, clean=False)
    assert np.allclose(skeleton.positions, expected.positions, atol=1e-6)
    assert np.allclose(skeleton.times, expected.times, atol=1e-6)
    frames[20]["bodies"] = frames[20]["bodies"][1:]
    (tmp_path / "gap.json").write_text(json.dumps(document))
    assert np.isnan(read_motion(tmp_path / "gap.json", clean=False).positions[20]).all()
    del document["joint_names"][0]
    (tmp_path / "short.json").write_text(json.dumps(document))
    with pytest.raises(InputError, match="short.json: frame 0: 32 joint positions for 31 joint_names"):
        read_motion(tmp_path / "short.json")


def test_detected_and_listed_by_content_or_kinect_extension(shared_mocap, tmp_path):
    data = (shared_mocap / "kinect_v2" / "Ges03_drawlines.csv").read_bytes()
    (tmp_path / "take.txt").write_bytes(data)
    (tmp_path / "take.kinect.csv").write_bytes(data)
    (tmp_path / "trajectory.csv").write_text("time,LHipYawPitch\n0,0\n")
    expected = read_once(shared_mocap / "kinect_v2" / "Ges03_drawlines.csv").positions
    assert np.allclose(read_motion(tmp_path / "take.txt").positions, expected, equal_nan=True)
    assert motion_files(tmp_path) == [tmp_path / "take.kinect.csv", tmp_path / "take.txt"]  # not the angles


def test_names_file_overrides_a_joint(shared_mocap, tmp_path):
    names = tmp_path / "names.toml"
    names.write_text('neck = "Neck"\nleft_hand = "HandLeft"\n')
    path = shared_mocap / "kinect_v2" / "Ges01_wavehand.csv"
    _, camera, _ = raw(path)
    skeleton, default = read_motion(path, names=names, clean=False), read_motion(path, clean=False)
    rise = joint(skeleton, "neck")[:, 2] - joint(default, "neck")[:, 2]  # Neck sits above SpineShoulder
    assert np.allclose(rise, camera[:, 2, 1] - camera[:, 20, 1], atol=0.02)
    assert not np.allclose(joint(skeleton, "left_hand"), joint(default, "left_hand"))


@pytest.mark.parametrize("content", [
    "89810293609,1,2,3\n",
    "89810293609," + "0.1,0.2,2.5,3," * 25 + "\n",  # state 3
    "89810293609," + "0.1,x,2.5,2," * 25 + "\n",
    '{"frames": [{"time": 0, "positions": [[0, 0]]}]}',
    '{"joints": ["Spine"], "frames": [{"time": 0, "positions": [[0, 0, 0]]}]}',
    '{"frames": [], "positions": 1}',
    '{"frames": "positions"}',
    "89810293609," + "0,0,0,0," * 25 + "\n",  # nothing tracked
])
def test_bad_files_raise_input_error(tmp_path, content):
    path = tmp_path / "bad.kinect.csv"
    path.write_text(content)
    with pytest.raises(InputError, match="bad.kinect.csv"):
        read_motion(path, format="kinect")


def test_every_clip_retargets_without_nan(clip):
    _, skeleton = clip
    assert not np.isnan(retarget(skeleton).q).any()
