"""Leg-terrain collisions and self-collisions: the collision-free set C_free of eq. 3.

A leg's collision shapes are read from the URDF through Pinocchio's collision model: the HFE and
KFE drives and the knee (cylinders), the thigh (a box) and the shank tube (a cylinder), each
reduced to points along its axis (at most 2 cm apart) with a radius (the cylinder's radius, or a
box's larger half-width across its long axis). At a candidate's IK configuration a point collides
when it lies less than its radius above the terrain under it; the terrain under a point is the
highest map cell within its radius (a max filter), so a link next to a wall is caught. Points of
the shank tube within reach of the foot sphere are dropped: the foot touching the terrain is the
contact, not a collision. Map cells outside the map repeat the edge (as the terrain cost does);
NaN cells are treated as no obstacle here (their footholds are infeasible anyway).

Self-collision (the paper's condition): the moving leg at its IK solution intersects the robot's
other collision shapes, the base's primitives (box, drive cylinders, faces, lidar cage, IMU) and
the other three legs at the SRDF's standing pose, for the pairs of links the SRDF leaves enabled
(its ``disable_collisions`` pairs are skipped, as Pinocchio's ``removeCollisionPairs`` does). The
leg is its collision points with their radii (spheres); each obstacle is the exact primitive
(box, cylinder, sphere) placed by Pinocchio's forward kinematics. A foothold under the body is not
infeasible by itself: only where the leg would hit something.

The parts: :mod:`~replicate.kinematics.collision_points` (the leg's shapes as points),
:mod:`~replicate.kinematics.terrain_collision` and :mod:`~replicate.kinematics.self_collision`;
this module gathers their public names.
"""

from replicate.kinematics.collision_points import (
    FOOT_CLEARANCE,
    POINT_SPACING,
    LegCollisionPoints,
    leg_collision_points,
)
from replicate.kinematics.self_collision import (
    TABLE_STEP,
    Obstacles,
    primitive_distance,
    self_collision,
    self_collision_obstacles,
)
from replicate.kinematics.terrain_collision import leg_terrain_collision, max_filters

__all__ = [
    "FOOT_CLEARANCE",
    "POINT_SPACING",
    "TABLE_STEP",
    "LegCollisionPoints",
    "Obstacles",
    "leg_collision_points",
    "leg_terrain_collision",
    "max_filters",
    "primitive_distance",
    "self_collision",
    "self_collision_obstacles",
]
