"""Balance: support detection, polygon, PID, contact layer, sag compensation, state estimation."""

import math

import numpy as np
import pytest

from naomimic.balance.compliance import Compliance
from naomimic.balance.contact import MIN_KNEE, place_feet, upright
from naomimic.balance.pid import PID, Gains
from naomimic.balance.state import Estimator
from naomimic.balance.support import Hull, Support, SupportDetector, margin, support_polygon
from naomimic.errors import Diverged
from naomimic.human.mapping import mapping
from naomimic.human.skeleton import INDEX
from naomimic.robot.description import load_robot
from naomimic.robot.ik import TARGETS, solver
from naomimic.robot.kinematics import kinematics
from naomimic.sim.simulation import Simulation
from naomimic.sources.builtin import builtin_motion

MOTION = builtin_motion(segments=("stand", "one_leg_left"))


def test_support_detection_needs_a_lifted_foot_and_the_lean_and_has_hysteresis():
    standing = MOTION.positions[0].copy()
    detector = SupportDetector()
    assert detector(standing) == Support.DOUBLE
    lifted = standing.copy()
    lifted[INDEX["right_foot"], 2] += 0.15  # the right foot up, but the body centred: no single support yet
    assert detector(lifted) == Support.DOUBLE
    lifted[[INDEX["left_hip"], INDEX["right_hip"]], 1] += 0.08  # the body over the left foot
    assert detector(lifted) == Support.LEFT
    lowered = lifted.copy()
    lowered[INDEX["right_foot"], 2] -= 0.08  # still above the release threshold: stays
    assert detector(lowered) == Support.LEFT
    assert detector(standing) == Support.DOUBLE


def test_support_polygon_and_margin():
    square = support_polygon(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float))
    assert len(square) == 4
    assert margin(square, np.array([0.5, 0.5])) == pytest.approx(0.5)
    assert margin(square, np.array([0.9, 0.5])) == pytest.approx(0.1)
    assert margin(square, np.array([1.5, 0.5])) == pytest.approx(-0.5)


def test_the_cached_hull_is_always_the_hull_of_moving_feet():
    """Two soles that wander, turn and cross (the order of the hull's vertices changes): the reused
    vertex order must give scipy's hull every time, the same polygon and the same margins."""
    rng = np.random.default_rng(0)
    sole = np.array([[0.1, -0.03], [0.1, 0.05], [-0.05, 0.05], [-0.05, -0.03]])
    hull, pose = Hull(), np.array([0.0, 0.05, 0.0, 0.0, -0.05, 0.0])  # per foot x, y, yaw
    for _ in range(500):
        pose += rng.normal(0.0, [0.004, 0.004, 0.03] * 2)
        feet = [sole @ np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]]) + (x, y)
                for x, y, a in pose.reshape(2, 3)]
        points = np.concatenate(feet)
        for p in (points, feet[0]):
            expected, got = support_polygon(p), hull(p)
            assert len(got) == len(expected)
            shift = int(np.flatnonzero((expected == got[0]).all(axis=1))[0])  # the same cycle, maybe rotated
            np.testing.assert_array_equal(np.roll(expected, -shift, axis=0), got)
            probe = points.mean(axis=0) + rng.normal(0.0, 0.05, 2)
            assert margin(got, probe) == pytest.approx(margin(expected, probe), abs=1e-12)


def test_upright_limits_the_lean_and_keeps_the_legs_on_the_floor_as_they_were():
    targets, _ = mapping().frame(MOTION.positions[0])
    bent = np.array([math.sin(1.1) * 0.6, math.sin(1.1) * -0.8, math.cos(1.1)])  # 63 deg, diagonal
    out, floor = upright(targets, bent, math.radians(35.0))
    assert math.degrees(math.acos(floor[2])) == pytest.approx(35.0)
    legs = [TARGETS.index(s + j) for s in "LR" for j in ("Knee", "Ankle")]
    hips = [TARGETS.index(s + "Hip") for s in "LR"]
    np.testing.assert_array_equal(np.delete(out, legs, axis=0), np.delete(targets, legs, axis=0))
    for t, f in ((targets, bent), (out, floor)):  # each leg point's height over the hips, along the floor normal
        heights = (t[legs] - t[hips].mean(axis=0)) @ f
        np.testing.assert_allclose(heights, (targets[legs] - targets[hips].mean(axis=0)) @ bent, atol=1e-12)
    same, kept = upright(targets, np.array([0.0, 0.0, 1.0]), math.radians(35.0))
    assert same is targets and kept[2] == 1.0


