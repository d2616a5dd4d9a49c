"""Reproducible tuning of the balance feedback on the simulated step responses.

1. Ziegler-Nichols from the measured ultimate gain, as in the seed: with a P-only feedback (no torso
   damping), Kp is bisected to the smallest gain Ku at which the released pendulum no longer settles
   (successive swings of theta about its final value stop shrinking), Tu is the period of those
   swings, and the classic rule gives Kp = 0.6 Ku, Ki = 1.2 Ku / Tu, Kd = 0.075 Ku Tu.
2. Refinement by optimisation of
       cost = settling time (s) + 2 x overshoot + 10 x (overshoot beyond 10 %) + 5 x |steady-state error|
              (rad) + 100 if it fell
              + for each of the two pushes (`StepExperiment.push`, towards - and +):
                10 x peak excursion (rad) + 100 if it fell
   on the same experiment: the released tilt alone rewards gains that settle well, and is nearly as
   content with a soft feedback as with a stiff one (the one-leg roll cost came out flat from Kp 0.2
   to 0.8); the pushes' peaks tell them apart, and a feedback that lets a push tip the robot loses.
   (With the pushes' recovery times in the cost too, the pushes outweighed the tilt: the one-leg step
   responses settled in 1.2-1.3 s instead of ~0.7 s.) A coarse grid over (Kp, Ki, d) with Kd = 0 (the
   feedback acts on the capture point, which already carries the pendulum's rate), then Nelder-Mead on
   (log Kp, log Ki, Kd, d) from the better of the grid's best and the Ziegler-Nichols gains. The
   Ziegler-Nichols gains come out too aggressive for this plant (a position servo in the loop, with its
   own overshoot), hence the grid.
Each axis is tuned on its own experiment (`sim.step_response`): double support pitch and roll,
single support pitch and roll, the other axes on the stored gains (those tuned before it in the same
run on their new ones). Every candidate's responses start from the robot settled with that candidate's
gains (the integrals its own), so the cost the tuner minimises is the one a later run of the experiment
measures, whatever gains were stored for the tuned axis. (They still choose the start where no period
is measured, so a re-tune can move the gains a little.) The gains are tuned per control loop
(`sim.loop.LOOPS`): the simulator's own and `naomimic run`'s through NAOqi, where the readings reach the
motors 60 ms late and gains tuned without that delay swing. `naomimic tune` runs it and prints the
table to store in nao.toml.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.optimize import minimize

from ..sim.step_response import StepExperiment, Unsettled
from .ankle import AxisGains, BalanceGains
from .pid import Gains

FIELDS = {"double": "double_pitch", "double-roll": "double_roll", "single-pitch": "single_pitch",
          "single-roll": "single_roll"}


def _swings(theta: np.ndarray, final: float) -> np.ndarray:
    """Amplitudes of the successive half-swings of theta about ``final`` (between zero crossings)."""
    d = theta - final
    crossings = np.flatnonzero(np.diff(np.sign(d)) != 0)
    edges = np.concatenate([[0], crossings + 1, [len(d)]])
    return np.array([np.abs(d[a:b]).max() for a, b in zip(edges[:-1], edges[1:]) if b > a])


OVERSHOOT = 0.10  # the target's overshoot, beyond which the cost rises steeply


def cost(response, pushes=()) -> float:
    """The cost (module doc) of a `StepResponse` and the `PushResponse`s of the same gains."""
    step = (response.settling_time + 2.0 * response.overshoot + 10.0 * max(0.0, response.overshoot - OVERSHOOT)
            + 5.0 * abs(response.final) + (100.0 if response.fell else 0.0))
    return step + sum(10.0 * p.peak + (100.0 if p.fell else 0.0) for p in pushes)


def evaluate(experiment, gains) -> float:
    """The cost of ``gains`` (`BalanceGains`) on ``experiment``: its step response and both pushes (as
    if all three fell for gains that cannot even hold the posture)."""
    try:
        return cost(experiment.run(gains), [experiment.push(gains, side) for side in (0, 1)])
    except Unsettled:
        return 300.0


def ultimate_gain(experiment, field: str, kp_max: float = 16.0, steps: int = 8) -> tuple[float, float]:
    """(Ku, Tu s) of the P-only loop, by bisection on Kp in [0, ``kp_max``]. Tu is the period at the
    smallest unstable gain that did not fall (Ku itself, unless it fell): the median time between every
    other crossing of theta's final value (a full period, whatever the level); 0 if none was measured."""
    def sustained(kp: float) -> tuple[bool, float]:
        try:
            r = experiment.run(replace(experiment.gains, **{field: AxisGains(Gains(kp))}))
        except Unsettled:  # it could not even hold the posture
            return True, 0.0
        if r.fell:
            return True, 0.0
        swings = _swings(r.theta, r.final)
        crossings = r.times[np.flatnonzero(np.diff(np.sign(r.theta - r.final)) != 0)]
        period = float(np.median(crossings[2:] - crossings[:-2])) if len(crossings) > 2 else 0.0
        return len(swings) >= 4 and swings[3] >= 0.9 * swings[1], period

    lo, hi = 0.0, kp_max
    unstable, period = sustained(hi)
    if not unstable:
        return math.inf, 0.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        unstable, p = sustained(mid)
        if unstable:
            hi, period = mid, p or period
        else:
            lo = mid
    return hi, period


