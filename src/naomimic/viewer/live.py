"""What the viewer, the video and the report show: a `Recording` of `Tick`s, filled live by a `Recorder`.

A `Tick` is one control tick as seen from outside: the robot's link frames in the world, its CoM and
support polygon on the floor, the joint angles, the balancer's status, and the person, scaled to the
robot and turned onto it (`Placement`). The `Recorder` is the simulation loop's ``on_tick`` callback: it
reads the `Simulation` after each tick and hands the new tick to its listeners (the live viewer).
In simulation everything here is ground truth (the link frames start at the torso's true pose); with a
real robot, the torso's pose comes from the IMU and the feet from the FSRs. The balancer's own view is
in ``status``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ..balance.state import Estimator
from ..balance.support import Support, SupportDetector, margin, support_polygon
from ..human.skeleton import INDEX, Skeleton
from ..pipeline import resample
from ..robot.description import DEFAULT_VERSION, Robot, load_robot
from ..robot.kinematics import kinematics
from ..sim.loop import CONTROL_RATE, OFF_FLOOR

if TYPE_CHECKING:
    from ..balance.ankle import BalanceStatus
    from ..sim.loop import SimulationResult
    from ..sim.simulation import Measurement, Simulation

SIDES = "LR"
BESIDE = 0.45  # m: where the person is drawn beside the robot, to its left (+y; on the right seen from the front)
BONES = (("head", "neck"), ("neck", "torso"), ("neck", "left_shoulder"), ("left_shoulder", "left_elbow"),
         ("left_elbow", "left_hand"), ("neck", "right_shoulder"), ("right_shoulder", "right_elbow"),
         ("right_elbow", "right_hand"), ("torso", "left_hip"), ("torso", "right_hip"), ("left_hip", "right_hip"),
         ("left_hip", "left_knee"), ("left_knee", "left_foot"), ("right_hip", "right_knee"),
         ("right_knee", "right_foot"))


def bone_index() -> np.ndarray:
    """(len(BONES), 2) joint indices of the stick figure's `BONES`."""
    return np.array([[INDEX[a], INDEX[b]] for a, b in BONES])


@dataclass(frozen=True)
class Placement:
    """Maps the person onto the robot: scaled to its leg length, turned to face +x like it, the middle
    of the ankles over the robot's mid-soles; the floor stays at z = 0."""

    scale: float
    rotation: np.ndarray  # (3, 3) about z
    anchor: np.ndarray  # (3,) person point that goes to ``target``
    target: np.ndarray  # (3,)

    def __call__(self, positions: np.ndarray) -> np.ndarray:
        """Person positions (..., 3) -> robot-sized positions overlaid on the robot."""
        return self.scale * (positions - self.anchor) @ self.rotation.T + self.target

    @classmethod
    def fit(cls, frames: np.ndarray, robot: Robot, target: np.ndarray) -> Placement:
        """The placement for person frames (n, 15, 3) (medians over them) onto ``target`` (x, y)."""
        j = {name: frames[:, i] for name, i in INDEX.items()}
        legs = [np.linalg.norm(j[f"{s}_hip"] - j[f"{s}_knee"], axis=1) + np.linalg.norm(j[f"{s}_knee"] - j[f"{s}_foot"], axis=1)
                for s in ("left", "right")]
        leg = float(np.nanmedian(np.concatenate(legs)))
        robot_leg = -robot.joint("LKneePitch").origin[2] - robot.joint("LAnklePitch").origin[2]
        left = np.nanmedian(j["left_hip"] - j["right_hip"], axis=0)  # the person's left, facing = left turned -90 deg
        yaw = math.atan2(-left[0], left[1]) if np.all(np.isfinite(left[:2])) else 0.0
        c, s = math.cos(-yaw), math.sin(-yaw)
        anchor = np.nanmedian((j["left_foot"] + j["right_foot"]) / 2, axis=0) * (1, 1, 0)
        scale = robot_leg / leg if np.isfinite(leg) and leg > 0 else 1.0
        return cls(scale, np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), np.nan_to_num(anchor),
                   np.append(target, 0.0))