def test_upright_turns_the_torso_at_most_max_turn_a_tick_towards_the_persons_lean():
    """A trunk swung from 35 deg to the side back upright within one tick (the kick's return) is
    followed at the rate given, in the plane of the swing, and reached once within it."""
    targets, _ = mapping().frame(MOTION.positions[0])
    side = np.array([0.0, math.sin(0.61), math.cos(0.61)])  # 35 deg about x
    step = math.radians(75.0) * 0.01
    legs = [TARGETS.index(s + j) for s in "LR" for j in ("Knee", "Ankle")]
    hips = targets[[TARGETS.index(s + "Hip") for s in "LR"]].mean(axis=0)
    last, swings = side, []
    for _ in range(200):
        out, floor = upright(targets, np.array([0.0, 0.0, 1.0]), math.radians(35.0), last, step)
        swings.append(math.acos(min(1.0, float(floor @ last))))
        assert floor[0] == pytest.approx(0.0, abs=1e-12)  # in the plane of the swing
        np.testing.assert_allclose((out[legs] - hips) @ floor, (targets[legs] - hips) @ [0.0, 0.0, 1.0], atol=1e-12)
        last = floor
    assert max(swings) == pytest.approx(step)
    assert swings[0] == pytest.approx(step) and floor[2] == 1.0 and swings[-1] == 0.0  # 0.61 / step = 47 ticks
    assert upright(targets, side, math.radians(35.0), side, step)[0] is targets  # still: nothing turned


def test_pid_anti_windup_and_no_derivative_kick():
    pid = PID(Gains(1.0, 10.0, 0.5), limit=0.2)
    for _ in range(200):
        u = pid(1.0, 0.0, 0.01)  # saturated: the integral must not keep growing
    assert u == pytest.approx(0.2)
    assert pid.integral < 0.05
    pid.reset()
    pid(0.0, 0.0, 0.01)
    assert abs(pid(5.0, 0.0, 0.01)) <= 0.2  # a reference step: bounded, and no derivative kick
    assert pid.derivative == 0.0


def targets_and_floor(frame):
    return mapping().frame(frame)


def test_new_pid_gains_take_over_without_a_bump():
    """The balancer switches gains with the support phase: the I term must carry over, not the integral."""
    pid = PID(Gains(0.5, 2.0), limit=1.0)
    for _ in range(100):
        pid(0.0, -0.1, 0.01)
    held = pid(0.0, -0.1, 0.0)
    pid.retune(Gains(0.5, 8.0))
    assert pid(0.0, -0.1, 0.0) == pytest.approx(held)  # dt 0: the output is what it was
    pid.retune(Gains(0.5, 0.0))
    pid.retune(Gains(0.5, 1.0))  # through Ki = 0 the I term is gone
    assert pid(0.0, -0.1, 0.0) == pytest.approx(0.05)


def test_planted_feet_share_the_floor_keep_their_lengths_and_the_knee_bend():
    frame = MOTION.positions[np.argmin(np.abs(MOTION.times - 6.0))]  # in the one-leg stand: right foot up
    targets, floor = targets_and_floor(frame)
    out = place_feet(targets, floor, (True, True))
    i = {t: k for k, t in enumerate(TARGETS)}
    assert out[i["LAnkle"]] @ floor == pytest.approx(out[i["RAnkle"]] @ floor, abs=1e-9)
    for s in "LR":
        hip, knee, ankle = out[i[s + "Hip"]], out[i[s + "Knee"]], out[i[s + "Ankle"]]
        assert np.linalg.norm(knee - hip) == pytest.approx(np.linalg.norm(targets[i[s + "Knee"]] - targets[i[s + "Hip"]]))
        assert np.linalg.norm(ankle - knee) == pytest.approx(np.linalg.norm(targets[i[s + "Ankle"]] - targets[i[s + "Knee"]]))
        bend = math.acos(np.clip((knee - hip) @ (ankle - knee) / (np.linalg.norm(knee - hip) * np.linalg.norm(ankle - knee)), -1, 1))
        assert bend >= MIN_KNEE - 1e-6
    # a swing foot is left where the person has it (above the floor), the planted one defines the floor
    swing = place_feet(targets, floor, (True, False))
    assert swing[i["RAnkle"]] @ floor > swing[i["LAnkle"]] @ floor + 0.02


