"""Kinematics of the thesis arm: model, forward and inverse kinematics, work region, choice.

Pure functions over SI floats with numpy batch forms; nothing here does I/O.
"""

from payload_ctrl.kinematics.arm import ArmModel, JointSpec, default_arm
from payload_ctrl.kinematics.choice import (
    Candidate,
    Choice,
    SolutionVerdict,
    choose_solution,
    feasible_batch,
)
from payload_ctrl.kinematics.forward import ArmPose, forward, forward_batch
from payload_ctrl.kinematics.frames import (
    LEVEL_GRAVITY,
    Frame,
    Mount,
    gravity_in_arm,
    level_to_body,
)
from payload_ctrl.kinematics.inverse import Branch, IkSolution, inverse, inverse_batch
from payload_ctrl.kinematics.region import Box, WorkRegion, default_region

__all__ = [
    "LEVEL_GRAVITY",
    "ArmModel",
    "ArmPose",
    "Box",
    "Branch",
    "Candidate",
    "Choice",
    "Frame",
    "IkSolution",
    "JointSpec",
    "Mount",
    "SolutionVerdict",
    "WorkRegion",
    "choose_solution",
    "default_arm",
    "default_region",
    "feasible_batch",
    "forward",
    "forward_batch",
    "gravity_in_arm",
    "inverse",
    "inverse_batch",
    "level_to_body",
]
