"""The ONNX contract's reference implementation: from ``best.onnx`` to a foothold with NumPy and
ONNX Runtime alone (no PyTorch, nothing else of this package), step by step as docs/onnx.md
states them, for a user porting the planner to another language (C++ on a robot).

    from replicate.onnx_reference import ReferencePlanner
    planner = ReferencePlanner("figures/default/network/best.onnx")
    cell, position, cost = planner.plan(elevation, nominal=(20, 20), foot=(0.0, 0.0), leg="LF")

It plans what :class:`replicate.planner.CnnPlanner` plans (the same cell, the cost within 1e-5:
``tests/test_onnx_reference.py`` on test patches of every leg); it is the specification, written
for reading, and the package's planner is the implementation the experiments use. The steps
(docs/onnx.md numbers them the same way):

1. mirror the leg's map to the LF leg's (right legs flip axis 1, hind legs axis 0);
2. missing cells are NaN; cells outside the network's ``height_range`` are infeasible; the map
   is clipped to ``height_range`` and missing cells are filled with the median of the cells
   that are neither missing nor outside (0 m when there are none);
3. the graph gives class probabilities ``(1, C, 40, 40)``; the cost rule of the file's
   ``cost_rule`` turns them into a cost on the fractional class index, ``inf`` where the most
   likely class is the infeasible one (the last) and where step 2 found a cell infeasible;
   rule ``"calibrated"`` takes the feasible expectation through the file's ``calibration``, the
   piecewise-linear map through its knots ``(x, y)``, constant beyond the end knots;
4. the 5 x 5 moving average (``smoothing``): infeasible cells count as the map's largest finite
   cost, the border repeats the edge cells, and infeasible cells stay ``inf``;
5. eq. 2's distance term ``alpha_d x resolution x |(i, j) - (i_n, j_n)|`` (classes per metre
   times metres) is added, in the LF frame, then the total is mirrored back to the leg's frame;
6. the foothold is the cell of the smallest finite total (ties: the lowest row-major index);
   none finite: no feasible foothold.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "MIRROR",
    "ReferenceChoice",
    "ReferencePlanner",
]

#: Each leg's mirror onto the LF leg: (axis 0 = x, axis 1 = y), -1 flips (docs/conventions.md).
MIRROR = {"LF": (1, 1), "RF": (1, -1), "LH": (-1, 1), "RH": (-1, -1)}


@dataclass(frozen=True)
class ReferenceChoice:
    """The reference's answer: the cell ``(i, j)`` of the leg's map, its centre ``(x, y, z)``
    [m] in the hip frame (``z``: the map's height there, NaN on a missing cell), eq. 1's total
    there on the fractional class index, and the total map (the leg's frame, ``inf``:
    infeasible). ``cell`` is ``None`` when no cell is feasible."""

    cell: tuple[int, int] | None
    position: tuple[float, float, float] | None
    cost: float
    total: np.ndarray


class ReferencePlanner:
    """The CNN planner of docs/onnx.md on ONNX Runtime (one intra-op thread)."""

    def __init__(self, path: str | Path) -> None:
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        self.metadata = {key: json.loads(value) for key, value in meta.items()}
        self.height_range = self.metadata["height_range"]
        self.patch_cells = int(self.metadata["patch_cells"])
        self.resolution = float(self.metadata["resolution"])
        self.alpha_d = float(self.metadata["alpha_d"])
        self.smoothing = int(self.metadata["smoothing"])
        self.cost_rule = self.metadata.get("cost_rule", "feasible_expectation")
        self.calibration = self.metadata.get("calibration")
        if self.cost_rule == "calibrated" and self.calibration is None:
            raise ValueError(f"{path}: cost_rule 'calibrated' but no calibration in its metadata")

    def cost_map(self, elevation: np.ndarray, foot: tuple[float, float]) -> np.ndarray:
        """Steps 2 and 3 on an LF-frame map ``(40, 40)`` [m]: the cost on the fractional class
        index, ``inf`` where infeasible."""
        h = np.asarray(elevation, dtype=np.float32)
        missing = np.isnan(h)
        if self.height_range is None:
            outside = np.zeros_like(missing)
            valid = h[~missing]
        else:
            lo, hi = (np.float32(v) for v in self.height_range)
            outside = ~missing & ((h < lo) | (h > hi))
            valid = h[~missing & ~outside]
            h = np.clip(h, lo, hi)
        median = np.median(valid) if valid.size else np.float32(0.0)
        filled = np.where(missing, median, h).astype(np.float32)
        inputs = {
            "elevation": filled[None, None],
            "foot": np.asarray([foot], dtype=np.float32).reshape(1, 2),
        }
        (p,) = self.session.run(["probabilities"], inputs)[0]  # (C, H, W)
        classes = p.shape[0]
        index = np.arange(classes, dtype=np.float64)
        infeasible = p.argmax(axis=0) == classes - 1
        if self.cost_rule == "expected_level":
            expected = np.einsum("chw,c->hw", p, index)
        else:  # "feasible_expectation": over the feasible classes, renormalised
            weight = p[:-1].sum(axis=0)
            expected = np.einsum("chw,c->hw", p[:-1], index[:-1]) / np.where(
                infeasible, 1.0, weight
            )
            if self.cost_rule == "calibrated":  # through the monotone map's knots
                expected = np.interp(expected, self.calibration["x"], self.calibration["y"])
        return np.where(infeasible | missing | outside, np.inf, expected)

    def smooth(self, cost: np.ndarray) -> np.ndarray:
        """Step 4: the ``smoothing`` x ``smoothing`` moving average."""
        infeasible = ~np.isfinite(cost)
        if infeasible.all():
            return np.full(cost.shape, np.inf)
        filled = np.where(infeasible, cost[~infeasible].max(), cost)
        r = self.smoothing // 2
        for axis in (0, 1):  # separable: along x, then along y, edges repeated
            padded = np.pad(filled, [(r, r) if a == axis else (0, 0) for a in (0, 1)], "edge")
            window = np.lib.stride_tricks.sliding_window_view(padded, self.smoothing, axis=axis)
            filled = window.mean(axis=-1)
        return np.where(infeasible, np.inf, filled)

    def plan(
        self,
        elevation: np.ndarray,
        nominal: tuple[int, int],
        foot: tuple[float, float],
        leg: str = "LF",
    ) -> ReferenceChoice:
        """Steps 1-6 for ``leg``'s hip-centred map ``(40, 40)`` [m, NaN = missing], its nominal
        cell ``(i, j)`` and a foot ``(C_p, C_r)`` [1/m]."""
        mx, my = MIRROR[leg]
        h = np.asarray(elevation, dtype=np.float64)
        sx, sy = h.shape
        lf = h[::mx, ::my]  # step 1
        i_n = nominal[0] if mx > 0 else sx - 1 - nominal[0]
        j_n = nominal[1] if my > 0 else sy - 1 - nominal[1]
        smoothed = self.smooth(self.cost_map(lf, foot))  # steps 2-4
        di = (np.arange(sx) - i_n)[:, None]
        dj = (np.arange(sy) - j_n)[None, :]
        total = smoothed + self.alpha_d * self.resolution * np.hypot(di, dj)  # step 5
        total = total[::mx, ::my]  # back to the leg's frame
        if not np.isfinite(total).any():  # step 6
            return ReferenceChoice(None, None, np.inf, total)
        i, j = divmod(int(np.argmin(total)), sy)
        x = (i - (sx - 1) / 2) * self.resolution
        y = (j - (sy - 1) / 2) * self.resolution
        return ReferenceChoice((i, j), (x, y, float(h[i, j])), float(total[i, j]), total)