def ziegler_nichols(ku: float, tu: float) -> AxisGains:
    return AxisGains(Gains(0.6 * ku, 1.2 * ku / tu, 0.075 * ku * tu))


# Decimals of the stored gains. The settling time can jump with the 4th: on v6's one-leg roll the gains as
# printed settled in 2.15 s where the optimiser's unrounded ones had scored ~0.9 s (a slow tail crossed
# the 2 % band by 0.004 deg).
DECIMALS = 4
GRID_KP = (0.1, 0.2, 0.4, 0.8, 1.6)
GRID_KI = (0.0, 0.5, 1.0, 2.0)
GRID_DAMPING = (0.0, 0.1, 0.2)  # s


def rounded(kp: float, ki: float, kd: float, d: float) -> AxisGains:
    """The gains as nao.toml stores them (`DECIMALS`): the tuner scores the gains it will print."""
    kp, ki, kd, d = (round(v, DECIMALS) for v in (kp, ki, kd, d))
    return AxisGains(Gains(kp, ki, kd), d)


def refine(experiment, field: str, start: AxisGains, evaluations: int = 40) -> tuple[AxisGains, float]:
    """Grid, then Nelder-Mead on (log Kp, log Ki, Kd >= 0, d >= 0) from the best start; the best gains
    and their cost."""
    def run(g: AxisGains) -> float:
        return evaluate(experiment, replace(experiment.gains, **{field: g}))

    def unpack(x: np.ndarray) -> AxisGains:
        return rounded(math.exp(x[0]), math.exp(x[1]), abs(x[2]), abs(x[3]))

    grid = [AxisGains(Gains(kp, ki), d) for kp in GRID_KP for ki in GRID_KI for d in GRID_DAMPING]
    start = rounded(start.pid.kp, start.pid.ki, start.pid.kd, start.damping)
    tried = {g: run(g) for g in [start] + grid}
    best = min(tried, key=tried.get)
    x0 = np.array([math.log(max(best.pid.kp, 1e-3)), math.log(max(best.pid.ki, 1e-3)), best.pid.kd, best.damping])
    result = minimize(lambda x: run(unpack(x)), x0, method="Nelder-Mead",
                      options={"maxfev": evaluations, "xatol": 1e-2, "fatol": 1e-3})
    final = unpack(result.x)
    return (final, float(result.fun)) if result.fun < tried[best] else (best, tried[best])


def tune(phase: str, version: str = "v6", evaluations: int = 40, loop: str = "simulator",
         gains: BalanceGains | None = None) -> dict:
    """Both steps for one experiment ``phase`` on ``loop``, the other axes on ``gains`` (default: those
    stored for the loop); a record of what was measured and chosen."""
    experiment = StepExperiment(phase, version, loop=loop, gains=gains)
    field = FIELDS[phase]
    ku, tu = ultimate_gain(experiment, field)
    start = ziegler_nichols(ku, tu) if math.isfinite(ku) and tu > 0 else getattr(experiment.gains, field)
    gains, value = refine(experiment, field, start, evaluations)
    return {"phase": phase, "field": field, "ku": ku, "tu": tu, "zn": start, "gains": gains, "cost": value,
            "zn_cost": evaluate(experiment, replace(experiment.gains, **{field: start}))}
