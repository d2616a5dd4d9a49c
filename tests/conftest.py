"""Shared test fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED_MOCAP = Path(__file__).resolve().parents[1].parent / "shared" / "mocap"


@pytest.fixture(scope="session")
def shared_mocap() -> Path:
    """The real motion captures in ../shared/mocap beside the checkout; skips the test without them."""
    if not SHARED_MOCAP.is_dir():
        pytest.skip(f"no real motion captures at {SHARED_MOCAP} (../shared/mocap beside the checkout)")
    return SHARED_MOCAP


def pytest_configure(config: pytest.Config) -> None:
    """In the main process, before any worker starts: compile the kernels once into numba's disk cache,
    so that the parallel workers, and the processes their tests start, load them instead of each
    compiling them at once (a minute of CPU each on a fresh clone: a stand-in then falls behind)."""
    if hasattr(config, "workerinput"):
        return
    from naomimic.outputs.robot_loop import compile_kernels
    from naomimic.sources.builtin import builtin_motion

    compile_kernels("v6", builtin_motion(segments=("wave",)).positions[0])
