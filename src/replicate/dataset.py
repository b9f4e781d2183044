"""The simulated training data (paper Sec. IV-B): patches cut from a world map, labelled with
``J_CNN = a_K J_K + a_e J_e`` (eq. 9) for every training foot, quantised to 256 levels.

Pipeline (every step a pure function of :class:`DatasetConfig`):

1. **World map** (:func:`replicate.terrain.world_map`), seeded.
2. **Calibration**: the normalisers ``c_max - c_min`` of eq. 6, measured on the world map as the
   1st-99th percentile range of each fitted coefficient over the cells where the quadratic fits
   (residual ``J_f`` up to its 75th percentile): a raw max - min is set by the few cells astride a
   0.8 m block, whose "curvatures" reach hundreds per metre, and would make the shape terms of
   eq. 6 vanish, so that no foot would differ from another; the quantisation range
   ``[0, J_hi]`` with ``J_hi`` the 99th percentile of feasible ``J_CNN`` over pilot patches.
3. **Samples**: a hip position uniform on the world map (20 cells from its edges), a yaw from
   {0, pi/2, pi, 3 pi/2}, the 40 x 40 patch rotated into the robot frame, a hip height above the
   patch's ground (its median) uniform in the profile's range; heights relative to the hip, stored
   as float16 (labels are computed from the stored float16 heights, so a label is exactly the cost
   of its own input).
4. **Labels**: for each foot, ``level = round(254 * clip(J_CNN / J_hi, 0, 1))``, 255 where
   infeasible (``J_K`` infinite: outside the workspace, collision, missing data).
5. **Splits** 70/15/15 by patch (a seeded permutation of patch ids), the same for every foot. The
   unseen-feet test set labels fresh patches for the 12 feet off the training grid (split 3).

Storage (:mod:`replicate.shards`): ``<out>/shards/<set>_<k>/`` holds ``inputs.npy`` (float16,
N x 40 x 40), ``feet.npy`` (float32, N x 2), ``labels.npy`` (uint8, N x 40 x 40), ``patch_id.npy``
(int32), ``split.npy`` (uint8) and ``sha256.json``, written into a temporary folder and renamed,
so a shard exists whole or not at all. ``<out>/metadata.json`` holds the config, seeds, versions,
calibration, counts and every shard's SHA-256. Shards are computed in spawned worker processes
with one BLAS thread each, so the bytes do not depend on ``workers``.

    python -m replicate.dataset --profile default [--workers 2] [--verify] [--rebuild train_00003]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing
import shutil
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from replicate.cost import (
    COEFFICIENT_NAMES,
    CostNormalisers,
    CostWeights,
    cost_from_fit,
    fit_terrain,
)
from replicate.environ import temporary_environ
from replicate.foot import FLAT, FootShape, training_feet, unseen_feet
from replicate.kinematics.cost import MARGIN_SCALE
from replicate.paths import data_dir
from replicate.profiles import Profile, get_profile
from replicate.shards import (
    INFEASIBLE,
    SPLITS,
    CorruptShard,
    Dataset,
    ShardArrays,
    recorded_digest,
    verify_shard,
    write_shard,
)
from replicate.storage import atomic_write_json, package_versions, read_json
from replicate.terrain import world_map

LEVELS = 255  # feasible levels 0..254; 255 (INFEASIBLE) is the infeasible label
DATASET_VERSION = 1  # bump when the synthesis changes


@dataclass(frozen=True)
class DatasetConfig:
    """Everything that determines a dataset's bytes (units in comments)."""

    profile: str
    seed: int
    resolution: float = 0.02  # [m]
    patch_cells: int = 40  # [cells]
    world_cells: int = 600  # [cells]
    patches: int = 5000  # patches, each labelled for every training foot
    unseen_patches: int = 200  # patches labelled for the unseen feet
    shard_patches: int = 100
    calibration_patches: int = 200
    hip_height_range: tuple[float, float] = (0.42, 0.60)  # [m]
    alpha_k: float = 1.0
    alpha_e: float = 1.0
    leg: str = "LF"
    split_fractions: tuple[float, float, float] = (0.7, 0.15, 0.15)
    normaliser_percentiles: tuple[float, float] = (1.0, 99.0)
    normaliser_fit_quantile: float = 75.0  # [%] cells with J_f up to this percentile set them
    quantisation_percentile: float = 99.0
    margin_scale: float = MARGIN_SCALE  # [m] of J_K = exp(-K_M / margin_scale)
    version: int = field(default=DATASET_VERSION)

    @classmethod
    def from_profile(cls, profile: str | Profile, **overrides: Any) -> DatasetConfig:
        """The dataset of a profile (its name or a :class:`~replicate.profiles.Profile`)."""
        p = get_profile(profile) if isinstance(profile, str) else profile
        config = cls(
            profile=p.name,
            seed=p.seed,
            resolution=p.resolution,
            patch_cells=p.patch_cells,
            world_cells=p.world_cells,
            patches=p.dataset_patches,
            unseen_patches=p.unseen_patches,
            shard_patches=p.shard_patches,
            calibration_patches=p.calibration_patches,
            hip_height_range=(p.hip_height_min, p.hip_height_max),
            alpha_k=p.alpha_k,
            alpha_e=p.alpha_e,
        )
        return replace(config, **overrides)

    @classmethod
    def from_metadata(cls, metadata: dict[str, Any]) -> DatasetConfig:
        """The config recorded in a dataset's ``metadata.json``."""
        fields = {k: tuple(v) if isinstance(v, list) else v for k, v in metadata["config"].items()}
        return cls(**fields)

    def __post_init__(self) -> None:
        if self.patches < 1 or self.shard_patches < 1 or self.unseen_patches < 0:
            raise ValueError("patches and shard_patches must be >= 1, unseen_patches >= 0")
        lo, hi = self.hip_height_range
        if not 0 < lo <= hi:
            raise ValueError(
                f"hip_height_range must be 0 < min <= max, got {self.hip_height_range}"
            )
        if abs(sum(self.split_fractions) - 1.0) > 1e-9:
            raise ValueError(f"split_fractions must sum to 1, got {self.split_fractions}")
        if self.world_cells < 2 * self.patch_cells:
            raise ValueError("the world map must be at least twice the patch size")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def key(self) -> str:
        """A short hash of the config: outputs are keyed by it."""
        text = json.dumps(self.as_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def shards(self) -> list[str]:
        """Names of every shard: ``train_<k>`` then ``unseen_<k>``."""
        n_train = -(-self.patches // self.shard_patches)
        n_unseen = -(-self.unseen_patches // self.shard_patches)
        return [f"train_{k:05d}" for k in range(n_train)] + [
            f"unseen_{k:05d}" for k in range(n_unseen)
        ]


@dataclass(frozen=True)
class Calibration:
    """Measured once per dataset: eq. 6's normalisers and the quantisation range of J_CNN."""

    normalisers: CostNormalisers
    cost_range: tuple[float, float]  # [J_lo, J_hi] mapped to levels 0 and 254

    @classmethod
    def from_metadata(cls, metadata: dict[str, Any]) -> Calibration:
        return _calibration_from_json(metadata)


# ----------------------------------------------------------------------------- sampling
def _rng(config: DatasetConfig, *stream: int) -> np.random.Generator:
    return np.random.default_rng([config.seed, *stream])


def make_world(config: DatasetConfig) -> np.ndarray:
    """The world map of the dataset (heights above the ground) [m]."""
    heights, _ = world_map(_rng(config, 0), config.world_cells, config.resolution)
    return heights


def sample_patches(
    world: np.ndarray, rng: np.random.Generator, count: int, config: DatasetConfig
) -> np.ndarray:
    """``count`` hip-centred patches in the robot frame, heights relative to the hip, float16.

    The patch of a hip at the corner between cells ``(ci - 1, cj - 1)`` and ``(ci, cj)`` covers
    cells ``ci - 20 ... ci + 19``; a yaw of ``k pi / 2`` is ``np.rot90(patch, -k)`` (robot x along
    world direction ``k pi / 2``), exact on this even-sized grid.
    """
    half = config.patch_cells // 2
    cells = world.shape[0]
    out = np.empty((count, config.patch_cells, config.patch_cells), dtype=np.float16)
    ci = rng.integers(half, cells - half + 1, size=count)
    cj = rng.integers(half, cells - half + 1, size=count)
    yaw = rng.integers(0, 4, size=count)
    hip = rng.uniform(*config.hip_height_range, size=count)
    for n in range(count):
        patch = world[ci[n] - half : ci[n] + half, cj[n] - half : cj[n] + half]
        patch = np.rot90(patch, -int(yaw[n]))
        out[n] = patch - (np.median(patch) + hip[n])
    return out


def calibrate(config: DatasetConfig) -> Calibration:
    """Measure the normalisers on the world map and the quantisation range on pilot patches."""
    world = make_world(config)
    fit = fit_terrain(world, FLAT, config.resolution)
    lo_p, hi_p = config.normaliser_percentiles
    # Where the quadratic describes the terrain (J_f up to its 75th percentile): cells astride
    # block and step edges have arbitrarily large "curvatures" that would set the range.
    residual = fit.residual[fit.valid]
    fits = residual <= np.percentile(residual, config.normaliser_fit_quantile)
    coefficients = fit.coefficients[fit.valid][fits]  # (M, 5)
    ranges = {}
    for k, name in enumerate(COEFFICIENT_NAMES):
        if name == "c0":
            continue
        lo, hi = np.percentile(coefficients[:, k], [lo_p, hi_p])
        ranges[name] = float(max(hi - lo, 1e-6))
    normalisers = CostNormalisers(**ranges)
    pilot = sample_patches(world, _rng(config, 1), config.calibration_patches, config)
    uncalibrated = Calibration(normalisers, (0.0, 1.0))
    values = np.concatenate(
        [
            cost[np.isfinite(cost)]
            for patch in pilot
            for cost in joint_costs(patch.astype(np.float32), training_feet(), uncalibrated, config)
        ]
    )
    j_hi = float(np.percentile(values, config.quantisation_percentile)) if values.size else 1.0
    return Calibration(normalisers, (0.0, max(j_hi, 1e-6)))


# ----------------------------------------------------------------------------- labels
def joint_costs(
    patch: np.ndarray,
    feet: Sequence[FootShape],
    calibration: Calibration,
    config: DatasetConfig,
) -> list[np.ndarray]:
    """``J_CNN = a_K J_K + a_e J_e`` (eq. 9) of one patch for each foot; ``inf`` = infeasible."""
    from replicate.kinematics import kinematic_cost

    j_k = kinematic_cost(patch, config.leg, config.resolution, config.margin_scale)
    fit = fit_terrain(patch, FLAT, config.resolution)
    return [
        config.alpha_k * j_k
        + config.alpha_e * cost_from_fit(fit, foot, CostWeights(), calibration.normalisers)
        for foot in feet
    ]


def quantise(cost: np.ndarray, cost_range: tuple[float, float]) -> np.ndarray:
    """Levels 0..254 linear over ``cost_range`` (clipped), 255 where ``cost`` is inf or NaN."""
    lo, hi = cost_range
    finite = np.isfinite(cost)
    scaled = np.clip((np.where(finite, cost, lo) - lo) / (hi - lo), 0.0, 1.0)
    levels = np.rint(scaled * (LEVELS - 1)).astype(np.uint8)
    levels[~finite] = INFEASIBLE
    return levels


def label_patch(
    patch: np.ndarray, feet: Sequence[FootShape], calibration: Calibration, config: DatasetConfig
) -> np.ndarray:
    """Quantised labels ``(len(feet), sx, sy)`` uint8 of one patch (float16 heights)."""
    costs = joint_costs(np.asarray(patch, dtype=np.float32), feet, calibration, config)
    return np.stack([quantise(c, calibration.cost_range) for c in costs])


def split_of_patches(config: DatasetConfig) -> np.ndarray:
    """Split index (0 train, 1 val, 2 test) of every training patch id, ``(patches,)``."""
    order = _rng(config, 4).permutation(config.patches)
    n_train = round(config.split_fractions[0] * config.patches)
    n_val = round(config.split_fractions[1] * config.patches)
    split = np.empty(config.patches, dtype=np.uint8)
    split[order[:n_train]] = 0
    split[order[n_train : n_train + n_val]] = 1
    split[order[n_train + n_val :]] = 2
    return split


def build_shard(
    config: DatasetConfig, name: str, calibration: Calibration
) -> dict[str, np.ndarray]:
    """The arrays of shard ``name``: a pure function of (config, shard name, calibration)."""
    kind, index = name.split("_")
    k = int(index)
    total = config.patches if kind == "train" else config.unseen_patches
    start = k * config.shard_patches
    stop = min(start + config.shard_patches, total)
    if not 0 <= start < stop:
        raise ValueError(f"no shard {name!r} in this dataset")
    feet = training_feet() if kind == "train" else unseen_feet()
    stream = 2 if kind == "train" else 3
    world = make_world(config)
    patches = sample_patches(world, _rng(config, stream, k), stop - start, config)
    splits = split_of_patches(config) if kind == "train" else None
    n_feet = len(feet)
    rows = (stop - start) * n_feet
    cells = config.patch_cells
    arrays = {
        "inputs": np.empty((rows, cells, cells), dtype=np.float16),
        "feet": np.empty((rows, 2), dtype=np.float32),
        "labels": np.empty((rows, cells, cells), dtype=np.uint8),
        "patch_id": np.empty(rows, dtype=np.int32),
        "split": np.empty(rows, dtype=np.uint8),
    }
    foot_array = np.array([[f.cp, f.cr] for f in feet], dtype=np.float32)
    for n, patch in enumerate(patches):
        rows_n = slice(n * n_feet, (n + 1) * n_feet)
        arrays["inputs"][rows_n] = patch
        arrays["feet"][rows_n] = foot_array
        arrays["labels"][rows_n] = label_patch(patch, feet, calibration, config)
        arrays["patch_id"][rows_n] = start + n
        arrays["split"][rows_n] = splits[start + n] if splits is not None else 3
    return arrays


# ----------------------------------------------------------------------------- workers
_WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _calibrate_task(config: DatasetConfig) -> Calibration:
    return calibrate(config)


def _shard_task(args: tuple[DatasetConfig, str, Calibration, str]) -> tuple[str, str, int]:
    config, name, calibration, folder = args
    arrays = build_shard(config, name, calibration)
    digest = write_shard(Path(folder), name, arrays)
    return name, digest, len(arrays["labels"])


def _pool(workers: int) -> ProcessPoolExecutor:
    """Spawned workers (fresh interpreters: one BLAS thread each, set by ``_WORKER_ENV``)."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


def _calibration_to_json(cal: Calibration) -> dict[str, Any]:
    return {"normalisers": asdict(cal.normalisers), "cost_range": list(cal.cost_range)}


def _calibration_from_json(data: dict[str, Any]) -> Calibration:
    return Calibration(CostNormalisers(**data["normalisers"]), tuple(data["cost_range"]))


def synthesize(
    config: DatasetConfig,
    out_dir: str | Path | None = None,
    workers: int = 1,
    rebuild: Sequence[str] = (),
    progress: bool = True,
) -> Path:
    """Build (or complete) the dataset of ``config`` under ``out_dir``; returns ``out_dir``.

    Complete shards are verified against their SHA-256 and skipped; missing ones (never written,
    or interrupted: a temporary folder is discarded) are built. A corrupt shard raises
    :class:`CorruptShard` with the command that rebuilds it (``rebuild=[name]``).
    """
    from tqdm.auto import tqdm

    out_dir = Path(out_dir) if out_dir is not None else data_dir(config.profile) / "dataset"
    shard_dir = out_dir / "shards"
    shard_dir.mkdir(parents=True, exist_ok=True)
    for stale in shard_dir.glob(".*.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    names = config.shards()
    unknown = sorted(set(rebuild) - set(names))
    if unknown:
        raise ValueError(f"no shard(s) {unknown} in this dataset; shards are {names[0]}...")

    state_path = out_dir / "calibration.json"
    state = read_json(state_path) if state_path.exists() else None
    if state is not None and state.get("config_key") != config.key:
        raise ValueError(
            f"{out_dir} holds a dataset of another config (key {state.get('config_key')}, "
            f"this one {config.key}); delete it or choose another folder"
        )
    with temporary_environ(**_WORKER_ENV), _pool(workers) as pool:
        if state is None:
            calibration = pool.submit(_calibrate_task, config).result()
            atomic_write_json(
                state_path, {"config_key": config.key, **_calibration_to_json(calibration)}
            )
        else:
            calibration = _calibration_from_json(state)

        digests: dict[str, str] = {}
        todo = []
        for name in names:
            folder = shard_dir / name
            if name in rebuild or not folder.exists():
                todo.append(name)
                continue
            recorded = recorded_digest(folder)
            verify_shard(out_dir, name, recorded, config.profile)
            digests[name] = recorded
        rows_per = {n: _shard_rows(config, n) for n in names}
        bar = tqdm(
            total=sum(rows_per.values()),
            initial=sum(rows_per[n] for n in digests),
            unit="map",
            desc=f"labelled maps ({config.profile})",
            disable=not progress,
        )
        tasks = [(config, name, calibration, str(shard_dir)) for name in todo]
        for name, digest, rows in pool.map(_shard_task, tasks):
            digests[name] = digest
            bar.update(rows)
        bar.close()

    write_metadata(out_dir, config, calibration, digests)
    return out_dir


def _warm_task(_: int) -> None:
    """Start-up work of a worker (imports, workspace grid), kept out of throughput timings."""
    from replicate.kinematics.workspace import workspace_grid

    workspace_grid()


def measure_throughput(config: DatasetConfig, workers: int = 1, shards: int | None = None) -> float:
    """Labelled maps per second of building training shards with ``workers`` warm processes.

    Builds ``shards`` (default: two per worker) shards into a temporary folder; calibration and
    process start-up are not timed.
    """
    import tempfile
    import time

    shards = shards or 2 * workers
    names = config.shards()[: min(shards, -(-config.patches // config.shard_patches))]
    calibration = calibrate(config)
    with tempfile.TemporaryDirectory() as tmp:
        with temporary_environ(**_WORKER_ENV), _pool(workers) as pool:
            list(pool.map(_warm_task, range(workers)))
            t0 = time.perf_counter()
            done = list(pool.map(_shard_task, [(config, n, calibration, tmp) for n in names]))
            seconds = time.perf_counter() - t0
    return sum(rows for _, _, rows in done) / seconds


def _shard_rows(config: DatasetConfig, name: str) -> int:
    kind, index = name.split("_")
    total = config.patches if kind == "train" else config.unseen_patches
    start = int(index) * config.shard_patches
    feet = len(training_feet()) if kind == "train" else len(unseen_feet())
    return (min(start + config.shard_patches, total) - start) * feet


def write_metadata(
    out_dir: Path, config: DatasetConfig, calibration: Calibration, digests: dict[str, str]
) -> Path:
    """``metadata.json``: config, seeds, versions, calibration, counts and shard hashes."""
    data = ShardArrays(out_dir, sorted(digests))
    counts = {s: int(data.rows(s).size) for s in SPLITS}
    infeasible = data.infeasible_fraction()
    return atomic_write_json(
        out_dir / "metadata.json",
        {
            "config": config.as_dict(),
            "config_key": config.key,
            "seeds": {
                "world": [config.seed, 0],
                "calibration": [config.seed, 1],
                "train_shard_k": [config.seed, 2, "k"],
                "unseen_shard_k": [config.seed, 3, "k"],
                "splits": [config.seed, 4],
            },
            "versions": package_versions(),
            **_calibration_to_json(calibration),
            "levels": {"feasible": LEVELS, "infeasible_label": INFEASIBLE},
            "counts": {
                "rows": counts,
                "patches": config.patches,
                "unseen_patches": config.unseen_patches,
            },
            "infeasible_fraction": infeasible,
            "feet": {
                "train": [[f.cp, f.cr] for f in training_feet()],
                "unseen": [[f.cp, f.cr] for f in unseen_feet()],
            },
            "shards": dict(sorted(digests.items())),
        },
    )


# ----------------------------------------------------------------------------- CLI
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m replicate.dataset", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--profile", default="default")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--rebuild", nargs="+", default=(), metavar="SHARD")
    parser.add_argument("--verify", action="store_true", help="check every shard's SHA-256")
    args = parser.parse_args(argv)
    config = DatasetConfig.from_profile(args.profile)
    workers = args.workers or get_profile(args.profile).dataset_workers
    try:
        out = synthesize(config, workers=workers, rebuild=args.rebuild)
        if args.verify:
            Dataset(out, verify=True)
    except (CorruptShard, ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(f"dataset: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
