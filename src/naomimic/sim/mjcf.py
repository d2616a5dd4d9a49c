"""MuJoCo model (MJCF) of NAO, generated from the robot description.

`export_mjcf(directory, version)` writes, following MuJoCo Menagerie's layout, ``nao_<version>.xml``
(the robot: `model_xml`) and ``scene.xml`` (floor, light, sky, tracking camera: `scene_xml`), which
includes it. Every number about the robot comes from `load_robot(version)`; the project's own choices
(servo and joint dynamics, sensor zones) are the constants in the block below and, for the collision
primitives, in `robot.shapes`.

The model: a free-floating ``torso`` body and one body per link, named as the description's links,
each at its joint's origin and parallel to the torso at the zero pose; one hinge per NAOqi joint, named
as in NAOqi, limited to the documented range. RHipYawPitch follows LHipYawPitch through a joint equality
(one motor drives both) and has no actuator. Every other joint has a position servo of the same name.

The URDF exporter (`naomimic.robot.urdf`) shares the shapes (`robot.shapes.link_shapes`) and the helpers here.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from naomimic.atomic import write_text
from naomimic.robot.description import DEFAULT_VERSION, Joint, Robot, load_robot
from naomimic.robot.shapes import SIDES, Shape, adjacent_pairs, child_joints, foot, link_shapes

# ---- Project choices (not robot facts) ------------------------------------------------------------------
# The joint and servo dynamics (stiffness, damping, armature, friction, torque limit) are HULKs' identified
# model, in the description, nao.toml [servo]. The description's per-joint `effort` is undocumented
# ("approximate continuous torque"); it is kept for the URDF's <limit effort>, and the servos use the
# identified torque limit.
# Integration: HULKs run their model with RK4 at 3 ms (HULKs/hulk tools/machine-learning/mujoco/model/
# nao.xml @ 774a8a6d). MuJoCo's implicitfast integrates the joint damping implicitly and costs one model
# evaluation a step instead of RK4's four; at 5 ms (two steps per 10 ms control tick) it gives the same
# closed loop: over the built-in motion's 39 s the encoders stay within 0.3 deg of RK4 at 3 ms (median
# 0.001 deg), every clip falls or stands as with RK4, and the step responses' settling times move by
# <= 0.02 s (bench/balance.py run with both settings, before the torso damping), at a fifth of the
# physics' cost (0.074 ms a step).
TIMESTEP = 0.005  # s
INTEGRATOR = "implicitfast"
# s, time constant of the RHipYawPitch = LHipYawPitch constraint: the stiffest MuJoCo advises (two steps);
# its default 0.02 s lets the two joints differ by 2e-3 rad when the hips move.
EQUALITY_TIMECONST = 2 * TIMESTEP
# Each FSR's touch zone is the quarter of the sole around it (split at the FSRs' mean x and mean y), grown
# outward and in z by this margin (m) so that the sole's contact points, which lie on its edges, fall inside.
FSR_ZONE_MARGIN = 0.005
# ---------------------------------------------------------------------------------------------------------

FOLLOWERS = {"RHipYawPitch": "LHipYawPitch"}  # joint: the joint it equals (one motor, nao.toml)
MIRRORED = {"L": "R", "R": "L"}


def numbers(values: float | Iterable[float]) -> str:
    """Space-separated shortest round-trip decimals, so that the XML holds the description's floats exactly."""
    values = [values] if isinstance(values, (int, float)) else values
    return " ".join(repr(float(v) + 0.0) for v in values)  # + 0.0 turns -0.0 into 0.0


def inertia_terms(inertia: np.ndarray) -> dict[str, float]:
    """The six independent terms of a symmetric 3x3 inertia tensor (kg m^2): ixx, iyy, izz, ixy, ixz, iyz."""
    return {f"i{'xyz'[r]}{'xyz'[c]}": float(inertia[r, c]) for r, c in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))}


def modelled_joints(robot: Robot) -> list[Joint]:
    """The joints that are MuJoCo hinges: all but the hands, whose links carry no mass (the hand mass is
    lumped into the wrist link) and whose 0..1 open fraction is not an angle."""
    links = {link.name for link in robot.links}
    return [j for j in robot.joints if j.child in links]


def standing_height(robot: Robot) -> float:
    """Torso height (m) above the sole plane at the zero pose, where all joint origins simply add up."""
    origin = {"torso": np.zeros(3)}
    for joint in robot.joints:  # parents come before their children in body order
        origin[joint.child] = origin[joint.parent] + joint.origin
    return robot.sole_height - min(origin[foot(robot, side)][2] for side in SIDES)


