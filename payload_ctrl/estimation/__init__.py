"""State estimation: the vehicle attitude filter, the vehicle-clock offset, the target tracker.

Plain-float Kalman filters (filterpy's names and formulas, checked against filterpy in the tests;
filterpy itself is not imported here: it costs ~1 s and ~85 MB). Sans-I/O: times are passed in.
See docs/attitude-filter.md.
"""

from payload_ctrl.estimation.angles import (
    body_rates_to_euler_rates,
    euler_to_quaternion,
    quaternion_to_euler,
    wrap_angle,
)
from payload_ctrl.estimation.attitude import AttitudeEstimate, AttitudeFilter, AttitudeFilterConfig
from payload_ctrl.estimation.clock import (
    ClockCounters,
    ClockEvent,
    VehicleClock,
    VehicleClockConfig,
)
from payload_ctrl.estimation.gating import (
    DropReason,
    EstimatorCounters,
    ResetReason,
    SampleVerdict,
)
from payload_ctrl.estimation.target_track import (
    Intercept,
    TargetPrediction,
    TargetTrackConfig,
    TargetTracker,
)

__all__ = [
    "AttitudeEstimate",
    "AttitudeFilter",
    "AttitudeFilterConfig",
    "ClockCounters",
    "ClockEvent",
    "DropReason",
    "EstimatorCounters",
    "Intercept",
    "ResetReason",
    "SampleVerdict",
    "TargetPrediction",
    "TargetTrackConfig",
    "TargetTracker",
    "VehicleClock",
    "VehicleClockConfig",
    "body_rates_to_euler_rates",
    "euler_to_quaternion",
    "quaternion_to_euler",
    "wrap_angle",
]
