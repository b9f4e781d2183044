"""The walking controller (issue 13): base pose from the stance, compliant joints with their
feed-forward, soles that do not let a ridge through, swing collisions, the start map. Each test
checks PyBullet's own state, and each can fail: the previous controller (base held level, rigid
servos, 8 mm sole spheres 7 cm apart) fails the ridge, slope and collision tests."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest
from conftest import hold_standing

from replicate.kinematics import LEGS
from replicate.sim import walk, walk_config, world
from replicate.sim.feet import (
    SOFT_HALVES,
    SOFT_SEGMENT,
    SOLE_LENGTH,
    SOLE_WIDTH,
    sole_spheres,
    spring_stability,
    tip_sphere,
)
from replicate.sim.robot import Robot, stance_forces
from replicate.sim.world import Heightfield, load_terrain


def test_stance_forces_carry_the_weight_without_a_moment():
    rng = np.random.default_rng(3)
    corners = np.array([[0.35, 0.22], [0.35, -0.22], [-0.35, 0.22], [-0.35, -0.22]])  # LEGS
    xy = corners + rng.uniform(-0.03, 0.03, (4, 2)) - np.array([-0.05, 0.05])  # the CoM at 0
    feet = np.column_stack([xy, -np.full(4, 0.5)])
    for load in (np.ones(4), np.array([1.0, 0.0, 1.0, 1.0]), np.array([1.0, 0.4, 1.0, 1.0])):
        f = stance_forces(feet, 500.0, load)
        assert f.sum() == pytest.approx(500.0)
        np.testing.assert_allclose(f @ feet[:, :2], 0.0, atol=1e-6)  # no moment about the CoM
        assert f[load == 0].sum() == 0.0 and (f >= 0).all()
    # The weighted least-norm solution against NumPy's constrained least squares (KKT system).
    load = np.array([1.0, 0.5, 1.0, 0.8])
    a = np.vstack([np.ones(4), feet[:, 0], feet[:, 1]])
    kkt = np.block([[np.diag(2 / load), a.T], [a, np.zeros((3, 3))]])
    expected = np.linalg.solve(kkt, np.r_[np.zeros(4), 500.0, 0.0, 0.0])[:4]
    np.testing.assert_allclose(stance_forces(feet, 500.0, load), expected, rtol=1e-9)


@pytest.mark.parametrize("foot", ["ball", "soft"])
def test_feedforward_holds_the_standing_pose_with_tiny_joint_errors(client, foot):
    """The static feed-forward is right when the joint springs have next to nothing left to
    carry: on PyBullet's own dynamics the standing pose is held within 1 deg per joint."""
    terrain = load_terrain(client, Heightfield(np.zeros((201, 151)), 0.01, (-1.0, -0.75)))
    robot = Robot(client, foot, [0, 0, 0.545])
    hold_standing(client, robot, 1.5)
    assert robot.tracking.max_abs < math.radians(8)  # the drop onto the ground at the start
    robot.tracking.__init__()
    hold_standing(client, robot, 1.0, reset=False)
    assert math.degrees(robot.tracking.max_abs) < 1.0
    assert robot.contact_forces(terrain).sum() == pytest.approx(robot.mass * 9.81, rel=0.03)


def test_explicit_springs_are_stable_at_the_time_step():
    for name, (frequency, damping) in spring_stability(walk_config.TIME_STEP).items():
        assert frequency < 1.0 and damping < 1.0, name


def _sole_penetration(client, robot: Robot, terrain_field: Heightfield, leg: str) -> float:
    """How far the terrain rises above the bottom face of ``leg``'s sole parts [m] (max over a
    2 mm grid of each part's footprint; the part's pose from PyBullet)."""
    shapes = pb.getVisualShapeData(robot.id, physicsClientId=client)
    deepest = -np.inf
    for link in robot.contact_links[leg]:
        state = pb.getLinkState(robot.id, link, physicsClientId=client)
        rotation = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        box = next(s for s in shapes if s[1] == link)
        size, centre = np.array(box[3]), np.array(box[5])
        u = np.arange(-size[0] / 2, size[0] / 2 + 1e-9, 0.002)
        v = np.arange(-size[1] / 2, size[1] / 2 + 1e-9, 0.002)
        uu, vv = np.meshgrid(u, v)
        local = np.stack([uu.ravel(), vv.ravel(), np.full(uu.size, -size[2] / 2)], 1) + centre
        world = np.array(state[4]) + local @ rotation.T
        rise = terrain_field.height_at(world[:, 0], world[:, 1]) - world[:, 2]
        deepest = max(deepest, float(rise.max()))
    return deepest


