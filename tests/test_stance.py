"""The held pose's MPC: the linear model against the simulator, when it engages and hands back, what it
settles, and that its commands pass the safety layer as planned and within every limit."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from naomimic.balance.linear import LEGS, DifferenceEstimator, Kalman, LinearModel
from naomimic.pipeline import Retargeter
from naomimic.robot.description import load_robot
from naomimic.robot.limits import within_limits
from naomimic.safety import MAX_ACCELERATION, SPEED_FRACTION
from naomimic.sim.loop import CONTROL_RATE, ankle_strategy, simulate, start
from naomimic.sim.sensors import IDEAL, NOISY
from naomimic.sim.simulation import Simulation
from naomimic.sim.step_response import StepExperiment
from naomimic.sources.builtin import builtin_motion

DT = 1.0 / CONTROL_RATE
ROBOT = load_robot()


@pytest.fixture(scope="module")
def settled():
    """The robot standing in the built-in motion's first pose, settled at rest for 1 s, and its model."""
    sim = Simulation()
    frame = builtin_motion(segments=("stand",)).positions[0]
    start(sim, Retargeter(balancer=ankle_strategy(sim.robot, held=False)), frame)
    command = sim.command.copy()
    for _ in range(100):
        sim.step(command, DT)
    return sim, LinearModel(sim, DT)


def test_the_linear_model_predicts_the_simulator_over_a_tick(settled):
    """From rest, a step of 0.02 rad on both ankle pitches: the model's state after five ticks is the
    simulator's (read by the estimator from exact readings) to within 0.05 rad/s and 1 mm of GCoM."""
    sim, model = settled
    saved = sim.save()
    estimator = DifferenceEstimator(model)
    estimator(sim.measure())
    u = np.zeros(len(LEGS))
    u[[LEGS.index("LAnklePitch"), LEGS.index("RAnklePitch")]] = 0.02
    command = model.command.copy()
    command[model.legs] += u
    x = estimator(sim.measure())
    for _ in range(5):
        measured = estimator(sim.step(command, DT))
        x = model.A @ x + model.B @ u
    sim.load(saved)
    n = len(x) // 2 - 1  # the positions kept: nv - 2, then the velocities
    assert np.abs(x[n:] - measured[n:]).max() < 0.05
    assert np.abs(model.gcom @ (x - measured)).max() < 1e-3


def test_the_filter_follows_exact_readings(settled):
    """With exact readings the Kalman filter's state is the estimator's, to 1e-4 (positions) at rest."""
    sim, model = settled
    kalman = Kalman(model, IDEAL, np.zeros(len(LEGS)))
    estimate = DifferenceEstimator(model)
    saved = sim.save()
    for _ in range(20):
        m = sim.step(model.command, DT)
        x = kalman(m)
        kalman.sent(np.zeros(len(LEGS)))
    sim.load(saved)
    n = len(x) // 2 - 1
    assert np.abs(x[:n] - estimate(m)[:n]).max() < 1e-4


@pytest.fixture(scope="module")
def held_then_waving():
    """3 s standing still, then the built-in wave: per tick, whether the command was the MPC's plan, as the
    balancer's status reports it."""
    motion = builtin_motion(segments=("stand", "stand", "wave"))
    balancer = ankle_strategy(ROBOT)
    planned = []
    result = simulate(motion, balancer=balancer, on_tick=lambda sim, status: planned.append(balancer.planned))
    assert [status.planned for status in result.status] == planned
    return result, balancer, np.array(planned)


def test_the_mpc_engages_once_the_pose_holds_and_hands_back_when_it_moves(held_then_waving):
    result, balancer, planned = held_then_waving
    assert not result.fell
    assert len(balancer.stance_mode.engaged_at) >= 1
    assert 1.0 <= balancer.stance_mode.engaged_at[0] <= 2.5  # a hold of 1 s, once the start's sway is over
    assert not planned[: round(1.0 / DT)].any()  # not before a hold
    assert planned[round(2.5 / DT): round(3.0 / DT)].all()  # the robot held still: the plans run
    waving = (result.times > 4.0) & (result.times < 6.0)
    assert not planned[waving].any()  # the arm moves: the PIDs balance


def test_the_mpcs_commands_keep_every_limit(held_then_waving):
    """Within the joint and coupled ranges, the speed and the acceleration limits, the plans' ticks too."""
    result, _, _ = held_then_waving
    v = np.diff(result.command, axis=0) / DT
    assert within_limits(result.command, ROBOT).all()
    assert np.all(np.abs(v) <= ROBOT.max_velocity * SPEED_FRACTION + 1e-9)
    assert np.all(np.abs(np.diff(v, axis=0)) <= MAX_ACCELERATION * DT + 1e-6)


@pytest.mark.parametrize("phase", ["double", "single-pitch", "single-roll"])
def test_the_mpc_settles_a_tilt_sooner_than_the_pids_and_takes_the_pushes(phase):
    """The seed's experiment with the balancer as shipped (the MPC engages while the robot settles) and
    with the PIDs alone: it settles sooner, within 0.5 s, with at most 10 % overshoot; it takes both pushes
    standing, swinging no more than 10 % further than the PIDs (on one leg less far)."""
    held, pids = StepExperiment(phase, held=True), StepExperiment(phase)
    mpc, pid = held.run(), pids.run()
    assert not mpc.fell and mpc.settling_time <= 0.5 and mpc.overshoot <= 0.1
    assert mpc.settling_time < 0.8 * pid.settling_time
    for side in (0, 1):
        pushed, against = held.push(side=side), pids.push(side=side)
        assert not pushed.fell
        assert pushed.peak < (1.1 if phase == "double" else 1.0) * against.peak


def test_the_filter_takes_the_torso_tilt_from_the_legs_not_the_imu_alone(settled):
    """The robot at rest, its IMU off by 0.5 deg in roll (a NAO's orientation noise), its encoders still: the
    soles stay on the floor (the model's contacts, and the filter's flat-sole measurement), so the filter's
    torso tilts by less than a tenth of the IMU's error, and the GCoM by < 0.3 mm (the IMU's tilt alone would
    move it ~3 mm)."""
    sim, model = settled
    kalman = Kalman(model, NOISY, np.zeros(len(LEGS)))
    m = sim.measure()
    error = math.radians(0.5)
    tilted = dataclasses.replace(m, torso=m.torso @ Rotation.from_rotvec([error, 0.0, 0.0]).as_matrix())
    for _ in range(100):
        x = kalman(tilted)
        kalman.sent(np.zeros(len(LEGS)))
    assert abs(x[1]) < 0.1 * error  # the positions: the torso's height, its rotation (x, y, z), the joints
    assert np.abs(model.gcom @ x).max() < 3e-4


@pytest.mark.parametrize("seed", [18, 21])
def test_on_a_naos_readings_the_mpc_takes_a_push_on_one_leg(seed):
    """The one-leg roll push towards +y, the balancer as shipped, on a NAO's noisy readings: the robot stands.
    These are two of the noise seeds on which the filter, before it measured the soles flat and predicted
    with the joints' friction, fell (docs/balance-experiments.md)."""
    experiment = StepExperiment("single-roll", held=True, sensors=dataclasses.replace(NOISY, seed=seed))
    assert not experiment.push(side=1).fell
