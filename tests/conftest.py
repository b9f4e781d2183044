"""Shared test fixtures: paths from the repository root, never from the working directory."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from replicate.environ import ONE_THREAD

ROOT = Path(__file__).resolve().parents[1]

if os.environ.get("PYTEST_XDIST_WORKER"):
    # One PyTorch thread per xdist worker: a worker per core already fills the machine, and
    # OpenMP threads that outnumber the cores spin (a 23 s test took 67 s beside the chain).
    import torch

    torch.set_num_threads(1)

#: The tests that share the smoke chain's one run (:func:`smoke_chain`): one xdist group, so that
#: one worker runs it once.
SMOKE_CHAIN = "smoke_chain"


def _rank(item) -> int:
    group = item.get_closest_marker("xdist_group")
    if group is None:
        return 2
    return 0 if group.args == (SMOKE_CHAIN,) else 1


def pytest_collection_modifyitems(config, items) -> None:
    """The smoke chain's tests first, then the other groups (tests that share an expensive
    fixture): the chain's run is the suite's longest, so under ``-n 2`` the other worker takes
    the rest of the suite beside it. The order is otherwise kept."""
    items.sort(key=_rank)


def copy_project(dest: Path) -> Path:
    """A project root at ``dest`` with the notebooks and the reference files, nothing else."""
    shutil.copytree(ROOT / "notebooks", dest / "notebooks")
    shutil.copytree(ROOT / "reference", dest / "reference")  # notebook 05 reads it
    (dest / "pyproject.toml").write_text("")
    return dest


@dataclass(frozen=True)
class ChainRun:
    """The smoke chain as ``make reproduce PROFILE=smoke`` runs it: its project root, its exit
    status, and its standard output line by line with each line's arrival (``time.monotonic``)."""

    root: Path
    returncode: int
    arrivals: list[tuple[float, str]]
    stderr: str

    @property
    def output(self) -> str:
        return "".join(line for _, line in self.arrivals)

    @property
    def figures(self) -> Path:
        return self.root / "figures" / "smoke"

    def check(self) -> None:
        assert self.returncode == 0, self.output + self.stderr


@pytest.fixture(scope="session")
def smoke_chain(tmp_path_factory) -> ChainRun:
    """Notebooks 01-08 at the smoke profile, once for the session, through the command line as
    `make reproduce` runs them: its output is a pipe (a CI log) read line by line as it comes,
    with progress lines every 0.5 s. The kernels capture their processes' output (the platform
    workers' PyBullet banners), as under `make reproduce`: ipykernel does not when it sees
    pytest's variable, so the run's environment goes without it."""
    if os.environ.get("PYTEST_XDIST_WORKER"):  # the workers' base folders share this run's
        ran = tmp_path_factory.getbasetemp().parent / "smoke_chain.ran"
        try:
            ran.touch(exist_ok=False)
        except FileExistsError:
            pytest.fail(
                "a second xdist worker starts the smoke chain: its tests must be one group "
                "(`--dist loadgroup`, pytest-xdist >= 3.9 under pytest 9)"
            )
    root = copy_project(tmp_path_factory.mktemp("chain"))
    env = {**os.environ, "REPLICATE_ROOT": str(root), "REPLICATE_PROGRESS_INTERVAL": "0.5"}
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # One BLAS / OpenMP thread beside the other workers: notebook 04's 24 steps took 174 s
        # with two spinning threads on a 2-core machine whose other core ran tests, 26 s alone.
        env |= ONE_THREAD
    for name in ("REPLICATE_PROGRESS", "PYTEST_CURRENT_TEST"):
        env.pop(name, None)
    errors_path = root / "stderr.txt"
    with errors_path.open("wb") as errors:
        process = subprocess.Popen(
            [sys.executable, "-m", "replicate.pipeline", "--profile", "smoke"],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=errors,
        )
        assert process.stdout is not None
        arrivals = [(time.monotonic(), raw.decode()) for raw in process.stdout]
        returncode = process.wait(timeout=60)
    return ChainRun(root, returncode, arrivals, errors_path.read_text())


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