def test_planted_feet_keep_the_stance_and_shift_the_body():
    targets, floor = targets_and_floor(MOTION.positions[0])
    stance = np.array([0.0, 0.12, 0.0])
    shift = np.array([0.02, 0.0, 0.0])
    out = place_feet(targets, floor, (True, True), shift, stance)
    i = {t: k for k, t in enumerate(TARGETS)}
    d = out[i["LAnkle"]] - out[i["RAnkle"]]
    np.testing.assert_allclose(d - (d @ floor) * floor, stance - (stance @ floor) * floor, atol=1e-9)
    mid = 0.5 * (out[i["LAnkle"]] + out[i["RAnkle"]]) - 0.5 * (targets[i["LAnkle"]] + targets[i["RAnkle"]])
    np.testing.assert_allclose(mid - (mid @ floor) * floor, shift - (shift @ floor) * floor, atol=1e-9)


@pytest.fixture(scope="module")
def standing():
    targets, floor = targets_and_floor(MOTION.positions[0])
    q = solver().solve(place_feet(targets, floor, (True, True)), floor)
    return q


def test_the_estimate_from_sensors_matches_the_simulator(standing):
    sim = Simulation()
    m = sim.reset(standing)
    for _ in range(50):
        m = sim.step(standing, 0.01)
    state = Estimator(kinematics())(m.q, m.torso, m.fsr)
    truth = sim.data.subtree_com[sim.model.body("torso").id] - sim.data.xpos[sim.model.body("torso").id]
    np.testing.assert_allclose(state.com, truth, atol=2e-3)  # encoders + IMU only (hands and RHip coupling)
    assert state.loaded == (True, True)
    assert sum(state.load) == pytest.approx(1.0, abs=0.05)


def test_sag_compensation_brings_the_loaded_joints_to_their_targets(standing):
    robot = kinematics().robot
    compliance = Compliance(kinematics())
    sim = Simulation()
    legs = [robot.index(s + j) for s in "LR" for j in ("HipPitch", "KneePitch", "AnklePitch")]
    errors = []
    for compensate in (False, True):
        m = sim.reset(standing)
        command = compliance.compensate(standing, -1) if compensate else standing
        for _ in range(150):
            m = sim.step(command, 0.01)
        errors.append(np.abs(m.q[legs] - standing[legs]).max())
    assert errors[1] < 0.5 * errors[0]


def test_the_fall_detector():
    sim = Simulation()
    sim.reset(np.zeros(26))
    assert not sim.fallen()
    sim.data.qpos[3:7] = [math.cos(0.6), math.sin(0.6), 0, 0]  # tipped 69 deg about x
    sim.data.qpos[2] = 0.2
    import mujoco
    mujoco.mj_forward(sim.model, sim.data)
    assert sim.fallen()


def test_a_diverging_simulation_stops_with_an_error_instead_of_restarting(standing, tmp_path, monkeypatch):
    """MuJoCo answers a NaN or huge state by resetting the robot to its defaults and stepping on; the
    simulation must stop there (the CLI prints one line, exit 1), and a state saved before still loads."""
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to MUJOCO_LOG.TXT in the working directory
    sim = Simulation()
    sim.reset(standing)
    good = sim.save()
    sim.data.qvel[:] = 1e12  # what an unstable integration produces
    with pytest.raises(Diverged, match="diverged before t = 0.010 s"):
        sim.step(standing, 0.01)
    sim.load(good)
    m = sim.step(standing, 0.01)
    np.testing.assert_allclose(m.q, standing, atol=0.05)


def test_planted_legs_spread_under_a_leaning_torso_do_not_turn_the_pelvis():
    """NAO turns both legs with one HipYawPitch motor: a planted leg re-solved for a leaning torso over
    spread feet bends its knee about the axis a zero HipYawPitch gives (it bent about the torso's y axis,
    which asked for 4 deg of HipYawPitch here, and for up to 36 deg in the Bandai kick, which fell)."""
    targets, _ = targets_and_floor(MOTION.positions[0])
    lean = math.radians(30.0)
    floor = np.array([math.sin(lean), 0.0, math.cos(lean)])  # the torso pitched forward over the feet
    ik = solver()
    for shift in (np.array([0.0, 0.05, 0.0]), np.array([0.03, -0.06, 0.0])):
        out = place_feet(targets, floor, (True, True), shift, np.array([0.0, 0.14, 0.0]))
        q = ik.solve(out, floor)
        for s in "LR":
            assert abs(math.degrees(q[ik.robot.index(s + "HipYawPitch")])) < 1.0


