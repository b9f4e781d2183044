"""Shared test fixtures: paths from the repository root, never from the working directory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory) -> Path:
    """A tiny synthesized dataset (9 + 3 patches) with its class table, shared by the tests."""
    from replicate.dataset import DatasetConfig, synthesize
    from replicate.rebalance import class_weights, merge_levels
    from replicate.shards import Dataset
    from replicate.storage import atomic_write_json

    config = DatasetConfig.from_profile(
        "smoke", patches=9, unseen_patches=3, shard_patches=3, calibration_patches=6
    )
    out = synthesize(config, tmp_path_factory.mktemp("ds") / "small", workers=1, progress=False)
    data = Dataset(out)
    levels = data.label_histogram("train")
    table = merge_levels(levels, 9, tuple(data.metadata["cost_range"]))
    atomic_write_json(
        out / "classes.json",
        {
            **table.as_dict(),
            "weights": class_weights(table.class_counts(levels)).tolist(),
            "dataset_config_key": data.metadata["config_key"],
        },
    )
    return out
