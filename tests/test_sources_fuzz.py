"""Every reader survives what real files and trackers produce: random bytes, truncations and byte
flips of real files, and random numbers in valid structure. Each `read_motion` ends in a `Skeleton`
(times increasing, no infinite values) or an `InputError`, within `TIME_LIMIT` seconds: never
another exception, a crash or a hang. ``NAOMIMIC_FUZZ_EXAMPLES=5000`` runs a longer campaign."""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import warnings
from contextlib import contextmanager
from pathlib import Path

import c3d as c3d_library
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from naomimic.errors import InputError
from naomimic.sources import c3d, kinect, read_motion
from readings import write_trc

TIME_LIMIT = 20  # s for one read; the seeds take milliseconds
SEEDS = ("bvh", "amc", "kinect", "kinect_json", "azure_json", "trc", "trc_markers", "c3d")
FORMAT = {"kinect_json": "kinect", "azure_json": "kinect", "trc_markers": "trc"}  # each seed's reader, if not its name
PREFIXES = (b"", b"HIERARCHY\n", b":FULLY-SPECIFIED\n", b"PathFileType\t4\t(X/Y/Z)\tx.trc\n", b"\x02P",
            b'{"frames": [{"positions": ', b'{"joint_names": ["PELVIS"], "frames": [{"bodies": ', b"89810293609,",
            b"#ROSBAG V2.0\n")
