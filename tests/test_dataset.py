"""Dataset synthesis: determinism across workers, resume, corruption, labels, splits, bounds."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from replicate.dataset import DatasetConfig, calibrate, make_world, synthesize
from replicate.foot import training_feet, unseen_feet
from replicate.labels import LabelSpec, quantise
from replicate.shards import SPLITS, CorruptShard, Dataset
from replicate.terrain import TILE_KINDS, WORLD_MAX_HEIGHT, WORLD_MIN_HEIGHT, world_map


@pytest.fixture(scope="module")
def built(small_dataset) -> Path:
    return small_dataset


# The config of conftest's small_dataset: 9 training patches in 3 shards, 3 unseen patches in 1.
SMALL = DatasetConfig.from_profile(
    "smoke", dataset_patches=9, unseen_patches=3, shard_patches=3, calibration_patches=6
)


def _hashes(path: Path) -> dict[str, str]:
    return json.loads((path / "metadata.json").read_text())["shards"]


def test_same_bytes_with_one_and_two_workers(built, tmp_path):
    two = synthesize(SMALL, tmp_path / "two", workers=2, progress=False)
    assert _hashes(built) == _hashes(two)
    assert (built / "metadata.json").read_bytes() == (two / "metadata.json").read_bytes()


def test_metadata_records_config_seeds_versions_calibration_and_counts(built):
    meta = json.loads((built / "metadata.json").read_text())
    assert meta["config"]["dataset_patches"] == 9 and meta["config_key"] == SMALL.key
    assert meta["versions"]["numpy"] and meta["seeds"]["world"] == [SMALL.seed, 0]
    spec = meta["label_spec"]
    assert set(spec["normalisers"]) == {"cx1", "cx2", "cy1", "cy2"}
    assert spec["cost_range"][0] == 0 and spec["cost_range"][1] > 0
    assert (spec["alpha_k"], spec["alpha_e"]) == (SMALL.alpha_k, SMALL.alpha_e)
    assert spec["margin_scale"] == SMALL.margin_scale
    assert meta["counts"]["rows"]["unseen"] == 3 * len(unseen_feet())
    total = sum(meta["counts"]["rows"][s] for s in SPLITS[:3])
    assert total == 9 * len(training_feet())
    assert sorted(meta["shards"]) == SMALL.shards()


def test_shapes_dtypes_and_memory_maps(built):
    data = Dataset(built, verify=True)
    assert len(data) == 9 * 13 + 3 * 12
    x, foot, label = data[0]
    assert x.dtype == np.float16 and x.shape == (40, 40)
    assert foot.dtype == np.float32 and foot.shape == (2,)
    assert label.dtype == np.uint8 and label.shape == (40, 40)
    assert isinstance(next(data.column("inputs")), np.memmap)
    with pytest.raises(IndexError):
        data[len(data)]


def test_splits_are_by_patch_and_the_same_for_every_foot(built):
    data = Dataset(built)
    split = np.concatenate([np.asarray(s) for s in data.column("split")])
    patch = np.concatenate([np.asarray(p) for p in data.column("patch_id")])
    feet = np.concatenate([np.asarray(f) for f in data.column("feet")])
    train = split < 3
    for pid in np.unique(patch[train]):
        rows = train & (patch == pid)
        assert len(np.unique(split[rows])) == 1  # never split by pixel or by foot
        assert rows.sum() == len(training_feet())
    got = {tuple(np.round(f.astype(float), 6)) for f in feet[~train]}
    assert got == {(f.cp, f.cr) for f in unseen_feet()}


def test_labels_equal_the_analytic_cost_of_their_own_input(built):
    data = Dataset(built)
    spec = LabelSpec.from_dict(data.metadata["label_spec"])
    assert spec == data.label_spec
    feet = {(round(f.cp, 6), round(f.cr, 6)): f for f in training_feet() + unseen_feet()}
    for row in (0, 5, 20, len(data) - 1):
        x, foot, label = data[row]
        key = tuple(np.round(foot.astype(float), 6))
        (cost,) = spec.joint_costs(x.astype(np.float32), [feet[key]], SMALL.leg, SMALL.resolution)
        np.testing.assert_array_equal(label, quantise(cost, spec.cost_range))
    assert 0.2 < data.infeasible_fraction() < 0.95


def test_resume_skips_complete_shards_and_rebuilds_an_interrupted_one(built, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(built, copy)
    # An interrupted write leaves a temporary folder and no final shard.
    victim = copy / "shards" / "train_00001"
    shutil.move(victim, copy / "shards" / ".train_00001.tmp-999")
    (copy / "metadata.json").unlink()
    before = {n: (copy / "shards" / n / "labels.npy").stat().st_mtime_ns for n in ("train_00000",)}
    synthesize(SMALL, copy, workers=1, progress=False)
    assert _hashes(copy) == _hashes(built)
    assert not list((copy / "shards").glob(".*tmp*"))
    assert (copy / "shards" / "train_00000" / "labels.npy").stat().st_mtime_ns == before[
        "train_00000"
    ]


def test_a_corrupt_shard_is_named_with_its_rebuild_command(built, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(built, copy)
    labels = copy / "shards" / "train_00002" / "labels.npy"
    raw = bytearray(labels.read_bytes())
    raw[-1] ^= 0xFF
    labels.write_bytes(bytes(raw))
    with pytest.raises(CorruptShard, match="train_00002") as info:
        synthesize(SMALL, copy, workers=1, progress=False)
    assert "--rebuild train_00002" in str(info.value)
    with pytest.raises(CorruptShard, match="train_00002"):
        Dataset(copy, verify=True)
    synthesize(SMALL, copy, workers=1, rebuild=["train_00002"], progress=False)
    assert _hashes(copy) == _hashes(built)


def test_another_config_is_never_mixed_into_an_existing_dataset(built, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(built, copy)
    with pytest.raises(ValueError, match="another config"):
        synthesize(replace(SMALL, seed=7), copy, workers=1, progress=False)


def test_world_map_bounds_and_kinds():
    heights, kinds = world_map(np.random.default_rng(0), 600)
    assert heights.shape == (600, 600) and heights.dtype == np.float32
    assert heights.max() == pytest.approx(WORLD_MAX_HEIGHT, abs=1e-6)
    assert heights.min() == pytest.approx(WORLD_MIN_HEIGHT, abs=1e-6)
    assert set(np.unique(kinds)) == set(range(len(TILE_KINDS)))
    np.testing.assert_array_equal(make_world(SMALL), make_world(SMALL))


def test_calibration_measures_sensible_normalisers():
    cal = calibrate(SMALL)
    n = cal.normalisers
    assert 0 < n.cx1 < 2 and 0 < n.cy1 < 2  # slopes within +-45 deg
    assert 1 < n.cx2 < 20 and 1 < n.cy2 < 30  # curvatures [1/m], not set by block edges
    assert cal.cost_range[1] > 0


def test_quantise_levels():
    cost = np.array([0.0, 0.5, 1.0, 2.0, np.inf, np.nan])
    np.testing.assert_array_equal(quantise(cost, (0.0, 1.0)), [0, 127, 254, 254, 255, 255])
