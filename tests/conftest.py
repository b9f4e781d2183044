"""Shared test fixtures: paths from the repository root, never from the working directory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def client():
    """A PyBullet DIRECT client with gravity and the walk's time step, disconnected after."""
    import pybullet as pb

    from replicate.sim.walk import TIME_STEP

    c = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -9.81, physicsClientId=c)
    pb.setTimeStep(TIME_STEP, physicsClientId=c)
    yield c
    pb.disconnect(c)


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory) -> Path:
    """A tiny synthesized dataset (9 + 3 patches) with its class table, shared by the tests."""
    from replicate.dataset import DatasetConfig, synthesize
    from replicate.rebalance import rebalance_dataset

    config = DatasetConfig.from_profile(
        "smoke", dataset_patches=9, unseen_patches=3, shard_patches=3, calibration_patches=6
    )
    out = synthesize(config, tmp_path_factory.mktemp("ds") / "small", workers=1, progress=False)
    rebalance_dataset(out, n_classes=9)
    return out


def hold_standing(client: int, robot, seconds: float, reset: bool = True) -> None:
    """Hold the SRDF standing pose for ``seconds`` of simulated time (the walk's joint impedance
    with its feed-forward, every leg loaded); ``reset`` first sets the joints to it."""
    import pybullet as pb

    from replicate.kinematics import LEGS, standing_pose
    from replicate.sim.walk_config import CONTROL_EVERY, TIME_STEP

    q = np.array([standing_pose(leg) for leg in LEGS])
    if reset:
        robot.reset_joints(q)
    robot.command(q)
    for k in range(round(seconds / TIME_STEP)):
        if k % CONTROL_EVERY == 0:
            robot.feedforward(robot.base_state(), robot.joint_positions(), np.ones(4))
        robot.apply_torques()
        pb.stepSimulation(physicsClientId=client)


def tiny_training(**overrides):
    """A training config small enough for the small dataset: 2 patches x 4 feet a step,
    validating every 2 steps on 2 patches, float32 NCHW (fast and the same on every CPU)."""
    from replicate.train import TrainConfig

    fields = {
        "train_steps": 4,
        "patches_per_batch": 2,
        "feet_per_patch": 4,
        "warmup_steps": 1,
        "validation_every": 2,
        "validation_patches": 2,
        "channels_last": False,
        "train_bf16": False,
    }
    return TrainConfig(**{**fields, **overrides})


def training_batch(dataset_dir: Path, patches: int):
    """The first ``patches`` training patches of a dataset with all their feet, as grouped
    tensors, with its class weights and table.

    Returns ``(x (P, 1, 40, 40), f (P, F, 2), y (P * F, 40, 40), weights, table)``.
    """
    import torch

    from replicate.rebalance import read_classes
    from replicate.shards import Dataset
    from replicate.train import PatchBatches

    data = Dataset(dataset_dir)
    table, weights = read_classes(dataset_dir, data.metadata["config_key"])
    batches = PatchBatches(data, "train", table)
    x, f, y = batches.batch(np.arange(patches), None, torch.device("cpu"))
    return x, f, y, torch.tensor(weights, dtype=torch.float32), table


def pytest_report_header(config) -> list[str]:
    """The CPU and the SIMD code paths this run takes (docs/reliability.md, "Two CPUs")."""
    from replicate.cpu import dispatch

    d = dispatch()
    return [
        f"cpu: {d['cpu']}; numpy dispatch {d['numpy_dispatch']}, openblas {d['openblas_core']}, "
        f"aten {d['aten_capability']}, avx512 in use: {d['avx512']}"
    ]
