"""The statically stable walk's geometry: footstep order, support triangle, base and swing paths.

Following the paper's Sec. III and free_gait [19]: nominal footholds one default step length
apart along the reference direction, shortened where they would come closer than 5 cm to the
leg's workspace border (:func:`shortened_nominal`), the legs in crawl order (LH, LF, RH, RF for
forward walking) starting with the leg whose first step is the largest; before each swing the
base moves so that its centre of mass lies inside the support triangle of the three stance feet
shrunk by a margin (free_gait's 0.04 m), oriented as free_gait's geometric pose optimisation
orients it on the stance (:func:`stance_orientation`); the swing foot follows a spline whose apex
clears the terrain under its path.
"""

from __future__ import annotations

import numpy as np

from replicate.kinematics.model import LEGS
from replicate.kinematics.workspace import workspace_margin

__all__ = [
    "CRAWL",
    "NOMINAL_MARGIN",
    "REACH_MARGIN",
    "REACH_OFFSETS",
    "ROLL_PITCH_SCALE",
    "SUPPORT_MARGIN",
    "SWING_CLEARANCE_KEPT",
    "SWING_REACH_MARGIN",
    "first_step_lengths",
    "leg_sequence",
    "nominal_footholds",
    "project_to_triangle",
    "reach_height",
    "reachable_apex",
    "rpy_matrix",
    "shortened_nominal",
    "shrink_triangle",
    "smoothstep",
    "stance_orientation",
    "support_target",
    "swing_apex",
    "swing_point",
]

#: Crawl order for walking forward (free_gait's static walk).
CRAWL = ("LH", "LF", "RH", "RF")
#: Margin by which the support triangle is shrunk [m] (free_gait).
SUPPORT_MARGIN = 0.04


def leg_sequence(first_steps: dict[str, float], n_steps: int) -> list[str]:
    """``n_steps`` legs in crawl order, starting with the leg of the largest first step (ties:
    the earlier leg in :data:`CRAWL`)."""
    lengths = np.array([first_steps[leg] for leg in CRAWL])
    start = int(np.flatnonzero(lengths >= lengths.max() - 1e-9)[0])
    return [CRAWL[(start + k) % 4] for k in range(n_steps)]


def shrink_triangle(points: np.ndarray, margin: float) -> np.ndarray:
    """The triangle ``(3, 2)`` with every edge moved ``margin`` inwards; if it vanishes, its
    centroid repeated (the only statically safe point left)."""
    p = np.asarray(points, dtype=float)
    centroid = p.mean(axis=0)
    area2 = (p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0])
    if abs(area2) < 1e-12:
        return np.repeat(centroid[None], 3, axis=0)
    perimeter = sum(np.linalg.norm(p[k] - p[k - 1]) for k in range(3))
    inradius = abs(area2) / perimeter
    if margin >= inradius:
        return np.repeat(centroid[None], 3, axis=0)
    # The incentre-scaled triangle has every edge exactly ``margin`` closer.
    lengths = np.array([np.linalg.norm(p[(k + 1) % 3] - p[(k + 2) % 3]) for k in range(3)])
    incentre = (lengths[:, None] * p).sum(axis=0) / lengths.sum()
    return incentre + (p - incentre) * (1.0 - margin / inradius)


def project_to_triangle(point: np.ndarray, triangle: np.ndarray) -> np.ndarray:
    """The point of the (closed) triangle nearest ``point`` (2-D)."""
    q = np.asarray(point, dtype=float)
    t = np.asarray(triangle, dtype=float)
    if _inside(q, t):
        return q
    best, best_d = t[0], np.inf
    for k in range(3):
        a, b = t[k], t[(k + 1) % 3]
        ab = b - a
        denom = float(ab @ ab)
        s = 0.0 if denom < 1e-18 else float(np.clip((q - a) @ ab / denom, 0.0, 1.0))
        c = a + s * ab
        d = float(np.sum((q - c) ** 2))
        if d < best_d:
            best, best_d = c, d
    return best


def _inside(q: np.ndarray, t: np.ndarray) -> bool:
    signs = []
    for k in range(3):
        a, b = t[k], t[(k + 1) % 3]
        signs.append((b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]))
    signs = np.array(signs)
    return bool(np.all(signs >= -1e-12) or np.all(signs <= 1e-12))


def support_target(
    stance: np.ndarray, desired: np.ndarray, com_offset: np.ndarray, margin: float = SUPPORT_MARGIN
) -> np.ndarray:
    """Base ``(x, y)`` nearest ``desired`` whose centre of mass (base + ``com_offset``) lies in
    the support triangle of ``stance (3, 2)`` shrunk by ``margin``."""
    triangle = shrink_triangle(stance, margin)
    return project_to_triangle(np.asarray(desired) + com_offset, triangle) - com_offset


