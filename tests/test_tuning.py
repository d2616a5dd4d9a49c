"""The tuning procedure on a plant whose answer is known: Ziegler-Nichols's ultimate gain and period."""

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.linalg import expm

from naomimic.balance.ankle import AxisGains, BalanceGains
from naomimic.balance.pid import Gains
from naomimic.balance.tuning import cost, ultimate_gain, ziegler_nichols
from naomimic.sim.step_response import PushResponse, StepResponse

DT = 0.01  # s, the balancer's tick


@dataclass
class ThreeLags:
    """P control of 1 / (s + 1)^3 released from a unit deviation: Ku = 8, Tu = 2 pi / sqrt(3) s."""

    gains: BalanceGains

    def run(self, gains: BalanceGains) -> StepResponse:
        kp = gains.double_pitch.pid.kp
        A = np.array([[-1.0, 0.0, -kp], [1.0, -1.0, 0.0], [0.0, 1.0, -1.0]])  # u = -kp y fed to the first lag
        step = expm(A * DT)
        x, theta = np.ones(3), []
        for _ in range(int(40.0 / DT)):
            theta.append(x[2])
            x = step @ x
        theta = np.array(theta)
        return StepResponse("double", True, 1.0, np.arange(len(theta)) * DT, theta, bool(np.abs(theta).max() > 1e3))


def test_the_ultimate_gain_and_period_are_measured_on_a_known_plant():
    axis = AxisGains(Gains(1.0))
    experiment = ThreeLags(BalanceGains(axis, axis, axis, axis))
    ku, tu = ultimate_gain(experiment, "double_pitch", kp_max=16.0, steps=10)
    # "no longer settles" = a swing one period on >= 90 % of the one before: a little below the true Ku
    assert 0.9 * 8.0 < ku <= 8.0
    assert tu == pytest.approx(2 * math.pi / math.sqrt(3), rel=0.05)
    zn = ziegler_nichols(ku, tu)
    assert (zn.pid.kp, zn.pid.ki, zn.pid.kd) == pytest.approx((0.6 * ku, 1.2 * ku / tu, 0.075 * ku * tu))
    assert zn.damping == 0.0  # the seed's rule tunes the PID alone


def test_the_cost_penalises_overshoot_beyond_the_target_and_falls():
    t = np.arange(400) * DT
    def response(peak: float, fell: bool = False) -> StepResponse:
        theta = np.exp(-5 * t) * np.cos(math.pi * t / 0.4) * np.where(t < 0.2, 1.0, peak / np.exp(-1.0))
        return StepResponse("double", True, 1.0, t, theta, fell)
    mild, wild = response(0.05), response(0.3)
    assert cost(wild) - cost(mild) > 10 * (wild.overshoot - 0.1)  # the steep part beyond 10 %
    assert cost(response(0.05, fell=True)) >= cost(mild) + 100
    swing = 0.1 * np.exp(-5 * t)  # a push's excursion, decaying
    held, toppled = PushResponse("double", 1.0, t, swing, False), PushResponse("double", 1.0, t, swing, True)
    assert cost(mild, [held]) == pytest.approx(cost(mild) + 10 * 0.1, rel=0.01)
    assert cost(mild, [held, toppled]) >= cost(mild, [held]) + 100
