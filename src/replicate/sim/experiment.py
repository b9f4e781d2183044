"""The platform experiment (paper Sec. VI): feet x planners x seeds on one platform, resumable.

Each run is stored under ``data/<profile>/platform/`` as ``<foot>_<planner>_<seed>.json`` (the
run's summary, its parameters and a key over them), ``..._log.csv.gz`` (the per-tick log at
20 ms) and ``..._footholds.csv``, written atomically. A rerun reuses a run whose key matches its
parameters and the checkpoint's hash, and redoes any other, so an interrupted experiment resumes
and a changed parameter never reuses a stale run. Runs go to ``workers`` spawned processes
(one thread each); the results do not depend on the worker count.
"""

from __future__ import annotations

import functools
import gzip
import hashlib
import json
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from replicate.backends import BACKENDS
from replicate.checkpoint import model_sha256
from replicate.environ import exit_with_parent, simulation_processes
from replicate.progress import progress_bar
from replicate.sim.feet import FEET, foot_urdf_digest
from replicate.sim.metrics import COMMON_DISTANCE, max_abs_within
from replicate.sim.walk import PLANNERS, SIMULATION_VERSION, WalkConfig, run_walk
from replicate.sim.world import PLATFORM_VERSION
from replicate.storage import atomic_write_bytes, atomic_write_json, read_json, run_metadata

__all__ = [
    "LOG_PERIOD",
    "RUN_SUFFIXES",
    "Condition",
    "RunFiles",
    "conditions",
    "experiment_metadata",
    "friction_conditions",
    "friction_values",
    "ground_conditions",
    "load_run",
    "run_key",
    "run_platform",
    "slowest_first",
    "stored_summary",
    "summarise_sweep",
    "sweep_conditions",
    "sweep_values",
    "terrain_seed",
    "walk_config",
    "walk_files",
    "write_run",
]

#: The log's rows kept in the stored CSV [s] (the figures need no more).
LOG_PERIOD = 0.02


#: The terrains a condition walks on: the platform (Sec. VI) and flat ground (a control).
CONDITION_TERRAINS = ("platform", "flat")


@dataclass(frozen=True)
class Condition:
    """One run: a foot, a planner, a seed, (for the alpha_d sweep) eq. 2's weight [classes
    per metre], (for the friction study) the foot-terrain pair's Coulomb mu, and the terrain;
    ``alpha_d = None`` and ``friction = None`` are the profile's primary values
    (``platform_alpha_d``, ``platform_friction``). The stem names what differs from them:
    ``ball_cnn_03``, ``ball_cnn_03_ad70``, ``ball_cnn_03_mu0.3``,
    ``ball_baseline_03_mu0.3_flat``."""

    foot: str
    planner: str
    seed: int
    alpha_d: float | None = None
    friction: float | None = None
    terrain: str = "platform"

    def __post_init__(self) -> None:
        if self.terrain not in CONDITION_TERRAINS:
            raise ValueError(
                f"unknown terrain {self.terrain!r}; choose one of {CONDITION_TERRAINS}"
            )

    @property
    def stem(self) -> str:
        stem = f"{self.foot}_{self.planner}_{self.seed:02d}"
        if self.alpha_d is not None:
            stem += f"_ad{self.alpha_d:g}"
        if self.friction is not None:
            stem += f"_mu{self.friction:g}"
        return stem if self.terrain == "platform" else f"{stem}_{self.terrain}"


def _split(value: str, allowed: tuple[str, ...], what: str) -> list[str]:
    items = [v.strip() for v in value.split(",") if v.strip()]
    unknown = sorted(set(items) - set(allowed))
    if unknown or not items:
        raise ValueError(f"platform {what} {unknown or value!r}: choose from {allowed}")
    return items


def conditions(profile) -> list[Condition]:
    """Every (foot, planner, seed) of a profile's experiment, in a fixed order."""
    feet = _split(profile.platform_feet, FEET, "feet")
    planners = _split(profile.platform_planners, PLANNERS, "planners")
    return [
        Condition(foot, planner, seed)
        for seed in range(profile.platform_seeds)
        for foot in feet
        for planner in planners
    ]


