"""TRC keypoint files: the Pose2Sim recordings in ../shared/mocap/pose2sim give upright, human-sized,
correctly sided people at 60 Hz; units, up axis, names, gaps and bad files."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from naomimic.errors import InputError
from naomimic.human.skeleton import INDEX, Skeleton
from naomimic.pipeline import retarget
from naomimic.sources import c3d, read_motion, trc
from readings import LIMB_BONES, joint, read_once, write_trc

BALANCING = "pose2sim/S00_P00_T01_BalancingTrial_0-100.trc"
STATIC = "pose2sim/S00_P00_T00_StaticTrial_0-12_filt_butterworth.trc"
CLIPS = {BALANCING: 100, STATIC: 12}



@pytest.fixture(params=sorted(CLIPS))
def clip(request, shared_mocap) -> tuple[str, Skeleton]:
    return request.param, read_once(shared_mocap / request.param)


def parse(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Labels, frame numbers and positions (N, M, 3) of a TRC file, as the test reads it."""
    lines = path.read_text().splitlines()
    labels = [label for label in lines[3].split("\t")[2:] if label]
    data = np.array([[float(v) if v else np.nan for v in line.split("\t")] for line in lines[5:] if line.strip()])
    return labels, data[:, 0], data[:, 2:].reshape(len(data), len(labels), 3)


def test_frames_rate_and_times(clip):
    name, skeleton = clip
    assert len(skeleton) == CLIPS[name]
    assert skeleton.rate == pytest.approx(60.0, rel=1e-9)
    assert skeleton.times[0] == 0 and np.all(np.diff(skeleton.times) > 0)


def test_person_is_upright_human_sized_and_on_the_floor(clip):
    name, skeleton = clip
    hips = (joint(skeleton, "left_hip") + joint(skeleton, "right_hip")) / 2
    leg = np.nanmedian(np.linalg.norm(joint(skeleton, "left_hip") - joint(skeleton, "left_knee"), axis=-1)
                       + np.linalg.norm(joint(skeleton, "left_knee") - joint(skeleton, "left_foot"), axis=-1))
    trunk = np.nanmedian(np.linalg.norm(joint(skeleton, "head") - hips, axis=-1))
    assert 1.4 < (leg + trunk) / (0.936 - 0.039) < 2.0
    z = skeleton.positions[..., 2]
    ankles = np.maximum(z[:, INDEX["left_foot"]], z[:, INDEX["right_foot"]])
    assert np.mean((z[:, INDEX["head"]] > hips[:, 2]) & (hips[:, 2] > ankles)) > 0.95
    assert np.mean(z[:, INDEX["neck"]] > z[:, INDEX["torso"]]) > 0.95
    feet = z[:, [INDEX["left_foot"], INDEX["right_foot"]]]
    lowest = np.nanmin(feet, axis=1)
    assert 0.02 < np.median(lowest) < 0.15  # the ankle above the sole of the foot that stands
    if name == STATIC:
        assert np.all(np.abs(feet[:, 0] - feet[:, 1]) < 0.03)  # both feet stand


def test_keypoint_bones_keep_their_length(clip):
    """Triangulated markerless keypoints: the middle half of each limb bone's lengths within 20 %."""
    _, skeleton = clip
    for a, b in LIMB_BONES:
        length = np.linalg.norm(joint(skeleton, a) - joint(skeleton, b), axis=-1)
        q25, q50, q75 = np.nanpercentile(length, [25, 50, 75])
        assert (q75 - q25) / q50 < 0.2, (a, b)


