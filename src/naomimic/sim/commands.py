"""The simulator's commands: ``simulate``, ``step-response``, ``tune`` and ``demo``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

from ..cli import add_output, number_in

STEP_PHASES = ("double", "single-pitch", "single-roll")
LOOP_NAMES = ("simulator", "naoqi")  # sim.loop.LOOPS's, named here for a light parser
LOOP_HELP = ("the control loop: the simulator's (default: 100 Hz) or naomimic run's through NAOqi (50 Hz, the"
             " readings 60 ms late)")


def _plot_types() -> tuple[str, ...]:
    """The file suffixes matplotlib saves figures as (.png, .pdf, .svg, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(f".{kind}" for kind in FigureCanvasBase.get_supported_filetypes())


def _write_json(path: Path | None, data) -> None:
    if path is not None:
        from ..atomic import write_atomically

        write_atomically(path, lambda f: json.dump(data, f, indent=2))


def cmd_simulate(args: argparse.Namespace) -> int:
    from ..cli import read_source
    from ..viewer.cli import Session
    from .loop import LOOPS, simulate
    from .sensors import MODELS

    skeleton = read_source(args)
    if args.video is not None:
        from ..viewer.video import check_renderer

        check_renderer()
    session = Session.from_args(args, skeleton, LOOPS[args.loop].rate)
    result = simulate(skeleton, args.robot, balance=not args.no_balance, sensors=MODELS[args.sensors],
                      on_tick=session.on_tick, loop=args.loop)
    summary = {"source": skeleton.source, "robot": args.robot, "balance": not args.no_balance,
               "sensors": args.sensors, "loop": args.loop} | result.summary()
    print(json.dumps(summary, indent=2))
    _write_json(args.json, summary)
    if args.video is not None:
        from ..viewer.video import write_video

        session.recording.finish(result)
        print(f"video: {write_video(session.recording, args.video)}", file=sys.stderr)
    session.finish(result, summary)  # writes --report DIR; with --view, serves until Ctrl-C
    return 0


def _plot(path: Path, responses, pushes=()) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1 + bool(pushes), 1, figsize=(7, 3.5 * (1 + bool(pushes))), layout="constrained",
                             squeeze=False)
    ax = axes[0, 0]
    for r in responses:
        s = r.summary()
        ax.plot(r.times, [math.degrees(x) for x in r.theta],
                label=f"{s['loop']} loop: settling {s['settling_time_s']} s, overshoot {100 * s['overshoot']:.0f} %")
    ax.set(xlabel="time after release (s)", title=f"step response, {responses[0].phase} support")
    if pushes:
        ax = axes[1, 0]
        for p in pushes:
            ax.plot(p.times, [math.degrees(x) for x in p.theta],
                    label=f"push {p.impulse:+.2f} N s: peak {math.degrees(p.peak):.1f} deg, "
                          f"recovery {p.recovery_time:.2f} s" + (", fell" if p.fell else ""))
        ax.set(xlabel="time after the push began (s)", title="pushes (feedback on)")
    for ax in axes[:, 0]:
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set(ylabel="CoM tilt from the reference (deg)")
        ax.legend()
        ax.grid(alpha=0.3)
    from ..atomic import replacing

    with replacing(path) as temporary:
        fig.savefig(temporary, dpi=120)
    plt.close(fig)


