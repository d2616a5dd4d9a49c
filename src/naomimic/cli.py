"""The ``naomimic`` command: argument handling and wiring only.

Bad input ends with exit status 2 and one line ``FILE: problem`` on stderr, never a traceback; a diverged
simulation with exit status 1 and one line.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from importlib import import_module, metadata
from pathlib import Path

from .atomic import check_suffix, check_writable
from .errors import Diverged, InputError
from .robot.description import DEFAULT_VERSION, VERSIONS

EXIT_DIVERGED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


# subcommands defined next to what they run: each module has register(subparsers, parents)
COMMAND_MODULES = ("naomimic.sim.commands", "naomimic.viewer.cli", "naomimic.outputs.naoqi_cli", "naomimic.ros.cli")


def reading_arguments() -> argparse.ArgumentParser:
    """How to read a motion file: the options of every command that reads one (`reading`)."""
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("reading a motion file")
    g.add_argument("--format", help="force the input format (see `naomimic formats`)")
    g.add_argument("--skeleton", type=Path, help="ASF skeleton for an AMC file (default: found beside it)")
    g.add_argument("--names", type=Path, help="joint-name override file for unknown skeletons")
    g.add_argument("--units", choices=("m", "cm", "mm", "inch", "cmu"), help="override length-unit detection")
    g.add_argument("--up", choices=("y", "z", "-y", "-z"), help="override up-axis detection (--up=-y: y points down)")
    g.add_argument("--input-rate", type=RATE, metavar="HZ",
                   help="the input's frame rate, where the file has none or a wrong one")
    return p


def reading(args: argparse.Namespace) -> dict:
    """`sources.read_motion`'s options from `reading_arguments`."""
    return {"format": args.format, "skeleton": args.skeleton, "names": args.names, "units": args.units,
            "up": args.up, "rate": args.input_rate}


def source_arguments() -> argparse.ArgumentParser:
    """The input of every command that reads human motion from a file or the built-in motion."""
    p = argparse.ArgumentParser(add_help=False, parents=[reading_arguments()])
    p.add_argument("input", nargs="?", type=Path, help="motion file (see `naomimic formats`)")
    p.add_argument("--builtin", action="store_true", help="use the built-in motion instead of a file")
    return p


