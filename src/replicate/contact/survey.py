"""J_e against grip (issue 41, item 4): does the cost model's terrain term predict how well a
foothold holds a loaded sole?

For each foot of :data:`SURVEY_FEET` (the walk's three feet and the cost model's rigid soles of
ball, flat, soft and two unseen feet), cells are drawn **stratified over J_e levels**
(:func:`stratified_draw`: equal numbers from each of :data:`STRATA` equal-width bins of the label
scale 0..254, the shortfall of sparse bins drawn from the others) from two sources, half each:

- ``test``: test-split patches of the network's dataset (the terrain the network was scored on);
- ``platform``: 40 x 40 patches of platform v3 layouts (:func:`platform_patches`), true terrain
  under a hip at a random place of the measured section, the bench then standing on the layout's
  own 1 cm heightfield (``terrain=``, as the walk builds it).

A cell qualifies when the bench's terrain (:data:`~replicate.contact.bench.HALF_EXTENT` around
the footprint's centre) lies inside its patch (:func:`interior_cells`). At every drawn cell:
``j_e``, eq. 6 times ``a_e`` on the label scale [levels] (:func:`j_e_levels`, as the walks'
per-step measures), the network's expected class (``cnn_class``, the CNN planner's cost without
the distance term), and :func:`~replicate.contact.bench.grip_margin` in each engine at each mu.
:func:`rank_correlations` gives Spearman's rho of ``j_e`` and ``cnn_class`` against
``slide_ratio`` and ``tip_moment_nm`` per foot, engine and mu, with 95 % percentile-bootstrap
intervals over cells. A sole that held the bench's cap has ``inf``: ranked above every finite
value (Spearman's ranks need no finite value). High J_e is a poor fit, so the premise predicts
a **negative** rho.

The survey is stored one row per (cell, engine, mu) in ``figures/<profile>/grip_cells.csv``
(:data:`CELLS_TABLE`), rewritten atomically after every batch, so that an interrupted survey
resumes (:func:`run_survey`); ``python -m replicate.contact.survey --profile grip`` runs it on
Ray, notebook 08 in a process pool.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from replicate.contact.bench import ENGINES, HALF_EXTENT, footprint_centre, grip_margin
from replicate.contact.checks import foot_label
from replicate.contact.ranks import CORRELATIONS, rank_correlations
from replicate.cost import CostWeights, cost_from_fit, fit_terrain
from replicate.environ import exit_with_parent, simulation_processes
from replicate.foot import BALL, FLAT, SOFT, FootShape, get_foot
from replicate.labels import MAX_LEVEL, LabelSpec
from replicate.paths import data_dir, dataset_dir, figures_dir
from replicate.planner import CnnPlanner, OraclePlanner
from replicate.progress import progress_bar
from replicate.shards import Dataset
from replicate.sim.steps import terrain_patch
from replicate.sim.world import Heightfield, measured_section, platform
from replicate.storage import atomic_write_bytes

__all__ = [
    "CELLS_TABLE",
    "CORRELATIONS",
    "CORRELATIONS_TABLE",
    "SOURCES",
    "STRATA",
    "SURVEY_FEET",
    "SurveyCell",
    "cells_path",
    "draw_cells",
    "evaluate_task",
    "interior_cells",
    "j_e_levels",
    "platform_patches",
    "rank_correlations",
    "run_survey",
    "stratified_draw",
    "survey_engines",
    "survey_frictions",
    "survey_inputs",
    "survey_of_profile",
    "survey_sources",
    "survey_tasks",
]

#: The surveyed feet: the walk's three (their simulated models) and the cost model's rigid soles
#: of ball, flat, soft and two unseen feet, (1.2, 0) and the saddle (-1.2, 2.4).
SURVEY_FEET: tuple[str | FootShape, ...] = (
    "ball",
    "flat",
    "soft",
    BALL,
    FLAT,
    SOFT,
    FootShape(1.2, 0.0),
    FootShape(-1.2, 2.4),
)
#: Where the cells come from.
SOURCES = ("test", "platform")
#: Equal-width bins of the label scale the draw is stratified over.
STRATA = 8
#: The stored survey, one row per (cell, engine, mu), under ``figures/<profile>/``.
CELLS_TABLE = "grip_cells.csv"
#: Its rank correlations (:func:`rank_correlations`), beside it.
CORRELATIONS_TABLE = "grip_correlations.csv"
#: A platform patch's hip: height above the terrain under it [m] and lateral range [m].
PATCH_HIP_HEIGHT, PATCH_HIP_Y = 0.5, 0.25


@dataclass(frozen=True)
class SurveyCell:
    """A drawn cell: its foot, source, patch (index into its source), cell and costs."""

    foot: str
    source: str
    patch: int
    i: int
    j: int
    j_e: float
    cnn_class: float


def _shape(foot: str | FootShape) -> FootShape:
    return foot if isinstance(foot, FootShape) else get_foot(foot)


def _split(value: str, allowed: tuple, what: str) -> list:
    items = [v.strip() for v in value.split(",") if v.strip()]
    if not items:
        raise ValueError(f"{what} {value!r}: name at least one")
    return items if not allowed else [_allowed(v, allowed, what) for v in items]


def _allowed(value: str, allowed: tuple, what: str) -> str:
    if value not in allowed:
        raise ValueError(f"{what} {value!r}: choose from {allowed}")
    return value


def survey_engines(profile) -> list[str]:
    """The profile's bench engines (``grip_engines``)."""
    return _split(profile.grip_engines, ENGINES, "grip_engines")


