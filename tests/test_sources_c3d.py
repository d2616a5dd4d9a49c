"""C3D marker files: the Vicon treadmill walk in ../shared/mocap/c3d drives the legs at 100 Hz and
leaves the arms missing; the joint-centre rules reproduce Plug-in Gait's own centres; a full-body
Plug-in Gait-style marker set written here gives back the skeleton it was made from; bad files."""

from __future__ import annotations

import io
import re
import warnings
from pathlib import Path

import c3d as c3d_library
import numpy as np
import pytest

from naomimic.errors import InputError
from naomimic.human.skeleton import INDEX, JOINTS, Skeleton
from naomimic.pipeline import retarget
from naomimic.sources import c3d, read_motion
from naomimic.sources.markers import joint_centres, key
from naomimic.sources.builtin import builtin_motion
from readings import joint, read_once

TREADMILL = "c3d/treadmill_events.c3d"
LEGS = [f"{side}_{part}" for side in ("left", "right") for part in ("hip", "knee", "foot")]
ARMS = [f"{side}_{part}" for side in ("left", "right") for part in ("elbow", "hand")]
MODELLED = ("FEP", "FEO", "TIO", "FEA", "FEL", "TIA", "TIL", "TIP", "PELO", "PELA", "PELL", "PELP")



@pytest.fixture
def treadmill(shared_mocap) -> tuple[Path, Skeleton]:
    path = shared_mocap / TREADMILL
    return path, read_once(path)


def test_frames_rate_and_missing_arms(treadmill):
    _, skeleton = treadmill
    assert len(skeleton) == 1206 and skeleton.rate == pytest.approx(100.0, rel=1e-9)
    assert np.isfinite(skeleton.positions[:, [INDEX[name] for name in LEGS + ["neck", "torso"]]]).all()
    assert np.isnan(skeleton.positions[:, [INDEX[name] for name in ARMS + ["head"]]]).all()
    assert np.isfinite(skeleton.positions[:, [INDEX["left_shoulder"], INDEX["right_shoulder"]]]).all()


def test_legs_are_upright_rigid_and_human_sized(treadmill):
    path, skeleton = treadmill
    z = skeleton.positions[..., 2]
    for side in ("left", "right"):
        hip, knee, foot = (INDEX[f"{side}_{part}"] for part in ("hip", "knee", "foot"))
        assert np.all((z[:, INDEX["neck"]] > z[:, hip]) & (z[:, hip] > z[:, knee]) & (z[:, knee] > z[:, foot]))
        for a, b in ((hip, knee), (knee, foot)):  # Plug-in Gait's centres: the thigh rigid, the shin nearly
            length = np.linalg.norm(skeleton.positions[:, a] - skeleton.positions[:, b], axis=-1)
            q25, q50, q75 = np.percentile(length, [25, 50, 75])
            assert (q75 - q25) / q50 < 0.05 and np.ptp(length) / q50 < 0.1
    leg = np.median(np.linalg.norm(joint(skeleton, "left_hip") - joint(skeleton, "left_knee"), axis=-1)
                    + np.linalg.norm(joint(skeleton, "left_knee") - joint(skeleton, "left_foot"), axis=-1))
    stature = leg / (0.530 - 0.039)  # Winter: hip and ankle heights of the stature
    reader, _ = c3d.load(path)
    assert 1.4 < stature < 2.0 and stature == pytest.approx(reader.get("PROCESSING:Height").float_value / 1000,
                                                            rel=0.1)
    lowest = np.minimum(z[:, INDEX["left_foot"]], z[:, INDEX["right_foot"]])
    assert 0.02 < np.median(lowest) < 0.15 and np.percentile(lowest, 5) > -0.01  # a foot stands at all times


def test_left_is_on_the_persons_left(treadmill):
    """(left shoulder - right shoulder) x (neck - torso) points where the feet do (ankle -> toe marker)."""
    path, skeleton = treadmill
    front = np.cross(joint(skeleton, "left_shoulder") - joint(skeleton, "right_shoulder"),
                     joint(skeleton, "neck") - joint(skeleton, "torso"))[:, :2]
    _, markers = c3d.load(path)
    feet = (markers["LTOE"] + markers["RTOE"] - markers["LANK"] - markers["RANK"])[:, :2]  # lab z up: xy horizontal
    cos = np.einsum("nd,nd->n", front, feet) / np.linalg.norm(front, axis=-1) / np.linalg.norm(feet, axis=-1)
    assert np.median(cos) > 0.9


