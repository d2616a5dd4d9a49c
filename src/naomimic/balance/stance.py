"""Balance in a held pose: a model-predictive controller on the robot linearised where it stands.

While the person holds still, the ankle strategy's PIDs give way to an MPC (`StanceMode`). It plans the 11
leg servos' commands over `HORIZON` ticks on the `linear.LinearModel` of the robot settled in that pose, from
the state the `linear.Kalman` filter estimates from the robot's readings, re-planned every tick, within the
limits the safety layer keeps (0.8 x no-load speed, 30 rad/s^2, the joint ranges and the ankles' coupled
ranges) and with the centre of pressure inside the support: a PID on the CoM's tilt through the servos
settles in 0.65-0.72 s, this in ~0.25-0.5 s (README, Benchmarks). The cost per tick x'Qx + u'Ru (`linear`'s
weights) over the horizon, the LQR's cost-to-go x'Px after it, condensed to a QP in U = (u_0 .. u_N-1) with
the predictions X = Phi x0 + G U, solved by DAQP (a dual active-set solver for dense QPs) in one workspace:
the Hessian is factorised once, each tick updates the linear term and the bounds and starts from the last
tick's active set. Where a QP has no solution (a push that the centre of pressure cannot stay inside the
sole against), the last plan goes on, for up to `STALE_ON_ONE` s on one leg and not at all on
both feet: then the PIDs take over (with a sole's edge up, the contacts the model was linearised with are
gone), and the mode engages again after the next hold.

The mode engages once the pose has stayed within `BAND` of where it was for `HOLD` s, on both feet or on one
(not while the weight shifts or a foot lands), with the robot still; the model is built then (~0.15 s, once
per hold), on a private simulator stood in the measured pose and settled for `SETTLE` s under the command.
The robot then holds the pose it had at the start (the person's motion within the band is not imitated),
its legs moved by the plans, and its commands pass the safety layer as planned (tracked, not shaped). It
hands back to the PIDs when a joint of the solved pose leaves the band, the support changes, or the QPs have
had no solution for too long.
"""

from __future__ import annotations

import copy
import math
import time

import daqp
import numpy as np

from ..robot.limits import coupled_range, coupled_tables
from ..safety import MAX_ACCELERATION, SPEED_FRACTION
from ..sim.sensors import SensorModel
from ..sim.simulation import Measurement, Simulation
from .linear import LEGS, Kalman, LinearModel

HORIZON = 30  # ticks
COMMAND_WEIGHT = 1.0  # R, /rad^2
HOLD = 1.0  # s the pose must hold before the mode engages
BAND = math.radians(1.0)  # rad: how far every joint of the solved pose may move and still count as held
SETTLE = 0.5  # s the private simulator settles under the command before it is linearised
# s the last plan may go on while the QPs have no solution, on both feet and on one: on both, once a sole's edge
# lifts, the filter (its model linearised with every contact) took the ankles' roll rates for 7-8 rad/s where
# no joint moved faster than 2.4, and the forward push took 1.6 s to recover this way against 0.86 s handed back
# at once; on one leg the last plan going on took the pushes back in 0.5-0.7 s against 1.0-1.3 s
STALE_ON_BOTH_FEET, STALE_ON_ONE = 0.0, 0.2


class MPC:
    """The condensed QP over `HORIZON` ticks (module docstring) on ``model``. Constraints: the joint ranges
    (simple bounds), speed |u_k - u_k-1| <= v_max dt, acceleration |u_k - 2 u_k-1 + u_k-2| <= a_max dt^2, the
    ankles' coupled ranges (AnkleRoll at AnklePitch, linearised: `_coupled`), and the centre of pressure
    p_k = p0 + C x_k + D (x_k+1 - x_k) inside the support rectangle. ``time_limit`` (s) stops a solve;
    ``record`` keeps every QP solved (``problems``: linear term, upper and lower bounds)."""

    def __init__(self, model: LinearModel, command_weight: float = COMMAND_WEIGHT, time_limit: float | None = None,
                 record: bool = False):
        self.model, self.time_limit, self.record = model, time_limit, record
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
        robot, legs, dt = model.sim.robot, model.legs, model.dt
        self.speed = np.tile(robot.max_velocity[legs] * SPEED_FRACTION * dt, N)
        self.acceleration = np.full(N * m, MAX_ACCELERATION * dt * dt)
        self.range = (np.tile(robot.lower[legs] - model.command[legs], N),
                      np.tile(robot.upper[legs] - model.command[legs], N))
        self.cop = (np.tile(model.lower - model.cop0, N), np.tile(model.upper - model.cop0, N))
        self.workspace: daqp.Model | None = None
        self.solves: list[float] = []  # s per solve
        self.problems: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def __deepcopy__(self, memo: dict) -> MPC:
        """A copy with its own workspace, set up again at its first plan (DAQP's cannot be copied)."""
        clone = copy.copy(self)
        memo[id(self)] = clone
        for name, value in vars(self).items():
            setattr(clone, name, None if name == "workspace" else copy.deepcopy(value, memo))
        return clone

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
    def _coupled(model: LinearModel) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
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
        """U (N, m) from the state ``x0`` and the last two commands sent; None if the QP has no solution
        (or its solve ran out of time)."""
        linear, upper, lower = self.qp(x0, last, before)
        if self.record:
            self.problems.append((linear, upper, lower))
        if self.workspace is None:  # the Hessian's factorisation, once
            self.workspace = daqp.Model()
            self.workspace.setup(self.hessian, linear, self.rows, upper, lower)
            if self.time_limit is not None:
                self.workspace.settings = {"time_limit": self.time_limit}
        started = time.perf_counter()
        self.workspace.update(f=linear, bupper=upper, blower=lower)
        x, _, status, _ = self.workspace.solve()
        self.solves.append(time.perf_counter() - started)
        return np.asarray(x).reshape(-1, len(last)) if status >= 1 else None


