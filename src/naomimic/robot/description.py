"""NAO's description, loaded from ``nao.toml`` (the one file of robot facts).

`Robot` is constant data (pinocchio's *model*): joints in NAOqi body order, their limits, links with
mass properties, the sole and the coupled-limit tables. Everything else (kinematics, CoM, MuJoCo model,
URDF) is derived from it. Load one with `load_robot("v6")`; results are cached and shared.
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from importlib import resources

import numpy as np

VERSIONS = ("v4", "v5", "v6")
DEFAULT_VERSION = "v6"
GRAVITY = 9.81  # m/s^2: standard gravity to 3 digits, MuJoCo's default and so the simulated world's


@dataclass(frozen=True)
class Joint:
    """A revolute joint: ``origin`` (m) in the parent link frame, unit ``axis`` in torso axes."""

    name: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    max_velocity: float  # rad/s
    effort: float  # N m (approximate continuous torque)


@dataclass(frozen=True)
class Link:
    """A rigid body: ``mass`` (kg), ``com`` (m, link frame), ``inertia`` (3x3 kg m^2, about the CoM)."""

    name: str
    moved_by: str  # joint name, "" for the torso (the base)
    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Robot:
    """The constant description of one NAO version. Arrays are indexed like ``joint_names``."""

    version: str
    joints: tuple[Joint, ...]
    links: tuple[Link, ...]
    sole_height: float  # m, ankle to sole plane along the foot z axis
    sole_x: tuple[float, float]  # left sole rectangle in the sole frame (m)
    sole_y: tuple[float, float]
    fsr: dict[str, np.ndarray]  # left sole FSR (x, y) positions
    head_pitch_table: np.ndarray  # rows [HeadYaw, HeadPitch min, max] (rad)
    left_ankle_roll_table: np.ndarray  # rows [LAnklePitch, LAnkleRoll min, max] (rad)
    imu: dict[str, np.ndarray]
    servo: dict[str, float]  # stiffness (N m/rad), damping (N m s/rad), armature (kg m^2), friction, torque (N m)
    balance: dict[str, dict[str, tuple[float, float, float, float]]]  # per control loop and axis: (kp, ki, kd, d)

    @functools.cached_property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @functools.cached_property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @functools.cached_property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    @functools.cached_property
    def max_velocity(self) -> np.ndarray:
        return np.array([j.max_velocity for j in self.joints])

    @property
    def total_mass(self) -> float:
        return float(sum(link.mass for link in self.links))

    def index(self, joint: str) -> int:
        """Position of ``joint`` in NAOqi body order."""
        return self.joint_names.index(joint)

    def joint(self, name: str) -> Joint:
        return self.joints[self.index(name)]

    def link(self, name: str) -> Link:
        return next(link for link in self.links if link.name == name)

    def sole_corners(self, side: str) -> np.ndarray:
        """The four sole corners (x, y) in the ``side`` ("L" or "R") sole frame, counter-clockwise."""
        (x0, x1), (y0, y1) = self.sole_x, self.sole_y
        corners = np.array([[x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        return corners if side == "L" else corners[::-1] * (1.0, -1.0)


def _versioned(values: dict, version: str):
    """The value for ``version``: its own, else the nearest earlier version's (v6 <- v5 <- v4)."""
    for v in reversed(VERSIONS[: VERSIONS.index(version) + 1]):
        if v in values:
            return values[v]
    raise KeyError(f"no value for {version}")


def _inertia(six: list[float]) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = six
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


@functools.cache
def load_robot(version: str = DEFAULT_VERSION) -> Robot:
    """Load the description of NAO ``version`` ("v4", "v5" or "v6") from ``nao.toml``."""
    version = version.lower()
    if version not in VERSIONS:
        raise ValueError(f"unknown NAO version {version!r}: expected one of {', '.join(VERSIONS)}")
    facts = tomllib.loads(resources.files(__package__).joinpath("nao.toml").read_text())
    joints = []
    for j in facts["joint"]:
        lower, upper = np.radians(j["limits_deg"]) if "limits_deg" in j else j["limits"]
        joints.append(
            Joint(j["name"], j["parent"], j["child"], np.array(j["origin"], float),
                  np.array(j["axis"], float) / np.linalg.norm(j["axis"]), float(lower), float(upper),
                  float(j["max_velocity"]), float(j["effort"]))
        )
    links = tuple(
        Link(name, l["moved_by"], float(_versioned(l["mass"], version)),
             np.array(_versioned(l["com"], version), float), _inertia(_versioned(l["inertia"], version)))
        for name, l in facts["link"].items()
    )
    sole, limits = facts["sole"], facts["coupled_limits"]
    return Robot(
        version=version,
        joints=tuple(joints),
        links=links,
        sole_height=float(sole["height"]),
        sole_x=tuple(sole["x"]),
        sole_y=tuple(sole["y"]),
        fsr={k: np.array(v) for k, v in sole["fsr"].items()},
        head_pitch_table=np.array(limits["head_pitch"]),
        left_ankle_roll_table=np.array(limits["left_ankle_roll"]),
        imu={k: np.array(v) for k, v in facts["imu"].items()},
        servo={k: float(v) for k, v in facts["servo"].items()},
        balance={loop: {k: tuple(float(x) for x in v) for k, v in _versioned(tuned, version).items()}
                 for loop, tuned in facts["balance"].items()},
    )