def _numbers(profile, name: str, what: str, positive: bool) -> list[float]:
    """The comma-separated numbers of profile field ``name`` other than its primary value (the
    field without ``_sweep``): ``ValueError`` naming the field for a non-number, or for one
    below 0 (``positive``: not above 0)."""
    text = getattr(profile, name)
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{name} {text!r}: comma-separated {what}") from None
    if any(not (v > 0 if positive else v >= 0) for v in values):
        raise ValueError(f"{name} values must be {'> 0' if positive else '>= 0'}, got {values}")
    primary = getattr(profile, name.removesuffix("_sweep"))
    return [v for v in values if v != primary]


def sweep_values(profile) -> list[float]:
    """The alpha_d sweep's values other than the primary one [classes per metre]."""
    return _numbers(profile, "platform_alpha_d_sweep", "numbers [classes per metre]", False)


def sweep_conditions(profile) -> list[Condition]:
    """The alpha_d sweep's runs: feet x the planners with a distance term (CNN, oracle; the
    baseline's spiral search has none) x the sweep's values x ``platform_sweep_seeds``."""
    feet = _split(profile.platform_feet, FEET, "feet")
    planners = [
        p for p in _split(profile.platform_planners, PLANNERS, "planners") if p != "baseline"
    ]
    return [
        Condition(foot, planner, seed, alpha_d)
        for alpha_d in sweep_values(profile)
        for seed in range(profile.platform_sweep_seeds)
        for foot in feet
        for planner in planners
    ]


def friction_values(profile) -> list[float]:
    """The friction study's values of mu other than the primary ``platform_friction``."""
    return _numbers(profile, "platform_friction_sweep", "Coulomb coefficients", True)


def friction_conditions(profile) -> list[Condition]:
    """The friction study's platform runs (issue 41): every (foot, planner, seed) of
    :func:`conditions` at each of :func:`friction_values`, at the primary alpha_d."""
    return [
        Condition(c.foot, c.planner, c.seed, friction=mu)
        for mu in friction_values(profile)
        for c in conditions(profile)
    ]


def ground_conditions(profile) -> list[Condition]:
    """The friction study's flat-ground controls: the baseline with every foot, on flat ground,
    at the primary mu and each of :func:`friction_values`, ``platform_ground_seeds`` seeds each
    (none when it is 0)."""
    feet = _split(profile.platform_feet, FEET, "feet")
    frictions = [None, *friction_values(profile)]
    return [
        Condition(foot, "baseline", seed, friction=mu, terrain="flat")
        for mu in frictions
        for seed in range(profile.platform_ground_seeds)
        for foot in feet
    ]


def slowest_first(condition: Condition) -> int:
    """Sort key putting the slowest walks first (soft, then flat, then ball feet), so that no
    worker is left alone with a long walk at the end."""
    return {"soft": 0, "flat": 1}.get(condition.foot, 2)


def terrain_seed(profile, seed: int) -> int:
    """The platform layout of a run with ``seed``: its own (``platform_terrain_per_run``, so
    that the intervals over seeds hold the terrain's variation, not only the start's), else the
    profile's one ``platform_terrain_seed``."""
    return int(seed) if profile.platform_terrain_per_run else int(profile.platform_terrain_seed)


def walk_config(profile, condition: Condition, checkpoint: Path | None) -> WalkConfig:
    alpha_d = profile.platform_alpha_d if condition.alpha_d is None else condition.alpha_d
    friction = profile.platform_friction if condition.friction is None else condition.friction
    return WalkConfig(
        terrain=condition.terrain,
        terrain_seed=terrain_seed(profile, condition.seed),
        foot=condition.foot,
        planner=condition.planner,
        distance=profile.platform_distance,
        seed=condition.seed,
        # Every planner's: the network for the CNN, the calibration for the oracle, and the
        # per-step measures' yardstick for all three (one scale across planners).
        checkpoint=checkpoint,
        log_period=LOG_PERIOD,
        alpha_d=alpha_d,
        friction=friction,
    )


