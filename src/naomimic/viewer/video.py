"""MP4 of a `Recording`: the simulated NAO rendered by MuJoCo offscreen, the person beside it.

The person (the stick figure), the GCoM with its plumb line and the support polygon are drawn as
MuJoCo decorative geoms in the same scene, so one render shows them side by side on the same floor;
the time and the support phase are MuJoCo's text overlay. Frames are encoded to H.264 by the ffmpeg
binary of ``imageio-ffmpeg``.

Offscreen rendering needs no display with EGL: ``MUJOCO_GL`` defaults to ``egl`` here (``osmesa``
needs libosmesa6). MuJoCo binds `mujoco.Renderer` to a GL backend when it is first imported, which in
naomimic happens long before (the simulation), so the context is made here from ``MUJOCO_GL``.
"""

from __future__ import annotations

import importlib
import os
import sys
import textwrap
import warnings
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from ..atomic import replacing  # noqa: E402
from ..errors import InputError  # noqa: E402
from ..sim.mjcf import modelled_joints  # noqa: E402
from ..sim.simulation import Simulation  # noqa: E402
from .live import BESIDE, Recording, Tick, bone_index  # noqa: E402

SIZE = (640, 360)  # pixels
FPS = 25.0
HUMAN_RGBA = (0.16, 0.43, 0.86, 1.0)
COM_RGBA = (0.9, 0.55, 0.08, 1.0)
INSIDE_RGBA, OUTSIDE_RGBA = (0.12, 0.67, 0.24, 1.0), (0.86, 0.16, 0.16, 1.0)
# Software GL (llvmpipe) speed: shadows, floor reflections and 4x multisampling each cost 2-5x the render
# time, for little at this size; without them a frame takes ~25 ms.
OFF = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION)


def _gl_context(width: int, height: int):
    """A current offscreen OpenGL context of the ``MUJOCO_GL`` backend (egl, osmesa or glfw)."""
    backend = os.environ["MUJOCO_GL"].lower()
    module = importlib.import_module(f"mujoco.{backend if backend in ('osmesa', 'glfw') else 'egl'}")
    context = module.GLContext(width, height)
    context.make_current()
    return context


def check_renderer() -> None:
    """`InputError` unless an offscreen context of the ``MUJOCO_GL`` backend can be made here: run before
    a command that ends in a video, so that a missing GL library fails at once and nothing is written."""
    hook, sys.unraisablehook = sys.unraisablehook, lambda unraisable: None  # a half-made context complains when freed
    try:
        try:
            with warnings.catch_warnings():  # glfw warns of a missing display before it fails: one message here
                warnings.simplefilter("ignore")
                context = _gl_context(16, 16)
                model = mujoco.MjModel.from_xml_string("<mujoco/>")
                mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100).free()
                context.free()
            return
        except Exception as error:  # by backend: a missing library, display or device
            problem = f"{type(error).__name__}: {textwrap.shorten(str(error).split(':')[0], 90, placeholder='...')}"
    finally:  # after the except block, whose end freed the half-made context
        sys.unraisablehook = hook
    raise InputError(f"MUJOCO_GL={os.environ['MUJOCO_GL']}", f"cannot render the video offscreen ({problem}); "
                                                             "EGL needs libegl1, osmesa libosmesa6 (Debian)")


