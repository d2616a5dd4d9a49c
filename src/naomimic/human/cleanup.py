"""What every skeleton goes through before the robot sees it: times in order, outliers out, sides right.

Real trackers drop joints, glitch, swap the sides and stutter in time. Every reader's output passes
`clean` (`naomimic.sources.read_motion` does it), and live streams pass `Cleaner`, one frame at a
time; both run the same compiled step, so a clip cleaned in batch equals the clip streamed, frame by
frame, apart from the time rule below. Positions are metres, z up (the `Skeleton`'s frame).

- **times**: a stream drops every frame whose time is not finite or not after the previous frame's;
  a batch first sorts its frames by time (stable), then drops the same. `Report` counts both.
- **missing joints** stay NaN: nothing is invented. Downstream, the IK answers a NaN target with its
  previous solution (`naomimic.robot.ik`), so a lost limb holds its pose; `lost_for` (batch) and
  `Cleaner.lost_for` (stream) say for how long each joint has been missing; `tracking` holds a lost
  joint, then eases it to a standing pose.
- **reach**: a joint farther than ``reach`` (2 m) from the frame's median joint (the coordinate-wise
  median of its joints, near the hips) is rejected: no person is that large, so this needs no history.
- **jumps**: a joint farther from its last accepted position than ``max_speed`` (10 m/s) times the
  time since, plus ``noise`` (5 cm of tracker jitter), is rejected (NaN). The allowance grows with
  the time since the joint was last accepted, so after a real jump or a loss the joint is taken back
  within distance / max_speed. The first sample of a stream, or one that itself jumped from an
  unconfirmed one, only counts as a reference once the next sample confirms it: a lone first frame
  (a T-pose before the take) cannot lock the joint out.
- **returns**: a joint back after more than ``reacquire`` (1 s, the tracking's hold) without an
  accepted sample is tentative: it is rejected until it has been there in every frame for ``confirm``
  (0.5 s), so that a tracker's brief false detection after a loss (OpenCV's vtest.avi through
  MediaPipe: a "person" for 0.4 s with a foot 1.4 m up, between seconds with nobody) does not reach
  the robot; a person who comes back is followed 0.5 s later. Counted with the outliers.
- **bones**: a joint whose bone to its parent (torso -> neck -> head and shoulders, shoulder ->
  elbow -> hand, torso -> hip -> knee -> foot) is more than ``bone_change`` (30 %) off that bone's
  running median (the last `WINDOW` finite lengths, once there are `MIN_LENGTHS`) is rejected.
- **left/right swaps**: per arm (shoulder, elbow, hand) and leg (hip, knee, foot), the frame as given
  is compared with the limb's joints swapped with the other side's (all three, or the two distal
  ones): the squared distances to the last accepted positions, summed. If the best swap costs less
  than ``swap_ratio`` (1/4) of the frame as given, and a joint of the limb moved more than ``noise``,
  the swap is undone (a tracker that flips the sides for some frames, or the legs, is put right; a
  hand touching the other one is left alone). The first frame decides which side is which.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .skeleton import INDEX, JOINTS, Skeleton

WINDOW = 64  # bone lengths in the running median
MIN_LENGTHS = 8  # bone lengths seen before the bone rule applies

_I = INDEX
# (parent, child): the child is the one a broken bone rejects; parents come first
BONES = np.array([
    (_I["torso"], _I["neck"]), (_I["neck"], _I["head"]),
    *[(a, b) for side in ("left", "right") for a, b in (
        (_I["neck"], _I[f"{side}_shoulder"]), (_I[f"{side}_shoulder"], _I[f"{side}_elbow"]),
        (_I[f"{side}_elbow"], _I[f"{side}_hand"]), (_I["torso"], _I[f"{side}_hip"]),
        (_I[f"{side}_hip"], _I[f"{side}_knee"]), (_I[f"{side}_knee"], _I[f"{side}_foot"]))],
])
# per limb, its (left, right) joint pairs from the root out
LIMBS = np.array([[(_I[f"left_{j}"], _I[f"right_{j}"]) for j in joints]
                  for joints in (("shoulder", "elbow", "hand"), ("hip", "knee", "foot"))])


@dataclass(frozen=True)
class Limits:
    """The cleanup's thresholds (see the module doc)."""

    reach: float = 2.0  # m, farther from the median joint than any person reaches
    max_speed: float = 10.0  # m/s, faster than a person moves a joint
    noise: float = 0.05  # m, tracker jitter allowed on top of max_speed
    bone_change: float = 0.3  # relative change of a bone's length
    swap_ratio: float = 0.25  # the cost a swap must beat, relative to the frame as given
    reacquire: float = 1.0  # s without an accepted sample after which a joint's return is tentative
    confirm: float = 0.5  # s a tentative joint must be there, frame after frame, to be accepted

    def array(self) -> np.ndarray:
        return np.array([self.reach, self.max_speed, self.noise, self.bone_change, self.swap_ratio,
                         self.reacquire, self.confirm])