class Parser(argparse.ArgumentParser):
    """argparse, with a bad argument reported as bad input is: exit status 2 and one line (the usage
    stays with --help)."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message} (see {self.prog} --help)\n")


def number_in(kind: type, low: float, high: float, *, above: bool = False):
    """An argparse type: a ``kind`` (int or float) in [low, high], or (low, high] with ``above``; NaN and
    infinities are refused."""
    def convert(text: str):
        value = kind(text)  # argparse turns a ValueError into "invalid <kind> value"
        if not (low < value <= high if above else low <= value <= high):
            raise argparse.ArgumentTypeError(f"must be in {'(' if above else '['}{low:g}, {high:g}], got {text}")
        return value

    convert.__name__ = kind.__name__
    return convert


RATE = number_in(float, 0.0, 1000.0, above=True)  # Hz, for every --rate


Suffixes = Sequence[str] | Callable[[], Sequence[str]]  # a file output's types, or where to find them


def add_output(parser: argparse.ArgumentParser, *flags: str, folder: bool | None = False,
               suffixes: Suffixes = (), **kwargs) -> None:
    """An argument naming a file (``folder`` False), a folder (True) or either (None) that the command
    writes, a file of one of ``suffixes`` if any are given (or a function that gives them, called only for
    the check): `dispatch` checks that it can be written before the command runs, so that a path under a
    file, an unwritable one or a type its writer does not know fails at once and writes nothing."""
    dest = parser.add_argument(*flags, type=Path, **kwargs).dest
    parser.set_defaults(outputs=(*(parser.get_default("outputs") or ()), (dest, folder, suffixes)))


def check_output(path: Path, folder: bool | None) -> None:
    """`InputError` unless ``path`` can be written as a file (``folder`` False), a folder (True) or either
    (None): an existing one of the right kind and writable, or a new one whose nearest existing ancestor is
    a writable folder (the folders between are made), in which a file can be made (`atomic.check_writable`)."""
    if path.exists():
        if folder is True and not path.is_dir():
            raise InputError(path, "is a file, not a folder")
        if folder is False and path.is_dir():
            raise InputError(path, "is a folder, not a file")
        if not os.access(path, os.W_OK):
            raise InputError(path, "cannot be written: permission denied")
        check_writable(path, path if path.is_dir() else path.absolute().parent)
        return
    ancestor = next(p for p in path.absolute().parents if p.exists())
    if not ancestor.is_dir():
        raise InputError(path, f"cannot be written: {ancestor} is a file")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise InputError(path, f"cannot be written: no permission to write in {ancestor}")
    check_writable(path, ancestor)


def read_source(args: argparse.Namespace, path: Path | None = None):
    """The skeleton the command line names: ``path`` (default ``args.input``), or the built-in motion."""
    path = args.input if path is None else path
    if args.builtin or path is None:
        if not args.builtin:
            raise InputError(f"naomimic {args.command}", "give an INPUT file, or --builtin")
        from .sources.builtin import builtin_motion

        return builtin_motion()
    from .sources import read_motion

    return read_motion(path, **reading(args))


def _retarget_one(args: argparse.Namespace, path: Path | None, out: Path | None) -> dict:
    from .human.filters import OneEuro
    from .outputs.files import SUFFIXES, write_trajectory
    from .pipeline import retarget

    if out is not None:
        check_suffix(out, SUFFIXES)
    skeleton = read_source(args, path)
    trajectory = retarget(skeleton, args.robot, rate=args.rate, smoothing=None if args.no_filter else OneEuro())
    if out is not None:
        write_trajectory(trajectory, out)
    return trajectory.summary() | ({"output": str(out)} if out else {})


def _retarget_folder(args: argparse.Namespace) -> int:
    """Every motion file under ``args.input`` -> ``args.output/<name>.csv``, in parallel, errors per file."""
    from tqdm import tqdm

    from .sources import FORMATS, motion_files

    if args.output is None:
        raise InputError(args.input, "is a folder: give an output folder with -o OUTDIR")
    check_output(args.output, folder=True)
    photos = FORMATS["image"].extensions  # a corpus' thumbnails are not motions
    files = [f for f in motion_files(args.input) if not f.name.lower().endswith(photos)]
    if not files:
        raise InputError(args.input, "holds no motion file of a known format (see `naomimic formats`)")
    suffix = ".json" if args.json else ".csv"
    jobs = {}
    errors = []
    with ProcessPoolExecutor(max_workers=args.jobs or os.cpu_count()) as pool:
        for f in files:
            out = args.output / f.relative_to(args.input).with_suffix(suffix)
            jobs[pool.submit(_retarget_one, args, f, out)] = f
        bar = tqdm(as_completed(jobs), total=len(jobs), unit="file", disable=None, file=sys.stderr)
        for job in bar:
            try:
                summary = job.result()
                bar.write(f"{summary['source']}: {summary['frames']} frames -> {summary['output']}", file=sys.stderr)
            except InputError as e:
                errors.append(str(e))
            except Exception as e:  # a reader bug must not stop the others: report it as that file's error
                errors.append(f"{jobs[job]}: {type(e).__name__}: {e}")
    for line in errors:
        print(line, file=sys.stderr)
    print(f"{len(files) - len(errors)} converted, {len(errors)} failed", file=sys.stderr)
    return EXIT_BAD_INPUT if errors else 0


def cmd_retarget(args: argparse.Namespace) -> int:
    if args.input is not None and args.input.is_dir() and not args.builtin:
        return _retarget_folder(args)
    summary = _retarget_one(args, args.input, args.output)
    print(json.dumps(summary, indent=2))
    return 0


def cmd_formats(args: argparse.Namespace) -> int:
    from .sources import FORMATS

    width = max(len(" ".join(fmt.extensions)) for fmt in FORMATS.values())
    for name, fmt in FORMATS.items():
        print(f"{name:10s} {' '.join(fmt.extensions):{width}s}  {fmt.description}")
    return 0


def cmd_camera_setup(args: argparse.Namespace) -> int:
    from .sources.camera import VENV, setup

    if shutil.which(args.python) is None:
        raise InputError(args.python, "no such Python (--python)")
    try:
        print(setup(VENV, args.python, args.force))
    except subprocess.CalledProcessError as error:
        print(f"naomimic camera-setup: setting up MediaPipe failed: {error}", file=sys.stderr)
        return 1
    return 0


def cmd_export_mjcf(args: argparse.Namespace) -> int:
    from .sim.mjcf import export_mjcf

    for path in export_mjcf(args.directory, args.robot):
        print(path)
    return 0


def cmd_export_urdf(args: argparse.Namespace) -> int:
    from .robot.urdf import export_urdf

    print(export_urdf(args.output, args.robot))
    return 0


def parser() -> argparse.ArgumentParser:
    p = Parser(prog="naomimic", description="NAO imitates human motion, and keeps its balance.")
    p.add_argument("--version", action="version", version=f"naomimic {metadata.version('naomimic')}")
    sub = p.add_subparsers(dest="command", required=True)
    robot = argparse.ArgumentParser(add_help=False)
    robot.add_argument("--robot", choices=VERSIONS, default=DEFAULT_VERSION, help="NAO H25 version (default v6)")

    source = source_arguments()
    r = sub.add_parser("retarget", parents=[robot, source], help="motion file(s) -> NAO joint angles (CSV/JSON)")
    add_output(r, "-o", "--output", folder=None, help="OUT.csv or OUT.json (a folder for a folder INPUT)")
    r.add_argument("--rate", type=RATE, help="output rate (Hz, up to 1000); default: the input's")
    r.add_argument("--no-filter", action="store_true", help="skip the One Euro smoothing")
    r.add_argument("--json", action="store_true", help="folder mode: write JSON instead of CSV")
    r.add_argument("--jobs", type=number_in(int, 1, 1024), help="folder mode: worker processes (default: all cores)")
    r.set_defaults(run=cmd_retarget)

    sub.add_parser("formats", help="list the supported input formats").set_defaults(run=cmd_formats)

    c = sub.add_parser("camera-setup", help="make the MediaPipe environment that reads videos and cameras, once",
                       description="Make the MediaPipe environment that reads videos and cameras, in"
                                   " ~/.cache/naomimic/mediapipe-0.10.21 (under $XDG_CACHE_HOME where that is set;"
                                   " NAOMIMIC_MEDIAPIPE_VENV names another folder); prints its Python.")
    c.add_argument("--python", default=sys.executable, help="the base Python, 3.9 to 3.12 (default this one)")
    c.add_argument("--force", action="store_true", help="make it anew even if it is there")
    c.set_defaults(run=cmd_camera_setup)

    m = sub.add_parser("export-mjcf", parents=[robot], help="write the MuJoCo model and scene")
    add_output(m, "directory", folder=True)
    m.set_defaults(run=cmd_export_mjcf)

    u = sub.add_parser("export-urdf", parents=[robot], help="write a URDF of the robot description")
    add_output(u, "output")
    u.set_defaults(run=cmd_export_urdf)

    for module in COMMAND_MODULES:
        import_module(module).register(sub, {"robot": robot, "source": source, "reading": reading_arguments()})
    return p


def dispatch(args: argparse.Namespace) -> int:
    """Run a parsed command: its exit status; bad input (an unknown MUJOCO_GL too) prints one line and
    gives 2, a diverged simulation 1, Ctrl-C 130."""
    try:
        for dest, folder, suffixes in getattr(args, "outputs", ()):
            if getattr(args, dest) is not None:
                known = suffixes() if callable(suffixes) else suffixes
                if known:
                    check_suffix(getattr(args, dest), known)
                check_output(getattr(args, dest), folder)
        return args.run(args)
    except InputError as e:
        print(f"naomimic: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Diverged as e:  # raised before any output is written
        print(f"naomimic {args.command}: {e}", file=sys.stderr)
        return EXIT_DIVERGED
    except RuntimeError as e:  # (after Diverged, one too) MuJoCo, imported as a command starts, refuses
        # an unknown offscreen renderer
        if "MUJOCO_GL" not in str(e):
            raise
        print(f"naomimic: {e} (egl, osmesa or glfw)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("naomimic: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def main(argv: list[str] | None = None) -> int:
    return dispatch(parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
