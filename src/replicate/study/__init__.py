"""The alpha_d study (notebook 07): a profile's platform runs as Ray tasks, on this machine or on
a cluster, with the results committed under ``figures/<profile>/``.

    python -m replicate.study --profile study [--address ADDRESS] [--workers N] [--limit N]

The study's runs are notebook 06's conditions of the profile (:func:`study_conditions`: the
primary alpha_d's feet x planners x seeds, and the sweep's alpha_d values x feet x the planners
with a distance term x seeds; the ``study`` profile: alpha_d in {5, 10, 20, 35, 70, 140} classes
per metre x {ball, flat, soft} x {cnn, oracle} x 20 seeds plus the baseline x 3 feet x 20 seeds,
780 walks, each seed on its own platform layout). Every run has notebook 06's key
(:func:`replicate.sim.experiment.run_key`), so a run is done once: it is reused when

- the committed table ``figures/<profile>/study_runs.csv`` has its key and its footholds table
  ``figures/<profile>/study_footholds/<stem>.csv.gz`` is there (a study resumes from what is
  committed, on any machine), or
- ``data/<profile>/platform/`` holds it (notebook 06's runs, or this study's on this machine), or
- another profile's committed study holds a run of the same key (:func:`walked_elsewhere`: the
  ``study`` profile's alpha_d 35 arm and the ``grip`` profile's mu 0.8 arm are the same walks),
  adopted with its footholds table.

Every other run is a Ray task (``num_cpus=1``, :data:`~replicate.environ.SIMULATION_ENVIRON`:
one BLAS/OpenMP thread and the AVX2 code paths on any CPU, as in the process pool) that walks
and hands its files' bytes back; the driver alone writes, each run once, atomically: the
three files of notebook 06 under ``data/<profile>/platform/`` (the same bytes as the process
pool's), the footholds table under ``figures/``, and the table, rewritten after every walk. A
task whose worker dies is retried (:data:`RETRIES`); an interrupted study resumes from what was
written.

Without ``--address`` the study starts a local Ray instance bound to 127.0.0.1
(:mod:`replicate.study.loopback`) with one worker per core (``--workers``) and no dashboard;
with it, it joins that cluster. The ``study`` profile's network is committed beside its results
(``figures/study/network/best.pt``, :func:`study_checkpoint`): adopted from
``data/default/model/best.pt`` when the study first starts, so that every run of the study, on
any machine, walks with the same network. ``make reproduce`` never needs Ray: notebook 07
only reads what is committed (:func:`collect_study`).
"""

from __future__ import annotations

import contextlib
import gzip
import io
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from replicate.checkpoint import save_network
from replicate.environ import SIMULATION_ENVIRON
from replicate.paths import data_dir, figures_dir
from replicate.profiles import PROFILES, get_profile
from replicate.progress import progress_bar
from replicate.sim.experiment import (
    Condition,
    RunFiles,
    conditions,
    friction_conditions,
    ground_conditions,
    run_key,
    slowest_first,
    stored_summary,
    sweep_conditions,
    terrain_seed,
    walk_files,
    write_run,
)
from replicate.sim.metrics import COMMON_DISTANCE, max_abs_within, step_means, walk_digest
from replicate.sim.walk import WalkConfig
from replicate.sim.world import PLATFORM_START
from replicate.storage import atomic_write_bytes
from replicate.study.loopback import LOOPBACK, bind_to_loopback, is_loopback

#: The committed table of a study, one row per run, under ``figures/<profile>/``.
STUDY_TABLE = "study_runs.csv"
#: The committed per-step footholds tables, one gzip CSV per run, under ``figures/<profile>/``.
FOOTHOLDS_DIR = "study_footholds"
#: How often Ray reruns a walk whose worker died (a system failure, not an error of the walk).
RETRIES = 3
#: How often a local Ray instance is started when it misses Ray's fixed 30 s start-up window.
START_TRIES = 3
#: Columns of a run's summary that time the machine, not the walk: they differ between two runs
#: of one walk (everything else is the same bytes on one machine).
TIMING_KEYS = (
    "planning_ms_median",
    "network_ms_median",
    "map_ms_median",
    "wall_time_s",
    "real_time_factor",
)
#: The footholds table's per-step timing columns [ms] (:data:`TIMING_KEYS`' per-step values).
TIMING_COLUMNS = ("map_ms", "planning_ms", "network_ms")