@dataclass(frozen=True)
class Report:
    """What `clean` changed: frames dropped or reordered for their times, joint samples rejected,
    limb swaps undone, and the joint samples missing in the result (rejected or missing before)."""

    frames: int = 0
    dropped: int = 0
    reordered: int = 0
    outliers: int = 0
    swaps: int = 0
    missing: int = 0

    def __str__(self) -> str:
        return (f"{self.frames} frames; {self.dropped} dropped and {self.reordered} reordered for their times, "
                f"{self.outliers} outlier joint samples rejected, {self.swaps} left/right limb swaps undone, "
                f"{self.missing} joint samples missing")

    @property
    def changed(self) -> bool:
        return bool(self.dropped or self.reordered or self.outliers or self.swaps)


class _State:
    """The cleaner's memory per joint: last accepted position and time, whether that is confirmed,
    since when a tentative return has been there (NaN: none), and the recent lengths of each bone (as
    they came, a ring of `WINDOW`, and sorted)."""

    def __init__(self):
        self.last = np.full((len(JOINTS), 3), np.nan)
        self.last_time = np.full(len(JOINTS), np.nan)
        self.confirmed = np.zeros(len(JOINTS), np.bool_)
        self.returning = np.full(len(JOINTS), np.nan)
        self.lengths = np.full((len(BONES), WINDOW), np.nan)
        self.ordered = np.full((len(BONES), WINDOW), np.nan)  # each row's first min(count, WINDOW) ascending
        self.counts = np.zeros(len(BONES), np.int64)

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """The compiled `_step`'s state arguments, after the time and the frame."""
        return self.last, self.last_time, self.confirmed, self.returning, self.lengths, self.ordered, self.counts


def clean(skeleton: Skeleton, limits: Limits = Limits()) -> tuple[Skeleton, Report]:
    """The skeleton with its times in order and its outliers and swaps dealt with, and what changed."""
    times, positions = np.asarray(skeleton.times, float), np.asarray(skeleton.positions, float)
    finite = times[np.isfinite(times)]
    reordered = int(np.count_nonzero(finite[1:] < np.maximum.accumulate(finite)[:-1]))  # earlier than one before
    order = np.argsort(times, kind="stable")
    times, positions = times[order], positions[order]
    keep = np.isfinite(times)
    keep[1:] &= np.diff(times) > 0  # sorted: a frame at the time of the one before it is a duplicate
    state = _State()
    out = positions[keep].copy()
    outliers, swaps = _clean_batch(times[keep], out, *state.arrays, limits.array())
    report = Report(len(out), len(times) - len(out), reordered, outliers, swaps,
                    int(np.count_nonzero(np.isnan(out).any(axis=-1))))
    return Skeleton(times[keep], out, skeleton.source), report