class StanceMode:
    """The held pose's MPC (module docstring), for the ankle strategy: ``mode(q, command, measurement,
    holdable, support, feedback)`` each tick -> the command to send instead, or None (the PIDs' stands).
    The loop's ``rate`` (Hz) and the robot's ``sensors`` set the model's tick and the filter's noise and
    latency. Its solves have no time limit: a simulation's results would otherwise depend on the machine's
    speed (a robot's loop would stop them at half a tick, `MPC`'s ``time_limit``)."""

    def __init__(self, version: str, rate: float, sensors: SensorModel):
        self.version, self.dt, self.sensors = version, 1.0 / rate, sensors
        self.private: Simulation | None = None  # built at the first engagement
        self.engaged_at: list[float] = []  # the measurement times at which it engaged
        self._mpc: MPC | None = None
        self._held, self._pose = 0.0, None  # s the pose has held, and where the hold began
        self._leave()

    def __deepcopy__(self, memo: dict) -> StanceMode:
        """A copy that shares the private simulator (a scratch pad, set up again at each engagement)."""
        memo[id(self.private)] = self.private
        clone = copy.copy(self)
        memo[id(self)] = clone
        for name, value in vars(self).items():
            setattr(clone, name, copy.deepcopy(value, memo))
        return clone

    @property
    def planned(self) -> bool:
        """Whether the last command was the MPC's plan (within the limits: the safety layer need not shape it)."""
        return self._mpc is not None and self._planned

    def __call__(self, q: np.ndarray, command: np.ndarray, measurement: Measurement, holdable: bool,
                 support: int | None, feedback: bool) -> np.ndarray | None:
        """``q`` the solved pose, ``command`` the PIDs' command from it; ``support``: -1 both feet, 0 the left,
        1 the right, None while the weight shifts or a foot lands; ``holdable``: the support settled and the
        robot still; ``feedback`` False freezes the plan (the command is then the PIDs' plus the last plan's)."""
        self._planned = False
        if self._mpc is not None and (support != self._support or np.abs(q - self._entry_pose).max() > BAND):
            self._leave()
        if self._mpc is None:
            if holdable and feedback and self._pose is not None and np.abs(q - self._pose).max() <= BAND:
                self._held += self.dt
            else:
                self._held, self._pose = 0.0, q.copy()
            if self._held < HOLD:
                return None
            self._engage(q, command, measurement, support)
        model = self._mpc.model
        x = self._filter(measurement)  # every tick: the filter follows the robot while the plan is frozen too
        if feedback:
            fresh = self._mpc.plan(x, self._sent[1], self._sent[0])
            self._plan = list(fresh) if fresh is not None else self._plan[1:]
            self._stale = 0.0 if fresh is not None else self._stale + self.dt
            stale = STALE_ON_BOTH_FEET if self._support < 0 else STALE_ON_ONE
            if self._stale > stale + 1e-9 or not self._plan:  # no solution for too long: the PIDs take over
                self._leave()
                return None
            self._u, self._planned = self._plan[0], True
            out = self._entry.copy()
        else:
            out = command.copy()
        out[model.legs] += self._u
        out[model.hips[1]] = out[model.hips[0]]
        sent = out[model.legs] - self._entry[model.legs]
        self._filter.sent(sent)
        self._sent = (self._sent[1], sent)
        return out

    def _engage(self, q: np.ndarray, command: np.ndarray, measurement: Measurement, support: int) -> None:
        if self.private is None:
            self.private = Simulation(self.version)
        self.private.reset(measurement.q)
        self.private.step(command, SETTLE)
        model = LinearModel(self.private, self.dt, support)
        self._mpc = MPC(model)
        held = np.zeros(len(LEGS))
        self._filter = Kalman(model, self.sensors, held)
        self._entry, self._entry_pose, self._support = command.copy(), q.copy(), support
        self._sent, self._plan, self._u, self._stale = (held, held), [], held, 0.0
        self._held = 0.0
        self.engaged_at.append(measurement.time)

    def _leave(self) -> None:
        self._mpc, self._planned, self._held = None, False, 0.0
