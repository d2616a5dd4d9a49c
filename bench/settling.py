"""What bounds the step responses' settling: the ankle strategy against full-state controllers, one run.

    cd /work/main && .venv/bin/python bench/settling.py

The step-response experiment of bench/balance.py (`StepExperiment`: the robot settled in the phase, a
4 deg ankle tilt held 1 s, then released), with theta taken from the simulator's true CoM (its
horizontal offset from the settled CoM, over the CoM's height above the lowest sole, on the tested
axis), so that every row is measured alike. Per phase:
- the ankle strategy, gains as stored, through the safety layer as shipped (30 rad/s^2) and with its
  acceleration limit raised to 100 and 1000 rad/s^2;
- the baselines, two full-state controllers on one linear model and one cost, fed the true simulated
  state (which no robot has; the MPC also the state estimated from the readings). The model: MuJoCo's
  linearisation of the settled robot over one tick (`mujoco.mjd_transitionFD` per physics step, the
  command held over the tick's steps: A^s, sum A^i B),
  the 11 leg servos' commands as its inputs, the joints' friction loss left out (linearised at rest it
  acts as a stiff damper, and the model then misses the first tick's velocities by ~0.01 rad/s and its
  fifth's by ~0.14), the base's horizontal position, on which nothing depends, left out. The cost per
  tick: POSITION_WEIGHT on the GCoM's offset from the support's centre, 100 /(m/s)^2 on its velocity,
  1 /(rad/s)^2 on the torso's rotation rate and every joint's, 1e-3 /rad^2 on the joints' positions,
  R /rad^2 on the command's offset from the settled one.
  - LQR: the cost's infinite-horizon optimum, its commands sent as they are (MuJoCo clips them to the
    joints' ranges, the servos' ctrlrange, and nothing else) or through the safety layer;
  - MPC: the same cost over a HORIZON of ticks, the LQR's cost-to-go after it, re-planned every tick
    (a QP, DAQP in one workspace) within the limits the safety layer keeps (0.8 x no-load speed, 30 rad/s^2,
    the joint ranges, the ankles' coupled ranges) and with the centre of pressure inside the support
    polygon's bounding rectangle in the sole's frame, MARGIN of its half-size from the edges. The centre of
    pressure is linear in the state:
    p = c + (-dL_y/dt, dL_x/dt) / (m g) in the floor's axes, with c the CoM and L the angular momentum
    about the support's centre on the floor; a model without it plans torques that lift a sole's toes
    in 70 ms (the floor cannot pull). Its commands go to the servos as planned. It plans from the true
    state, or from the state estimated from the robot's readings: by the `Estimator` (encoders, IMU
    orientation and gyro; velocities by one tick's difference) or by a `Kalman` filter on the model.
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
from collections import deque
from collections.abc import Callable

import clarabel
import daqp
import mujoco
import numpy as np
import scipy.linalg
import scipy.sparse as sparse

os.environ.setdefault("MUJOCO_GL", "egl")

from naomimic.pipeline import Retargeter  # noqa: E402
from naomimic.robot.limits import coupled_range, coupled_tables  # noqa: E402
from naomimic.safety import MAX_ACCELERATION, SPEED_FRACTION, SafetyLayer  # noqa: E402
from naomimic.sim.sensors import IDEAL, NOISY, SensorModel, Sensors  # noqa: E402
from naomimic.sim.simulation import Measurement  # noqa: E402
from naomimic.sim.step_response import StepExperiment, StepResponse  # noqa: E402

from balance import TARGET  # noqa: E402

TILT = 4.0  # deg
DURATION = 3.0  # s after the release
ACCELERATIONS = (MAX_ACCELERATION, 100.0, 1000.0)  # rad/s^2
COMMAND_WEIGHTS = (1.0, 30.0)  # R, /rad^2
POSITION_WEIGHT = 7e4  # /m^2, on the GCoM's offset
HORIZON = 30  # ticks
MARGIN = 0.1  # of the support rectangle's half-size
TIME_LIMIT = 0.005  # s per solve, for the MPC that must fit a 10 ms tick
PROCESS_NOISE = (1e-4, 1e-3)  # the Kalman filter's model error per tick: positions (rad, m), velocities (/s)
GRAVITY = 9.81  # m/s^2
# the controllers' inputs: RHipYawPitch follows LHipYawPitch (one motor)
LEGS = ("LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll",
        "RHipRoll", "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll")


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


class Model:
    """The linear model about the robot settled in the experiment's phase, over one tick: x' = A x + B u,
    x the state's offset from the settled one (tangent space, the base's horizontal position left out),
    u the leg commands' offset from the settled ones; the GCoM's offset from the support's centre
    ``gcom`` x (m, the sole frame), and the centre of pressure's, ``cop0`` + ``gcom`` x + ``cop_rate``
    (x' - x), to be kept within [``lower``, ``upper``]."""

    def __init__(self, experiment: StepExperiment):
        sim = experiment.sim
        m, d = sim.model, sim.data
        experiment.restore()
        self.sim, self.dt = sim, 1.0 / experiment.rate
        self.qpos, self.command = d.qpos.copy(), sim.command.copy()
        names = sim.robot.joint_names
        self.legs = [names.index(n) for n in LEGS]
        self.hips = names.index("LHipYawPitch"), names.index("RHipYawPitch")
        nv, steps = m.nv, round(self.dt / m.opt.timestep)
        self.keep = np.r_[2:2 * nv]
        A, B = np.zeros((2 * nv, 2 * nv)), np.zeros((2 * nv, m.nu))
        saved = sim.save()
        flags = m.opt.disableflags
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
        mujoco.mjd_transitionFD(m, d, 1e-6, True, A, B, None, None)
        m.opt.disableflags = flags
        sim.load(saved)
        B = B[:, [m.actuator(n).id for n in LEGS]]
        keep = np.ix_(self.keep, self.keep)
        self.A = np.linalg.matrix_power(A, steps)[keep]
        self.B = (sum(np.linalg.matrix_power(A, i) for i in range(steps)) @ B)[self.keep]
        self._support(experiment.phase.startswith("single"))

    def _support(self, single: bool) -> None:
        """The GCoM's and the centre of pressure's rows, and the support rectangle, at the settled state."""
        m, d = self.sim.model, self.sim.data
        nv = m.nv
        soles = ("LSole",) if single else ("LSole", "RSole")
        frame = d.site_xmat[m.site("LSole").id].reshape(3, 3)[:2, :2]
        corners = np.vstack([(d.site_xpos[m.site(s).id][:2] + self.sim.robot.sole_corners(s[0])
                              @ d.site_xmat[m.site(s).id].reshape(3, 3)[:2, :2].T) @ frame for s in soles])
        lower, upper = corners.min(axis=0), corners.max(axis=0)
        centre, half = (lower + upper) / 2, (upper - lower) / 2
        self.lower, self.upper = -(1.0 - MARGIN) * half, (1.0 - MARGIN) * half
        origin = np.append(frame @ centre, d.site_xpos[m.site("LSole").id][2])
        com, sole = np.zeros((3, nv)), np.zeros((3, nv))
        mujoco.mj_jacSubtreeCom(m, d, com, m.body("torso").id)
        for name in soles:
            J = np.zeros((3, nv))
            mujoco.mj_jacSite(m, d, J, None, m.site(name).id)
            sole += J / len(soles)
        momentum, jp, jr = np.zeros((3, nv)), np.zeros((3, nv)), np.zeros((3, nv))
        for body in range(1, m.nbody):  # L_O = sum m_i (r_i - O) x v_i + I_i w_i
            mujoco.mj_jacBodyCom(m, d, jp, jr, body)
            r, R = d.xipos[body] - origin, d.ximat[body].reshape(3, 3)
            skew = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
            momentum += m.body_mass[body] * skew @ jp + R @ np.diag(m.body_inertia[body]) @ R.T @ jr
        weight = self.sim.robot.total_mass * GRAVITY
        self.jacobian = frame.T @ (com - sole)[:2]  # (2, nv): the GCoM's offset
        rate = frame.T @ np.vstack([-momentum[1], momentum[0]]) / (weight * self.dt)
        self.gcom = np.hstack([self.jacobian, np.zeros((2, nv))])[:, self.keep]
        self.cop_rate = np.hstack([np.zeros((2, nv)), rate])[:, self.keep]
        self.cop0 = frame.T @ d.subtree_com[m.body("torso").id][:2] - centre

    def state(self) -> np.ndarray:
        """x: the simulator's state now, from the settled one."""
        m, d, nv = self.sim.model, self.sim.data, self.sim.model.nv
        x = np.zeros(2 * nv)
        mujoco.mj_differentiatePos(m, x[:nv], 1.0, self.qpos, d.qpos)
        x[nv:] = d.qvel
        return x[self.keep]

    def cost(self, command_weight: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Q, R, P): the cost's weights per tick (module docstring) and the infinite horizon's
        cost-to-go x' P x."""
        nv, J = self.sim.model.nv, self.jacobian
        Q = np.zeros((2 * nv, 2 * nv))
        Q[:nv, :nv] = POSITION_WEIGHT * J.T @ J
        Q[nv:, nv:] = 100.0 * J.T @ J
        Q[nv + 3:, nv + 3:] += np.eye(nv - 3)
        Q[6:nv, 6:nv] += 1e-3 * np.eye(nv - 6)
        Q = Q[np.ix_(self.keep, self.keep)]
        R = command_weight * np.eye(len(LEGS))
        return Q, R, scipy.linalg.solve_discrete_are(self.A, self.B, Q, R)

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


class Estimator:
    """The model's state from what a NAO measures: the joints from the encoders, the torso's orientation
    from the IMU, the base placed so that the support's soles stay where they settled (the feet do not
    slide), the velocities by one tick's difference, except the torso's rotation rate: the gyro's."""

    def __init__(self, model: Model, single: bool):
        m = model.sim.model
        self.model, self.data = model, mujoco.MjData(m)
        names = model.sim.robot.joint_names
        self.joints = [i for i, n in enumerate(names) if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) >= 0]
        self.qpos = np.array([m.joint(names[i]).qposadr[0] for i in self.joints])
        self.soles = [m.site(s).id for s in (("LSole",) if single else ("LSole", "RSole"))]
        self.data.qpos[:] = model.qpos
        mujoco.mj_kinematics(m, self.data)
        self.anchor = self.data.site_xpos[self.soles].mean(axis=0)
        self.previous: np.ndarray | None = None

    def __call__(self, measurement: Measurement) -> np.ndarray:
        """x from one `Measurement`."""
        m, d, model = self.model.sim.model, self.data, self.model
        nv = m.nv
        d.qpos[self.qpos] = measurement.q[self.joints]
        mujoco.mju_mat2Quat(d.qpos[3:7], measurement.torso.ravel())
        d.qpos[:3] = 0.0
        mujoco.mj_kinematics(m, d)
        d.qpos[:3] = self.anchor - d.site_xpos[self.soles].mean(axis=0)
        x = np.zeros(2 * nv)
        mujoco.mj_differentiatePos(m, x[:nv], 1.0, model.qpos, d.qpos)
        if self.previous is not None:
            mujoco.mj_differentiatePos(m, x[nv:], model.dt, self.previous, d.qpos)
        x[nv + 3:nv + 6] = measurement.gyro
        self.previous = d.qpos.copy()
        return x[model.keep]


