"""The grip bench's analytic checks (issue 41, part 3): cases whose answer is known.

- **Coulomb on a plane**: on horizontal ground a loaded sole slides at ``mu`` times its load in
  every direction (:data:`PLANE_DIRECTIONS`), whatever its shape.
- **Coulomb on an incline** of ``theta`` (rising along +x): pushed uphill (+x) it slides at
  ``tan(atan mu + theta)``, downhill (-x) at ``tan(atan mu - theta)`` times the (vertical) load.
- **Tipping on a plane**: a rigid flat sole loaded through a point above its centre tips (turns
  5 deg) at the load times the distance from the load's line to its contact polygon's edge:
  half the sole's length about the pitch axis (y), half its width about roll (x). The cost
  model's flat sole (:data:`replicate.foot.FLAT`, its contact spheres on the footprint's edges)
  has the footprint's half-sizes; the walk's flat sole rounds its edges by its spheres' radius
  (:func:`replicate.sim.feet.sole_spheres`: contact points 1.2 cm inside the footprint), so its
  polygon's half-sizes are ``L / 2 - r`` and ``W / 2 - r``.

:func:`analytic_checks` runs them and returns one row per case with the measured and the
expected value, the relative error and its tolerance (:data:`TOLERANCE`);
:func:`engine_agreement` compares the two engines' slide ratios case by case.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from replicate.contact.bench import STANCE_LOAD_N, grip_margin
from replicate.foot import BALL, FLAT, SOFT, FootShape
from replicate.sim.feet import SOLE_LENGTH, SOLE_WIDTH, SPHERE_RADIUS
from replicate.storage import atomic_write_bytes

__all__ = [
    "AGREEMENT",
    "CHECK_FEET",
    "INCLINE_DEG",
    "PLANE_DIRECTIONS",
    "TOLERANCE",
    "analytic_checks",
    "engine_agreement",
    "foot_label",
    "inclined_plane",
    "write_checks",
]

#: The feet of the checks: the walk's three and the cost model's rigid soles of the presets.
CHECK_FEET: tuple[str | FootShape, ...] = ("ball", "flat", "soft", BALL, FLAT, SOFT)
#: Push directions of the plane check [deg from +x].
PLANE_DIRECTIONS = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
#: The incline's slope [deg].
INCLINE_DEG = 10.0
#: Relative tolerances (the issue's): Coulomb 5 %, tipping 10 %; the engines' agreement 10 %.
TOLERANCE = {"plane": 0.05, "incline": 0.05, "tip": 0.10}
AGREEMENT = 0.10


def foot_label(foot: str | FootShape) -> str:
    """A walk foot's name, or ``model(C_p,C_r)`` for a cost-model sole."""
    return foot if isinstance(foot, str) else f"model({foot.cp:g},{foot.cr:g})"


def inclined_plane(theta_deg: float, shape: tuple[int, int] = (40, 40), resolution: float = 0.02):
    """A patch rising along +x at ``theta_deg`` through 0 at the map's centre [m]."""
    x = (np.arange(shape[0]) - (shape[0] - 1) / 2) * resolution
    return np.tan(math.radians(theta_deg)) * x[:, None] * np.ones((1, shape[1]))


def _row(case, foot, engine, direction, measured, expected, tolerance) -> dict:
    error = measured / expected - 1.0
    return {
        "case": case,
        "foot": foot_label(foot),
        "engine": engine,
        "direction": direction,
        "measured": measured,
        "expected": expected,
        "rel_error": error,
        "tolerance": tolerance,
        "passes": bool(abs(error) <= tolerance),
    }