def cmd_step_response(args: argparse.Namespace) -> int:
    from .sensors import MODELS
    from .step_response import StepExperiment

    experiment = StepExperiment(args.phase, args.robot, loop=args.loop, held=not args.pids,
                                sensors=MODELS[args.sensors])
    responses = [experiment.run(tilt_deg=args.tilt_deg, closed_loop=closed) for closed in (True, False)]
    pushes = [experiment.push(side=side) for side in (0, 1)] if args.push else []
    summary = [r.summary() for r in responses + pushes]
    print(json.dumps(summary, indent=2))
    _write_json(args.json, summary)
    if args.plot is not None:
        _plot(args.plot, responses, pushes)
        print(f"plot: {args.plot}", file=sys.stderr)
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from ..balance.ankle import BalanceGains
    from ..balance.tuning import DECIMALS, tune
    from ..robot.description import load_robot

    def row(g) -> str:  # nao.toml's [kp, ki, kd, d]
        return "[" + ", ".join(f"{v:.{DECIMALS}f}" for v in (g.pid.kp, g.pid.ki, g.pid.kd, g.damping)) + "]"

    # each axis tuned with those before it at their new gains; a loop with no stored gains starts from
    # the simulator's
    robot = load_robot(args.robot)
    gains = BalanceGains.of(robot, args.loop if args.loop in robot.balance else "simulator")
    print(f"[balance.{args.loop}.{args.robot}]")
    for phase in args.phase or ("double", "double-roll", "single-pitch", "single-roll"):
        r = tune(phase, args.robot, args.evaluations, args.loop, gains)
        gains = replace(gains, **{r["field"]: r["gains"]})
        print(f"# {phase}: Ku {r['ku']:.3f}, Tu {r['tu']:.3f} s, Ziegler-Nichols {row(r['zn'])} (cost {r['zn_cost']:.3f})"
              f" -> cost {r['cost']:.3f}")
        print(f"{r['field']} = {row(r['gains'])}", flush=True)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from ..sources.builtin import builtin_motion
    from ..viewer.cli import Session
    from .loop import simulate

    skeleton = builtin_motion()
    session = Session(skeleton, args.robot, report=args.output)
    result = simulate(skeleton, args.robot, on_tick=session.on_tick)
    summary = {"source": "builtin", "robot": args.robot, "balance": True} | result.summary()
    print(json.dumps(summary, indent=2))
    session.finish(result, summary)  # the report: summary, plots, the MP4 of the robot beside the person
    return 0


SENSORS = dict(choices=("ideal", "noisy"), default="ideal",
               help="the controller's readings: exact (default), or with a NAO's encoder resolution, IMU and FSR"
                    " noise and a tick of latency (naomimic/sim/sensors.py)")


def register(sub, parents: dict) -> None:
    from ..viewer.cli import add_view_report_args

    s = sub.add_parser("simulate", parents=[parents["robot"], parents["source"]],
                       help="imitate a motion with NAO in the MuJoCo simulator")
    s.add_argument("--no-balance", action="store_true", help="run without the ankle strategy")
    s.add_argument("--sensors", **SENSORS)
    s.add_argument("--loop", choices=LOOP_NAMES, default="simulator", help=LOOP_HELP + ", with its gains")
    add_output(s, "--json", help="write the summary to OUT.json")
    add_output(s, "--video", suffixes=(".mp4",), help="write an MP4 of the robot beside the person to OUT.mp4")
    add_view_report_args(s)
    s.set_defaults(run=cmd_simulate)

    r = sub.add_parser("step-response", parents=[parents["robot"]],
                       help="the seed's balance experiment: tilt the CoM, release, measure")
    r.add_argument("--phase", choices=STEP_PHASES, default="double")
    r.add_argument("--tilt-deg", type=number_in(float, 0.0, 15.0, above=True), default=4.0,
                   help="initial tilt (deg, up to 15; default 4)")
    r.add_argument("--push", action="store_true",
                   help="also push the torso each way (the tuning's push: the capture point 80 %% of the way to the"
                        " support polygon's edge), feedback on")
    r.add_argument("--loop", choices=LOOP_NAMES, default="simulator", help=LOOP_HELP)
    r.add_argument("--sensors", **dict(SENSORS, help=SENSORS["help"] + "; on noisy readings theta is measured on"
                                                                        " the simulator's exact ones"))
    r.add_argument("--pids", action="store_true",
                   help="the ankle strategy's PIDs alone (what `tune` tunes), without the held pose's MPC")
    add_output(r, "--json", help="write the results to OUT.json")
    add_output(r, "--plot", suffixes=_plot_types,
               help="plot the responses to OUT.png (or another type matplotlib writes)")
    r.set_defaults(run=cmd_step_response)

    t = sub.add_parser("tune", parents=[parents["robot"]],
                       help="tune the balance gains, PID and torso damping (Ziegler-Nichols, then optimisation)")
    t.add_argument("--phase", action="append", choices=("double", "double-roll", "single-pitch", "single-roll"))
    t.add_argument("--evaluations", type=number_in(int, 1, 100000), default=40,
                   help="simulations per axis for Nelder-Mead")
    t.add_argument("--loop", choices=LOOP_NAMES, default="simulator", help=LOOP_HELP)
    t.set_defaults(run=cmd_tune)

    d = sub.add_parser("demo", parents=[parents["robot"]], help="the built-in motion in the simulator, with a report")
    add_output(d, "-o", "--output", folder=True, default=Path("out/demo"), help="report folder (default out/demo)")
    d.set_defaults(run=cmd_demo)