class MPC:
    """The cost over ``HORIZON`` ticks plus the cost-to-go P, within the limits, as a condensed QP in the
    commands U = (u_0 .. u_N-1): the predictions X = Phi x0 + G U. Constraints: the joint ranges (simple
    bounds), speed |u_k - u_k-1| <= v_max dt, acceleration |u_k - 2 u_k-1 + u_k-2| <= a_max dt^2, the ankles'
    coupled ranges (AnkleRoll at AnklePitch, linearised: `_coupled`), and the centre of pressure
    p_k = p0 + C x_k + D (x_k+1 - x_k) within the support rectangle. Solved by DAQP (a dual active-set solver
    for dense QPs) in one workspace: the Hessian is factorised once, and each tick updates the linear term
    and the bounds and starts from the last tick's active set. Every QP solved is kept (``problems``) for
    `solver_table`. A ``time_limit`` (s) stops a solve that runs over it: that tick the last plan goes on."""

    def __init__(self, model: Model, command_weight: float = 1.0, time_limit: float | None = None):
        self.model, self.time_limit = model, time_limit
        A, B, N = model.A, model.B, HORIZON
        n, m = B.shape
        Q, R, P = model.cost(command_weight)
        powers = [np.eye(n)]
        for _ in range(N):
            powers.append(A @ powers[-1])
        Phi = np.vstack(powers[1:])
        G = np.zeros((N * n, N * m))
        for k in range(N):
            for j in range(k + 1):
                G[k * n:(k + 1) * n, j * m:(j + 1) * m] = powers[k - j] @ B
        weights = [Q] * (N - 1) + [P]  # per predicted state; their block-diagonal matrix, applied by blocks
        weighted = np.vstack([W @ G[k * n:(k + 1) * n] for k, W in enumerate(weights)])
        hessian = G.T @ weighted + np.kron(np.eye(N), R)
        self.hessian = (hessian + hessian.T) / 2
        self.linear = weighted.T @ Phi  # q = linear @ x0 (the weights are symmetric)
        # x_k for k = 0 .. N-1 (x_0 = x0): the rows before the last of Phi, G
        before_Phi = np.vstack([np.eye(n), Phi[:-n]])
        before_G = np.vstack([np.zeros((n, N * m)), G[:-n]])
        C, D = model.gcom - model.cop_rate, model.cop_rate
        self.cop_x = np.kron(np.eye(N), C) @ before_Phi + np.kron(np.eye(N), D) @ Phi
        cop_u = np.kron(np.eye(N), C) @ before_G + np.kron(np.eye(N), D) @ G
        first = np.eye(N) - np.eye(N, k=-1)
        coupled, self.coupled = self._coupled(model)
        self.rows = np.vstack([np.kron(first, np.eye(m)), np.kron(first @ first, np.eye(m)), coupled, cop_u])
        robot, legs = model.sim.robot, model.legs
        dt = model.dt
        self.speed = np.tile(robot.max_velocity[legs] * SPEED_FRACTION * dt, N)
        self.acceleration = np.full(N * m, MAX_ACCELERATION * dt * dt)
        self.range = (np.tile(robot.lower[legs] - model.command[legs], N),
                      np.tile(robot.upper[legs] - model.command[legs], N))
        self.cop = (np.tile(model.lower - model.cop0, N), np.tile(model.upper - model.cop0, N))
        self.workspace: daqp.Model | None = None
        self.solves: list[float] = []
        self.problems: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def qp(self, x0: np.ndarray, last: np.ndarray, before: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(linear term, upper, lower bounds: the ranges', then the rows'), from the state ``x0`` and the last
        two commands sent (``last``, ``before`` it)."""
        m = len(last)
        # the first and second differences' terms in the commands already sent: u_0 - last, u_0 - 2 last + before,
        # u_1 - 2 u_0 + last
        step, turn = np.zeros_like(self.speed), np.zeros_like(self.speed)
        step[:m] = last
        turn[:m], turn[m:2 * m] = 2.0 * last - before, -last
        cop = self.cop_x @ x0
        upper = np.concatenate([self.range[1], step + self.speed, turn + self.acceleration, self.coupled[1],
                                self.cop[1] - cop])
        lower = np.concatenate([self.range[0], step - self.speed, turn - self.acceleration, self.coupled[0],
                                self.cop[0] - cop])
        return self.linear @ x0, upper, lower

    @staticmethod
    def _coupled(model: Model) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """Rows and bounds that keep each AnkleRoll within its range at its AnklePitch (`coupled_tables`),
        the range's edges linearised about the settled command: lo(p0) + lo' dp <= r0 + dr <= hi(p0) + hi' dp
        as (dr - lo' dp) >= lo(p0) - r0 and (dr - hi' dp) <= hi(p0) - r0, every tick, one row per edge."""
        robot, c, m, N = model.sim.robot, model.command, len(LEGS), HORIZON
        rows, lower, upper = [], [], []
        for (leader, follower), table in coupled_tables(robot).items():
            if leader not in LEGS:
                continue
            p0, r0, h = c[robot.index(leader)], c[robot.index(follower)], 1e-3
            edges = [coupled_range(table, p) for p in (p0 - h, p0, p0 + h)]
            for edge in (0, 1):
                slope = (edges[2][edge] - edges[0][edge]) / (2 * h)
                row = np.zeros(m)
                row[LEGS.index(follower)], row[LEGS.index(leader)] = 1.0, -slope
                rows.append(row)
                bound = edges[1][edge] - r0
                lower.append(bound if edge == 0 else -np.inf)
                upper.append(bound if edge == 1 else np.inf)
        rows = np.kron(np.eye(N), np.array(rows))
        return rows, (np.tile(lower, N), np.tile(upper, N))

    def plan(self, x0: np.ndarray, last: np.ndarray, before: np.ndarray) -> np.ndarray | None:
        """U (N, m) from the state ``x0`` and the last two commands sent; None if the QP has no solution."""
        linear, upper, lower = self.qp(x0, last, before)
        self.problems.append((linear, upper, lower))
        if self.workspace is None:  # the Hessian's factorisation, once: not a tick's work
            self.workspace = daqp.Model()
            self.workspace.setup(self.hessian, linear, self.rows, upper, lower)
            if self.time_limit is not None:
                self.workspace.settings = {"time_limit": self.time_limit}
        started = time.perf_counter()
        self.workspace.update(f=linear, bupper=upper, blower=lower)
        x, _, status, _ = self.workspace.solve()
        self.solves.append(time.perf_counter() - started)
        return np.asarray(x).reshape(-1, len(last)) if status >= 1 else None

    def ticks(self, experiment: StepExperiment, state: str) -> Callable[[], None]:
        """Ticks from the tilted start, re-planned each tick from the ``state`` "true" (the simulator's),
        "differences" (the `Estimator`'s) or "filtered" (the `Kalman` filter's, for the simulation's sensor
        model); where a QP has no solution, the last plan goes on."""
        model = self.model
        experiment.tilted(tilt_deg=TILT)
        single = experiment.phase.startswith("single")
        measurement = experiment.m
        last = model.sim.command[model.legs] - model.command[model.legs]  # held: before = last
        estimate = {"true": lambda _: model.state(), "differences": Estimator(model, single),
                    "filtered": Kalman(model, single, model.sim.sensors.model, last)}[state]
        sent = [last, last]
        plan: list[np.ndarray] = []

        def tick() -> None:
            nonlocal plan, measurement
            fresh = self.plan(estimate(measurement), sent[-1], sent[-2])
            plan = list(fresh) if fresh is not None else plan[1:] or [sent[-1]]
            u = plan[0]
            measurement = model.send(u)
            if state == "filtered":
                estimate.sent(u)
            sent.append(u)
            del sent[0]

        return tick


class Kalman:
    """The model's state from readings that are noisy and ``latency`` ticks late: a steady-state Kalman
    filter on the linear model. It measures what the `Estimator` makes of a reading (the torso's height and
    orientation, the joints) and the gyro's rate: y = C x + v, with v's standard deviations the sensor
    model's (orientation; the height through a 0.3 m lever on it; the encoders' step / sqrt 12; gyro), and
    the model's own error taken as white noise of `PROCESS_NOISE` per tick on the positions and on the
    velocities. Each reading corrects the estimate of the state it measured, which is then predicted
    through the commands sent since it (x' = A x + B u)."""

    def __init__(self, model: Model, single: bool, sensors: SensorModel, held: np.ndarray):
        self.model, self.estimator = model, Estimator(model, single)
        A, n = model.A, model.A.shape[0]
        self.positions = positions = model.sim.model.nv - 2  # the torso's height and rotation, the joints
        C = np.zeros((positions + 3, n))
        C[:positions, :positions] = np.eye(positions)
        C[positions:, positions + 3:positions + 6] = np.eye(3)  # the gyro: the torso's rate
        floor = 1e-6  # of each deviation: exact readings would make the gain singular
        deviation = np.r_[0.3 * sensors.orientation_noise, np.full(3, sensors.orientation_noise),
                          np.full(positions - 4, sensors.encoder_resolution / math.sqrt(12.0)),
                          np.full(3, sensors.gyro_noise)]
        noise = np.diag(np.maximum(deviation, floor) ** 2)
        process = np.diag(np.r_[np.full(positions, PROCESS_NOISE[0]), np.full(n - positions, PROCESS_NOISE[1])] ** 2)
        P = scipy.linalg.solve_discrete_are(A.T, C.T, process, noise)
        self.C, self.gain = C, P @ C.T @ np.linalg.inv(C @ P @ C.T + noise)
        self.since = deque([held] * sensors.latency)  # the commands sent after the state the next reading measures
        self.prior: np.ndarray | None = None
        self.posterior = np.zeros(n)

    def __call__(self, measurement: Measurement) -> np.ndarray:
        """x now, from one `Measurement` (the state ``latency`` ticks ago)."""
        z = self.estimator(measurement)
        y = np.r_[z[:self.positions], z[self.positions + 3:self.positions + 6]]
        if self.prior is None:  # the first reading: the robot is held still
            self.prior = np.r_[z[:self.positions], np.zeros(len(z) - self.positions)]
        self.posterior = self.prior + self.gain @ (y - self.C @ self.prior)
        x = self.posterior
        for u in self.since:
            x = self.model.A @ x + self.model.B @ u
        return x

    def sent(self, u: np.ndarray) -> None:
        """The command sent this tick: the prior of the next reading's state moves on by the oldest one."""
        self.since.append(u)
        self.prior = self.model.A @ self.posterior + self.model.B @ self.since.popleft()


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
        mpc, limited = MPC(model), MPC(model, time_limit=TIME_LIMIT)
        runs = [("ankle strategy (PID)", readings, f"safety layer, {a:g} rad/s^2",
                 lambda a=a: ankle_strategy(experiment, a), sensors) for readings, sensors in READINGS.items()
                for a in (ACCELERATIONS if sensors is IDEAL else ACCELERATIONS[:1])]
        runs += [(f"LQR, R = {r:g}", "the true state", "safety layer" if limited else "unlimited",
                  lambda r=r, limited=limited: lqr_ticks(experiment, model, gains[r], limited), IDEAL)
                 for r in COMMAND_WEIGHTS for limited in (False, True)]
        runs += [(mpc_name, "the true state", planned, lambda: mpc.ticks(experiment, "true"), IDEAL)]
        runs += [(mpc_name, f"{readings}, {way}", planned, lambda state=state: mpc.ticks(experiment, state), sensors)
                 for readings, sensors in READINGS.items()
                 for way, state in (("one-tick differences", "differences"), ("Kalman filter", "filtered"))
                 if sensors is NOISY or state == "differences"]
        runs += [(f"{mpc_name}, {1e3 * TIME_LIMIT:g} ms per solve", "a NAO's readings, Kalman filter",
                  "planned within the limits (the last plan where a solve runs out), sent as planned",
                  lambda: limited.ticks(experiment, "filtered"), NOISY)]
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