def study_conditions(profile) -> list[Condition]:
    """The study's runs: notebook 06's primary conditions, its alpha_d sweep's, and the friction
    study's platform runs and flat-ground controls (:func:`~replicate.sim.experiment.
    friction_conditions`, :func:`~replicate.sim.experiment.ground_conditions`: none unless the
    profile has a ``platform_friction_sweep`` or ``platform_ground_seeds``)."""
    return (
        conditions(profile)
        + sweep_conditions(profile)
        + friction_conditions(profile)
        + ground_conditions(profile)
    )


def table_path(profile) -> Path:
    return figures_dir(profile.name) / STUDY_TABLE


def footholds_path(profile, stem: str) -> Path:
    return figures_dir(profile.name) / FOOTHOLDS_DIR / f"{stem}.csv.gz"


def runs_dir(profile) -> Path:
    """``data/<profile>/platform/``: notebook 06's run files of the profile."""
    return data_dir(profile.name) / "platform"


def source_checkpoint(profile) -> Path:
    """The trained network a study adopts: ``data/<platform_network or profile>/model/best.pt``."""
    return data_dir(profile.platform_network or profile.name) / "model" / "best.pt"


def study_checkpoint(profile, adopt: bool = True) -> Path | None:
    """The study's network. A study of another profile's network (``platform_network``, the
    ``study`` profile's ``default``) commits it with its results,
    ``figures/<profile>/network/best.pt``, written from :func:`source_checkpoint` without its
    training state (:func:`~replicate.checkpoint.save_network`) when it is missing and
    ``adopt``; a profile's own runs (``platform_network`` empty: the smoke chain's
    tiny study) use its own ``data/<profile>/model/best.pt``. None when there is none and no
    planner of the study needs one (the oracle then uses the default class table);
    ``FileNotFoundError`` when the CNN planner is in the study and there is none."""
    source = source_checkpoint(profile)
    if profile.platform_network:
        network = figures_dir(profile.name) / "network" / "best.pt"
        if not network.is_file() and adopt and source.is_file():
            save_network(source, network)
    else:
        network = source
    if network.is_file():
        return network
    if "cnn" in {c.planner for c in study_conditions(profile)}:
        raise FileNotFoundError(
            f"the study's network {network} is missing"
            + (f" and so is {source} to adopt" if network != source else "")
            + f": train it first (make reproduce PROFILE={profile.platform_network or profile.name}"
            + ")"
        )
    return None


@dataclass
class Study:
    """A study's state: ``rows`` of the runs done (one per run, in condition order), ``todo``
    (condition, walk configuration, key) of the others, and ``stale``, committed rows whose key
    no longer matches their condition (made by other code or another network: redone), kept in
    ``stale_rows`` until their rerun replaces them (the committed table never loses a walk
    because the code moved on; notebook 07 draws them, marked stale, while no fresh row
    exists)."""

    profile: Any
    checkpoint: Path | None
    rows: dict[str, dict[str, Any]] = field(default_factory=dict)
    todo: list[tuple[Condition, WalkConfig, str]] = field(default_factory=list)
    stale: list[str] = field(default_factory=list)
    stale_rows: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return len(self.rows) + len(self.todo)

    def table(self, stale: bool = False) -> pd.DataFrame:
        """The rows done, in condition order (:func:`study_conditions`); with ``stale``, the
        committed stale rows not yet redone in their place, with a ``walk_digest`` from their
        footholds where the row has none (:func:`~replicate.sim.metrics.walk_digest`)."""
        order = [c.stem for c in study_conditions(self.profile)]
        rows = {**self.stale_rows, **self.rows} if stale else self.rows
        table = pd.DataFrame([rows[s] for s in order if s in rows])
        if len(table) and ("walk_digest" not in table or table["walk_digest"].isna().any()):
            digests = [
                row.get("walk_digest")
                if isinstance(row.get("walk_digest"), str)
                else walk_digest(load_footholds(self.profile, stem))
                for stem, row in ((s, rows[s]) for s in order if s in rows)
            ]
            table["walk_digest"] = digests
        return table


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """A committed study table (empty when there is none); a corrupt one raises, naming it."""
    path = Path(path)
    if not path.is_file():
        return pd.DataFrame()
    try:
        table = pd.read_csv(path, keep_default_na=False, na_values=[""])
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        problem = str(err)
    else:  # pandas reads rows longer than the header as an index: a damaged table
        if isinstance(table.index, pd.RangeIndex) and {"stem", "key"} <= set(table.columns):
            return table
        problem = "rows that do not match its header, or no stem and key columns"
    raise ValueError(f"{path} is not a readable study table ({problem}); restore it from git")