def fsr_sites(robot: Robot, side: str) -> Iterator[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """(name, FSR position, zone centre, zone half extents) of the ``side`` foot's FSRs, in its link frame (m).

    The right foot mirrors the left in y, so its FSRs swap their left/right letter (the left FL becomes RFsrFR).
    """
    mirror = np.array([1.0, 1.0 if side == "L" else -1.0])
    corners = robot.sole_corners(side)
    sole_lo, sole_hi = corners.min(axis=0) - FSR_ZONE_MARGIN, corners.max(axis=0) + FSR_ZONE_MARGIN
    split = np.mean(list(robot.fsr.values()), axis=0) * mirror
    z = -robot.sole_height
    for key, xy in robot.fsr.items():
        position = xy * mirror
        name = f"{side}Fsr{key[0]}{key[1] if side == 'L' else MIRRORED[key[1]]}"
        lo, hi = np.where(position > split, split, sole_lo), np.where(position > split, sole_hi, split)
        yield name, np.append(position, z), np.append((lo + hi) / 2, z), np.append((hi - lo) / 2, FSR_ZONE_MARGIN)


def _geom(body: ET.Element, shape: Shape) -> None:
    if shape.kind == "capsule":
        ET.SubElement(body, "geom", type="capsule", size=numbers(shape.size),
                      fromto=numbers(np.concatenate([shape.pos, shape.end])))
    else:
        ET.SubElement(body, "geom", type=shape.kind, size=numbers(shape.size), pos=numbers(shape.pos))


def _site(body: ET.Element, name: str, pos: Iterable[float], **attributes: str) -> None:
    ET.SubElement(body, "site", name=name, pos=numbers(pos), **attributes)


def _link_sites(robot: Robot, body: ET.Element, link: str) -> None:
    """The IMU on the torso; the sole origin, FSRs and their touch zones on the feet."""
    if link == "torso":
        _site(body, "imu", robot.imu["accelerometer"])
    for side in SIDES:
        if link == foot(robot, side):
            _site(body, f"{side}Sole", (0.0, 0.0, -robot.sole_height))
            for name, position, centre, half in fsr_sites(robot, side):
                _site(body, name, position)
                _site(body, f"{name}Zone", centre, type="box", size=numbers(half))


def _torso(robot: Robot, worldbody: ET.Element) -> None:
    """The free-floating torso standing on z = 0 and, nested, every link with its joint, inertia, geoms, sites."""
    tree, shapes = child_joints(robot), link_shapes(robot)
    hinges = {j.name for j in modelled_joints(robot)}

    def fill(body: ET.Element, link: str) -> None:
        props = robot.link(link)
        ET.SubElement(body, "inertial", pos=numbers(props.com), mass=numbers(props.mass),
                      fullinertia=numbers(inertia_terms(props.inertia).values()))
        for shape in shapes.get(link, []):
            _geom(body, shape)
        _link_sites(robot, body, link)
        for joint in tree[link]:
            if joint.name not in hinges:
                _site(body, joint.child, joint.origin)  # a massless end frame (the grippers)
                continue
            child = ET.SubElement(body, "body", name=joint.child, pos=numbers(joint.origin))
            ET.SubElement(child, "joint", name=joint.name, axis=numbers(joint.axis),
                          range=numbers((joint.lower, joint.upper)))
            fill(child, joint.child)

    torso = ET.SubElement(worldbody, "body", name="torso", childclass="nao",
                          pos=numbers((0.0, 0.0, standing_height(robot))))
    ET.SubElement(torso, "freejoint", name="root")
    fill(torso, "torso")


def model_xml(robot: Robot) -> str:
    """The robot's MJCF (a complete model with a free-floating torso, no floor)."""
    root = ET.Element("mujoco", model=f"nao_{robot.version}")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep=numbers(TIMESTEP), integrator=INTEGRATOR)
    nao = ET.SubElement(ET.SubElement(root, "default"), "default", {"class": "nao"})
    servo = robot.servo
    ET.SubElement(nao, "joint", type="hinge", limited="true", damping=numbers(servo["damping"]),
                  armature=numbers(servo["armature"]), frictionloss=numbers(servo["friction"]))
    ET.SubElement(nao, "position", kp=numbers(servo["stiffness"]),
                  forcerange=numbers((-servo["torque"], servo["torque"])))
    ET.SubElement(nao, "geom", rgba="0.85 0.85 0.88 1")
    ET.SubElement(nao, "site", type="sphere", size="0.005", group="4", rgba="0.9 0.3 0.2 0.5")

    _torso(robot, ET.SubElement(root, "worldbody"))

    contact = ET.SubElement(root, "contact")
    for body1, body2 in adjacent_pairs(robot, link_shapes(robot)):
        ET.SubElement(contact, "exclude", body1=body1, body2=body2)
    equality = ET.SubElement(root, "equality")
    for follower, leader in FOLLOWERS.items():
        ET.SubElement(equality, "joint", joint1=follower, joint2=leader, polycoef="0 1 0 0 0",
                      solref=numbers((EQUALITY_TIMECONST, 1.0)))

    joints = modelled_joints(robot)
    actuator = ET.SubElement(root, "actuator")
    for joint in joints:
        if joint.name not in FOLLOWERS:
            ET.SubElement(actuator, "position", {"class": "nao"}, name=joint.name, joint=joint.name,
                          ctrlrange=numbers((joint.lower, joint.upper)))
    sensor = ET.SubElement(root, "sensor")
    for joint in joints:
        ET.SubElement(sensor, "jointpos", name=joint.name, joint=joint.name)
    ET.SubElement(sensor, "framequat", name="imu_quat", objtype="site", objname="imu")
    ET.SubElement(sensor, "gyro", name="imu_gyro", site="imu")
    ET.SubElement(sensor, "accelerometer", name="imu_accel", site="imu")
    for side in SIDES:
        for name, *_ in fsr_sites(robot, side):
            ET.SubElement(sensor, "touch", name=name, site=f"{name}Zone")
    ET.indent(root)
    return _provenance(robot) + ET.tostring(root, encoding="unicode") + "\n"


