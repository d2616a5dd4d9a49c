"""Tracking loss and live cleaning: lost joints hold, then ease to a standing person; a glitch in a live
stream never reaches the robot."""

from __future__ import annotations

import numpy as np
import pytest

from naomimic.human.skeleton import INDEX, Skeleton
from naomimic.human.cleanup import Cleaner, clean
from naomimic.human.tracking import EASE, HOLD, fill_lost, hold_lost, standing
from naomimic.pipeline import Retargeter, retarget
from naomimic.sources.builtin import builtin_motion

WAVE = builtin_motion(segments=("wave", "arms_up"))
HAND = INDEX["right_hand"]


def with_loss(skeleton: Skeleton, joints: list[int], start: float, end: float) -> Skeleton:
    positions = skeleton.positions.copy()
    positions[np.ix_((skeleton.times >= start) & (skeleton.times < end), joints)] = np.nan
    return Skeleton(skeleton.times, positions, skeleton.source)


def test_a_short_dropout_holds_the_last_position():
    t0 = WAVE.times[60]
    lost = with_loss(WAVE, [HAND], t0, t0 + 0.8 * HOLD)
    filled = fill_lost(lost).positions
    gap = np.flatnonzero(np.isnan(lost.positions[:, HAND, 0]))
    np.testing.assert_array_equal(filled[gap, HAND], np.broadcast_to(WAVE.positions[gap[0] - 1, HAND], (len(gap), 3)))
    np.testing.assert_array_equal(np.delete(filled, HAND, axis=1), np.delete(WAVE.positions, HAND, axis=1))


def test_a_person_who_left_ends_standing_at_their_place():
    t0 = WAVE.times[60]
    everyone = list(range(15))
    filled = fill_lost(with_loss(WAVE, everyone, t0, WAVE.times[-1] + 1)).positions
    last = WAVE.positions[59]
    late = WAVE.times >= t0 + HOLD + EASE
    assert late.any()
    np.testing.assert_allclose(filled[late], np.broadcast_to(standing(last), filled[late].shape), atol=1e-12)
    steps = np.linalg.norm(np.diff(filled[59:], axis=0), axis=-1)  # (frames, joints) m
    distance = np.linalg.norm(standing(last) - last, axis=-1)
    dt = WAVE.times[1] - WAVE.times[0]
    assert np.all(steps <= 1.5 * distance * dt / EASE + 1e-9)  # eased (smoothstep's slope <= 1.5), never a jump
    feet = standing(last)[[INDEX["left_foot"], INDEX["right_foot"]]]
    np.testing.assert_allclose(feet[:, 2].min(), last[[INDEX["left_foot"], INDEX["right_foot"]], 2].min())


def test_streaming_from_the_cleaners_memory_equals_batch():
    rng = np.random.default_rng(3)
    lost = WAVE
    for joint in rng.choice(15, 5, replace=False):
        start = rng.uniform(WAVE.times[0], WAVE.times[-1])
        lost = with_loss(lost, [int(joint)], start, start + rng.uniform(0.1, 4.0))
    cleaner, streamed = Cleaner(), []
    for t, p in zip(lost.times, lost.positions):
        cleaner(t, p)
        streamed.append(hold_lost(cleaner.last, cleaner.lost_for(t)))
    np.testing.assert_allclose(streamed, fill_lost(clean(lost)[0]).positions, atol=1e-12)  # as a clip is read


def test_a_joint_never_seen_starts_standing():
    lost = with_loss(WAVE, [HAND], -1.0, WAVE.times[10])
    filled = fill_lost(lost).positions
    np.testing.assert_allclose(filled[0, HAND], standing(WAVE.positions[0])[HAND], atol=1e-12)
    np.testing.assert_array_equal(filled[10:, HAND], WAVE.positions[10:, HAND])


@pytest.mark.parametrize("batch", [False, True])
def test_the_robot_imitates_through_a_loss(batch):
    lost = with_loss(WAVE, list(range(15)), WAVE.times[60], WAVE.times[-1] + 1)
    if batch:
        q = retarget(lost).q
    else:
        step = Retargeter()
        q = np.array([step(t, p) for t, p in zip(lost.times, lost.positions)])
    assert np.isfinite(q).all()
    still = retarget(Skeleton(WAVE.times, np.broadcast_to(standing(WAVE.positions[59]), WAVE.positions.shape),
                              "stand")).q
    np.testing.assert_allclose(q[-1], still[-1], atol=0.02)  # rad: the robot ends standing


def test_a_live_glitch_never_reaches_the_robot():
    clean, glitched = Retargeter(smoothing=None), Retargeter(smoothing=None)
    for k, (t, p) in enumerate(zip(WAVE.times, WAVE.positions)):
        bad = p.copy()
        if k == 90:
            bad[HAND] += (0.0, 0.0, 1.5)  # a 1.5 m jump for one frame
        held = p.copy()
        if k == 90:
            held[HAND] = np.nan
        np.testing.assert_allclose(glitched(t, bad), clean(t, held), atol=1e-12)
