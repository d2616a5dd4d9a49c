"""``naomimic run``: imitate a source on a real NAO through NAOqi, in real time.

    naomimic run --source SOURCE --robot tcp://HOST:9559 [--robot-version v6] [--rate 50]
                 [--balance ankle|naoqi|none] [--record FILE.json] [--view [--port 8080]]

SOURCE: a motion file (played at its own speed), ``builtin`` or ``builtin:SEGMENT,...`` (the
built-in motion, e.g. ``builtin:wave,one_leg_left``), or ``camera:N`` (camera N, live, through
MediaPipe: `naomimic.sources.camera`). Exit status: 0 done, 2 bad input (one line
``naomimic: SOURCE: problem``), 3 the robot was lost or could not be reached, 4 the robot fell,
130 interrupted (Ctrl-C: the robot was settled, crouched and rested first).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator

import numpy as np

from ..cli import EXIT_INTERRUPTED, RATE, Parser, add_output, dispatch, number_in, reading, reading_arguments
from ..errors import InputError
from ..human.skeleton import Skeleton
from ..robot.description import DEFAULT_VERSION, VERSIONS
from ..viewer.cli import Session, add_view_report_args

BALANCE_MODES = ("ankle", "naoqi", "none")  # `robot_loop.run`'s; here, so that the CLI imports little
EXIT_LOST = 3
EXIT_FELL = 4


def register(subparsers: argparse._SubParsersAction, parents: dict) -> None:
    """Add ``run`` to the ``naomimic`` command's subparsers (``parents``: the shared option groups of
    `naomimic.cli`, of which ``run`` takes "reading": it names its robot by URL and its source with
    ``--source``)."""
    r = subparsers.add_parser("run", parents=[parents["reading"]],
                              help="imitate a source on a real NAO (NAOqi) in real time")
    r.add_argument("--source", required=True, help="motion file, 'builtin', 'builtin:SEGMENT,...' or 'camera:N' (live)")
    r.add_argument("--robot", required=True, metavar="URL", help="the robot's NAOqi, tcp://HOST:9559")
    r.add_argument("--robot-version", choices=VERSIONS, default=DEFAULT_VERSION, help="NAO version (default v6)")
    r.add_argument("--rate", type=RATE, default=50.0, help="command rate (Hz, default 50: ALMotion's cycle)")
    r.add_argument("--balance", choices=BALANCE_MODES, default="ankle",
                   help="ankle: naomimic's ankle strategy (default); naoqi: NAOqi's whole-body balancer")
    r.add_argument("--connect-timeout", type=number_in(float, 0.0, 3600.0, above=True), default=5.0,
                   help="seconds to reach the robot (default 5)")
    add_output(r, "--record", metavar="FILE.json",
               help="write every tick (time, phase, command sent, latencies) to this file")
    add_view_report_args(r, report=False)
    r.set_defaults(run=cmd_run)


def read_source(source: str, options: dict | None = None) -> Skeleton:
    """The skeleton named by SOURCE, a file read with `sources.read_motion`'s ``options`` (`cli.reading`);
    `InputError` if it cannot be read."""
    if source == "builtin" or source.startswith("builtin:"):
        from ..sources.builtin import SEGMENT_NAMES, builtin_motion

        segments = tuple(s for s in source.partition(":")[2].split(",") if s) or SEGMENT_NAMES
        unknown = sorted(set(segments) - set(SEGMENT_NAMES))
        if unknown:
            raise InputError(source, f"unknown segments {', '.join(unknown)}: choose from {', '.join(SEGMENT_NAMES)}")
        return builtin_motion(segments=segments)
    from ..sources import read_motion

    return read_motion(source, **(options or {}))


def live(source: str) -> Iterator[tuple[float, np.ndarray]]:
    """The frames of ``camera:N``, live; `InputError` if N is not a number (or, once read, no camera)."""
    from ..sources.camera import open_camera

    index = source.removeprefix("camera:")
    if not index.isdigit():
        raise InputError(source, "is not a camera: give camera:N, N = 0, 1, ...")
    return open_camera(int(index))


def cmd_run(args: argparse.Namespace) -> int:
    if not args.robot.startswith(("tcp://", "tcps://")):
        raise InputError(args.robot, "is not a NAOqi address: give tcp://HOST:9559")
    camera = args.source.startswith("camera:")
    skeleton = None if camera else read_source(args.source, reading(args))
    from ..atomic import write_atomically
    from .naoqi import NaoqiRobot, RobotLost
    from .robot_loop import play, run

    try:
        robot = NaoqiRobot(args.robot_version)
    except ImportError:
        raise InputError("naomimic run", "needs the NAOqi Python SDK: pip install qi") from None
    session = Session(skeleton, args.robot_version, view=True, host=args.host, port=args.port,
                      clocked=False) if args.view else None
    try:
        robot.connect(args.robot, args.connect_timeout)
        info = robot.check()
        print(f"naomimic: {info.model} {info.version} at {args.robot}: imitating {args.source} at {args.rate:g} Hz, "
              f"balance {args.balance} (Ctrl-C stops safely)", file=sys.stderr)
        result = run(live(args.source) if camera else play(skeleton), robot, rate=args.rate, balance=args.balance,
                     on_tick=None if session is None else session.on_robot_tick)
    except RobotLost as e:
        print(f"naomimic: {e}", file=sys.stderr)
        result = None
    finally:
        robot.close()
    if result is not None:
        if args.record is not None:
            write_atomically(args.record, lambda f: json.dump(result.record() | {"rate": args.rate}, f))
        print(json.dumps(result.summary(), indent=2))
        if result.ended == "fell":
            print(f"naomimic: the robot fell ({result.fall})", file=sys.stderr)
    if session is not None:
        session.finish()  # replays what was run, until Ctrl-C
    if result is None:
        return EXIT_LOST
    return {"fell": EXIT_FELL, "interrupted": EXIT_INTERRUPTED}.get(result.ended, 0)


def main(argv: list[str] | None = None) -> int:
    """``python -m naomimic.outputs.naoqi_cli ...``: ``naomimic run`` on its own, same exit statuses."""
    parser = Parser(prog="naomimic")
    register(parser.add_subparsers(dest="command", required=True), {"reading": reading_arguments()})
    return dispatch(parser.parse_args(["run", *(sys.argv[1:] if argv is None else argv)]))


if __name__ == "__main__":
    sys.exit(main())
