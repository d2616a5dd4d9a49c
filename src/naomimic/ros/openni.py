"""openni_tracker's TF frames as the canonical skeleton: names, users, mirroring and axes.

openni_tracker (ROS 1, Kinect v1 / Xtion through OpenNI/NiTE) broadcasts, at 30 Hz, one TF frame per
joint and tracked user: ``head``, ``neck``, ``torso``, ``left_shoulder`` ... ``right_foot``, named
``<joint>_<user id>`` (``left_hand_1``), and without the suffix for its default user, each the child of
``openni_depth_frame``. Two facts make them a `Skeleton`:

- **Mirroring**: openni_tracker names the sides as the sensor's image shows them: its ``left_*``
  frames are the person's RIGHT side. `FRAMES` undoes it: ``FRAMES[i]`` is the frame carrying the
  person's own joint ``JOINTS[i]`` (``left_hand`` for ``right_hand``). The name table is its own inverse.
- **Axes**: ``openni_depth_frame`` is ROS's body convention: x forward along the sensor's optical axis
  (away from it, towards the person), y to the sensor's left, z up (the sensor's up), right-handed,
  metres (openni_tracker publishes OpenNI's millimetre (X, Y, Z) as (Z, -X, Y) / 1000). That is
  already the skeleton's convention, so positions are taken as they are, in the joints' parent frame
  (or the live node's fixed frame). A person facing the sensor has their left at -y. z is vertical
  only if the sensor is level: the live node can look the joints up in a level frame instead, and
  recordings get their floor from `naomimic.sources.tracks.normalise`.

The live node (`naomimic.ros.node`) and the bag reader (`naomimic.sources.rosbag`) share this module;
it needs no ROS.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping

from naomimic.human.skeleton import JOINTS, other_side

PARENT = "openni_depth_frame"
STALE = 0.5  # s: a user whose newest complete set of frames is older is no longer tracked

User = str  # an openni user id as its frame suffix ("2" in ``head_2``); "": the default user's frames


FRAMES = tuple(other_side(joint) for joint in JOINTS)  # the openni frame of each of `JOINTS`
_NAME = re.compile(rf"/?(?P<frame>{'|'.join(FRAMES)})(?:_(?P<user>\d+))?")


def parse(frame: str) -> tuple[User, int] | None:
    """(user, index into `JOINTS` of the person's joint) of an openni frame name, else None.
    A leading ``/`` (tf1 names) is allowed: ``/left_hand_2`` -> ("2", index of right_hand)."""
    match = _NAME.fullmatch(frame)
    if match is None:
        return None
    return match["user"] or "", FRAMES.index(match["frame"])


def frame_names(user: User = "") -> tuple[str, ...]:
    """The 15 frame names of ``user``, in `JOINTS` order (mirrored: the first arm is ``right_*``)."""
    return tuple(f"{frame}_{user}" if user else frame for frame in FRAMES)


def complete_users(frames: Iterable[str]) -> list[User]:
    """The users that all 15 joint frames are among ``frames`` for (the default user first)."""
    seen: dict[User, set[int]] = {}
    for frame in frames:
        if (parsed := parse(frame)) is not None:
            seen.setdefault(parsed[0], set()).add(parsed[1])
    return sorted((user for user, joints in seen.items() if len(joints) == len(JOINTS)), key=lambda u: (len(u), u))


def choose_user(newest: Mapping[User, float], current: User | None, now: float, stale: float = STALE) -> User | None:
    """The user to imitate, given each user's newest complete set of frames (the time, s, of its
    oldest frame): ``current`` while it is fresh (no switching between people every frame), else the
    freshest user; None where no user is fresh (``stale`` s)."""
    fresh = {user: t for user, t in newest.items() if now - t <= stale}
    if current in fresh:
        return current
    return max(fresh, key=fresh.__getitem__) if fresh else None
