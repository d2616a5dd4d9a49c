"""The robot linearised where it stands, and its state estimated from a NAO's readings on that model.

`LinearModel`: MuJoCo's linearisation of a simulated robot settled in a pose, over one control tick:
x' = A x + B u, x the state's offset from the settled one (tangent space; the base's horizontal position,
on which nothing depends, left out), u the 11 leg servos' commands' offset from the settled ones
(RHipYawPitch follows LHipYawPitch: one motor). Per physics step `mujoco.mjd_transitionFD` gives (a, b);
the command held over the tick's s steps gives A = a^s, B = sum a^i b. The joints' friction loss is left out
of the linearisation: linearised at rest it acts as a stiff damper, and the model then misses the first
tick's joint velocities by ~0.01 rad/s and the fifth's by ~0.14 (docs/balance-experiments.md). The filter
predicts with it instead (`LinearModel.friction`): a servo's command offset of -f / kp (rad) pulls its joint
as its friction loss f (N m) does, and the friction loss opposes the motion, so x' = A x + B (u + w(x)),
w = -(f / kp) tanh(v / `FRICTION_SPEED`) for the leg joints' rates v. Rows of it:
the GCoM's offset from the support's centre, G x (m, the stance sole's frame), and the centre of pressure
p = p0 + G x + D (x' - x), from p = c + (-dL_y/dt, dL_x/dt) / (m g) with c the CoM and L the angular
momentum about the support's centre on the floor; the floor cannot pull, so p must stay in the sole.

`DifferenceEstimator`: x from one reading (the joints from the encoders, the torso's orientation from the IMU, the
base placed so that the support's soles stay where they settled, velocities by one tick's difference, the
torso's rotation rate from the gyro). `Kalman`: a steady-state Kalman filter on the model that measures
what the `DifferenceEstimator` makes of a reading and the gyro, with the noise of the robot's `SensorModel`, and
the support's soles flat where they settled; it predicts a late reading through the commands sent since.
"""

from __future__ import annotations

import math
from collections import deque

import mujoco
import numpy as np
import scipy.linalg

from ..robot.description import GRAVITY
from ..sim.sensors import SensorModel
from ..sim.simulation import Measurement, Simulation

# the inputs, in this order; RHipYawPitch follows LHipYawPitch
LEGS = ("LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll",
        "RHipRoll", "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll")
MARGIN = 0.1  # of the support rectangle's half-size, kept between the centre of pressure and the edges
# the cost per tick: on the GCoM's offset (/m^2) and velocity (/(m/s)^2), the rotation rates of the torso and
# every joint (/(rad/s)^2), the joints' positions (/rad^2); R /rad^2 on the commands' offset
POSITION_WEIGHT, VELOCITY_WEIGHT, RATE_WEIGHT, JOINT_WEIGHT = 7e4, 100.0, 1.0, 1e-3
PROCESS_NOISE = (1e-4, 1e-3)  # the filter's model error per tick: positions (rad, m), velocities (/s)
# rad: how flat the filter takes the support's soles to lie where they settled (in a held pose the simulator's
# lie within 0.02 deg of flat); the legs' encoders then carry the torso's orientation, which a NAO's IMU gives to
# ~0.5 deg
FLAT = 1e-3
# rad/s: the leg joints' rate at which the filter's friction loss reaches 76 % of its full torque (tanh 1). On a NAO's
# readings, of the step experiment's responses and pushes: at 0.01 and 0.05, 1 and 4 of 180 fell (20 noise seeds,
# every joint's friction); at 0.1, 1 of 360 (40 seeds; a release, tipped while the experiment froze the command)
FRICTION_SPEED = 0.1


