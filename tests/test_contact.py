"""The grip bench (replicate.contact, issue 41): analytic checks in PyBullet and MuJoCo, the ramp's
convergence, the rigs' geometry, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from replicate.contact import RAMP, grip_margin, grip_margins
from replicate.contact.bench import POINT_CONTACT, footprint_centre
from replicate.contact.checks import analytic_checks, engine_agreement, inclined_plane
from replicate.contact.rig import model_sole_spheres, rig
from replicate.foot import BALL, FLAT, SOFT
from replicate.maps import grid
from replicate.sim.feet import ANKLE_HEIGHT, CONTACT_OFFSET, SPHERE_RADIUS

WALK_FEET = ("ball", "flat", "soft")


@pytest.fixture(scope="module")
def checks():
    """The bench's analytic checks in both engines, once per module (its tests are one xdist
    group, so that one worker runs them)."""
    return analytic_checks()


@pytest.mark.xdist_group("analytic_checks")
def test_mujoco_passes_every_analytic_check(checks):
    """Coulomb on a plane (8 directions) and on a 10 deg incline (up and down) for the walk's
    three feet and the cost model's three soles, and the flat soles' tipping, in MuJoCo."""
    mujoco = checks[checks.engine == "mujoco"]
    assert len(mujoco) == 6 * (8 + 2) + 2 * 4
    failed = mujoco[~mujoco.passes]
    assert failed.empty, failed.to_string()


@pytest.mark.xdist_group("analytic_checks")
def test_pybullet_passes_every_analytic_check_of_the_walk_feet(checks):
    walk = checks[(checks.engine == "pybullet") & checks.foot.isin(WALK_FEET)]
    assert len(walk) == 3 * (8 + 2) + 4
    failed = walk[~walk.passes]
    assert failed.empty, failed.to_string()


@pytest.mark.xdist_group("analytic_checks")
def test_the_engines_agree_on_the_walk_feet(checks):
    agreement = engine_agreement(checks)
    walk = agreement[agreement.foot.isin(WALK_FEET)]
    assert walk.agrees.all(), walk[~walk.agrees].to_string()


@pytest.mark.xdist_group("analytic_checks")
def test_the_checks_expect_what_coulomb_and_statics_say(checks):
    incline = checks[(checks.case == "incline") & (checks.foot == "ball")]
    up = incline[incline.direction == "uphill"].expected.iloc[0]
    down = incline[incline.direction == "downhill"].expected.iloc[0]
    assert up == pytest.approx(math.tan(math.atan(0.8) + math.radians(10)))
    assert down == pytest.approx(math.tan(math.atan(0.8) - math.radians(10)))
    tip = checks[(checks.case == "tip") & (checks.foot == "model(0,0)")]
    assert set(tip.expected.round(6)) == {round(150 * 0.159 / 2, 6), round(150 * 0.056 / 2, 6)}


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_halving_the_ramp_changes_the_result_by_under_two_percent(engine):
    incline = inclined_plane(10.0)
    kwargs = {"engine": engine, "directions": (180.0,)}
    fast = grip_margin(incline, (20, 20), "flat", ramp=RAMP, **kwargs)
    slow = grip_margin(incline, (20, 20), "flat", ramp=RAMP.halved(), **kwargs)
    assert slow.slide_ratio == pytest.approx(fast.slide_ratio, rel=0.02)
    assert slow.tip_moment_nm == pytest.approx(fast.tip_moment_nm, rel=0.02)


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_a_ball_in_a_hollow_holds_more_than_on_a_plane(engine):
    """A 20 deg conical hollow under the ball: pushed out, it must climb the wall,
    tan(atan mu + 20 deg) = 1.54 times the load, against 0.8 on the plane (measured: 1.26-1.68
    over the 8 directions in PyBullet, 1.37-1.54 in MuJoCo)."""
    x, y = grid((40, 40))
    centre = footprint_centre((20, 20), (40, 40), 0.02, BALL)
    hollow = np.tan(math.radians(20.0)) * np.hypot(x - centre[0], y - centre[1])
    plane = grip_margin(np.zeros((40, 40)), (20, 20), "ball", engine=engine, tip=False)
    held = grip_margin(hollow, (20, 20), "ball", engine=engine, tip=False)
    assert held.slide_ratio > 1.3 * plane.slide_ratio


def test_the_ball_passes_no_moment():
    result = grip_margin(np.zeros((40, 40)), (20, 20), "ball", directions=(0.0,))
    assert result.tip_moment_nm == 0.0 and result.tip_axis == POINT_CONTACT


def test_a_model_sole_is_the_cost_models_surface():
    for shape in (BALL, FLAT, SOFT):
        centres = model_sole_spheres(shape)
        bottom = -(ANKLE_HEIGHT + CONTACT_OFFSET)
        assert (centres[:, 2] - SPHERE_RADIUS).min() == pytest.approx(bottom, abs=1e-4)
        # every sphere is tangent to h = C_p x^2 + C_r y^2 (shifted to the bottom)
        x, y = np.meshgrid(
            np.linspace(-0.2, 0.2, 801), np.linspace(-0.05, 0.05, 201), indexing="ij"
        )
        middle = centres[len(centres) // 2]  # the sphere at the footprint's centre
        assert middle[:2] == pytest.approx((0.0, 0.0))
        h = shape.sole_height(x, y) + middle[2] - SPHERE_RADIUS
        surface = np.stack([x, y, h], axis=-1).reshape(-1, 3)
        for centre in centres[::5]:
            distance = np.linalg.norm(surface - centre, axis=1)
            assert distance.min() == pytest.approx(SPHERE_RADIUS, abs=5e-4)
            touch = surface[np.argmin(distance)]  # where it is tangent: on the footprint
            assert abs(touch[0]) <= shape.length / 2 + 1e-3
            assert abs(touch[1]) <= shape.width / 2 + 1e-3


def test_the_rigs_differ_only_in_their_hinges():
    slide, tip = rig("flat", "slide"), rig("flat", "tip")
    assert "RIG_PITCH" in tip.urdf and 'name="RIG_PITCH" type="revolute"' in tip.urdf
    assert 'name="RIG_PITCH" type="fixed"' in slide.urdf
    assert set(slide.springs) == {"LF_ANKLE_PITCH", "LF_ANKLE_ROLL"} and tip.springs == {}
    assert set(rig("soft", "tip").springs) == {"LF_TOE_L", "LF_TOE_R", "LF_HEEL_L", "LF_HEEL_R"}


def test_the_footprint_centre_is_the_cost_models():
    # 8 cells along x: the centre falls half a cell before the candidate cell
    assert footprint_centre((20, 20), (40, 40), 0.02, FLAT) == pytest.approx((0.0, 0.01))


def test_bad_input_names_the_problem():
    plane = np.zeros((40, 40))
    bad = plane.copy()
    bad[3, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        grip_margin(bad, (20, 20), "ball")
    with pytest.raises(ValueError, match="outside"):
        grip_margin(plane, (40, 2), "ball")
    with pytest.raises(ValueError, match="engine"):
        grip_margin(plane, (20, 20), "ball", engine="ode")
    with pytest.raises(ValueError, match="mu"):
        grip_margin(plane, (20, 20), "ball", mu=0.0)
    with pytest.raises(ValueError, match="foot"):
        grip_margin(plane, (20, 20), "hoof")
    with pytest.raises(ValueError, match="2-D"):
        grip_margin(np.zeros(40), (20, 20), "ball")


def test_grip_margins_of_many_cells_are_grip_margin_of_each_in_any_worker_count():
    patch = np.full((40, 40), -0.5)
    cells = [(20, 20), (18, 22)]
    one = [grip_margin(patch, c, "flat", directions=(0.0,), tip=False) for c in cells]
    pooled = grip_margins(patch, cells, "flat", workers=2, directions=(0.0,), tip=False)
    assert [repr(r) for r in pooled] == [repr(r) for r in one]  # NaN tip: compared as text
    with pytest.raises(ValueError, match="outside"):
        grip_margins(patch, [(20, 20), (40, 3)], "flat")
