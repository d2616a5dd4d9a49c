"""The shared cleanup: clean motion passes untouched; glitches, broken bones, side swaps and bad times
are dealt with and counted; streaming gives what batch gives."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from naomimic.human.cleanup import Cleaner, Limits, clean, lost_for
from naomimic.human.skeleton import INDEX, JOINTS, Skeleton
from naomimic.pipeline import retarget
from naomimic.sources.builtin import builtin_motion

ARM = ("shoulder", "elbow", "hand")
LEG = ("hip", "knee", "foot")


@cache
def _motion() -> Skeleton:
    return builtin_motion(30.0)


def motion() -> Skeleton:
    """A fresh copy of the built-in motion (30 Hz, 39 s): clean, smooth, human."""
    skeleton = _motion()
    return Skeleton(skeleton.times.copy(), skeleton.positions.copy(), "test")


def swap(positions: np.ndarray, frames: slice, joints: tuple[str, ...]) -> None:
    for joint in joints:
        left, right = INDEX[f"left_{joint}"], INDEX[f"right_{joint}"]
        positions[frames, [left, right]] = positions[frames, [right, left]]


def test_clean_motion_passes_untouched():
    skeleton = motion()
    cleaned, report = clean(skeleton)
    assert np.array_equal(cleaned.positions, skeleton.positions) and np.array_equal(cleaned.times, skeleton.times)
    assert report.frames == len(skeleton) and not report.changed and report.missing == 0


def test_a_glitch_is_rejected_and_counted():
    skeleton = motion()
    hand = INDEX["right_hand"]
    skeleton.positions[100:103, hand] += (0.6, 0.0, 0.3)  # three frames ~0.7 m off: 20 m/s
    cleaned, report = clean(skeleton)
    assert np.isnan(cleaned.positions[100:103, hand]).all()
    assert report.outliers == 3 and report.missing == 3
    rest = np.ones(len(skeleton), bool)
    rest[100:103] = False
    assert np.array_equal(cleaned.positions[rest], motion().positions[rest])


def test_a_return_after_a_loss_is_taken_once_it_stays():
    """Nobody for 2 s; then a false detection for 0.3 s (a foot 1.4 m up); nobody again for 1 s; then the
    person back for good. The false detection never comes through; the person does, 0.5 s after their
    return (`Limits.confirm`), in batch and streaming alike. A gap under 1 s is bridged at once."""
    skeleton = motion()
    p, t = skeleton.positions, skeleton.times  # 30 Hz
    p[300:360] = np.nan  # 2 s
    p[360:369, INDEX["right_foot"]] += (0.0, 0.0, 1.3)  # 0.3 s of a wrong pose
    p[369:399] = np.nan  # 1 s
    p[600:615] = np.nan  # 0.5 s: not a loss that makes a return tentative
    cleaned, report = clean(skeleton)
    q = cleaned.positions
    assert np.isnan(q[360:369]).all()
    back = np.flatnonzero(~np.isnan(q[399:, 0, 0]))[0] + 399
    assert t[back] - t[399] == pytest.approx(Limits().confirm, abs=1 / 30 + 1e-9)
    assert np.array_equal(q[back:600], motion().positions[back:600])
    assert np.array_equal(q[615:], motion().positions[615:])
    assert report.outliers == 15 * (9 + (back - 399))
    cleaner = Cleaner()
    streamed = np.array([cleaner(time, frame) for time, frame in zip(t, p)])
    np.testing.assert_array_equal(streamed, q)


def test_a_real_jump_is_taken_back_within_distance_over_max_speed():
    """The whole person jumps 1 m (a tracker re-registering) and stays: every joint is rejected for
    until 10 m/s x the time since it was last accepted, plus 5 cm, reaches 1 m, then followed."""
    skeleton = motion()
    skeleton.positions[200:] += (1.0, 0.0, 0.0)
    cleaned, report = clean(skeleton)
    rejected = np.isnan(cleaned.positions[..., 0])
    assert np.flatnonzero(rejected.any(axis=1)).tolist() == [200, 201]  # 10 x 2 / 30 + 0.05 < 1 m < 10 x 3 / 30
    assert rejected[200:202].all() and report.outliers == 2 * len(JOINTS)


def test_a_lone_first_frame_does_not_lock_a_joint_out():
    """A T-pose frame before the take (CMU style): the take's first frame jumps from it and is kept."""
    skeleton = motion()
    skeleton.positions[0, INDEX["left_hand"]] += (0.0, 0.8, 0.6)
    cleaned, report = clean(skeleton)
    assert report.outliers == 0 and np.isfinite(cleaned.positions).all()


def test_a_broken_bone_is_rejected():
    skeleton = motion()
    elbow, hand = skeleton.positions[300, INDEX["left_elbow"]], skeleton.positions[300, INDEX["left_hand"]]
    skeleton.positions[300, INDEX["left_hand"]] = elbow + 1.5 * (hand - elbow)  # forearm 50 % longer
    cleaned, report = clean(skeleton)
    assert np.isnan(cleaned.positions[300, INDEX["left_hand"]]).all() and report.outliers == 1