def smoothstep(s: np.ndarray | float) -> np.ndarray | float:
    """Quintic 0 -> 1 with zero velocity and acceleration at both ends."""
    s = np.minimum(np.maximum(s, 0.0), 1.0)  # np.clip without its overhead (called per tick)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def swing_apex(start: np.ndarray, end: np.ndarray, terrain_max: float, clearance: float) -> float:
    """Apex height of a swing: ``clearance`` above the highest terrain under the path and above
    both ends."""
    return max(float(start[2]), float(end[2]), terrain_max) + clearance


def swing_point(start: np.ndarray, end: np.ndarray, apex: float, phase: float) -> np.ndarray:
    """The swing foot at ``phase`` in [0, 1]: lift to the apex, move across at the apex, lower.

    Horizontal motion runs over phases 0.25-0.75, the lift over 0-0.3 and the descent over
    0.7-1, so the foot is within 7 % of the apex whenever it moves sideways.
    """
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    xy = start[:2] + (end[:2] - start[:2]) * smoothstep((phase - 0.25) / 0.5)
    if phase < 0.5:
        z = start[2] + (apex - start[2]) * smoothstep(phase / 0.3)
    else:
        z = apex + (end[2] - apex) * smoothstep((phase - 0.7) / 0.3)
    return np.array([xy[0], xy[1], z])


def _unit(direction: np.ndarray) -> np.ndarray:
    """The horizontal unit vector of ``direction``."""
    d = np.asarray(direction, dtype=float)[:2]
    return d / np.linalg.norm(d)


def nominal_footholds(
    start: dict[str, np.ndarray], direction: np.ndarray, step_length: float, index: int
) -> dict[str, np.ndarray]:
    """Each leg's nominal foothold ``(x, y)`` at its ``index``-th step from ``start`` (1 = the
    first step), one step length apart along ``direction``."""
    d = _unit(direction)
    return {leg: np.asarray(start[leg])[:2] + index * step_length * d for leg in LEGS}


def first_step_lengths(
    current: dict[str, np.ndarray], nominal_first: dict[str, np.ndarray]
) -> dict[str, float]:
    """Horizontal length of each leg's first step."""
    return {
        leg: float(np.linalg.norm(np.asarray(nominal_first[leg])[:2] - current[leg][:2]))
        for leg in LEGS
    }


#: free_gait's geometric pose optimisation scales the stance's roll and pitch by this factor.
ROLL_PITCH_SCALE = 0.7
#: Nominal footholds are kept at least this far inside the leg's workspace [m].
NOMINAL_MARGIN = 0.05


