"""The closed loop on a robot: a live source -> `Retargeter` -> the robot, at a fixed rate.

`run` drives any robot with the `NaoqiRobot` methods (start, measure, fallen, send, support, stop):
0. the kernels are compiled (`compile_kernels`) before the robot is touched;
1. start: stiffness on, standing; the safety layer starts from the measured posture;
2. approach: the first frame's command is reached through a second, slow safety layer
   (`APPROACH_FRACTION` of the no-load speed), never a jump; the source's clock starts after it;
3. stream: every tick (1/rate s) one measurement, the latest frame, one command; a tick missed by
   more than a period is skipped, not caught up (as ALMotion does). Every command is the project's
   `SafetyLayer`'s output, for a uniform command clock (one period apart as sent);
4. settle: at the end of input, on Ctrl-C (SIGINT) or when the source fails, the person is blended
   into a standing pose at their place (both feet down, the balancer lands a lifted foot), then
   the robot's safe stop (Crouch, then stiffness off). A second Ctrl-C skips the settling, a third
   aborts the safe stop itself.
A fall stops the stream at once (the fall manager has the robot); a lost connection raises
`RobotLost` and nothing more is sent. Latency per tick: frame pickup -> command posted ("added",
what naomimic adds) and frame arrival -> command posted (also the wait for the tick, < 1/rate).
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from ..balance.ankle import AnkleStrategy, BalanceGains, BalanceStatus, Phase
from ..balance.support import Support, SupportDetector
from ..human.skeleton import Skeleton
from ..human.tracking import standing
from ..pipeline import Retargeter
from ..robot.description import GRAVITY
from ..safety import SafetyLayer
from ..sim.simulation import Measurement
from .naoqi import RobotLost
from .naoqi_cli import BALANCE_MODES

Frame = tuple[float, np.ndarray]  # (source time s, joints (15, 3) m)
OnTick = Callable[[float, Measurement, np.ndarray, np.ndarray, BalanceStatus | None], None]
APPROACH_FRACTION = 0.15  # of the no-load speed
APPROACH_TIMEOUT = 10.0  # s
CONVERGED = 0.01  # rad: the approach is done when every joint is this close and at rest
SETTLE_BLEND = 2.0  # s to blend the last frame into the standing pose
SETTLE_HOLD = 3.0  # s at most to hold it until the balancer is back in double support


class Fell(Exception):
    """The robot fell; ``str(error)`` says how it was detected."""


def compile_kernels(version: str, joints: np.ndarray) -> None:
    """Two ticks of one frame (15, 3) through throwaway retargeters, plain and balanced on the readings
    of a robot standing still: numba compiles the kernels now (about a minute on a first run; later, a
    load from its disk cache), before the robot is woken, rather than while it waits for a command."""
    plain = Retargeter(version)
    balanced = Retargeter(version, balancer=AnkleStrategy(plain.robot))
    weight = np.full(8, plain.robot.total_mass * GRAVITY / 8)
    for t in (0.0, 0.02):  # the second takes the paths that need a first (speed limits, the kept hull)
        q = plain(t, joints)
        balanced(t, joints, Measurement(t, q, np.eye(3), np.zeros(3), np.array([0.0, 0.0, GRAVITY]), weight))


def play(skeleton: Skeleton, speed: float = 1.0) -> Iterator[Frame]:
    """A clip as a live source: frames at their own times (scaled by 1/``speed``). The first comes at
    once; the clock starts when the second is asked for (after the robot's approach)."""
    if not len(skeleton):
        return
    yield float(skeleton.times[0]), skeleton.positions[0]
    start = time.perf_counter()
    for t, joints in zip(skeleton.times[1:], skeleton.positions[1:]):
        time.sleep(max(0.0, start + (t - skeleton.times[1]) / speed - time.perf_counter()))
        yield float(t), joints


class Frames:
    """The latest frame of a source, read by a thread: ``take()`` -> (joints, arrival time, or None
    when that frame was taken before)."""

    def __init__(self, source: Iterator[Frame], clock=time.perf_counter):
        self.source, self.clock = source, clock
        self.frame: Frame | None = None
        self.arrival, self.count, self.taken = 0.0, 0, 0
        self.done = threading.Event()
        self.error: Exception | None = None
        self.lock = threading.Lock()

    def first(self) -> Frame:
        """Block for the source's first frame (in the caller's thread); it counts as taken."""
        try:
            self._put(next(self.source))
        except StopIteration:
            raise ValueError("the source gave no frame") from None
        self.taken = 1
        return self.frame

    def start(self) -> None:
        threading.Thread(target=self._read, daemon=True, name="naomimic-source").start()

    def _put(self, frame: Frame) -> None:
        with self.lock:
            self.frame, self.arrival, self.count = frame, self.clock(), self.count + 1

    def _read(self) -> None:
        try:
            for frame in self.source:
                self._put(frame)
        except Exception as e:  # reported to the loop, which settles, stops and raises it
            self.error = e
        finally:
            self.done.set()

    def take(self) -> tuple[np.ndarray, float | None]:
        with self.lock:
            new, self.taken = self.count != self.taken, self.count
            return self.frame[1], self.arrival if new else None

    @property
    def exhausted(self) -> bool:
        """The source has ended and its last frame was taken."""
        with self.lock:
            return self.done.is_set() and self.count == self.taken


class Ticker:
    """``wait()`` sleeps until the next tick of ``rate`` Hz; a tick missed by more than a period is
    skipped, not caught up (as ALMotion does)."""

    def __init__(self, rate: float, clock=time.perf_counter):
        self.period, self.clock = 1.0 / rate, clock
        self.start, self.k = clock(), 0

    def wait(self) -> None:
        self.k += 1
        late = self.clock() - (self.start + self.k * self.period)
        if late > self.period:
            self.k += int(late / self.period)
        time.sleep(max(0.0, self.start + self.k * self.period - self.clock()))


def held(joints: np.ndarray) -> Callable[[], tuple[np.ndarray, None]]:
    """A frame source for `_Loop.cycle` that is not a live frame (no latency is recorded for it)."""
    return lambda: (joints, None)


@dataclass
class RunResult:
    """Per tick (N,): ``times`` (s from the start of streaming, scheduled), ``commands`` (N, 26) rad,
    ``phase`` ("approach", "stream", "settle"), latencies (s) of each frame's first command (NaN on the
    other ticks); how it ended."""

    times: np.ndarray
    commands: np.ndarray
    phase: list[str]
    added: np.ndarray  # frame pickup -> command posted
    age: np.ndarray  # frame arrival -> command posted
    ended: str  # "end of input", "interrupted", "fell"
    fall: str | None = None

    def latency_ms(self) -> dict:
        """p50 and p99 (ms) of both latencies over the frames (None without any)."""
        out = {}
        for name, x in (("added", self.added), ("arrival", self.age)):
            x = x[np.isfinite(x)] * 1e3
            for p in (50, 99):
                out[f"{name}_p{p}_ms"] = round(float(np.percentile(x, p)), 3) if len(x) else None
        return out

    def record(self) -> dict:
        """Everything, for a JSON file (latencies in ms, null where none)."""
        def ms(x: np.ndarray) -> list:
            return [None if math.isnan(v) else round(v * 1e3, 4) for v in x]
        return {"summary": self.summary(), "times": self.times.tolist(), "phase": self.phase,
                "commands": self.commands.tolist(), "added_ms": ms(self.added), "arrival_ms": ms(self.age)}

    def summary(self) -> dict:
        return {"ended": self.ended, "fall": self.fall, "ticks": len(self.times),
                "streamed": self.phase.count("stream"), "frames": int(np.isfinite(self.added).sum()),
                **self.latency_ms()}


class _Interrupt:
    """SIGINT in the main thread: the first sets ``requested`` (settle and stop), the second raises."""

    def __init__(self):
        self.requested = False
        self.previous = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


class _Loop:
    """One run's state: the retargeter, the safety layer, the recording, and the per-tick cycle.

    Commands are made for a uniform clock, one period (1/rate) apart, whenever they leave: the safety
    layer's limits hold from each command to the next as sent, even when a late tick was skipped."""

    def __init__(self, robot, rate: float, balance: str, clock, interrupt: _Interrupt, on_tick: OnTick | None = None):
        if balance not in BALANCE_MODES:
            raise ValueError(f"balance must be one of {BALANCE_MODES}, got {balance!r}")
        self.robot, self.period, self.balance, self.clock = robot, 1.0 / rate, balance, clock
        self.interrupt, self.on_tick = interrupt, on_tick
        self.ticker = Ticker(rate, clock)
        # the gains tuned for this loop: slower than the simulator's, and later (sim.loop.LOOPS)
        self.balancer = (AnkleStrategy(robot.robot, BalanceGains.of(robot.robot, "naoqi"))
                         if balance == "ankle" else None)
        self.retargeter = Retargeter(robot.version, balancer=self.balancer, safety=False)
        self.safety = SafetyLayer(robot.robot)
        self.support, self.detector = Support.DOUBLE, SupportDetector()
        self.records: list[tuple] = []  # (time, command, phase, added, age)

    def cycle(self, take: Callable[[], tuple[np.ndarray, float | None]], phase: str,
              layers: tuple[SafetyLayer, ...]) -> float:
        """One tick: wait for it, measure, check for a fall, ``take()`` the frame (joints, and its arrival
        time when this is its first command, whose latencies are then recorded), retarget it, limit it
        through ``layers``, send it. Returns the command's time (s)."""
        self.ticker.wait()
        t = len(self.records) * self.period
        m = self.robot.measure()
        reason = self.robot.fallen(m)
        if reason:
            raise Fell(reason)
        picked = self.clock()
        joints, arrival = take()
        if self.balance == "naoqi":
            support = self.detector(joints)
            if support != self.support:
                self.support = support
                self.robot.support(support)
        q = self.retargeter(t, joints, m)
        for layer in layers:
            q = layer(q, self.period)
        self.robot.send(q)
        sent = self.clock()
        first = arrival is not None
        self.records.append((t, q, phase, sent - picked if first else math.nan, sent - arrival if first else math.nan))
        if self.on_tick is not None:
            self.on_tick(t, m, q, joints, None if self.balancer is None else self.balancer.status)
        return t

    def approach(self, start: np.ndarray, frame: Frame) -> None:
        """From the measured posture ``start``, reach the first frame's command through a second, slow
        layer; when both layers are together and at rest, hand over seamlessly."""
        slow = SafetyLayer(self.robot.robot, speed_fraction=APPROACH_FRACTION)
        slow.reset(start)
        self.safety.reset(start)
        while True:
            t = self.cycle(held(frame[1]), "approach", (self.safety, slow))
            together = np.abs(self.safety.q - slow.q).max() < CONVERGED
            at_rest = max(np.abs(self.safety.v).max(), np.abs(slow.v).max()) < CONVERGED / self.period
            if together and at_rest or t >= APPROACH_TIMEOUT or self.interrupt.requested:
                break
        self.safety.reset(slow.q, slow.v)

    def settle(self, last: np.ndarray) -> None:
        """Blend ``last`` into the standing pose, then hold it until the feet are both down."""
        stand = standing(last)
        for k in range(round((SETTLE_BLEND + SETTLE_HOLD) / self.period)):
            w = min(1.0, k * self.period / SETTLE_BLEND)
            w = w**3 * (10.0 + w * (6.0 * w - 15.0))
            self.cycle(held((1.0 - w) * last + w * stand), "settle", (self.safety,))
            down = self.balancer is None or (self.balancer.phase == Phase.DOUBLE and self.balancer.weight == 0.0)
            if w == 1.0 and down:
                return

    def result(self, ended: str, fall: str | None = None) -> RunResult:
        if not self.records:
            return RunResult(np.zeros(0), np.zeros((0, 26)), [], np.zeros(0), np.zeros(0), ended, fall)
        times, commands, phase, added, age = zip(*self.records)
        return RunResult(np.array(times), np.array(commands), list(phase), np.array(added), np.array(age), ended, fall)


def run(source: Iterable[Frame], robot, *, rate: float = 50.0, balance: str = "ankle",
        clock=time.perf_counter, on_tick: OnTick | None = None) -> RunResult:
    """Imitate ``source`` (frames (t, joints (15, 3))) on ``robot`` (started and stopped here) at
    ``rate`` Hz with ``balance`` "ankle" (naomimic's), "naoqi" (NAOqi's whole-body balancer) or "none";
    ``on_tick(t, measurement, command, joints, balance status)`` after each command sent (the viewer).
    Raises `RobotLost` (nothing more is sent) and, after the safe stop, the source's or any other error."""
    interrupt = _Interrupt()
    loop = _Loop(robot, rate, balance, clock, interrupt, on_tick)
    frames = Frames(iter(source), clock)
    first = frames.first()
    compile_kernels(robot.version, first[1])
    with interrupt:
        try:
            loop.approach(robot.start(balance).q, first)
            frames.start()
            while not interrupt.requested and not frames.exhausted:
                loop.cycle(frames.take, "stream", (loop.safety,))
            loop.settle(frames.take()[0])
        except Fell as fall:
            robot.stop()
            return loop.result("fell", str(fall))
        except KeyboardInterrupt:  # the second Ctrl-C: no settling
            robot.stop()
            return loop.result("interrupted")
        except RobotLost:
            raise
        except Exception:
            robot.stop()
            raise
        robot.stop()
    if frames.error is not None:
        raise frames.error
    return loop.result("interrupted" if interrupt.requested else "end of input")