def survey_frictions(profile) -> list[float]:
    """The profile's Coulomb coefficients of the survey (``grip_frictions``)."""
    try:
        values = [float(v) for v in _split(profile.grip_frictions, (), "grip_frictions")]
    except ValueError:
        raise ValueError(
            f"grip_frictions {profile.grip_frictions!r}: comma-separated numbers > 0"
        ) from None
    if any(not v > 0 for v in values):
        raise ValueError(f"grip_frictions must be > 0, got {values}")
    return values


def j_e_levels(patch: np.ndarray, foot: str | FootShape, spec: LabelSpec, resolution: float):
    """``a_e J_e`` (eq. 6) of every candidate cell of ``patch`` on the label scale [levels, not
    rounded]: the walks' per-step yardstick (:func:`replicate.sim.steps.cell_measures`)."""
    shape = _shape(foot)
    fit = fit_terrain(np.asarray(patch, dtype=float), FLAT, resolution)
    return spec.scale(spec.alpha_e * cost_from_fit(fit, shape, CostWeights(), spec.normalisers))


def interior_cells(shape: tuple[int, int], foot: str | FootShape, resolution: float) -> np.ndarray:
    """Mask of the cells whose bench terrain (:data:`HALF_EXTENT` around the footprint's centre)
    lies inside a patch of ``shape``: no edge-repeated heights under the bench."""
    x, y = footprint_centre((0, 0), shape, resolution, _shape(foot))
    i, j = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    half = [(n - 1) * resolution / 2 for n in shape]  # the outer cells' centres
    inside_x = np.abs(x + i * resolution) + HALF_EXTENT[0] <= half[0] + 1e-9
    return inside_x & (np.abs(y + j * resolution) + HALF_EXTENT[1] <= half[1] + 1e-9)


