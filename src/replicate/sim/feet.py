"""ANYmal C URDF variants with three feet, generated at run time from the installed URDF.

- ``ball``: the URDF's own foot (a 0.03 m sphere centred 0.0225 m above the FOOT frame).
- ``flat``: the sphere replaced by a rigid 0.159 x 0.056 x 0.01 m sole on a passive pitch/roll
  ankle whose axes pass through the sphere's centre.
- ``soft``: a SoftFoot-Q-like sole of the same footprint: a middle plate (0.079 m) on the same
  passive ankle, with toe and heel segments (0.04 m long) hinged to its ends by passive pitch
  joints, each split lengthwise into a left and a right half (SoftFoot-Q's parallel arches), so
  the sole adapts in pitch (a half folds around a bump or into a hollow) and in roll (the left
  and right halves fold differently across a ridge or a side slope), and springs back in swing.

Every sole's bottom lies 0.0075 m below the FOOT frame at rest, where the ball's contact point is,
so :attr:`replicate.kinematics.LegKinematics.contact_offset` holds for all three feet. Soles collide
through spheres of radius :data:`SPHERE_RADIUS`: a grid under the flat sole and the soft plate, at
most :data:`SPHERE_PITCH` apart along and across, and one at the tip of each soft half
(:func:`tip_sphere`), so no gap between spheres is wider than 1.6 cm and nothing 2 cm wide passes
between them (a 2 cm ridge under a sole penetrates it by at most 5 mm, tested). Passive joints are
springs applied as explicit torques ``tau = -k q - d qdot`` by :class:`replicate.sim.robot.Robot`
(their motors disabled); :data:`SPRINGS` lists them. Masses and dampings are chosen so that the
explicit springs are stable at the walk's time step: ``sqrt(k / I) dt`` and ``d dt / I`` stay below
1 for the lightest part (:func:`spring_stability`, tested).

The base link gets a 1e-3 kg inertial (the URDF has none, and PyBullet would add 1 kg with a
unit inertia). The variants are written (atomically) to
``data/cache/urdf/anymal_c_<foot>_<hash>.urdf``, keyed by the hash of the generated file itself
(any change to the source URDF or to this module's generation gives a new file); mesh paths are
made absolute so that the GUI shows the robot. Nothing is ever hand-edited.
"""

from __future__ import annotations

import functools
import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from replicate.foot import PRESETS, SOFT
from replicate.kinematics import anymal_c_urdf, leg_kinematics, standing_pose
from replicate.kinematics.model import LEGS
from replicate.paths import cache_dir
from replicate.storage import atomic_write_bytes

__all__ = [
    "ANKLE_HEIGHT",
    "CONTACT_OFFSET",
    "FEET",
    "MASSES",
    "SOFT_HALVES",
    "SOFT_SEGMENT",
    "SPHERE_PITCH",
    "SPHERE_RADIUS",
    "SPRINGS",
    "Spring",
    "foot_urdf",
    "foot_urdf_digest",
    "passive_joint_spring",
    "soft_precurve",
    "sole_links",
    "sole_spheres",
    "spring_stability",
    "tip_sphere",
    "urdf_joint",
    "urdf_link",
]

FEET = tuple(PRESETS)  # ("ball", "flat", "soft"): the foot registry's presets

