"""The grip bench's rig: one foot on a five-joint carriage, as a URDF both engines load.

The carriage stands in for the leg: prismatic joints ``RIG_X``, ``RIG_Y``, ``RIG_Z`` (world axes)
and revolute ``RIG_PITCH`` (about y), then ``RIG_ROLL`` (about x), all meeting at one point, the
*hinge point*, which is the walk foot's ankle point (:data:`replicate.sim.feet.ANKLE_HEIGHT` above
the FOOT frame: the ball's centre, the ankle axes' crossing). The bench applies its forces as the
carriage's generalised forces, so the load and the push act through the hinge point, as a leg's
do through the ankle. In the ``"slide"`` variant the two hinges are fixed joints (the leg holds
the shank's attitude, the foot's own passive joints adapt, springs and all); in ``"tip"`` they
are revolute and take the tipping moment, and the ankle's two joints are fixed instead: the
free hinges, at the same point, are then the sole's pivot (it takes the terrain's slope under
the load as a free ankle would) and the moment on them is the moment on the sole (through the
walk's ankle springs a moment above their 6 N m would first wind the ankle to its limit). A soft
sole's toe and heel halves stay passive in both.

Below the hinge point hangs ``SHANK`` (a point-like 0.2 kg) and, by ``foot``:

- ``"ball"``, ``"flat"``, ``"soft"``: the walk's own foot (:mod:`replicate.sim.feet`): the 3 cm
  sphere on the shank, or the flat or soft sole with its passive ankle (and segments), the same
  links, collision spheres, masses and joint limits as the walk's robot (its springs are applied
  by the bench as the walk's robot applies them, :data:`replicate.sim.feet.SPRINGS`), with the
  ankle's origin unturned so that the sole is level when the shank is;
- a :class:`~replicate.foot.FootShape`: a rigid sole of the cost model's own shape (eqs. 5, 8:
  ``h = C_p x^2 + C_r y^2`` over the 0.159 x 0.056 m footprint) on the walk's passive ankle: a
  :data:`MODEL_GRID` grid of collision spheres of the walk soles' radius, each tangent to the
  surface at a footprint point, the outermost on the footprint's edges, the lowest touching the
  plane ``CONTACT_OFFSET`` below the FOOT frame (where every walk sole's bottom is). The ankle
  lets the sole take the terrain's slope, as the cost model's fit does (its offset and slope
  are free, eq. 9); the curvature is what stays.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from replicate.foot import FootShape
from replicate.sim.feet import (
    ANKLE_HEIGHT,
    CONTACT_OFFSET,
    FEET,
    MASSES,
    SOFT_HALVES,
    SOLE_LENGTH,
    SOLE_THICKNESS,
    SOLE_WIDTH,
    SPHERE_RADIUS,
    SPRINGS,
    sole_links,
    urdf_joint,
    urdf_link,
)

__all__ = [
    "HINGES",
    "MODEL_GRID",
    "RIG_JOINTS",
    "SHANK_MASS",
    "SLIDES",
    "Rig",
    "model_sole_spheres",
    "rig",
]

#: The carriage's prismatic joints (world x, y, z) and its hinges (pitch about y, roll about x).
SLIDES = ("RIG_X", "RIG_Y", "RIG_Z")
HINGES = ("RIG_PITCH", "RIG_ROLL")
RIG_JOINTS = (*SLIDES, *HINGES)
#: Mass of the shank stand-in and of each carriage link [kg]: what moves with the foot.
SHANK_MASS = 0.2
CARRIAGE_MASS = 0.02
#: Collision spheres of a model sole along x and across y: 2 cm and 2.8 cm apart, about the
#: map's 2 cm cells the cost model fits (8 x 3 cells under the footprint).
MODEL_GRID = (9, 3)
LEG = "LF"  # the walk feet's links are named for a leg; the bench's foot is a left fore foot


@dataclass(frozen=True)
class Rig:
    """A bench rig: its URDF text, the links that touch the terrain, the link whose attitude is
    the sole's, and the passive joints with their springs (joint name -> (k, d))."""

    urdf: str
    contact_links: tuple[str, ...]
    sole_link: str
    springs: dict[str, tuple[float, float]]
    variant: str
    name: str

    @property
    def digest(self) -> str:
        return hashlib.sha256(self.urdf.encode()).hexdigest()[:12]

    @property
    def reference_depth(self) -> float:
        """Depth of the sole's reference point (the footprint's centre on the sole's bottom)
        below the hinge point, in the sole link's frame [m]."""
        return ANKLE_HEIGHT + CONTACT_OFFSET


