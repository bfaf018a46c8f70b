"""EMG processing for EMG-driven torque estimation (Xu et al. 2023, Section 2)."""

from .activation import activation, activation_inverse

__all__ = ["activation", "activation_inverse"]
