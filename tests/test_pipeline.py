"""Mapping, filtering, safety and the whole pipeline, on the built-in motion."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from naomimic.human.filters import OneEuroFilter, filter_track
from naomimic.human.mapping import mapping
from naomimic.human.skeleton import Skeleton
from naomimic.pipeline import Retargeter, resample, retarget
from naomimic.robot.description import load_robot
from naomimic.robot.limits import clip_to_limits, within_limits
from naomimic.safety import MAX_ACCELERATION, SPEED_FRACTION, SafetyLayer, limit_trajectory
from naomimic.sources import read_motion
from naomimic.sources.builtin import builtin_motion

ROBOT = load_robot()


@pytest.fixture(scope="module")
def motion():
    return builtin_motion()


def test_mapping_is_invariant_to_the_persons_size_and_place(motion):
    """A taller person, elsewhere and turned, gives the same robot targets (eq. 1 keeps directions)."""
    a = mapping().batch(motion.positions)[0]
    turn = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    other = 1.3 * motion.positions @ turn.T + np.array([2.0, -1.0, 0.0])
    b = mapping().batch(other)[0]
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_mapping_keeps_the_robots_link_lengths(motion):
    targets = mapping().batch(motion.positions)[0]
    for parent, child, length in ((2, 1, 0.05595), (4, 3, 0.100), (5, 4, 0.1029), (11, 10, 0.1029)):
        np.testing.assert_allclose(np.linalg.norm(targets[:, parent] - targets[:, child], axis=1), length)
    elbow = np.linalg.norm(targets[:, 1] - targets[:, 0], axis=1)
    np.testing.assert_allclose(elbow, np.hypot(0.105, 0.015))


def test_streaming_equals_batch(motion):
    clip = Skeleton(motion.times[:300], motion.positions[:300], "builtin")
    batch = retarget(clip).q
    step = Retargeter()
    stream = np.array([step(t, x) for t, x in zip(clip.times, clip.positions)])
    np.testing.assert_allclose(stream, batch, atol=1e-12)


def test_retargeted_motion_respects_every_robot_limit(motion):
    traj = retarget(motion)
    assert np.all(within_limits(traj.q, ROBOT))
    dt = np.diff(traj.times)[:, None]
    v = np.diff(traj.q, axis=0) / dt
    assert np.all(np.abs(v) <= ROBOT.max_velocity * SPEED_FRACTION + 1e-9)
    a = np.diff(v, axis=0) / dt[1:]
    assert np.all(np.abs(a) <= MAX_ACCELERATION * 1.0001 + 1e-6)
    s = traj.summary()
    assert s["frames"] == len(motion) and s["mean_direction_similarity"] > 0.95


def test_the_robot_follows_the_built_in_motion(motion):
    """Key moments: right hand up in the wave, both arms overhead, knees bent in the squat."""
    q = retarget(motion).q
    t = motion.times
    at = lambda name, when: q[np.argmin(np.abs(t - when)), ROBOT.index(name)]
    assert at("RShoulderRoll", 3.5) < -0.8  # right arm out to the side (negative roll on the right)
    assert at("LShoulderPitch", 8.5) < -1.3 and at("RShoulderPitch", 8.5) < -1.3  # arms overhead
    assert at("LKneePitch", 17.0) > 1.0 and at("RKneePitch", 17.0) > 1.0  # squat


def assert_within_every_limit(commands: np.ndarray, times: np.ndarray) -> None:
    """Commands (N, 26) at ``times`` (N,): the joint and coupled ranges, the speed and the acceleration
    limits of every joint, followers included (a speed's change within a_max times its own step), and the
    hips' one motor."""
    dt = np.diff(times)[:, None]
    v = np.diff(commands, axis=0) / dt
    assert within_limits(commands, ROBOT).all()
    assert np.all(np.abs(v) <= ROBOT.max_velocity * SPEED_FRACTION + 1e-9)
    assert np.all(np.abs(np.diff(v, axis=0)) <= MAX_ACCELERATION * dt[1:] + 1e-9)
    np.testing.assert_array_equal(commands[:, ROBOT.index("RHipYawPitch")], commands[:, ROBOT.index("LHipYawPitch")])


@given(st.lists(st.lists(st.floats(-3, 3), min_size=26, max_size=26), min_size=1, max_size=4),
       st.floats(0.001, 0.1), st.integers(1, 12))
@settings(max_examples=200, deadline=None)
@pytest.mark.parametrize("track", [False, True])
def test_safety_never_exceeds_position_speed_or_acceleration_limits(track, targets, dt, hold):
    """Targets anywhere, each held for ``hold`` steps, so that joints are caught moving when the next comes;
    stopping at them or tracking them."""
    layer = SafetyLayer(ROBOT)
    layer.reset(clip_to_limits(np.zeros(26), ROBOT))
    rest = [layer.q.copy()] * 2
    commands = rest + [layer(np.array(target), dt, track=track) for target in targets for _ in range(hold)]
    assert_within_every_limit(np.array(commands), dt * np.arange(len(commands)))


@given(st.lists(st.lists(st.floats(-3, 3), min_size=26, max_size=26), min_size=1, max_size=3),
       st.lists(st.floats(0.005, 0.07), min_size=20, max_size=60))
@settings(max_examples=100, deadline=None)
def test_uneven_frame_times_keep_every_limit(targets, steps):
    """A clip's frame times, uneven (a Kinect's dropped frames): a long step followed by short ones used
    to leave no room to brake (Kinect v2 clips reached 47.8 rad/s^2)."""
    times = np.concatenate([[0.0], np.cumsum(steps)])
    start = clip_to_limits(np.zeros(26), ROBOT)
    goals = [np.array(targets[k * len(targets) // len(times)]) for k in range(len(times))]
    assert_within_every_limit(limit_trajectory(np.array([start] + goals[1:]), times, ROBOT), times)


@pytest.mark.parametrize("side", "LR")
def test_a_coupled_range_never_pushes_its_follower_past_its_limits(side):
    """AnklePitch already swinging at 4 rad/s towards its end, where the AnkleRoll range is 0.12 rad wide,
    with the roll at rest 0.77 rad in: the pitch waits for the roll instead of the range pushing the roll
    (it was, at up to 1.8 x its speed limit and 530 rad/s^2, on CMU 131_01)."""
    pitch, roll = ROBOT.index(f"{side}AnklePitch"), ROBOT.index(f"{side}AnkleRoll")
    start, speed = np.zeros(26), np.zeros(26)
    start[pitch], speed[pitch] = -0.1, -4.0
    start[roll] = ROBOT.upper[roll] if side == "L" else ROBOT.lower[roll]
    start = clip_to_limits(start, ROBOT)
    layer = SafetyLayer(ROBOT)
    layer.reset(start, speed)
    target = start.copy()
    target[pitch] = ROBOT.lower[pitch]
    dt = 1 / 120
    commands = np.array([layer(target, dt) for _ in range(240)])
    assert_within_every_limit(np.vstack([start - speed * dt, start, commands]), dt * np.arange(242))
    np.testing.assert_allclose(commands[-1], clip_to_limits(target, ROBOT), atol=1e-9)  # and it gets there


@pytest.mark.parametrize("clip", ["cmu/131_01.bvh", "bandai_namco/dataset-1_kick_normal_001.bvh",
                                  "kinect_v2/Ges03_drawlines.csv"])
def test_real_clips_are_retargeted_within_every_limit(shared_mocap, clip):
    """Real captures where the limits were broken: a squat and a kick whose ankle pitch swept the roll's
    coupled range past the roll (RAnkleRoll at 1.85 x its speed limit and 529 rad/s^2), and a Kinect clip
    with dropped frames (LHipYawPitch at 47.8 rad/s^2)."""
    trajectory = retarget(read_motion(shared_mocap / clip))
    assert_within_every_limit(trajectory.q, trajectory.times)


@given(st.lists(st.floats(0.0, 1.0), min_size=26, max_size=26), st.lists(st.floats(0.0, 1.0), min_size=26, max_size=26),
       st.lists(st.floats(-1.0, 1.0), min_size=26, max_size=26), st.floats(0.005, 0.03))
@settings(max_examples=100, deadline=None)
@pytest.mark.parametrize("track", [False, True])
def test_a_smooth_motion_near_the_limits_keeps_them(track, centres, amplitudes, phases, dt):
    """Sines of every joint at 0.3-2.3 Hz, some reaching past their ranges and speeds: never a limit broken,
    stopping at them or tracking them."""
    span = ROBOT.upper - ROBOT.lower
    centre, amplitude = ROBOT.lower + np.array(centres) * span, np.array(amplitudes) * span
    times = np.arange(0.0, 2.0, dt)
    frequency = 0.3 + 2.0 * np.abs(np.array(phases))
    targets = centre + amplitude * np.sin(2 * np.pi * frequency * times[:, None] + 3.0 * np.array(phases))
    layer = SafetyLayer(ROBOT)
    layer.reset(clip_to_limits(targets[0], ROBOT))
    commands = [layer.q.copy()] + [layer(target, dt, track=track) for target in targets[1:]]
    assert_within_every_limit(np.array(commands), times)


@pytest.mark.parametrize("frequency, amplitude", [(0.5, 0.5), (1.0, 0.5), (2.0, 0.1)])
def test_a_planned_motion_within_the_limits_is_tracked_exactly_where_stopping_lags_it(frequency, amplitude):
    """An elbow's sine within the speed and acceleration limits (at most 3.1 rad/s, 20 rad/s^2), begun at
    full speed from rest: tracked (a controller's plan), it is followed to 1e-9 rad once caught up; stopping
    at each target (the default) lags it, by up to 7 deg at 1 Hz."""
    elbow, dt = ROBOT.index("LElbowRoll"), 0.01
    times = np.arange(0.0, 3.0, dt)
    start = clip_to_limits(np.zeros(26), ROBOT)
    start[elbow] = 0.5 * (ROBOT.lower[elbow] + ROBOT.upper[elbow])
    targets = np.tile(start, (len(times), 1))
    targets[:, elbow] += amplitude * np.sin(2 * np.pi * frequency * times)
    late = times > 0.5
    for track in (True, False):
        layer = SafetyLayer(ROBOT)
        layer.reset(start)
        commands = np.array([layer(target, dt, track=track) for target in targets])
        assert_within_every_limit(commands, times)
        lag = np.abs(commands[late] - targets[late]).max()
        assert lag < 1e-9 if track else lag > 1e-3


def test_safety_reaches_a_reachable_target_and_stops():
    times = np.arange(0, 3, 0.01)
    goal = clip_to_limits(np.full(26, 0.5), ROBOT)
    goal[ROBOT.index("RHipYawPitch")] = goal[ROBOT.index("LHipYawPitch")]
    out = limit_trajectory(np.tile(goal, (len(times), 1)), times, ROBOT)
    out2 = limit_trajectory(np.vstack([np.clip(np.zeros((1, 26)), ROBOT.lower, ROBOT.upper),
                                       np.tile(goal, (len(times) - 1, 1))]), times, ROBOT)
    np.testing.assert_allclose(out[-1], goal)
    np.testing.assert_allclose(out2[-1], goal, atol=1e-9)


def test_one_euro_removes_jitter_and_follows_motion():
    rng = np.random.default_rng(0)
    t = np.arange(0, 10, 1 / 30)
    still = 0.002 * rng.normal(size=(len(t), 1))
    assert filter_track(still, t).std() < 0.5 * still.std()
    ramp = (t * 1.0)[:, None]  # 1 m/s
    lag = ramp[-1, 0] - filter_track(ramp, t)[-1, 0]
    assert 0 < lag < 0.05  # about speed / (2 pi fc): 1 / (2 pi 5.5) = 0.03 m
    stream = OneEuroFilter((1,))
    np.testing.assert_allclose([stream(ti, xi)[0] for ti, xi in zip(t, ramp)], filter_track(ramp, t)[:, 0])


def test_missing_joints_hold_the_last_pose(motion):
    """Tracking lost for half a second: the robot holds (no NaN, no jump)."""
    clip = Skeleton(motion.times[:120], motion.positions[:120].copy(), "builtin")
    clip.positions[60:75, 5] = np.nan  # left wrist lost
    clip.positions[80:90] = np.nan  # everything lost
    q = retarget(clip).q
    assert np.all(np.isfinite(q))
    assert np.abs(np.diff(q, axis=0)).max() < 0.3


def test_resample_changes_the_rate(motion):
    half = resample(motion, 15.0)
    assert half.rate == pytest.approx(15.0)
    np.testing.assert_allclose(half.positions[1], motion.positions[2], atol=1e-12)