class Cleaner:
    """Streaming `clean`: ``cleaner(t, joints)`` with one frame (15, 3) m at ``t`` s -> the cleaned
    frame, or None for a frame dropped for its time. ``report`` counts what it changed so far."""

    def __init__(self, limits: Limits = Limits()):
        self._limits = limits.array()
        self._state = _State()
        self._time = -np.inf
        self._frames = self._dropped = self._outliers = self._swaps = self._missing = 0

    def __call__(self, t: float, joints: np.ndarray) -> np.ndarray | None:
        t = float(t)
        if not (math.isfinite(t) and t > self._time):
            self._dropped += 1
            return None
        self._time = t
        out = np.array(joints, dtype=float).reshape(len(JOINTS), 3)
        s = self._state
        outliers, swaps, missing = _step(t, out, *s.arrays, self._limits)
        self._frames, self._outliers = self._frames + 1, self._outliers + outliers
        self._swaps, self._missing = self._swaps + swaps, self._missing + missing
        return out

    @property
    def last(self) -> np.ndarray:
        """Each joint's last accepted position (15, 3) m (NaN: never seen)."""
        return self._state.last.copy()

    def lost_for(self, t: float) -> np.ndarray:
        """Per joint, the seconds since it was last accepted at time ``t`` (inf: never)."""
        return _lost_for(self._state.last_time, float(t))

    @property
    def report(self) -> Report:
        return Report(self._frames, self._dropped, 0, self._outliers, self._swaps, self._missing)


def last_seen(skeleton: Skeleton) -> np.ndarray:
    """(N, 15) int: per frame and joint, the frame where the joint was last there (not NaN), -1 if never."""
    seen = ~np.isnan(skeleton.positions).any(axis=-1)
    return np.maximum.accumulate(np.where(seen, np.arange(len(seen))[:, None], -1), axis=0)


def lost_for(skeleton: Skeleton) -> np.ndarray:
    """(N, 15): per frame and joint, the seconds since the joint was last there (not NaN): 0 where it
    is, inf where it has not been yet."""
    last = last_seen(skeleton)
    since = skeleton.times[:, None] - skeleton.times[np.maximum(last, 0)]
    return np.where(last < 0, np.inf, since)


@numba.njit(cache=True)
def _lost_for(last_time, t):
    """`Cleaner.lost_for` compiled, from each joint's last accepted time (NaN: never)."""
    lost = np.empty_like(last_time)
    for j in range(len(last_time)):
        lost[j] = np.inf if np.isnan(last_time[j]) else t - last_time[j]
    return lost


@numba.njit(cache=True)
def _distance(a, b):
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


@numba.njit(cache=True)
def _cost(joints, last, limb, swapped_from):
    """Sum of squared distances of a limb's joints to their last positions, the pairs from
    ``swapped_from`` on swapped with the other side (missing joints add 0)."""
    total = 0.0
    for k in range(limb.shape[0]):
        for side in range(2):
            j = limb[k, side]
            ref = limb[k, 1 - side] if k >= swapped_from else j
            d = _distance(joints[j], last[ref])
            if d == d:  # not NaN
                total += d * d
    return total


@numba.njit(cache=True)
def _unswap(joints, last, noise, ratio):
    """Undo the left/right swaps of each limb (see the module doc); the number undone."""
    swaps = 0
    for limb in LIMBS:
        moved, known = 0.0, True
        for k in range(limb.shape[0]):
            for side in range(2):
                known &= last[limb[k, side], 0] == last[limb[k, side], 0]
                d = _distance(joints[limb[k, side]], last[limb[k, side]])
                if d > moved:
                    moved = d
        if not (known and moved > noise):  # both sides seen before, and something jumped
            continue
        given = _cost(joints, last, limb, limb.shape[0])
        best, first = given * ratio, -1
        for swapped_from in range(2):  # the whole limb, or its two distal joints
            cost = _cost(joints, last, limb, swapped_from)
            if cost < best:
                best, first = cost, swapped_from
        if first >= 0:
            for k in range(first, limb.shape[0]):
                for axis in range(3):
                    a, b = limb[k, 0], limb[k, 1]
                    joints[a, axis], joints[b, axis] = joints[b, axis], joints[a, axis]
            swaps += 1
    return swaps