def model_sole_spheres(shape: FootShape) -> np.ndarray:
    """Centres ``(n, 3)`` of a model sole's collision spheres in its ankle frame [m]: tangent to
    ``h = C_p x^2 + C_r y^2`` at the :data:`MODEL_GRID` footprint points, the lowest sphere's
    bottom ``ANKLE_HEIGHT + CONTACT_OFFSET`` below the ankle point (the walk soles' bottom)."""
    nx, ny = MODEL_GRID
    x, y = np.meshgrid(
        np.linspace(-shape.length / 2, shape.length / 2, nx),
        np.linspace(-shape.width / 2, shape.width / 2, ny),
        indexing="ij",
    )
    h = shape.sole_height(x, y)
    normal = np.stack([-2 * shape.cp * x, -2 * shape.cr * y, np.ones_like(x)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    centres = (np.stack([x, y, h], axis=-1) + SPHERE_RADIUS * normal).reshape(-1, 3)
    # the lowest sphere's bottom (an edge sphere's, on a sole curved up at the edges) on the plane
    centres[:, 2] -= (centres[:, 2] - SPHERE_RADIUS).min() + ANKLE_HEIGHT + CONTACT_OFFSET
    return centres


def _carriage(root: ET.Element, variant: str) -> None:
    """The world link and the five carriage joints down to ``SHANK`` at the hinge point."""
    ET.SubElement(root, "link", name="world")
    parent = "world"
    axes = {"RIG_X": "1 0 0", "RIG_Y": "0 1 0", "RIG_Z": "0 0 1", "RIG_PITCH": "0 1 0"}
    axes["RIG_ROLL"] = "1 0 0"
    for name in RIG_JOINTS:
        child = "SHANK" if name == RIG_JOINTS[-1] else name.lower()
        if name in SLIDES or variant == "tip":
            kind = "prismatic" if name in SLIDES else "revolute"
            joint = urdf_joint(name, parent, child, (0.0, 0.0, 0.0), axes[name], 3.0)
            joint.set("type", kind)
            joint.find("limit").set("effort", "10000")
        else:
            joint = ET.Element("joint", name=name, type="fixed")
            ET.SubElement(joint, "parent", link=parent)
            ET.SubElement(joint, "child", link=child)
            ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
        root.append(joint)
        if child != "SHANK":
            root.append(urdf_link(child, CARRIAGE_MASS))
        parent = child


def rig(foot: str | FootShape, variant: str = "slide") -> Rig:
    """The bench rig of ``foot`` (a walk foot's name or a model sole's :class:`FootShape`), its
    hinges fixed (``"slide"``) or free (``"tip"``)."""
    if variant not in ("slide", "tip"):
        raise ValueError(f"unknown rig variant {variant!r}: 'slide' or 'tip'")
    if isinstance(foot, str) and foot not in FEET:
        raise ValueError(f"unknown foot {foot!r}: a walk foot {FEET} or a FootShape")
    if not isinstance(foot, str | FootShape):
        raise TypeError(f"foot must be a walk foot's name or a FootShape, got {type(foot)}")
    root = ET.Element("robot", name="grip_bench")
    _carriage(root, variant)
    shank = urdf_link("SHANK", SHANK_MASS)
    # inertia of a 6 cm cube: the free shank on the ankle's springs stays stable at 2 ms
    inertia = f"{SHANK_MASS * 2 * 0.06**2 / 12:.9g}"
    shank.find("inertial/inertia").attrib.update(ixx=inertia, iyy=inertia, izz=inertia)
    root.append(shank)
    if foot == "ball":  # the URDF's 3 cm sphere, centred on the hinge point
        collision = ET.SubElement(shank, "collision")
        ET.SubElement(collision, "origin", xyz="0 0 0", rpy="0 0 0")
        radius = ANKLE_HEIGHT + CONTACT_OFFSET
        ET.SubElement(ET.SubElement(collision, "geometry"), "sphere", radius=f"{radius:.9g}")
        return Rig(_text(root), ("SHANK",), "SHANK", {}, variant, "ball")
    elements = sole_links(LEG, "flat" if isinstance(foot, FootShape) else foot, level=False)
    ankle = elements[0]  # the ankle pitch joint: from the shank's hinge point, unturned
    ankle.find("parent").set("link", "SHANK")
    ankle.find("origin").set("xyz", "0 0 0")
    if isinstance(foot, FootShape):
        box = (SOLE_LENGTH, SOLE_WIDTH, SOLE_THICKNESS)
        centre = (0.0, 0.0, -(ANKLE_HEIGHT + CONTACT_OFFSET) + SOLE_THICKNESS / 2)
        sole = urdf_link(
            f"{LEG}_SOLE",
            MASSES["flat_sole"],
            box,
            centre,
            [tuple(c) for c in model_sole_spheres(foot).tolist()],
        )
        elements = [*elements[:-1], sole]
        name = f"model({foot.cp:g},{foot.cr:g})"
    else:
        name = foot
    if variant == "tip":  # the ankle rigid: the free hinges are the sole's pivot
        for joint in elements[:3]:
            if joint.tag == "joint" and "_ANKLE_" in joint.get("name"):
                joint.set("type", "fixed")
                for tag in ("axis", "limit"):
                    joint.remove(joint.find(tag))
    root.extend(elements)
    links = [e.get("name") for e in elements if e.tag == "link" and e.find("collision") is not None]
    joints = [e.get("name") for e in elements if e.tag == "joint" and e.get("type") != "fixed"]
    springs = {}
    for joint in joints:
        suffix = joint[len(LEG) + 1 :]
        spring = SPRINGS[suffix]
        springs[joint] = (spring.stiffness, spring.damping)
    contact = tuple(link for link in links if link.endswith("SOLE") or _is_half(link))
    return Rig(_text(root), contact, f"{LEG}_SOLE", springs, variant, name)


def _is_half(link: str) -> bool:
    return any(link.endswith(half) for half in SOFT_HALVES)


def _text(root: ET.Element) -> str:
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
