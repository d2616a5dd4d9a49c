"""Videos, photos and cameras through MediaPipe (naomimic.sources.camera).

Without MediaPipe: the landmark -> joint mapping (axes, sides, visibility, floor) on synthetic
BlazePose landmarks, and the worker protocol with a fake worker. With the MediaPipe environment
(`naomimic camera-setup`; the tests skip without it, or fail with
NAOMIMIC_REQUIRE_MEDIAPIPE=1): real photos and footage of people read from installed packages
(matplotlib's Grace Hopper, in the MediaPipe environment; Debian's opencv-doc: basketball1.png, a
person standing, and vtest.avi, pedestrians), and a mannequin rendered by MuJoCo performing the
built-in motion, read end to end into `retarget` and compared with the motion it performed.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from naomimic.errors import InputError
from naomimic.human.skeleton import INDEX, JOINTS, Skeleton
from naomimic.pipeline import retarget
from naomimic.sources import camera, read_motion
from naomimic.sources.builtin import builtin_motion
from naomimic.sources.tracks import Options
from readings import LIMB_BONES

OPENCV_DATA = Path("/usr/share/doc/opencv-doc/examples/data")  # Debian's opencv-doc
DOWNWARDS = ("head", "neck", "torso", "left_hip", "left_knee", "left_foot")  # of a standing person


# ---- Synthetic landmarks: the mapping ----------------------------------------------------------------

def standing() -> np.ndarray:
    """BlazePose world landmarks (33, 4) of a person standing, facing the camera, written in
    MediaPipe's own axes: x to the image's right (the person's left), y down, z away from the camera."""
    left = {"ear": (0.07, -0.60, 0), "shoulder": (0.18, -0.45, 0), "elbow": (0.20, -0.18, 0),
            "wrist": (0.20, 0.05, -0.02), "hip": (0.10, 0, 0), "knee": (0.10, 0.42, 0), "ankle": (0.10, 0.82, 0),
            "heel": (0.10, 0.86, 0.05), "foot_index": (0.10, 0.88, -0.12)}
    landmarks = np.zeros((33, 4))
    landmarks[:, 3] = 1.0  # all seen
    landmarks[camera._BLAZEPOSE["nose"], :3] = 0, -0.62, -0.10  # nearer the camera than the ears
    for name, (x, y, z) in left.items():
        landmarks[camera._BLAZEPOSE[f"left_{name}"], :3] = x, y, z
        landmarks[camera._BLAZEPOSE[f"right_{name}"], :3] = -x, y, z
    return landmarks


def joints_of(*frames: np.ndarray | None) -> np.ndarray:
    return np.array([joints for _, joints in camera.to_joints((0.1 * i, f) for i, f in enumerate(frames))])


def facing(joints: np.ndarray) -> np.ndarray:
    """The unit direction a person faces (..., 3): left x up (x forward, y left, z up: y x z = x)."""
    left = joints[..., INDEX["left_shoulder"], :] - joints[..., INDEX["right_shoulder"], :]
    up = joints[..., INDEX["neck"], :] - joints[..., INDEX["torso"], :]
    forward = np.cross(left, up)
    return forward / np.linalg.norm(forward, axis=-1, keepdims=True)


def test_axes_sides_and_floor():
    (joints,) = joints_of(standing())
    heights = [joints[INDEX[name], 2] for name in DOWNWARDS]
    assert heights == sorted(heights, reverse=True)
    assert joints[INDEX["left_shoulder"], 0] > 0 > joints[INDEX["right_shoulder"], 0]  # left stays left
    assert joints[INDEX["left_foot"], 0] > 0 > joints[INDEX["right_foot"], 0]
    assert facing(joints) == pytest.approx([0, -1, 0], abs=1e-9)  # towards the camera
    assert joints[INDEX["left_hip"], 2] == pytest.approx(0.88)  # the toe tips, lowest, on the floor
    assert joints[INDEX["head"], 2] == pytest.approx(0.88 + 0.60)  # the ears' midpoint
    assert joints[INDEX["torso"]] == pytest.approx([0, 0, 0.88 + 0.45 / 2])


def test_unseen_landmarks():
    landmarks = standing()
    for name in ("left_elbow", "left_ear", "left_hip", "right_shoulder"):
        landmarks[camera._BLAZEPOSE[name], 3] = 0.1
    (joints,) = joints_of(landmarks)
    assert np.isnan(joints[INDEX["left_elbow"]]).all() and np.isfinite(joints[INDEX["left_hand"]]).all()
    assert joints[INDEX["head"]] == pytest.approx([0, -0.10, 0.88 + 0.62])  # the nose stands in
    assert np.isfinite(joints[[INDEX["left_hip"], INDEX["right_shoulder"]]]).all()  # the trunk is kept


def test_floor_without_feet():
    """Frames without a seen foot keep the last floor; before any, the hips are at HIP_HEIGHT."""
    blind = standing()
    blind[camera._FEET, 3] = 0.0
    squat = standing()
    squat[camera._FEET, 1] -= 0.2  # the feet 0.2 m nearer the hips: the hips lower by as much
    first, seen, lower, held, nobody = joints_of(blind, standing(), squat, blind, None)
    assert first[INDEX["left_hip"], 2] == pytest.approx(camera.HIP_HEIGHT)
    assert np.isnan(first[INDEX["left_foot"]]).all()
    assert seen[INDEX["left_hip"], 2] == pytest.approx(0.88)
    assert lower[INDEX["left_hip"], 2] == pytest.approx(0.68) and lower[INDEX["left_foot"], 2] == pytest.approx(0.06)
    assert held[INDEX["left_hip"], 2] == pytest.approx(0.68)
    assert np.isnan(nobody).all()


def pitched(landmarks: np.ndarray, degrees: float) -> np.ndarray:
    """The landmarks as a camera pitched down by ``degrees`` sees them (MediaPipe's axes turn with it)."""
    a = np.radians(degrees)  # about the image's x axis, in MediaPipe's axes (y down, z away): the world's
    seen = landmarks.copy()  # up, (0, -1, 0) to a level camera, is (0, -cos a, -sin a) to this one
    seen[:, :3] = landmarks[:, :3] @ np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]).T
    return seen


