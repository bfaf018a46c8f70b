"""Reference trajectories q_d(t) with derivatives."""

from .reaching import RoundTripReaching, planar_fk, planar_ik, planar_jacobian
from .deformation import DeformationShape, deformation_field, phase_windows
from .gait import GaitReference
from .setpoint import Setpoint

__all__ = ["Setpoint", "RoundTripReaching", "planar_fk", "planar_ik", "planar_jacobian", "GaitReference", "DeformationShape",
           "deformation_field", "phase_windows"]