def _flat_sole_spheres(foot: str) -> np.ndarray:
    """Centres (x, y, z) of a sole's collision spheres in the sole's frame, the soft sole's
    halves flattened (as under load)."""
    if foot == "flat":
        return np.array(sole_spheres((SOLE_LENGTH, SOLE_WIDTH, 0.01), (0.0, 0.0, 0.0)))
    plate = SOLE_LENGTH - 2 * SOFT_SEGMENT
    spheres = sole_spheres((plate, SOLE_WIDTH, 0.01), (0.0, 0.0, 0.0))
    for along, side in SOFT_HALVES.values():
        x, _, z = tip_sphere(along)
        spheres.append((along * plate / 2 + x, side * SOLE_WIDTH / 4, z))
    return np.array(spheres)


@pytest.mark.parametrize("foot", ["flat", "soft"])
@pytest.mark.parametrize("direction", ["along", "across"])
def test_a_2cm_ridge_under_the_sole_does_not_pass_into_it(client, foot, direction):
    """A 2 cm wide, 3 cm high ridge (flat crest, 45 deg flanks on the 5 mm grid) under the front
    left sole, placed midway across the widest gap between sphere rows (the worst case; for the
    soft sole, between the plate's outer row and the halves' tip spheres): the loaded sole
    rests on it, penetrated by at most 5 mm."""
    spawn = walk.spawn_feet(np.zeros(2), 0.0)[LEGS.index("LF")]
    rows = np.unique(np.round(_flat_sole_spheres(foot)[:, 1 if direction == "along" else 0], 6))
    widest = int(np.argmax(np.diff(rows)))
    gap = (rows[widest] + rows[widest + 1]) / 2
    r = 0.005
    x = -1.0 + np.arange(401) * r
    y = -0.75 + np.arange(301) * r
    across = (
        (y[None, :] - spawn[1] - gap) if direction == "along" else (x[:, None] - spawn[0] - gap)
    )
    h = np.clip(0.03 - (np.abs(across) - 0.01), 0.0, 0.03) * np.ones((401, 301))
    field = Heightfield(h, r, (-1.0, -0.75))
    terrain = load_terrain(client, field)
    robot = Robot(client, foot, [0, 0, 0.545 + 0.035])
    hold_standing(client, robot, 2.0)
    assert robot.leg_force(terrain, "LF") > 50  # the sole carries load on the ridge
    assert _sole_penetration(client, robot, field, "LF") <= 0.005


def test_base_rolls_with_a_side_slope_by_the_pose_optimisations_factor():
    """Walking along a 10 deg side slope (left side up) the base rolls by about 0.7 x 10 deg,
    as free_gait's geometric pose optimisation sets it; on flat ground it stays level."""
    r = 0.02
    x = -1.0 + np.arange(201) * r
    y = -1.5 + np.arange(151) * r
    ramp = np.clip((x[:, None] - 0.6) / 0.5, 0.0, 1.0)  # flat at the start, sloped from 1.1 m
    h = math.tan(math.radians(10)) * y[None, :] * ramp
    result = walk.run_walk(
        walk.WalkConfig(
            terrain=Heightfield(h, r, (-1.0, -1.5)),
            foot="ball",
            planner="baseline",
            distance=1.8,
            seed=2,
        )
    )
    assert not result.fell, result.stop_reason
    log = result.log[result.log["travelled"] > 1.45]  # every foot on the full slope
    assert len(log) > 100
    roll = math.degrees(float(np.median(log["roll"])))
    assert roll == pytest.approx(7.0, abs=1.5)
    assert math.degrees(float(np.abs(log["pitch"]).max())) < 3.0