class LinearModel:
    """The linear model (module docstring) about ``sim`` as it is now (settled, at rest), over ticks of
    ``dt`` s, on the ``stance`` sole (0 left, 1 right) or both (-1): ``A``, ``B``, the GCoM's rows
    ``gcom``, the centre of pressure's ``cop0`` + ``gcom`` x + ``cop_rate`` (x' - x), to be kept within
    [``lower``, ``upper``] (m, the support rectangle in the left or stance sole's frame), and the soles' tilts
    ``tilt`` x (rad, about the world's x and y)."""

    def __init__(self, sim: Simulation, dt: float, stance: int = -1):
        m, d = sim.model, sim.data
        self.sim, self.dt, self.stance = sim, dt, stance
        self.qpos, self.command = d.qpos.copy(), sim.command.copy()
        names = sim.robot.joint_names
        self.legs = [names.index(n) for n in LEGS]
        self.hips = names.index("LHipYawPitch"), names.index("RHipYawPitch")
        nv, steps = m.nv, round(dt / m.opt.timestep)
        self.keep = np.r_[2:2 * nv]
        a, b = np.zeros((2 * nv, 2 * nv)), np.zeros((2 * nv, m.nu))
        saved = sim.save()
        flags = m.opt.disableflags
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
        mujoco.mjd_transitionFD(m, d, 1e-6, True, a, b, None, None)
        m.opt.disableflags = flags
        sim.load(saved)
        actuators = [m.actuator(n).id for n in LEGS]
        b = b[:, actuators]
        keep = np.ix_(self.keep, self.keep)
        self.A = np.linalg.matrix_power(a, steps)[keep]
        self.B = (sum(np.linalg.matrix_power(a, i) for i in range(steps)) @ b)[self.keep]
        dofs = m.jnt_dofadr[[m.joint(n).id for n in LEGS]]
        self.rates = nv - 2 + dofs  # the leg joints' rates in x
        kp = m.actuator_gainprm[actuators, 0] * m.actuator_gear[actuators, 0]  # N m / rad of command
        self._friction_offset = m.dof_frictionloss[dofs] / kp  # rad
        self.soles = ("LSole", "RSole") if stance < 0 else ("LR"[stance] + "Sole",)
        self._support()

    def friction(self, x: np.ndarray) -> np.ndarray:
        """w(x) (rad, per leg servo): the command offset that pulls each leg joint as its friction loss does at
        the state x (module docstring)."""
        return -self._friction_offset * np.tanh(x[self.rates] / FRICTION_SPEED)

    def _support(self) -> None:
        """The GCoM's and the centre of pressure's rows, and the support rectangle, at the settled state."""
        m, d, robot = self.sim.model, self.sim.data, self.sim.robot
        nv = m.nv
        axes = self.soles[0]
        frame = d.site_xmat[m.site(axes).id].reshape(3, 3)[:2, :2]
        corners = np.vstack([(d.site_xpos[m.site(s).id][:2] + robot.sole_corners(s[0])
                              @ d.site_xmat[m.site(s).id].reshape(3, 3)[:2, :2].T) @ frame for s in self.soles])
        lower, upper = corners.min(axis=0), corners.max(axis=0)
        centre, half = (lower + upper) / 2, (upper - lower) / 2
        self.lower, self.upper = -(1.0 - MARGIN) * half, (1.0 - MARGIN) * half
        origin = np.append(frame @ centre, d.site_xpos[m.site(axes).id][2])
        com, sole, tilts = np.zeros((3, nv)), np.zeros((3, nv)), []
        mujoco.mj_jacSubtreeCom(m, d, com, m.body("torso").id)
        for name in self.soles:
            J, Jr = np.zeros((3, nv)), np.zeros((3, nv))
            mujoco.mj_jacSite(m, d, J, Jr, m.site(name).id)
            sole += J / len(self.soles)
            tilts.append(Jr[:2, 2:])
        self.tilt = np.vstack(tilts)  # (2 per sole, nv - 2): the soles' rotations about x, y from the positions
        momentum, jp, jr = np.zeros((3, nv)), np.zeros((3, nv)), np.zeros((3, nv))
        for body in range(1, m.nbody):  # L_O = sum m_i (r_i - O) x v_i + I_i w_i
            mujoco.mj_jacBodyCom(m, d, jp, jr, body)
            r, R = d.xipos[body] - origin, d.ximat[body].reshape(3, 3)
            skew = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
            momentum += m.body_mass[body] * skew @ jp + R @ np.diag(m.body_inertia[body]) @ R.T @ jr
        weight = robot.total_mass * GRAVITY
        self.jacobian = frame.T @ (com - sole)[:2]  # (2, nv): the GCoM's offset
        rate = frame.T @ np.vstack([-momentum[1], momentum[0]]) / (weight * self.dt)
        self.gcom = np.hstack([self.jacobian, np.zeros((2, nv))])[:, self.keep]
        self.cop_rate = np.hstack([np.zeros((2, nv)), rate])[:, self.keep]
        self.cop0 = frame.T @ d.subtree_com[m.body("torso").id][:2] - centre

    def cost(self, command_weight: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Q, R, P): the weights per tick (the module's constants) and the infinite horizon's cost-to-go
        x' P x."""
        nv, J = self.sim.model.nv, self.jacobian
        Q = np.zeros((2 * nv, 2 * nv))
        Q[:nv, :nv] = POSITION_WEIGHT * J.T @ J
        Q[nv:, nv:] = VELOCITY_WEIGHT * J.T @ J
        Q[nv + 3:, nv + 3:] += RATE_WEIGHT * np.eye(nv - 3)
        Q[6:nv, 6:nv] += JOINT_WEIGHT * np.eye(nv - 6)
        Q = Q[np.ix_(self.keep, self.keep)]
        R = command_weight * np.eye(len(LEGS))
        return Q, R, scipy.linalg.solve_discrete_are(self.A, self.B, Q, R)


class DifferenceEstimator:
    """x from what a NAO measures (module docstring)."""

    def __init__(self, model: LinearModel):
        m = model.sim.model
        self.model, self.data = model, mujoco.MjData(m)
        names = model.sim.robot.joint_names
        self.joints = [i for i, n in enumerate(names) if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) >= 0]
        self.qpos = np.array([m.joint(names[i]).qposadr[0] for i in self.joints])
        self.soles = [m.site(s).id for s in model.soles]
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


