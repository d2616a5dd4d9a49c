"""The `naomimic` command as a user runs it: outputs, summaries, folders, and bad input."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from naomimic.outputs.files import read_trajectory_csv
from naomimic.robot.description import load_robot

ROBOT = load_robot()


def naomimic(*args, cwd=None, env=None):
    return subprocess.run([sys.executable, "-m", "naomimic.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=600)


def test_builtin_to_csv(tmp_path):
    out = tmp_path / "builtin.csv"
    run = naomimic("retarget", "--builtin", "-o", out, "--rate", 20)
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    times, names, q = read_trajectory_csv(out)
    assert names == ROBOT.joint_names
    assert summary["frames"] == len(times) and np.allclose(np.diff(times), 0.05)
    assert 0.95 < summary["mean_direction_similarity"] <= 1 and 0 <= summary["clamped_frames_share"] <= 1
    assert np.all(q >= ROBOT.lower - 1e-6) and np.all(q <= ROBOT.upper + 1e-6)


def test_outputs_are_made_as_open_makes_files(tmp_path):
    """Written whole under a temporary name, a file still gets the permissions the umask gives (a lab's report
    or model readable by the group), and no temporary file stays beside it."""
    umask = os.umask(0)
    os.umask(umask)
    assert naomimic("retarget", "--builtin", "-o", tmp_path / "b.csv", "--rate", 10).returncode == 0
    assert naomimic("export-mjcf", tmp_path / "model").returncode == 0
    written = [tmp_path / "b.csv", tmp_path / "model" / "nao_v6.xml", tmp_path / "model" / "scene.xml"]
    assert sorted(tmp_path.rglob("*")) == sorted([*written, tmp_path / "model"])
    assert all(path.stat().st_mode & 0o777 == 0o666 & ~umask for path in written)


def test_builtin_to_json(tmp_path):
    out = tmp_path / "b.json"
    assert naomimic("retarget", "--builtin", "-o", out, "--robot", "v4").returncode == 0
    data = json.loads(out.read_text())
    assert data["summary"]["robot"] == "v4" and len(data["angles"][0]) == 26


def test_a_real_clip(shared_mocap, tmp_path):
    out = tmp_path / "bow.csv"
    run = naomimic("retarget", shared_mocap / "bandai_namco/dataset-1_bow_normal_001.bvh", "-o", out)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["frames"] == len(read_trajectory_csv(out)[0])


def test_a_folder_converts_everything_and_reports_the_bad_file(shared_mocap, tmp_path):
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    for name in ("cmu/131_01.bvh", "bandai_namco/dataset-2_wave-both-hands_normal_001.bvh"):
        (corpus / Path(name).name).write_bytes((shared_mocap / name).read_bytes())
    (corpus / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    run = naomimic("retarget", corpus, "-o", tmp_path / "out", "--jobs", 2)
    assert run.returncode == 2
    assert "broken.bvh" in run.stderr and "2 converted, 1 failed" in run.stderr
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == ["131_01.csv", "dataset-2_wave-both-hands_normal_001.csv"]


def test_the_input_rate_a_file_lacks_is_given_on_the_command_line(shared_mocap, tmp_path):
    """A TRC without DataRate: the error names the option, which reads it for retarget and run alike."""
    rows = (shared_mocap / "pose2sim/S00_P00_T01_BalancingTrial_0-100.trc").read_text().splitlines()
    rows[1], rows[2] = "NumFrames\tNumMarkers\tUnits", "100\t21\tm"
    clip = tmp_path / "norate.trc"
    clip.write_text("\n".join(rows) + "\n")
    run = naomimic("retarget", clip, "-o", tmp_path / "a.csv")
    assert run.returncode == 2 and "give rate= (--input-rate)" in run.stderr and not (tmp_path / "a.csv").exists()
    assert naomimic("retarget", clip, "-o", tmp_path / "a.csv", "--input-rate", 50).returncode == 0
    times, _, _ = read_trajectory_csv(tmp_path / "a.csv")
    assert len(times) == 100 and np.allclose(np.diff(times), 0.02)
    robot = ("--robot", "tcp://127.0.0.1:1", "--connect-timeout", 0.5)
    assert naomimic("run", "--source", clip, *robot).returncode == 2
    run = naomimic("run", "--source", clip, *robot, "--input-rate", 50)
    assert run.returncode == 3 and "cannot reach the robot" in run.stderr  # read, then no robot there


@pytest.mark.parametrize("content", ["", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0", "not a motion file at all\n"])
def test_bad_input_exits_2_with_one_line_and_no_output(tmp_path, content):
    bad = tmp_path / "bad.bvh"
    bad.write_text(content)
    out = tmp_path / "out.csv"
    run = naomimic("retarget", bad, "-o", out)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.bvh" in lines[0] and "Traceback" not in run.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


@pytest.mark.parametrize("args", [["/dev/zero", "--format", "bvh"], ["{clip}", "--names", "/dev/zero"],
                                  ["{clip}", "--names", "{folder}"]])
def test_a_device_or_folder_given_as_a_file_is_refused(shared_mocap, tmp_path, args):
    """Read whole, /dev/zero would fill the memory: what is not a file is refused in one line."""
    args = [a.format(clip=shared_mocap / "cmu/131_01.bvh", folder=tmp_path) for a in args]
    run = naomimic("retarget", *args, "-o", tmp_path / "out.csv")
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and "is not a file" in lines[0]
    assert not (tmp_path / "out.csv").exists()


def test_missing_file_and_bad_output_type(tmp_path):
    run = naomimic("retarget", tmp_path / "nope.bvh")
    assert run.returncode == 2 and "nope.bvh" in run.stderr
    run = naomimic("retarget", "--builtin", "-o", tmp_path / "x.txt")
    assert run.returncode == 2 and "x.txt" in run.stderr and not (tmp_path / "x.txt").exists()


@pytest.mark.parametrize("command", [
    ["retarget", "--builtin", "-o", "{under}/out.csv"], ["simulate", "--builtin", "--json", "{under}/s.json"],
    ["simulate", "--builtin", "--video", "{under}/s.mp4"], ["simulate", "--builtin", "--report", "{file}"],
    ["step-response", "--plot", "{under}/s.png"], ["export-mjcf", "{file}"], ["export-urdf", "{folder}"],
    ["demo", "-o", "{under}/report"], ["retarget", "{folder}", "-o", "{file}"]])
def test_an_output_that_cannot_be_written_fails_at_once(tmp_path, command):
    """A path under a file, a file where a folder goes or a folder where a file goes: exit 2, one line
    naming it, before anything runs or is written."""
    file, folder = tmp_path / "a_file", tmp_path / "a_folder"
    file.write_text("x")
    folder.mkdir()
    args = [a.format(under=file, file=file, folder=folder) for a in command]
    run = naomimic(*args)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and "Traceback" not in run.stderr
    assert args[-1] in lines[0] and ("is a file" in lines[0] or "is a folder" in lines[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "a_folder"] and not any(folder.iterdir())


@pytest.mark.parametrize(("command", "types"), [
    (["simulate", "--builtin", "--video", "{folder}/s.avi"], "use .mp4"),
    (["simulate", "--builtin", "--video", "{folder}/s"], "(none): use .mp4"),
    (["step-response", "--plot", "{folder}/p.txt"], ".png"),
])
def test_an_output_of_a_type_its_writer_cannot_write_fails_at_once(tmp_path, command, types):
    """A video that ffmpeg would be asked to write as AVI, a plot as text: exit 2, one line naming the
    path and the types there are, before the simulation runs (no summary) and with nothing written."""
    args = [a.format(folder=tmp_path) for a in command]
    run = naomimic(*args)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and not run.stdout
    assert lines[0].startswith(f"naomimic: {args[-1]}: unknown output type") and types in lines[0]
    assert not any(tmp_path.iterdir())


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="no /proc (not Linux)")
def test_an_output_where_the_file_system_refuses_files_fails_at_once():
    """Root may write in /proc by its permissions, but the kernel makes no file there: exit 2, one line
    naming the path, and no simulation run first (its summary is not printed)."""
    run = naomimic("simulate", "--builtin", "--json", "/proc/naomimic.json")
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and "Traceback" not in run.stderr and not run.stdout
    assert "/proc/naomimic.json: cannot be written" in lines[0]


def test_an_unknown_offscreen_renderer_exits_2_with_one_line_naming_it(tmp_path):
    """MuJoCo refuses a MUJOCO_GL it does not know as it is imported: one line, before anything is written."""
    run = naomimic("simulate", "--builtin", "--json", tmp_path / "s.json", env={**os.environ, "MUJOCO_GL": "nonsense"})
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and "Traceback" not in run.stderr
    assert "MUJOCO_GL" in lines[0] and "nonsense" in lines[0] and not any(tmp_path.iterdir())


@pytest.mark.parametrize("args", [
    ["retarget", "--builtin", "--rate", "inf"], ["retarget", "--builtin", "--rate", "1e9"],
    ["view", "--builtin", "--port", "99999"], ["tune", "--evaluations", "0"],
    ["run", "--source", "builtin", "--robot", "tcp://127.0.0.1:1", "--connect-timeout", "-1"],
    ["step-response", "--tilt-deg", "20"], ["step-response", "--sensors", "perfect"],
    ["simulate", "--builtin", "--no-such-option"]])
def test_a_bad_option_exits_2_with_one_line_naming_it(args):
    run = naomimic(*args)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and "Traceback" not in run.stderr
    assert args[-2 if args[-1][0] != "-" else -1] in lines[0]


def test_camera_setup_refuses_a_missing_python_and_leaves_the_environment_alone(tmp_path):
    """``camera-setup --python`` that does not exist: exit 2, one line naming it, and an environment that was
    made stays marked ready (it is not half torn down first)."""
    ready = tmp_path / ".naomimic-ready"
    ready.write_text("mediapipe==0.10.21\n")
    run = naomimic("camera-setup", "--python", str(tmp_path / "no-python"), "--force",
                   env={**os.environ, "NAOMIMIC_MEDIAPIPE_VENV": str(tmp_path)})
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and "no-python" in lines[0] and "Traceback" not in run.stderr
    assert ready.is_file()


def test_version():
    from importlib import metadata

    run = naomimic("--version")
    assert run.returncode == 0 and run.stdout.strip() == f"naomimic {metadata.version('naomimic')}"


def test_formats_lists_the_readers():
    run = naomimic("formats")
    assert run.returncode == 0 and "bvh" in run.stdout and "amc" in run.stdout


def test_exports(tmp_path):
    assert naomimic("export-mjcf", tmp_path / "mj").returncode == 0
    assert (tmp_path / "mj" / "scene.xml").exists()
    run = naomimic("export-urdf", tmp_path / "nao.urdf", "--robot", "v5")
    assert run.returncode == 0 and "<robot" in (tmp_path / "nao.urdf").read_text()
