"""What the estimators take in: the vehicle's attitude as its autopilot sent it.

Below the core's vocabulary (``payload_ctrl.core.events``), which takes these as inputs too, so
that the estimators import nothing of the core. Times are seconds on the vehicle's clock
(MAVLink ``time_boot_ms`` / 1000); angles radians, rates rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class AttitudeSample:
    """Vehicle attitude at ``time_boot_s`` (vehicle clock, s); rates NaN when not sent.

    ``delay_s`` is how much older the sample is than its timestamp says (AUTOPILOT_STATE_FOR_GIMBAL_
    DEVICE's estimator delay); ``source`` names the MAVLink message it came from.
    """

    time_boot_s: float
    roll: float
    pitch: float
    yaw: float
    roll_rate: float = float("nan")
    pitch_rate: float = float("nan")
    yaw_rate: float = float("nan")
    delay_s: float = 0.0
    source: str = "ATTITUDE"