def _bool(value: Any) -> bool:
    return str(value).strip().lower() == "true" if isinstance(value, str) else bool(value)


def collect_study(profile, adopt: bool = True, record: bool = True) -> Study:
    """What of ``profile``'s study is done, without walking: committed rows whose key matches
    (and whose footholds table is there), then runs stored under ``data/`` (added to the
    committed table and footholds unless ``record`` is False); everything else is ``todo``."""
    checkpoint = study_checkpoint(profile, adopt=adopt)
    study = Study(profile, checkpoint)
    committed = read_table(table_path(profile))
    by_stem = (
        {str(r["stem"]): r for r in committed.to_dict(orient="records")} if len(committed) else {}
    )
    added = False
    elsewhere: dict[str, tuple[Any, dict[str, Any]]] | None = None
    for condition in study_conditions(profile):
        config, key = run_key(profile, condition, checkpoint)
        row = by_stem.get(condition.stem)
        if (
            row is not None
            and row.get("key") == key
            and footholds_path(profile, condition.stem).is_file()
        ):
            study.rows[condition.stem] = _typed(row)
            continue
        summary = stored_summary(runs_dir(profile), condition.stem, key)
        if summary is not None and record:
            folder = runs_dir(profile)
            files = RunFiles(
                summary,
                (folder / f"{condition.stem}_log.csv.gz").read_bytes(),
                (folder / f"{condition.stem}_footholds.csv").read_bytes(),
            )
            study.rows[condition.stem] = _commit_footholds(profile, condition, config, key, files)
            added = True
            continue
        if record:
            if elsewhere is None:
                elsewhere = walked_elsewhere(profile)
            if key in elsewhere:
                source, other = elsewhere[key]
                path = footholds_path(source, str(other["stem"]))
                atomic_write_bytes(footholds_path(profile, condition.stem), path.read_bytes())
                study.rows[condition.stem] = _typed({**other, "stem": condition.stem})
                added = True
                continue
        if row is not None:  # a committed row of an older key, kept until it is walked again
            study.stale.append(condition.stem)
            study.stale_rows[condition.stem] = _typed(row)
        study.todo.append((condition, config, key))
    if record and added:
        write_table(study)
    return study


def walked_elsewhere(profile) -> dict[str, tuple[Any, dict[str, Any]]]:
    """The runs other profiles' committed studies hold, by key: ``{key: (profile, row)}`` of
    every row of ``figures/<other>/study_runs.csv`` whose footholds table is committed. A key
    covers everything a walk depends on (:func:`~replicate.sim.experiment.run_key`), so a run of
    the same key is the same walk, whichever study walked it."""
    found: dict[str, tuple[Any, dict[str, Any]]] = {}
    for name in sorted(PROFILES):
        other = get_profile(name)
        if name == profile.name or not table_path(other).is_file():
            continue
        for row in read_table(table_path(other)).to_dict(orient="records"):
            if footholds_path(other, str(row["stem"])).is_file():
                found.setdefault(str(row["key"]), (other, row))
    return found


