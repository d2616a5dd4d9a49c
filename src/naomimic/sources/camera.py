"""Videos, photos and cameras: MediaPipe Pose world landmarks -> the canonical `Skeleton`, offline.

MediaPipe 0.10.21 is the last release whose wheel carries its pose model (pose_landmark_full, used
with ``model_complexity=1``), so it runs without a network; it needs numpy < 2 and the project numpy
2. It therefore lives in its own virtual environment, made once by `setup`::

    naomimic camera-setup     # -> ~/.cache/naomimic/mediapipe-0.10.21

(``NAOMIMIC_MEDIAPIPE_VENV`` names another folder). There `camera_worker.py` runs as a separate
process and streams each frame's 33 BlazePose world landmarks as a JSON line; this module, in the
project's environment, turns them into the 15 canonical joints:

- **joints**: head = midpoint of the ears (the nose where an ear is unseen), neck = midpoint of the
  shoulders, torso = centroid of shoulders and hips, the others the landmark of the same name
  (hand = wrist, foot = ankle). BlazePose's left is the person's left.
- **missing**: a landmark of visibility < 0.5 is NaN, except the shoulders and hips: they anchor the
  body frame, and MediaPipe infers them even out of the picture (a webcam's upper-body view).
- **axes**: MediaPipe's world frame is x to the image's right, y down, z away from the camera. The
  proper rotation (x, y, z) -> (x, z, -y) makes z up and keeps handedness, so a person facing the
  camera faces -y and has their left at +x.
- **floor**: the world landmarks are hip-centred in every frame, so the person never travels (fine
  for imitation: NAO stays in place). Each frame's floor is its lowest seen foot point (ankles,
  heels, toe tips); in a frame with none it stays where the last one put it, at first `HIP_HEIGHT`
  below the hips. A person standing on the ground is right; a jump is lost.
- **level**: MediaPipe's axes are the camera's, so a camera set above or below the person and aimed
  at them tilts the whole skeleton by its pitch: the person seems to lean back or forward (Pose2Sim's
  demo cameras look down 16-19 deg). `Level` takes the camera's pitch to be the median, over the
  frames, of the trunk's lean along the camera's axis (hips' midpoint -> shoulders' midpoint: people
  stand upright more often than not; a bow in a minority of the frames does not move a median) and
  turns the skeleton back about the image's horizontal axis. A file is levelled by its first
  `LEVEL_WINDOW` frames if it has `LEVEL_FRAMES` (a photo is not levelled: one frame cannot tell the
  camera's pitch from the person's lean); a live stream by its frames so far, from the first (so that
  the robot's target never jumps by the pitch once there are enough). The camera's roll is left as
  it is: from the trunk it cannot be told from a person's sideways lean.

Times are frame index / fps for a file (``rate`` overrides the fps) and seconds since the first
frame for a camera. `read` is the `FORMATS` reader (a photo is a one-frame skeleton); `stream`
and `open_camera` yield frames live, one at a time, for the closed loop.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

import numpy as np

from naomimic.errors import InputError
from naomimic.human.skeleton import INDEX, JOINTS, Skeleton
from naomimic.sources.tracks import Options

MEDIAPIPE = "mediapipe==0.10.21"
# what mediapipe's pose solution imports, installed first; mediapipe then goes in with --no-deps, for its
# wheel also asks for opencv-contrib-python (which needs libGL: the headless build does here), jax,
# sentencepiece and sounddevice, none of which the pose solution imports.
REQUIREMENTS = ("numpy<2", "opencv-python-headless<4.12", "protobuf>=4.25.3,<5", "absl-py", "attrs",
                "flatbuffers>=2.0", "matplotlib")
VENV = Path(os.environ.get("NAOMIMIC_MEDIAPIPE_VENV") or
            Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "naomimic" / "mediapipe-0.10.21")
SETUP = "naomimic camera-setup"
WORKER = Path(__file__).with_name("camera_worker.py")
READY = ".naomimic-ready"  # written into the environment once its set-up has finished

VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".webm")
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png")

# BlazePose's 33 landmarks: the indices of those used
_BLAZEPOSE = {"nose": 0, "left_ear": 7, "right_ear": 8, "left_shoulder": 11, "right_shoulder": 12,
              "left_elbow": 13, "right_elbow": 14, "left_wrist": 15, "right_wrist": 16, "left_hip": 23,
              "right_hip": 24, "left_knee": 25, "right_knee": 26, "left_ankle": 27, "right_ankle": 28,
              "left_heel": 29, "right_heel": 30, "left_foot_index": 31, "right_foot_index": 32}
# the canonical joints that are the mean of landmarks of other names (the rest: the one of its name)
_MEAN_OF = {"head": ("left_ear", "right_ear"), "neck": ("left_shoulder", "right_shoulder"),
            "torso": ("left_shoulder", "right_shoulder", "left_hip", "right_hip"),
            "left_hand": ("left_wrist",), "right_hand": ("right_wrist",),
            "left_foot": ("left_ankle",), "right_foot": ("right_ankle",)}
_GROUPS = np.array([[_BLAZEPOSE[name] for name in 4 // len(names) * names]  # repeated to 4: one array
                    for names in (_MEAN_OF.get(joint, (joint,)) for joint in JOINTS)])  # (15, 4)
_SIDES = ("left", "right")
_TRUNK = [_BLAZEPOSE[f"{side}_{part}"] for side in _SIDES for part in ("shoulder", "hip")]  # kept unseen
_FEET = [_BLAZEPOSE[f"{side}_{part}"] for side in _SIDES for part in ("ankle", "heel", "foot_index")]
VISIBLE = 0.5
Z_UP = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # MediaPipe world (x right, y down, z away) -> z up
HIP_HEIGHT = 0.9  # m, the hip centre above the floor of a standing 1.7 m adult (0.53 H, Winter 2009)
LEVEL_FRAMES = 30  # frames (~1 s of video) a file needs for its trunks' median lean to count as the camera's pitch
LEVEL_WINDOW = 1800  # frames (~1 min): the median is of the first ones (a camera stays put; bounded cost)


def sniff_video(head: str) -> bool:
    """Whether a file starts like an MP4/MOV (``ftyp`` box), AVI (RIFF) or Matroska/WebM (EBML)."""
    return head[4:8] == "ftyp" or (head[:4] == "RIFF" and head[8:12] == "AVI ") or head[:2] == "\x1aE"


def sniff_image(head: str) -> bool:
    """Whether a file starts like a PNG or a JPEG (JFIF or Exif header); binary bytes read as U+FFFD."""
    return head[1:4] == "PNG" or head[6:10] in ("JFIF", "Exif")


def read(path: Path, options: Options) -> Skeleton:
    """The skeleton of the person in a video or photo (a photo: one frame at 0 s). Metres, z up,
    floor at z = 0 (see the module doc); ``options.rate`` overrides the video's fps, the other
    options do not apply (MediaPipe's units and axes are known)."""
    landmarks = list(world_landmarks(str(path)))
    if not landmarks:
        raise InputError(path, "no frame could be read")
    frames = list(to_joints(landmarks, Level.of(seen for _, seen in landmarks).rotation()))
    times = np.array([t for t, _ in frames])
    positions = np.array([joints for _, joints in frames])
    if np.isnan(positions).all():
        raise InputError(path, "MediaPipe found no person in it")
    if options.rate:
        times = np.arange(len(times)) / options.rate
    return Skeleton(times, positions, str(path))


def open_camera(index: int = 0) -> Iterator[tuple[float, np.ndarray]]:
    """Camera ``index``'s frames live: (seconds since the first frame, joints (15, 3) m, z up). Each
    step gives the newest frame: those a slower consumer had no time for are dropped, never queued."""
    return stream(f"camera:{index}", newest=True)


def stream(source: str | Path, newest: bool = False) -> Iterator[tuple[float, np.ndarray]]:
    """The frames of a video, photo or ``camera:N`` one at a time, as MediaPipe gives them: (time s,
    joints (15, 3) m, z up, floor at z = 0; all NaN where it found no person). ``newest``: each step
    the newest frame, the older ones dropped (for live sources)."""
    return to_joints(world_landmarks(str(source), newest))


def to_joints(frames: Iterable[tuple[float, np.ndarray | None]],
              rotation: np.ndarray | None = None) -> Iterator[tuple[float, np.ndarray]]:
    """(time, 33 world landmarks (33, 4): x, y, z m and visibility, or None) -> (time, joints (15, 3)):
    the canonical joints, z up, levelled by ``rotation`` (3, 3; default: `Level`'s of the frames so
    far, from the first), floor at z = 0 (see the module doc)."""
    floor = -HIP_HEIGHT
    level = Level(least=1)
    for t, landmarks in frames:
        if landmarks is None:
            yield t, np.full((len(JOINTS), 3), np.nan)
            continue
        if rotation is None:
            level.add(landmarks)
        points = _points(landmarks) @ (level.rotation() if rotation is None else rotation).T
        if np.isfinite(feet := points[_FEET, 2]).any():
            floor = np.nanmin(feet)
        joints = points[_GROUPS].mean(axis=1)
        if np.isnan(joints[INDEX["head"]]).any():
            joints[INDEX["head"]] = points[_BLAZEPOSE["nose"]]
        joints[:, 2] -= floor
        yield t, joints


def _points(landmarks: np.ndarray) -> np.ndarray:
    """The landmarks (33, 4) as points (33, 3) in z-up axes, NaN where unseen (but the trunk's)."""
    points = landmarks[:, :3] @ Z_UP.T
    unseen = landmarks[:, 3] < VISIBLE
    unseen[_TRUNK] = False
    points[unseen] = np.nan
    return points


class Level:
    """The camera's ``pitch`` (rad, > 0: the skeleton seems to lean away from the camera) from the
    first `LEVEL_WINDOW` frames ``add``-ed (module doc), once there are ``least``, and ``rotation()``,
    about x, that takes it back."""

    def __init__(self, least: int = LEVEL_FRAMES):
        self.least, self.pitch = least, 0.0
        self._leans: list[float] = []  # per frame, rad: atan2(trunk_y, trunk_z), y away from the camera

    @classmethod
    def of(cls, frames: Iterable[np.ndarray | None]) -> Level:
        """The estimate from ``frames`` (landmarks (33, 4), or None: no person)."""
        level = cls()
        for landmarks in frames:
            level.add(landmarks)
        return level

    def add(self, landmarks: np.ndarray | None) -> None:
        if landmarks is None or len(self._leans) >= LEVEL_WINDOW:
            return
        shoulders, hips = (landmarks[_TRUNK, :3] @ Z_UP.T).reshape(2, 2, 3).transpose(1, 0, 2)  # (left, right)
        trunk = shoulders.mean(axis=0) - hips.mean(axis=0)
        self._leans.append(math.atan2(trunk[1], trunk[2]))
        if len(self._leans) >= self.least:
            self.pitch = float(np.median(self._leans))

    def rotation(self) -> np.ndarray:
        """The rotation (3, 3) about x by ``pitch``: it turns a trunk leaning by ``pitch`` upright."""
        c, s = math.cos(self.pitch), math.sin(self.pitch)
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def world_landmarks(source: str, newest: bool = False) -> Iterator[tuple[float, np.ndarray | None]]:
    """The worker's frames of ``source`` (a file or ``camera:N``): (time s, landmarks (33, 4) or None);
    ``newest``: see `stream`. Problems raise `InputError` naming the source; closing the iterator
    ends the worker."""
    python = mediapipe_python(source)
    with tempfile.TemporaryFile() as log, subprocess.Popen(
        [python, "-I", WORKER, source], stdout=subprocess.PIPE, stderr=log, text=True
    ) as worker:
        try:
            header = json.loads(worker.stdout.readline() or "{}")
            if "error" in header:
                raise InputError(source, header["error"])
            for line in _newest(worker.stdout) if newest else worker.stdout:
                frame = json.loads(line)
                yield frame["t"], None if frame["landmarks"] is None else np.array(frame["landmarks"])
        except BaseException:  # an error, or the consumer closed the iterator early: end the worker
            worker.kill()
            raise
        if worker.wait():  # it failed by itself: say its last words
            log.seek(0)
            lines = log.read().decode(errors="replace").strip().splitlines() or ["no message"]
            raise InputError(source, f"the MediaPipe worker failed ({lines[-1]})")


def _newest(lines: IO[str]) -> Iterator[str]:
    """Each step the newest line of ``lines``, which a thread reads as they come, dropping older ones."""
    slot: list[str | None] = []  # the newest line not yet taken; None: the end
    ready = threading.Condition()

    def read() -> None:
        with contextlib.suppress(ValueError, OSError):  # the file closed under it: the end
            for line in lines:
                with ready:
                    slot[:] = [line]
                    ready.notify()
        with ready:
            slot.append(None)
            ready.notify()

    threading.Thread(target=read, daemon=True).start()
    while True:
        with ready:
            ready.wait_for(lambda: slot)
            line = slot.pop(0)
        if line is None:
            return
        yield line


def mediapipe_python(source: str | Path = "naomimic") -> Path:
    """The Python of the MediaPipe environment; `InputError` naming ``source`` and `SETUP` if absent."""
    python = _python(VENV)
    if not (VENV / READY).is_file() or not python.is_file():
        raise InputError(source, f"reading videos needs the MediaPipe environment: run `{SETUP}` once ({VENV})")
    return python


def setup(venv: Path = VENV, base: str = sys.executable, force: bool = False) -> Path:
    """Make the MediaPipe environment at ``venv`` with the Python ``base`` (3.9 to 3.12), unless it is
    there already (``force``: anew); its Python."""
    if (venv / READY).is_file() and not force:
        return _python(venv)
    (venv / READY).unlink(missing_ok=True)
    subprocess.run([base, "-m", "venv", *["--clear"] * force, venv], check=True)
    pip = [_python(venv), "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
    subprocess.run([*pip, *REQUIREMENTS], check=True)
    subprocess.run([*pip, "--no-deps", MEDIAPIPE], check=True)
    subprocess.run([_python(venv), "-I", "-c", "import cv2, mediapipe"], check=True)
    (venv / READY).write_text(MEDIAPIPE + "\n")
    return _python(venv)


def _python(venv: Path) -> Path:
    return venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
