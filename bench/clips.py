"""naomimic balance on clips that are not in ../shared: falls under a real robot's conditions, one run.

    cd /work/main && .venv/bin/python bench/clips.py PATH [PATH ...]

Acceptance runs the commands on real clips that ../shared does not hold; this runs any: each PATH is a
motion file naomimic reads (any format, videos included) or a folder searched for them. Every clip is
simulated with balance on under the four conditions of `balance.py`'s variants (`STRESS`: the
simulator's loop and `naomimic run`'s loop through NAOqi, each with exact sensors and with a NAO's),
on the gains tuned for each loop. Each cell: standing, with the single support of person / robot, or
the time of the fall; then the mean direction similarity of the run with exact sensors on the
simulator's loop. A file naomimic refuses is listed with its one-line error. The README's table of the
unseen clips is one run of this on the files named there.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from balance import STRESS  # noqa: E402  (bench/balance.py, beside this file)

from naomimic.errors import InputError  # noqa: E402
from naomimic.sim.loop import simulate  # noqa: E402
from naomimic.sources import motion_files, read_motion  # noqa: E402


def paths(given: list[Path]) -> list[Path]:
    """The files named and the motion files in the folders named, in order."""
    return [f for p in given for f in (motion_files(p) if p.is_dir() else [p])]


def clip_table(files: list[Path]) -> list[str]:
    rows = ["| clip | s | " + " | ".join(what for what, _, _ in STRESS) + " | direction similarity |",
            "|---|---|" + "---|" * len(STRESS) + "---|"]
    falls, runs = 0, 0
    for path in files:
        try:
            skeleton = read_motion(path)
        except InputError as error:
            rows.append(f"| {path.name} | - | {error} |" + " |" * len(STRESS))
            continue
        summaries = [simulate(skeleton, sensors=sensors, loop=loop).summary() for _, sensors, loop in STRESS]
        cells = [f"fell at {s['fall_time_s']} s" if s["fell"] else
                 f"up, {s['single_support_s_human']:.2f} / {s['single_support_s_robot']:.2f} s" for s in summaries]
        falls, runs = falls + sum(s["fell"] for s in summaries), runs + len(summaries)
        rows.append(f"| {'/'.join(path.parts[-3:])} | {skeleton.duration:.1f} | {' | '.join(cells)} "
                    f"| {summaries[0]['mean_direction_similarity']:.3f} |")
    rows.append(f"\nFalls: {falls} of {runs} runs. Each cell: standing, with the single support person / robot, "
                "or the fall.")
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("paths", type=Path, nargs="+", help="motion files or folders of them")
    print("\n".join(clip_table(paths(p.parse_args().paths))))


if __name__ == "__main__":
    main()