#: Sole footprint [m]: the foot model's (:class:`replicate.foot.FootShape`, the same for every
#: preset); the thickness is ours.
SOLE_LENGTH, SOLE_WIDTH, SOLE_THICKNESS = SOFT.length, SOFT.width, 0.01
#: Height of the FOOT frame above the sole's bottom: the ball's contact offset [m] (0.0075, from
#: the URDF through :attr:`replicate.kinematics.LegKinematics.contact_offset`; rounded to 1 um,
#: below the URDF's 0.1 mm precision, to drop the float noise of the placement arithmetic).
CONTACT_OFFSET = round(leg_kinematics("LF").contact_offset, 6)
#: Ankle axes' height above the FOOT frame: the ball's centre, radius minus contact offset [m].
ANKLE_HEIGHT = round(leg_kinematics("LF").foot_sphere_in_kfe()[1] - CONTACT_OFFSET, 6)
#: Soft sole: length of the toe and heel segments [m]; the middle plate takes the rest.
SOFT_SEGMENT = 0.04
#: The soft sole's toe and heel halves, by name suffix: (toe +1 / heel -1, left +1 / right -1).
SOFT_HALVES = {
    "TOE_L": (1.0, 1.0),
    "TOE_R": (1.0, -1.0),
    "HEEL_L": (-1.0, 1.0),
    "HEEL_R": (-1.0, -1.0),
}
#: Collision spheres under the soles: radius and the largest centre spacing (along x, across y)
#: [m]. The gap between neighbouring spheres is at most 3.4 - 2.4 = 1.0 cm, narrower than a 2 cm
#: ridge, whose crest then lifts the sole by its sphere's sagitta (<= 2.5 mm) instead of passing
#: into it; the spheres round the sole's edges by their radius, as a rubber sole's are. Larger
#: spheres, fewer contacts: PyBullet's cost grows with the spheres touching the 1 cm heightfield
#: (a box sole costs about 3x these 10, environment.md).
SPHERE_RADIUS = 0.012
SPHERE_PITCH = (0.034, 0.034)


@dataclass(frozen=True)
class Spring:
    """A passive joint's torsional spring-damper and travel."""

    stiffness: float  # k [N m / rad]
    damping: float  # d [N m s / rad]
    limit: float  # |q| <= limit [rad]


#: Springs of the passive joints by joint-name suffix. No published stiffness of SoftFoot-Q's or
#: ANYmal's flat-foot ankle is available to us; the ankle's is set by the load it must carry:
#: with k = 10 N m/rad a sole loaded with a third of the robot's weight (170 N) 1 cm off its
#: centre turns by 0.17 rad, so it seats on a flank within its +-0.6 rad travel (35 deg, the
#: platform's steepest flank) and returns level in swing; a free pivot (k -> 0) would flop. The
#: toe and heel halves' springs are soft enough that a foot's load flattens the precurved sole
#: (4 halves x k x 0.28 rad / 4 cm = 42 N at the tips) and keep it wrapping a 3 cm bump (tested).
SPRINGS: dict[str, Spring] = {
    "ANKLE_PITCH": Spring(stiffness=10.0, damping=0.05, limit=0.6),
    "ANKLE_ROLL": Spring(stiffness=10.0, damping=0.01, limit=0.6),
    **{half: Spring(stiffness=1.5, damping=0.01, limit=0.5) for half in SOFT_HALVES},
}

#: Link masses [kg]: the ankle's cross link, the rigid sole, the soft sole's plate and each half
#: segment.
MASSES = {"ankle": 0.05, "flat_sole": 0.25, "plate": 0.15, "segment": 0.15}


def _box_inertia(mass: float, size: tuple[float, float, float]) -> dict[str, str]:
    x, y, z = size
    return {
        "ixx": f"{mass * (y * y + z * z) / 12:.9g}",
        "iyy": f"{mass * (x * x + z * z) / 12:.9g}",
        "izz": f"{mass * (x * x + y * y) / 12:.9g}",
        "ixy": "0",
        "ixz": "0",
        "iyz": "0",
    }


