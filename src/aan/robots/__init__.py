"""Robot plants. Each exposes packed parameters and ``@njit`` dynamics kernels."""

from .arm2 import Arm2, Arm2Params
from .hipknee import FrictionParams, HipKneeRobot, LegParams, Segment
from .sea import HAN_LINKS, SEAArm2, SEAParams

__all__ = ["Arm2", "Arm2Params", "SEAArm2", "SEAParams", "HAN_LINKS", "HipKneeRobot", "LegParams", "FrictionParams", "Segment"]
