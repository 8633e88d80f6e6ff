"""Whether a grab on a tracked target holds the object: the arm's own estimate, with its error.

At each STATUS that reports the magnet ON, the magnet is where the measured joints put it
(forward kinematics) and the object where the camera's latest fixes kept from it
(``core.contact``), or, when they did not keep one offset, where the target's track predicts it
(a look that is reported, never a capture: ``GrabEstimate.held``). Neither is exact: the fixes
by the camera's noise over their number, the track by what its innovations bear out
(``TargetPrediction.noise_scale``), the attitude by its filter's variance times the lever to the
object, the vehicle's position by the acceleration it may have had since its last
LOCAL_POSITION_NED, the joints by half a servo tick. Taken as one isotropic Gaussian of the
largest of those spreads, the chance that the magnet is within ``GRAB_CAPTURE_RADIUS_M`` of the
object has a closed form (:func:`capture_probability`); a grab is done at the first STATUS at
which the object kept with the magnet at ``GRAB_CONFIDENCE`` at least, MISSED when none is by
the end of the grab's time (``core.requests``). Distances in m, times in s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from payload_ctrl.kinematics.arm import TICK_RAD
from payload_ctrl.vectors import Vec3

GRAB_CAPTURE_RADIUS_M = 0.015
"""The magnet, on, holds the object when it is within this (m) of the object's point."""
GRAB_CONFIDENCE = 0.85
"""A grab is answered done only when the magnet is within the capture radius with at least this
probability, by the arm's own estimate; else MISSED."""
VEHICLE_ACCEL_M_S2 = 0.5
"""The vehicle's acceleration (m/s^2) that may have gone unseen since its last position, 1 sigma:
a hover's in gusts (the dead reckoning takes the velocity, not the change of it; gusts of
0.8 m/s over their 2 s correlation time change it by about 0.4 m/s^2). With LOCAL_POSITION_NED
at 10 Hz it adds up to 2.5 mm; at 2 Hz (a low stream rate) up to 63 mm, and grabs are then
MISSED: the arm does not know where the vehicle is well enough."""
JOINT_STD_RAD = TICK_RAD / math.sqrt(12.0)
"""A measured joint's error (rad): uniform over one servo tick."""


class GrabEstimate(NamedTuple):
    """Where the magnet is against the object, as the arm knows it."""

    miss_m: float
    """Magnet to the object's predicted point (m)."""
    sigma_m: float
    """The estimate's error, per axis (m, one standard deviation)."""
    probability: float
    """That the magnet is truly within ``GRAB_CAPTURE_RADIUS_M`` of the object."""
    held: bool = False
    """Judged by the fixes that kept with the magnet (``core.contact``), not by the track."""

    @property
    def on_target(self) -> bool:
        """Whether the grab holds the object: the object kept with the magnet (``held``) and
        within the capture radius at ``GRAB_CONFIDENCE``."""
        return self.held and self.probability >= GRAB_CONFIDENCE


def _phi(x: float) -> float:
    return math.exp(-0.5 * x * x) / math.sqrt(2.0 * math.pi)


def _big_phi(x: float) -> float:
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


def capture_probability(miss_m: float, sigma_m: float, radius_m: float) -> float:
    """P(|m + e| <= radius) for ``|m| = miss_m`` and ``e`` isotropic Gaussian, ``sigma_m`` per axis.

    The non-central chi distribution with 3 degrees of freedom, in closed form (``u = miss /
    sigma``, ``r = radius / sigma``): ``Phi(r - u) + Phi(r + u) - 1 + (phi(r + u) - phi(r - u)) /
    u``, which tends to the chi-square CDF ``2 Phi(r) - 1 - 2 r phi(r)`` as ``u -> 0``.
    ``sigma_m = 0``: 1 when ``miss_m <= radius_m``, else 0.
    """
    if not (miss_m >= 0.0 and sigma_m >= 0.0 and radius_m >= 0.0):
        raise ValueError(f"capture probability needs non-negative values, got {miss_m}, {sigma_m}")
    if sigma_m == 0.0:
        return 1.0 if miss_m <= radius_m else 0.0
    u, r = miss_m / sigma_m, radius_m / sigma_m
    if u < 1e-6:
        p = 2.0 * _big_phi(r) - 1.0 - 2.0 * r * _phi(r)
    else:
        p = _big_phi(r - u) + _big_phi(r + u) - 1.0 + (_phi(r + u) - _phi(r - u)) / u
    return min(1.0, max(0.0, p))


def estimate_error_m(
    track_var_m2: float,
    tilt_var_rad2: float,
    yaw_var_rad2: float,
    lever_m: Vec3,
    position_age_s: float,
    reach_m: float,
) -> float:
    """The grab estimate's error per axis (m, 1 sigma): the largest spreads added in quadrature.

    Parameters
    ----------
    track_var_m2:
        The track's largest position variance (m^2), scaled by what its innovations bear out.
    tilt_var_rad2, yaw_var_rad2:
        The attitude filter's larger roll/pitch variance and its yaw variance (rad^2). The object
        is at ``lever_m`` (m, arm frame) from the vehicle's centre: a tilt error moves it by the
        whole lever times the angle, a yaw error only by the lever's horizontal part.
    position_age_s:
        How old (s) the vehicle position dead-reckoned to now is.
    reach_m:
        The magnet's distance from the arm base (m): the lever of each joint's error.
    """
    drift = 0.5 * VEHICLE_ACCEL_M_S2 * position_age_s * position_age_s
    joints = 3.0 * (reach_m * JOINT_STD_RAD) ** 2
    lever2 = lever_m[0] * lever_m[0] + lever_m[1] * lever_m[1]
    attitude = tilt_var_rad2 * (lever2 + lever_m[2] * lever_m[2]) + yaw_var_rad2 * lever2
    return math.sqrt(track_var_m2 + attitude + drift * drift + joints)
