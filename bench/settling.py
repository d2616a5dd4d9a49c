"""What bounds the step responses' settling: the ankle strategy against a full-state LQR, one run.

    cd /work/main && .venv/bin/python bench/settling.py

The step-response experiment of bench/balance.py (`StepExperiment`: the robot settled in the phase, a
4 deg ankle tilt held 1 s, then released), with theta taken from the simulator's true CoM (its
horizontal offset from the settled CoM, over the CoM's height above the lowest sole, on the tested
axis), so that every row is measured alike. Per phase:
- the ankle strategy, gains as stored, through the safety layer as shipped (30 rad/s^2) and with its
  acceleration limit raised to 100 and 1000 rad/s^2;
- the baseline, a full-state discrete LQR: MuJoCo's linearisation of the settled robot over one tick
  (`mujoco.mjd_transitionFD` per physics step, the command held over the tick's steps: A^s, sum A^i B),
  the 11 leg servos' commands as its inputs and the exact simulated state fed back (which no robot
  has); cost per tick: 1e4 /m^2 on the GCoM's offset from the support's centre and 100 /(m/s)^2 on its
  velocity, 1 /(rad/s)^2 on the torso's rotation rate and every joint's, 1e-3 /rad^2 on the joints'
  positions, R /rad^2 on the command's change from the settled one; the base's horizontal position,
  on which nothing depends, left out. Its commands go to the servos as they are (MuJoCo clips them to
  the joints' ranges, the servos' ctrlrange, and nothing else), or through the safety layer.
Reported: settling in the 2 % band, overshoot, whether it fell, and the fastest commanded joint speed
as a multiple of NAO's no-load speed (the safety layer allows 0.8).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import mujoco
import numpy as np
import scipy.linalg

os.environ.setdefault("MUJOCO_GL", "egl")

from naomimic.pipeline import Retargeter  # noqa: E402
from naomimic.safety import MAX_ACCELERATION, SafetyLayer  # noqa: E402
from naomimic.sim.step_response import StepExperiment, StepResponse  # noqa: E402

from balance import TARGET  # noqa: E402

TILT = 4.0  # deg
DURATION = 3.0  # s after the release
ACCELERATIONS = (MAX_ACCELERATION, 100.0, 1000.0)  # rad/s^2
COMMAND_WEIGHTS = (1.0, 30.0)  # R, /rad^2
# LQR's leg inputs: RHipYawPitch follows LHipYawPitch (one motor)
LEGS = ("LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll",
        "RHipRoll", "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll")


class Judge:
    """theta of the true CoM from the settled one, and the commands' fastest joint speed."""

    def __init__(self, experiment: StepExperiment):
        sim = experiment.sim
        experiment.restore()
        self.sim, self.phase, self.axis, self.dt = sim, experiment.phase, experiment.axis, 1.0 / experiment.rate
        self.torso = sim.model.body("torso").id
        self.com = sim.data.subtree_com[self.torso].copy()
        self.height = self.com[2] - sim.sole_heights().min()
        self.no_load = sim.robot.max_velocity

    def respond(self, tick: Callable[[], None]) -> tuple[StepResponse, float]:
        """The response of ``tick`` (one control tick each call, from the tilted start), and its peak
        commanded speed (x no-load)."""
        times, theta, speed = [], [], 0.0
        for k in range(round(DURATION / self.dt)):
            before = self.sim.command.copy()
            tick()
            speed = max(speed, float(np.max(np.abs(self.sim.command - before) / self.dt / self.no_load)))
            times.append(k * self.dt)
            theta.append(math.atan2((self.sim.data.subtree_com[self.torso] - self.com)[self.axis], self.height))
            if self.sim.fallen():
                break
        response = StepResponse(self.phase, True, math.radians(TILT), np.array(times), np.array(theta),
                                self.sim.fallen())
        return response, speed


def ankle_strategy(experiment: StepExperiment, acceleration: float) -> Callable[[], None]:
    """The shipped feedback from the tilted start, its safety layer limiting accelerations to ``acceleration``."""
    retargeter = experiment.tilted(tilt_deg=TILT)
    retargeter.balancer.feedback = True
    shipped = retargeter.safety
    retargeter.safety = SafetyLayer(experiment.sim.robot, max_acceleration=acceleration)
    retargeter.safety.reset(shipped.q, shipped.v)
    return lambda: experiment.tick(retargeter)


