"""Evaluating the foothold network (paper Sec. IV-D, eq. 13, Fig. 8).

- Class metrics from a confusion matrix: accuracy, within-one-class accuracy, mean IoU, and the
  RMSE of eq. 13 in class units, ``sqrt(1/N_map sum_maps 1/(s_x s_y) sum_cells (pred - true)^2)``.
- Per foot, on the test split (trained feet) and the unseen-feet split; a finer sweep of feet
  between the grid points, labelled analytically on a few test patches.
- Foothold regret: on test patches, both cost maps on the planners' scale, the fractional class
  index (the labels through the class table, the network's expected class; infeasible ``inf``)
  through eq. 1's objective (:func:`replicate.cost.foothold_total`: the paper's 5 x 5 moving
  average plus ``a_d |p - p_n|``, a_d = 35 classes per metre) from the nominal foothold (the
  standing foot); regret = the analytic total at the network's choice minus the analytic optimum,
  in classes, with the distance between the two choices.
- Offline planner comparison (paper Sec. V, Fig. 9, Sec. VII-C): for each planner and foot, on
  the same patches, the analytic contact cost ``J_e`` (eq. 6) at the chosen foothold, its distance
  from the nominal foothold, how often the choice is kinematically infeasible (``J_K`` infinite)
  or no feasible cell was found; and each planner's median latency per map.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from replicate.cost import (
    ALPHA_D,
    SMOOTHING,
    CostNormalisers,
    argmin_cell,
    foothold_total,
    plan_or_fallback,
    terrain_cost,
)
from replicate.foot import FootShape
from replicate.kinematics import kinematic_cost, leg_kinematics, standing_pose
from replicate.kinematics.cost import kinematic_terms
from replicate.maps import position_cell
from replicate.model import FootholdNet
from replicate.rebalance import ClassTable
from replicate.shards import ShardArrays

__all__ = [
    "CHEAP_CLASSES",
    "ClassMetrics",
    "FootResult",
    "Regret",
    "confusion_matrix",
    "evaluate_by_foot",
    "foothold_regret",
    "latency_table",
    "metrics_from_confusion",
    "near_border_share",
    "nominal_cell",
    "offline_comparison",
    "planner_latency",
    "predict",
    "predict_grouped",
    "reweight_infeasible",
    "rmse_per_map",
    "sweep_rmse",
]


@dataclass(frozen=True)
class ClassMetrics:
    """Class metrics of a confusion matrix whose last class is the infeasible one."""

    accuracy: float
    within_one: float
    miou: float
    rmse: float  # eq. 13, class units
    feasible_accuracy: float  # accuracy on cells whose truth is feasible
    feasible_rmse: float  # eq. 13 on cells whose truth is feasible
    infeasible_recall: float  # truly infeasible cells predicted infeasible
    infeasible_precision: float  # cells predicted infeasible that truly are
    infeasible_as_cheap: float  # truly infeasible cells predicted in the 4 cheapest classes
    # share of the squared error (eq. 13's sum) on cells where one of truth and prediction is the
    # infeasible class and the other is not: the feasibility border's share of the RMSE
    border_error_share: float

    def as_dict(self) -> dict[str, float]:
        return {
            "accuracy": self.accuracy,
            "rmse": self.rmse,
            "within_one": self.within_one,
            "miou": self.miou,
            "feasible_accuracy": self.feasible_accuracy,
            "feasible_rmse": self.feasible_rmse,
            "infeasible_recall": self.infeasible_recall,
            "infeasible_precision": self.infeasible_precision,
            "infeasible_as_cheap": self.infeasible_as_cheap,
            "border_error_share": self.border_error_share,
        }


#: The cheapest classes: an infeasible cell predicted in one of them is the error a robot pays.
CHEAP_CLASSES = 4


def confusion_matrix(true: np.ndarray, pred: np.ndarray, n_classes: int) -> np.ndarray:
    """``(n, n)`` counts, rows = true class, columns = predicted class."""
    index = np.asarray(true, dtype=np.int64).ravel() * n_classes + np.asarray(pred).ravel()
    return np.bincount(index, minlength=n_classes * n_classes).reshape(n_classes, n_classes)


def _ratio(num: float, den: float) -> float:
    return float(num / den) if den > 0 else float("nan")


def metrics_from_confusion(cm: np.ndarray) -> ClassMetrics:
    """Accuracy, within-one, mean IoU (classes present in truth or prediction), RMSE, the same
    split by the truth's feasibility (the last class is the infeasible one), and the share of the
    squared error at the feasibility border (an infeasible cell called feasible or the reverse).

    The RMSE is eq. 13 when every map has the same number of cells (ours and the paper's: 1,600).
    """
    cm = np.asarray(cm, dtype=np.float64)
    total = cm.sum()
    i, j = np.indices(cm.shape)
    tp = np.diag(cm)
    union = cm.sum(0) + cm.sum(1) - tp
    present = union > 0
    feasible = cm[:-1]  # rows whose truth is feasible
    fi, fj = i[:-1], j[:-1]
    last = cm.shape[0] - 1
    return ClassMetrics(
        accuracy=float(tp.sum() / total),
        within_one=float(cm[np.abs(i - j) <= 1].sum() / total),
        miou=float((tp[present] / union[present]).mean()),
        rmse=float(np.sqrt((cm * (i - j) ** 2).sum() / total)),
        feasible_accuracy=_ratio(tp[:-1].sum(), feasible.sum()),
        feasible_rmse=float(np.sqrt(_ratio((feasible * (fi - fj) ** 2).sum(), feasible.sum()))),
        infeasible_recall=_ratio(cm[last, last], cm[last].sum()),
        infeasible_precision=_ratio(cm[last, last], cm[:, last].sum()),
        infeasible_as_cheap=_ratio(cm[last, : min(CHEAP_CLASSES, last)].sum(), cm[last].sum()),
        border_error_share=_ratio(
            (cm * (i - j) ** 2)[(i == last) != (j == last)].sum(), (cm * (i - j) ** 2).sum()
        ),
    )


def reweight_infeasible(cm: np.ndarray, share: float) -> np.ndarray:
    """The confusion matrix with its infeasible-truth row rescaled so that truly infeasible cells
    are ``share`` of all, the feasible rows keeping their proportions (to compare two models
    whose test sets differ in their infeasible share)."""
    cm = np.asarray(cm, dtype=np.float64)
    if not 0 < share < 1:
        raise ValueError(f"share must be in (0, 1), got {share}")
    out = cm.copy()
    total = cm.sum()
    out[:-1] *= (1 - share) * total / cm[:-1].sum()
    out[-1] *= share * total / cm[-1].sum()
    return out


def rmse_per_map(true: np.ndarray, pred: np.ndarray) -> float:
    """Eq. 13 literally: the mean over maps of each map's mean squared class error, rooted."""
    err = (np.asarray(pred, dtype=np.float64) - np.asarray(true, dtype=np.float64)) ** 2
    return float(np.sqrt(err.reshape(len(err), -1).mean(axis=1).mean()))


def predict(
    model: FootholdNet,
    inputs: np.ndarray,
    feet: np.ndarray,
    batch_size: int = 64,
    probabilities: bool = False,
) -> np.ndarray:
    """Predicted classes ``(N, 40, 40)`` uint8, or class probabilities ``(N, C, 40, 40)``."""
    model.eval()
    device = next(model.parameters()).device
    out = []
    with torch.inference_mode():
        for start in range(0, len(inputs), batch_size):
            x = torch.from_numpy(np.asarray(inputs[start : start + batch_size], np.float32))
            f = torch.from_numpy(np.asarray(feet[start : start + batch_size], np.float32))
            logits = model(x[:, None].to(device), f.to(device))
            if probabilities:
                out.append(torch.softmax(logits, dim=1).cpu().numpy())
            else:
                out.append(logits.argmax(dim=1).to(torch.uint8).cpu().numpy())
    return np.concatenate(out)


@dataclass(frozen=True)
class FootResult:
    cp: float
    cr: float
    trained: bool
    metrics: ClassMetrics
    maps: int


def evaluate_by_foot(
    model: FootholdNet,
    data: ShardArrays,
    split: str,
    table: ClassTable,
    trained: bool,
    batch_size: int = 64,
) -> tuple[np.ndarray, list[FootResult]]:
    """Confusion matrix of a split and the metrics of each foot in it."""
    rows = data.rows(split)
    n = table.n_classes
    total = np.zeros((n, n), dtype=np.int64)
    per_foot: dict[tuple[float, float], np.ndarray] = {}
    counts: dict[tuple[float, float], int] = {}
    for start in range(0, len(rows), 512):
        inputs, feet, labels = data.gather(rows[start : start + 512])
        true = table.to_classes(labels)
        pred = predict(model, inputs, feet, batch_size)
        keys = np.round(feet.astype(np.float64), 6)
        for key in {tuple(k) for k in keys}:
            sel = np.all(keys == key, axis=1)
            cm = confusion_matrix(true[sel], pred[sel], n)
            per_foot[key] = per_foot.get(key, 0) + cm
            counts[key] = counts.get(key, 0) + int(sel.sum())
            total += cm
    results = [
        FootResult(cp, cr, trained, metrics_from_confusion(cm), counts[(cp, cr)])
        for (cp, cr), cm in sorted(per_foot.items())
    ]
    return total, results


def predict_grouped(
    model: FootholdNet, inputs: np.ndarray, feet: np.ndarray, chunk_rows: int = 512
) -> np.ndarray:
    """Predicted classes ``(F, P, 40, 40)`` uint8 of every foot ``feet (F, 2)`` on every patch
    ``inputs (P, 40, 40)``; the encoder runs once per patch (``forward_grouped``)."""
    model.eval()
    device = next(model.parameters()).device
    feet_t = torch.as_tensor(np.asarray(feet, np.float32), device=device)
    n_feet = len(feet_t)
    per_chunk = max(1, chunk_rows // n_feet)
    out = np.empty((n_feet, len(inputs), *np.shape(inputs)[1:]), dtype=np.uint8)
    with torch.inference_mode():
        for start in range(0, len(inputs), per_chunk):
            x = torch.from_numpy(np.asarray(inputs[start : start + per_chunk], np.float32))
            x = x[:, None].to(device)
            f = feet_t[None].expand(len(x), n_feet, 2)
            logits = model.forward_grouped(x, f)  # (P * F, C, H, W), patch by patch
            classes = logits.argmax(dim=1).to(torch.uint8).cpu().numpy()
            out[:, start : start + len(x)] = np.swapaxes(
                classes.reshape(len(x), n_feet, *classes.shape[1:]), 0, 1
            )
    return out


def sweep_rmse(
    model: FootholdNet,
    patches: np.ndarray,
    feet: Sequence[FootShape],
    table: ClassTable,
    labeller,
) -> np.ndarray:
    """RMSE (eq. 13) of each foot on the same patches, labels from ``labeller(patch, feet)``
    (``(F, 40, 40)`` levels per patch): the 25 grid feet of Fig. 8 and the finer sweep alike, so
    that the error between feet is not confused with the sampling of patches."""
    labels = np.stack([labeller(p, feet) for p in patches], axis=1)  # (F, P, 40, 40)
    pred = predict_grouped(model, patches, np.array([[f.cp, f.cr] for f in feet]))
    return np.array([rmse_per_map(table.to_classes(labels[k]), pred[k]) for k in range(len(feet))])


# ----------------------------------------------------------------------------- regret
@dataclass(frozen=True)
class Regret:
    regret: np.ndarray  # (N,) classes; inf where the network chose an analytically infeasible cell
    distance: np.ndarray  # (N,) [m] between the network's and the analytic choice
    feasible: np.ndarray  # (N,) whether the map had any feasible cell
    analytic_cell: np.ndarray  # (N, 2) the analytic choice's cell, -1 where there is none
    network_cell: np.ndarray  # (N, 2) the network's choice's cell, -1 where there is none

    def summary(self) -> dict[str, float | int]:
        """Median and mean regret [classes] over the picks that are analytically feasible, the
        share of zero-regret and of infeasible picks, the median distance [m], the patches."""
        finite = np.where(np.isinf(self.regret), np.nan, self.regret)
        picked = self.regret[self.feasible]
        return {
            "median regret [classes]": float(np.nanmedian(finite)),
            "mean regret [classes]": float(np.nanmean(finite)),
            "zero-regret share": float(np.mean(picked == 0)),
            "infeasible picks": float(np.mean(np.isinf(picked))),
            "median distance [m]": float(np.nanmedian(self.distance)),
            "patches": int(self.feasible.sum()),
        }


def foothold_regret(
    analytic: np.ndarray,
    network: np.ndarray,
    nominal: tuple[int, int],
    resolution: float = 0.02,
    alpha_d: float = ALPHA_D,
    smoothing: int = SMOOTHING,
) -> Regret:
    """Regret of choosing by ``network`` cost maps instead of ``analytic`` ones, ``(N, H, W)``,
    both on the fractional class index (:meth:`replicate.rebalance.ClassTable.
    fractional_classes`, :func:`replicate.planner.expected_classes`); ``alpha_d`` [classes per
    metre] added to it, as the planners do."""
    regret, gap, feasible, cells = [], [], [], []
    for a, b in zip(analytic, network, strict=True):
        total_a = foothold_total(a, nominal, alpha_d, resolution, smoothing)
        best_a = argmin_cell(total_a)
        best_b = argmin_cell(foothold_total(b, nominal, alpha_d, resolution, smoothing))
        cells.append([best_a or (-1, -1), best_b or (-1, -1)])
        if best_a is None:
            regret.append(np.nan), gap.append(np.nan), feasible.append(False)
            continue
        if best_b is None:
            regret.append(np.inf), gap.append(np.nan), feasible.append(True)
            continue
        regret.append(float(total_a[best_b] - total_a[best_a]))
        gap.append(float(np.hypot(*(np.subtract(best_a, best_b))) * resolution))
        feasible.append(True)
    cells = np.array(cells, dtype=np.int64).reshape(-1, 2, 2)
    return Regret(np.array(regret), np.array(gap), np.array(feasible), cells[:, 0], cells[:, 1])


def near_border_share(
    patches: np.ndarray, cells: np.ndarray, within: float = 0.03, resolution: float = 0.02
) -> float:
    """Share of chosen cells ``cells (N, 2)`` (one per patch of ``patches (N, H, W)``; -1: no
    choice, left out) whose workspace margin K_M (eq. 4) is below ``within`` [m] or that lie
    outside the workspace: footholds within that distance of its border (LF leg)."""

    near = [
        not kinematic_terms(patch, "LF", resolution).margin[tuple(cell)] >= within
        for patch, cell in zip(patches, cells, strict=True)
        if cell[0] >= 0
    ]
    return float(np.mean(near)) if near else float("nan")


def nominal_cell(
    shape: tuple[int, int], leg: str = "LF", resolution: float = 0.02
) -> tuple[int, int]:
    """The map cell under the leg's standing foot (SRDF standing pose), the nominal foothold."""

    kin = leg_kinematics(leg)
    foot = kin.forward(standing_pose(leg)[None])[0] - kin.hip
    return position_cell((float(foot[0]), float(foot[1])), shape, resolution)


# ----------------------------------------------------------------------------- planners offline
def offline_comparison(
    planners: Mapping[str, object],
    patches: np.ndarray,
    feet: Mapping[str, FootShape],
    nominal: tuple[int, int],
    normalisers: CostNormalisers,
    resolution: float = 0.02,
) -> tuple[list[dict[str, float | str]], dict[tuple[str, str], list[tuple[int, int]]]]:
    """Per planner and foot: mean and median ``J_e`` at the choice, mean distance from the
    nominal [m], infeasible-choice and no-foothold shares. Also returns every choice's index."""
    rows, choices = [], {}
    j_k = [kinematic_cost(p, "LF", resolution) for p in patches]
    for foot_name, foot in feet.items():
        j_e = [terrain_cost(p, foot, resolution, normalisers=normalisers) for p in patches]
        for planner_name, planner in planners.items():
            picked, costs, dists, infeasible, none = [], [], [], 0, 0
            for k, patch in enumerate(patches):
                choice = plan_or_fallback(planner, patch, nominal, foot, "LF")  # counted below
                picked.append(choice.index)
                none += not choice.feasible
                if not np.isfinite(j_k[k][choice.index]):
                    infeasible += 1
                    continue
                costs.append(j_e[k][choice.index])
                dists.append(np.hypot(*np.subtract(choice.index, nominal)) * resolution)
            choices[(planner_name, foot_name)] = picked
            n = len(patches)
            rows.append(
                {
                    "planner": planner_name,
                    "foot": foot_name,
                    "J_e_mean": float(np.mean(costs)) if costs else float("nan"),
                    "J_e_median": float(np.median(costs)) if costs else float("nan"),
                    "distance_m_mean": float(np.mean(dists)) if dists else float("nan"),
                    "infeasible_share": infeasible / n,
                    "no_foothold_share": none / n,
                    "patches": n,
                }
            )
    return rows, choices


def planner_latency(
    planner: object,
    elevation: np.ndarray,
    nominal: tuple[int, int],
    foot: FootShape,
    repeats: int = 30,
) -> float:
    """Median wall time of one ``plan`` on one map [ms] (after three warm-up calls). A plan
    that finds no feasible cell (:class:`~replicate.cost.NoFeasibleFoothold`) has done the same
    work, the cost map and eq. 1's selection, and is timed like any other."""
    for _ in range(3):
        plan_or_fallback(planner, elevation, nominal, foot)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        plan_or_fallback(planner, elevation, nominal, foot)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def latency_table(
    planners: Mapping[str, object],
    patches: Sequence[np.ndarray],
    nominal: tuple[int, int],
    foot: FootShape,
    repeats: int = 30,
) -> dict[str, float]:
    """Median latency per map [ms] of each planner, over the first few patches."""
    return {
        name: statistics.median(planner_latency(p, m, nominal, foot, repeats) for m in patches[:3])
        for name, p in planners.items()
    }
