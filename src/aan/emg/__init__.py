"""EMG processing for EMG-driven torque estimation (Xu et al. 2023, Section 2)."""

from .activation import activation, activation_inverse
from .filters import (EMGFilterConfig, EMGProcessor, EMGStream, envelope_group_delay, envelope_lag,
                      mvc_from_recording, notch_decay_rate, notch_settling_time)
from .synth import (SEMGModel, band_limited_noise, resample_activation, smooth_random_activation,
                    synthesize_emg)

__all__ = [
    "activation",
    "activation_inverse",
    "EMGFilterConfig",
    "EMGProcessor",
    "EMGStream",
    "envelope_group_delay",
    "envelope_lag",
    "mvc_from_recording",
    "notch_decay_rate",
    "notch_settling_time",
    "SEMGModel",
    "band_limited_noise",
    "resample_activation",
    "smooth_random_activation",
    "synthesize_emg",
]
