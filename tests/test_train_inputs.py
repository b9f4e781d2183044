"""What training and loading read is checked: damaged shards, non-finite data or losses, and
damaged or mismatched checkpoints raise errors that name the file and the fix (reliability)."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import tiny_training

from replicate.checkpoint import (
    CheckpointError,
    load_checkpoint,
    model_from_checkpoint,
    save_checkpoint,
)
from replicate.shards import CorruptShard, Dataset, write_shard
from replicate.train import train

TINY = tiny_training(train_steps=2, warmup_steps=0)


@pytest.fixture
def dataset(small_dataset, tmp_path) -> Path:
    """A private copy of the small dataset, free to damage."""
    return Path(shutil.copytree(small_dataset, tmp_path / "dataset"))


def _first_shard(dataset: Path) -> Path:
    return sorted((dataset / "shards").iterdir())[0]


def test_a_flipped_bit_in_a_shard_stops_training_before_it_starts(dataset, tmp_path):
    path = _first_shard(dataset) / "labels.npy"
    raw = bytearray(path.read_bytes())
    raw[-10] ^= 0x01
    path.write_bytes(bytes(raw))
    with pytest.raises(CorruptShard, match=r"does not match its SHA-256.*--rebuild train_00000"):
        train(dataset, tmp_path / "model", TINY, device="cpu", progress=False)
    assert not (tmp_path / "model" / "best.pt").exists()


def test_nan_heights_are_rejected_with_the_shard_named(dataset, tmp_path):
    shard = _first_shard(dataset)
    arrays = {k: np.load(shard / f"{k}.npy") for k in ("inputs", "feet", "labels", "patch_id")}
    arrays["split"] = np.load(shard / "split.npy")
    arrays["inputs"][3, 5, 5] = np.nan
    digest = write_shard(shard.parent, shard.name, arrays)  # a consistent shard, with a NaN
    meta = json.loads((dataset / "metadata.json").read_text())
    meta["shards"][shard.name] = digest
    (dataset / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(CorruptShard, match=rf"shard {shard.name}: 1 rows hold non-finite"):
        train(dataset, tmp_path / "model", TINY, device="cpu", progress=False)


def test_truncated_or_unrecorded_shards_are_named(dataset):
    shard = _first_shard(dataset)
    (shard / "inputs.npy").write_bytes((shard / "inputs.npy").read_bytes()[:200])
    with pytest.raises(CorruptShard, match=rf"shard {shard.name}: inputs.npy cannot be read"):
        Dataset(dataset)
    (shard / "sha256.json").unlink()
    with pytest.raises(CorruptShard, match=r"sha256.json is missing or invalid.*--rebuild"):
        from replicate.dataset import DatasetConfig, synthesize

        meta = json.loads((dataset / "metadata.json").read_text())
        synthesize(DatasetConfig.from_metadata(meta), dataset, progress=False)


def test_a_wrong_checksum_in_the_metadata_blames_the_metadata_not_the_shard(dataset):
    meta = json.loads((dataset / "metadata.json").read_text())
    name = sorted(meta["shards"])[0]
    meta["shards"][name] = "0" * 64
    (dataset / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(CorruptShard, match=r"metadata.json is damaged, not the shard"):
        Dataset(dataset, verify=True)


def test_non_finite_losses_stop_training_with_epoch_and_step(dataset, tmp_path):
    config = replace(TINY, learning_rate=1e30, weight_decay=0.0)
    with pytest.raises(FloatingPointError, match=r"at step \d+ \(epoch 1\)"):
        train(dataset, tmp_path / "model", config, device="cpu", progress=False)
    assert not (tmp_path / "model" / "best.pt").exists()


@pytest.fixture(scope="module")
def checkpoint(small_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ckpt")
    return train(small_dataset, out, TINY, device="cpu", progress=False)


def test_checkpoints_record_the_trained_height_range(checkpoint, small_dataset):
    low, high = load_checkpoint(checkpoint)["height_range"]
    assert low < high < 0.0  # heights relative to the hip, which is above the ground
    assert (low, high) == Dataset(small_dataset).check_inputs("train")


def test_a_byte_flipped_in_a_checkpoints_weights_is_detected(checkpoint, tmp_path):
    raw = bytearray(checkpoint.read_bytes())
    payload = load_checkpoint(checkpoint)
    # Flip a byte inside the largest tensor's data (stored uncompressed in the zip).
    tensor = max(payload["model_state"].values(), key=lambda t: t.numel())
    at = bytes(raw).find(tensor.flatten()[100:108].numpy().tobytes())
    assert at > 0
    raw[at + 3] ^= 0x40
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match="do not match their recorded SHA-256"):
        load_checkpoint(damaged)


def test_mismatched_checkpoints_say_what_differs(checkpoint, tmp_path):
    payload = load_checkpoint(checkpoint)
    other = dict(payload, model_config={**payload["model_config"], "num_classes": 5})
    with pytest.raises(CheckpointError, match="another architecture"):
        model_from_checkpoint(other)
    table = payload["class_table"]
    fewer = {k: (v[:3] + v[-1:] if isinstance(v, list) else v) for k, v in table.items()}
    with pytest.raises(CheckpointError, match=r"classes but its class table 4"):
        model_from_checkpoint(dict(payload, class_table=fewer))
    save_checkpoint(tmp_path / "foreign.pt", {"format": "someone.else/1", "x": torch.zeros(1)})
    with pytest.raises(CheckpointError, match=r"found 'someone\.else/1'"):
        load_checkpoint(tmp_path / "foreign.pt")
