"""The joint controller's arithmetic (:meth:`replicate.sim.robot.Robot.apply_torques`,
:meth:`~replicate.sim.robot.Robot.feedforward`): the stance feet's share of the robot's weight
for the static feed-forward (:func:`stance_forces`) and the running joint tracking error
(:class:`TrackingError`). No PyBullet."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TrackingError", "stance_forces"]


@dataclass
class TrackingError:
    """Running joint tracking error ``q* - q`` of the actuated joints over physics steps."""

    sum_squares: float = 0.0
    count: int = 0
    max_abs: float = 0.0

    def add(self, error: np.ndarray) -> None:
        flat = error.ravel()
        self.sum_squares += float(flat @ flat)
        self.count += flat.size
        self.max_abs = max(self.max_abs, float(np.abs(flat).max()))

    @property
    def rms(self) -> float:
        return float(np.sqrt(self.sum_squares / self.count)) if self.count else 0.0


def stance_forces(feet: np.ndarray, weight: float, load: np.ndarray) -> np.ndarray:
    """Vertical forces ``(4,)`` [N] on the feet that carry ``weight`` [N] with no moment about
    the centre of mass: ``feet (4, 3)`` relative to it in world axes, ``load (4,)`` each leg's
    weight in [0, 1]. The load-weighted minimum-norm solution of ``sum f = weight``,
    ``sum f (x, y) = 0`` (``min sum f_i^2 / load_i``), so a leg's share fades with its load;
    negative forces (the centre of mass outside the support) are clipped and the rest rescaled."""
    load = np.minimum(np.maximum(np.asarray(load, dtype=float), 0.0), 1.0)
    a = np.vstack([np.ones(4), feet[:, 0], feet[:, 1]])  # (3, 4)
    m = (a * load) @ a.T  # symmetric 3 x 3
    # m x = (weight, 0, 0): x = weight m^-1 e_0, m^-1's first column by cofactors (a 3 x 3
    # np.linalg.solve costs more in overhead than this whole function at 250 Hz).
    cofactors = np.array(
        [
            m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1],
            m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2],
            m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0],
        ]
    )
    det = float(m[0] @ cofactors)
    if abs(det) > 1e-12 * float(np.abs(m).max()) ** 3:
        f = load * (a.T @ (cofactors * (weight / det)))
    else:  # fewer than three loaded feet, or collinear ones
        b = np.array([weight, 0.0, 0.0])
        f = load * (a.T @ np.linalg.lstsq(m, b, rcond=None)[0])
    f = np.maximum(f, 0.0)
    total = f.sum()
    return f * (weight / total) if total > 0 else np.full(4, weight / 4)
