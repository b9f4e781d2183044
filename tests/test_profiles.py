"""Profiles: one frozen dataclass, overrides checked, unknown keys rejected."""

from __future__ import annotations

import dataclasses

import pytest

from replicate.profiles import DEFAULT, PROFILES, get_profile, profile_fields


def test_profiles_exist_and_are_frozen():
    assert set(PROFILES) == {"smoke", "default", "paper", "study", "grip"}
    assert get_profile("default") == DEFAULT
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT.seed = 3  # type: ignore[misc]


def test_smoke_and_paper_differ_from_default_only_where_they_must():
    for name in ("smoke", "paper"):
        changed = {f for f in profile_fields() if getattr(PROFILES[name], f) != getattr(DEFAULT, f)}
        assert "name" in changed
        # Map geometry is the paper's in every profile: a smaller run is smaller, not different.
        assert not changed & {"resolution", "patch_cells", "smoothing_cells"}


def test_the_study_is_the_default_platform_at_six_alpha_d_and_twenty_seeds():
    """Issue 26's 780 walks: the default's network and everything else, only the platform's
    seeds and the alpha_d values differ; the committed network (adopted from `default`) was
    trained with the profile's own training settings (its distance term among them)."""
    import torch

    from replicate.paths import project_root
    from replicate.study import study_conditions

    study = PROFILES["study"]
    changed = {f for f in profile_fields() if getattr(study, f) != getattr(DEFAULT, f)}
    assert changed == {
        "name",
        "platform_seeds",
        "platform_alpha_d_sweep",
        "platform_sweep_seeds",
        "platform_network",
    }
    network = project_root() / "figures" / "study" / "network" / "best.pt"
    if network.is_file():
        trained = torch.load(network, map_location="cpu", weights_only=False)["train_config"]
        assert trained["distance_loss"] == study.distance_loss == 0.05
    runs = study_conditions(study)
    assert len(runs) == 780 and len({r.stem for r in runs}) == 780
    alpha = {r.alpha_d or study.platform_alpha_d for r in runs if r.planner != "baseline"}
    assert alpha == {5.0, 10.0, 20.0, 35.0, 70.0, 140.0}
    assert sum(r.planner == "baseline" for r in runs) == 60


def test_overrides_are_typed_and_unknown_keys_rejected():
    p = get_profile("smoke", seed=7, resolution=None, alpha_d_terrain=1)
    assert (p.name, p.seed, p.resolution, p.alpha_d_terrain) == ("smoke", 7, 0.02, 1.0)
    assert isinstance(p.alpha_d_terrain, float)
    with pytest.raises(ValueError, match="unknown profile field"):
        get_profile("default", sed=1)
    with pytest.raises(ValueError, match="expects int"):
        get_profile("default", seed=1.5)
    with pytest.raises(ValueError, match="expects int"):
        get_profile("default", seed=True)
    with pytest.raises(ValueError, match="unknown profile 'huge'"):
        get_profile("huge")
    with pytest.raises(ValueError, match="name"):
        get_profile("default", name="paper")


def test_the_grip_study_is_the_default_platform_at_three_frictions_with_flat_ground_controls():
    """Issue 41's 540 platform walks (mu 0.3, 0.4, 0.8 x 3 feet x 3 planners x 20 seeds at
    alpha_d 35) and 45 flat-ground baseline controls (3 mu x 3 feet x 5 seeds); every walk's
    configuration carries its mu and terrain, and the key covers the friction."""
    from replicate.sim.experiment import run_key
    from replicate.study import study_conditions

    grip = PROFILES["grip"]
    changed = {f for f in profile_fields() if getattr(grip, f) != getattr(DEFAULT, f)}
    assert changed == {
        "name",
        "platform_seeds",
        "platform_alpha_d_sweep",
        "platform_friction_sweep",
        "platform_ground_seeds",
        "platform_network",
        "grip_cells",
        "grip_patches",
    }
    assert (grip.grip_cells, grip.grip_frictions, grip.grip_engines) == (
        300,
        "0.8,0.4",
        "pybullet,mujoco",
    )
    runs = study_conditions(grip)
    assert len(runs) == 585 and len({r.stem for r in runs}) == 585
    assert {r.alpha_d for r in runs} == {None}
    platform = [r for r in runs if r.terrain == "platform"]
    ground = [r for r in runs if r.terrain == "flat"]
    assert len(platform) == 540 and len(ground) == 45
    assert {r.planner for r in ground} == {"baseline"}
    mus = {r.friction or grip.platform_friction for r in platform}
    assert mus == {0.3, 0.4, 0.8}
    for mu in mus:
        arm = [r for r in platform if (r.friction or grip.platform_friction) == mu]
        assert len(arm) == 180
        assert sum(r.terrain == "flat" and (r.friction or 0.8) == mu for r in ground) == 15
    low = next(r for r in ground if r.friction == 0.3)
    assert low.stem.endswith("_mu0.3_flat")
    config, key = run_key(grip, low, None)
    assert (config.terrain, config.friction, config.planner) == ("flat", 0.3, "baseline")
    twin = type(low)(low.foot, low.planner, low.seed, friction=0.4, terrain="flat")
    assert run_key(grip, twin, None)[1] != key
    # the default profile has no friction study: notebook 06's conditions are unchanged
    assert len(study_conditions(DEFAULT)) == len(study_conditions(dataclasses.replace(DEFAULT)))
    assert all(r.friction is None and r.terrain == "platform" for r in study_conditions(DEFAULT))