@dataclass(frozen=True)
class Tick:
    """One control tick, world frame (m, rad)."""

    time: float
    q: np.ndarray  # (26,) measured joint angles, NAOqi order
    command: np.ndarray  # (26,) commanded
    links: np.ndarray  # (L, 4, 4) link -> world, in `Kinematics.link_names` order (torso first)
    com: np.ndarray  # (3,) the whole-body CoM; the GCoM is its (x, y)
    feet: tuple[bool, bool]  # (left, right) sole on the floor
    polygon: np.ndarray  # (k, 2) support polygon of the soles on the floor (both when none is)
    margin: float  # GCoM distance inside the polygon (< 0: outside)
    human: np.ndarray | None = None  # (15, 3) the person, placed (overlaid on the robot)
    person: Support | None = None  # the person's support feet
    status: BalanceStatus | None = None  # the balancer's view of this tick

    @property
    def phase(self) -> str:
        """A one-line description of the support: balancer phase, person, robot soles."""
        parts = []
        if self.status is not None:
            stance = {0: ", left stance", 1: ", right stance"}.get(self.status.stance, "")
            held = ", held pose's MPC" if self.status.planned else ""
            parts.append(f"balance {self.status.phase.name}{stance}{held}")
        if self.person is not None:
            parts.append(f"person {Support(self.person).name.lower()}")
        feet = [name for name, down in zip(("left", "right"), self.feet) if down]
        parts.append("robot on " + (" and ".join(feet) if feet else "no") + (" feet" if len(feet) != 1 else " foot"))
        return " · ".join(parts)


class Recording:
    """The `Tick`s of one imitation, in time order, as they come (safe to read while another thread adds)."""

    def __init__(self, version: str = DEFAULT_VERSION, source: str = ""):
        self.robot, self.kin = load_robot(version), kinematics(version)
        self.version, self.source = version, source
        self.ticks: list[Tick] = []
        self.times: list[float] = []
        self.placement: Placement | None = None
        self._feet = [self.kin.link_index(self.robot.joint(f"{s}AnkleRoll").child) for s in SIDES]
        h = self.robot.sole_height
        self._corners = [np.column_stack([self.robot.sole_corners(s), np.full(4, -h), np.ones(4)]) for s in SIDES]

    def __len__(self) -> int:
        return len(self.ticks)

    def __getitem__(self, k: int) -> Tick:
        return self.ticks[k]

    def __iter__(self):
        return iter(self.ticks)

    def at(self, t: float) -> int:
        """Index of the last tick at or before time ``t`` (0 if none)."""
        return max(0, bisect.bisect_right(self.times, t + 1e-9) - 1)

    def sole_corners(self, links: np.ndarray, side: int) -> np.ndarray:
        """The four ground corners (4, 2) of the ``side`` (0 left, 1 right) sole for link frames ``links``."""
        return (links[self._feet[side]] @ self._corners[side].T)[:2].T

    def add(self, time: float, q: np.ndarray, command: np.ndarray, base: np.ndarray, feet: Iterable[bool],
            human: np.ndarray | None = None, person: Support | None = None,
            status: BalanceStatus | None = None) -> Tick:
        """Append the tick of joint angles ``q`` with the torso at ``base`` (4, 4: torso -> world) and the
        ``feet`` (left, right) on the floor; ``human`` (15, 3) is the person as measured (placed here)."""
        frames = self.kin.frames(q)
        links = base @ frames[0]
        com = base[:3, :3] @ self.kin.center_of_mass(q, frames)[0] + base[:3, 3]
        feet = tuple(bool(f) for f in feet)
        down = [s for s in (0, 1) if feet[s]] or [0, 1]
        polygon = support_polygon(np.concatenate([self.sole_corners(links, s) for s in down]))
        if human is not None and self.placement is None:
            self.fit(human[None], links)
        placed = None if human is None else self.placement(human)
        tick = Tick(float(time), np.array(q, float), np.array(command, float), links, com, feet, polygon,
                    margin(polygon, com[:2]), placed, person, status)
        self.ticks.append(tick)
        self.times.append(tick.time)
        return tick

    def fit(self, frames: np.ndarray, links: np.ndarray) -> None:
        """Place the person (frames (n, 15, 3)) on the robot standing with link frames ``links``."""
        target = np.mean([self.sole_corners(links, s).mean(axis=0) for s in (0, 1)], axis=0)
        self.placement = Placement.fit(frames, self.robot, target)

    def finish(self, result: SimulationResult) -> None:
        """Take the balancer's status and the person's support per tick from the loop's ``result``."""
        for k in range(min(len(self.ticks), len(result.times))):
            self.ticks[k] = replace(self.ticks[k], status=result.status[k], person=Support(result.human_support[k]))

    def array(self, field: str) -> np.ndarray:
        """One field of every tick stacked: ``recording.array("q")`` -> (N, 26)."""
        return np.array([getattr(t, field) for t in self.ticks])


