"""Profiles: one frozen dataclass, overrides checked, unknown keys rejected."""

from __future__ import annotations

import dataclasses

import pytest

from replicate.profiles import DEFAULT, PROFILES, get_profile, profile_fields


def test_profiles_exist_and_are_frozen():
    assert set(PROFILES) == {"smoke", "default", "paper", "study"}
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
    seeds and the alpha_d values differ, and the distance term, pinned to the one the adopted
    network (committed with the study) was trained with before issue 27 moved default's."""
    from replicate.study import study_conditions

    study = PROFILES["study"]
    changed = {f for f in profile_fields() if getattr(study, f) != getattr(DEFAULT, f)}
    assert changed == {
        "name",
        "platform_seeds",
        "platform_alpha_d_sweep",
        "platform_sweep_seeds",
        "platform_network",
        "distance_loss",
    }
    assert (study.distance_loss, DEFAULT.distance_loss) == (0.01, 0.05)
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
