"""Calibration of real IMUs before tracking: of each sensor's readings (gyroscope bias,
magnetometer iron, the field's dip; :mod:`limbtrack.calibration.sensors`) and of where it sits
on its segment and how its earth frame is turned (:mod:`limbtrack.calibration.mounting`).

The names here are those the module ``limbtrack.calibration`` offered before it became this
package.
"""

# ruff: noqa: F401, F403, F405

from limbtrack.calibration import mounting, sensors
from limbtrack.calibration.mounting import *
from limbtrack.calibration.sensors import *
from limbtrack.calibration.sensors import (
    ACC_SCALE_TOLERANCE,
    MAX_NORM_MISFIT,
    MIN_DIRECTION_SPREAD,
    MIN_REST_SAMPLES,
    REST_NOISE_FACTOR,
)

__all__ = [*sensors.__all__, *mounting.__all__]