@given(st.lists(st.floats(0.05, 0.6), min_size=1, max_size=200))
@settings(max_examples=50, deadline=None)
def test_the_bone_rule_reads_the_running_median_of_the_last_window(lengths):
    """The window the bone rule reads its running median from holds the last `WINDOW` lengths, sorted,
    through the window filling and sliding (repeated lengths included)."""
    from naomimic.human.cleanup import WINDOW, _insert

    lengths = [round(x, 2) for x in lengths]  # repeated values: exactly one copy leaves the window
    ordered = np.full(WINDOW, np.nan)
    for k, length in enumerate(lengths):
        n = min(k, WINDOW)
        _insert(ordered, n, lengths[k - WINDOW] if k >= WINDOW else np.nan, length)
        window = lengths[max(0, k + 1 - WINDOW):k + 1]
        assert np.array_equal(ordered[:len(window)], np.sort(window))


@pytest.mark.parametrize(("joints", "per_frame"), [(ARM, 1), (LEG, 1), (("knee", "foot"), 1), (ARM + LEG, 2)])
def test_left_right_swaps_are_undone(joints, per_frame):
    """A tracker flipping a limb, the distal joints of a leg, or the whole body for 10 frames."""
    skeleton = motion()
    swap(skeleton.positions, slice(400, 410), joints)
    cleaned, report = clean(skeleton)
    assert np.array_equal(cleaned.positions, motion().positions)
    assert report.swaps == 10 * per_frame and report.outliers == 0


def test_hands_that_meet_are_not_swapped():
    """Hands clapping: they pass within 2 cm of each other, moving fast, and keep their sides."""
    skeleton = motion()
    t = skeleton.times[:60]
    centre = skeleton.positions[:60, INDEX["neck"]] + (0.4, 0.0, -0.1)
    spread = 0.15 * np.abs(np.sin(2 * np.pi * 1.5 * t))[:, None] + 0.01  # 1 to 16 cm apart, 3 claps a second
    skeleton.positions[:60, INDEX["left_hand"]] = centre + spread * (0, 1, 0)
    skeleton.positions[:60, INDEX["right_hand"]] = centre - spread * (0, 1, 0)
    clap = Skeleton(skeleton.times[:60], skeleton.positions[:60], "clap")
    _, report = clean(clap, Limits(bone_change=10.0))  # the hands are not on the arms here
    assert report.swaps == 0 and report.outliers == 0


def test_bad_times_are_sorted_or_dropped_and_counted():
    skeleton = motion()
    order = np.arange(len(skeleton))
    order[[10, 11]] = order[[11, 10]]  # one pair out of order
    times = skeleton.times[order].copy()
    times[50] = times[49]  # a duplicate time
    times[60] = np.nan
    cleaned, report = clean(Skeleton(times, skeleton.positions[order], "test"))
    assert np.all(np.diff(cleaned.times) > 0)
    assert report.reordered == 1 and report.dropped == 2 and report.frames == len(skeleton) - 2
    assert np.array_equal(cleaned.positions[10:12], skeleton.positions[10:12])


def test_streaming_equals_batch_and_drops_late_frames():
    skeleton = motion()
    skeleton.positions[100:103, INDEX["right_hand"]] += 1.0
    swap(skeleton.positions, slice(400, 405), ARM)
    batch, report = clean(skeleton)
    cleaner = Cleaner()
    stream = np.array([cleaner(t, joints) for t, joints in zip(skeleton.times, skeleton.positions)])
    assert np.array_equal(stream, batch.positions, equal_nan=True)
    assert (cleaner.report.outliers, cleaner.report.swaps) == (report.outliers, report.swaps)
    assert cleaner(skeleton.times[-1], skeleton.positions[-1]) is None and cleaner.report.dropped == 1
    assert cleaner(np.nan, skeleton.positions[-1]) is None and cleaner.report.dropped == 2


def test_lost_joints_stay_nan_and_say_for_how_long():
    skeleton = motion()
    skeleton.positions[:5, INDEX["head"]] = np.nan  # never seen yet
    skeleton.positions[20:50, INDEX["left_elbow"]] = np.nan  # tracking lost for 1 s
    cleaned, _ = clean(skeleton)
    lost = lost_for(cleaned)
    assert np.isinf(lost[:5, INDEX["head"]]).all() and (lost[5:, INDEX["head"]] == 0).all()
    assert np.allclose(lost[20:50, INDEX["left_elbow"]], np.arange(1, 31) / skeleton.rate)
    cleaner = Cleaner()
    for t, joints in zip(cleaned.times[:30], cleaned.positions[:30]):
        cleaner(t, joints)
    assert cleaner.lost_for(cleaned.times[29])[INDEX["left_elbow"]] == pytest.approx(10 / skeleton.rate)
    assert np.isnan(retarget(cleaned).q).sum() == 0  # the robot holds the lost arm


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 1173), st.integers(0, len(JOINTS) - 1),
                          st.sampled_from([np.nan, np.inf, -1e300, 1e6, 0.0, 3.0])), max_size=20))
def test_garbage_samples_never_crash_and_never_pass_as_jumps(corruptions):
    skeleton = motion()
    for frame, joint, value in corruptions:
        skeleton.positions[frame, joint] = value
    cleaned, report = clean(skeleton)
    assert cleaned.positions.shape == skeleton.positions.shape
    assert not np.isinf(cleaned.positions).any()
    assert np.nanmax(np.abs(cleaned.positions)) < 10  # far from the body: rejected
    assert report.frames == len(skeleton)
