r"""Synthetic surface EMG from muscle activations, for testing the Section 2 chain of Xu et al. 2023.

The paper uses measured EMG (ETS FreeEMG300); it gives no signal model. This module uses the
standard amplitude-modulated-noise model, all voltages in millivolts [mV]:

.. math::
    x_c(t) = g_c \, e(a_c(t)) \, s_c(t) + M_c \sin(2\pi f_m t + \varphi_c) + w_c(t)

* :math:`s_c` — Gaussian noise with a flat spectrum on ``band`` (default 20–450 Hz, where
  surface-EMG power lies) and zero elsewhere, unit variance [-];
* :math:`g_c` — ``mvc_rms``: RMS of the EMG component at full activation [mV];
* :math:`e(a) = a^{-1}(a)` — the inverse of eq. (1) with shape factor ``shape_factor`` A and
  R = 1: the normalised envelope that eq. (1) maps back to the activation a. For A = 0 (default)
  e(a) = a, so amplitude ∝ activation;
* :math:`M_c, f_m, \varphi_c` — mains pickup amplitude [mV], frequency [Hz], phase [rad];
* :math:`w_c` — white Gaussian sensor noise of RMS ``noise_rms`` [mV].

For a stationary activation a the rectified mean of the EMG component is
:math:`\sqrt{2/\pi}\, g_c\, e(a)` (mean of |N(0, σ²)| = σ √(2/π)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from .._validate import ConfigError, choice, finite, in_open_interval, nonnegative, positive
from .activation import activation_inverse

__all__ = ["SEMGModel", "band_limited_noise", "resample_activation", "smooth_random_activation",
           "synthesize_emg"]

PerChannel = float | tuple[float, ...]


def _per_channel_param(name: str, value, check) -> PerChannel:
    a = np.asarray(value, dtype=float)
    if a.ndim > 1 or a.size == 0:
        raise ConfigError(f"{name} must be a number or a list of one number per channel, got {value!r}")
    vals = tuple(check(name, v) for v in np.atleast_1d(a))
    return vals[0] if a.ndim == 0 else vals


def _broadcast(name: str, value: PerChannel, channels: int) -> np.ndarray:
    """A per-channel parameter as a (channels, 1) column."""
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.size not in (1, channels):
        raise ConfigError(f"{name} has {a.size} entries for {channels} channels")
    return np.broadcast_to(a, (channels,))[:, None]


@dataclass(frozen=True)
class SEMGModel:
    """Parameters of the synthetic surface-EMG model (module docstring), voltages in [mV].

    Per-channel parameters take a number (all channels) or a tuple with one entry per channel.

    Parameters
    ----------
    fs : float
        Sampling rate [Hz].
    band : (float, float)
        Band of the EMG noise [Hz], 0 < low < high < fs/2.
    mvc_rms : float or tuple
        RMS of the EMG component at activation 1 [mV], > 0 (default 0.5, typical of large muscles).
    mains_amplitude : float or tuple
        Peak amplitude of the mains pickup [mV], >= 0.
    mains_frequency : float
        Mains frequency [Hz].
    mains_phase : float or tuple
        Mains phase at t = 0 [rad].
    noise_rms : float
        RMS of the white sensor noise [mV], >= 0 (default 5 µV).
    shape_factor : float
        A of eq. (1), <= 0; the EMG amplitude is g · a⁻¹(activation) so that eq. (1) with this A
        recovers the activation from the normalised envelope. 0: amplitude ∝ activation.
    """

    fs: float = 1024.0
    band: tuple[float, float] = (20.0, 450.0)
    mvc_rms: PerChannel = 0.5
    mains_amplitude: PerChannel = 0.1
    mains_frequency: float = 50.0
    mains_phase: PerChannel = 0.0
    noise_rms: float = 0.005
    shape_factor: float = 0.0

    def __post_init__(self):
        nyq = positive("fs", self.fs) / 2.0
        band = tuple(self.band)
        if len(band) != 2:
            raise ConfigError(f"band must be (low, high) [Hz], got {self.band!r}")
        low = in_open_interval("band[0]", band[0], 0.0, nyq)
        high = in_open_interval("band[1]", band[1], 0.0, nyq)
        if not low < high:
            raise ConfigError(f"band must have low < high, got {self.band!r}")
        object.__setattr__(self, "band", (low, high))
        object.__setattr__(self, "mvc_rms", _per_channel_param("mvc_rms", self.mvc_rms, positive))
        object.__setattr__(self, "mains_amplitude",
                           _per_channel_param("mains_amplitude", self.mains_amplitude, nonnegative))
        object.__setattr__(self, "mains_phase", _per_channel_param("mains_phase", self.mains_phase, finite))
        in_open_interval("mains_frequency", self.mains_frequency, 0.0, nyq)
        nonnegative("noise_rms", self.noise_rms)
        A = finite("shape_factor", self.shape_factor)
        if A > 0.0:
            raise ConfigError(f"shape_factor must be <= 0 (eq. (1): A < 0), got {self.shape_factor!r}")


def band_limited_noise(channels: int, samples: int, fs: float, band: tuple[float, float],
                       rng: np.random.Generator) -> np.ndarray:
    """Gaussian noise (channels, samples), flat on ``band`` [Hz] and zero elsewhere, variance 1.

    Built in the frequency domain: independent complex Gaussian DFT bins on the band (never the
    DC or Nyquist bin), so each sample is N(0, 1) exactly (the record is circular).
    """
    f = np.fft.rfftfreq(samples, 1.0 / fs)
    k = np.flatnonzero((f >= band[0]) & (f <= band[1]) & (f > 0.0) & (f < fs / 2.0))
    if k.size == 0:
        raise ConfigError(f"no DFT bin of a {samples}-sample record lies in the band {band} Hz")
    X = np.zeros((channels, f.size), dtype=complex)
    X[:, k] = rng.standard_normal((channels, k.size)) + 1j * rng.standard_normal((channels, k.size))
    # x_n = (2/N) Σ_k Re(X_k e^{iθ}), each term N(0, 1): Var x_n = 4 K / N²
    return np.fft.irfft(X, n=samples, axis=-1) * (samples / (2.0 * np.sqrt(k.size)))


def _activations(name: str, a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] == 0:
        raise ConfigError(f"{name} must have shape (channels, samples), got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0.0) or np.any(a > 1.0):
        raise ConfigError(f"{name} must be finite and lie in [0, 1]")
    return a


def synthesize_emg(activation, model: SEMGModel = SEMGModel(), *,
                   rng: np.random.Generator | int) -> np.ndarray:
    """Raw surface EMG [mV], shape (channels, samples), from activations sampled at ``model.fs``.

    Parameters
    ----------
    activation : array_like, shape (channels, samples)
        True muscle activations in [0, 1] at ``model.fs`` (see :func:`resample_activation`).
    model : SEMGModel
    rng : numpy.random.Generator or int
        The random source, or a seed for ``numpy.random.default_rng``.
    """
    a = _activations("activation", activation)
    rng = np.random.default_rng(rng)
    channels, n = a.shape
    amplitude = _broadcast("mvc_rms", model.mvc_rms, channels) * activation_inverse(a, model.shape_factor)
    x = amplitude * band_limited_noise(channels, n, model.fs, model.band, rng)
    t = np.arange(n) / model.fs
    x += _broadcast("mains_amplitude", model.mains_amplitude, channels) * np.sin(
        2.0 * np.pi * model.mains_frequency * t + _broadcast("mains_phase", model.mains_phase, channels))
    if model.noise_rms > 0.0:
        x += model.noise_rms * rng.standard_normal((channels, n))
    return x


def resample_activation(t, a, fs: float = 1024.0, method: str = "pchip") -> tuple[np.ndarray, np.ndarray]:
    """Activations sampled at times ``t`` (any, even irregular, rate) → samples at ``fs``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Strictly increasing sample times [s], n >= 2.
    a : array_like, shape (channels, n) or (n,)
        Activations in [0, 1].
    fs : float
        Output rate [Hz].
    method : {"pchip", "linear"}
        Interpolant. Both stay within the range of the data (PCHIP is monotone between samples and
        C¹), so the output stays in [0, 1].

    Returns
    -------
    t_out : ndarray, shape (m,)
        t[0] + k / fs for every such time <= t[-1] [s].
    a_out : ndarray, shape (channels, m) or (m,)
        Interpolated activations, same ndim as ``a``.
    """
    fs = positive("fs", fs)
    choice("method", method, ("pchip", "linear"))
    t = np.asarray(t, dtype=float)
    a_in = np.asarray(a, dtype=float)
    a2 = np.atleast_2d(a_in)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise ConfigError("t must be a finite, strictly increasing vector of >= 2 times")
    if a_in.ndim > 2 or a2.shape[1] != t.size:
        raise ConfigError(f"a must have shape (channels, {t.size}) or ({t.size},), got {a_in.shape}")
    _activations("a", a2)
    m = int(np.floor((t[-1] - t[0]) * fs * (1.0 + 1e-12))) + 1
    t_out = t[0] + np.arange(m) / fs
    t_out = np.minimum(t_out, t[-1])
    if method == "linear":
        out = np.stack([np.interp(t_out, t, row) for row in a2])
    else:
        out = PchipInterpolator(t, a2, axis=1)(t_out)
    out = np.clip(out, 0.0, 1.0)  # rounding only: both interpolants respect the data range
    return t_out, (out[0] if a_in.ndim == 1 else out)


def smooth_random_activation(channels: int, duration: float, fs: float = 1024.0, bandwidth: float = 2.0,
                             *, rng: np.random.Generator | int) -> np.ndarray:
    """A smooth random activation (channels, samples) spanning exactly [0, 1] per channel.

    Gaussian noise band-limited to (0, ``bandwidth``] Hz, min-max scaled per channel: a test
    signal with the slow content of voluntary contractions.
    """
    n = int(round(positive("duration", duration) * positive("fs", fs)))
    if isinstance(channels, bool) or int(channels) != channels or channels < 1:
        raise ConfigError(f"channels must be an integer >= 1, got {channels!r}")
    z = band_limited_noise(int(channels), n, fs, (1e-12, positive("bandwidth", bandwidth)),
                           np.random.default_rng(rng))
    lo = z.min(axis=1, keepdims=True)
    return (z - lo) / (z.max(axis=1, keepdims=True) - lo)