def _without_leg_lengths(measure):
    return lambda name: None if name.endswith("LegLength") else measure(name)


def test_joint_centre_rules_reproduce_plug_in_gait(treadmill):
    """Without the file's modelled centres: Davis's hips within 5 mm of Plug-in Gait's, Bell's within
    5 cm; the medial-marker midpoints within 5 cm (a different definition); the chord function with
    the thigh and tibia wands within 1 mm."""
    path, _ = treadmill
    reader, markers = c3d.load(path)
    plain = {label: track for label, track in markers.items() if not label.endswith(MODELLED)}
    modelled = {f"{side}_{part}": markers[f"{side[0].upper()}{suffix}"]
                for side in ("left", "right") for part, suffix in (("hip", "FEP"), ("knee", "FEO"), ("foot", "TIO"))}

    def error(body: np.ndarray, name: str) -> float:
        return float(np.max(np.linalg.norm(body[:, INDEX[name]] - modelled[name], axis=-1)))

    measure = c3d.measurements(reader)
    davis, _ = joint_centres(path, plain, measure, {})
    bell, _ = joint_centres(path, plain, _without_leg_lengths(measure), {})
    lateral_only = {label: track for label, track in markers.items()  # Plug-in Gait's hips, no medial markers
                    if not label.endswith(("FEO", "TIO")) and label not in ("LMEK", "RMEK", "LMM", "RMM")}
    chord, _ = joint_centres(path, lateral_only, measure, {})
    for side in ("left", "right"):
        assert error(davis, f"{side}_hip") < 0.005 and error(bell, f"{side}_hip") < 0.05
        assert error(davis, f"{side}_knee") < 0.05 and error(davis, f"{side}_foot") < 0.05
        assert error(chord, f"{side}_knee") < 0.001 and error(chord, f"{side}_foot") < 0.001


# The treadmill's markers (and a sacrum between its PSIS markers) under two other labs' names.
CONVENTIONS = {
    "IOR / CAST (Qualisys, Visual3D)": {f"{s}{ours}": f"{s}_{theirs}" for s in "LR" for ours, theirs in (
        ("ASIS", "IAS"), ("PSIS", "IPS"), ("LEK", "FLE"), ("MEK", "FME"), ("LM", "FAL"), ("MM", "TAM"),
        ("HEE", "FCC"), ("MT2", "FM2"), ("MT5", "FM5"))} | {"C7": "CV7", "JN": "SJN"},
    "Helen Hayes (Motion Analysis)": {f"{s}{ours}": f"{s}.{theirs}" for s in "LR" for ours, theirs in (
        ("ASI", "ASIS"), ("KNE", "Knee"), ("ANK", "Ankle"), ("THI", "Thigh"), ("TIB", "Shank"), ("HEE", "Heel"),
        ("TOE", "Toe"))} | {"SACR": "V.Sacral", "C7": "C7", "CLAV": "CLAV"},
}


@pytest.mark.parametrize("convention", sorted(CONVENTIONS))
def test_other_labs_marker_names_map_alike(treadmill, convention):
    """The same markers under another lab's names give the same joints (without the file's modelled
    centres: the hips by Bell, the knees and ankles from their markers, by midpoint or chord)."""
    path, _ = treadmill
    _, markers = c3d.load(path)
    markers = markers | {"SACR": (markers["LPSI"] + markers["RPSI"]) / 2}
    names = CONVENTIONS[convention]
    ours = {label: markers[label] for label in names}
    renamed = {key(theirs): markers[label] for label, theirs in names.items()}
    expected, _ = joint_centres(path, ours, lambda name: None, {})
    got, _ = joint_centres(path, renamed, lambda name: None, {})
    assert np.isfinite(expected[:, [INDEX["left_hip"], INDEX["left_knee"], INDEX["right_foot"], INDEX["neck"]]]).all()
    assert np.allclose(got, expected, equal_nan=True)