def urdf_link(
    name: str,
    mass: float,
    box: tuple[float, float, float] | None = None,
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0),
    spheres: list[tuple[float, float, float]] | None = None,
) -> ET.Element:
    """A link with a box visual centred at ``xyz`` colliding through ``spheres`` (default: the
    :func:`sole_spheres` grid under the box), or a point-like mass."""
    link = ET.Element("link", name=name)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=" ".join(f"{v:.9g}" for v in xyz), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=f"{mass:.9g}")
    size = box or ((0.02, 0.02, 0.02) if mass > 0.01 else (0.003, 0.003, 0.003))
    ET.SubElement(inertial, "inertia", **_box_inertia(mass, size))
    if box is not None:
        visual = ET.SubElement(link, "visual")
        ET.SubElement(visual, "origin", xyz=" ".join(f"{v:.9g}" for v in xyz), rpy="0 0 0")
        ET.SubElement(
            ET.SubElement(visual, "geometry"), "box", size=" ".join(f"{v:.9g}" for v in box)
        )
        for centre in sole_spheres(box, xyz) if spheres is None else spheres:
            collision = ET.SubElement(link, "collision")
            ET.SubElement(
                collision, "origin", xyz=" ".join(f"{v:.9g}" for v in centre), rpy="0 0 0"
            )
            ET.SubElement(ET.SubElement(collision, "geometry"), "sphere", radius=f"{SPHERE_RADIUS}")
    return link


def sole_spheres(
    box: tuple[float, float, float], xyz: tuple[float, float, float]
) -> list[tuple[float, float, float]]:
    """Centres of the collision spheres under a sole box of size ``box`` centred at ``xyz``: a
    grid touching the bottom face, reaching its edges, at most :data:`SPHERE_PITCH` apart."""
    (lx, ly, lz), (cx, cy, cz) = box, xyz
    r = SPHERE_RADIUS
    nx, ny = (
        math.ceil((length - 2 * r) / pitch - 1e-9) + 1 if length - 2 * r > pitch / 4 else 1
        for length, pitch in zip((lx, ly), SPHERE_PITCH, strict=True)
    )
    xs = np.linspace(cx - lx / 2 + r, cx + lx / 2 - r, nx) if nx > 1 else np.array([cx])
    ys = np.linspace(cy - ly / 2 + r, cy + ly / 2 - r, ny) if ny > 1 else np.array([cy])
    z = cz - lz / 2 + r
    return [(float(x), float(y), z) for x in xs for y in ys]


def tip_sphere(along: float) -> tuple[float, float, float]:
    """The one collision sphere of a soft toe (``along`` = +1) or heel (-1) half, in the half's
    hinge frame: at its tip, touching the bottom face. The precurved tip is what touches first
    and what a loaded half presses on; one sphere per half instead of :func:`sole_spheres`' two
    saves 4 of 14 contacts per foot (soft walks about 15 % faster). Its gap to the plate's outer
    sphere row is 4.0 - 2.4 = 1.6 cm, narrower than a 2 cm ridge (tested)."""
    return (along * (SOFT_SEGMENT - SPHERE_RADIUS), 0.0, -SOLE_THICKNESS / 2 + SPHERE_RADIUS)


