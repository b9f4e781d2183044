"""The paper's planner (Sec. IV-A, eq. 1): the network's expected cost on the fractional class
index, smoothed, plus eq. 2's distance term. PyTorch is imported when a network runs or is
loaded, not with this module: :class:`replicate.planner.onnx.OnnxPlanner`, its ONNX Runtime
subclass, plans without it."""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from replicate.backends import (
    OUTPUT_TOLERANCE,
    check_backend,
    checkpoint_settings,
    onnx_session,
    read_metadata,
)
from replicate.cost import ALPHA_D, SMOOTHING, check_nominal
from replicate.foot import FootShape
from replicate.kinematics.model import check_leg
from replicate.maps import check_heights, mirror_map
from replicate.monotone import MonotoneMap
from replicate.planner.common import (
    COST_RULES,
    TRAINED_FOOTPRINT,
    FootholdChoice,
    _check_many,
    _Planner,
    check_cost_rule,
    check_height_range,
    expected_classes,
)
from replicate.rebalance import ClassTable

if TYPE_CHECKING:
    import torch

__all__ = ["CnnPlanner", "OnnxPlanner", "onnx_planner"]


class CnnPlanner(_Planner):
    """The paper's planner: the network's expected cost, smoothed, plus the distance term.

    ``height_range``: the ``(min, max)`` hip-relative heights [m] the network was trained on.
    Cells outside it are infeasible (``inf`` cost): the network has never seen such heights and
    would extrapolate (a hole 1 km deep would look like ordinary ground); the network reads them
    clipped to the range, so that their neighbours still see a drop or a wall. ``None`` (the
    constructor's default) checks nothing. :meth:`from_checkpoint` takes the range the
    checkpoint records (``"height_range"``, over its training inputs), else the physical
    :func:`reachable_height_range`.

    ``cost_rule``: how class probabilities become a cost map, one of :data:`COST_RULES`
    (:func:`expected_classes`): the expected class index over the feasible classes, renormalised
    (default), the older expectation over every class index, or the feasible expectation through
    ``calibration`` (``"calibrated"``; :meth:`from_checkpoint` reads the checkpoint's).

    ``threads``: PyTorch's intra-op threads while the network runs (set for the call, then
    restored). One by default: at batch 1 a second thread gains little on an idle 2-core CPU and
    costs up to 100x when another process holds the other core (environment.md, "Planning
    latency"); ``None`` leaves PyTorch's own setting.

    ``network_ms``: the wall time [ms] of the network (:meth:`probabilities`) in the latest
    :meth:`cost_maps` call, the rest of a :meth:`plan` being the inputs' filling, eq. 9's cost on
    the class index and eq. 1's selection (the walk logs both per step); ``None`` before any.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        table: ClassTable,
        resolution: float = 0.02,
        alpha_d: float = ALPHA_D,
        patch_cells: int = 40,
        eager: torch.nn.Module | None = None,
        smoothing: int = SMOOTHING,
        height_range: tuple[float, float] | None = None,
        threads: int | None = 1,
        cost_rule: str = COST_RULES[0],
        calibration: MonotoneMap | None = None,
    ) -> None:
        self.model = model.eval()
        self.eager = eager  # the eager network behind an optimised ``model``, when known
        self._configure(
            table,
            resolution=resolution,
            alpha_d=alpha_d,
            patch_cells=patch_cells,
            smoothing=smoothing,
            height_range=height_range,
            threads=threads,
            cost_rule=cost_rule,
            calibration=calibration,
        )

    def _configure(
        self,
        table: ClassTable,
        resolution: float = 0.02,
        alpha_d: float = ALPHA_D,
        patch_cells: int = 40,
        smoothing: int = SMOOTHING,
        height_range: tuple[float, float] | None = None,
        threads: int | None = 1,
        cost_rule: str = COST_RULES[0],
        calibration: MonotoneMap | None = None,
    ) -> None:
        """Check and keep everything but the network (shared with the ONNX planner)."""
        if not isinstance(table, ClassTable):
            raise TypeError(f"table must be a ClassTable, got {type(table).__name__}")
        integral = isinstance(patch_cells, int | float | np.integer) and not isinstance(
            patch_cells, bool
        )
        if not integral or not math.isfinite(patch_cells) or patch_cells != int(patch_cells):
            raise ValueError(f"patch_cells must be a whole number of cells, got {patch_cells!r}")
        if patch_cells < 1:
            raise ValueError(f"patch_cells must be positive, got {patch_cells!r}")
        patch_cells = int(patch_cells)
        self._set_selection(resolution, alpha_d, smoothing)
        self.height_range = check_height_range(height_range)
        self.table = table
        self.patch_cells = patch_cells
        if threads is not None and (not isinstance(threads, int) or threads < 1):
            raise ValueError(f"threads must be a positive int or None, got {threads!r}")
        self.threads = threads
        self.cost_rule = check_cost_rule(cost_rule)
        if calibration is not None and not isinstance(calibration, MonotoneMap):
            raise TypeError(f"calibration must be a MonotoneMap, got {type(calibration).__name__}")
        if self.cost_rule == "calibrated" and calibration is None:
            raise ValueError(
                "cost_rule 'calibrated' needs a calibration: this checkpoint carries none "
                "(replicate.calibration.calibrate_checkpoint fits one on its validation split)"
            )
        self.calibration = calibration
        self.network_ms: float | None = None

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, optimise: bool = True, backend: str | None = None, **selection
    ) -> CnnPlanner:
        """A planner from a ``best.pt``, its network run by ``backend`` (one of
        :data:`replicate.backends.BACKENDS`; environment.md, "Planning latency"):

        - ``"onnxruntime"`` (the default): :class:`OnnxPlanner` on ``best.onnx`` beside the
          checkpoint, exported when missing or stale and checked against the eager network
          (:func:`onnx_planner`); TorchScript, with a warning that
          names the reason, when ONNX Runtime cannot run it;
        - ``"torchscript"``: the frozen TorchScript graph (the fallback, and the reference for
          the speed);
        - ``"eager"``: the network as trained (the reference for the outputs); so is
          ``optimise=False``, the older spelling.

        Its ``height_range`` is the checkpoint's (the training inputs' ``[min, max]``), else
        :func:`reachable_height_range`; a ``height_range`` keyword overrides both. Its
        ``calibration`` is the checkpoint's (``"calibration"``), when it carries one.
        """
        # PyTorch (2-3 s to import) is loaded here, when a network is: a planner on best.onnx
        # (OnnxPlanner, load_planner's committed network) needs none of it.
        from replicate.checkpoint import load_checkpoint, model_from_checkpoint
        from replicate.model import optimise_for_inference

        backend = check_backend(backend, optimise)
        if backend == "onnxruntime":
            return onnx_planner(path, **selection)
        ckpt = load_checkpoint(path)
        model = model_from_checkpoint(ckpt)
        settings = checkpoint_settings(ckpt, path)
        table = settings.pop("table")
        if settings["calibration"] is None:
            del settings["calibration"]
        for key, value in settings.items():
            selection.setdefault(key, value)
        net = optimise_for_inference(model) if backend == "torchscript" else model
        return cls(net, table, patch_cells=model.config.patch_cells, eager=model, **selection)

    @property
    def backend(self) -> str:
        """What runs the network: ``"torchscript"`` (a frozen graph) or ``"eager"``."""
        import torch

        return "torchscript" if isinstance(self.model, torch.jit.ScriptModule) else "eager"

    def cost_maps(self, elevations: np.ndarray, feet: Sequence[FootShape]) -> np.ndarray:
        """Batched expected-class maps ``(N, 40, 40)`` of N maps (LF frame), one foot each, by
        ``cost_rule``; ``inf`` where the infeasible class is the most likely, the cell is missing
        or its height lies outside ``height_range``."""
        maps = np.asarray(elevations, dtype=np.float32)
        n = self.patch_cells
        if maps.ndim != 3 or maps.shape[1:] != (n, n):
            raise ValueError(f"the network takes {n} x {n} maps, got shape {maps.shape[1:]}")
        if len(feet) != len(maps):
            raise ValueError(f"{len(maps)} maps but {len(feet)} feet")
        for foot in feet:
            if (foot.length, foot.width) != TRAINED_FOOTPRINT:
                raise ValueError(
                    f"the network was trained on the {TRAINED_FOOTPRINT[0]} x "
                    f"{TRAINED_FOOTPRINT[1]} m footprint, not {foot.length} x {foot.width} m: it "
                    "cannot score another sole's length or width (the oracle, "
                    "load_planner('oracle'), computes the analytic cost of any footprint)"
                )
            if not foot.within_trained_range:
                warnings.warn(
                    f"foot (C_p, C_r) = ({foot.cp}, {foot.cr}) lies outside the trained range "
                    "[-2.4, 2.4]^2: the network is extrapolating",
                    stacklevel=3,
                )
        missing = np.isnan(maps)
        if self.height_range is not None:
            lo, hi = self.height_range
            outside = ~missing & ((maps < lo) | (maps > hi))
            with warnings.catch_warnings():  # a map wholly missing or outside: all-NaN median
                warnings.simplefilter("ignore", RuntimeWarning)
                median = np.nanmedian(np.where(outside, np.nan, maps), axis=(1, 2), keepdims=True)
            maps = np.clip(maps, lo, hi)  # NaN stays NaN
        else:
            outside = np.zeros_like(missing)
            median = np.nanmedian(maps, axis=(1, 2), keepdims=True)
        filled = np.where(missing, median, maps)
        filled = np.ascontiguousarray(np.nan_to_num(filled, nan=0.0), dtype=np.float32)[:, None]
        f = np.array([[foot.cp, foot.cr] for foot in feet], dtype=np.float32).reshape(-1, 2)
        start = time.perf_counter()
        p = self.probabilities(filled, f)
        self.network_ms = (time.perf_counter() - start) * 1e3
        costs = expected_classes(p, self.cost_rule, self.calibration)
        return np.where(missing | outside, np.inf, costs)

    def probabilities(self, elevations: np.ndarray, feet: np.ndarray) -> np.ndarray:
        """Class probabilities ``(N, C, H, W)`` of the network's inputs: elevations
        ``(N, 1, H, W)`` float32 without NaN (missing cells filled), feet ``(N, 2)`` float32."""
        import torch

        x, f = torch.from_numpy(elevations), torch.from_numpy(feet)
        previous = torch.get_num_threads()
        if self.threads is not None and self.threads != previous:
            torch.set_num_threads(self.threads)
        try:
            with torch.inference_mode():
                return torch.softmax(self.model(x, f), dim=1).numpy()
        finally:
            if torch.get_num_threads() != previous:
                torch.set_num_threads(previous)

    def cost_map(self, elevation: np.ndarray, foot: FootShape) -> np.ndarray:
        return self.cost_maps(elevation[None], [foot])[0]

    def plan_many(
        self,
        elevations: Sequence[np.ndarray],
        nominals: Sequence[tuple[int, int]],
        foot: FootShape,
        legs: Sequence[str],
    ) -> list[FootholdChoice]:
        _check_many(elevations, nominals, legs)
        if not len(elevations):
            return []
        elevations = [check_heights(e) for e in elevations]
        nominals = [check_nominal(e.shape, n) for e, n in zip(elevations, nominals, strict=True)]
        for leg in legs:
            check_leg(leg)
        mirrored = np.stack([mirror_map(e, leg) for e, leg in zip(elevations, legs, strict=True)])
        costs = self.cost_maps(mirrored, [foot] * len(mirrored))
        return [
            self._select(elevation, nominal, leg, cost)
            for elevation, nominal, leg, cost in zip(elevations, nominals, legs, costs, strict=True)
        ]


class OnnxPlanner(CnnPlanner):
    """:class:`CnnPlanner` on an exported ``best.onnx``, run by ONNX Runtime, without PyTorch;
    everything it needs is in the file (:func:`replicate.export.export_onnx`). ``threads``: ONNX
    Runtime's intra-op threads, one by default (environment.md, "Planning latency"; ``None``:
    ONNX Runtime's own, one per core). ``eager``: the network it was exported from when known
    (:func:`onnx_planner` sets it), else ``None``. ``selection``: :class:`CnnPlanner`'s
    keywords, each defaulting to the file's."""

    backend = "onnxruntime"

    def __init__(self, path: str | Path, threads: int | None = 1, **selection) -> None:
        self.path = Path(path)
        self.metadata = read_metadata(self.path)
        meta = self.metadata
        height_range = meta["height_range"]
        selection.setdefault("height_range", None if height_range is None else tuple(height_range))
        selection.setdefault("alpha_d", meta["alpha_d"])
        selection.setdefault("smoothing", meta["smoothing"])
        selection.setdefault("resolution", meta["resolution"])
        if "cost_rule" in meta:
            selection.setdefault("cost_rule", meta["cost_rule"])
        if meta.get("calibration") is not None:
            selection.setdefault("calibration", MonotoneMap.from_dict(meta["calibration"]))
        selection.setdefault("patch_cells", meta["patch_cells"])
        self.model = None  # ONNX Runtime runs the graph
        self.eager = None
        self._configure(ClassTable.from_dict(meta["class_table"]), threads=threads, **selection)
        self.session = onnx_session(self.path, threads)

    def probabilities(self, elevations: np.ndarray, feet: np.ndarray) -> np.ndarray:
        return self.session.run(["probabilities"], {"elevation": elevations, "foot": feet})[0]

    def __getstate__(self) -> dict[str, Any]:
        """Pickled and deep-copied (``dataclasses.asdict`` of a walk's config) without the
        session, which cannot be: it is opened again from the file."""
        state = self.__dict__.copy()
        del state["session"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.session = onnx_session(self.path, self.threads)


def onnx_planner(checkpoint: str | Path, **selection) -> CnnPlanner:
    """The default CNN planner of a ``best.pt``: :class:`OnnxPlanner` on ``best.onnx`` beside it,
    exported first (:func:`replicate.export.export_onnx`, atomically) when missing or stale
    (:func:`replicate.export.is_current`), then checked against the eager network
    (:func:`replicate.export.probability_gap` <= :data:`~replicate.backends.OUTPUT_TOLERANCE`).
    If any of it fails (``onnxruntime`` or ``onnx`` missing or broken, the folder read-only, a
    larger gap), the frozen TorchScript planner, with a ``RuntimeWarning`` that names the
    reason. ``selection``: :class:`CnnPlanner`'s keywords (``threads`` is the runtime's intra-op
    threads either way)."""
    from replicate.export import export_onnx, is_current, probability_gap  # PyTorch's exporter

    reference = CnnPlanner.from_checkpoint(checkpoint, backend="eager")
    if reference.calibration is not None:  # the checkpoint's, as the other backends take it
        selection.setdefault("calibration", reference.calibration)
    # A bad keyword or value raises here, as on the other backends, not as a fallback.
    CnnPlanner(reference.model, reference.table, patch_cells=reference.patch_cells, **selection)
    path = Path(checkpoint).with_suffix(".onnx")
    try:
        if not is_current(path, reference):
            export_onnx(reference, path)
        planner = OnnxPlanner(path, **selection)
        gap = probability_gap(planner, reference)
        if not gap <= OUTPUT_TOLERANCE:
            raise ValueError(
                f"its probabilities differ from the eager network's by {gap:.1e} "
                f"(> {OUTPUT_TOLERANCE:.0e})"
            )
    except Exception as err:  # ONNX Runtime's own errors derive from Exception alone
        warnings.warn(
            f"{path}: ONNX Runtime cannot plan ({type(err).__name__}: {err}); falling back to "
            "TorchScript",
            RuntimeWarning,
            stacklevel=3,
        )
        return CnnPlanner.from_checkpoint(checkpoint, backend="torchscript", **selection)
    planner.eager = reference.eager
    return planner
