"""Joint centres from a labelled marker set (Plug-in Gait and ISB-style names), as C3D files and
marker TRC files carry them.

A marker is found by its `key`: the label without a ``Subject:`` prefix, in capitals, without
separators (``R.ASIS`` -> ``RASIS``), with a side prefix L/R (``LKNE``); a names file maps
canonical joints to labels, which then take that point as the joint (e.g. ``left_knee =
"LKneeCentre"``). The subject's measurements (Plug-in Gait's, in a C3D's PROCESSING group) come from
``measure(name)`` in metres, None where unknown. Each joint centre is the first of:

1. a modelled joint centre the file carries: ``LHJC LKJC LAJC LSJC LEJC LWJC``, or Plug-in Gait's
   segment points: the femur's proximal end ``LFEP`` (hip), the segment origins at their distal
   joint ``LFEO`` (knee), ``LTIO`` (ankle), ``LCLO`` (shoulder), ``LHUO`` (elbow), ``LRAO`` (wrist);
2. hips from the pelvis markers ``LASI RASI`` and ``LPSI RPSI`` (or ``SACR``), in the pelvis frame
   (origin mid-ASIS, y = RASI -> LASI, x forward from mid-PSIS, z = x cross y). With the subject's leg
   length L (LLegLength, RLegLength) by Davis et al. (1991), as Plug-in Gait:
   C = 0.115 L_mean - 15.3 mm, d = 0.1288 L - 48.56 mm + marker radius, theta = 0.5, beta = 0.314 rad,
   hjc = (C cos(theta) sin(beta) - d cos(beta), +-(w/2 - C sin(theta)), -C cos(theta) cos(beta) - d sin(beta)),
   w the inter-ASIS width; without it by Bell et al. (1990): (-0.19 w, +-0.36 w, -0.30 w);
3. knees, ankles, elbows: the midpoint of the lateral and medial markers (``LKNE``/``LKNM``,
   ``LANK``/``LMED``, ``LELB``/``LMEL``, the other names of `LATERAL` and `MEDIAL`); else Plug-in Gait's chord
   function with the thigh (``LTHI``) or tibia (``LTIB``) wand: the centre J lies in the plane of
   the proximal joint centre P, the wand and the lateral marker M, at r = width / 2 + marker radius
   from M with P - J at right angles to M - J: J = M + r (cos(a) u + sin(a) v), cos(a) = r / |P - M|,
   u = unit(P - M), v the in-plane unit normal to u away from the wand. Widths from the measurements
   (LKneeWidth, LAnkleWidth, MarkerDiameter) else 100 mm, 70 mm and 14 mm; else the lateral marker;
4. shoulders: the acromion markers ``LSHO``, ``RSHO`` (the joint is some 5 cm lower); wrists: the
   midpoint of ``LWRA`` and ``LWRB``; head: the mean of ``LFHD RFHD LBHD RBHD`` present; neck: the
   midpoint of ``C7`` and ``CLAV`` (or ``JN``), else of the shoulders; torso: the midpoint of the hip
   centre and the neck.

Besides Plug-in Gait's names, the anatomical landmark names of the IOR / CAST protocols (Cappozzo et
al. 1995; Van Sint Jan 2007), as Qualisys' and Visual3D's marker sets label them (``L_IAS``): ``IAS``
``IPS`` (ASIS, PSIS), ``FLE FME`` (femoral epicondyles), ``FAL TAM`` (malleoli), ``HLE HME`` (humeral
epicondyles), ``SAE`` (acromion), ``RSP USP`` (radial and ulnar styloids), ``CV7`` and ``SJN`` (the
7th cervical vertebra, the jugular notch), ``FCC FM1 FM2 FM5`` (calcaneus, metatarsal heads); and
the Helen Hayes names of Motion Analysis's sets (``R.ASIS``, ``V.Sacral``, ``R.Knee``, ``R.Ankle``,
``R.Thigh`` and ``R.Shank`` wands, ``R.Heel``, ``R.Shoulder``, ``R.Elbow``, ``R.Wrist``,
``Front.Head``, ``Rear.Head``, the temples), whose joint markers sit on the lateral side.

Without shoulder markers (a legs-and-trunk marker set), the shoulders are placed beside the neck,
half the biacromial breadth (0.259 H, H = leg length / 0.491; Winter 2009) along the pelvis's left
axis square to the trunk, so that the body frame exists; the elbows, wrists (and the head without
head markers) stay missing (NaN), and downstream the arms hold their pose. The hips, knees, ankles
and the neck (or shoulders) are needed. Foot points for the floor: the ankle centres and the foot
markers (``TOE HEE MT1 MT2 MT5``).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from naomimic.errors import InputError, UnknownJoints
from naomimic.human.skeleton import JOINTS
from naomimic.sources.tracks import first, midpoint, unit

MODELLED = {"hip": ("HJC", "FEP"), "knee": ("KJC", "FEO"), "foot": ("AJC", "TIO"),
            "shoulder": ("SJC", "CLO"), "elbow": ("EJC", "HUO"), "hand": ("WJC", "RAO")}
LATERAL = {"knee": ("KNE", "LEK", "LFE", "FLE", "KNEE"), "foot": ("ANK", "LM", "LMAL", "FAL", "ANKLE"),
           "elbow": ("ELB", "LEL", "LHE", "HLE", "ELBOW")}
MEDIAL = {"knee": ("KNM", "MEK", "MFE", "KNEM", "FME"), "foot": ("MED", "MM", "MMAL", "ANKM", "TAM"),
          "elbow": ("MEL", "MHE", "ELBM", "HME")}
WANDS = {"knee": ("THI", "THIGH"), "foot": ("TIB", "SHANK")}
WIDTHS = {"knee": ("KneeWidth", 0.100), "foot": ("AnkleWidth", 0.070)}  # measurement, default (m)
MARKER_DIAMETER = 0.014  # m
ASIS, PSIS = ("ASI", "ASIS", "IAS"), ("PSI", "PSIS", "IPS")
ACROMION = ("SHO", "SAE", "SHOULDER")
WRIST = (("WRA", "WRB"), ("RSP", "USP"))  # pairs across the wrist: radial and ulnar; else one of them or WRIST
C7, STERNUM, SACRUM = ("C7", "CV7"), ("CLAV", "JN", "SJN"), ("SACR", "VSACRAL")
HEAD = ("LFHD", "RFHD", "LBHD", "RBHD", "FRONTHEAD", "REARHEAD", "LTEMPLE", "RTEMPLE")
FOOT = ("TOE", "HEE", "MT1", "MT2", "MT5", "FCC", "FM1", "FM2", "FM5", "HEEL")
DAVIS_THETA, DAVIS_BETA = 0.5, 0.314  # rad
BELL = (-0.19, 0.36, -0.30)  # hip centre (forward, lateral, up) in inter-ASIS widths
BIACROMIAL, LEG = 0.259, 0.530 - 0.039  # of the stature: shoulder breadth; hip to ankle height (Winter)
SIDES = {"left": "L", "right": "R"}


def key(label: str) -> str:
    """The marker key of a label: 'Subject:R.ASIS' -> 'RASIS'."""
    return re.sub(r"[\s._-]", "", label.split(":")[-1]).upper()


def joint_centres(
    source: Path, markers: Mapping[str, np.ndarray], measure: Callable[[str], float | None],
    override: Mapping[str, str],
) -> tuple[np.ndarray, np.ndarray]:
    """The canonical joints (N, 15, 3; NaN where unknown) and foot points (N, K, 3), metres, of
    ``markers`` (N, 3) in metres by `key`; ``override`` maps canonical joints to labels."""
    def marker(*labels: str) -> np.ndarray | None:
        return next((markers[label] for label in labels if label in markers), None)

    def side_marker(s: str, suffixes: tuple[str, ...]) -> np.ndarray | None:
        return marker(*(s + suffix for suffix in suffixes))

    def take(name: str, *candidates: np.ndarray | None) -> None:
        """The override's point for joint ``name``, else the first candidate there is."""
        if name in override:
            if (label := key(override[name])) not in markers:
                raise InputError(source, f"names file: no point {override[name]!r} in this file")
            joint[name] = markers[label]
        else:
            joint[name] = first(*candidates)

    def centre(s: str, name: str, proximal: np.ndarray | None) -> tuple[np.ndarray | None, ...]:
        """The candidates for a knee, ankle or elbow centre, best first (module doc, 1 and 3)."""
        lateral, medial = side_marker(s, LATERAL[name]), side_marker(s, MEDIAL[name])
        chord = None
        if name in WANDS:
            parameter, default = WIDTHS[name]
            offset = (measure(s + parameter) or default) / 2 + radius
            chord = _chord(proximal, side_marker(s, WANDS[name]), lateral, offset)
        return side_marker(s, MODELLED[name]), midpoint(lateral, medial), chord, lateral

    radius = (measure("MarkerDiameter") or MARKER_DIAMETER) / 2
    joint: dict[str, np.ndarray | None] = {}
    hips = _hips(marker, measure, radius)
    for side, s in SIDES.items():
        take(f"{side}_hip", side_marker(s, MODELLED["hip"]), hips[side])
        take(f"{side}_knee", *centre(s, "knee", joint[f"{side}_hip"]))
        take(f"{side}_foot", *centre(s, "foot", joint[f"{side}_knee"]))
        take(f"{side}_shoulder", side_marker(s, MODELLED["shoulder"]), side_marker(s, ACROMION))
        take(f"{side}_elbow", *centre(s, "elbow", None))
        take(f"{side}_hand", side_marker(s, MODELLED["hand"]),
             *(midpoint(marker(s + a), marker(s + b)) for a, b in WRIST), side_marker(s, (*sum(WRIST, ()), "WRIST")))
    head = [markers[label] for label in HEAD if label in markers]
    take("head", np.mean(head, axis=0) if head else None)
    take("neck", midpoint(marker(*C7), marker(*STERNUM)), midpoint(joint["left_shoulder"], joint["right_shoulder"]))
    hip_centre = midpoint(joint["left_hip"], joint["right_hip"])
    take("torso", midpoint(hip_centre, joint["neck"]))
    required = [f"{side}_{name}" for side in SIDES for name in ("hip", "knee", "foot")] + ["neck"]
    if missing := [name for name in required if joint[name] is None]:
        sample = ", ".join(list(markers)[:16]) + (", ..." if len(markers) > 16 else "")
        raise UnknownJoints(
            source,
            f"no markers for {', '.join(missing)} (the legs, pelvis and trunk are needed; labels: {sample}); "
            "map joints to labels in a names file (TOML/JSON) given as names=",
        )
    if joint["left_shoulder"] is None or joint["right_shoulder"] is None:
        left, right = _shoulders(joint)
        joint["left_shoulder"] = first(joint["left_shoulder"], left)
        joint["right_shoulder"] = first(joint["right_shoulder"], right)
    nowhere = np.full_like(joint["neck"], np.nan)
    body = np.stack([nowhere if joint[name] is None else joint[name] for name in JOINTS], axis=1)
    feet = [joint["left_foot"], joint["right_foot"]] + [markers[s + f] for s in SIDES.values() for f in FOOT
                                                          if s + f in markers]
    return body, np.stack(feet, axis=1)