class Kalman:
    """x from readings that are noisy and ``sensors.latency`` ticks late: a steady-state Kalman filter on the
    model. It measures y = C x + v, what the `DifferenceEstimator` makes of a reading (the torso's height and
    orientation, the joints) and the gyro's rate, with v's standard deviations the sensor model's
    (orientation; the height through a 0.3 m lever on it; the encoders' step / sqrt 12; gyro), and the
    support's soles' tilts (``model.tilt`` x, measured 0 within `FLAT`: without it, on a NAO's readings, 8 of
    the step experiment's 360 responses and pushes over 40 noise seeds fell; with it none, 1 with the friction
    too, `FRICTION_SPEED`), and the model's own error taken as white noise of `PROCESS_NOISE` per tick on the
    positions and on the velocities. Each reading corrects the estimate of the state it measured, which is
    then predicted through the commands sent since and the joints' friction (x' = A x + B (u + w(x)),
    `LinearModel.friction`): ``sent(u)`` after each."""

    def __init__(self, model: LinearModel, sensors: SensorModel, held: np.ndarray):
        self.model, self.estimator = model, DifferenceEstimator(model)
        A, n = model.A, model.A.shape[0]
        self.positions = positions = model.sim.model.nv - 2  # the torso's height and rotation, the joints
        flat = len(model.tilt)
        C = np.zeros((positions + 3 + flat, n))
        C[:positions, :positions] = np.eye(positions)
        C[positions:positions + 3, positions + 3:positions + 6] = np.eye(3)  # the gyro: the torso's rate
        C[positions + 3:, :positions] = model.tilt  # the soles flat where they settled
        floor = 1e-6  # of each deviation: exact readings would make the gain singular
        deviation = np.r_[0.3 * sensors.orientation_noise, np.full(3, sensors.orientation_noise),
                          np.full(positions - 4, sensors.encoder_resolution / math.sqrt(12.0)),
                          np.full(3, sensors.gyro_noise), np.full(flat, FLAT)]
        noise = np.diag(np.maximum(deviation, floor) ** 2)
        process = np.diag(np.r_[np.full(positions, PROCESS_NOISE[0]), np.full(n - positions, PROCESS_NOISE[1])] ** 2)
        P = scipy.linalg.solve_discrete_are(A.T, C.T, process, noise)
        self.C, self.gain = C, P @ C.T @ np.linalg.inv(C @ P @ C.T + noise)
        self.since = deque([held] * sensors.latency)  # the commands sent after the state the next reading measures
        self.prior: np.ndarray | None = None
        self.posterior = np.zeros(n)

    def __call__(self, measurement: Measurement) -> np.ndarray:
        """x now, from one `Measurement` (of the state ``latency`` ticks ago)."""
        z = self.estimator(measurement)
        y = np.r_[z[:self.positions], z[self.positions + 3:self.positions + 6], np.zeros(len(self.model.tilt))]
        if self.prior is None:  # the first reading: the robot is held still
            self.prior = np.r_[z[:self.positions], np.zeros(len(z) - self.positions)]
        self.posterior = self.prior + self.gain @ (y - self.C @ self.prior)
        x = self.posterior
        for u in self.since:
            x = self._predict(x, u)
        return x

    def _predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.model.A @ x + self.model.B @ (u + self.model.friction(x))

    def sent(self, u: np.ndarray) -> None:
        """The command sent this tick: the prior of the next reading's state moves on by the oldest one."""
        self.since.append(u)
        self.prior = self._predict(self.posterior, self.since.popleft())