def _typed(row: dict[str, Any]) -> dict[str, Any]:
    """A row read back from the CSV with its flags as booleans."""
    for flag in ("fell", "stuck", "reached_1m", "crossed"):
        if flag in row:
            row[flag] = _bool(row[flag])
    return row


def study_row(
    profile, condition: Condition, config: WalkConfig, key: str, files: RunFiles
) -> dict[str, Any]:
    """A run's row of the study table: its summary (notebook 06's), the alpha_d it walked with
    and its terrain layout, the max |roll| and |pitch| over the first :data:`COMMON_DISTANCE`,
    whether it crossed, and the means of its per-step measures on the platform
    (:func:`~replicate.sim.metrics.step_means`)."""
    log = pd.read_csv(io.BytesIO(files.log), compression="gzip")
    footholds = pd.read_csv(io.BytesIO(files.footholds))
    summary = dict(files.summary)
    return {
        "stem": condition.stem,
        "key": key,
        **summary,
        "alpha_d": float(config.alpha_d),
        "friction": float(config.friction),
        "terrain": condition.terrain,
        "terrain_seed": terrain_seed(profile, condition.seed),
        "max_abs_roll_deg_1m": max_abs_within(log, "roll"),
        "max_abs_pitch_deg_1m": max_abs_within(log, "pitch"),
        "reached_1m": bool(summary["travelled_m"] >= COMMON_DISTANCE),
        "crossed": bool(summary["travelled_m"] >= profile.platform_distance - 1e-9),
        **{f"step_{k}": v for k, v in step_means(footholds, PLATFORM_START).items()},
    }


def _commit_footholds(
    profile, condition: Condition, config: WalkConfig, key: str, files: RunFiles
) -> dict[str, Any]:
    atomic_write_bytes(
        footholds_path(profile, condition.stem), gzip.compress(files.footholds, mtime=0)
    )
    return study_row(profile, condition, config, key, files)


def write_table(study: Study) -> Path:
    """The study's table, atomically (the rows done and the stale rows not yet redone, in
    condition order)."""
    path = table_path(study.profile)
    table = study.table(stale=True)
    atomic_write_bytes(path, table.to_csv(index=False).encode())
    return path


def load_footholds(profile, stem: str) -> pd.DataFrame:
    """A committed run's per-step footholds table."""
    return pd.read_csv(footholds_path(profile, stem), compression="gzip")


def record_run(study: Study, condition: Condition, config: WalkConfig, key: str, files: RunFiles):
    """The driver's write of one finished walk: notebook 06's three files, the committed
    footholds table and the table; a run already recorded raises (never written twice)."""
    if condition.stem in study.rows:
        raise RuntimeError(f"run {condition.stem} was already recorded: refusing to write it twice")
    write_run(runs_dir(study.profile), condition.stem, key, config, files)
    study.rows[condition.stem] = _commit_footholds(study.profile, condition, config, key, files)
    study.stale_rows.pop(condition.stem, None)
    write_table(study)
    return study.rows[condition.stem]