class LQR:
    """The full-state LQR about the robot settled in the experiment's phase."""

    def __init__(self, experiment: StepExperiment):
        sim = experiment.sim
        m, d = sim.model, sim.data
        experiment.restore()
        self.qpos, self.command = d.qpos.copy(), sim.command.copy()
        names = sim.robot.joint_names
        self.legs = [names.index(n) for n in LEGS]
        self.hips = names.index("LHipYawPitch"), names.index("RHipYawPitch")
        nv, steps = m.nv, round(1.0 / experiment.rate / m.opt.timestep)
        A, B = np.zeros((2 * nv, 2 * nv)), np.zeros((2 * nv, m.nu))
        saved = sim.save()
        mujoco.mjd_transitionFD(m, d, 1e-6, True, A, B, None, None)
        sim.load(saved)
        B = B[:, [m.actuator(n).id for n in LEGS]]
        self.A = np.linalg.matrix_power(A, steps)
        self.B = sum(np.linalg.matrix_power(A, i) for i in range(steps)) @ B
        self.gcom = self._gcom_jacobian(experiment)
        self.nv = nv

    @staticmethod
    def _gcom_jacobian(experiment: StepExperiment) -> np.ndarray:
        """(2, nv): the GCoM's offset from the support's centre (the stance sole's, or both soles')."""
        m, d = experiment.sim.model, experiment.sim.data
        com, sole = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSubtreeCom(m, d, com, m.body("torso").id)
        soles = ("LSole",) if experiment.phase.startswith("single") else ("LSole", "RSole")
        for name in soles:
            J = np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, J, None, m.site(name).id)
            sole += J / len(soles)
        return (com - sole)[:2]

    def gain(self, command_weight: float) -> np.ndarray:
        """K (11, 2 nv): the command's change = -K (state - settled state)."""
        nv, J = self.nv, self.gcom
        Q = np.zeros((2 * nv, 2 * nv))
        Q[:nv, :nv] = 1e4 * J.T @ J
        Q[nv:, nv:] = 100.0 * J.T @ J
        Q[nv + 3:, nv + 3:] += np.eye(nv - 3)
        Q[6:nv, 6:nv] += 1e-3 * np.eye(nv - 6)
        keep = np.r_[2:2 * nv]
        A, B, Q = self.A[np.ix_(keep, keep)], self.B[keep], Q[np.ix_(keep, keep)]
        R = command_weight * np.eye(len(LEGS))
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
        K = np.zeros((len(LEGS), 2 * nv))
        K[:, keep] = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        return K

    def controller(self, experiment: StepExperiment, K: np.ndarray, limited: bool) -> Callable[[], None]:
        """Ticks from the tilted start: the command from the exact state by the gain ``K``, through the
        safety layer if ``limited``."""
        retargeter: Retargeter = experiment.tilted(tilt_deg=TILT)
        sim, dt = experiment.sim, 1.0 / experiment.rate
        state = np.zeros(2 * self.nv)

        def tick() -> None:
            mujoco.mj_differentiatePos(sim.model, state[:self.nv], 1.0, self.qpos, sim.data.qpos)
            state[self.nv:] = sim.data.qvel
            command = self.command.copy()
            command[self.legs] += -K @ state
            command[self.hips[1]] = command[self.hips[0]]
            sim.step(retargeter.safety(command, dt) if limited else command, dt)

        return tick


def table() -> list[str]:
    rows = ["| phase | controller | commands | settling (s) | overshoot | fell | peak command speed (x no-load) "
            "| target (s) |", "|---|---|---|---|---|---|---|---|"]
    for phase, target in TARGET.items():
        experiment = StepExperiment(phase)
        judge, lqr = Judge(experiment), LQR(experiment)
        gains = {r: lqr.gain(r) for r in COMMAND_WEIGHTS}
        runs = [("ankle strategy (PID)", f"safety layer, {a:g} rad/s^2", lambda a=a: ankle_strategy(experiment, a))
                for a in ACCELERATIONS]
        runs += [(f"LQR, exact state, R = {r:g}", "safety layer" if limited else "unlimited",
                  lambda r=r, limited=limited: lqr.controller(experiment, gains[r], limited))
                 for r in COMMAND_WEIGHTS for limited in (False, True)]
        for controller, commands, start in runs:
            r, speed = judge.respond(start())
            rows.append(f"| {phase} | {controller} | {commands} | {r.settling_time:.2f} | {100 * r.overshoot:.0f} % "
                        f"| {'yes' if r.fell else 'no'} | {speed:.1f} | <= {target} |")
    return rows


if __name__ == "__main__":
    print("\n".join(table()))