def torso_pose(sim: Simulation) -> np.ndarray:
    """The torso's true pose (4, 4: torso -> world) in a `Simulation`."""
    body = sim.data.body("torso")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = body.xmat.reshape(3, 3), body.xpos
    return T


class Recorder:
    """Records ticks into ``recording`` and passes each on to ``listeners`` (the live viewer's ``follow``);
    ``progress`` (e.g. a tqdm bar) advances by one per tick.

    - ``recorder(sim[, status])`` is the simulation loop's ``on_tick``: with the person's ``skeleton`` (the
      clip the loop plays), tick k shows its frame k at the loop's ``rate`` (Hz), as the loop does;
    - ``recorder.measured(time, m, command, human, status)`` serves a real robot's loop (no simulator);
    - ``recorder.record(...)`` takes the tick's numbers as they are (`Recording.add`).
    """

    def __init__(self, recording: Recording, skeleton: Skeleton | None = None,
                 listeners: Iterable[Callable[[Tick], None]] = (), progress=None, rate: float = CONTROL_RATE):
        self.recording, self.listeners, self.progress = recording, list(listeners), progress
        self.clip = None if skeleton is None else resample(skeleton, rate)
        self.detector = SupportDetector()
        self.estimator = Estimator(recording.kin)

    def record(self, time: float, q: np.ndarray, command: np.ndarray, base: np.ndarray, feet: Iterable[bool],
               human: np.ndarray | None = None, status: BalanceStatus | None = None) -> Tick:
        person = None if human is None else self.detector(human)
        tick = self.recording.add(time, q, command, base, feet, human, person, status)
        if self.progress is not None:
            self.progress.update(1)
        for listener in self.listeners:
            listener(tick)
        return tick

    def __call__(self, sim: Simulation, status: BalanceStatus | None = None) -> None:
        k = len(self.recording)
        m, base = sim.measure(), torso_pose(sim)
        t, human = m.time, None
        if self.clip is not None and k < len(self.clip):
            if self.recording.placement is None:  # fitted on the whole clip, not on its first frame
                self.recording.fit(self.clip.positions, base @ self.recording.kin.frames(m.q)[0])
            t, human = self.clip.times[k], self.clip.positions[k]
        self.record(t, m.q, sim.command, base, sim.sole_heights() < OFF_FLOOR, human, status)

    def measured(self, time: float, m: Measurement, command: np.ndarray, human: np.ndarray | None = None,
                 status: BalanceStatus | None = None) -> Tick:
        """A real robot's tick at ``time`` (s, the loop's clock): the torso turned as the IMU says, the
        lower sole on the floor, the soles' middle over the origin, the feet on the floor where the FSRs
        carry load."""
        state = self.estimator(m.q, m.torso, m.fsr)
        base = np.eye(4)
        base[:3, :3] = m.torso
        base[:3, 3] = -np.append(state.soles[:, :2].mean(axis=0), state.soles[:, 2].min())
        return self.record(time, m.q, command, base, state.loaded, human, status)
