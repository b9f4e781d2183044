"""Spearman's rho of the J_e-grip survey (:mod:`replicate.contact.survey`): per foot, engine and
mu, of each cost (``j_e``, ``cnn_class``) with each grip (``slide_ratio``, ``tip_moment_nm``),
with a 95 % percentile bootstrap over cells; ``inf`` (a cap held) ranks above every finite
value."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.stats import rankdata

__all__ = ["CORRELATIONS", "RESAMPLES", "rank_correlations"]

#: (cost, grip) pairs of :func:`rank_correlations`.
CORRELATIONS = (
    ("j_e", "slide_ratio"),
    ("j_e", "tip_moment_nm"),
    ("cnn_class", "slide_ratio"),
    ("cnn_class", "tip_moment_nm"),
)
#: Bootstrap resamples of an interval.
RESAMPLES = 2000


def _rho(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Spearman's rho of each row pair of ``x``, ``y`` ``(m, n)`` (ties: mean ranks; ``inf``
    ranked above every finite value); NaN for a row with a constant column."""
    rx, ry = rankdata(x, axis=1), rankdata(y, axis=1)
    rx -= rx.mean(axis=1, keepdims=True)
    ry -= ry.mean(axis=1, keepdims=True)
    den = np.sqrt((rx**2).sum(axis=1) * (ry**2).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, (rx * ry).sum(axis=1) / den, np.nan)


def rank_correlations(
    table: pd.DataFrame, seed: int = 0, resamples: int = RESAMPLES
) -> pd.DataFrame:
    """Per foot, engine and mu, and per pair of :data:`CORRELATIONS`: the cells, Spearman's rho
    and its 95 % percentile-bootstrap interval over cells (seeded; NaN with fewer than 3 cells or
    a constant column). The ball's tip moment (0 by the contact model) has no rho."""
    rows = []
    rng = np.random.default_rng(seed)
    for (foot, engine, mu), group in table.groupby(["foot", "engine", "mu"], sort=True):
        for cost, grip in CORRELATIONS:
            data = group[[cost, grip]].to_numpy(float)
            data = data[~np.isnan(data).any(axis=1)]
            x, y = data[:, 0], data[:, 1]
            rho = float(_rho(x[None], y[None])[0]) if len(x) >= 3 else math.nan
            lo = hi = math.nan
            if math.isfinite(rho):
                draws = rng.integers(0, len(x), (resamples, len(x)))
                boot = _rho(x[draws], y[draws])
                boot = boot[np.isfinite(boot)]
                if len(boot):
                    lo, hi = (float(v) for v in np.percentile(boot, [2.5, 97.5]))
            rows.append(
                {
                    "foot": foot,
                    "engine": engine,
                    "mu": float(mu),
                    "cost": cost,
                    "grip": grip,
                    "cells": len(x),
                    "rho": rho,
                    "rho_low": lo,
                    "rho_high": hi,
                }
            )
    return pd.DataFrame(rows)
