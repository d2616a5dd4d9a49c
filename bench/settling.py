"""What bounds the step responses' settling: the ankle strategy against full-state controllers, one run.

    cd /work/main && .venv/bin/python bench/settling.py

The step-response experiment of bench/balance.py (`StepExperiment`: the robot settled in the phase, a
4 deg ankle tilt held 1 s, then released), with theta taken from the simulator's true CoM (its
horizontal offset from the settled CoM, over the CoM's height above the lowest sole, on the tested
axis), so that every row is measured alike. Per phase:
- the ankle strategy, gains as stored, through the safety layer as shipped (30 rad/s^2) and with its
  acceleration limit raised to 100 and 1000 rad/s^2;
- the baselines, two full-state controllers on one linear model and one cost, fed the true simulated
  state (which no robot has; the MPC also the state estimated from the readings). The model is the
  shipped balancer's (`naomimic.balance.linear.LinearModel`: MuJoCo's linearisation of the settled robot
  over one tick, the 11 leg servos' commands as its inputs, the joints' friction loss left out), and so is
  the cost per tick (`linear.POSITION_WEIGHT` on the GCoM's offset from the support's centre, and the rest),
  R /rad^2 on the command's offset from the settled one.
  - LQR: the cost's infinite-horizon optimum, its commands sent as they are (MuJoCo clips them to the
    joints' ranges, the servos' ctrlrange, and nothing else) or through the safety layer;
  - MPC: the shipped held pose's (`naomimic.balance.stance.MPC`): the same cost over `HORIZON` ticks, the
    LQR's cost-to-go after it, re-planned every tick (a QP, DAQP in one workspace) within the limits the
    safety layer keeps (0.8 x no-load speed, 30 rad/s^2, the joint ranges, the ankles' coupled ranges) and
    with the centre of pressure inside the support polygon's bounding rectangle in the sole's frame
    (`linear.MARGIN` of its half-size from the edges); a model without it plans torques that lift a sole's
    toes in 70 ms (the floor cannot pull). Here its commands go to the servos as planned, from the tilted
    start (the balancer's own stance mode is measured by bench/balance.py). It plans from the true state,
    or from the state estimated from the robot's readings: by the `DifferenceEstimator` (encoders, IMU orientation
    and gyro; velocities by one tick's difference) or by the `Kalman` filter on the model.
The ankle strategy and the MPC also run on a NAO's readings (`sim.sensors.NOISY`, `--sensors noisy`:
noise on the IMU, the encoders' steps, a tick late), the others on exact ones.
Reported: settling in the 2 % band, overshoot, whether it fell, the fastest commanded joint speed as a
multiple of NAO's no-load speed (the safety layer allows 0.8) and the largest commanded joint
acceleration (the safety layer allows 30 rad/s^2); then the time to solve the QPs of the MPC's run on the
true state, the same QPs replayed in order by its DAQP workspace, by DAQP from scratch and by Clarabel (an
interior-point solver) from scratch, and each one's largest difference from the workspace's plans.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable

import clarabel
import daqp
import mujoco
import numpy as np
import scipy.sparse as sparse

os.environ.setdefault("MUJOCO_GL", "egl")

from naomimic.balance.linear import DifferenceEstimator, Kalman, LinearModel  # noqa: E402
from naomimic.balance.stance import HORIZON, MPC  # noqa: E402
from naomimic.pipeline import Retargeter  # noqa: E402
from naomimic.safety import MAX_ACCELERATION, SafetyLayer  # noqa: E402
from naomimic.sim.sensors import IDEAL, NOISY, Sensors  # noqa: E402
from naomimic.sim.simulation import Measurement  # noqa: E402
from naomimic.sim.step_response import StepExperiment, StepResponse  # noqa: E402

from balance import TARGET  # noqa: E402

TILT = 4.0  # deg
DURATION = 3.0  # s after the release
ACCELERATIONS = (MAX_ACCELERATION, 100.0, 1000.0)  # rad/s^2
COMMAND_WEIGHTS = (1.0, 30.0)  # R, /rad^2
TIME_LIMIT = 0.005  # s per solve, for the MPC that must fit a 10 ms tick


class Judge:
    """theta of the true CoM from the settled one, and the commands' fastest joint speed and acceleration."""

    def __init__(self, experiment: StepExperiment):
        sim = experiment.sim
        experiment.restore()
        self.sim, self.phase, self.axis, self.dt = sim, experiment.phase, experiment.axis, 1.0 / experiment.rate
        self.torso = sim.model.body("torso").id
        self.com = sim.data.subtree_com[self.torso].copy()
        self.height = self.com[2] - sim.sole_heights().min()
        self.no_load = sim.robot.max_velocity

    def respond(self, tick: Callable[[], None]) -> tuple[StepResponse, float, float]:
        """The response of ``tick`` (one control tick each call, from the tilted start), its peak
        commanded speed (x no-load) and acceleration (rad/s^2)."""
        times, theta, speed, acceleration = [], [], 0.0, 0.0
        velocity = np.zeros_like(self.sim.command)  # the tilt is held still before the release
        for k in range(round(DURATION / self.dt)):
            before = self.sim.command.copy()
            tick()
            now = (self.sim.command - before) / self.dt
            speed = max(speed, float(np.max(np.abs(now) / self.no_load)))
            acceleration = max(acceleration, float(np.max(np.abs(now - velocity))) / self.dt)
            velocity = now
            times.append(k * self.dt)
            theta.append(math.atan2((self.sim.data.subtree_com[self.torso] - self.com)[self.axis], self.height))
            if self.sim.fallen():
                break
        response = StepResponse(self.phase, True, math.radians(TILT), np.array(times), np.array(theta),
                                self.sim.fallen())
        return response, speed, acceleration