def stratified_draw(
    levels: np.ndarray, count: int, rng: np.random.Generator, strata: int = STRATA
) -> np.ndarray:
    """Indices of ``count`` of the finite ``levels`` (without replacement), equal numbers from
    each of ``strata`` equal-width bins of 0..254 as far as a bin holds them, the shortfall of
    sparse bins drawn at random from the others (when ``count`` is smaller than the bins that
    hold cells, which bins give one is random); all of them when there are fewer."""
    levels = np.asarray(levels, dtype=float)
    valid = np.flatnonzero(np.isfinite(levels))
    if count >= len(valid):
        return np.sort(valid)
    bins = np.minimum((levels[valid] / (MAX_LEVEL + 1e-9) * strata).astype(int), strata - 1)
    members = [rng.permutation(valid[bins == b]) for b in range(strata)]
    taken = [0] * strata
    remaining = count
    while remaining:
        open_bins = [b for b in range(strata) if taken[b] < len(members[b])]
        open_bins = [open_bins[k] for k in rng.permutation(len(open_bins))]  # no bin first
        share = max(1, remaining // len(open_bins))
        for b in open_bins:
            extra = min(share, len(members[b]) - taken[b], remaining)
            taken[b] += extra
            remaining -= extra
            if not remaining:
                break
    return np.sort(np.concatenate([m[:t] for m, t in zip(members, taken, strict=True)]))


def platform_patches(
    count: int, seed: int, layouts: int = 10, resolution: float = 0.02, cells: int = 40
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` patches of platform v3 (:func:`~replicate.sim.world.platform`, layouts
    ``0 .. layouts - 1`` in turn): the true terrain under a hip :data:`PATCH_HIP_HEIGHT` above
    the ground at a uniform place of the measured section (clear of its ends by the patch's half
    side) within :data:`PATCH_HIP_Y` of the centre line, heights relative to the hip. Returns the
    patches ``(count, cells, cells)`` and the hips ``(count, 4)``: layout, x, y, z."""
    rng = np.random.default_rng([seed, 41])
    start, end = measured_section()
    margin = cells * resolution / 2
    hips = np.empty((count, 4))
    out = np.empty((count, cells, cells))
    for n in range(count):
        layout = n % layouts
        x = rng.uniform(start + margin, end - margin)
        y = rng.uniform(-PATCH_HIP_Y, PATCH_HIP_Y)
        field = _platform(layout)
        z = float(field.height_at(np.array(x), np.array(y))) + PATCH_HIP_HEIGHT
        hips[n] = (layout, x, y, z)
        out[n] = terrain_patch(field, hips[n, 1:], cells, resolution)
    return out, hips


@functools.lru_cache(maxsize=4)
def _platform(layout: int) -> Heightfield:
    return platform(int(layout))


def _map_frame(layout: int, hip: Sequence[float]) -> Heightfield:
    """Layout ``layout``'s 1 cm heightfield in the frame of the patch under ``hip``."""
    field = _platform(layout)
    origin = (field.origin[0] - hip[0], field.origin[1] - hip[1])
    return Heightfield(field.heights - hip[2], field.resolution, origin)


def draw_cells(
    foot: str | FootShape,
    count: int,
    sources: dict[str, np.ndarray],
    spec: LabelSpec,
    classes: Callable[[np.ndarray, FootShape], np.ndarray],
    seed: int,
    resolution: float = 0.02,
) -> list[SurveyCell]:
    """``count`` cells of ``foot``, half from each source of ``sources`` (name -> patches
    ``(n, sx, sy)``), stratified over J_e levels within a source (:func:`stratified_draw`) over
    the interior cells of every patch; ``classes(patches, foot)`` gives the network's expected
    class maps."""
    label = foot_label(foot)
    shape = _shape(foot)
    out = []
    for k, (source, patches) in enumerate(sources.items()):
        want = count // len(sources) + (1 if k < count % len(sources) else 0)
        if not len(patches) or not want:
            continue
        inside = interior_cells(patches.shape[1:], shape, resolution)
        levels = np.stack([j_e_levels(p, shape, spec, resolution) for p in patches])
        levels = np.where(inside[None], levels, np.nan)
        rng = np.random.default_rng([seed, k, *_foot_key(label)])
        chosen = stratified_draw(levels.ravel(), want, rng)
        n, i, j = np.unravel_index(chosen, levels.shape)
        cnn = classes(patches[np.unique(n)], shape)
        where = {p: r for r, p in enumerate(np.unique(n))}
        for a, b, c in zip(n, i, j, strict=True):
            cost = float(cnn[where[a]][b, c])
            out.append(
                SurveyCell(label, source, int(a), int(b), int(c), float(levels[a, b, c]), cost)
            )
    return out


def _foot_key(label: str) -> list[int]:
    return list(label.encode())


def survey_sources(profile, dataset: Path) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The survey's patches: ``grip_patches`` test patches of the dataset at ``dataset`` and
    as many platform v3 patches (:func:`platform_patches`); returns them by source and the
    platform patches' hips."""

    test, _ = Dataset(dataset).patches("test", profile.grip_patches, {"flat": (0.0, 0.0)})
    plat, hips = platform_patches(profile.grip_patches, profile.seed)
    return {"test": np.asarray(test, dtype=float), "platform": plat}, hips


def survey_tasks(profile, checkpoint: Path, dataset: Path) -> list[_Task]:
    """The survey of ``profile``: :data:`SURVEY_FEET` x ``grip_cells`` cells
    (:func:`draw_cells`, the label spec and network of ``checkpoint``) x the profile's engines
    x its frictions, in that order."""

    spec = OraclePlanner.from_checkpoint(checkpoint).spec
    network = CnnPlanner.from_checkpoint(checkpoint)
    sources, hips = survey_sources(profile, dataset)

    def classes(patches: np.ndarray, foot: FootShape) -> np.ndarray:
        return network.cost_maps(patches, [foot] * len(patches))

    tasks = []
    for foot in SURVEY_FEET:
        cells = draw_cells(foot, profile.grip_cells, sources, spec, classes, profile.seed)
        for cell in cells:
            patch = sources[cell.source][cell.patch]
            hip = tuple(float(v) for v in hips[cell.patch]) if cell.source == "platform" else None
            for engine in survey_engines(profile):
                for mu in survey_frictions(profile):
                    tasks.append(_Task(cell, engine, mu, patch, hip))
    return tasks


def survey_inputs(profile) -> tuple[Path, Path]:
    """The network and dataset a profile's survey draws with: a study profile's committed
    network (``platform_network``: :func:`replicate.study.study_checkpoint`) and that profile's
    dataset, or the profile's own ``data/<profile>/model/best.pt`` and dataset."""
    from replicate.study import study_checkpoint

    if profile.platform_network:
        checkpoint = study_checkpoint(profile)
        return checkpoint, dataset_dir(profile.platform_network)
    return data_dir(profile.name) / "model" / "best.pt", dataset_dir(profile.name)


def survey_of_profile(
    profile, submit: Callable | None = None, limit: int | None = None, progress: bool = True
) -> tuple[pd.DataFrame, Path]:
    """Run (or resume) ``profile``'s survey (:func:`survey_tasks`, :func:`run_survey` with
    ``grip_workers`` processes or ``submit``) and write its rank correlations
    (:func:`rank_correlations`) beside the cells; returns the cells table and its path."""
    checkpoint, dataset = survey_inputs(profile)
    for path, what in ((checkpoint, "network"), (dataset, "dataset")):
        if path is None or not Path(path).exists():
            raise FileNotFoundError(
                f"the survey's {what} {path} is missing: make reproduce PROFILE="
                f"{profile.platform_network or profile.name} first"
            )
    path = cells_path(profile.name)
    tasks = survey_tasks(profile, checkpoint, dataset)
    table = run_survey(tasks, path, profile.grip_workers, submit, progress, limit)
    correlations = rank_correlations(table, seed=profile.seed)
    atomic_write_bytes(
        path.with_name(CORRELATIONS_TABLE), correlations.to_csv(index=False).encode()
    )
    return table, path


def cells_path(profile_name: str) -> Path:
    """``figures/<profile>/grip_cells.csv``."""

    return figures_dir(profile_name) / CELLS_TABLE


# ----------------------------------------------------------------------------- running


@dataclass(frozen=True)
class _Task:
    cell: SurveyCell
    engine: str
    mu: float
    patch: np.ndarray
    hip: tuple[float, float, float, float] | None  # platform: layout, x, y, z

    @property
    def key(self) -> tuple:
        c = self.cell
        return (c.foot, c.source, c.patch, c.i, c.j, self.engine, round(self.mu, 6))


def _foot_of(label: str) -> str | FootShape:
    for foot in SURVEY_FEET:
        if foot_label(foot) == label:
            return foot
    raise ValueError(f"unknown survey foot {label!r}")


def evaluate_task(task: _Task) -> dict:
    """One survey task's row: the cell, engine, mu and its :func:`grip_margin`."""
    terrain = None if task.hip is None else _map_frame(int(task.hip[0]), task.hip[1:])
    result = grip_margin(
        task.patch,
        (task.cell.i, task.cell.j),
        _foot_of(task.cell.foot),
        engine=task.engine,
        mu=task.mu,
        terrain=terrain,
    )
    return {
        **task.cell.__dict__,
        "engine": task.engine,
        "mu": task.mu,
        "slide_ratio": result.slide_ratio,
        "slide_direction_deg": result.slide_direction_deg,
        "tip_moment_nm": result.tip_moment_nm,
        "tip_axis": result.tip_axis,
        "contacts": result.contacts,
        "settle_m": result.settle_m,
        "load_n": result.load_n,
    }


KEY_COLUMNS = ("foot", "source", "patch", "i", "j", "engine", "mu")


def _stored(path: Path) -> pd.DataFrame:
    if not path.is_file():
        return pd.DataFrame()
    try:
        return pd.read_csv(path)
    except (pd.errors.ParserError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not a readable survey table ({err}); restore it") from None


def _write(path: Path, rows: Iterable[dict]) -> None:
    table = pd.DataFrame(list(rows))
    if len(table):
        table = table.sort_values(list(KEY_COLUMNS), kind="stable", ignore_index=True)
    atomic_write_bytes(path, table.to_csv(index=False).encode())


def run_survey(
    tasks: list[_Task],
    path: Path,
    workers: int = 2,
    submit: Callable | None = None,
    progress: bool = True,
    limit: int | None = None,
) -> pd.DataFrame:
    """Every task's grip (:func:`evaluate_task`), the rows already in ``path`` reused (matched on
    :data:`KEY_COLUMNS`); ``path`` rewritten atomically after each finished cell. ``submit``:
    an alternative executor (Ray's, :mod:`replicate.contact.__main__`) as a function of
    (tasks, on_done); a process pool of ``workers`` by default."""

    path = Path(path)
    stored = _stored(path)
    rows = {}
    if len(stored):
        for row in stored.to_dict(orient="records"):
            key = tuple(row[c] if c != "mu" else round(float(row[c]), 6) for c in KEY_COLUMNS)
            rows[key] = row
    todo = [t for t in tasks if t.key not in rows][:limit]
    bar = progress_bar(total=len(todo), desc="grip bench", unit="cell", disable=not progress)

    def on_done(task: _Task, row: dict) -> None:
        rows[task.key] = row
        _write(path, rows.values())
        bar.update()

    try:
        if todo and submit is not None:
            submit(todo, on_done)
        elif todo:
            with (
                simulation_processes(),
                ProcessPoolExecutor(
                    max(1, min(workers, len(todo))),
                    mp_context=mp.get_context("spawn"),
                    initializer=exit_with_parent,
                ) as pool,
            ):
                futures = {pool.submit(evaluate_task, t): t for t in todo}
                for future in as_completed(futures):
                    on_done(futures[future], future.result())
    finally:
        bar.close()
    wanted = {t.key for t in tasks}
    table = pd.DataFrame([row for key, row in rows.items() if key in wanted])
    return table.sort_values(list(KEY_COLUMNS), kind="stable", ignore_index=True)
