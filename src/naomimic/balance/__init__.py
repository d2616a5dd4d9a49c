"""Balance: the seam a balancer plugs into, and the ankle strategy (`ankle`) behind it.

`Retargeter` (pipeline) calls a balancer three times a tick, around the IK: ``plan`` reads the robot's
measurement and the person's support, ``solve`` runs the IK with the planted feet on the floor and the
weight where the balancer wants it, ``correct`` adds the feedback to the solved pose. The closed loops
(`sim.loop`, `outputs.robot_loop`) and the viewer read back ``phase``, ``weight`` and ``status``, the
pipeline ``planned`` (a command the balancer planned within the limits, which the safety layer tracks).
Another strategy (a hip strategy, a step) replaces the ankle strategy by implementing `Balancer`; on a
real robot `naomimic run --balance naoqi` hands balance to NAOqi's whole-body balancer instead, with no
balancer here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import numpy as np

    from ..robot.ik import Solver
    from ..sim.simulation import Measurement
    from .ankle import BalanceStatus, Phase
    from .support import Support


class Balancer(Protocol):
    """What the pipeline and the loops need of a balancer."""

    phase: Phase  # DOUBLE, SHIFT, SINGLE or LAND
    weight: float  # the share of the way the weight has gone from both soles' centre to the stance sole
    status: BalanceStatus  # what it saw and did on the last tick
    planned: bool  # whether its last command was planned within the limits (the safety layer then tracks it)

    def plan(self, human: Support, measurement: Measurement, dt: float, weight: Support) -> None:
        """Read the robot (``measurement``) and the person (their support feet ``human``, and the foot
        their weight is on, ``weight``), ``dt`` s after the last tick."""

    def solve(self, solver: Solver, targets: np.ndarray, floor: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
        """The IK's joint vector (26,) for the mapped ``targets`` (12, 3), the feet placed for balance."""

    def correct(self, q: np.ndarray, dt: float) -> np.ndarray:
        """The command (26,): ``q`` with the feedback's corrections."""