def test_overrides(treadmill, tmp_path):
    path, skeleton = treadmill
    names = tmp_path / "names.toml"
    names.write_text('left_knee = "LLEK"\n')
    _, markers = c3d.load(path)
    moved = read_motion(path, names=names, clean=False)
    shift = joint(moved, "left_knee") - markers["LLEK"]
    assert np.allclose(shift[:, :2], 0) and np.ptp(shift[:, 2]) < 1e-9  # the marker itself, less the floor
    centimetres = read_motion(path, units="cm", clean=False)  # a 17 m giant: the cleanup would reject it all
    assert np.allclose(centimetres.positions, 10 * read_motion(path, clean=False).positions, equal_nan=True)
    assert read_motion(path, rate=50).rate == pytest.approx(50)
    names.write_text('left_knee = "nowhere"\n')
    with pytest.raises(InputError, match="no point 'nowhere'"):
        read_motion(path, names=names)


def test_legs_only_retargets_with_the_arms_at_ease(treadmill):
    _, skeleton = treadmill
    trajectory = retarget(skeleton)
    assert not np.isnan(trajectory.q).any()
    names = list(trajectory.joint_names)
    arms = [names.index(s + j) for s in "LR" for j in ("ShoulderPitch", "ShoulderRoll", "ElbowRoll")]  # not ElbowYaw:
    # ill-defined on the nearly straight arms of a standing person
    legs = [names.index(s + j) for s in "LR" for j in ("HipPitch", "KneePitch")]
    pitch = [names.index(s + "ShoulderPitch") for s in "LR"]
    assert np.ptp(trajectory.q[:, arms], axis=0).max() < 0.2  # the arms never seen stand at ease (the trunk sways)
    assert np.all(trajectory.q[:, pitch] > 1.2)  # by the sides (ShoulderPitch 0 points them forward)
    assert np.ptp(trajectory.q[:, legs], axis=0).min() > 0.2  # the legs walk


