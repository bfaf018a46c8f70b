"""Metrics computed from runs."""

from .han import han_trial_metrics
from .trial import stiffness_mean, trial_metrics
from .xu import dimensionless_squared_jerk, energy_per_unit_distance, normalized_emg, rmse

__all__ = ["trial_metrics", "stiffness_mean", "han_trial_metrics", "dimensionless_squared_jerk", "energy_per_unit_distance",
           "normalized_emg", "rmse"]