def _provenance(robot: Robot) -> str:
    return f"""<!--
NAO H25 {robot.version}: MuJoCo model generated by naomimic.sim.mjcf from naomimic/robot/nao.toml. Do not edit:
regenerate with naomimic.sim.mjcf.export_mjcf. Include it from scene.xml (floor, light, camera).

Robot data (nao.toml, sources there): joint origins, axes and documented ranges; link masses, CoMs and
inertia tensors about the CoM (ros-naoqi nao_robot URDF; V6 head from B-Human and HULKs); sole rectangle
and FSR positions; IMU position.
Frames: torso x forward, y left, z up. At the zero pose (legs straight, arms forward) every body frame is
parallel to the torso; each body sits at its joint's origin, with the joint's axis in torso axes.
Joint damping, armature, friction loss, servo kp and torque limit: nao.toml [servo], HULKs' third-party
values identified on a NAO V6. Choices (naomimic.sim.mjcf): {TIMESTEP * 1000:g} ms {INTEGRATOR}. RHipYawPitch equals
LHipYawPitch (equality constraint, no actuator of its own). The hands are fixed: LHand/RHand are not
modelled (their mass is in the wrist links); the sites l_gripper/r_gripper mark their frames. Collision:
primitive capsules, boxes and a sphere; contacts between adjacent bodies are excluded.
Sensors: jointpos per joint (named as the joint); imu_quat, imu_gyro, imu_accel at site imu (the
accelerometer); touch sensors LFsrFL ... RFsrRR, each reading the normal force on its FSR's quarter of the
sole (site <name>Zone); the FSR positions are the sites <name>, for a centre of pressure.
-->
"""


def scene_xml(model_file: str) -> str:
    """A scene including the robot file ``model_file`` (a path relative to the scene file): a checkered floor,
    a sky, a light and a camera ``track`` that follows the robot's centre of mass."""
    return f"""<mujoco model="nao scene">
  <include file="{model_file}"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="140" elevation="-20"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" type="directional"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"/>
    <camera name="track" mode="trackcom" pos="0.8 -0.8 0.6" xyaxes="1 1 0 -0.3 0.3 1.6"/>
  </worldbody>
</mujoco>
"""


def export_mjcf(directory: str | Path, version: str = DEFAULT_VERSION) -> list[Path]:
    """Write ``nao_<version>.xml`` and ``scene.xml`` into ``directory`` (created if needed); return both paths."""
    robot = load_robot(version)
    directory = Path(directory)
    model = write_text(directory / f"nao_{robot.version}.xml", model_xml(robot))
    return [model, write_text(directory / "scene.xml", scene_xml(model.name))]