def test_left_is_on_the_persons_left(clip, shared_mocap):
    """(left shoulder - right shoulder) x (neck - torso) points where the feet point (ankle -> big toe)."""
    name, skeleton = clip
    front = np.cross(joint(skeleton, "left_shoulder") - joint(skeleton, "right_shoulder"),
                     joint(skeleton, "neck") - joint(skeleton, "torso"))[:, :2]
    labels, _, _ = parse(shared_mocap / name)
    raw = read_motion(shared_mocap / name, clean=False)
    # the raw toes, turned like the skeleton: y up -> z up is (x, y, z) -> (x, -z, y); the floor shift cancels
    _, _, positions = parse(shared_mocap / name)
    toes = positions[:, [labels.index("LBigToe"), labels.index("RBigToe")]] @ np.array(
        [[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]).T
    ankles = raw.positions[:, [INDEX["left_foot"], INDEX["right_foot"]]]
    feet = (toes - ankles)[..., :2].mean(axis=1)
    cos = np.einsum("nd,nd->n", front, feet) / np.linalg.norm(front, axis=-1) / np.linalg.norm(feet, axis=-1)
    assert np.median(cos) > 0.7


def test_units_and_up_axis(shared_mocap, tmp_path):
    """The same keypoints in mm, in m but labelled mm, and z up instead of y up: the same skeleton."""
    path = shared_mocap / BALANCING
    expected = read_once(path).positions
    labels, frames, positions = parse(path)
    millimetres = write_trc(tmp_path / "mm.trc", labels, frames, positions * 1000, units="mm")
    assert np.allclose(read_motion(millimetres).positions, expected, equal_nan=True)
    mislabelled = write_trc(tmp_path / "mislabelled.trc", labels, frames, positions, units="mm")
    assert np.allclose(read_motion(mislabelled).positions, expected, equal_nan=True)
    z_up = write_trc(tmp_path / "z_up.trc", labels, frames, positions @ np.array([[1.0, 0, 0], [0, 0, -1],
                                                                                    [0, 1, 0]]).T)
    assert np.allclose(read_motion(z_up).positions, expected, equal_nan=True)
    lying = read_motion(z_up, up="y", clean=False).positions  # told y: the person lies along -y
    assert np.nanmedian(lying[:, INDEX["head"], 1] - lying[:, INDEX["left_foot"], 1]) < -1.0
    y_down = write_trc(tmp_path / "y_down.trc", labels, frames, positions * [1, -1, -1])  # a camera's axes
    assert np.allclose(read_motion(y_down).positions, expected, equal_nan=True)
    assert np.allclose(read_motion(y_down, up="-y").positions, expected, equal_nan=True)
    assert np.allclose(read_motion(path, rate=30).times, np.arange(100) / 30)


def test_rows_ending_in_a_tab(shared_mocap, tmp_path):
    """OpenSim's example files (opensim-models' subject01_walk1.trc) end every row with a tab."""
    path = shared_mocap / BALANCING
    tabbed = tmp_path / "tabbed.trc"
    tabbed.write_text("".join(line + "\t" * (k >= 5) + "\n" for k, line in enumerate(path.read_text().splitlines())))
    assert np.allclose(read_motion(tabbed).positions, read_once(path).positions, equal_nan=True)


def test_rows_separated_by_spaces(shared_mocap, tmp_path):
    path = shared_mocap / STATIC  # every marker seen: nothing to keep blank
    spaced = tmp_path / "spaced.trc"
    lines = path.read_text().splitlines()
    spaced.write_text("\n".join(lines[:5] + [line.replace("\t", " ") for line in lines[5:]]) + "\n")
    assert np.allclose(read_motion(spaced).positions, read_once(path).positions, equal_nan=True)


def test_a_marker_set_follows_the_c3d_rules(shared_mocap, tmp_path):
    """The treadmill C3D's Plug-in Gait markers written as a TRC (mm, z up, no head markers): the same
    skeleton as from the C3D."""
    path = shared_mocap / "c3d/treadmill_events.c3d"
    _, markers = c3d.load(path)
    labels = list(markers)
    positions = 1000 * np.stack([markers[label] for label in labels], axis=1)
    converted = write_trc(tmp_path / "markers.trc", labels, np.arange(1, len(positions) + 1), positions, 100.0, "mm")
    assert np.allclose(read_motion(converted).positions, read_motion(path).positions, equal_nan=True)


def test_renamed_keypoints_need_a_names_file(shared_mocap, tmp_path):
    path = shared_mocap / STATIC
    text = path.read_text()
    labels, _, _ = parse(path)
    renamed = tmp_path / "renamed.trc"
    rows = text.splitlines()
    rows[3] = re.sub(r"[A-Za-z]+", lambda m: f"K{labels.index(m[0])}" if m[0] in labels else m[0], rows[3])
    renamed.write_text("\n".join(rows) + "\n")
    with pytest.raises(InputError, match="no point found for .*left_hand.*names file"):
        read_motion(renamed)
    mapping = {"left_shoulder": "LShoulder", "left_elbow": "LElbow", "left_hand": "LWrist", "left_hip": "LHip",
               "left_knee": "LKnee", "left_foot": "LAnkle", "neck": "Neck", "head": "Nose"}
    mapping |= {key.replace("left", "right"): "R" + value[1:] for key, value in mapping.items()
                if key.startswith("left")}
    names = tmp_path / "names.toml"
    names.write_text("".join(f'{key} = "K{labels.index(value)}"\n' for key, value in mapping.items()))
    skeleton, expected = read_motion(renamed, names=names), read_once(path)
    others = [i for name, i in INDEX.items() if name != "head"]  # the head is the nose now
    shift = skeleton.positions[:, others] - expected.positions[:, others]
    assert np.allclose(shift[..., :2], 0) and np.ptp(shift[..., 2]) < 1e-9  # the floor: no toes among K0...
    names.write_text('left_hand = "nowhere"\n')
    with pytest.raises(InputError, match="no point 'nowhere'"):
        read_motion(path, names=names)


def test_missing_keypoints_are_nan_and_retarget(shared_mocap, tmp_path):
    path = shared_mocap / BALANCING
    labels, frames, positions = parse(path)
    positions[30:40, labels.index("RWrist")] = np.nan  # blank fields
    gappy = write_trc(tmp_path / "gappy.trc", labels, frames, positions)
    short = gappy.read_text().splitlines()
    short[5] = "\t".join(short[5].split("\t")[:-6])  # the first row ends early: LElbow, LWrist missing
    gappy.write_text("\n".join(short) + "\n")
    skeleton = read_motion(gappy)
    assert np.isnan(joint(skeleton, "right_hand")[30:40]).all() and np.isnan(joint(skeleton, "left_hand")[0]).all()
    expected = read_once(path)
    assert np.array_equal(np.isnan(joint(skeleton, "right_hand")[40:]), np.isnan(joint(expected, "right_hand")[40:]))
    assert not np.isnan(retarget(skeleton).q).any()


def test_other_keypoint_sets_follow_the_name_rules():
    """MediaPipe BlazePose names: no neck or head keypoint (shoulders' and ears' midpoints)."""
    labels = ["nose", "left_ear", "right_ear", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
              "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
              "right_ankle", "left_heel", "right_heel", "left_foot_index", "right_foot_index"]
    positions = np.random.default_rng(1).normal(size=(3, len(labels), 3))
    track = {label: positions[:, k] for k, label in enumerate(labels)}
    body, feet = trc.keypoints(Path("mediapipe"), labels, positions)
    assert np.allclose(body[:, INDEX["neck"]], (track["left_shoulder"] + track["right_shoulder"]) / 2)
    assert np.allclose(body[:, INDEX["head"]], (track["left_ear"] + track["right_ear"]) / 2)
    assert np.allclose(body[:, INDEX["left_hand"]], track["left_wrist"])
    assert np.allclose(body[:, INDEX["right_foot"]], track["right_ankle"])
    hips = (track["left_hip"] + track["right_hip"]) / 2
    assert np.allclose(body[:, INDEX["torso"]], (hips + body[:, INDEX["neck"]]) / 2)
    assert feet.shape == (3, 6, 3)  # the ankles, heels and foot tips


@pytest.mark.parametrize(("change", "message"), [
    (lambda rows: rows[:-3], "97 frames, but the header says 100"),
    (lambda rows: rows[:5] + [rows[5].replace("\t0.", "\tx", 1)] + rows[6:], "line 6: a field is not a number"),
    (lambda rows: rows[:5] + [rows[5] + "\t1.0\t2.0"] + rows[6:], "more than the 65 of the header"),
    (lambda rows: rows[:-1] + ["\t".join(rows[-1].split("\t")[:30])],
     "line 105: 30 fields: the last marker is cut short"),
    (lambda rows: rows[:3], "not a TRC file"),
    (lambda rows: rows[:3] + ["Frame#\tTime"] + rows[4:], "no marker names"),
    (lambda rows: rows[:5], "no frames"),
])
def test_bad_files_raise_input_error(shared_mocap, tmp_path, change, message):
    rows = (shared_mocap / BALANCING).read_text().splitlines()
    bad = tmp_path / "bad.trc"
    bad.write_text("\n".join(change(rows)) + "\n")
    with pytest.raises(InputError, match=re.escape(message)):
        read_motion(bad)


def test_rate_missing_from_the_header(shared_mocap, tmp_path):
    rows = (shared_mocap / STATIC).read_text().splitlines()
    rows[1], rows[2] = "NumFrames\tNumMarkers\tUnits", "12\t21\tm"
    path = tmp_path / "norate.trc"
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(InputError, match=re.escape("give rate= (--input-rate)")):
        read_motion(path)
    assert read_motion(path, rate=60).rate == pytest.approx(60)


def test_every_clip_retargets_without_nan(clip):
    _, skeleton = clip
    assert not np.isnan(retarget(skeleton).q).any()