def ankle_strategy(experiment: StepExperiment, acceleration: float) -> Callable[[], None]:
    """The shipped feedback from the tilted start, its safety layer limiting accelerations to ``acceleration``."""
    retargeter = experiment.tilted(tilt_deg=TILT)
    retargeter.balancer.feedback = True
    shipped = retargeter.safety
    retargeter.safety = SafetyLayer(experiment.sim.robot, max_acceleration=acceleration)
    retargeter.safety.reset(shipped.q, shipped.v)
    return lambda: experiment.tick(retargeter)


class Model(LinearModel):
    """The `LinearModel` about the robot settled in the experiment's phase (on the left sole on one leg),
    with the simulator's true state and a way to send it a command."""

    def __init__(self, experiment: StepExperiment):
        experiment.restore()
        super().__init__(experiment.sim, 1.0 / experiment.rate, 0 if experiment.phase.startswith("single") else -1)

    def state(self) -> np.ndarray:
        """x: the simulator's state now, from the settled one."""
        m, d, nv = self.sim.model, self.sim.data, self.sim.model.nv
        x = np.zeros(2 * nv)
        mujoco.mj_differentiatePos(m, x[:nv], 1.0, self.qpos, d.qpos)
        x[nv:] = d.qvel
        return x[self.keep]

    def send(self, u: np.ndarray) -> Measurement:
        """One tick of the settled command plus ``u`` on the legs, sent as it is; the reading after it."""
        command = self.command.copy()
        command[self.legs] += u
        command[self.hips[1]] = command[self.hips[0]]
        return self.sim.step(command, self.dt)


def lqr(model: Model, command_weight: float) -> np.ndarray:
    """K (11, n): the cost's optimal commands u = -K x."""
    _, R, P = model.cost(command_weight)
    A, B = model.A, model.B
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def lqr_ticks(experiment: StepExperiment, model: Model, K: np.ndarray, limited: bool) -> Callable[[], None]:
    """Ticks from the tilted start: u = -K x from the exact state, through the safety layer if ``limited``."""
    retargeter: Retargeter = experiment.tilted(tilt_deg=TILT)
    sim = experiment.sim

    def tick() -> None:
        command = model.command.copy()
        command[model.legs] -= K @ model.state()
        command[model.hips[1]] = command[model.hips[0]]
        sim.step(retargeter.safety(command, model.dt) if limited else command, model.dt)

    return tick


def mpc_ticks(mpc: MPC, experiment: StepExperiment, state: str) -> Callable[[], None]:
    """Ticks from the tilted start, re-planned each tick from the ``state`` "true" (the simulator's),
    "differences" (the `DifferenceEstimator`'s) or "filtered" (the `Kalman` filter's, for the simulation's sensor
    model); where a QP has no solution, the last plan goes on."""
    model = mpc.model
    experiment.tilted(tilt_deg=TILT)
    measurement = experiment.m
    last = model.sim.command[model.legs] - model.command[model.legs]  # held: before = last
    estimate = {"true": lambda _: model.state(), "differences": DifferenceEstimator(model),
                "filtered": Kalman(model, model.sim.sensors.model, last)}[state]
    sent = [last, last]
    plan: list[np.ndarray] = []

    def tick() -> None:
        nonlocal plan, measurement
        fresh = mpc.plan(estimate(measurement), sent[-1], sent[-2])
        plan = list(fresh) if fresh is not None else plan[1:] or [sent[-1]]
        u = plan[0]
        measurement = model.send(u)
        if state == "filtered":
            estimate.sent(u)
        sent.append(u)
        del sent[0]

    return tick


READINGS = {"exact readings": IDEAL, "a NAO's readings": NOISY}


