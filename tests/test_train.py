"""Training: the loss, a tiny overfit, checkpoints (round trip, resume, corruption)."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import torch
from conftest import tiny_training, training_batch

from replicate.checkpoint import CheckpointError, load_checkpoint, model_from_checkpoint
from replicate.foot import training_feet
from replicate.model import FootholdNet
from replicate.planner import OraclePlanner
from replicate.shards import Dataset
from replicate.train import (
    PatchBatches,
    TrainConfig,
    class_weights_for,
    learning_rate_factor,
    random_batches,
    recalibrate_batchnorm,
    stop_reason,
    train,
    weighted_loss,
)

TINY = tiny_training()


def test_weighted_loss_is_eq11_with_the_ordinal_factor():
    logits = torch.tensor([[[[2.0]], [[0.0]], [[-1.0]]]])  # (1, 3, 1, 1): argmax 0
    target = torch.tensor([[[2]]])
    weights = torch.tensor([1.0, 2.0, 3.0])
    nll = -torch.log_softmax(logits, 1)[0, 2, 0, 0]
    assert torch.isclose(weighted_loss(logits, target, weights, ordinal=False), nll)
    # One pixel: the weights cancel in eq. 11's normalisation, the ordinal factor too.
    assert torch.isclose(weighted_loss(logits, target, weights, ordinal=True), nll)
    two = torch.tensor([[[[2.0, 0.0]], [[0.0, 3.0]], [[-1.0, 0.0]]]])  # (1, 3, 1, 2)
    y = torch.tensor([[[2, 1]]])
    lp = torch.log_softmax(two, 1)
    w = torch.tensor([3.0 * (2 + 1), 2.0 * (0 + 1)])  # class weight x (|argmax - y| + 1)
    expected = -(w[0] * lp[0, 2, 0, 0] + w[1] * lp[0, 1, 0, 1]) / w.sum()
    assert torch.isclose(weighted_loss(two, y, weights, ordinal=True), expected)


def test_stop_reason_is_steps_then_patience_then_time():
    config = TrainConfig(train_steps=10, early_stopping_patience=3, train_minutes=1.0)
    assert stop_reason(0, stale=0, elapsed_s=10.0, config=config) is None
    assert stop_reason(9, stale=0, elapsed_s=10.0, config=config) == "steps"
    assert stop_reason(4, stale=2, elapsed_s=10.0, config=config) is None
    assert stop_reason(4, stale=3, elapsed_s=10.0, config=config) == "early stopping"
    assert stop_reason(4, stale=0, elapsed_s=59.9, config=config) is None
    assert stop_reason(4, stale=0, elapsed_s=60.0, config=config) == "time budget"
    unlimited = replace(config, train_minutes=0.0, early_stopping_patience=0)
    assert stop_reason(4, stale=99, elapsed_s=1e9, config=unlimited) is None


def test_learning_rate_warms_up_then_anneals_to_zero_at_the_budget():
    config = TrainConfig(train_steps=1000, warmup_steps=100)
    factors = np.array([learning_rate_factor(s, config) for s in range(1000)])
    assert factors[0] == pytest.approx(1 / 101) and factors[99] == pytest.approx(100 / 101)
    assert factors[100] == pytest.approx(1.0) and np.all(np.diff(factors[100:]) <= 0)
    assert factors[-1] < 1e-4  # every run ends annealed
    assert learning_rate_factor(500, replace(config, lr_schedule="constant")) == 1.0


def test_train_config_takes_the_profiles_fields():
    from replicate.profiles import get_profile

    profile = get_profile("smoke")
    config = TrainConfig.from_profile(profile)
    assert config.train_steps == profile.train_steps
    assert config.early_stopping_patience == profile.early_stopping_patience
    assert config.patches_per_batch == profile.patches_per_batch
    assert config.dropout == profile.dropout


def test_the_grouped_forward_is_the_per_row_forward(small_dataset):
    """Running the encoder once per patch is the same function as running it per row."""
    x, f, _, _, table = training_batch(small_dataset, 3)  # 3 patches, all their feet
    torch.manual_seed(0)
    model = FootholdNet(num_classes=table.n_classes).eval()
    with torch.no_grad():
        grouped = model.forward_grouped(x, f)
        rows = model(x.repeat_interleave(f.shape[1], dim=0), f.reshape(-1, 2))
    torch.testing.assert_close(grouped, rows, atol=1e-5, rtol=1e-5)
    with torch.no_grad():
        channels_last = model.to(memory_format=torch.channels_last).forward_grouped(
            x.contiguous(memory_format=torch.channels_last), f
        )
    torch.testing.assert_close(channels_last, rows, atol=1e-4, rtol=1e-4)


def test_bf16_autocast_loss_matches_float32(small_dataset):
    x, f, y, weights, table = training_batch(small_dataset, 3)
    torch.manual_seed(0)
    model = FootholdNet(num_classes=table.n_classes).eval()
    with torch.no_grad():
        full = weighted_loss(model.forward_grouped(x, f), y, weights)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            half = weighted_loss(model.forward_grouped(x, f), y, weights)
    assert float(half) == pytest.approx(float(full), rel=0.03)


def test_the_distance_term_is_the_expected_squared_class_distance():
    logits = torch.tensor([[[[0.0]], [[1.0]], [[2.0]]]])  # (1, 3, 1, 1)
    target = torch.tensor([[[0]]])
    weights = torch.ones(3)
    p = torch.softmax(logits, 1)[0, :, 0, 0]
    expected = float(p[1] * 1 + p[2] * 4)
    plain = float(weighted_loss(logits, target, weights, ordinal=False))
    both = float(weighted_loss(logits, target, weights, ordinal=False, distance=0.5))
    assert both - plain == pytest.approx(0.5 * expected)


def test_a_tiny_overfit_halves_the_loss(small_dataset):
    x, f, y, weights, table = training_batch(small_dataset, 2)
    torch.manual_seed(0)
    model = FootholdNet(num_classes=table.n_classes, dropout=0.0)
    optimiser = torch.optim.AdamW(model.parameters(), lr=2e-3)
    losses = []
    for _ in range(80):
        optimiser.zero_grad()
        loss = weighted_loss(model.forward_grouped(x, f), y, weights)
        loss.backward()
        optimiser.step()
        losses.append(float(loss.detach()))
    assert min(losses[-5:]) < 0.5 * losses[0]


def test_checkpoint_round_trip_and_resume_equal_an_uninterrupted_run(small_dataset, tmp_path):
    straight = train(small_dataset, tmp_path / "a", TINY, device="cpu", progress=False)
    train(small_dataset, tmp_path / "b", TINY, device="cpu", progress=False, stop_after_steps=2)
    first = load_checkpoint(tmp_path / "b" / "last.pt")
    assert first["step"] == 1 and not first["finished"]
    train(small_dataset, tmp_path / "b", TINY, device="cpu", progress=False, resume=True)
    a = load_checkpoint(tmp_path / "a" / "last.pt")
    b = load_checkpoint(tmp_path / "b" / "last.pt")
    assert a["step"] == b["step"] == 3 and a["stop_reason"] == "steps"
    for key, value in a["model_state"].items():
        assert torch.equal(value, b["model_state"][key]), key
    assert [h["val_loss"] for h in a["history"]] == [h["val_loss"] for h in b["history"]]
    # Round trip: the loaded network is the saved one, bit for bit.
    model = model_from_checkpoint(load_checkpoint(straight))
    saved = load_checkpoint(straight)["model_state"]
    for key, value in model.state_dict().items():
        assert torch.equal(value, saved[key])
    ckpt = load_checkpoint(straight)
    assert ckpt["class_table"]["upper"][-1] == 255
    assert ckpt["label_spec"] == Dataset(small_dataset).metadata["label_spec"]
    # The oracle of a checkpoint is exactly what the network learnt: it reproduces the labels.
    oracle = OraclePlanner.from_checkpoint(straight)
    data = Dataset(small_dataset)
    for row, foot in enumerate(training_feet()):
        elevation, cp_cr, label = data[row]
        assert tuple(cp_cr) == pytest.approx((foot.cp, foot.cr))
        levels = oracle.level_map(elevation.astype(np.float32), foot)
        expected = np.where(np.isfinite(levels), np.rint(levels), 255)
        np.testing.assert_array_equal(expected, label)
    assert (tmp_path / "a" / "history.csv").read_text().startswith("step,epoch,train_loss")
    # Another config never resumes a run silently.
    with pytest.raises(ValueError, match="another dataset or config"):
        train(
            small_dataset,
            tmp_path / "a",
            replace(TINY, learning_rate=1e-2),
            device="cpu",
            progress=False,
        )


class _Foreign:
    def __reduce__(self):
        return (print, ("this would run on load",))


def test_corrupt_or_foreign_checkpoints_give_a_clear_error(small_dataset, tmp_path):
    good = train(
        small_dataset, tmp_path / "m", replace(TINY, train_steps=2), device="cpu", progress=False
    )
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="truncated or foreign"):
        load_checkpoint(truncated)
    foreign = tmp_path / "foreign.pt"
    with open(foreign, "wb") as fh:
        pickle.dump(_Foreign(), fh, protocol=2)  # torch.save's protocol: no warning
    with pytest.raises(CheckpointError):
        load_checkpoint(foreign)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not a"):
        load_checkpoint(other)
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")
    assert np.isfinite(load_checkpoint(good)["best"]["val_loss"])


def test_torchrun_data_parallel_trains_in_step_on_two_processes(small_dataset, tmp_path):
    """Under torchrun (gloo on the CPU) both processes end with the same weights, rank 0 writes
    the checkpoints, and the run is the configured number of steps."""
    script = tmp_path / "ddp.py"
    script.write_text(
        "import hashlib, os, sys, torch\n"
        "from replicate.checkpoint import load_checkpoint\n"
        "from replicate.train import TrainConfig, train\n"
        "cfg = TrainConfig(\n"
        "    train_steps=2, patches_per_batch=1, feet_per_patch=3, warmup_steps=0,\n"
        "    validation_every=1, validation_patches=1, channels_last=False\n"
        ")\n"
        "best = train(sys.argv[1], sys.argv[2], cfg, device='cpu', progress=False)\n"
        "state = load_checkpoint(os.path.join(sys.argv[2], 'last.pt'))['model_state']\n"
        "digest = hashlib.sha256(b''.join(v.numpy().tobytes() for v in state.values()))\n"
        "open(os.path.join(sys.argv[2], 'rank' + os.environ['RANK']), 'w')"
        ".write(digest.hexdigest())\n"
    )
    out = tmp_path / "model"
    torchrun = [sys.executable, "-m", "torch.distributed.run", "--standalone"]
    done = subprocess.run(
        [*torchrun, "--nproc_per_node=2", str(script), str(small_dataset), str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert (out / "rank0").read_text() == (out / "rank1").read_text()
    state = load_checkpoint(out / "last.pt")
    assert state["step"] == 1 and state["finished"]
    assert len((out / "history.csv").read_text().splitlines()) == 3


def test_best_checkpoint_has_the_lowest_validation_rmse(small_dataset, tmp_path):
    """best.pt is the validation with the lowest eq. 13 RMSE, recomputed here from its network's
    predictions on the same validation patches with NumPy."""
    from replicate.evaluate import predict_grouped
    from replicate.rebalance import read_classes

    config = replace(TINY, train_steps=8, validation_every=2, learning_rate=5e-3)
    best = load_checkpoint(train(small_dataset, tmp_path, config, device="cpu", progress=False))
    history = load_checkpoint(tmp_path / "last.pt")["history"]
    rmse = [h["val_rmse"] for h in history]
    assert best["best"]["val_rmse"] == min(rmse)
    assert best["best"]["step"] + 1 == history[int(np.argmin(rmse))]["step"]
    data = Dataset(small_dataset)
    table, _ = read_classes(small_dataset, data.metadata["config_key"])
    val = PatchBatches(data, "val", table)
    ids = np.sort(np.random.default_rng([config.seed, 7]).permutation(len(val)))
    ids = ids[: config.validation_patches]
    inputs, feet, labels = data.gather(val.groups[ids].ravel())
    pred = predict_grouped(
        model_from_checkpoint(best), inputs[:: val.feet], feet[: val.feet]
    )  # (F, P, 40, 40)
    true = table.to_classes(labels).reshape(len(ids), val.feet, *labels.shape[1:])
    err = pred.astype(np.float64) - np.swapaxes(true, 0, 1)
    assert np.sqrt(np.mean(err**2)) == pytest.approx(best["best"]["val_rmse"], rel=1e-9)


def test_equal_class_weighting_replaces_eq12_by_ones():
    eq12 = np.array([7.8, 8.1, 2.2])
    np.testing.assert_array_equal(class_weights_for(TrainConfig(), eq12), eq12)
    equal = class_weights_for(TrainConfig(class_weighting="equal"), eq12)
    np.testing.assert_array_equal(equal, np.ones(3))
    with pytest.raises(ValueError, match="class_weighting"):
        TrainConfig(class_weighting="inverse")


def test_batchnorm_recalibration_gives_the_population_statistics(small_dataset):
    """After recalibration the shape encoder's BatchNorm holds the mean over every pass of the
    batch mean and unbiased variance of its input ``w c + b`` (C_p and C_r, 5 x 5 each), as
    computed here with NumPy; the momentum is restored and the model left in eval mode."""
    from replicate.rebalance import read_classes

    data = Dataset(small_dataset)
    table, _ = read_classes(small_dataset, data.metadata["config_key"])
    config = replace(TINY, patches_per_batch=3, feet_per_patch=2)
    batches = list(random_batches(PatchBatches(data, "train", table), 4, config, "cpu", seed=1))
    assert all(f.shape == (3, 2, 2) for _, f in batches)
    torch.manual_seed(0)
    model = FootholdNet(num_classes=table.n_classes)
    recalibrate_batchnorm(model, batches)
    w = model.shape.conv.weight.detach().numpy().reshape(5, 5)
    b = float(model.shape.conv.bias.detach())
    means, variances = [], []
    for _, f in batches:
        for k in range(2):  # C_p, then C_r: the shared module's two calls
            z = f.reshape(-1, 2)[:, k].numpy()[:, None, None] * w + b  # (B, 5, 5)
            means.append(z.mean()), variances.append(z.var(ddof=1))
    bn = model.shape.bn
    assert float(bn.running_mean) == pytest.approx(np.mean(means), rel=1e-5)
    assert float(bn.running_var) == pytest.approx(np.mean(variances), rel=1e-4)
    assert bn.momentum == pytest.approx(0.3) and not model.training
    with pytest.raises(ValueError, match="at least one batch"):
        recalibrate_batchnorm(model, [])
