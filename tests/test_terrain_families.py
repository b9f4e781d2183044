"""The wider terrain families of issue 38: the paper's world map unchanged, the new tiles shaped
as documented, and a wide dataset labelled and classed on another dataset's scale."""

from __future__ import annotations

import numpy as np
import pytest

from replicate.dataset import DatasetConfig, synthesize
from replicate.labels import LabelSpec
from replicate.rebalance import CLASSES_FILE, adopt_classes, read_classes
from replicate.shards import Dataset
from replicate.terrain import TERRAIN_FAMILIES, TILE_KINDS, WIDE_TILE_KINDS, world_map


def test_the_paper_families_keep_their_world_and_their_key():
    a, kinds_a = world_map(np.random.default_rng(3), 300)
    b, kinds_b = world_map(np.random.default_rng(3), 300, kinds=TILE_KINDS)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(kinds_a, kinds_b)
    config = DatasetConfig.from_profile("default")
    assert "terrain_families" not in config.as_dict()  # older datasets keep their keys
    wide = DatasetConfig.from_profile("default", terrain_families="wide")
    assert wide.key != config.key and wide.as_dict()["terrain_families"] == "wide"
    assert TERRAIN_FAMILIES["wide"][: len(TILE_KINDS)] == TILE_KINDS
    with pytest.raises(ValueError, match="terrain_families"):
        DatasetConfig.from_profile("default", terrain_families="mars")
    with pytest.raises(ValueError, match="unknown tile kind"):
        world_map(np.random.default_rng(0), 300, kinds=("flat", "lava"))


def test_the_wide_tiles_hold_their_documented_features():
    heights, kinds = world_map(np.random.default_rng(1), 1100, kinds=WIDE_TILE_KINDS)
    assert set(np.unique(kinds)) == set(range(len(WIDE_TILE_KINDS)))  # every kind appears

    def tiles(name):
        k = WIDE_TILE_KINDS.index(name)
        where = zip(*np.where(kinds == k), strict=True)
        return [heights[a * 100 : a * 100 + 100, b * 100 : b * 100 + 100] for a, b in where]

    for tile in tiles("mixed"):  # small features both ways, within their bounds (+1 mm noise)
        assert tile.max() <= 0.08 + 0.005 and tile.min() >= -0.07 - 0.005
        assert (tile > 0.01).mean() > 0.02 and (tile < -0.01).mean() > 0.02
    for tile in tiles("low_steps"):  # terraces 1-5 cm apart along one axis
        rows = np.median(tile, axis=1), np.median(tile, axis=0)
        steps = [np.abs(np.diff(r)) for r in rows]
        jumps = max(steps, key=lambda s: (s > 0.008).sum())
        big = jumps[jumps > 0.008]
        assert big.size >= 1 and big.max() <= 0.05 + 0.005


def test_a_wide_dataset_adopts_the_label_spec_and_classes(small_dataset, tmp_path):
    source = Dataset(small_dataset)
    config = DatasetConfig.from_profile(
        "smoke",
        dataset_patches=3,
        unseen_patches=0,
        shard_patches=3,
        calibration_patches=6,
        terrain_families="wide",
    )
    out = synthesize(config, tmp_path / "wide", progress=False, spec=source.label_spec)
    wide = Dataset(out)
    assert wide.label_spec.as_dict() == source.label_spec.as_dict()
    adopt_classes(out, small_dataset)
    table, weights = read_classes(out, wide.metadata["config_key"])
    source_table, source_weights = read_classes(small_dataset, source.metadata["config_key"])
    assert table.as_dict() == source_table.as_dict()
    np.testing.assert_array_equal(weights, source_weights)
    with pytest.raises(ValueError, match="another label spec"):
        other = source.label_spec.as_dict() | {"cost_range": [0.0, 123.0]}
        synthesize(config, out, progress=False, spec=LabelSpec.from_dict(other))
    assert (out / CLASSES_FILE).is_file()