def bowing(landmarks: np.ndarray, degrees: float) -> np.ndarray:
    """The person bowing forward (towards the camera) by ``degrees`` about the hips, legs unmoved."""
    bowed = pitched(landmarks, degrees)  # the upper body turned about the hips' midpoint, the origin
    legs = [camera._BLAZEPOSE[f"{side}_{part}"] for side in ("left", "right")
            for part in ("hip", "knee", "ankle", "heel", "foot_index")]
    bowed[legs] = landmarks[legs]
    return bowed


def test_a_pitched_camera_is_levelled(monkeypatch):
    """Seen by a camera above them and aimed 25 deg down, the person seems to lean 25 deg towards it;
    levelled by their trunk's median lean, they stand as a level camera sees them: a file by its frames
    if it has `LEVEL_FRAMES` (not a photo), a live stream by those so far. A bow in 40 % of the frames
    does not move the level, nor do the frames after `LEVEL_WINDOW`."""
    upright = joints_of(standing())[0]
    frames = [pitched(standing(), 25)] * camera.LEVEL_FRAMES

    def levelled(frames, rotation):  # a file's way: one rotation for all its frames
        return np.array([j for _, j in camera.to_joints(((0.1 * k, f) for k, f in enumerate(frames)), rotation)])

    raw = levelled(frames, np.eye(3))
    leaning = raw[0, INDEX["neck"]] - raw[0, INDEX["torso"]]
    assert np.degrees(np.arctan2(leaning[1], leaning[2])) == pytest.approx(-25)  # towards the camera (-y)
    for joints in joints_of(*frames):  # live
        assert joints == pytest.approx(upright, abs=1e-9)
    assert camera.Level.of(frames).pitch == pytest.approx(np.radians(-25))
    assert camera.Level.of(frames[1:]).pitch == 0.0  # one frame short

    clip = [pitched(bowing(standing(), 60) if k % 5 < 2 else standing(), 25) for k in range(50)]
    level = camera.Level.of(clip)
    assert level.pitch == pytest.approx(np.radians(-25))
    filed = levelled(clip, level.rotation())
    assert filed[2] == pytest.approx(upright, abs=1e-9)
    assert filed[0] == pytest.approx(levelled([bowing(standing(), 60)], np.eye(3))[0], abs=1e-9)

    monkeypatch.setattr(camera, "LEVEL_WINDOW", 40)  # the frames after the window do not count
    assert camera.Level.of(frames + frames + [pitched(standing(), 40)] * 100).pitch == pytest.approx(np.radians(-25))


