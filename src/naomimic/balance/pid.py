"""A PID controller for the ankle strategy, with anti-windup and a filtered derivative.

    u = Kp e + Ki integral(e) dt - Kd d(measurement)/dt,    lo <= u <= hi

The derivative acts on the measurement (no kick when the reference jumps) through a first-order
filter of time constant ``tau`` (s). The output bounds may change every call (``bounds``); anti-windup
by conditional integration: the integral does not grow while the output is saturated in the
direction of the error. New gains (`retune`) take over bumplessly: the integral is rescaled so that
the I term, Ki x integral, is what it was.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Gains:
    """PID gains: ``kp`` (output per error unit), ``ki`` (per unit s), ``kd`` (per unit / s)."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0


class PID:
    def __init__(self, gains: Gains, limit: float, tau: float = 0.02):
        self.gains, self.limit, self.tau = gains, limit, tau
        self.reset()

    def retune(self, gains: Gains) -> None:
        """Switch to ``gains`` keeping the I term (a gain-scheduled controller's bumpless transfer)."""
        if gains.ki > 0.0:
            self.integral *= self.gains.ki / gains.ki
        self.gains = gains

    def reset(self, integral: float = 0.0) -> None:
        self.integral, self.derivative, self.last = integral, 0.0, None
        self.terms = (0.0, 0.0, 0.0)  # the last output's P, I and D terms

    def __call__(self, reference: float, measurement: float, dt: float,
                 bounds: tuple[float, float] | None = None) -> float:
        lo, hi = (-self.limit, self.limit) if bounds is None else bounds
        g = self.gains
        error = reference - measurement
        if self.last is not None and dt > 0:
            a = dt / (self.tau + dt)
            self.derivative += a * ((measurement - self.last) / dt - self.derivative)
        self.last = measurement
        self.terms = (g.kp * error, g.ki * self.integral, -g.kd * self.derivative)
        u = sum(self.terms)
        saturated = (u >= hi and error > 0) or (u <= lo and error < 0)
        if not saturated:
            self.integral += error * dt
        return max(lo, min(hi, u))