class Painter:
    """Renders ticks of a recording (RGB arrays (height, width, 3)) with one MuJoCo model and GL context."""

    def __init__(self, recording: Recording, size: tuple[int, int] = SIZE, beside: float = BESIDE):
        self.recording, self.beside = recording, np.array([0.0, beside, 0.0])
        self.width, self.height = size
        self.model = Simulation(recording.version).model
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, self.width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, self.height)
        self.model.vis.quality.offsamples = 0
        self.data = mujoco.MjData(self.model)
        robot = recording.robot
        joints = [j.name for j in modelled_joints(robot)]
        self._q = [robot.index(n) for n in joints]
        self._qpos = [self.model.joint(n).qposadr[0] for n in joints]
        self._bones = bone_index()
        self._gl = _gl_context(self.width, self.height)
        self.context = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        self.scene = mujoco.MjvScene(self.model, maxgeom=2000)
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 1.3, 160.0, -14.0
        self.viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self._pixels = np.empty((self.height, self.width, 3), np.uint8)
        self._lookat: np.ndarray | None = None

    def close(self) -> None:
        self.context.free()
        self._gl.free()

    def _pose(self, tick: Tick) -> None:
        base = tick.links[0]
        self.data.qpos[:3] = base[:3, 3]
        mujoco.mju_mat2Quat(self.data.qpos[3:7], base[:3, :3].ravel())
        self.data.qpos[self._qpos] = tick.q[self._q]
        mujoco.mj_kinematics(self.model, self.data)

    def _geom(self, kind: int, rgba, size=(0.0, 0.0, 0.0), pos=(0.0, 0.0, 0.0), line: tuple | None = None) -> None:
        """Add a decorative geom; with ``line`` = (width, a, b) a connector from a to b."""
        if self.scene.ngeom >= self.scene.maxgeom:
            return
        g = self.scene.geoms[self.scene.ngeom]
        mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float), np.eye(3).ravel(),
                            np.asarray(rgba, np.float32))
        if line is not None:
            width, a, b = line
            mujoco.mjv_connector(g, kind, width, np.asarray(a, float), np.asarray(b, float))
        self.scene.ngeom += 1

    def _decorate(self, tick: Tick) -> None:
        capsule, sphere = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE
        if tick.human is not None:
            person = tick.human + self.beside
            for a, b in person[self._bones]:
                if np.all(np.isfinite(a)) and np.all(np.isfinite(b)):
                    self._geom(capsule, HUMAN_RGBA, line=(0.007, a, b))
            for p in person[np.all(np.isfinite(person), axis=1)]:
                self._geom(sphere, HUMAN_RGBA, size=(0.012, 0, 0), pos=p)
        gcom = np.append(tick.com[:2], 0.002)
        self._geom(mujoco.mjtGeom.mjGEOM_CYLINDER, COM_RGBA, size=(0.014, 0.014, 0.001), pos=gcom)
        self._geom(capsule, COM_RGBA, line=(0.002, tick.com, gcom))
        self._geom(sphere, COM_RGBA, size=(0.012, 0, 0), pos=tick.com)
        rgba = INSIDE_RGBA if tick.margin >= 0 else OUTSIDE_RGBA
        corners = np.column_stack([tick.polygon, np.full(len(tick.polygon), 0.003)])
        for a, b in zip(corners, np.roll(corners, -1, axis=0)):
            self._geom(capsule, rgba, line=(0.003, a, b))

    def __call__(self, tick: Tick) -> np.ndarray:
        """The image of ``tick``; the camera follows the middle of the robot and the person, smoothly."""
        self._pose(tick)
        target = np.append(tick.links[0][:2, 3] + self.beside[:2] / 2, 0.25)
        self._lookat = target if self._lookat is None else self._lookat + 0.05 * (target - self._lookat)
        self.camera.lookat[:] = self._lookat
        mujoco.mjv_updateScene(self.model, self.data, self.option, None, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        for flag in OFF:
            self.scene.flags[flag] = 0
        self._decorate(tick)
        mujoco.mjr_render(self.viewport, self.scene, self.context)
        mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT, self.viewport,
                           f"t = {tick.time:.2f} s\n" + tick.phase.replace(" · ", "\n"), "", self.context)
        mujoco.mjr_readPixels(self._pixels, None, self.viewport, self.context)
        return np.flipud(self._pixels)


def frame_ticks(recording: Recording, fps: float = FPS) -> list[int]:
    """The tick shown in each video frame at ``fps``."""
    times = recording.times
    return [recording.at(t) for t in np.arange(times[0], times[-1] + 1e-9, 1.0 / fps)]


def write_video(recording: Recording, path: str | Path, fps: float = FPS, size: tuple[int, int] = SIZE) -> Path:
    """Write the MP4 (H.264) of ``recording`` to ``path``, at ``fps`` frames a second; returns ``path``."""
    import imageio_ffmpeg

    path = Path(path)
    painter = Painter(recording, size)
    try:
        with replacing(path) as temporary:
            writer = imageio_ffmpeg.write_frames(str(temporary), size, fps=fps, macro_block_size=8,
                                                 output_params=["-movflags", "+faststart"])
            writer.send(None)
            try:
                for k in tqdm(frame_ticks(recording, fps), desc="video", unit="frame", disable=None, leave=False):
                    writer.send(np.ascontiguousarray(painter(recording[k])))
            finally:
                writer.close()
    finally:
        painter.close()
    return path