def _file_hash(path: Path | None) -> str | None:
    if path is None:
        return None
    stat = Path(path).stat()
    return _hash_of(str(Path(path).resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=8)
def _hash_of(path: str, mtime_ns: int, size: int) -> str:
    """A file's hash, read once per version of the file (a study keys hundreds of runs)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def _key(config: WalkConfig, checkpoint_hash: str | None) -> str:
    """Hash of everything a run depends on: its parameters, the network and what runs it (the
    CNN planner's default backend), the robot's URDF variant (:func:`foot_urdf_digest`: the
    source and the feet's parameters, not the install's paths), the simulation's behaviour
    version and the platform's terrain version."""
    params = config.describe() | {
        "checkpoint": checkpoint_hash,
        "cnn_backend": BACKENDS[0] if config.planner == "cnn" else None,
        "urdf": foot_urdf_digest(config.foot),
        "simulation": SIMULATION_VERSION,
        "platform": PLATFORM_VERSION,
    }
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class RunFiles:
    """A finished walk as the bytes of its stored files: what a pool worker writes and what a
    study's Ray task hands its driver to write (the same bytes either way)."""

    summary: dict[str, Any]
    log: bytes  # the per-tick log at LOG_PERIOD, CSV, gzip without a file name or time stamp
    footholds: bytes  # the footholds table (replicate.sim.steps' per-step measures), CSV


def walk_files(config: WalkConfig) -> RunFiles:
    """One walk (one thread), encoded as :class:`RunFiles`."""
    import torch

    torch.set_num_threads(1)
    result = run_walk(config)
    return RunFiles(
        summary=result.summary(),
        log=gzip.compress(result.log.to_csv(index=False).encode(), mtime=0),
        footholds=result.footholds.to_csv(index=False).encode(),
    )


def write_run(out_dir: Path, stem: str, key: str, config: WalkConfig, files: RunFiles) -> None:
    """A run's three files under ``out_dir``, each atomically; the summary's JSON last (a run
    is stored once its JSON with the key is there)."""
    out_dir = Path(out_dir)
    atomic_write_bytes(out_dir / f"{stem}_log.csv.gz", files.log)
    atomic_write_bytes(out_dir / f"{stem}_footholds.csv", files.footholds)
    atomic_write_json(
        out_dir / f"{stem}.json",
        {"key": key, "summary": files.summary, "config": config.describe()},
    )


def stored_summary(out_dir: Path, stem: str, key: str) -> dict[str, Any] | None:
    """The summary of the run stored under ``out_dir`` as ``stem`` when its key is ``key`` and
    its files are complete; None otherwise (missing, corrupt, or of other parameters)."""
    path = Path(out_dir) / f"{stem}.json"
    if not path.is_file():
        return None
    try:
        stored = read_json(path)
    except ValueError:
        return None
    complete = all((Path(out_dir) / f"{stem}{s}").is_file() for s in RUN_SUFFIXES)
    return stored["summary"] if stored.get("key") == key and complete else None


#: The files of a stored run besides its JSON: the log and the footholds table.
RUN_SUFFIXES = ("_log.csv.gz", "_footholds.csv")


def run_key(profile, condition: Condition, checkpoint: Path | None) -> tuple[WalkConfig, str]:
    """A condition's walk configuration and its key (:func:`_key`, over the checkpoint's hash
    when the walk uses one)."""
    config = walk_config(profile, condition, checkpoint)
    return config, _key(config, _file_hash(config.checkpoint))


def _run_one(config: WalkConfig, key: str, out_dir: Path, stem: str) -> dict[str, Any]:
    """Pool worker: one walk, its three files written atomically; returns the summary."""
    files = walk_files(config)
    write_run(out_dir, stem, key, config, files)
    return files.summary


def run_platform(
    profile,
    checkpoint: Path | None,
    out_dir: Path,
    workers: int | None = None,
    progress: bool = True,
    sweep: bool = False,
) -> pd.DataFrame:
    """Run (or reuse) every condition of ``profile``'s experiment (with ``sweep``, also every
    run of the alpha_d sweep, in the same pool); one summary row per run, with the max |roll|
    and |pitch| over the first :data:`COMMON_DISTANCE` added from its log (the like-for-like
    comparison when some runs stop early). Rows of the sweep have ``sweep = True``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if checkpoint is not None and not Path(checkpoint).is_file():
        raise FileNotFoundError(f"no trained network at {checkpoint}: run notebook 04 first")
    every = conditions(profile) + (sweep_conditions(profile) if sweep else [])
    todo, rows = [], {}
    for condition in every:
        config, key = run_key(profile, condition, checkpoint)
        summary = stored_summary(out_dir, condition.stem, key)
        if summary is not None:
            rows[condition] = summary
        else:
            todo.append((condition, config, key))
    if todo:
        bar = progress_bar(total=len(todo), desc="platform runs", unit="walk", disable=not progress)
        n = max(1, min(workers or profile.platform_workers, len(todo)))
        # The slowest runs (soft, then flat feet) first, so that no worker is left alone at the end.
        todo.sort(key=lambda item: slowest_first(item[0]))
        try:
            with (
                simulation_processes(),
                ProcessPoolExecutor(
                    n, mp_context=mp.get_context("spawn"), initializer=exit_with_parent
                ) as pool,
            ):
                futures = {
                    pool.submit(_run_one, config, key, out_dir, condition.stem): condition
                    for condition, config, key in todo
                }
                for future in as_completed(futures):
                    condition = futures[future]
                    rows[condition] = summary = future.result()
                    bar.set_postfix_str(
                        f"last: {condition.stem} "
                        f"{summary['travelled_m']:.2f} m, {summary['stop_reason']}",
                        refresh=False,
                    )
                    bar.update()
        finally:
            bar.close()
    ordered = []
    for condition in every:
        row = dict(rows[condition])
        log, _ = load_run(
            out_dir, condition.foot, condition.planner, condition.seed, condition.alpha_d
        )
        row["max_abs_roll_deg_1m"] = max_abs_within(log, "roll")
        row["max_abs_pitch_deg_1m"] = max_abs_within(log, "pitch")
        row["reached_1m"] = bool(row["travelled_m"] >= COMMON_DISTANCE)
        row["sweep"] = condition.alpha_d is not None
        ordered.append(row)
    return pd.DataFrame(ordered)


def summarise_sweep(runs: pd.DataFrame, profile) -> pd.DataFrame:
    """``platform.alpha_d_sweep``: per (alpha_d, foot, planner) the runs, how many crossed
    (reached the distance), got stuck or fell, and the means of speed and max |roll|, |pitch|.
    The primary value's rows are its first ``platform_sweep_seeds`` seeds, so that every point
    has the same sample size; the baseline (no distance term) appears once, at every value."""
    primary = runs[(~runs["sweep"]) & (runs["seed"] < profile.platform_sweep_seeds)]
    sweep = pd.concat([runs[runs["sweep"]], primary[primary["planner"] != "baseline"]])
    baseline = primary[primary["planner"] == "baseline"]
    rows = []
    for (alpha_d, foot, planner), group in sweep.groupby(["alpha_d", "foot", "planner"]):
        rows.append(_sweep_row(alpha_d, foot, planner, group, profile.platform_distance))
    for foot, group in baseline.groupby("foot"):
        for alpha_d in sorted(set(sweep["alpha_d"])):
            rows.append(_sweep_row(alpha_d, foot, "baseline", group, profile.platform_distance))
    return pd.DataFrame(rows).sort_values(["foot", "planner", "alpha_d"], ignore_index=True)


def _sweep_row(alpha_d, foot, planner, group: pd.DataFrame, distance: float) -> dict[str, Any]:
    return {
        "alpha_d": float(alpha_d),
        "foot": foot,
        "planner": planner,
        "runs": len(group),
        "crossed": int((group["travelled_m"] >= distance - 1e-9).sum()),
        "stuck": int(group["stuck"].sum()),
        "fell": int(group["fell"].sum()),
        "mean_speed_mps": float(group["mean_speed_mps"].mean()),
        "max_abs_roll_deg": float(group["max_abs_roll_deg"].mean()),
        "max_abs_pitch_deg": float(group["max_abs_pitch_deg"].mean()),
    }


def load_run(
    out_dir: Path, foot: str, planner: str, seed: int, alpha_d: float | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A stored run's per-tick log and footholds (``alpha_d``: a sweep run's value)."""
    stem = Condition(foot, planner, seed, alpha_d).stem
    log = pd.read_csv(Path(out_dir) / f"{stem}_log.csv.gz")
    footholds = pd.read_csv(Path(out_dir) / f"{stem}_footholds.csv")
    return log, footholds


def experiment_metadata(profile, checkpoint: Path | None) -> dict[str, Any]:
    """Notebook 06's run metadata: the checkpoint file's hash (the runs' key) and its weights'
    SHA-256 (``model_sha256``: the network the CNN walked with; None without a network)."""
    walked = checkpoint is not None and Path(checkpoint).is_file()
    return run_metadata(
        profile,
        checkpoint_sha256=_file_hash(checkpoint),
        model_sha256=model_sha256(checkpoint) if walked else None,
    )