def test_a_released_foot_never_comes_down_on_an_edge():
    """A swing leg spread wider than the ankle roll can flatten, its foot at the floor level: the balancer
    keeps its lowest sole corner at least `SWING_CLEARANCE` above the stance sole's plane, where the IK
    alone puts that corner into the floor (a foot landing so tipped the robot over onto it)."""
    from naomimic.balance.ankle import SWING_CLEARANCE, AnkleStrategy, Phase

    targets, floor = targets_and_floor(MOTION.positions[0])
    i = {t: k for k, t in enumerate(TARGETS)}
    forward, right = np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0])
    for side, out in (("L", 0.0), ("R", math.tan(math.radians(35.0)))):  # both ankles 15 cm below their hips,
        hip = targets[i[side + "Hip"]]  # the right one 35 deg out sideways; the knees bent forward
        thigh = np.linalg.norm(targets[i[side + "Knee"]] - hip)
        shin = np.linalg.norm(targets[i[side + "Ankle"]] - targets[i[side + "Knee"]])
        ankle = hip + 0.15 * (out * right - floor)
        d = np.linalg.norm(ankle - hip)
        along = (thigh**2 - shin**2 + d**2) / (2 * d)
        targets[i[side + "Ankle"]] = ankle
        targets[i[side + "Knee"]] = hip + along * (ankle - hip) / d + math.sqrt(thigh**2 - along**2) * forward
    kin = kinematics()
    estimator = Estimator(kin)

    def clearance(q):  # the right sole's lowest corner above the left sole's plane (m), by the encoders
        estimator(q, np.eye(3), np.zeros(8))
        return estimator.clearance(1)

    ik = solver()
    assert clearance(ik.solve(place_feet(targets, floor, (True, False)), floor)) < -0.005  # an edge in the floor
    balancer = AnkleStrategy(kin.robot)
    balancer.set_phase(Phase.SINGLE, 0)
    balancer.weight, balancer.side = 1.0, 0
    assert clearance(balancer.solve(ik, targets, floor, None)) >= SWING_CLEARANCE - 1e-3


def test_a_landing_foot_counts_as_down_only_on_the_floor(standing):
    """LAND ends (DOUBLE) once the landing foot's FSRs carry load and the encoders put its sole on the
    stance sole's plane: a loaded foot 3 cm up (one that rests on the other foot or touches the other
    leg) is not planted, and the weight must not shift onto it."""
    import dataclasses

    from naomimic.balance.ankle import LANDED, AnkleStrategy, Phase

    robot = load_robot()
    _, m = settled(standing)
    lifted = standing.copy()
    for joint, change in (("RHipPitch", -0.4), ("RKneePitch", 0.8), ("RAnklePitch", -0.4)):
        lifted[robot.index(joint)] += change
    estimator = Estimator(kinematics())
    estimator(lifted, m.torso, m.fsr)
    assert estimator.clearance(1) > 0.03
    assert estimator(m.q, m.torso, m.fsr).loaded[1] and estimator.clearance(1) < LANDED
    phases = []
    for q in (lifted, m.q):  # the same FSR readings, both feet loaded
        balancer = AnkleStrategy(robot)
        balancer.set_phase(Phase.LAND, 0)
        balancer.plan(Support.DOUBLE, dataclasses.replace(m, q=q), 0.01)
        phases.append(balancer.phase)
    assert phases == [Phase.LAND, Phase.DOUBLE]


def settled(standing: np.ndarray):
    """The robot standing still in ``standing``: its simulator and measurement."""
    sim = Simulation()
    m = sim.reset(standing)
    for _ in range(50):
        m = sim.step(standing, 0.01)
    return sim, m