def solver_table(phase: str, mpc: MPC, problems: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> list[str]:
    """Rows of the solve times of the same QPs (``problems``, in the order a run solved them) by three
    solvers, and each one's largest difference from the workspace's plans."""
    n = mpc.hessian.shape[0]
    upper_triangle = sparse.csc_matrix(np.triu(mpc.hessian))
    stacked = sparse.csc_matrix(np.vstack([np.eye(n), mpc.rows, -np.eye(n), -mpc.rows]))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    cone = [clarabel.NonnegativeConeT(stacked.shape[0])]
    workspace = daqp.Model()

    def clarabel_solve(linear: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
        solver = clarabel.DefaultSolver(upper_triangle, linear, stacked, np.concatenate([upper, -lower]), cone,
                                        settings)
        return np.array(solver.solve().x)

    def daqp_solve(linear: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
        return np.asarray(daqp.solve(mpc.hessian, linear, mpc.rows, upper, lower)[0])

    def workspace_solve(linear: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
        workspace.update(f=linear, bupper=upper, blower=lower)
        return np.asarray(workspace.solve()[0])

    linear, upper, lower = problems[0]
    workspace.setup(mpc.hessian, linear, mpc.rows, upper, lower)
    solvers = {"DAQP, one workspace (the Hessian factorised once, each QP from the last one's active set)":
               workspace_solve, "DAQP, each QP from scratch": daqp_solve,
               "Clarabel (interior point), each QP from scratch": clarabel_solve}
    plans, rows = {}, []
    for name, solve in solvers.items():
        times = []
        for problem in problems:
            started = time.perf_counter()
            plans.setdefault(name, []).append(solve(*problem))
            times.append(time.perf_counter() - started)
        times = 1e3 * np.array(times)
        apart = max(float(np.max(np.abs(a - b))) for a, b in zip(plans[name], next(iter(plans.values()))))
        rows.append(f"| {phase} | {name} | {len(problems)} | {np.median(times):.2f} | {np.percentile(times, 90):.2f} "
                    f"| {times.max():.1f} | {apart:.1e} |")
    return rows


def table() -> list[str]:
    rows = ["| phase | controller | state from | commands | settling (s) | overshoot | fell "
            "| peak command speed (x no-load) | peak command acceleration (rad/s^2) | MPC solve: median / max (ms) "
            "| target (s) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    solves = ["| phase | solver | QPs | median (ms) | 90th percentile (ms) | max (ms) "
              "| largest difference from the workspace's plans (rad) |", "|---|---|---|---|---|---|---|"]
    planned = "planned within the limits, sent as planned"
    mpc_name = f"MPC, R = 1, {HORIZON} ticks"
    for phase, target in TARGET.items():
        experiment = StepExperiment(phase)
        judge, model = Judge(experiment), Model(experiment)
        gains = {r: lqr(model, r) for r in COMMAND_WEIGHTS}
        mpc, limited = MPC(model, record=True), MPC(model, time_limit=TIME_LIMIT)
        runs = [("ankle strategy (PID)", readings, f"safety layer, {a:g} rad/s^2",
                 lambda a=a: ankle_strategy(experiment, a), sensors) for readings, sensors in READINGS.items()
                for a in (ACCELERATIONS if sensors is IDEAL else ACCELERATIONS[:1])]
        runs += [(f"LQR, R = {r:g}", "the true state", "safety layer" if limited else "unlimited",
                  lambda r=r, limited=limited: lqr_ticks(experiment, model, gains[r], limited), IDEAL)
                 for r in COMMAND_WEIGHTS for limited in (False, True)]
        runs += [(mpc_name, "the true state", planned, lambda: mpc_ticks(mpc, experiment, "true"), IDEAL)]
        runs += [(mpc_name, f"{readings}, {way}", planned, lambda state=state: mpc_ticks(mpc, experiment, state),
                  sensors)
                 for readings, sensors in READINGS.items()
                 for way, state in (("one-tick differences", "differences"), ("Kalman filter", "filtered"))
                 if sensors is NOISY or state == "differences"]
        runs += [(f"{mpc_name}, {1e3 * TIME_LIMIT:g} ms per solve", "a NAO's readings, Kalman filter",
                  "planned within the limits (the last plan where a solve runs out), sent as planned",
                  lambda: mpc_ticks(limited, experiment, "filtered"), NOISY)]
        for controller, state, commands, start, sensors in runs:
            experiment.sim.sensors = Sensors(sensors)
            solved, timed = len(mpc.problems), (len(mpc.solves), len(limited.solves))
            r, speed, acceleration = judge.respond(start())
            times = 1e3 * np.array(mpc.solves[timed[0]:] + limited.solves[timed[1]:])
            solve = f"{np.median(times):.2f} / {times.max():.1f}" if len(times) else "-"
            rows.append(f"| {phase} | {controller} | {state} | {commands} | {r.settling_time:.2f} "
                        f"| {100 * r.overshoot:.0f} % | {'yes' if r.fell else 'no'} | {speed:.1f} | {acceleration:.0f} "
                        f"| {solve} | <= {target} |")
            if state == "the true state" and controller == mpc_name:
                problems = mpc.problems[solved:]
        experiment.sim.sensors = Sensors(IDEAL)
        solves += solver_table(phase, mpc, problems)
    caption = f"The MPC's QPs ({model.dt * 1e3:.0f} ms ticks), those of its run on the true state:"
    return rows + ["", caption, ""] + solves


if __name__ == "__main__":
    print("\n".join(table()))
