"""The HTML report of one simulated imitation: a folder readable offline, nothing fetched.

``DIR/index.html`` links, by relative paths, the matplotlib plots in ``DIR/plots/`` and the MP4
``DIR/robot.mp4`` (`video`), and holds the summary metrics (also in ``DIR/summary.json``). The plots:
joint trajectories (the person's, retargeted without balance; commanded; measured), the GCoM's path in
the support polygon (top view) and its margin, the balance PID's input and output, the support phases
(person, balancer, robot soles), and the direction similarity over time.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from ..atomic import replacing, write_text
from ..balance.ankle import Phase
from ..balance.support import Support
from ..human.skeleton import Skeleton
from ..pipeline import retarget
from .live import Recording
from .video import write_video

if TYPE_CHECKING:
    from ..sim.loop import SimulationResult

DPI = 100
MIN_SPAN = 5.0  # deg, the smallest range of a joint plot's y axis
COLOURS = {"person": "tab:blue", "command": "tab:orange", "measured": "tab:green"}


def _save(fig: Figure, path: Path) -> Path:
    with replacing(path) as temporary:
        fig.savefig(temporary, dpi=DPI)
    return path


def plot_joints(path: Path, result: SimulationResult, person: np.ndarray | None) -> Path:
    """Every joint but the hands: the person's angles (open loop), the commands, the encoders (deg)."""
    names = result.trajectory.joint_names
    shown = [i for i, n in enumerate(names) if not n.endswith("Hand")]
    cols = 4
    rows = math.ceil(len(shown) / cols)
    fig = Figure(figsize=(16, 2.1 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, sharex=True).ravel()
    t = result.times
    for ax, i in zip(axes, shown):
        if person is not None:
            ax.plot(t, np.degrees(person[:, i]), color=COLOURS["person"], lw=1, label="person (retargeted)")
        ax.plot(t, np.degrees(result.command[:, i]), color=COLOURS["command"], lw=1, label="commanded")
        ax.plot(t, np.degrees(result.measured[:, i]), color=COLOURS["measured"], lw=1, ls="--", label="measured")
        ax.set_title(names[i], fontsize=9)
        low, high = ax.get_ylim()
        if high - low < MIN_SPAN:  # a joint that hardly moves: show that, not its noise
            middle = (low + high) / 2
            ax.set_ylim(middle - MIN_SPAN / 2, middle + MIN_SPAN / 2)
        ax.grid(alpha=0.3)
    for ax in axes[len(shown):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=8, loc="best")
    fig.supxlabel("time (s)")
    fig.supylabel("angle (deg)")
    return _save(fig, path)


def plot_gcom(path: Path, recording: Recording) -> Path:
    """Top view of the GCoM's path and the support polygons (every 0.5 s); its margin over time."""
    fig = Figure(figsize=(12, 4.5), layout="constrained")
    top, side = fig.subplots(1, 2, width_ratios=(1, 1.6))
    times = np.array(recording.times)
    every = max(1, int(round(0.5 / np.median(np.diff(times))))) if len(times) > 1 else 1
    for tick in recording.ticks[::every]:
        ring = np.vstack([tick.polygon, tick.polygon[:1]])
        top.plot(ring[:, 0], ring[:, 1], color="tab:green" if tick.margin >= 0 else "tab:red", lw=0.6, alpha=0.35)
    gcom = recording.array("com")[:, :2]
    margin = recording.array("margin")
    top.plot(gcom[:, 0], gcom[:, 1], color="tab:orange", lw=1.2, label="GCoM")
    top.scatter(*gcom[0], color="k", s=12, zorder=3, label="start")
    top.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title="GCoM and support polygons (top view)")
    top.legend(fontsize=8)
    top.grid(alpha=0.3)
    side.plot(times, 1000 * margin, color="tab:orange")
    side.axhline(0.0, color="tab:red", lw=0.8)
    side.set(xlabel="time (s)", ylabel="GCoM inside the polygon (mm)", title="margin (< 0: outside)")
    side.grid(alpha=0.3)
    return _save(fig, path)


