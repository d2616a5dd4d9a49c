"""The errors users see: bad input (``FILE: problem``, exit status 2) and a diverged simulation (exit 1)."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Input that cannot be used. ``str(error)`` is the one line the CLI prints."""

    def __init__(self, source: str | Path, problem: str):
        self.source, self.problem = str(source), problem
        super().__init__(f"{source}: {problem}")

    def __reduce__(self):  # picklable, so worker processes can report it
        return InputError, (self.source, self.problem)


class UnknownJoints(InputError):
    """Input whose joint, keypoint or marker names the rules do not know (a names file can map them)."""


class Diverged(RuntimeError):
    """The physics diverged (MuJoCo found NaN, infinite or huge state values): the run cannot go on."""