def _matrix_rpy(rotation: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (``R = Rz(yaw) Ry(pitch) Rx(roll)``) of a rotation matrix."""
    r = np.asarray(rotation)
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    return np.array([np.arctan2(r[2, 1], r[2, 2]), pitch, np.arctan2(r[1, 0], r[0, 0])])


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (PyBullet's and free_gait's Euler convention)."""
    roll, pitch, yaw = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def stance_orientation(
    stance: np.ndarray, nominal: np.ndarray, scale: float = ROLL_PITCH_SCALE
) -> np.ndarray:
    """The base's roll, pitch, yaw on a stance, as free_gait's geometric pose optimisation
    (``free_gait_core``, ``PoseOptimizationGeometric``) sets it.

    ``stance (4, 3)``: the feet in the world (``LEGS`` order); ``nominal (4, 3)``: the same feet
    in the base frame of the nominal standing pose. Roll and pitch: of the least-squares rotation
    that maps the centred nominal stance onto the centred actual stance (Kabsch), scaled by
    ``scale``; yaw: the heading from the hind feet's to the fore feet's midpoint. On flat ground
    (coplanar feet) the base is level; on a side slope it rolls by ``scale`` times the slope.
    """
    p = np.asarray(nominal, dtype=float)
    q = np.asarray(stance, dtype=float)
    pc, qc = p - p.mean(axis=0), q - q.mean(axis=0)
    u, _, vt = np.linalg.svd(pc.T @ qc)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    roll, pitch, _ = _matrix_rpy(rotation)
    fore = q[[LEGS.index("LF"), LEGS.index("RF")], :2].mean(axis=0)
    hind = q[[LEGS.index("LH"), LEGS.index("RH")], :2].mean(axis=0)
    heading = fore - hind
    yaw = float(np.arctan2(heading[1], heading[0]))
    return np.array([scale * roll, scale * pitch, yaw])


def shortened_nominal(
    previous: np.ndarray,
    direction: np.ndarray,
    step_length: float,
    margin,
    minimum: float = NOMINAL_MARGIN,
    candidates: int = 16,
) -> tuple[np.ndarray, float, float]:
    """The next nominal foothold on the reference, ``previous + s * step_length * direction``
    with the longest ``s`` in [-0.5, 1] whose workspace margin (``margin((n, 2) xy) -> (n,)``,
    [m]) is at least ``minimum``; when none is, the ``s`` of the largest margin. Returns the
    foothold ``(x, y)``, ``s`` and its margin."""
    d = _unit(direction)
    s = np.linspace(1.0, -0.5, candidates)
    xy = np.asarray(previous, dtype=float)[:2] + s[:, None] * step_length * d
    m = np.asarray(margin(xy), dtype=float)
    ok = np.flatnonzero(m >= minimum)
    k = int(ok[0]) if ok.size else int(np.argmax(m))
    return xy[k], float(s[k]), float(m[k])


#: [m] the workspace margin every stance foot keeps at the base's goal pose (:func:`reach_height`).
REACH_MARGIN = 0.02
#: [m] the base heights tried about the geometric pose's, nearest first (:func:`reach_height`).
REACH_OFFSETS = np.array([0.0, -0.01, 0.01, -0.02, 0.02, -0.03, 0.03, -0.04, -0.05, -0.06])


def reach_height(
    position: np.ndarray,
    rotation: np.ndarray,
    feet: np.ndarray,
    legs: list[str],
    margin: float = REACH_MARGIN,
) -> tuple[np.ndarray, float]:
    """The base position nearest ``position`` (3,) [m] whose stance feet ``feet (n, 3)`` (world,
    FOOT frames, of ``legs``) all lie at least ``margin`` inside their legs' workspaces with the
    base at ``rotation`` (3, 3): a reach constraint on free_gait's geometric pose, as its pose
    optimiser keeps the legs within reach. Only the height moves (:data:`REACH_OFFSETS`: the
    support triangle fixes x and y); when no height keeps every foot ``margin`` inside, the one
    with the largest smallest margin. Returns the position and that smallest margin [m]."""
    candidates = np.asarray(position, dtype=float)[None] + REACH_OFFSETS[:, None] * [0, 0, 1]
    worst = np.full(len(candidates), np.inf)
    for foot, leg in zip(np.asarray(feet, dtype=float), legs, strict=True):
        local = (foot[None] - candidates) @ rotation
        worst = np.minimum(worst, workspace_margin(local, leg))
    inside = np.flatnonzero(worst >= margin)
    best = int(inside[0]) if len(inside) else int(np.argmax(worst))
    return candidates[best], float(worst[best])


#: [m] the workspace margin the swing path keeps where it can (:func:`reachable_apex`).
SWING_REACH_MARGIN = 0.01
#: the share of the clearance above the terrain a swing keeps when its apex comes down for reach
SWING_CLEARANCE_KEPT = 0.5


def reachable_apex(
    start: np.ndarray,
    end: np.ndarray,
    apex: float,
    terrain_max: float,
    base,
    leg: str,
    clearance: float,
) -> float:
    """The swing's apex [m], lowered in 1 cm steps from ``apex`` until every point of the path
    between its ends (:func:`swing_point` at phases 0.1-0.9) lies :data:`SWING_REACH_MARGIN`
    (or as much as its ends do, if less) inside ``leg``'s workspace from ``base`` (its
    ``position`` and ``rotation``, world), but never below
    ``terrain_max + SWING_CLEARANCE_KEPT x clearance`` nor below either end: a foot reaching far
    forward over a hump cannot lift as high as the full clearance asks, and a path the leg cannot
    follow stalls the swing on failed IK. ``apex`` itself when it is reachable; when no apex
    within those bounds is, the one whose path comes nearest to it (the largest smallest margin:
    a foot standing behind its hip cannot lift high, so on platform walks the lowest, issue 37),
    not the full apex, whose path lay farthest out of reach."""
    floor = max(float(start[2]), float(end[2]), terrain_max + SWING_CLEARANCE_KEPT * clearance)
    candidates = np.arange(apex, floor - 1e-9, -0.01)
    if len(candidates) < 2:
        return apex
    ends = (np.array([start, end], dtype=float) - base.position) @ base.rotation
    needed = min(SWING_REACH_MARGIN, float(workspace_margin(ends, leg).min()))
    phases = np.linspace(0.1, 0.9, 17)  # the ends are where they are: the lift and the foothold
    margins = []
    for candidate in candidates:
        path = np.array([swing_point(start, end, candidate, p) for p in phases])
        local = (path - base.position) @ base.rotation
        margins.append(float(workspace_margin(local, leg).min()))
        if margins[-1] >= needed:
            return float(candidate)
    return float(candidates[int(np.argmax(margins))])