def test_sniff():
    assert camera.sniff_video("\0\0\0\x20ftypisom") and camera.sniff_video("RIFF\ufffd\0\0\0AVI LIST")
    assert camera.sniff_video("\x1aE\ufffd\ufffd") and camera.sniff_image("\ufffdPNG\r\n")
    assert camera.sniff_image("\ufffd\ufffd\ufffd\ufffd\0\x10JFIF\0")
    assert not any(sniff("HIERARCHY\nROOT Hips") for sniff in (camera.sniff_video, camera.sniff_image))


# ---- The worker protocol, with a fake worker -----------------------------------------------------------

@pytest.fixture
def fake_worker(tmp_path, monkeypatch):
    """Replaces the MediaPipe environment by this Python and the worker by a script of the test's."""
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    python = venv / "bin" / "python"
    python.write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
    python.chmod(0o755)
    (venv / camera.READY).touch()
    monkeypatch.setattr(camera, "VENV", venv)

    def install(body: str) -> Path:
        worker = tmp_path / "worker.py"
        worker.write_text(textwrap.dedent(body))
        monkeypatch.setattr(camera, "WORKER", worker)
        return worker

    return install


def test_worker_frames(fake_worker, tmp_path):
    frames = [{"t": 0.0, "landmarks": standing().tolist()}, {"t": 0.5, "landmarks": None}]
    fake_worker(f"""
        import json
        print(json.dumps({{"fps": 2.0, "frames": 2}}))
        for frame in {frames!r}:
            print(json.dumps(frame))
    """)
    skeleton = camera.read(tmp_path / "clip.mp4", Options())
    assert skeleton.times.tolist() == [0.0, 0.5] and skeleton.source == str(tmp_path / "clip.mp4")
    assert skeleton.positions[0] == pytest.approx(joints_of(standing())[0]) and np.isnan(skeleton.positions[1]).all()
    assert camera.read(tmp_path / "clip.mp4", Options(rate=4.0)).times.tolist() == [0.0, 0.25]


@pytest.mark.parametrize("body, problem", [
    ('import json; print(json.dumps({"error": "cannot open it as a video"})); raise SystemExit(1)',
     "cannot open it as a video"),
    ('raise ImportError("no module named cv2")', "the MediaPipe worker failed (ImportError: no module named cv2)"),
    ('print(\'{"fps": 25.0, "frames": 0}\')', "no frame could be read"),
    ('print(\'{"fps": 25.0, "frames": 1}\\n{"t": 0.0, "landmarks": null}\')', "MediaPipe found no person in it"),
])
def test_worker_problems(fake_worker, tmp_path, body, problem):
    fake_worker(body)
    with pytest.raises(InputError) as error:
        camera.read(tmp_path / "clip.mp4", Options())
    assert str(error.value) == f"{tmp_path / 'clip.mp4'}: {problem}"


def test_closing_a_stream_ends_the_worker(fake_worker, tmp_path):
    pid = tmp_path / "pid"
    fake_worker(f"""
        import json, os, time
        open({str(pid)!r}, "w").write(str(os.getpid()))
        print(json.dumps({{"fps": 0, "frames": 0}}), flush=True)
        while True:
            print(json.dumps({{"t": time.monotonic(), "landmarks": {standing().tolist()!r}}}), flush=True)
    """)
    frames = camera.open_camera(3)
    for _ in range(3):
        _, joints = next(frames)
        assert joints.shape == (len(JOINTS), 3) and np.isfinite(joints).all()
    frames.close()
    with pytest.raises(ProcessLookupError):  # killed and reaped
        os.kill(int(pid.read_text()), 0)


