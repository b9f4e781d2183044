"""Evaluating the foothold network (paper Sec. IV-D, eq. 13, Fig. 8).

- Class metrics from a confusion matrix: accuracy, within-one-class accuracy, mean IoU, and the
  RMSE of eq. 13 in class units, ``sqrt(1/N_map sum_maps 1/(s_x s_y) sum_cells (pred - true)^2)``.
- Per foot, on the test split (trained feet) and the unseen-feet split; a finer sweep of feet
  between the grid points, labelled analytically on a few test patches.
- Foothold regret: on test patches, both cost maps on the label scale (levels 0..254, infeasible
  ``inf``), the paper's 5 x 5 moving average, plus ``a_d |p - p_n|`` (a_d = 35 per metre) from the
  nominal foothold (the standing foot); regret = the analytic total at the network's choice minus
  the analytic optimum, in levels, with the distance between the two choices.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from replicate.cost import distance_cost, smooth_cost
from replicate.foot import FootShape
from replicate.model import FootholdNet
from replicate.planner import ALPHA_D, SMOOTHING, position_cell
from replicate.rebalance import ClassTable
from replicate.shards import ShardArrays


@dataclass(frozen=True)
class ClassMetrics:
    accuracy: float
    within_one: float
    miou: float
    rmse: float  # eq. 13, class units

    def as_dict(self) -> dict[str, float]:
        return {
            "accuracy": self.accuracy,
            "rmse": self.rmse,
            "within_one": self.within_one,
            "miou": self.miou,
        }


def confusion_matrix(true: np.ndarray, pred: np.ndarray, n_classes: int) -> np.ndarray:
    """``(n, n)`` counts, rows = true class, columns = predicted class."""
    index = np.asarray(true, dtype=np.int64).ravel() * n_classes + np.asarray(pred).ravel()
    return np.bincount(index, minlength=n_classes * n_classes).reshape(n_classes, n_classes)


def metrics_from_confusion(cm: np.ndarray) -> ClassMetrics:
    """Accuracy, within-one, mean IoU (classes present in truth or prediction) and RMSE.

    The RMSE is eq. 13 when every map has the same number of cells (ours and the paper's: 1,600).
    """
    cm = np.asarray(cm, dtype=np.float64)
    total = cm.sum()
    i, j = np.indices(cm.shape)
    tp = np.diag(cm)
    union = cm.sum(0) + cm.sum(1) - tp
    present = union > 0
    return ClassMetrics(
        accuracy=float(tp.sum() / total),
        within_one=float(cm[np.abs(i - j) <= 1].sum() / total),
        miou=float((tp[present] / union[present]).mean()),
        rmse=float(np.sqrt((cm * (i - j) ** 2).sum() / total)),
    )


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


def sweep_rmse(
    model: FootholdNet,
    patches: np.ndarray,
    feet: Sequence[FootShape],
    table: ClassTable,
    labeller,
) -> np.ndarray:
    """RMSE (eq. 13) of each foot on the same patches, labels from ``labeller(patch, feet)``."""
    labels = np.stack([labeller(p, feet) for p in patches], axis=1)  # (F, P, 40, 40)
    out = np.empty(len(feet))
    for k, foot in enumerate(feet):
        foot_rows = np.tile(np.array([[foot.cp, foot.cr]], np.float32), (len(patches), 1))
        pred = predict(model, patches, foot_rows)
        out[k] = rmse_per_map(table.to_classes(labels[k]), pred)
    return out


# ----------------------------------------------------------------------------- regret
def label_levels(labels: np.ndarray) -> np.ndarray:
    """Label levels as costs: 0..254, ``inf`` for the infeasible level 255."""
    levels = labels.astype(np.float64)
    levels[labels == 255] = np.inf
    return levels


@dataclass(frozen=True)
class Regret:
    regret: np.ndarray  # (N,) levels; inf where the network chose an analytically infeasible cell
    distance: np.ndarray  # (N,) [m] between the network's and the analytic choice
    feasible: np.ndarray  # (N,) whether the map had any feasible cell


def foothold_regret(
    analytic: np.ndarray,
    network: np.ndarray,
    nominal: tuple[int, int],
    resolution: float = 0.02,
    alpha_d: float = ALPHA_D,
    smoothing: int = SMOOTHING,
) -> Regret:
    """Regret of choosing by ``network`` cost maps instead of ``analytic`` ones, ``(N, H, W)``."""
    shape = analytic.shape[1:]
    distance = distance_cost(shape, nominal, alpha_d, resolution)
    regret, gap, feasible = [], [], []
    for a, b in zip(analytic, network, strict=True):
        total_a = smooth_cost(a, smoothing) + distance
        total_b = smooth_cost(b, smoothing) + distance
        if not np.isfinite(total_a).any():
            regret.append(np.nan), gap.append(np.nan), feasible.append(False)
            continue
        best_a = np.unravel_index(np.argmin(total_a), shape)
        if not np.isfinite(total_b).any():
            regret.append(np.inf), gap.append(np.nan), feasible.append(True)
            continue
        best_b = np.unravel_index(np.argmin(total_b), shape)
        regret.append(float(total_a[best_b] - total_a[best_a]))
        gap.append(float(np.hypot(*(np.subtract(best_a, best_b))) * resolution))
        feasible.append(True)
    return Regret(np.array(regret), np.array(gap), np.array(feasible))


def nominal_cell(
    shape: tuple[int, int], leg: str = "LF", resolution: float = 0.02
) -> tuple[int, int]:
    """The map cell under the leg's standing foot (SRDF standing pose), the nominal foothold."""
    from replicate.kinematics import leg_kinematics, standing_pose

    kin = leg_kinematics(leg)
    foot = kin.forward(standing_pose(leg)[None])[0] - kin.hip
    return position_cell((float(foot[0]), float(foot[1])), shape, resolution)
