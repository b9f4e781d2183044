"""Plan one foothold from the command line (issue 39).

    python -m replicate.plan PATCH.npy --cp C_P --cr C_R [--leg LF] [--planner cnn]
                             [--nominal I J] [--checkpoint BEST.PT] [--json]

``PATCH.npy``: a 40 x 40 float array of heights in metres relative to the leg's hip (the ground
near -0.54 m), 0.02 m cells, axis 0 = x forward, axis 1 = y left, the hip at the centre, NaN =
missing (docs/conventions.md). It prints the foothold's cell ``(i, j)``, its position ``(x, y,
z)`` in metres in the hip frame, eq. 1's total cost there on the fractional class index (the
CNN's and the oracle's scale; the baseline's is its search distance in metres), whether a cell
was feasible and, when none was, why.

The CNN planner of the committed network (no ``--checkpoint``) runs through the ONNX contract's
reference implementation (:mod:`replicate.onnx_reference`: NumPy and ONNX Runtime, no PyTorch,
so the answer comes in well under 2 s, load included); it plans what
:class:`replicate.planner.CnnPlanner` plans (tested). The oracle, the baseline and a network of
one's own (``--checkpoint``) go through :func:`replicate.planner.load_planner`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from replicate.maps import MIRROR, cell_position, check_heights, infeasible_reason

__all__ = [
    "main",
    "plan_patch",
]

LEGS = tuple(MIRROR)  # LF, RF, LH, RH


def plan_patch(
    elevation: np.ndarray,
    foot: tuple[float, float],
    leg: str = "LF",
    planner: str = "cnn",
    nominal: tuple[int, int] | None = None,
    checkpoint: str | Path | None = None,
) -> dict[str, Any]:
    """The foothold as a JSON-able dict: ``cell``, ``position_m``, ``cost``, ``feasible``,
    ``reason`` (``None`` when feasible), ``planner``, ``leg``, ``nominal``, ``foot``."""
    elevation = check_heights(elevation)
    if leg not in LEGS:
        raise ValueError(f"unknown leg {leg!r}; legs are {LEGS}")
    if elevation.shape != (40, 40) and planner == "cnn":
        raise ValueError(f"the network plans 40 x 40 patches, got shape {elevation.shape}")
    nominal = nominal or (elevation.shape[0] // 2, elevation.shape[1] // 2)
    out: dict[str, Any] = {
        "planner": planner,
        "leg": leg,
        "foot": {"cp": foot[0], "cr": foot[1]},
        "nominal": list(nominal),
    }
    if planner == "cnn" and checkpoint is None:
        from replicate.onnx_reference import ReferencePlanner
        from replicate.paths import network_dir

        reference = ReferencePlanner(network_dir() / "best.onnx")
        choice = reference.plan(elevation, nominal, foot, leg)
        feasible = choice.cell is not None
        cell = choice.cell if feasible else tuple(nominal)
        height_range, resolution = reference.height_range, reference.resolution
        cost = choice.cost
    else:
        from replicate.cost import NoFeasibleFoothold
        from replicate.foot import FootShape
        from replicate.planner import load_planner

        built = load_planner(planner, checkpoint)
        try:
            chosen = built.plan(elevation, nominal, FootShape(*foot), leg)
        except NoFeasibleFoothold as err:
            chosen = err.fallback
        feasible, cell, cost = chosen.feasible, chosen.index, chosen.cost
        height_range = getattr(built, "height_range", None)
        resolution = built.resolution
    x, y = cell_position(cell, elevation.shape, resolution)
    z = float(elevation[cell])
    out |= {
        "cell": [int(cell[0]), int(cell[1])],
        "position_m": [x, y, None if math.isnan(z) else z],
        "cost": cost if math.isfinite(cost) else None,
        "feasible": bool(feasible),
        "reason": None if feasible else infeasible_reason(elevation, height_range),
    }
    return out


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m replicate.plan",
        description=(
            "Plan one foothold on a hip-centred elevation patch: a 40 x 40 .npy of heights in "
            "metres relative to the hip (ground near -0.54 m), 0.02 m cells, axis 0 forward, "
            "axis 1 left, NaN = missing."
        ),
    )
    parser.add_argument("patch", type=Path, help="the patch, a .npy file")
    parser.add_argument("--cp", type=float, required=True, help="the foot's C_p [1/m]")
    parser.add_argument("--cr", type=float, required=True, help="the foot's C_r [1/m]")
    parser.add_argument("--leg", default="LF", choices=LEGS, help="the leg (default LF)")
    parser.add_argument(
        "--planner",
        default="cnn",
        choices=("cnn", "oracle", "baseline"),
        help="cnn (default: the committed network), oracle (the exact cost) or baseline",
    )
    parser.add_argument(
        "--nominal",
        type=int,
        nargs=2,
        metavar=("I", "J"),
        help="the nominal foothold's cell (default: the centre cell)",
    )
    parser.add_argument("--checkpoint", type=Path, help="a best.pt of one's own")
    parser.add_argument("--json", action="store_true", help="print the answer as JSON")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        elevation = np.load(args.patch, allow_pickle=False)
    except (OSError, ValueError) as err:
        print(f"error: {args.patch} is not a readable .npy array: {err}", file=sys.stderr)
        return 2
    try:
        out = plan_patch(
            elevation,
            (args.cp, args.cr),
            args.leg,
            args.planner,
            tuple(args.nominal) if args.nominal else None,
            args.checkpoint,
        )
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out))
        return 0
    x, y, z = out["position_m"]
    print(f"planner   {out['planner']} ({out['leg']}, foot C_p {args.cp:g}, C_r {args.cr:g} 1/m)")
    print(f"cell      (i, j) = ({out['cell'][0]}, {out['cell'][1]})")
    height = "missing" if z is None else f"{z:+.3f}"
    print(f"position  x {x:+.3f} m, y {y:+.3f} m, z {height} m (hip frame)")
    cost = "inf" if out["cost"] is None else f"{out['cost']:.3f}"
    print(f"cost      {cost} (eq. 1's total, on the fractional class index)")
    print(f"feasible  {'yes' if out['feasible'] else 'no: ' + out['reason']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