def test_a_live_stream_drops_stale_frames(fake_worker):
    fake_worker(f"""
        import itertools, json, time
        print(json.dumps({{"fps": 0, "frames": 0}}), flush=True)
        for t in itertools.count():  # about 1000 frames a second
            print(json.dumps({{"t": t, "landmarks": {standing().tolist()!r}}}), flush=True)
            time.sleep(0.001)
    """)
    frames = camera.open_camera(0)
    times = []
    for _ in range(5):
        times.append(next(frames)[0])
        time.sleep(0.05)  # a slow consumer
    frames.close()
    assert times == sorted(times) and np.diff(times).max() > 1  # never older, some dropped


def test_missing_environment(tmp_path, monkeypatch):
    monkeypatch.setattr(camera, "VENV", tmp_path / "none")
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"\0\0\0\x20ftypisom" + bytes(100))
    with pytest.raises(InputError, match=r"clip\.mp4: reading videos needs the MediaPipe environment: run "
                                         r"`naomimic camera-setup` once"):
        read_motion(video)


def test_missing_environment_cli(tmp_path):
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"\0\0\0\x20ftypisom" + bytes(100))
    run = subprocess.run([sys.executable, "-m", "naomimic.cli", "retarget", str(video)], capture_output=True,
                         text=True, env=os.environ | {"NAOMIMIC_MEDIAPIPE_VENV": str(tmp_path / "none")}, timeout=300)
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.count("\n") == 1 and "naomimic camera-setup" in run.stderr


# ---- Real MediaPipe ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def mediapipe() -> Path:
    """The MediaPipe environment's Python; skips without it (fails with NAOMIMIC_REQUIRE_MEDIAPIPE=1)."""
    try:
        return camera.mediapipe_python()
    except InputError as error:
        if os.environ.get("NAOMIMIC_REQUIRE_MEDIAPIPE") == "1":
            pytest.fail(str(error))
        pytest.skip(str(error))


def in_mediapipe(python: Path, code: str, *args, data: bytes | None = None) -> bytes:
    """Run ``code`` with the MediaPipe environment's Python (numpy 1, OpenCV); its standard output."""
    run = subprocess.run([python, "-I", "-c", textwrap.dedent(code), *map(str, args)], input=data,
                         capture_output=True, timeout=300)
    assert run.returncode == 0, run.stderr.decode(errors="replace")
    return run.stdout


def decode(python: Path, path: Path, start: int = 0, count: int = 1) -> np.ndarray:
    """Frames ``start`` to ``start + count`` of a video or image, RGB (N, H, W, 3), by OpenCV."""
    return np.load(io.BytesIO(in_mediapipe(python, """
        import io, sys, cv2, numpy as np
        path, start, count = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
        frames = [cv2.imread(path)]
        if frames[0] is None:  # a video
            capture = cv2.VideoCapture(path)
            capture.set(cv2.CAP_PROP_POS_FRAMES, start)
            frames = [capture.read()[1] for _ in range(count)]
        npy = io.BytesIO()  # np.save needs a seekable file
        np.save(npy, np.array([cv2.cvtColor(frame, cv2.COLOR_BGR2RGB) for frame in frames]))
        sys.stdout.buffer.write(npy.getvalue())
    """, path, start, count)))


def encode(python: Path, frames: np.ndarray, path: Path, fps: int) -> Path:
    """Write RGB ``frames`` (N, H, W, 3) uint8 as an MP4 video, by OpenCV."""
    in_mediapipe(python, """
        import sys, cv2, numpy as np
        path, n, h, w, fps = sys.argv[1], *map(int, sys.argv[2:])
        video = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        for frame in np.frombuffer(sys.stdin.buffer.read(), np.uint8).reshape(n, h, w, 3):
            video.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        video.release()
    """, path, *frames.shape[:3], fps, data=np.ascontiguousarray(frames, np.uint8).tobytes())
    return path


@pytest.fixture(scope="module")
def grace_hopper(mediapipe) -> Path:
    """matplotlib's photo of Grace Hopper (head and shoulders, facing the camera), from the MediaPipe env."""
    data = in_mediapipe(mediapipe, "import matplotlib; print(matplotlib.get_data_path())").decode().strip()
    return Path(data) / "sample_data" / "grace_hopper.jpg"


