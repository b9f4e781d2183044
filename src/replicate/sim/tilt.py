"""The base's roll and pitch feedback (a PI on the measured attitude): the walk's stance legs
take their targets in the planned base frame turned against the error, so that the base tracks
its planned pose instead of settling into the soles' and joints' compliance (a base-pose feedback
as a whole-body controller's). Gains and clamps: :mod:`replicate.sim.walk_config`."""

from __future__ import annotations

import numpy as np

from replicate.sim import gait
from replicate.sim.walk_config import (
    CONTROL_EVERY,
    TILT_GAIN,
    TILT_INTEGRAL_GAIN,
    TILT_INTEGRAL_LIMIT,
    TILT_LIMIT,
    TIME_STEP,
)

__all__ = ["TiltFeedback"]


class TiltFeedback:
    """The PI's state (the roll and pitch error's integral [rad s], clamped to
    :data:`TILT_INTEGRAL_LIMIT`) and its step (:meth:`corrected`), once per control update of
    ``dt`` seconds."""

    def __init__(self, dt: float = CONTROL_EVERY * TIME_STEP) -> None:
        self.dt = dt
        self.integral = np.zeros(2)

    def corrected(self, planned: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """The planned base rotation ``planned`` (3 x 3, world) turned against the roll and pitch
        of ``measured`` relative to it (body frame): by ``-(TILT_GAIN e + TILT_INTEGRAL_GAIN
        integral)``, each clamped to :data:`TILT_LIMIT`; the integral advances by ``e dt``."""
        error_rotation = planned.T @ measured  # body frame
        error = np.array([error_rotation[2, 1], -error_rotation[2, 0]])  # roll, pitch [rad]
        integral = self.integral + error * self.dt
        limit = TILT_INTEGRAL_LIMIT
        self.integral = np.minimum(np.maximum(integral, -limit), limit)
        correction = -(TILT_GAIN * error + TILT_INTEGRAL_GAIN * self.integral)
        correction = np.minimum(np.maximum(correction, -TILT_LIMIT), TILT_LIMIT)
        return planned @ gait.rpy_matrix(np.array([correction[0], correction[1], 0.0]))