def test_the_stall_rule_names_swing_collisions_when_half_the_swings_hit():
    """``walk.stall_reason`` on its own: a stall is less than STUCK_PROGRESS over STUCK_STEPS
    steps, put down to the collisions when half of the last STUCK_STEPS swings hit."""
    n, still = walk_config.STUCK_STEPS, [0.5] * (walk_config.STUCK_STEPS + 1)
    assert walk.stall_reason(still[:-1], [True] * n) is None  # too few steps to judge
    moving = [0.5 + k * walk_config.STUCK_PROGRESS / n * 1.01 for k in range(n + 1)]
    assert walk.stall_reason(moving, [True] * n) is None
    half = [k % 2 == 0 for k in range(n)]
    assert "swing collisions in 4 of the last 8" in walk.stall_reason(still, half)
    assert "the planner's footholds" in walk.stall_reason(still, [True] * (n // 2 - 1) + [False])
    assert (
        walk.stall_cause([False] * n + [True] * (n // 2))
        == "swing collisions in 4 of the last 8 swings"
    )


#: A bar too tall to be kicked over (25 cm) across the path, 8 cm deep (the planners land before
#: or after it, never on it), its near face at x = 0.92 m.
BAR_NEAR, BAR_FAR, BAR_HEIGHT = 0.92, 1.00, 0.25


def test_swing_collisions_are_counted_and_the_feet_do_not_get_over_the_bar():
    """A swing that cannot see the bar (the apex 8 cm above the ground) and a bar it cannot get
    over, over five seeds (a walk into a bar is chaotic: on one CPU the robot stalls, on the other
    a foot caught on the face tips it over): in every run the feet hit the bar before their
    descent, the runs count it (the summary equals the per-step column), no foot lands beyond
    the bar and the walk does not reach its distance; at least two stall and put it down to the
    collisions (every swing of a front leg hits; measured on the AMD EPYC: 4 of 5 with 4 mm of
    map noise, 2 of 5 by the 8-step rule and 2 by the nominal leaving the map with 1 mm, one
    tipped over each time)."""
    r = 0.01
    x = -world.USER_START + np.arange(301) * r
    h = np.where((x[:, None] > BAR_NEAR) & (x[:, None] < BAR_FAR), BAR_HEIGHT, 0.0)
    h = h * np.ones((301, 151))
    original = walk.terrain_max_along
    walk.terrain_max_along = lambda patch, start, end: 0.0
    stops = []
    try:
        for seed in range(5):
            result = walk.run_walk(
                walk.WalkConfig(
                    terrain=h,
                    resolution=r,
                    foot="ball",
                    planner="baseline",
                    distance=1.5,
                    seed=seed,
                )
            )
            summary = result.summary()
            assert summary["swing_collisions"] >= 2, (seed, result.stop_reason)
            assert result.footholds["swing_collision"].sum() == summary["swing_collisions"]
            assert result.footholds["touchdown_x"].max() < BAR_NEAR, (seed, result.stop_reason)
            assert result.stuck or result.fell, (seed, result.stop_reason)
            stops.append(result.stop_reason)
    finally:
        walk.terrain_max_along = original
    named = [s for s in stops if s.startswith("stuck") and "swing collisions" in s]
    assert len(named) >= 2, stops


def test_tilt_feedback_turns_the_stance_frame_against_the_error_and_is_clamped():
    """The base roll/pitch PI (``replicate.sim.tilt.TiltFeedback``): for a measured base pitched
    and rolled by d from the plan, the first correction is -TILT_GAIN d (plus the integral's
    first tick), it grows while the error lasts, and neither the integral nor the correction
    passes its clamp."""
    from replicate.sim.gait import rpy_matrix
    from replicate.sim.tilt import TiltFeedback

    planned = rpy_matrix(np.array([0.02, -0.03, 0.4]))
    error = np.array([0.01, -0.005])  # roll, pitch [rad], in the base frame
    measured = planned @ rpy_matrix(np.array([error[0], error[1], 0.0]))
    feedback = TiltFeedback()
    dt = walk_config.CONTROL_EVERY * walk_config.TIME_STEP
    assert feedback.dt == dt
    turn = planned.T @ feedback.corrected(planned, measured)
    expected = -(walk_config.TILT_GAIN + walk_config.TILT_INTEGRAL_GAIN * dt) * error
    np.testing.assert_allclose([turn[2, 1], -turn[2, 0]], expected, rtol=2e-3)
    for _ in range(2000):  # a lasting error: the integral saturates at its clamp
        feedback.corrected(planned, measured)
    assert np.all(np.abs(feedback.integral) <= walk_config.TILT_INTEGRAL_LIMIT + 1e-15)
    assert abs(feedback.integral[0]) == pytest.approx(walk_config.TILT_INTEGRAL_LIMIT)
    caught = planned @ rpy_matrix(np.array([0.3, 0.0, 0.0]))  # a foot caught on an obstacle
    turn = planned.T @ feedback.corrected(planned, caught)
    assert math.atan2(turn[2, 1], turn[2, 2]) == pytest.approx(-walk_config.TILT_LIMIT, rel=1e-9)


def test_the_fall_rule_names_what_happened_in_its_order():
    """``replicate.sim.termination.fall_reason``: a non-finite state first, then the tilt
    beyond FALL_TILT; the ground height and the body contact only on a checking tick."""
    from replicate.sim.termination import fall_reason

    def ground(x, y):
        return 0.1

    def never():
        return False

    level, up = np.zeros(3), np.array([0.0, 0.0, 0.6])
    assert fall_reason(up, level, True, ground, never) is None
    nan = np.array([np.nan, 0.0, 0.6])
    assert fall_reason(nan, level, True, ground, never) == "fell: non-finite state"
    tilted = np.array([walk_config.FALL_TILT + 0.01, 0.0, 0.0])
    assert fall_reason(up, tilted, False, ground, never) == "fell: tilt"
    low = np.array([0.0, 0.0, 0.1 + walk_config.FALL_HEIGHT - 0.01])
    assert fall_reason(low, level, False, ground, never) is None  # not a checking tick
    assert fall_reason(low, level, True, ground, never) == "fell: base low"
    assert fall_reason(up, level, True, ground, lambda: True) == "fell: body on the ground"