def opencv_data(name: str) -> Path:
    if not (OPENCV_DATA / name).is_file():
        pytest.skip(f"no {OPENCV_DATA / name}: apt-get install opencv-doc")
    return OPENCV_DATA / name


def assert_upright(joints: np.ndarray) -> None:
    """A person upright and facing the camera (-y), their left at +x."""
    assert joints[INDEX["head"], 2] > joints[INDEX["neck"], 2] > joints[INDEX["torso"], 2]
    assert min(joints[INDEX["left_shoulder"], 2], joints[INDEX["right_shoulder"], 2]) > max(
        joints[INDEX["left_hip"], 2], joints[INDEX["right_hip"], 2])
    assert joints[INDEX["left_shoulder"], 0] > joints[INDEX["right_shoulder"], 0]
    assert joints[INDEX["left_hip"], 0] > joints[INDEX["right_hip"], 0]
    assert facing(joints)[1] < -0.7  # within 45 deg


def test_unreadable_and_empty(mediapipe, tmp_path):
    video, image, wall = tmp_path / "garbage.mp4", tmp_path / "garbage.png", tmp_path / "wall.png"
    video.write_bytes(b"\0\0\0\x20ftypisom" + bytes(range(256)) * 4)
    image.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
    grey = "import sys, cv2, numpy as np; cv2.imwrite(sys.argv[1], np.full((240, 320, 3), 128, np.uint8))"
    in_mediapipe(mediapipe, grey, wall)
    for path, problem in ((video, "cannot open it as a video"), (image, "cannot read it as an image"),
                          (wall, "MediaPipe found no person in it")):
        with pytest.raises(InputError) as error:
            read_motion(path)
        assert str(error.value) == f"{path}: {problem}"
    with pytest.raises(InputError) as error:
        next(camera.open_camera(99))
    assert str(error.value) == "camera:99: cannot open the camera"


def test_photo_head_and_shoulders(grace_hopper):
    skeleton = read_motion(grace_hopper)
    assert len(skeleton) == 1 and skeleton.times.tolist() == [0.0] and skeleton.source == str(grace_hopper)
    (joints,) = skeleton.positions
    assert_upright(joints)
    assert np.isnan(joints[INDEX["left_knee"]]).all()  # out of the picture
    assert 1.3 < joints[INDEX["head"], 2] < 2.0  # the hips are put at HIP_HEIGHT


def test_photo_full_body(mediapipe):
    photo = opencv_data("basketball1.png")  # a man standing, holding a ball in front of him
    (joints,) = read_motion(photo).positions
    assert np.isfinite(joints).all()
    assert_upright(joints)
    heights = [joints[INDEX[name], 2] for name in DOWNWARDS]
    assert heights == sorted(heights, reverse=True)
    assert 1.3 < joints[INDEX["head"], 2] < 2.0 and 0 <= joints[INDEX["left_foot"], 2] < 0.25
    for hand in ("left_hand", "right_hand"):  # in front of him, at chest height
        assert joints[INDEX[hand], 1] < joints[INDEX["torso"], 1] - 0.1
        assert joints[INDEX["torso"], 2] < joints[INDEX[hand], 2] < joints[INDEX["head"], 2]
    trajectory = retarget(read_motion(photo))
    assert len(trajectory) == 1 and np.isfinite(trajectory.q).all()
    assert trajectory.summary()["mean_direction_similarity"] > 0.95


def test_real_footage(mediapipe, tmp_path):
    """20 s of vtest.avi (pedestrians walking, 10 fps), re-encoded as MP4."""
    clip = encode(mediapipe, decode(mediapipe, opencv_data("vtest.avi"), 166, 200), tmp_path / "walk.mp4", 10)
    skeleton = read_motion(clip)
    assert len(skeleton) == 200 and skeleton.rate == pytest.approx(10)
    seen = np.isfinite(skeleton.positions).all(axis=2)
    found = seen.any(axis=1)
    assert found.mean() > 0.6
    people = skeleton.positions[found]
    assert np.mean(people[:, INDEX["neck"], 2] > people[:, INDEX["left_hip"], 2]) == 1
    assert np.nanmean(people[:, INDEX["left_hip"], 2] > people[:, INDEX["left_knee"], 2]) > 0.95
    assert np.nanmean(people[:, INDEX["left_knee"], 2] > people[:, INDEX["left_foot"], 2]) > 0.95
    assert np.nanmedian(people[:, INDEX["head"], 2]) == pytest.approx(1.45, abs=0.25)
    trajectory = retarget(skeleton)
    assert len(trajectory) == 200 and np.isfinite(trajectory.q).all()


