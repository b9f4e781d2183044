"""ANYmal C leg kinematics against Pinocchio's own FK, the URDF's facts, symmetry and geometry."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.ndimage import maximum_filter

from replicate.kinematics import (
    LEGS,
    LegKinematics,
    anymal_c_urdf,
    kinematic_cost,
    kinematic_terms,
    leg_kinematics,
    standing_pose,
    workspace_margin,
)
from replicate.kinematics.collision import max_filters
from replicate.kinematics.model import JOINT_MIRROR, inverse_legs, robot_model
from replicate.kinematics.workspace import workspace_grid
from replicate.maps import grid

#: SRDF "standing" pose per leg (HAA, HFE, KFE).
STANDING = {
    "LF": (-0.1, 0.7, -1.0),
    "RF": (0.1, 0.7, -1.0),
    "LH": (-0.1, -0.7, 1.0),
    "RH": (0.1, -0.7, 1.0),
}
#: Joint-angle sign changes that mirror LF onto each leg.
Q_MIRROR = {"LF": (1, 1, 1), "RF": (-1, 1, 1), "LH": (1, -1, -1), "RH": (-1, -1, -1)}
#: Position mirror (x, y) about the hip.
P_MIRROR = {"LF": (1, 1), "RF": (1, -1), "LH": (-1, 1), "RH": (-1, -1)}


def test_urdf_comes_from_the_installed_package():
    path = anymal_c_urdf()
    assert path.is_file() and path.parts[-3:] == (
        "anymal_c_simple_description",
        "urdf",
        "anymal.urdf",
    )
    assert "site-packages" in str(path) or "dist-packages" in str(path)


@pytest.mark.parametrize("leg", LEGS)
def test_model_facts_measured_from_the_urdf(leg):
    kin = LegKinematics(leg)
    sx, sy = (1 if leg[1] == "F" else -1), (1 if leg[0] == "L" else -1)
    np.testing.assert_allclose(kin.hip, [sx * 0.2999, sy * 0.104, 0.0], atol=1e-12)
    # Offsets at zero joint angles, in the base frame.
    a, b, c = kin.link_offsets
    np.testing.assert_allclose(a, [sx * 0.0599, sy * 0.08381, 0.0], atol=1e-9)
    np.testing.assert_allclose(b, [0.0, sy * 0.1003, -0.285], atol=1e-9)
    np.testing.assert_allclose(c, [sx * 0.08795, sy * 0.01305, -0.33797], atol=1e-9)
    _centre, radius = kin.foot_sphere_in_kfe()
    assert radius == 0.03
    assert kin.contact_offset == pytest.approx(0.0075, abs=1e-12)
    haa = (-0.72, 0.49) if leg[0] == "L" else (-0.49, 0.72)
    np.testing.assert_allclose([kin.lower_limits[0], kin.upper_limits[0]], haa)
    if leg[1] == "F":
        np.testing.assert_allclose(kin.lower_limits[1:], [-1.2, -2.4])
        np.testing.assert_allclose(kin.upper_limits[1:], [1.4, 0.0])
    else:
        np.testing.assert_allclose(kin.lower_limits[1:], [-1.4, 0.0])
        np.testing.assert_allclose(kin.upper_limits[1:], [1.2, 2.4])
    standing = np.array([STANDING[leg]])
    assert np.all((standing >= kin.lower_limits) & (standing <= kin.upper_limits))
    # The standing pose puts the base about 0.54 m above the contact point.
    base_height = -(kin.forward(standing)[0, 2] - kin.contact_offset)
    assert base_height == pytest.approx(0.54, abs=0.01)


@pytest.mark.parametrize("leg", LEGS)
def test_forward_matches_pinocchio(leg):
    kin = LegKinematics(leg)
    model = robot_model()
    data = model.createData()
    frame = model.getFrameId(f"{leg}_FOOT")
    q = np.random.default_rng(1).uniform(kin.lower_limits - 1, kin.upper_limits + 1, (40, 3))
    ours = kin.forward(q)
    for n in range(len(q)):
        full = np.zeros(model.nq)
        full[list(kin.q_index)] = q[n]
        pin.framesForwardKinematics(model, data, full)
        np.testing.assert_allclose(ours[n], data.oMf[frame].translation, atol=1e-9)


@pytest.mark.parametrize("leg", LEGS)
def test_inverse_then_forward_returns_the_input(leg):
    kin = LegKinematics(leg)
    q = np.random.default_rng(2).uniform(kin.lower_limits, kin.upper_limits, (5000, 3))
    p = kin.forward(q)
    q_ik, ok = kin.inverse(p)
    assert ok.all()
    np.testing.assert_allclose(kin.forward(q_ik), p, atol=1e-6)
    # The standing pose (foot below the hip, knee inward) is the solution found.
    q_stand, ok = kin.inverse(kin.forward(np.array([STANDING[leg]])))
    assert ok[0]
    np.testing.assert_allclose(q_stand[0], STANDING[leg], atol=1e-9)


def test_inverse_flags_unreachable_points_and_rejects_bad_input():
    kin = LegKinematics("LF")
    far = kin.hip + np.array([[0.0, 0.0, -1.0], [0.8, 0.0, -0.3], [0.0, 0.0, 0.0]])
    _q, ok = kin.inverse(far)
    assert not ok.any()
    assert (workspace_margin(far) < 0).all()
    with pytest.raises(ValueError, match="unknown leg"):
        LegKinematics("LM")
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        kin.inverse(np.zeros(3))
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        kin.forward(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN"):
        kin.inverse(np.array([[0.3, 0.2, np.nan]]))
    with pytest.raises(ValueError, match="NaN"):
        workspace_margin(np.array([[np.nan, 0.2, -0.5]]))


@pytest.mark.parametrize("leg", ["RF", "LH", "RH"])
def test_legs_are_mirror_images_of_lf(leg):
    lf, other = LegKinematics("LF"), LegKinematics(leg)
    q = np.random.default_rng(3).uniform(lf.lower_limits, lf.upper_limits, (500, 3))
    p_lf = lf.forward(q) - lf.hip
    p_other = other.forward(q * np.array(Q_MIRROR[leg])) - other.hip
    mx, my = P_MIRROR[leg]
    np.testing.assert_allclose(p_other, p_lf * np.array([mx, my, 1]), atol=1e-12)
    mirrored_limits = np.sort(
        np.stack([lf.lower_limits, lf.upper_limits]) * np.array(Q_MIRROR[leg]), axis=0
    )
    np.testing.assert_allclose(mirrored_limits, [other.lower_limits, other.upper_limits])
    assert JOINT_MIRROR[leg] == Q_MIRROR[leg]


def test_inverse_legs_equals_each_legs_own_inverse():
    rng = np.random.default_rng(8)
    # Reachable and unreachable points around every hip (about a quarter outside the workspace).
    p = np.stack([leg_kinematics(leg).hip + rng.uniform(-0.45, 0.45, (2000, 3)) for leg in LEGS])
    p[..., 2] -= 0.3
    q, ok = inverse_legs(p)
    assert q.shape == (4, 2000, 3) and ok.shape == (4, 2000)
    assert 0.1 < ok.mean() < 0.9
    for k, leg in enumerate(LEGS):
        q_leg, ok_leg = leg_kinematics(leg).inverse(p[k])
        np.testing.assert_array_equal(ok[k], ok_leg)
        np.testing.assert_allclose(q[k][ok_leg], q_leg[ok_leg], atol=1e-12)
    q1, ok1 = inverse_legs(p[:, 0])
    np.testing.assert_allclose(q1[ok1], q[:, 0][ok1], atol=0)
    with pytest.raises(ValueError, match=r"shape \(4, 3\)"):
        inverse_legs(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="NaN"):
        inverse_legs(np.full((4, 3), np.nan))


def _rough_map(seed: int = 4, hip_height: float = 0.54) -> np.ndarray:
    rng = np.random.default_rng(seed)
    h = rng.normal(size=(40, 40)) * 0.03
    h[25:30, 5:12] += 0.15  # a block
    return (h - hip_height).astype(np.float32)


@pytest.mark.parametrize("leg", ["RF", "LH", "RH"])
def test_kinematic_cost_is_mirror_symmetric(leg):
    elevation = _rough_map()
    lf = kinematic_cost(elevation, "LF")
    mx, my = P_MIRROR[leg]
    mirrored = elevation[::mx, ::my]
    other = kinematic_cost(mirrored, leg)[::mx, ::my]
    np.testing.assert_array_equal(np.isinf(lf), np.isinf(other))
    finite = np.isfinite(lf)
    np.testing.assert_allclose(lf[finite], other[finite], atol=1e-9)
    assert 0.1 < finite.mean() < 0.9


def test_margin_is_a_signed_distance_to_the_workspace_border():
    kin = leg_kinematics("LF")
    standing = kin.forward(np.array([STANDING["LF"]]))
    assert workspace_margin(standing)[0] > 0.08
    # Along a ray from the standing foot outwards the margin falls, crosses 0 where the IK
    # stops being feasible, and keeps falling outside.
    s = np.linspace(0.0, 0.6, 301)[:, None]
    ray = standing + s * np.array([[1.0, 0.3, 0.2]]) / np.linalg.norm([1.0, 0.3, 0.2])
    margin = workspace_margin(ray)
    _, ok = kin.inverse(ray)
    assert np.all(np.diff(margin) < 0.002)  # 1-Lipschitz along the ray, falling
    first_out = np.argmax(~ok)
    assert ok[:first_out].all() and not ok[first_out:].any()
    crossing = s[np.argmax(margin < 0), 0]
    assert abs(crossing - s[first_out, 0]) < 0.015
    assert margin[-1] < -0.1
    # On the sampled border (the leg straight at the KFE limit) the margin is about 0.
    q = np.random.default_rng(5).uniform(kin.lower_limits, kin.upper_limits, (500, 3))
    q[:, 2] = kin.upper_limits[2]
    border = workspace_margin(kin.forward(q))
    assert np.abs(border).max() < 0.012
    # A distance field: |m(a) - m(b)| <= |a - b| (+ interpolation slack).
    a = kin.forward(np.random.default_rng(6).uniform(kin.lower_limits, kin.upper_limits, (500, 3)))
    b = a + np.random.default_rng(7).normal(size=a.shape) * 0.05
    lipschitz = np.abs(workspace_margin(a) - workspace_margin(b)) / np.linalg.norm(a - b, axis=1)
    assert lipschitz.max() < 1.3


def test_workspace_cache_is_keyed_written_atomically_and_rebuilt_if_corrupt(tmp_path, monkeypatch):
    import warnings

    monkeypatch.setenv("REPLICATE_ROOT", str(tmp_path))  # data/cache/ under tmp_path
    workspace_grid.cache_clear()
    try:
        grid = workspace_grid()
        files = list((tmp_path / "data" / "cache").glob("workspace_LF_*.npz"))
        assert len(files) == 1 and not list(files[0].parent.glob(".*tmp"))
        path, good = files[0], files[0].read_bytes()
        workspace_grid.cache_clear()
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a valid cache is read back without a warning
            np.testing.assert_array_equal(workspace_grid().sdf, grid.sdf)
        p = leg_kinematics("LF").forward(np.array([standing_pose("LF")]))
        expected = workspace_margin(p)
        flipped = bytearray(good)
        flipped[len(good) // 2] ^= 0xFF  # one byte of the sdf array: the zip's CRC-32 fails
        corruptions = {
            "garbage": b"not a numpy file",
            "empty": b"",
            "truncated": good[: len(good) // 2],
            "flipped byte": bytes(flipped),
        }
        for name, damaged in corruptions.items():
            path.write_bytes(damaged)
            workspace_grid.cache_clear()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                # Every kinematics call goes on: one warning naming the file, then the rebuild.
                np.testing.assert_array_equal(workspace_margin(p), expected, err_msg=name)
                np.testing.assert_array_equal(workspace_margin(p), expected, err_msg=name)
            messages = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
            assert len(messages) == 1, (name, messages)
            assert "corrupt workspace cache" in messages[0] and str(path) in messages[0], name
            assert path.read_bytes() == good, name  # rewritten whole (atomically)
            assert not list(path.parent.glob(".*tmp")), name
    finally:
        workspace_grid.cache_clear()


def test_flat_ground_at_standing_height_has_no_leg_collision():
    flat = np.full((40, 40), -0.54, dtype=np.float32)
    terms = kinematic_terms(flat, "LF")
    assert not terms.leg_collision.any()
    assert terms.reachable.mean() > 0.4
    # The standing foot's cell is feasible and cheap.
    kin = leg_kinematics("LF")
    foot = kin.forward(np.array([STANDING["LF"]]))[0] - kin.hip
    i, j = (np.rint(foot[:2] / 0.02 + 19.5)).astype(int)
    cost = kinematic_cost(flat, "LF")
    assert np.isfinite(cost[i, j]) and cost[i, j] < 0.2


def test_a_wall_in_front_of_the_shank_makes_the_cells_behind_it_collide():
    flat = np.full((40, 40), -0.54, dtype=np.float32)
    x = (np.arange(40) - 19.5) * 0.02
    wall = flat.copy()
    wall[(x > 0.10) & (x < 0.15), :] += 0.3
    before = kinematic_terms(flat, "LF")
    after = kinematic_terms(wall, "LF")
    behind = (x > 0.17)[:, None] & before.reachable & ~before.self_collision
    assert behind.sum() > 20
    assert after.leg_collision[behind].all()
    cost = kinematic_cost(wall, "LF")
    assert np.isinf(cost[behind]).all()
    near_side = (x < -0.05)[:, None] & before.feasible  # the wall is 15 cm away or more
    assert near_side.sum() > 20 and not after.leg_collision[near_side].any()


def test_nan_cells_are_infeasible_and_bad_maps_raise():
    elevation = np.full((40, 40), -0.54, dtype=np.float32)
    elevation[22, 30] = np.nan
    cost = kinematic_cost(elevation)
    assert np.isinf(cost[22, 30]) and not np.isnan(cost).any()
    with pytest.raises(ValueError, match="2-D"):
        kinematic_cost(np.zeros(40))
    with pytest.raises(ValueError, match="inf"):
        kinematic_cost(np.full((40, 40), np.inf))
    with pytest.raises(ValueError, match="resolution"):
        kinematic_cost(elevation, resolution=0.0)
    with pytest.raises(ValueError, match="margin_scale"):
        kinematic_cost(elevation, margin_scale=-1.0)
    with pytest.raises(ValueError, match="unknown leg"):
        kinematic_cost(elevation, leg="left")


def test_cost_decreases_with_the_margin():
    flat = np.full((40, 40), -0.54, dtype=np.float32)
    terms = kinematic_terms(flat)
    cost = kinematic_cost(flat)
    ok = terms.feasible
    order = np.argsort(terms.margin[ok])
    assert np.all(np.diff(cost[ok][order]) <= 1e-12)
    assert cost[ok].max() <= 1.0 and cost[ok].min() > 0.0


def test_standing_pose_is_read_from_the_srdf():
    for leg in LEGS:
        np.testing.assert_allclose(standing_pose(leg), STANDING[leg])


def test_infeasible_reasons_partition_the_infeasible_cells():
    elevation = _rough_map()
    elevation[3, 3] = np.nan
    terms = kinematic_terms(elevation)
    reasons = terms.reasons()
    stacked = np.stack(list(reasons.values()))
    assert (stacked.sum(axis=0) <= 1).all()
    np.testing.assert_array_equal(stacked.any(axis=0), ~terms.feasible)
    assert reasons["missing"][3, 3]


def test_max_reach_bounds_every_configuration(rng):
    """The IK pre-filter of ``kinematic_terms`` is exact: no configuration reaches farther."""
    kin = leg_kinematics("LF")
    q = rng.uniform(kin.lower_limits, kin.upper_limits, size=(100_000, 3))
    distance = np.linalg.norm(kin.forward(q) - kin.hip, axis=1)
    assert distance.max() <= kin.max_reach
    assert distance.max() > kin.max_reach - 0.01  # and it is tight


def test_shifted_max_filters_equal_scipy(rng):
    heights = rng.normal(size=(40, 37))
    heights[3, 4] = -np.inf
    radii = np.array([0, 1, 2, 4])
    for r, out in zip(radii, max_filters(heights, radii), strict=True):
        np.testing.assert_array_equal(out, maximum_filter(heights, size=2 * r + 1, mode="nearest"))


def test_self_collision_matches_pinocchio_and_coal_on_random_configurations():
    """Independent reference: Pinocchio's collision model (coal) with the SRDF's disabled pairs
    removed, the other legs at the standing pose, on random LF configurations within limits."""
    from replicate.kinematics.collision import self_collision, self_collision_obstacles
    from replicate.kinematics.model import JOINTS

    model = robot_model()
    full = pin.buildGeomFromUrdf(model, str(anymal_c_urdf()), pin.GeometryType.COLLISION)
    full.addAllCollisionPairs()
    srdf = anymal_c_urdf().parent.parent / "srdf" / "anymal.srdf"
    pin.removeCollisionPairs(model, full, str(srdf))
    geom = pin.GeometryModel()
    for obj in full.geometryObjects:
        geom.addGeometryObject(obj)
    names = [obj.name for obj in full.geometryObjects]
    for pair in full.collisionPairs:
        if names[pair.first].startswith("LF_") != names[pair.second].startswith("LF_"):
            geom.addCollisionPair(pair)
    assert self_collision_obstacles("LF").names  # other legs' shapes; the SRDF clears the base
    data, gdata = model.createData(), geom.createData()
    q0 = pin.neutral(model)
    for leg in LEGS:
        for joint, value in zip(JOINTS, standing_pose(leg), strict=True):
            q0[model.idx_qs[model.getJointId(f"{leg}_{joint}")]] = value
    cols = [model.idx_qs[model.getJointId(f"LF_{joint}")] for joint in JOINTS]
    kin = LegKinematics("LF")
    q = np.random.default_rng(1).uniform(kin.lower_limits, kin.upper_limits, (6000, 3))
    reference = np.empty(len(q), dtype=bool)
    for n, angles in enumerate(q):
        config = q0.copy()
        config[cols] = angles
        reference[n] = pin.computeCollisions(model, data, geom, gdata, config, True)
    ours = self_collision(kin, q)
    assert reference.sum() >= 10  # the sample does reach the other legs
    np.testing.assert_array_equal(ours, reference)
    assert not self_collision(kin, standing_pose("LF")[None])[0]


def test_footholds_under_the_body_are_feasible_unless_the_leg_hits_something():
    """No body-footprint mask: on flat ground at standing height, cells under the base that the
    leg reaches without a collision are feasible (the SRDF lets LF never touch the base)."""
    flat = np.full((40, 40), -0.54)
    terms = kinematic_terms(flat, "LF", 0.02)
    x, y = grid((40, 40), 0.02)
    under = (x + leg_kinematics("LF").hip[0] < 0.29) & (y + leg_kinematics("LF").hip[1] < 0.07)
    assert (terms.feasible & under).sum() > 20
    assert not terms.self_collision.any()
    assert terms.feasible.mean() > 0.5


def test_self_collision_table_never_hides_a_collision():
    """The joint-space table only prunes: on configurations crowded around the colliding ones
    (within a table cell of them) and around the limits, ``self_collision`` equals the exact
    check on every configuration, without the table."""
    from replicate.kinematics.self_collision import TABLE_STEP, _touching, self_collision

    rng = np.random.default_rng(7)
    for leg in ("LF", "RH"):
        kin = leg_kinematics(leg)
        lo, hi = kin.lower_limits, kin.upper_limits
        q = rng.uniform(lo - 1e-9, hi + 1e-9, (60_000, 3))
        exact = _touching(leg, kin.joint_frames(q))
        hits = q[exact]
        near = hits[rng.integers(len(hits), size=60_000)]
        near = near + rng.uniform(-TABLE_STEP, TABLE_STEP, near.shape)
        q = np.concatenate([q, np.clip(near, lo - 1e-12, hi + 1e-12)])
        exact = _touching(leg, kin.joint_frames(q))
        assert exact.sum() > 10_000
        np.testing.assert_array_equal(self_collision(kin, q), exact)


def test_the_terrain_checks_cell_lookup_is_position_cells():
    """The leg-terrain check's fused lookup rounds and clips as ``maps.position_cells`` does,
    points beyond the map and on half-cell boundaries included."""
    from replicate.kinematics.terrain_collision import _stack_index
    from replicate.maps import position_cells

    rng = np.random.default_rng(3)
    hip = leg_kinematics("LF").hip
    x = hip[0] + np.concatenate([rng.uniform(-0.6, 0.6, 500), (np.arange(-25, 25) + 0.5) * 0.02])
    y = hip[1] + np.concatenate([rng.uniform(-0.6, 0.6, 500), (np.arange(-25, 25) + 0.5) * 0.02])
    layer = rng.integers(0, 4, len(x))
    i, j = position_cells(x, y, (40, 36), 0.02, tuple(hip[:2]))
    expected = (layer * 40 + i) * 36 + j
    np.testing.assert_array_equal(_stack_index(x, y, layer, (40, 36), 0.02, hip), expected)