def plot_pid(path: Path, result: SimulationResult) -> Path:
    """Per axis, the balance PID's input (the capture point's tilt), the CoM's tilt theta, the output (the
    ankle correction) and its P, I and D terms; shaded where the held pose's MPC drove the legs instead (the
    PIDs' output was then not sent)."""
    ticks = [(t, s) for t, s in zip(result.times, result.status) if s is not None]
    fig = Figure(figsize=(12, 5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    if not ticks:
        axes[0].set_title("no balance controller in this run")
        return _save(fig, path)
    t = np.array([time for time, _ in ticks])
    theta, capture, correction, terms = (np.degrees([getattr(s, field) for _, s in ticks])
                                         for field in ("theta", "capture", "correction", "terms"))
    planned = np.array([s.planned for _, s in ticks])
    for axis, (ax, name, out) in enumerate(zip(axes, ("pitch (x)", "roll (y)"), ("ankle pitch b", "ankle roll a"))):
        ax.plot(t, capture[:, axis], label="capture point tilt (input)", color="tab:blue")
        ax.plot(t, theta[:, axis], label="CoM tilt theta", color="tab:blue", lw=0.8, ls="--")
        ax.plot(t, correction[:, axis], label=f"{out} (output)", color="tab:orange")
        for j, term in enumerate("PID"):
            ax.plot(t, terms[:, axis, j], lw=0.8, label=term)
        if planned.any():
            ax.fill_between(t, 0, 1, where=planned, transform=ax.get_xaxis_transform(), step="post",
                            color="tab:gray", alpha=0.2, lw=0, label="held pose's MPC (PIDs not sent)")
        ax.set(ylabel="deg", title=f"balance PID, {name}")
        ax.legend(fontsize=8, ncol=5)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    return _save(fig, path)


def plot_phases(path: Path, recording: Recording, result: SimulationResult) -> Path:
    """The person's support, the balancer's phase and the robot's soles on the floor, over time."""
    fig = Figure(figsize=(12, 4.5), layout="constrained")
    person, phase, feet = fig.subplots(3, 1, sharex=True)
    t = result.times
    person.step(t, result.human_support, where="post", color="tab:blue")
    person.set(yticks=[s.value for s in Support], yticklabels=[s.name for s in Support], title="person's support")
    if any(s is not None for s in result.status):
        phase.step(t, [np.nan if s is None else int(s.phase) for s in result.status], where="post", color="tab:purple")
    phase.set(yticks=[p.value for p in Phase], yticklabels=[p.name for p in Phase], title="balancer phase")
    down = recording.array("feet").astype(float)
    rt = np.array(recording.times)
    feet.fill_between(rt, 1.05, 1.05 + 0.8 * down[:, 0], step="post", color="tab:green", alpha=0.6, label="left")
    feet.fill_between(rt, 0.05, 0.05 + 0.8 * down[:, 1], step="post", color="tab:olive", alpha=0.6, label="right")
    feet.set(yticks=[0.45, 1.45], yticklabels=["right", "left"], title="robot soles on the floor", xlabel="time (s)")
    for ax in (person, phase, feet):
        ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_similarity(path: Path, result: SimulationResult) -> Path:
    """The direction similarity (mean cosine of the 8 limb directions, person vs robot) per tick."""
    fig = Figure(figsize=(12, 3), layout="constrained")
    ax = fig.subplots()
    similarity = result.trajectory.direction_similarity()
    ax.plot(result.times, similarity, color="tab:blue")
    ax.set(xlabel="time (s)", ylabel="cosine", ylim=(min(0.5, float(np.nanmin(similarity))), 1.01),
           title=f"direction similarity (mean {np.nanmean(similarity):.3f})")
    ax.grid(alpha=0.3)
    return _save(fig, path)


PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>naomimic: {title}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em auto; padding: 0 1.5em; max-width: 1250px; color: #222; }}
table {{ border-collapse: collapse; }} td, th {{ border-bottom: 1px solid #ddd; padding: 0.3em 1em; text-align: left; }}
img, video {{ max-width: 100%; }} h2 {{ margin-top: 1.5em; }}
</style></head><body>
<h1>naomimic: {title}</h1>
<h2>Summary</h2>
<table>{rows}</table>
{sections}
</body></html>
"""


def write_report(directory: str | Path, recording: Recording, result: SimulationResult,
                 skeleton: Skeleton | None = None, summary: dict | None = None, video: bool = True) -> Path:
    """Write the report of ``result`` (and its ``recording``) into ``directory``; returns ``index.html``.
    ``skeleton``, the person's clip, adds the person's own joint angles; ``summary`` replaces
    ``result.summary()``; ``video=False`` leaves out the MP4."""
    directory = Path(directory)
    plots = directory / "plots"
    summary = result.summary() if summary is None else summary
    person = None
    if skeleton is not None:  # the loop's clock: the clip resampled at its rate from its start
        person = retarget(skeleton, recording.version, rate=result.rate).q[: len(result.times)]
    sections = {
        "Robot and person": write_video(recording, directory / "robot.mp4") if video else None,
        "Joint trajectories": plot_joints(plots / "joints.png", result, person),
        "GCoM and support polygon": plot_gcom(plots / "gcom.png", recording),
        "Balance PID": plot_pid(plots / "pid.png", result),
        "Support phases": plot_phases(plots / "phases.png", recording, result),
        "Direction similarity": plot_similarity(plots / "similarity.png", result),
    }
    write_text(directory / "summary.json", json.dumps(summary, indent=2) + "\n")
    blocks = []
    for title, file in sections.items():
        if file is not None:
            src = html.escape(file.relative_to(directory).as_posix())
            media = (f'<video src="{src}" controls loop muted width="640"></video>' if file.suffix == ".mp4"
                     else f'<img src="{src}" alt="{html.escape(title)}">')
            blocks.append(f"<h2>{html.escape(title)}</h2>\n{media}")
    rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in summary.items())
    title = html.escape(Path(summary.get("source") or recording.source or "imitation").name)
    index = directory / "index.html"
    write_text(index, PAGE.format(title=title, rows=rows, sections="\n".join(blocks)))
    return index