def connect(address: str | None = None, workers: int | None = None) -> None:
    """Join the Ray cluster at ``address``, or start a local instance on 127.0.0.1 with
    ``workers`` CPUs (default: every core) and no dashboard. Every task runs with one BLAS/OpenMP
    thread and the AVX2 code paths (:data:`~replicate.environ.SIMULATION_ENVIRON`), as the
    process pools' walks do, so that a run is the same walk on every node."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    runtime_env = {"env_vars": dict(SIMULATION_ENVIRON)}
    if address is None:
        bind_to_loopback()
        for attempt in range(START_TRIES):
            try:
                ray.init(
                    address="local",  # a new instance, even when a `ray start` cluster runs
                    num_cpus=workers or os.cpu_count() or 1,
                    include_dashboard=False,
                    _node_ip_address=LOOPBACK,
                    log_to_driver=False,
                    runtime_env=runtime_env,
                )
                return
            except Exception as err:  # Ray raises a bare Exception when its node is slow
                if "timed out during startup" not in str(err) or attempt == START_TRIES - 1:
                    raise
                stopped = stop_local_ray()
                warnings.warn(
                    f"the local Ray instance did not start within Ray's 30 s (a loaded "
                    f"machine?); stopped its {stopped} processes, starting it again "
                    f"({attempt + 2} of {START_TRIES})",
                    stacklevel=2,
                )
    else:
        if is_loopback(address):
            bind_to_loopback()
        ray.init(address=address, log_to_driver=False, runtime_env=runtime_env)


def stop_local_ray() -> int:
    """Stop the Ray processes this process started (a local instance whose start failed: Ray
    leaves its GCS, raylet and agents running); returns how many were stopped."""
    import psutil
    import ray

    package = os.path.dirname(ray.__file__)
    mine = []
    for child in psutil.Process().children(recursive=True):
        try:
            if any(package in part for part in child.cmdline()):
                mine.append(child)
        except psutil.Error:
            continue
    for child in mine:
        with contextlib.suppress(psutil.Error):
            child.terminate()
    _, alive = psutil.wait_procs(mine, timeout=10)
    for child in alive:
        with contextlib.suppress(psutil.Error):
            child.kill()
    ray.shutdown()
    return len(mine)


def walk_on_ray(
    todo: list[tuple[Condition, WalkConfig, str]],
    on_done: Callable[[Condition, WalkConfig, str, RunFiles], None],
    address: str | None = None,
    workers: int | None = None,
) -> list[tuple[str, str]]:
    """Run ``todo``'s walks as Ray tasks and hand each result to ``on_done`` in the driver as it
    arrives; returns (stem, error) of walks that raised (the others go on)."""
    import ray

    connect(address, workers)
    failed = []
    try:
        task = ray.remote(num_cpus=1, max_retries=RETRIES)(walk_files)
        pending = {
            task.options(name=f"walk:{condition.stem}").remote(config): (condition, config, key)
            for condition, config, key in todo
        }
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                condition, config, key = pending.pop(ref)
                try:
                    files = ray.get(ref)
                except ray.exceptions.RayError as err:
                    failed.append((condition.stem, str(err).splitlines()[0]))
                    continue
                on_done(condition, config, key, files)
    finally:
        ray.shutdown()
    return failed


def run_study(
    profile,
    address: str | None = None,
    workers: int | None = None,
    limit: int | None = None,
    progress: bool = True,
) -> Study:
    """Walk every run of ``profile``'s study not done yet (at most ``limit`` this time) on Ray,
    recording each as it arrives (:func:`record_run`); returns the study. Raises after the
    others are done if a walk raised, naming it."""

    study = collect_study(profile)
    # Seed by seed, so that a study stopped early (or committed partway) has the same seeds in
    # every arm; within a seed the slowest walks (soft, then flat feet) first.
    todo = sorted(study.todo, key=lambda item: (item[0].seed, slowest_first(item[0])))
    todo = todo[:limit] if limit is not None else todo
    if not todo:
        return study
    total = study.total
    bar = progress_bar(
        total=len(todo),
        desc=f"study walks ({len(study.rows)} of {total} done before)",
        unit="walk",
        disable=not progress,
    )

    def on_done(condition, config, key, files) -> None:
        row = record_run(study, condition, config, key, files)
        bar.set_postfix_str(
            f"{len(study.rows)}/{total}; last: {condition.stem} "
            f"{row['travelled_m']:.2f} m, {row['stop_reason']}",
            refresh=False,
        )
        bar.update()

    try:
        failed = walk_on_ray(todo, on_done, address=address, workers=workers)
    finally:
        bar.close()
        study.todo = [item for item in study.todo if item[0].stem not in study.rows]
    if failed:
        raise RuntimeError(
            f"{len(failed)} walk(s) of the study raised: "
            + "; ".join(f"{stem}: {error}" for stem, error in failed)
        )
    return study