def pitch_correction(m, q: np.ndarray, pitched_back: float, right: float) -> float:
    """The ankle pitch correction b (deg) a fresh balancer in double support gives the pose ``q`` when
    the torso's reading of ``m`` is pitched back by ``pitched_back`` (rad) and the right foot's FSRs read
    ``right`` of what they do."""
    import dataclasses

    from naomimic.balance.ankle import AnkleStrategy, Phase

    c, s = math.cos(pitched_back), math.sin(pitched_back)
    reading = dataclasses.replace(m, torso=np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]]) @ m.torso,
                                  fsr=m.fsr * np.repeat([1.0, right], 4))
    balancer = AnkleStrategy(load_robot())
    balancer.plan(Support.DOUBLE, reading, 0.0)
    assert balancer.phase == Phase.DOUBLE and balancer.status is None
    balancer.correct(q, 0.01)
    return math.degrees(balancer.status.correction[0])


def test_a_foot_that_carries_nothing_does_not_bound_the_ankle_corrections(standing):
    """The robot leaning back on both feet, the right ankle's pitch 1 deg from its lower limit: while
    the right foot carries weight, the pitch correction stops there (a planted leg must not leave its
    range); once its FSRs read nothing, the left leg, which bears the weight, leans on (the right ankle
    then stops at its limit in the safety layer). Bounded by the unloaded foot, the robot tipped
    backwards out of a deep squat."""
    sim, m = settled(standing)
    ankle = sim.robot.index("RAnklePitch")
    q = standing.copy()
    q[ankle] = sim.robot.lower[ankle] + math.radians(1.0)
    corrections = [pitch_correction(m, q, math.radians(8.0), right) for right in (1.0, 0.0)]
    assert corrections[0] == pytest.approx(-1.0, abs=1e-6)  # b < 0 lowers the ankles' pitch: moves the CoM ahead
    assert corrections[1] < -3.0


def test_on_both_feet_the_hips_pitch_range_bounds_the_ankle_correction(standing):
    """Both hip pitches 1 deg from their lower limit and the CoM well ahead: the pitch
    correction (which moves the hips by -b) stops there while both feet bear weight (a clipped hip
    pitches the torso with the legs: bvhTools' 240 s clip rocked into a fall so), but not once one foot
    carries nothing."""
    sim, m = settled(standing)
    q = standing.copy()
    for side in "LR":
        hip = sim.robot.index(side + "HipPitch")
        q[hip] = sim.robot.lower[hip] + math.radians(1.0)
    corrections = [pitch_correction(m, q, math.radians(-16.0), right) for right in (1.0, 0.0)]
    assert corrections[0] == pytest.approx(1.0, abs=1e-6)  # b > 0 raises the ankles: moves the CoM back
    assert corrections[1] > 3.0


class _Delegate:
    """A balancer that is not an `AnkleStrategy`: only `naomimic.balance.Balancer`'s members, passed on
    to one, each call counted."""

    def __init__(self, inner):
        self._inner, self.calls = inner, {"plan": 0, "solve": 0, "correct": 0}

    phase = property(lambda self: self._inner.phase)
    weight = property(lambda self: self._inner.weight)
    status = property(lambda self: self._inner.status)
    planned = property(lambda self: self._inner.planned)

    def plan(self, human, measurement, dt, weight):
        self.calls["plan"] += 1
        self._inner.plan(human, measurement, dt, weight)

    def solve(self, solver, targets, floor, previous):
        self.calls["solve"] += 1
        return self._inner.solve(solver, targets, floor, previous)

    def correct(self, q, dt):
        self.calls["correct"] += 1
        return self._inner.correct(q, dt)


def test_a_balancer_of_ones_own_plugs_in_through_the_balancer_calls_alone():
    """The closed loop needs nothing of its balancer beyond `Balancer`: wrapped so that nothing else is
    there, the ankle strategy imitates the one-leg stand exactly as it does unwrapped."""
    from naomimic.sim.loop import ankle_strategy, simulate

    wrapped = _Delegate(ankle_strategy(load_robot()))
    result, plain = simulate(MOTION, balancer=wrapped), simulate(MOTION)
    ticks = len(result.times)  # and the start: a plan and a solve to pose the robot, then one more plan
    assert wrapped.calls == {"plan": ticks + 2, "solve": ticks + 1, "correct": ticks}
    assert np.array_equal(result.command, plain.command) and not result.summary()["fell"]
    assert result.summary()["single_support_s_robot"] > 1.0
