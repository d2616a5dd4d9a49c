"""The built-in motion: shape, rigid bones, floor contact, balance, and each segment doing its job."""

from __future__ import annotations

import numpy as np
import pytest

from naomimic.human.skeleton import JOINTS, Skeleton
from naomimic.sources.builtin import SEGMENT_NAMES, builtin_motion, centre_of_mass, timeline
from readings import LIMB_BONES

RATE = 30.0
FLOOR_CONTACT = 1e-3  # m: an ankle this close to its lowest height is on the floor
BONES = (
    ("head", "neck"), ("neck", "torso"), ("torso", "left_hip"), ("torso", "right_hip"),
    ("left_hip", "right_hip"), ("neck", "left_shoulder"), ("neck", "right_shoulder"),
    *LIMB_BONES,
)


@pytest.fixture(scope="module")
def motion() -> Skeleton:
    return builtin_motion(RATE)


def during(motion: Skeleton, name: str) -> np.ndarray:
    """Mask of the frames inside segment ``name``."""
    span = {span.name: span for span in timeline()}[name]
    return (motion.times >= span.start - 1e-9) & (motion.times <= span.end + 1e-9)


def hip_centre(motion: Skeleton) -> np.ndarray:
    return (motion.joint("left_hip") + motion.joint("right_hip")) / 2


def simple_com(motion: Skeleton) -> np.ndarray:
    """Crude CoM, independent of the model's masses: the mean of the hips and shoulders."""
    names = ("left_hip", "right_hip", "left_shoulder", "right_shoulder")
    return np.mean([motion.joint(name) for name in names], axis=0)


def angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle (deg) between rows of ``u`` and ``v``."""
    cos = np.sum(u * v, axis=-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def knee_flexion(motion: Skeleton, side: str) -> np.ndarray:
    hip, knee, ankle = (motion.joint(f"{side}_{j}") for j in ("hip", "knee", "foot"))
    return angle(knee - hip, ankle - knee)


def trunk_lean(motion: Skeleton) -> np.ndarray:
    return angle(motion.joint("neck") - hip_centre(motion), np.array([0.0, 0.0, 1.0]))


def on_floor(motion: Skeleton, side: str) -> np.ndarray:
    """Frames where the ``side`` ankle is at (within 1 mm of) the lowest ankle height of the motion."""
    lowest = min(motion.joint(f"{s}_foot")[:, 2].min() for s in ("left", "right"))
    return motion.joint(f"{side}_foot")[:, 2] <= lowest + FLOOR_CONTACT


def test_shape_and_times():
    total = timeline()[-1].end
    assert 30.0 <= total <= 40.0
    for rate in (30.0, 50.0):
        motion = builtin_motion(rate)
        assert motion.source == "builtin"
        assert motion.positions.shape == (round(total * rate) + 1, len(JOINTS), 3)
        assert np.all(np.isfinite(motion.positions))
        np.testing.assert_allclose(motion.times, np.arange(len(motion)) / rate, atol=1e-12)
        assert motion.rate == pytest.approx(rate)
        assert motion.duration == pytest.approx(total)


def test_bad_arguments():
    for kwargs in ({"rate": 0.0}, {"height": -1.0}, {"segments": ("moonwalk",)}, {"segments": ()}):
        with pytest.raises(ValueError):
            builtin_motion(**kwargs)


def test_deterministic(motion):
    np.testing.assert_array_equal(builtin_motion(RATE).positions, motion.positions)


def test_bone_lengths_are_constant(motion):
    for a, b in BONES:
        length = np.linalg.norm(motion.joint(a) - motion.joint(b), axis=1)
        assert np.ptp(length) < 1e-9, (a, b)


def test_proportions_follow_height(motion):
    small = builtin_motion(RATE, height=1.5)
    np.testing.assert_allclose(small.positions, motion.positions * 1.5 / 1.75, atol=1e-9)
    # Standing heights against Winter's table (Drillis & Contini), fractions of the height.
    standing = {name: motion.positions[0, i, 2] / 1.75 for i, name in enumerate(JOINTS)}
    for name, expected in (("left_foot", 0.039), ("left_knee", 0.285), ("left_hip", 0.530),
                           ("left_shoulder", 0.818), ("head", 0.936)):
        assert standing[name] == pytest.approx(expected, abs=0.005), name
    # A standing adult's centre of mass is at about 55-58 % of the height.
    assert 0.55 <= centre_of_mass(motion.positions[0])[2] / 1.75 <= 0.58


def test_nothing_goes_below_the_floor(motion):
    ankles = np.stack([motion.joint("left_foot"), motion.joint("right_foot")])
    assert ankles[..., 2].min() == pytest.approx(0.039 * 1.75, abs=1e-9)  # ankles over the sole
    assert motion.positions[..., 2].min() >= ankles[..., 2].min() - 1e-9


def test_planted_feet_do_not_slide(motion):
    for side in ("left", "right"):
        contact = on_floor(motion, side)
        ankle = motion.joint(f"{side}_foot")
        edges = np.flatnonzero(np.diff(contact.astype(int))) + 1
        for frames in np.split(np.arange(len(motion)), edges):
            if contact[frames[0]]:
                assert np.ptp(ankle[frames], axis=0).max() < 1e-3, side


def test_double_support_outside_the_one_leg_stands(motion):
    one_leg = during(motion, "one_leg_left") | during(motion, "one_leg_right")
    both = on_floor(motion, "left") & on_floor(motion, "right")
    assert both[~one_leg].all()
    assert not both[one_leg].all()


def test_stand_is_still(motion):
    assert np.ptp(motion.positions[during(motion, "stand")], axis=0).max() < 1e-12


@pytest.mark.parametrize("stance, swing", [("left", "right"), ("right", "left")])
def test_one_leg_stand(motion, stance, swing):
    segment = during(motion, f"one_leg_{stance}")
    stance_ankle, swing_ankle = motion.joint(f"{stance}_foot"), motion.joint(f"{swing}_foot")
    rise = swing_ankle[:, 2] - swing_ankle[0, 2]
    up = rise > FLOOR_CONTACT
    assert not up[~segment].any() and on_floor(motion, stance)[segment].all()
    assert np.count_nonzero(rise > 0.12) / RATE >= 3.0
    assert 0.15 <= swing_ankle[:, 2].max() <= 0.30  # ankle 15-30 cm above the floor
    # The knee comes up in front of the hip.
    assert (motion.joint(f"{swing}_knee")[up, 0] - motion.joint(f"{swing}_hip")[up, 0]).max() > 0.1
    # While the foot is up the CoM stays over the stance ankle ...
    for com, tolerance in ((simple_com(motion), 0.05), (centre_of_mass(motion.positions), 1e-3)):
        assert np.linalg.norm(com[up, :2] - stance_ankle[up, :2], axis=1).max() < tolerance
    # ... and the weight went there first: midway at the start, over the ankle before lift-off.
    distance = np.linalg.norm(simple_com(motion)[:, :2] - stance_ankle[:, :2], axis=1)
    assert distance[np.argmax(segment)] > 0.08 and distance[np.argmax(up)] < 0.03


def test_weight_shift(motion):
    segment = during(motion, "weight_shift")
    sideways = hip_centre(motion)[:, 1] - hip_centre(motion)[0, 1]
    assert 0.08 <= sideways[segment].max() <= 0.10
    assert abs(sideways[segment][-1]) < 1e-9
    elsewhere = ~segment & ~during(motion, "one_leg_left") & ~during(motion, "one_leg_right")
    assert np.abs(sideways[elsewhere]).max() < 0.02


def test_wave(motion):
    segment = during(motion, "wave")
    above = motion.joint("right_hand")[:, 2] - motion.joint("right_shoulder")[:, 2]
    high = segment & (above > 0.1)
    assert high.any()
    assert (motion.joint("left_hand")[segment, 2] < motion.joint("left_shoulder")[segment, 2]).all()
    # The forearm swings sideways: the wrist's y velocity changes sign at least 5 times up there.
    turns = np.diff(np.sign(np.diff(motion.joint("right_hand")[high, 1])))
    assert np.count_nonzero(turns) >= 5
    elsewhere = ~segment & ~during(motion, "arms_up")
    assert (above[elsewhere] < 0).all()


def test_arms_up(motion):
    segment = during(motion, "arms_up")
    hands = [motion.joint(f"{side}_hand") for side in ("left", "right")]
    head = motion.joint("head")
    overhead = segment & np.all([hand[:, 2] > head[:, 2] + 0.2 for hand in hands], axis=0)
    forward = segment & np.all([hand[:, 0] - head[:, 0] > 0.5 for hand in hands], axis=0)
    assert overhead.any() and forward.any() and np.argmax(forward) < np.argmax(overhead)
    assert not (np.all([hand[:, 2] > head[:, 2] for hand in hands], axis=0) & ~segment).any()


def test_bow(motion):
    segment = during(motion, "bow")
    lean = trunk_lean(motion)
    deepest = np.flatnonzero(segment)[np.argmax(lean[segment])]
    assert 40.0 <= lean[deepest] <= 60.0
    assert 5.0 < knee_flexion(motion, "left")[deepest] < 30.0
    assert hip_centre(motion)[deepest, 0] < -0.1  # the hips go back ...
    assert abs(centre_of_mass(motion.positions[deepest])[0]) < 0.05  # ... so the CoM stays over the feet
    assert lean[~segment & ~during(motion, "squat")].max() < 1.0


def test_squat(motion):
    segment = during(motion, "squat")
    knees = np.minimum(knee_flexion(motion, "left"), knee_flexion(motion, "right"))
    deepest = np.flatnonzero(segment)[np.argmax(knees[segment])]
    assert 70.0 <= knees[deepest] <= 90.0
    assert trunk_lean(motion)[deepest] > 20.0
    for side in ("left", "right"):  # arms forward
        assert motion.joint(f"{side}_hand")[deepest, 0] - motion.joint(f"{side}_shoulder")[deepest, 0] > 0.4
    assert abs(centre_of_mass(motion.positions[deepest])[0]) < 0.05
    assert knees[~segment].max() < 30.0


def test_segments_are_back_to_back_and_composable(motion):
    spans = timeline()
    assert tuple(span.name for span in spans) == SEGMENT_NAMES
    assert spans[0].start == 0.0 and all(a.end == b.start for a, b in zip(spans, spans[1:]))
    # Each segment starts and ends standing, so any selection joins up and equals the full motion's part.
    for name in ("squat", "wave"):
        frames = during(motion, name)
        np.testing.assert_allclose(motion.positions[frames][[0, -1]], motion.positions[[0, 0]], atol=1e-9)
    part = builtin_motion(RATE, segments=("squat", "wave"))
    squat, wave = (motion.positions[during(motion, name)] for name in ("squat", "wave"))
    expected = np.concatenate([squat, wave[1:]])
    np.testing.assert_allclose(part.positions, expected, atol=1e-9)


def test_motion_is_smooth():
    # C1 at least: sampled at 1 kHz, any jump in velocity would show as a huge acceleration.
    rate = 1000.0
    positions = builtin_motion(rate).positions
    velocity = np.linalg.norm(np.diff(positions, axis=0), axis=-1) * rate
    acceleration = np.linalg.norm(np.diff(positions, 2, axis=0), axis=-1) * rate**2
    assert velocity.max() < 4.0 and acceleration.max() < 25.0
