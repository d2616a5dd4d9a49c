"""The viewer on the command line: ``naomimic view``, and ``--view`` / ``--report`` for other commands.

A command that simulates wraps the loop in a `Session`::

    session = Session.from_args(args, skeleton)
    result = simulate(skeleton, args.robot, on_tick=session.on_tick)
    print(summary)
    session.finish(result, summary)  # writes --report DIR; with --view, serves until Ctrl-C

The session shows a progress bar (on a terminal only), records every tick, follows the run live in the
viewer page and, once the run is over, plays it back with a timeline. A real robot's loop hands each
cycle to ``session.on_robot_tick(time, measurement, command, human, status)`` and ends with
``session.finish()``.
"""

from __future__ import annotations

import argparse
import contextlib
import queue
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from tqdm import tqdm

from ..cli import add_output, number_in
from ..robot.description import DEFAULT_VERSION

if TYPE_CHECKING:
    import numpy as np

    from ..balance.ankle import BalanceStatus
    from ..human.skeleton import Skeleton
    from ..sim.loop import SimulationResult
    from ..sim.simulation import Measurement, Simulation

HOST, PORT = "127.0.0.1", 8080


@contextlib.contextmanager
def _ctrl_c():
    """Within it, SIGINT raises KeyboardInterrupt even in a process started with SIGINT ignored (as a
    shell starts a background job, and whatever it starts): the replay ends on Ctrl-C or ``kill -INT``,
    as the robot's loop does (`outputs.robot_loop`)."""
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.default_int_handler) if main else None
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


class Session:
    """Recording, progress bar, live viewer (``view``) and report (``report``: a folder) of one run."""

    def __init__(self, skeleton: Skeleton | None, version: str = DEFAULT_VERSION, *, view: bool = False,
                 host: str = HOST, port: int = PORT, report: Path | None = None, clocked: bool = True,
                 rate: float | None = None):
        """``clocked``: the run ticks through the clip at ``rate`` (Hz, default the simulator's: a
        simulation; the progress bar counts to its end); False for a robot's loop, whose bar counts ticks
        (``skeleton``: None for a live source), and records its ticks in a thread of its own."""
        from ..sim.loop import CONTROL_RATE  # here, not at the top: registering the commands stays light
        from .live import Recorder, Recording

        self.skeleton, self.report = skeleton, report
        if report is not None:  # the report's MP4
            from .video import check_renderer

            check_renderer()
        self.recording = Recording(version, "live" if skeleton is None else skeleton.source)
        self.viewer = None
        if view:
            from .scene import Viewer

            self.viewer = Viewer(self.recording, host, port, verbose=False)
            print(f"viewer: {self.viewer.url}", file=sys.stderr)
        self.recorder = Recorder(self.recording, skeleton, [self.viewer.follow] if self.viewer else (),
                                 rate=rate or CONTROL_RATE)
        total = len(self.recorder.clip) if clocked else None
        self.progress = self.recorder.progress = tqdm(total=total, desc="imitate", unit="tick", disable=None,
                                                      file=sys.stderr, leave=False)
        self._ticks: queue.SimpleQueue | None = None if clocked else queue.SimpleQueue()  # a robot's, see on_robot_tick
        self._worker = None if clocked else threading.Thread(target=self._record_robot_ticks, daemon=True)
        if self._worker is not None:
            self._worker.start()

    @classmethod
    def from_args(cls, args: argparse.Namespace, skeleton: Skeleton, rate: float | None = None) -> Session:
        """The session that the options of `add_view_report_args` ask for, of a loop at ``rate``."""
        return cls(skeleton, args.robot, view=args.view, host=args.host, port=args.port, report=args.report,
                   rate=rate)

    def on_tick(self, sim: Simulation, status: BalanceStatus | None = None) -> None:
        """The simulation loop's ``on_tick``."""
        self.recorder(sim, status)

    def on_robot_tick(self, time: float, m: Measurement, command: np.ndarray, human: np.ndarray | None = None,
                      status: BalanceStatus | None = None) -> None:
        """A robot loop's ``on_tick`` (a session made with ``clocked=False``): the tick is only queued. The
        session's thread records it (`Recorder.measured`: FK, support polygon) and shows it, which took
        1.2 ms median alone and 6 ms median, 24 ms p99 with the viewer's scene updates (measured), so that
        this work never holds up the control loop's next tick; `finish` waits until all are recorded."""
        self._ticks.put((time, m, command, human, status))

    def _record_robot_ticks(self) -> None:
        while (tick := self._ticks.get()) is not None:
            self.recorder.measured(*tick)

    def finish(self, result: SimulationResult | None = None, summary: dict | None = None) -> None:
        """After the run: write the report (of a simulation's ``result``), then (with a viewer) play the run
        back until Ctrl-C. A robot's run, recorded through `on_robot_tick`, has no ``result``."""
        if self._worker is not None:
            self._ticks.put(None)
            self._worker.join()
        self.progress.close()
        if result is not None:
            self.recording.finish(result)
        if self.report is not None and result is not None:
            from .report import write_report

            index = write_report(self.report, self.recording, result, self.skeleton, summary)
            print(f"report: {index}", file=sys.stderr)
        if self.viewer is not None:
            with _ctrl_c():
                try:  # from here on a Ctrl-C, however early, closes the viewer
                    self.viewer.done()
                    print(f"viewer: {self.viewer.url} (Ctrl-C to stop)", file=sys.stderr)
                    while True:
                        time.sleep(1.0)
                except KeyboardInterrupt:
                    pass
                finally:
                    self.viewer.close()


def _server_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", type=number_in(int, 0, 65535), default=PORT,
                        help=f"viewer port (default {PORT}; the next free one if taken)")
    parser.add_argument("--host", default=HOST,
                        help=f"viewer address (default {HOST}: this machine only; 0.0.0.0 opens it to the network)")


def add_view_report_args(parser: argparse.ArgumentParser, report: bool = True) -> None:
    """``--view``, ``--host``, ``--port`` and (with ``report``, for a simulation) ``--report DIR``."""
    parser.add_argument("--view", action="store_true", help="follow the run in a web viewer, then replay it")
    _server_args(parser)
    if report:
        add_output(parser, "--report", folder=True, metavar="DIR", help="write an HTML report (plots, video) into DIR")
    else:
        parser.set_defaults(report=None)


def cmd_view(args: argparse.Namespace) -> int:
    from ..cli import read_source
    from ..sim.loop import simulate

    skeleton = read_source(args)
    session = Session(skeleton, args.robot, view=True, host=args.host, port=args.port, report=args.report)
    result = simulate(skeleton, args.robot, balance=not args.no_balance, on_tick=session.on_tick)
    session.finish(result)
    return 0


def register(sub, parents: dict) -> None:
    """Add ``naomimic view [INPUT] [--builtin] [--robot v6] [--port 8080] [--host 127.0.0.1] [--report DIR]``."""
    v = sub.add_parser("view", parents=[parents["robot"], parents["source"]],
                       help="imitate a motion in the simulator and watch it in a web viewer")
    _server_args(v)
    v.add_argument("--no-balance", action="store_true", help="run without the ankle strategy")
    add_output(v, "--report", folder=True, metavar="DIR", help="also write an HTML report into DIR")
    v.set_defaults(run=cmd_view)