FUZZ = settings(max_examples=int(os.environ.get("NAOMIMIC_FUZZ_EXAMPLES", 100)), deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
NUMBERS = st.floats(allow_nan=True, allow_infinity=True) | st.floats(-3.0, 3.0)


@pytest.fixture(scope="module")
def seeds(shared_mocap, tmp_path_factory) -> dict[str, Path]:
    """Small real files of every format (the AMC with its ASF beside it)."""
    folder = tmp_path_factory.mktemp("seeds")
    seeds = {"bvh": folder / "seed.bvh", "trc": folder / "seed.trc", "kinect": folder / "seed.kinect.csv"}
    shutil.copy(shared_mocap / "bandai_namco/dataset-1_bow_normal_001.bvh", seeds["bvh"])
    shutil.copy(shared_mocap / "pose2sim/S00_P00_T00_StaticTrial_0-12_filt_butterworth.trc", seeds["trc"])
    shutil.copy(shared_mocap / "kinect_v2/Ges01_wavehand.csv", seeds["kinect"])
    shutil.copy(shared_mocap / "cmu/01.asf", folder / "seed.asf")
    lines = (shared_mocap / "cmu/01_01.amc").read_text().splitlines()
    seeds["amc"] = folder / "seed.amc"
    seeds["amc"].write_text("\n".join(lines[:lines.index("31")]) + "\n")  # frames 1 to 30
    rows = [[float(v) for v in line.split(",")[:101]] for line in seeds["kinect"].read_text().splitlines()[:30]]
    seeds["kinect_json"] = folder / "seed.kinect.json"
    seeds["kinect_json"].write_text(json.dumps({"joints": list(kinect.JOINTS), "frames": [
        {"time": (row[0] - rows[0][0]) * 1e-7, "positions": [row[1 + 4 * j:4 + 4 * j] for j in range(25)],
         "states": [int(row[4 + 4 * j]) for j in range(25)]} for row in rows]}))
    with warnings.catch_warnings():  # the real capture, cut to its first 60 frames, all its parameters kept
        warnings.simplefilter("ignore")
        reader = c3d_library.Reader(io.BytesIO((shared_mocap / "c3d/treadmill_events.c3d").read_bytes()))
        frames = [(points.copy(), analog.copy()) for _, points, analog in reader.read_frames()][:60]
        writer = c3d_library.Writer.from_reader(reader, "copy_metadata")
        writer.add_frames(frames)
        seeds["c3d"] = folder / "seed.c3d"
        with seeds["c3d"].open("wb") as handle:
            writer.write(handle)
    seeds["azure_json"] = folder / "seed.azure.json"  # the Kinect rows in Azure Kinect's layout (mm, x and y turned)
    columns = [kinect.JOINTS.index(v2) for v2 in kinect.AZURE.values()]
    seeds["azure_json"].write_text(json.dumps({"joint_names": list(kinect.AZURE), "frames": [
        {"timestamp_usec": int((row[0] - rows[0][0]) / 10), "bodies": [{"body_id": 1, "joint_positions": [
            [-1000 * row[1 + 4 * j], -1000 * row[2 + 4 * j], 1000 * row[3 + 4 * j]] for j in columns]}]}
        for row in rows]}))
    _, markers = c3d.load(seeds["c3d"])  # the C3D seed's markers as a TRC
    points = 1000 * np.stack(list(markers.values()), axis=1)
    seeds["trc_markers"] = write_trc(folder / "seed_markers.trc", list(markers), np.arange(1, len(points) + 1),
                                     points, 100.0, "mm")
    return seeds


@contextmanager
def time_limit(seconds: int):
    def hang(*_):
        raise TimeoutError(f"a read took over {seconds} s")

    previous = signal.signal(signal.SIGALRM, hang)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def survives(path: Path, format: str | None = None, skeleton: Path | None = None) -> None:
    """The read gives a sound skeleton or an InputError naming the file, and nothing else."""
    try:
        with time_limit(TIME_LIMIT), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            result = read_motion(path, format=format, skeleton=skeleton)
    except InputError as error:
        assert str(path) in str(error) and "\n" not in str(error)
        return
    assert len(result) > 0 and np.all(np.diff(result.times) > 0)
    assert not np.isinf(result.positions).any()


def mutated(path: Path, data: bytes, name: str) -> Path:
    out = path.with_name(f"fuzz_{name}{path.suffix}")
    out.write_bytes(data)
    return out


@pytest.mark.parametrize("seed", SEEDS)
@FUZZ
@given(cut=st.floats(0.0, 1.0))
def test_truncated_real_files(seeds, seed, cut):
    data = seeds[seed].read_bytes()
    path = mutated(seeds[seed], data[:int(cut * len(data))], "cut")
    survives(path, FORMAT.get(seed, seed), seeds[seed].with_suffix(".asf"))


@pytest.mark.parametrize("seed", SEEDS)
@FUZZ
@given(flips=st.lists(st.tuples(st.integers(0, 2**31), st.integers(0, 255)), min_size=1, max_size=12),
       head=st.booleans())
def test_real_files_with_flipped_bytes(seeds, seed, flips, head):
    """Bytes changed anywhere, or in the first 2 KiB (headers, C3D parameters)."""
    data = bytearray(seeds[seed].read_bytes())
    for position, value in flips:
        data[position % (min(len(data), 2048) if head else len(data))] = value
    survives(mutated(seeds[seed], bytes(data), "flip"), FORMAT.get(seed, seed), seeds[seed].with_suffix(".asf"))


@FUZZ
@given(prefix=st.sampled_from(PREFIXES), body=st.binary(max_size=3000),
       format=st.sampled_from((None, "bvh", "amc", "kinect", "trc", "c3d", "bag")))
def test_random_bytes(seeds, prefix, body, format):
    """Random bytes, after a format's first bytes so that its sniff takes them, read as detected or forced."""
    survives(mutated(seeds["bvh"].with_name("random.bin"), prefix + body, "random"), format,
             seeds["amc"].with_suffix(".asf"))


JSON = st.recursive(st.none() | st.booleans() | NUMBERS | st.text(max_size=5),
                    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
                    max_leaves=30)


@FUZZ
@given(names=st.just(list(kinect.AZURE)) | st.lists(st.sampled_from(list(kinect.AZURE)) | st.text(max_size=4),
                                                     max_size=30),
       frames=st.lists(st.fixed_dictionaries({
           "timestamp_usec": st.integers(-10, 10**7) | JSON,
           "bodies": st.lists(st.fixed_dictionaries({
               "body_id": st.integers(0, 2) | JSON,
               "joint_positions": st.lists(st.lists(NUMBERS, min_size=3, max_size=3), min_size=22, max_size=22)
               | JSON}), max_size=2)}), max_size=6))
def test_azure_json_of_random_structure(seeds, names, frames):
    """Azure Kinect's keys around values of any JSON type and shape, or of the right shape."""
    document = json.dumps({"joint_names": names, "frames": frames}).encode()
    survives(mutated(seeds["azure_json"], document, "azure"), "kinect")


@FUZZ
@given(values=st.lists(st.lists(NUMBERS, min_size=100, max_size=100), min_size=1, max_size=8),
       states=st.lists(st.integers(0, 2), min_size=25, max_size=25), ticks=st.lists(st.integers(0, 10**12)))
def test_kinect_rows_of_random_numbers(seeds, values, states, ticks):
    rows = []
    for k, row in enumerate(values):
        tick = ticks[k] if k < len(ticks) else 89810293609 + 333333 * k
        fields = [repr(v) if i % 4 < 3 else str(states[i // 4]) for i, v in enumerate(row)]
        rows.append(",".join([str(tick), *fields]) + ",")
    survives(mutated(seeds["kinect"], "\n".join(rows).encode(), "numbers"))


@FUZZ
@given(values=st.lists(st.lists(NUMBERS, min_size=63, max_size=63), min_size=1, max_size=8),
       units=st.sampled_from(("m", "mm", "cm", "furlong")))
def test_trc_rows_of_random_numbers(seeds, values, units):
    lines = seeds["trc"].read_text().splitlines()[:5]
    lines[2] = lines[2].replace("\t12\t", f"\t{len(values)}\t").replace("\tm\t", f"\t{units}\t")
    lines += ["\t".join([str(k + 1), str(k / 60), *map(repr, row)]) for k, row in enumerate(values)]
    survives(mutated(seeds["trc"], "\n".join(lines).encode(), "numbers"))


@FUZZ
@given(values=st.lists(st.floats(width=32, allow_nan=True, allow_infinity=True) | st.floats(-3000, 3000, width=32),
                       min_size=3, max_size=3),
       frames=st.integers(1, 6), spread=st.floats(0, 1e4), seed=st.integers(0, 2**32 - 1))
def test_c3d_points_of_random_numbers(seeds, values, frames, spread, seed):
    """The seed's markers at random places: some special values, the rest noise of random spread (mm)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = c3d_library.Reader(io.BytesIO(seeds["c3d"].read_bytes()))
        labels = list(reader.point_labels)
        points = np.random.default_rng(seed).normal(0, spread, (frames, len(labels), 5)).astype(np.float32)
        points[:, ::7, :3] = values
        points[..., 3:] = 0
        writer = c3d_library.Writer(point_rate=100.0)
        writer.set_point_labels(labels)
        writer.set_screen_axis(Y="+Z")
        writer.add_frames([(frame, np.zeros((0, 0), np.float32)) for frame in points])
        buffer = io.BytesIO()
        writer.write(buffer)
    survives(mutated(seeds["c3d"], buffer.getvalue(), "numbers"))
