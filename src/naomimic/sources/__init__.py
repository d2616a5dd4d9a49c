"""Human motion sources: readers of motion files, each producing the canonical `Skeleton`.

`read_motion` picks the reader from the file's content (each format's ``sniff`` of its first
4 KiB), else its extension, unless ``format=`` names one; `motion_files` lists a folder's files of
known formats. A new reader is one module with ``read(path, options) -> Skeleton`` and
``sniff(head) -> bool``, plus one `Format` entry in `FORMATS`. Formats with a joint tree parse into
`tracks.Tracks` and finish with `tracks.to_skeleton`, which finds the canonical joints (`names`);
others (marker or fixed-joint formats) pick their canonical joints themselves and finish with
`tracks.normalise`, which finds the up axis and the units and puts the floor at z = 0 (point
formats through `trc.finish`, which allows gaps). Every reader's skeleton then passes
`naomimic.human.cleanup.clean` (times in order, outliers and left/right swaps; what it changed is
logged as a warning).

Extensions may have several parts (``.kinect.csv``): plain ``.csv`` and ``.json`` are not claimed,
as trajectories are written in them too, so folders list Kinect files named ``*.kinect.csv`` or
``*.kinect.json``, while a single file of any name is recognised by its content.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from naomimic.errors import InputError
from naomimic.human import cleanup
from naomimic.human.skeleton import Skeleton
from naomimic.sources import asf_amc, bvh, c3d, camera, kinect, rosbag, trc
from naomimic.sources.tracks import Options

LOG = logging.getLogger(__name__)

HEAD_BYTES = 4096


@dataclass(frozen=True)
class Format:
    """A motion file format: its reader, file extensions and a one-line description."""

    name: str
    extensions: tuple[str, ...]
    description: str
    read: Callable[[Path, Options], Skeleton]
    sniff: Callable[[str], bool]  # whether a file starting with this text is in the format


FORMATS = {
    format.name: format
    for format in (
        Format("bvh", (".bvh",), "Biovision Hierarchy: a joint tree, Euler angles per frame", bvh.read, bvh.sniff),
        Format("amc", (".amc",), "Acclaim motion (CMU database) with its ASF skeleton", asf_amc.read, asf_amc.sniff),
        Format("bag", (".bag",), "ROS 1 bag of openni_tracker TF (/tf): Kinect v1 skeletons", rosbag.read,
               rosbag.sniff),
        Format("kinect", (".kinect.csv", ".kinect.json"),
               "Kinect body tracking: v2's KinectReader CSV (or its JSON form), Azure Kinect's offline_processor "
               "JSON; tilt and floor estimated",
               kinect.read, kinect.sniff),
        Format("trc", (".trc",), "OpenSim TRC keypoints/markers (Pose2Sim OpenPose, HALPE ...), names by rule",
               trc.read, trc.sniff),
        Format("c3d", (".c3d",), "C3D marker capture (Vicon ...): joint centres from Plug-in Gait-style markers",
               c3d.read, c3d.sniff),
        Format("video", camera.VIDEO_EXTENSIONS, "video of a person: MediaPipe Pose world landmarks (offline)",
               camera.read, camera.sniff_video),
        Format("image", camera.IMAGE_EXTENSIONS, "photo of a person: one frame of MediaPipe Pose world landmarks",
               camera.read, camera.sniff_image),
    )
}


def read_motion(
    path: str | Path,
    *,
    format: str | None = None,
    skeleton: str | Path | None = None,
    names: str | Path | None = None,
    units: str | None = None,
    up: str | None = None,
    rate: float | None = None,
    clean: bool = True,
) -> Skeleton:
    """The canonical skeleton (metres, z up, floor at z = 0) of a motion file, cleaned.

    ``format``: a key of `FORMATS`, else detected. ``skeleton``: the ASF of an AMC, else found
    beside it. ``names``: a joint-name override file (see `names`). ``units`` (m, cm, mm, inch,
    cmu), ``up`` (y, z, -y, -z) and ``rate`` (Hz) override what the file says or the reader detects.
    ``clean=False`` skips `cleanup.clean` (whose `cleanup.Report` ``cleanup.clean(skeleton)`` gives).
    Bad input raises `InputError`.
    """
    path = Path(path)
    options = Options(
        skeleton=Path(skeleton) if skeleton else None,
        names=Path(names) if names else None,
        units=units,
        up=up,
        rate=rate,
    )
    for given in (path, options.skeleton, options.names):
        if given is not None and given.exists() and not given.is_file():  # a device or a pipe: read without end
            raise InputError(given, "is not a file (a folder, a device or a pipe)")
    skeleton = _format(path, format).read(path, options)
    if not clean:
        return skeleton
    skeleton, report = cleanup.clean(skeleton)
    (LOG.warning if report.changed else LOG.info)("%s: cleanup: %s", path, report)
    return skeleton


GENERIC_EXTENSIONS = (".csv", ".json", ".txt")  # shared by many formats: a file counts when one recognises it


def motion_files(folder: str | Path) -> list[Path]:
    """The files under ``folder`` (recursively), sorted, with an extension of a format of `FORMATS`, or a
    generic one (.csv, .json, .txt) and content that a format recognises (a Kinect CSV named ``x.csv``)."""
    extensions = {extension for format in FORMATS.values() for extension in format.extensions}
    return sorted(file for file in Path(folder).rglob("*") if file.is_file() and (
        _has_extension(file, extensions) or _has_extension(file, GENERIC_EXTENSIONS) and _recognised(file)))


def _has_extension(path: Path, extensions: Iterable[str]) -> bool:
    return path.name.lower().endswith(tuple(extensions))


def _head(path: Path) -> str:
    """The file's first `HEAD_BYTES`, as text."""
    try:
        with path.open("rb") as file:
            return file.read(HEAD_BYTES).decode("utf-8-sig", errors="replace")
    except OSError as error:
        raise InputError(path, f"cannot read the file ({error.strerror or error})") from None


def _recognised(path: Path) -> bool:
    try:
        head = _head(path)
    except InputError:
        return False
    return any(format.sniff(head) for format in FORMATS.values())


def _format(path: Path, name: str | None) -> Format:
    """The format ``name``, else the one whose sniff knows the file's start, else by extension."""
    if name is not None:
        if name not in FORMATS:
            raise InputError(path, f"unknown format {name!r} (known: {', '.join(FORMATS)})")
        return FORMATS[name]
    head = _head(path)
    if not head.strip():
        raise InputError(path, "empty file")
    sniffed = [format for format in FORMATS.values() if format.sniff(head)]
    by_extension = [format for format in FORMATS.values() if _has_extension(path, format.extensions)]
    if found := (sniffed if len(sniffed) == 1 else by_extension):
        return found[0]
    raise InputError(path, f"unknown motion format (known: {', '.join(FORMATS)}); give format= (--format)")
