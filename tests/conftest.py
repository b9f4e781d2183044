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


def training_batch(dataset_dir: Path, rows: int):
    """The first ``rows`` training rows of a dataset as tensors, with its class weights and table.

    Returns ``(x, f, y, weights, table)``.
    """
    import torch

    from replicate.rebalance import ClassTable
    from replicate.shards import Dataset
    from replicate.storage import read_json
    from replicate.train import Batches

    classes = read_json(dataset_dir / "classes.json")
    table = ClassTable.from_dict(classes)
    batches = Batches(Dataset(dataset_dir), "train", table)
    x, f, y = batches.batch(batches.rows[:rows], torch.device("cpu"))
    return x, f, y, torch.tensor(classes["weights"], dtype=torch.float32), table