def test_video_as_a_live_stream(mediapipe, grace_hopper, tmp_path):
    """A video made from the photo (a slow pan) played as a live source, then closed early."""
    photo = decode(mediapipe, grace_hopper)[0]
    frames = np.array([np.roll(photo, 4 * k, axis=1) for k in range(30)])
    stream = camera.stream(encode(mediapipe, frames, tmp_path / "pan.mp4", 30))
    seen = [next(stream) for _ in range(10)]
    stream.close()
    assert [t for t, _ in seen] == pytest.approx(np.arange(10) / 30)
    for _, joints in seen:
        assert_upright(joints)


# ---- A rendered figure ---------------------------------------------------------------------------------

SCENE = """<mujoco><visual><headlight ambient=".4 .4 .4" diffuse=".5 .5 .5"/>
<global offwidth="480" offheight="360"/></visual>
<asset><texture name="floor" type="2d" builtin="checker" rgb1=".55 .55 .5" rgb2=".45 .45 .4" width="64"
height="64"/><material name="floor" texture="floor" texrepeat="8 8"/></asset>
<worldbody><light pos="2 -1 4" dir="-0.5 0.2 -1"/><geom type="plane" size="6 6 .1" material="floor"/>
<camera name="front" pos="3.6 0 1.0" xyaxes="0 1 0 -0.05 0 1"/></worldbody></mujoco>"""
SKIN, SHIRT, TROUSERS, DARK = (0.85, 0.65, 0.55, 1), (0.2, 0.3, 0.7, 1), (0.25, 0.25, 0.3, 1), (0.1, 0.1, 0.1, 1)
BONES = {  # colour: (from, to, radius m)
    SHIRT: (("neck", "torso", 0.14), ("torso", "left_hip", 0.12), ("torso", "right_hip", 0.12),
            ("left_shoulder", "right_shoulder", 0.06), ("left_shoulder", "left_elbow", 0.045),
            ("right_shoulder", "right_elbow", 0.045)),
    SKIN: (("head", "neck", 0.05), ("left_elbow", "left_hand", 0.04), ("right_elbow", "right_hand", 0.04)),
    TROUSERS: (("left_hip", "right_hip", 0.1), ("left_hip", "left_knee", 0.07), ("left_knee", "left_foot", 0.05),
               ("right_hip", "right_knee", 0.07), ("right_knee", "right_foot", 0.05)),
}