def write_c3d(path: Path, labels: list[str], points: np.ndarray, rate: float = 100.0) -> Path:
    """A C3D file of points (N, M, 3) in mm, z up."""
    writer = c3d_library.Writer(point_rate=rate, point_units="mm  ")
    writer.set_point_labels(labels)
    writer.set_screen_axis(X="+X", Y="+Z")
    residual = np.where(np.isnan(points).any(axis=-1, keepdims=True), -1.0, 0.0)
    frames = np.concatenate([np.nan_to_num(points), residual, np.zeros_like(residual)], axis=-1)
    writer.add_frames([(frame.astype(np.float32), np.zeros((0, 0), np.float32)) for frame in frames])
    with path.open("wb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "No analog data found"
        writer.write(handle)
    return path


def plug_in_gait(person: Skeleton, wands: bool = False) -> tuple[list[str], np.ndarray]:
    """Plug-in Gait-style markers (mm) placed about a skeleton's joints so that the rules of `c3d`
    give the joints back: pelvis markers that Bell's regression maps to its hips, medial/lateral
    pairs (or, with ``wands``, lateral markers with thigh and tibia wands for the chord function)."""
    p = {name: person.positions[:, i] for i, name in enumerate(JOINTS)}
    left = _unit(p["left_hip"] - p["right_hip"])
    up = _unit(_square(p["neck"] - (p["left_hip"] + p["right_hip"]) / 2, left))
    forward = np.cross(left, up)
    width = np.linalg.norm(p["left_hip"] - p["right_hip"], axis=-1, keepdims=True) / 0.72  # Bell: 2 x 0.36 w
    origin = (p["left_hip"] + p["right_hip"]) / 2 + width * (0.19 * forward + 0.30 * up)
    markers = {"LASI": origin + width / 2 * left, "RASI": origin - width / 2 * left,
               "LPSI": origin - 0.15 * forward + 0.05 * left, "RPSI": origin - 0.15 * forward - 0.05 * left,
               "C7": p["neck"] - 0.06 * forward, "CLAV": p["neck"] + 0.06 * forward}
    for side, s, sign in (("left", "L", 1.0), ("right", "R", -1.0)):
        out = sign * left
        if wands:  # lateral markers at knee width / 2 + marker radius (the defaults) beside the centres
            thigh, shin = _unit(p[f"{side}_hip"] - p[f"{side}_knee"]), _unit(p[f"{side}_knee"] - p[f"{side}_foot"])
            knee_out, ankle_out = _unit(_square(out, thigh)), _unit(_square(out, shin))
            markers[s + "KNE"] = p[f"{side}_knee"] + 0.057 * knee_out
            markers[s + "THI"] = (p[f"{side}_hip"] + p[f"{side}_knee"]) / 2 + 0.08 * knee_out
            markers[s + "ANK"] = p[f"{side}_foot"] + 0.042 * ankle_out
            markers[s + "TIB"] = (p[f"{side}_knee"] + p[f"{side}_foot"]) / 2 + 0.07 * ankle_out
        else:
            markers |= {s + "KNE": p[f"{side}_knee"] + 0.05 * out, s + "KNM": p[f"{side}_knee"] - 0.05 * out,
                        s + "ANK": p[f"{side}_foot"] + 0.035 * out, s + "MED": p[f"{side}_foot"] - 0.035 * out}
        markers |= {s + "SHO": p[f"{side}_shoulder"],
                    s + "ELB": p[f"{side}_elbow"] + 0.03 * out, s + "MEL": p[f"{side}_elbow"] - 0.03 * out,
                    s + "WRA": p[f"{side}_hand"] + 0.025 * forward, s + "WRB": p[f"{side}_hand"] - 0.025 * forward,
                    s + "FHD": p["head"] + 0.08 * forward + 0.07 * out, s + "BHD": p["head"] - 0.08 * forward + 0.07 * out,
                    s + "TOE": p[f"{side}_foot"] * (1, 1, 0) + 0.12 * _unit(forward * (1, 1, 0))}
    labels = list(markers)
    return labels, 1000 * np.stack([markers[label] for label in labels], axis=1)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _square(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    return v - np.sum(v * axis, axis=-1, keepdims=True) * axis


@pytest.mark.parametrize("wands", [False, True])
def test_a_full_body_marker_set_gives_the_skeleton_back(tmp_path, wands):
    """The built-in motion (z up, floor at 0; toe markers on the floor) as markers, and back."""
    person = builtin_motion(100.0, segments=("stand", "wave", "squat", "one_leg_left"))
    labels, points = plug_in_gait(person, wands)
    path = write_c3d(tmp_path / "full.c3d", [f"Subject:{label}" for label in labels], points)
    skeleton = read_motion(path)
    assert len(skeleton) == len(person) and skeleton.rate == pytest.approx(100.0)
    exact = [INDEX[name] for name in JOINTS if name != "torso"]  # torso: here mid hip centre -> neck
    assert np.max(np.abs(skeleton.positions[:, exact] - person.positions[:, exact])) < 1e-3  # float32 in mm
    assert not np.isnan(retarget(skeleton).q).any()


def test_gaps_are_missing_samples(tmp_path):
    person = builtin_motion(100.0, segments=("stand", "wave"))
    labels, points = plug_in_gait(person)
    points[50:60, labels.index("LWRA")] = np.nan  # the marker is not seen: residual -1
    skeleton = read_motion(write_c3d(tmp_path / "gaps.c3d", labels, points))
    assert np.isnan(joint(skeleton, "left_hand")[50:60]).all()
    assert np.isfinite(np.delete(joint(skeleton, "left_hand"), np.s_[50:60], axis=0)).all()


def test_detected_by_content(treadmill, tmp_path):
    path, skeleton = treadmill
    copy = tmp_path / "capture.dat"
    copy.write_bytes(path.read_bytes())
    assert np.allclose(read_motion(copy).positions, skeleton.positions, equal_nan=True)


@pytest.mark.parametrize("cut", [100, 512, 5000, 2_000_000])
def test_truncated_files_raise_input_error(treadmill, tmp_path, cut):
    path, _ = treadmill
    bad = tmp_path / "cut.c3d"
    bad.write_bytes(path.read_bytes()[:cut])
    with pytest.raises(InputError, match=re.escape(str(bad))):
        read_motion(bad)


def test_marker_sets_without_legs_or_points(tmp_path):
    person = builtin_motion(100.0, segments=("stand",))
    labels, points = plug_in_gait(person)
    keep = [k for k, label in enumerate(labels) if not label.endswith(("ASI", "PSI"))]
    path = write_c3d(tmp_path / "nopelvis.c3d", [labels[k] for k in keep], points[:, keep])
    with pytest.raises(InputError, match="no markers for left_hip, right_hip "):
        read_motion(path)
    writer = c3d_library.Writer(point_rate=100.0)
    writer.set_point_labels(["A"])
    buffer = io.BytesIO()
    writer.add_frames([(np.zeros((1, 5), np.float32), np.zeros((0, 0), np.float32))])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        writer.write(buffer)
    (tmp_path / "one.c3d").write_bytes(buffer.getvalue())
    with pytest.raises(InputError, match="no markers for"):
        read_motion(tmp_path / "one.c3d")