@numba.njit(cache=True)
def _insert(ordered, n, old, new):
    """Into the ascending ``ordered[:n]`` insert ``new``, first taking out ``old`` once the window is full
    (n = `WINDOW`): the sorted window the running median reads, kept in O(WINDOW) per length."""
    if n == WINDOW:
        i = 0
        while ordered[i] != old:
            i += 1
        for k in range(i, n - 1):
            ordered[k] = ordered[k + 1]
        n -= 1
    i = n
    while i > 0 and ordered[i - 1] > new:
        ordered[i] = ordered[i - 1]
        i -= 1
    ordered[i] = new


@numba.njit(cache=True)
def _step(t, joints, last, last_time, confirmed, returning, lengths, ordered, counts, limits):
    """Clean one frame ``joints`` (15, 3) at time ``t`` in place, updating the state arrays; the
    numbers of samples rejected, of limb swaps undone and of joints missing after it."""
    reach, max_speed, noise, bone_change, ratio = limits[0], limits[1], limits[2], limits[3], limits[4]
    reacquire, confirm = limits[5], limits[6]
    for j in range(joints.shape[0]):
        if not (np.isfinite(joints[j, 0]) and np.isfinite(joints[j, 1]) and np.isfinite(joints[j, 2])):
            joints[j, :] = np.nan
    outliers = 0
    middle = np.empty(3)
    for axis in range(3):
        middle[axis] = np.nanmedian(joints[:, axis])  # NaN (all missing): nothing is rejected
    for j in range(joints.shape[0]):
        if _distance(joints[j], middle) > reach:
            joints[j, :] = np.nan
            outliers += 1
    for j in range(joints.shape[0]):
        if joints[j, 0] != joints[j, 0]:
            returning[j] = np.nan  # a gap: a tentative return starts over
        elif t - last_time[j] > reacquire:  # back after a loss (never seen: NaN, not tentative)
            if returning[j] != returning[j]:
                returning[j] = t
            if t - returning[j] < confirm:
                joints[j, :] = np.nan
                outliers += 1
    swaps = _unswap(joints, last, noise, ratio)
    near = np.zeros(joints.shape[0], np.bool_)  # within reach of the last accepted position
    for j in range(joints.shape[0]):
        if joints[j, 0] != joints[j, 0]:
            continue
        near[j] = _distance(joints[j], last[j]) <= max_speed * (t - last_time[j]) + noise
        if confirmed[j] and not near[j]:
            joints[j, :] = np.nan
            outliers += 1
    for b in range(BONES.shape[0]):
        parent, child = BONES[b, 0], BONES[b, 1]
        length = _distance(joints[parent], joints[child])
        if length != length:
            continue
        n = min(counts[b], WINDOW)
        if n >= MIN_LENGTHS:
            half = n // 2
            reference = ordered[b, half] if n % 2 else (ordered[b, half - 1] + ordered[b, half]) / 2
            if abs(length - reference) > bone_change * reference:
                joints[child, :] = np.nan
                outliers += 1
        _insert(ordered[b], n, lengths[b, counts[b] % WINDOW], length)
        lengths[b, counts[b] % WINDOW] = length
        counts[b] += 1
    missing = 0
    for j in range(joints.shape[0]):
        if joints[j, 0] == joints[j, 0]:
            confirmed[j] = near[j]
            last[j, :] = joints[j, :]
            last_time[j] = t
            returning[j] = np.nan
        else:
            missing += 1
    return outliers, swaps, missing


@numba.njit(cache=True)
def _clean_batch(times, positions, last, last_time, confirmed, returning, lengths, ordered, counts, limits):
    """`_step` over N frames (N, 15, 3) in place; the total numbers of rejections and swaps."""
    outliers, swaps = 0, 0
    for i in range(times.shape[0]):
        o, s, _ = _step(times[i], positions[i], last, last_time, confirmed, returning, lengths, ordered, counts,
                        limits)
        outliers += o
        swaps += s
    return outliers, swaps