def urdf_joint(
    name: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    axis: str,
    limit: float,
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> ET.Element:
    joint = ET.Element("joint", name=name, type="revolute")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    ET.SubElement(
        joint,
        "origin",
        xyz=" ".join(f"{v:.9g}" for v in xyz),
        rpy=" ".join(f"{v:.9g}" for v in rpy),
    )
    ET.SubElement(joint, "axis", xyz=axis)
    ET.SubElement(joint, "limit", lower=f"{-limit}", upper=f"{limit}", effort="20", velocity="50")
    return joint


def _level_ankle(leg: str) -> tuple[float, float, float]:
    """URDF ``rpy`` of the ankle's joint origin that makes the sole level at the SRDF standing
    pose (the springs' rest), as a foot is mounted on a real leg: ``R = Ry(pitch) Rx(roll)``
    maps the FOOT frame onto a frame whose z axis is the base's."""
    kin = leg_kinematics(leg)
    rotation = kin.foot_orientation(standing_pose(leg)[None])[0]
    up = rotation.T @ np.array([0.0, 0.0, 1.0])  # the base's z axis in the FOOT frame
    return (float(-np.arcsin(up[1])), float(np.arctan2(up[0], up[2])), 0.0)


def soft_precurve() -> float:
    """Rest angle of the soft sole's toe and heel segments, tips down [rad]: the chord of the
    SoftFoot-Q preset's sole ``h = C_p x^2`` (C_p = -2.4 / m) over each segment, so that the
    unloaded sole has the curvature the planner assumes and flattens under load (0.28 rad)."""
    inner, outer = SOLE_LENGTH / 2 - SOFT_SEGMENT, SOLE_LENGTH / 2
    drop = -SOFT.cp * (outer**2 - inner**2)
    return float(np.arctan2(drop, SOFT_SEGMENT))


def sole_links(leg: str, foot: str, *, level: bool = True) -> list[ET.Element]:
    """Ankle, sole and (soft) segments of one leg, attached to ``<leg>_FOOT``: URDF elements.
    ``level``: the ankle's origin turned so the sole is level at the standing pose (the walk's
    robot); ``False``: no turn, the sole level when the FOOT frame is (the grip bench's rig,
    :mod:`replicate.contact.rig`)."""
    ankle_z = ANKLE_HEIGHT
    sole_z = -CONTACT_OFFSET + SOLE_THICKNESS / 2 - ankle_z  # sole centre in the ankle frame
    elements = [
        urdf_joint(
            f"{leg}_ANKLE_PITCH",
            f"{leg}_FOOT",
            f"{leg}_ANKLE",
            (0.0, 0.0, ankle_z),
            "0 1 0",
            SPRINGS["ANKLE_PITCH"].limit,
            _level_ankle(leg) if level else (0.0, 0.0, 0.0),
        ),
        urdf_link(f"{leg}_ANKLE", MASSES["ankle"]),
        urdf_joint(
            f"{leg}_ANKLE_ROLL",
            f"{leg}_ANKLE",
            f"{leg}_SOLE",
            (0.0, 0.0, 0.0),
            "1 0 0",
            SPRINGS["ANKLE_ROLL"].limit,
        ),
    ]
    if foot == "flat":
        box = (SOLE_LENGTH, SOLE_WIDTH, SOLE_THICKNESS)
        return [*elements, urdf_link(f"{leg}_SOLE", MASSES["flat_sole"], box, (0.0, 0.0, sole_z))]
    plate = SOLE_LENGTH - 2 * SOFT_SEGMENT
    elements.append(
        urdf_link(
            f"{leg}_SOLE", MASSES["plate"], (plate, SOLE_WIDTH, SOLE_THICKNESS), (0, 0, sole_z)
        )
    )
    half = (SOFT_SEGMENT, SOLE_WIDTH / 2, SOLE_THICKNESS)
    for name, (along, side) in SOFT_HALVES.items():
        elements += [
            urdf_joint(
                f"{leg}_{name}",
                f"{leg}_SOLE",
                f"{leg}_{name}",
                (along * plate / 2, side * SOLE_WIDTH / 4, sole_z),
                "0 1 0",
                SPRINGS[name].limit,
                (0.0, along * soft_precurve(), 0.0),
            ),
            urdf_link(
                f"{leg}_{name}",
                MASSES["segment"],
                half,
                (along * SOFT_SEGMENT / 2, 0.0, 0.0),
                [tip_sphere(along)],
            ),
        ]
    return elements


def spring_stability(dt: float) -> dict[str, tuple[float, float]]:
    """Per passive joint suffix: ``(sqrt(k / I) dt, d dt / I)`` of its lightest moving part about
    its axis at the time step ``dt`` [s]; the explicit spring-damper is stable and accurate when
    both are well below 2 (the explicit Euler limit)."""
    thin = SOLE_THICKNESS
    sole = (SOLE_LENGTH, SOLE_WIDTH)
    plate = SOLE_LENGTH - 2 * SOFT_SEGMENT
    inertia = {  # about the axis through the ankle or the hinge [kg m^2]
        "ANKLE_PITCH": min(
            MASSES["flat_sole"] * (sole[0] ** 2 + thin**2) / 12,
            MASSES["plate"] * (plate**2 + thin**2) / 12
            + 4 * MASSES["segment"] * ((plate + SOFT_SEGMENT) / 2) ** 2,
        ),
        "ANKLE_ROLL": min(
            MASSES["flat_sole"] * (sole[1] ** 2 + thin**2) / 12,
            (MASSES["plate"] + 4 * MASSES["segment"]) * (sole[1] ** 2 + thin**2) / 12,
        ),
        **{h: MASSES["segment"] * (SOFT_SEGMENT**2 / 3 + thin**2 / 12) for h in SOFT_HALVES},
    }
    return {
        name: (
            math.sqrt(spring.stiffness / inertia[name]) * dt,
            spring.damping * dt / inertia[name],
        )
        for name, spring in SPRINGS.items()
    }


def _variant(source: str, foot: str, mesh_root: Path) -> bytes:
    root = ET.fromstring(source)
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename.startswith("package://"):
            # package://example-robot-data/robots/... -> <share>/example-robot-data/robots/...
            mesh.set("filename", str(mesh_root / filename[len("package://") :]))
    links = {link.get("name"): link for link in root.iter("link")}
    if links["base"].find("inertial") is None:
        # PyBullet would give an inertia-less base 1 kg and a unit inertia: make it negligible
        # (the base's real mass is in its fixed children, merged into it when loaded).
        links["base"].append(urdf_link("base", 1e-3, None).find("inertial"))
    if foot != "ball":
        for leg in LEGS:
            foot_link = links[f"{leg}_FOOT"]
            for collision in list(foot_link.findall("collision")):
                if collision.find("geometry/sphere") is not None:
                    foot_link.remove(collision)
            root.extend(sole_links(leg, foot))
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def foot_urdf_digest(foot: str) -> str:
    """A digest of the robot ``foot`` walks with, independent of where example-robot-data is
    installed: the URDF variant with its meshes under a fixed placeholder root (the cached
    file's name, :func:`foot_urdf`, holds the absolute mesh paths of this machine's install).
    Part of every platform run's key, so that a run keyed on one machine is found on another."""
    if foot not in FEET:
        raise ValueError(f"unknown foot {foot!r}; the simulation has {FEET}")
    return _digest(anymal_c_urdf(), foot)


@functools.cache
def _digest(source: Path, foot: str) -> str:
    """:func:`foot_urdf_digest` of the URDF at ``source``, once per process and file (every run's
    key asks for it: a study's 780 keys took a minute)."""
    variant = _variant(source.read_text(), foot, Path("/example-robot-data-share"))
    return hashlib.sha256(variant).hexdigest()[:12]


def foot_urdf(foot: str, cache: Path | None = None) -> Path:
    """Path of the ANYmal C URDF with ``foot`` (``"ball"``, ``"flat"`` or ``"soft"``), generated
    into the cache on first use."""
    if foot not in FEET:
        raise ValueError(f"unknown foot {foot!r}; the simulation has {FEET}")
    source_path = anymal_c_urdf()
    # .../share/example-robot-data/robots/<desc>/urdf/anymal.urdf -> .../share
    variant = _variant(source_path.read_text(), foot, source_path.parents[4])
    key = hashlib.sha256(variant).hexdigest()[:12]  # the file itself: any change, a new name
    path = (cache or cache_dir()) / "urdf" / f"anymal_c_{foot}_{key}.urdf"
    if not path.is_file():
        atomic_write_bytes(path, variant)
    return path


def passive_joint_spring(joint_name: str) -> Spring | None:
    """The spring of a passive sole joint (by name), or None for an actuated joint."""
    for suffix, spring in SPRINGS.items():
        if joint_name.endswith(f"_{suffix}"):
            return spring
    return None