def _hips(marker: Callable[..., np.ndarray | None], measure: Callable[[str], float | None],
          radius: float) -> dict[str, np.ndarray | None]:
    """The hip centres from the pelvis markers by Davis or Bell (module doc, 2), None without them."""
    left_asis, right_asis = marker(*("L" + m for m in ASIS)), marker(*("R" + m for m in ASIS))
    back = first(midpoint(marker(*("L" + m for m in PSIS)), marker(*("R" + m for m in PSIS))), marker(*SACRUM))
    if left_asis is None or right_asis is None or back is None:
        return {"left": None, "right": None}
    origin = (left_asis + right_asis) / 2
    y = unit(left_asis - right_asis)
    x = unit(_square(origin - back, y))
    z = np.cross(x, y)
    width = np.linalg.norm(left_asis - right_asis, axis=-1, keepdims=True)
    legs = {side: measure(f"{s}LegLength") for side, s in SIDES.items()}
    hips = {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        if legs["left"] and legs["right"]:
            c = 0.115 * (legs["left"] + legs["right"]) / 2 - 0.0153
            d = 0.1288 * legs[side] - 0.04856 + radius
            t, b = DAVIS_THETA, DAVIS_BETA
            forward = c * np.cos(t) * np.sin(b) - d * np.cos(b)
            lateral = width / 2 - c * np.sin(t)
            up = -c * np.cos(t) * np.cos(b) - d * np.sin(b)
        else:
            forward, lateral, up = (k * width for k in BELL)
        hips[side] = origin + forward * x + sign * lateral * y + up * z
    return hips


def _chord(proximal: np.ndarray | None, wand: np.ndarray | None, marker: np.ndarray | None,
           offset: float) -> np.ndarray | None:
    """Plug-in Gait's chord function (module doc, 3); None without its three points."""
    if proximal is None or wand is None or marker is None:
        return None
    u = unit(proximal - marker)
    v = -unit(_square(wand - marker, u))
    cos = offset / np.linalg.norm(proximal - marker, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore"):
        return marker + offset * (cos * u + np.sqrt(1 - cos**2) * v)


def _shoulders(joint: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stand-in shoulders beside the neck (module doc): neck +- (0.259 H / 2) unit(left hip - right hip,
    square to the trunk), H from the median leg length."""
    legs = [np.linalg.norm(joint[f"{side}_hip"] - joint[f"{side}_knee"], axis=-1)
            + np.linalg.norm(joint[f"{side}_knee"] - joint[f"{side}_foot"], axis=-1) for side in SIDES]
    half = BIACROMIAL / 2 * np.nanmedian(np.mean(legs, axis=0)) / LEG
    trunk = unit(joint["neck"] - (joint["left_hip"] + joint["right_hip"]) / 2)
    left = unit(_square(joint["left_hip"] - joint["right_hip"], trunk))
    return joint["neck"] + half * left, joint["neck"] - half * left


def _square(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The part of vectors ``v`` (N, 3) square to unit vectors ``axis`` (N, 3)."""
    return v - np.sum(v * axis, axis=-1, keepdims=True) * axis
