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
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from replicate.cli import plain_text
from replicate.cost import COEFFICIENT_NAMES, CostNormalisers, fit_terrain
from replicate.environ import exit_with_parent, one_thread
from replicate.foot import FLAT, training_feet, unseen_feet
from replicate.kinematics.cost import MARGIN_SCALE, infeasible_shares
from replicate.kinematics.workspace import workspace_grid
from replicate.labels import FEASIBLE_LEVELS, INFEASIBLE, LabelSpec
from replicate.paths import data_dir
from replicate.profiles import Profile, get_profile
from replicate.progress import progress_bar
from replicate.shards import (
    SPLITS,
    CorruptShard,
    Dataset,
    ShardArrays,
    recorded_digest,
    verify_shard,
    write_shard,
)
from replicate.storage import atomic_write_json, package_versions, read_json
from replicate.terrain import TERRAIN_FAMILIES, world_map

__all__ = [
    "DATASET_VERSION",
    "DatasetConfig",
    "build_shard",
    "calibrate",
    "infeasible_causes",
    "main",
    "make_world",
    "measure_throughput",
    "sample_patches",
    "split_of_patches",
    "synthesize",
    "write_metadata",
]

DATASET_VERSION = 2  # bump when the synthesis changes (2: self-collision, hip heights)