def analytic_checks(
    engines: tuple[str, ...] = ("pybullet", "mujoco"),
    feet: tuple[str | FootShape, ...] = CHECK_FEET,
    mu: float = 0.8,
    load_n: float = STANCE_LOAD_N,
) -> pd.DataFrame:
    """Every analytic check (module docstring) of ``feet`` in ``engines``: one row per case."""
    plane, incline = np.zeros((40, 40)), inclined_plane(INCLINE_DEG)
    theta, friction = math.radians(INCLINE_DEG), math.atan(mu)
    cell = (20, 20)
    rows = []
    for engine in engines:
        for foot in feet:
            flat = foot == "flat" or foot == FLAT
            result = grip_margin(
                plane,
                cell,
                foot,
                engine=engine,
                mu=mu,
                load_n=load_n,
                directions=PLANE_DIRECTIONS,
                tip=flat,
            )
            for angle, ratio in zip(PLANE_DIRECTIONS, result.slide_ratios, strict=True):
                rows.append(
                    _row("plane", foot, engine, f"{angle:g}", ratio, mu, TOLERANCE["plane"])
                )
            if flat:
                inset = SPHERE_RADIUS if foot == "flat" else 0.0
                arms = {"+y": SOLE_LENGTH / 2 - inset, "-y": SOLE_LENGTH / 2 - inset}
                arms |= {"+x": SOLE_WIDTH / 2 - inset, "-x": SOLE_WIDTH / 2 - inset}
                for axis, moment in zip(("+y", "-y", "+x", "-x"), result.tip_moments, strict=True):
                    rows.append(
                        _row(
                            "tip", foot, engine, axis, moment, load_n * arms[axis], TOLERANCE["tip"]
                        )
                    )
            result = grip_margin(
                incline,
                cell,
                foot,
                engine=engine,
                mu=mu,
                load_n=load_n,
                directions=(0.0, 180.0),
                tip=False,
            )
            up, down = result.slide_ratios
            for name, ratio, expected in (
                ("uphill", up, math.tan(friction + theta)),
                ("downhill", down, math.tan(friction - theta)),
            ):
                rows.append(
                    _row("incline", foot, engine, name, ratio, expected, TOLERANCE["incline"])
                )
    return pd.DataFrame(rows)


def engine_agreement(checks: pd.DataFrame) -> pd.DataFrame:
    """Per case, foot and direction: both engines' measured values and their relative
    difference (MuJoCo over PyBullet, minus 1), ``agrees`` within :data:`AGREEMENT`."""
    wide = checks.pivot_table(
        index=["case", "foot", "direction"], columns="engine", values="measured", sort=False
    ).reset_index()
    wide["rel_difference"] = wide["mujoco"] / wide["pybullet"] - 1.0
    wide["agrees"] = wide["rel_difference"].abs() <= AGREEMENT
    return wide


def write_checks(out_dir: Path) -> pd.DataFrame:
    """Run :func:`analytic_checks` and write ``grip_checks.csv`` and ``grip_checks.md`` (the
    failed cases and the engines' disagreements first) under ``out_dir``, atomically."""
    checks = analytic_checks()
    agreement = engine_agreement(checks)
    atomic_write_bytes(out_dir / "grip_checks.csv", checks.to_csv(index=False).encode())
    failed = checks[~checks.passes]
    apart = agreement[~agreement.agrees]
    lines = [
        "# The grip bench's analytic checks",
        "",
        "Generated by `python -m replicate.contact.checks` (replicate.contact.checks); every row "
        "is in grip_checks.csv.",
        "",
        f"{int(checks.passes.sum())} of {len(checks)} checks pass; "
        f"{int(agreement.agrees.sum())} of {len(agreement)} cases agree between the engines "
        f"within {AGREEMENT:.0%}.",
        "",
        "## Passed, per engine and case",
        "",
        _markdown(checks.groupby(["engine", "case"]).passes.agg(["sum", "count"]).reset_index()),
        "",
        "## Failed checks",
        "",
        _markdown(failed) if len(failed) else "none",
        "",
        "## Cases the engines disagree on",
        "",
        _markdown(apart) if len(apart) else "none",
        "",
    ]
    atomic_write_bytes(out_dir / "grip_checks.md", "\n".join(lines).encode())
    return checks


def _markdown(table: pd.DataFrame) -> str:
    """A markdown table, floats to 4 significant digits."""

    def cell(value) -> str:
        return f"{value:.4g}" if isinstance(value, float) else str(value)

    rows = [" | ".join(cell(v) for v in row) for row in table.itertuples(index=False)]
    header = " | ".join(str(c) for c in table.columns)
    rule = " | ".join("---" for _ in table.columns)
    return "\n".join(f"| {line} |" for line in (header, rule, *rows))


if __name__ == "__main__":
    from replicate.paths import figures_dir

    write_checks(figures_dir("default"))