def render_mannequin(skeleton: Skeleton, width: int = 480, height: int = 360) -> np.ndarray:
    """RGB frames (N, H, W, 3) of a capsule mannequin (a face, hands, shoes) performing ``skeleton``
    (facing +x), seen from 3.6 m in front by MuJoCo offscreen (EGL: no display)."""
    mujoco = pytest.importorskip("mujoco")
    try:  # MuJoCo picks its GL backend when first imported: make an EGL context ourselves
        from mujoco.egl import GLContext

        gl = GLContext(width, height)
        gl.make_current()
    except Exception as error:  # any failure of offscreen GL means: cannot render here
        pytest.skip(f"no offscreen OpenGL (EGL) to render with: {error}")
    model = mujoco.MjModel.from_xml_string(SCENE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, context)
    scene, option, view = mujoco.MjvScene(model, maxgeom=100), mujoco.MjvOption(), mujoco.MjvCamera()
    view.type, view.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, 0
    viewport, pixels = mujoco.MjrRect(0, 0, width, height), np.empty((height, width, 3), np.uint8)
    capsule, sphere, ellipsoid = (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE,
                                  mujoco.mjtGeom.mjGEOM_ELLIPSOID)

    def add(kind, size: float | tuple, at: np.ndarray, rgba: tuple, to: np.ndarray | None = None) -> None:
        geom = scene.geoms[scene.ngeom]
        scene.ngeom += 1
        mujoco.mjv_initGeom(geom, kind, np.resize(size, 3).astype(float), at, np.eye(3).ravel(),
                            np.array(rgba, np.float32))
        if to is not None:
            mujoco.mjv_connector(geom, kind, size, at, to)

    frames = []
    try:
        for joints in skeleton.positions:
            mujoco.mjv_updateScene(model, data, option, None, view, mujoco.mjtCatBit.mjCAT_ALL, scene)
            scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0  # 5x the time in software GL
            for rgba, bones in BONES.items():
                for a, b, radius in bones:
                    add(capsule, radius, joints[INDEX[a]], rgba, joints[INDEX[b]])
            for side in ("left", "right"):
                hand, elbow, ankle = (joints[INDEX[f"{side}_{part}"]] for part in ("hand", "elbow", "foot"))
                add(sphere, 0.045, hand + 0.05 * (hand - elbow) / np.linalg.norm(hand - elbow), SKIN)
                add(capsule, 0.04, ankle - [0.05, 0, 0.02], DARK, ankle + [0.17, 0, -0.02])
            head = joints[INDEX["head"]] + [0, 0, 0.03]
            add(ellipsoid, (0.09, 0.08, 0.11), head, SKIN)
            for side in (-1, 1):
                add(sphere, 0.012, head + [0.08, side * 0.035, 0.02], DARK)  # eyes
            add(sphere, 0.015, head + [0.095, 0, -0.01], SKIN)  # nose
            mujoco.mjr_render(viewport, scene, context)
            mujoco.mjr_readPixels(pixels, None, viewport, context)
            frames.append(np.flipud(pixels).copy())
    finally:
        context.free()
        gl.free()
    return np.array(frames)


def test_rendered_figure_end_to_end(mediapipe, tmp_path):
    """The built-in "arms up" and "wave", rendered, read back and retargeted, against the truth."""
    truth = builtin_motion(10.0, segments=("arms_up", "wave"))
    video = encode(mediapipe, render_mannequin(truth), tmp_path / "mannequin.mp4", 10)
    skeleton = read_motion(video)
    assert len(skeleton) == len(truth) and skeleton.times == pytest.approx(truth.times)
    seen = np.isfinite(skeleton.positions).all(axis=2)
    assert seen[:, [INDEX["neck"], INDEX["torso"]]].all() and seen.mean() > 0.9  # the person in every frame
    # the truth faces +x, the figure read from the camera -y: turn the truth by -90 deg about z
    expected = truth.positions @ np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]).T

    def direction(positions: np.ndarray, a: str, b: str) -> np.ndarray:
        v = positions[:, INDEX[b]] - positions[:, INDEX[a]]
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    for a, b in [*LIMB_BONES, ("right_shoulder", "left_shoulder"), ("neck", "head")]:
        cosine = np.einsum("ni,ni->n", direction(skeleton.positions, a, b), direction(expected, a, b))
        assert np.nanmedian(cosine) > 0.85, (a, b)

    trajectory, truth_trajectory = retarget(skeleton), retarget(truth)
    assert trajectory.summary()["mean_direction_similarity"] > 0.95
    pitch = [trajectory.joint_names.index(f"{side}ShoulderPitch") for side in "LR"]
    arms_up = (truth.joint("left_hand")[:, 2] > truth.joint("head")[:, 2]) & (
        truth.joint("right_hand")[:, 2] > truth.joint("head")[:, 2])
    assert arms_up.sum() > 10
    assert np.degrees(np.median(trajectory.q[arms_up][:, pitch], axis=0)) == pytest.approx(
        np.degrees(np.median(truth_trajectory.q[arms_up][:, pitch], axis=0)), abs=15)

    out = tmp_path / "mannequin.csv"  # and as a user runs it
    run = subprocess.run([sys.executable, "-m", "naomimic.cli", "retarget", str(video), "-o", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["frames"] == len(truth) and out.is_file()