@dataclass(frozen=True)
class DatasetConfig:
    """Everything that determines a dataset's bytes (units in comments)."""

    profile: str
    seed: int
    resolution: float = 0.02  # [m]
    patch_cells: int = 40  # [cells]
    world_cells: int = 600  # [cells]
    dataset_patches: int = 5000  # patches, each labelled for every training foot
    unseen_patches: int = 200  # patches labelled for the unseen feet
    shard_patches: int = 100
    calibration_patches: int = 200
    hip_height_min: float = 0.44  # [m] hip above the patch's ground, lower end
    hip_height_max: float = 0.56  # [m] upper end
    alpha_k: float = 1.0
    alpha_e: float = 1.0
    leg: str = "LF"
    split_fractions: tuple[float, float, float] = (0.7, 0.15, 0.15)
    normaliser_percentiles: tuple[float, float] = (1.0, 99.0)
    normaliser_fit_quantile: float = 75.0  # [%] cells with J_f up to this percentile set them
    quantisation_percentile: float = 99.0
    margin_scale: float = MARGIN_SCALE  # [m] of J_K = exp(-K_M / margin_scale)
    version: int = field(default=DATASET_VERSION)
    # the world map's tile kinds (replicate.terrain.TERRAIN_FAMILIES): "paper" (Sec. IV-B's) or
    # "wide" (issue 38); left out of the key when "paper", so older datasets keep theirs
    terrain_families: str = "paper"

    @classmethod
    def from_profile(cls, profile: str | Profile, **overrides: Any) -> DatasetConfig:
        """The dataset of a profile (its name or a :class:`~replicate.profiles.Profile`): every
        field the two share has the same name; the rest keep their defaults."""
        p = get_profile(profile) if isinstance(profile, str) else profile
        shared = {f.name for f in fields(cls)} & {f.name for f in fields(p)}
        config = cls(profile=p.name, **{name: getattr(p, name) for name in shared - {"name"}})
        return replace(config, **overrides)

    @classmethod
    def from_metadata(cls, metadata: dict[str, Any]) -> DatasetConfig:
        """The config recorded in a dataset's ``metadata.json``."""
        fields = {k: tuple(v) if isinstance(v, list) else v for k, v in metadata["config"].items()}
        return cls(**fields)

    def __post_init__(self) -> None:
        if self.dataset_patches < 1 or self.shard_patches < 1 or self.unseen_patches < 0:
            raise ValueError("dataset_patches and shard_patches must be >= 1, unseen_patches >= 0")
        lo, hi = self.hip_height_min, self.hip_height_max
        if not 0 < lo <= hi:
            raise ValueError(f"hip heights must be 0 < min <= max, got min {lo}, max {hi}")
        if abs(sum(self.split_fractions) - 1.0) > 1e-9:
            raise ValueError(f"split_fractions must sum to 1, got {self.split_fractions}")
        if self.world_cells < 2 * self.patch_cells:
            raise ValueError("the world map must be at least twice the patch size")
        if self.terrain_families not in TERRAIN_FAMILIES:
            raise ValueError(
                f"unknown terrain_families {self.terrain_families!r}; "
                f"choose one of {sorted(TERRAIN_FAMILIES)}"
            )

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        if out["terrain_families"] == "paper":
            del out["terrain_families"]
        return out

    @property
    def key(self) -> str:
        """A short hash of the config: outputs are keyed by it."""
        text = json.dumps(self.as_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def label_spec(
        self, normalisers: CostNormalisers, cost_range: tuple[float, float]
    ) -> LabelSpec:
        """The labels' spec: the calibration measured for this config plus its eq. 9 weights."""
        return LabelSpec(normalisers, cost_range, self.alpha_k, self.alpha_e, self.margin_scale)

    def shards(self) -> list[str]:
        """Names of every shard: ``train_<k>`` then ``unseen_<k>``."""
        n_train = -(-self.dataset_patches // self.shard_patches)
        n_unseen = -(-self.unseen_patches // self.shard_patches)
        return [f"train_{k:05d}" for k in range(n_train)] + [
            f"unseen_{k:05d}" for k in range(n_unseen)
        ]


# ----------------------------------------------------------------------------- sampling
def _rng(config: DatasetConfig, *stream: int) -> np.random.Generator:
    return np.random.default_rng([config.seed, *stream])


def make_world(config: DatasetConfig) -> np.ndarray:
    """The world map of the dataset (heights above the ground) [m]."""
    kinds = TERRAIN_FAMILIES[config.terrain_families]
    heights, _ = world_map(_rng(config, 0), config.world_cells, config.resolution, kinds=kinds)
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
    hip = rng.uniform(config.hip_height_min, config.hip_height_max, size=count)
    for n in range(count):
        patch = world[ci[n] - half : ci[n] + half, cj[n] - half : cj[n] + half]
        patch = np.rot90(patch, -int(yaw[n]))
        out[n] = patch - (np.median(patch) + hip[n])
    return out


def calibrate(config: DatasetConfig) -> LabelSpec:
    """Measure the normalisers on the world map and the quantisation range on pilot patches;
    returns the labels' spec (:class:`~replicate.labels.LabelSpec`)."""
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
    uncalibrated = config.label_spec(normalisers, (0.0, 1.0))  # J_CNN does not use the range
    values = np.concatenate(
        [
            cost[np.isfinite(cost)]
            for patch in pilot
            for cost in uncalibrated.joint_costs(
                patch.astype(np.float32), training_feet(), config.leg, config.resolution
            )
        ]
    )
    j_hi = float(np.percentile(values, config.quantisation_percentile)) if values.size else 1.0
    return config.label_spec(normalisers, (0.0, max(j_hi, 1e-6)))


# ----------------------------------------------------------------------------- labels
def split_of_patches(config: DatasetConfig) -> np.ndarray:
    """Split index (0 train, 1 val, 2 test) of every training patch id, ``(patches,)``."""
    order = _rng(config, 4).permutation(config.dataset_patches)
    n_train = round(config.split_fractions[0] * config.dataset_patches)
    n_val = round(config.split_fractions[1] * config.dataset_patches)
    split = np.empty(config.dataset_patches, dtype=np.uint8)
    split[order[:n_train]] = 0
    split[order[n_train : n_train + n_val]] = 1
    split[order[n_train + n_val :]] = 2
    return split


def build_shard(config: DatasetConfig, name: str, spec: LabelSpec) -> dict[str, np.ndarray]:
    """The arrays of shard ``name``: a pure function of (config, shard name, label spec)."""
    kind, index = name.split("_")
    k = int(index)
    total = config.dataset_patches if kind == "train" else config.unseen_patches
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
        arrays["labels"][rows_n] = spec.label(patch, feet, config.leg, config.resolution)
        arrays["patch_id"][rows_n] = start + n
        arrays["split"][rows_n] = splits[start + n] if splits is not None else 3
    return arrays


def infeasible_causes(patches: np.ndarray, config: DatasetConfig) -> dict[str, float]:
    """The share of all cells of ``patches (N, 40, 40)`` infeasible for each reason, and in all,
    for the dataset's leg and cell size (:func:`replicate.kinematics.cost.infeasible_shares`)."""
    return infeasible_shares(patches, config.leg, config.resolution)


# ----------------------------------------------------------------------------- workers
def _calibrate_task(config: DatasetConfig) -> LabelSpec:
    return calibrate(config)


def _shard_task(args: tuple[DatasetConfig, str, LabelSpec, str]) -> tuple[str, str, int]:
    config, name, spec, folder = args
    arrays = build_shard(config, name, spec)
    digest = write_shard(Path(folder), name, arrays)
    return name, digest, len(arrays["labels"])


def _pool(workers: int) -> ProcessPoolExecutor:
    """Spawned workers: fresh interpreters, one BLAS thread each (``environ.one_thread``), that
    end when this process dies (``environ.exit_with_parent``: no orphan goes on writing shards)."""
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=exit_with_parent,
    )


def synthesize(
    config: DatasetConfig,
    out_dir: str | Path | None = None,
    workers: int = 1,
    rebuild: Sequence[str] = (),
    progress: bool = True,
    spec: LabelSpec | None = None,
) -> Path:
    """Build (or complete) the dataset of ``config`` under ``out_dir``; returns ``out_dir``.

    ``spec``: the labels' spec to adopt instead of calibrating on this config's world (another
    dataset's :attr:`~replicate.shards.Dataset.label_spec`), so that two datasets' labels are on
    one scale (issue 38's wider terrain families against the paper's); recorded as this
    dataset's calibration.

    Complete shards are verified against their SHA-256 and skipped; missing ones (never written,
    or interrupted: a temporary folder is discarded) are built. A corrupt shard raises
    :class:`CorruptShard` with the command that rebuilds it (``rebuild=[name]``).
    """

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
    with one_thread(), _pool(workers) as pool:
        if state is None:
            spec = spec or pool.submit(_calibrate_task, config).result()
            atomic_write_json(state_path, {"config_key": config.key, "label_spec": spec.as_dict()})
        else:
            recorded = LabelSpec.from_dict(state["label_spec"])
            if spec is not None and spec.as_dict() != recorded.as_dict():
                raise ValueError(
                    f"{out_dir} was labelled with another label spec than the one given; "
                    "delete it or choose another folder"
                )
            spec = recorded

        digests: dict[str, str] = {}
        todo = []
        for name in names:
            folder = shard_dir / name
            if name in rebuild or not folder.exists():
                todo.append(name)
                continue
            recorded = recorded_digest(folder, config.profile)
            verify_shard(out_dir, name, recorded, config.profile)
            digests[name] = recorded
        rows_per = {n: _shard_rows(config, n) for n in names}
        bar = progress_bar(
            total=sum(rows_per.values()),
            initial=sum(rows_per[n] for n in digests),
            unit="map",
            desc=f"labelled maps ({config.profile})",
            disable=not progress,
            postfix=f"shards {len(digests)}/{len(names)}",
        )
        tasks = [(config, name, spec, str(shard_dir)) for name in todo]
        for name, digest, rows in pool.map(_shard_task, tasks):
            digests[name] = digest
            bar.set_postfix_str(f"shards {len(digests)}/{len(names)}", refresh=False)
            bar.update(rows)
        bar.close()

    write_metadata(out_dir, config, spec, digests)
    return out_dir


def _warm_task(_: int) -> None:
    """Start-up work of a worker (imports, workspace grid), kept out of throughput timings."""

    workspace_grid()


def measure_throughput(config: DatasetConfig, workers: int = 1, shards: int | None = None) -> float:
    """Labelled maps per second of building training shards with ``workers`` warm processes.

    Builds ``shards`` (default: two per worker) shards into a temporary folder; calibration and
    process start-up are not timed.
    """
    import tempfile
    import time

    shards = shards or 2 * workers
    names = config.shards()[: min(shards, -(-config.dataset_patches // config.shard_patches))]
    spec = calibrate(config)
    with tempfile.TemporaryDirectory() as tmp:
        with one_thread(), _pool(workers) as pool:
            list(pool.map(_warm_task, range(workers)))
            t0 = time.perf_counter()
            done = list(pool.map(_shard_task, [(config, n, spec, tmp) for n in names]))
            seconds = time.perf_counter() - t0
    return sum(rows for _, _, rows in done) / seconds


def _shard_rows(config: DatasetConfig, name: str) -> int:
    kind, index = name.split("_")
    total = config.dataset_patches if kind == "train" else config.unseen_patches
    start = int(index) * config.shard_patches
    feet = len(training_feet()) if kind == "train" else len(unseen_feet())
    return (min(start + config.shard_patches, total) - start) * feet


def write_metadata(
    out_dir: Path, config: DatasetConfig, spec: LabelSpec, digests: dict[str, str]
) -> Path:
    """``metadata.json``: config, seeds, versions, the label spec, counts and shard hashes."""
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
            "label_spec": spec.as_dict(),
            "levels": {"feasible": FEASIBLE_LEVELS, "infeasible_label": INFEASIBLE},
            "counts": {
                "rows": counts,
                "patches": config.dataset_patches,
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
        prog="python -m replicate.dataset", description=plain_text(__doc__.split("\n\n")[0])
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
