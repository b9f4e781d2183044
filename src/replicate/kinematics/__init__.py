"""ANYmal C leg kinematics and the kinematic term J_K of the foothold cost (paper eqs. 3, 4).

- :mod:`.model`: the Pinocchio model, joint limits, forward and closed-form inverse kinematics;
- :mod:`.workspace`: the workspace margin K_M (eq. 4) from a signed distance field;
- :mod:`.collision`: leg-terrain and body collisions (the C_free of eq. 3), gathered from
  :mod:`.collision_points`, :mod:`.terrain_collision` and :mod:`.self_collision`;
- :mod:`.cost`: ``kinematic_cost``, J_K on a hip-centred elevation map.
"""

from replicate.kinematics.cost import KinematicTerms, kinematic_cost, kinematic_terms
from replicate.kinematics.model import (
    LEGS,
    LegKinematics,
    anymal_c_urdf,
    leg_kinematics,
    standing_pose,
)
from replicate.kinematics.workspace import workspace_margin

__all__ = [
    "LEGS",
    "KinematicTerms",
    "LegKinematics",
    "anymal_c_urdf",
    "kinematic_cost",
    "kinematic_terms",
    "leg_kinematics",
    "standing_pose",
    "workspace_margin",
]
