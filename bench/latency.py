"""naomimic latency bench: frame arrival -> command on the wire, per output; and the NAOqi streaming call.

    cd /work/main && .venv/bin/python bench/latency.py        (needs qi for the NAOqi rows; ~3 min)

Table 1, the added latency (frame picked up -> command out), p50 and p99 in ms, target p99 <= 2 ms:
- file: `Retargeter` (no balancer: a file has no sensors) + one CSV row written per frame;
- simulator: `Retargeter` with the ankle strategy on the simulation's measurement (the command is
  then handed to MuJoCo; the physics step is the robot's time, not latency);
- NAOqi stand-in: `robot_loop.run` against the stand-in process (kinematic, and `--simulate`), from the
  frame's pickup to the posted ``setAngles``; "arrival" adds the wait for the next 50 Hz tick.
Table 2, the streaming call, against the kinematic stand-in (its model of ALMotion: targets planned once
per 20 ms cycle at fractionMaxSpeed, linear in between; timed moves minimum-jerk): the call's own time,
the lag of the servo references behind the commands, the RMS error after that lag, and the roughness
(RMS acceleration of the references / that of the commands, 1 = as smooth as the commands).
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

from naomimic.balance.ankle import AnkleStrategy
from naomimic.balance.contact import place_feet
from naomimic.human.mapping import mapping
from naomimic.pipeline import Retargeter
from naomimic.robot.ik import solver
from naomimic.sim.simulation import Simulation
from naomimic.sources.builtin import builtin_motion

RATE = 50.0
REPEATS = 3


def pct(x, p) -> float:
    return float(np.percentile(np.asarray(x) * 1e3, p))


def row(name: str, added, arrival=None, note: str = "") -> str:
    a = f"{pct(arrival, 50):.2f} | {pct(arrival, 99):.2f}" if arrival is not None else "- | -"
    return f"| {name} | {len(added)} | {pct(added, 50):.3f} | {pct(added, 99):.3f} | {a} | {note} |"


def file_output(clip) -> list[float]:
    """Retarget each frame and write it as a CSV row (text buffer flushed to a file each frame)."""
    times = []
    with open(os.devnull, "w") as sink:
        for _ in range(REPEATS):
            retargeter, out = Retargeter(), io.StringIO()
            writer = csv.writer(out)
            for t, joints in zip(clip.times, clip.positions):
                start = time.perf_counter()
                q = retargeter(t, joints)
                writer.writerow([f"{t:.6f}"] + [f"{x:.6f}" for x in q])
                sink.write(out.getvalue())
                out.seek(0), out.truncate()
                times.append(time.perf_counter() - start)
    return times[50:]


def simulator_output(clip) -> list[float]:
    sim = Simulation()
    times = []
    for _ in range(REPEATS):
        retargeter = Retargeter(balancer=AnkleStrategy(sim.robot))
        targets, floor = mapping().frame(clip.positions[0])
        m = sim.reset(solver().solve(place_feet(targets, floor, (True, True)), floor))
        retargeter.safety.reset(m.q)
        for t, joints in zip(clip.times, clip.positions):
            start = time.perf_counter()
            q = retargeter(t, joints, m)
            times.append(time.perf_counter() - start)
            m = sim.step(q, 1.0 / RATE)
    return times[50:]


def standin(*flags: str):
    proc = subprocess.Popen([sys.executable, "-m", "naomimic.outputs.standin", "--port", "0", *flags],
                            stdout=subprocess.PIPE, text=True)
    return proc, proc.stdout.readline().split()[1]


def naoqi_run(segments, *flags: str, robot_class=None):
    """One `robot_loop.run` against a fresh stand-in: (result, robot, url, process)."""
    from naomimic.outputs import robot_loop
    from naomimic.outputs.naoqi import NaoqiRobot

    proc, url = standin(*flags)
    robot = (robot_class or NaoqiRobot)("v6")
    robot.connect(url)
    robot.check()
    result = robot_loop.run(robot_loop.play(builtin_motion(segments=segments)), robot, rate=RATE)
    return result, robot, url, proc


def streaming_calls() -> list[str]:
    """Table 2: setAngles at two fractions and posted angleInterpolation, on the wave."""
    import qi

    from naomimic.outputs.naoqi import NaoqiRobot

    class Recorded(NaoqiRobot):
        call, fraction_ = "setAngles", 1.0

        def __init__(self, version):
            super().__init__(version, fraction=self.fraction_)
            self.sent = []  # (post time, q, call time)

        def send(self, q):
            start = time.perf_counter()
            if self.call == "setAngles":
                super().send(q)
            else:
                self.motion.angleInterpolation("Body", [[a] for a in q.tolist()], [[1.0 / RATE]] * len(q), True,
                                               _async=True)
            self.sent.append((start, q.copy(), time.perf_counter() - start))

    rows = []
    for call, fraction in (("setAngles", 1.0), ("setAngles", 0.5), ("angleInterpolation", None)):
        robot_class = type("R", (Recorded,), {"call": call, "fraction_": fraction or 1.0})
        result, robot, url, proc = naoqi_run(("wave",), robot_class=robot_class)
        session = qi.Session()
        session.connect(url)
        history = np.array(json.loads(session.service("StandIn").references()))
        blocking = None
        if call == "angleInterpolation":
            start = time.perf_counter()
            session.service("ALMotion").angleInterpolation("HeadYaw", 0.0, 1.0 / RATE, True)
            blocking = time.perf_counter() - start
        proc.terminate()
        proc.wait()
        rows.append(call_row(call, fraction, robot.sent, history, blocking))
    return rows


def call_row(call: str, fraction, sent, history, blocking) -> str:
    posted = np.array([s[0] for s in sent])
    commands = np.array([s[1] for s in sent])
    cost = [s[2] for s in sent]
    grid = np.arange(posted[0] + 0.1, posted[-1] - 0.1, 0.01)  # 10 ms, inside the streamed span
    def resample(times, values, at):
        return np.column_stack([np.interp(at, times, values[:, j]) for j in range(values.shape[1])])

    def rms_acceleration(x):
        return np.sqrt(np.mean(np.diff(x, 2, axis=0) ** 2))

    ref = resample(history[:, 0], history[:, 1:], grid)
    lags = np.arange(0.0, 0.1, 0.002)
    errors = [np.sqrt(np.mean((ref - resample(posted, commands, grid - lag)) ** 2)) for lag in lags]
    best = int(np.argmin(errors))
    rough = rms_acceleration(ref) / rms_acceleration(resample(posted, commands, grid - lags[best]))
    name = f"{call} fraction {fraction:g}" if fraction else f"{call} (posted), time 1/rate"
    note = f"blocking call: {blocking * 1e3:.1f} ms" if blocking else ""
    return (f"| {name} | {pct(cost, 50):.3f} | {pct(cost, 99):.3f} | {lags[best] * 1e3:.0f} | "
            f"{np.degrees(errors[best]):.3f} | {rough:.2f} | {note} |")


def main() -> None:
    try:
        import qi  # noqa: F401
    except ImportError:
        qi = None
    load = os.getloadavg()[0]
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {load:.1f}, "
          f"Python {platform.python_version()}")
    clip = builtin_motion(RATE)
    Retargeter()(0.0, clip.positions[0])  # numba warm-up
    print("\n| output | frames | added p50 ms | added p99 ms | arrival p50 ms | arrival p99 ms | notes |")
    print("|---|---|---|---|---|---|---|")
    print(row("file (CSV row per frame)", file_output(clip)))
    print(row("simulator (ankle strategy)", simulator_output(clip)))
    if qi is None:
        print("| NAOqi stand-in | - | - | - | - | - | qi not installed |")
        return
    for flags, name in (((), "NAOqi stand-in, kinematic"), (("--simulate",), "NAOqi stand-in, --simulate")):
        added, age, ended = [], [], set()
        for _ in range(REPEATS):
            result, robot, _, proc = naoqi_run(("wave", "arms_up", "one_leg_left"), *flags)
            proc.terminate()
            proc.wait()
            first = np.isfinite(result.added)
            added += list(result.added[first])
            age += list(result.age[first])
            ended.add(result.ended)
        print(row(name, added, age, f"ended: {', '.join(sorted(ended))} ({REPEATS} runs)"))
    print("\n| streaming call | call p50 ms | call p99 ms | lag ms | RMS error deg | roughness | notes |")
    print("|---|---|---|---|---|---|---|")
    for line in streaming_calls():
        print(line)


if __name__ == "__main__":
    main()
