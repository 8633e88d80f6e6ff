"""Three-component vectors, the one type every layer passes points, angles and rates in.

A ``Vec3`` is a plain tuple ``(x, y, z)``; its units are the caller's and its name says them
(``joints_rad``: joint angles in rad, ``end_effector_m``: a point in m, ``rates_rad_s``: body
rates in rad/s, ``velocity_m_s``: m/s). ``NAN3`` is the vector not known (yet).
"""

from __future__ import annotations

import math

Vec3 = tuple[float, float, float]
NAN3: Vec3 = (math.nan, math.nan, math.nan)
"""Every component unknown: a vector not measured or not computed (yet)."""
