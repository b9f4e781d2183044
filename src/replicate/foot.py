"""The polynomial foot-sole model (paper Sec. III-C, eqs. 5 and 8).

A foot is the sole polynomial of eq. 5,

    h_p(x, y) = sum_i c_{x,i} x^i + sum_i c_{y,i} y^i,

restricted, as in the paper, to zero offset and slope, so that by eq. 8 every foot is one point
``(C_p, C_r) = (c_{x,2}, c_{y,2})`` of R^2: the sole's curvature in pitch (along the footprint's
long axis x) and in roll (along y). Positive curvature is a sole that rises away from its centre
(a ball), zero is flat, negative is a sole that wraps around a bump (the SoftFoot-Q preset).

The footprint is ``length x width = 0.159 m x 0.056 m`` (ANYmal C with SoftFoot-Q), which on the
0.02 m map covers ``8 x 3`` cells, long axis along the map's axis 0 (x).

Footprint geometry on the grid (used by :mod:`replicate.cost`): the footprint's cells are those at
local offsets ``footprint_offsets(resolution)`` from the footprint's centre; with an even cell
count along an axis (8 along x) the centre falls on a cell border, and the candidate cell the cost
is written to is the one just ahead of it: window rows ``i - nx // 2 ... i + nx - nx // 2 - 1``,
columns ``j - ny // 2 ... j + ny - ny // 2 - 1`` (see :func:`footprint_window`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from replicate.maps import check_resolution

__all__ = [
    "BALL",
    "FLAT",
    "GRID_STEP",
    "PRESETS",
    "SOFT",
    "TRAINED_LIMIT",
    "FootShape",
    "design_grid",
    "get_foot",
    "training_feet",
    "unseen_feet",
]

#: Half-width of the foot design space the network is trained on, for C_p and C_r [1/m].
TRAINED_LIMIT = 2.4
#: Grid step of the 5 x 5 design grid over [-TRAINED_LIMIT, TRAINED_LIMIT]^2 [1/m].
GRID_STEP = 1.2


@dataclass(frozen=True)
class FootShape:
    """A foot as its sole polynomial (eqs. 5, 8).

    Parameters
    ----------
    cp : float
        Pitch curvature ``C_p = c_{x,2}`` [1/m], along the long axis x.
    cr : float
        Roll curvature ``C_r = c_{y,2}`` [1/m], along y.
    length : float
        Footprint length ``L`` along x [m].
    width : float
        Footprint width ``W`` along y [m].
    """

    cp: float
    cr: float
    length: float = 0.159
    width: float = 0.056

    def __post_init__(self) -> None:
        for name in ("cp", "cr", "length", "width"):
            value = getattr(self, name)
            if not isinstance(value, int | float | np.floating | np.integer) or not math.isfinite(
                value
            ):
                raise ValueError(f"FootShape.{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.length <= 0 or self.width <= 0:
            raise ValueError(
                f"FootShape footprint must be positive, got length={self.length}, "
                f"width={self.width}"
            )

    @property
    def coefficients(self) -> np.ndarray:
        """Sole coefficients ``(c0, cx1, cx2, cy1, cy2)`` of eq. 5: ``(0, 0, C_p, 0, C_r)``."""
        return np.array([0.0, 0.0, self.cp, 0.0, self.cr])

    @property
    def within_trained_range(self) -> bool:
        """Whether ``(C_p, C_r)`` lies in the trained design space ``[-2.4, 2.4]^2``."""
        eps = 1e-9
        return abs(self.cp) <= TRAINED_LIMIT + eps and abs(self.cr) <= TRAINED_LIMIT + eps

    def sole_height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Sole height ``h_p(x, y) = C_p x^2 + C_r y^2`` (eqs. 5, 8) [m].

        ``x``, ``y`` are positions relative to the sole's centre [m], broadcast together.
        Points outside the footprint are evaluated too (the polynomial is defined everywhere).
        """
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        return self.cp * x**2 + self.cr * y**2

    def footprint_cells(self, resolution: float = 0.02) -> tuple[int, int]:
        """Number of map cells ``(nx, ny)`` the footprint covers: ``(8, 3)`` at 0.02 m.

        Each count is ``round(size / resolution)``; a quadratic fit needs at least 3 per axis,
        so a coarser resolution raises ``ValueError``.
        """
        resolution = check_resolution(resolution)
        nx = round(self.length / resolution)
        ny = round(self.width / resolution)
        if nx < 3 or ny < 3:
            raise ValueError(
                f"resolution {resolution} m is too coarse for a {self.length} x {self.width} m "
                f"footprint: it covers {nx} x {ny} cells, a quadratic fit needs at least 3 x 3"
            )
        return nx, ny

    def footprint_offsets(self, resolution: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre offsets ``(x (nx,), y (ny,))`` of the footprint from its centre [m]."""
        nx, ny = self.footprint_cells(resolution)
        x = (np.arange(nx) - (nx - 1) / 2.0) * resolution
        y = (np.arange(ny) - (ny - 1) / 2.0) * resolution
        return x, y

    def footprint_window(self, resolution: float = 0.02) -> tuple[tuple[int, int], tuple[int, int]]:
        """Cells before and after the candidate cell covered by the footprint, per axis.

        Returns ``((before_x, after_x), (before_y, after_y))``: ``(4, 3), (1, 1)`` at 0.02 m.
        """
        nx, ny = self.footprint_cells(resolution)
        return (nx // 2, nx - nx // 2 - 1), (ny // 2, ny - ny // 2 - 1)


#: Ball foot, ANYmal C's own (paper Fig. 3, (14)).
BALL = FootShape(2.4, 2.4)
#: Flat foot (paper Fig. 3, (15)).
FLAT = FootShape(0.0, 0.0)
#: SoftFoot-Q, the adaptive foot (paper Fig. 3, (16)).
SOFT = FootShape(-2.4, 0.0)

#: The feet by name: use these names everywhere (notebooks, profiles, results keys).
PRESETS: dict[str, FootShape] = {"ball": BALL, "flat": FLAT, "soft": SOFT}


def get_foot(name: str) -> FootShape:
    """A preset foot by name (``"ball"``, ``"flat"``, ``"soft"``)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown foot {name!r}; presets are {sorted(PRESETS)}") from None


def design_grid() -> list[tuple[int, int, FootShape]]:
    """The 5 x 5 grid of the design space with step 1.2, as ``(a, b, foot)`` grid indices."""
    n = round(2 * TRAINED_LIMIT / GRID_STEP) + 1
    values = np.linspace(-TRAINED_LIMIT, TRAINED_LIMIT, n)
    return [
        (a, b, FootShape(round(float(values[a]), 12), round(float(values[b]), 12)))
        for a in range(n)
        for b in range(n)
    ]


def training_feet() -> tuple[FootShape, ...]:
    """The 13 training feet: grid points whose two indices have an even sum (docs/design.md).

    Ordered by ``(C_p, C_r)`` row-major. Contains the three presets.
    """
    return tuple(foot for a, b, foot in design_grid() if (a + b) % 2 == 0)


def unseen_feet() -> tuple[FootShape, ...]:
    """The 12 grid feet the network never sees (odd index sum): the generalisation test."""
    return tuple(foot for a, b, foot in design_grid() if (a + b) % 2 == 1)
