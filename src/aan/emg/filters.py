r"""Surface-EMG conditioning chain of Xu et al. 2023, Section 2: raw EMG → envelope u of eq. (1).

The paper states only: "sampled at 1,024 Hz, bandpass filtered from 10 Hz to 500 Hz, and then
notch filtered at 50 Hz". Everything after that is silent in the paper and chosen here as the
standard linear-envelope pipeline that produces the "post-processed EMG value" u of eq. (1):

1. band-pass 10–500 Hz, Butterworth, ``band_order`` N per edge (an order-2N filter, N
   second-order sections);
2. notch at the mains frequency (50 Hz, or 60 Hz), ``scipy.signal.iirnotch`` with quality
   factor Q (−3 dB width f0/Q = 1.67 Hz for Q = 30);
3. full-wave rectification |·|;
4. low-pass linear envelope, Butterworth, ``envelope_order`` at ``envelope_cutoff`` (6 Hz);
5. optional division by the per-channel MVC envelope R (the R of eq. (1)), which makes u/R
   dimensionless with u = R at maximum voluntary contraction.

All filters are second-order sections (``output='sos'``; the notch through ``tf2sos``).

**The 500 Hz edge.** 500 Hz is 0.977 of the Nyquist frequency 512 Hz. The bilinear-transform
Butterworth design is still well posed there: for N = 4 the largest pole magnitude is 0.977,
the gain is exactly −3.01 dB at 500 Hz (and ≈ −62 dB at 510 Hz), and below 300 Hz the band-pass
agrees with a plain 10 Hz N-th order high-pass to within 0.04 dB. In effect the upper edge only
removes the last 12 Hz below Nyquist, where surface EMG carries no power; the filter behaves as
a 10 Hz high-pass.

**Two modes.** :meth:`EMGProcessor.offline` is zero-phase (``sosfiltfilt``): no lag, but each
filter is applied twice, so its magnitude response is squared (the envelope is −6 dB at its
cutoff). :meth:`EMGProcessor.stream` returns an :class:`EMGStream`, causal (``sosfilt`` with
state carried between chunks): chunked processing equals one-chunk processing bit for bit. The
causal envelope lags the zero-phase one by about the DC group delay of the envelope low-pass,
1/(2π f_c sin(π/(2n))) for a Butterworth of order n (37.5 ms for n = 2, 69 ms for n = 4 at
6 Hz; :func:`envelope_group_delay`), plus 1-5 ms; :func:`envelope_lag` measures it by
cross-correlation: ≈ 39, 56, 73 ms for n = 2, 3, 4 (≈ 19 ms for n = 1, below its 26.5 ms
group delay, because a first-order envelope leaks the rectified broadband noise).

**Notch settling.** A Q = 30 notch has poles of radius r = 0.9949 at fs = 1024 Hz, so mains
pickup that appears at the start of a stream (or at either edge of an offline record) decays
only at −20 log10(r) · fs = 45.5 dB/s (:func:`notch_decay_rate`): still ≈ −45 dB after 1 s.
Discard the first :func:`notch_settling_time` seconds of a stream (0.88 s for 40 dB), or record
margins: at the edges of an offline record the mains envelope reaches ≈ 0.5 of its unfiltered
value 2M/π. In steady state the notch has a zero on the unit circle (< −100 dB at exactly
50 Hz), but its stopband is narrow: ≥ 30 dB only within ±0.026 Hz, 12.6 dB at 50 ± 0.2 Hz,
5.7 dB at ± 0.5 Hz — lower Q if the grid frequency drifts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral

import numpy as np
from scipy import signal

from .._validate import ConfigError, finite, in_open_interval, nonnegative, positive

__all__ = [
    "EMGFilterConfig",
    "EMGProcessor",
    "EMGStream",
    "envelope_group_delay",
    "envelope_lag",
    "mvc_from_recording",
    "notch_decay_rate",
    "notch_settling_time",
]

_MAINS = (50.0, 60.0)
# Offline padding is even reflection for both stages: odd reflection (sosfiltfilt's default,
# 2 x[0] − x[−k]) inflates the band-passed RMS near the edges by ~18 % and, on the rectified
# signal, starts the envelope at a random level. The envelope low-pass is padded by this many
# of its time constants 1/(2π f_c) so that its initial state is forgotten before the record.
_ENVELOPE_PAD_TIME_CONSTANTS = 20.0


def _order(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < 1:
        raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class EMGFilterConfig:
    """Parameters of the EMG conditioning chain (validated at construction).

    Parameters
    ----------
    fs : float
        Sampling rate [Hz] (paper: 1024).
    band : (float, float)
        Band-pass edges [Hz], 0 < low < high < fs/2 (paper: 10, 500).
    band_order : int
        Butterworth order N per band edge; the band-pass has order 2N (paper: silent; 4).
    mains : float
        Notch frequency [Hz], 50 or 60 (paper: 50).
    notch_q : float
        Notch quality factor Q = f0 / (−3 dB width) [-] (paper: silent; 30).
    envelope_cutoff : float
        Cut-off of the envelope low-pass [Hz] (paper: silent; 6).
    envelope_order : int
        Butterworth order of the envelope low-pass (paper: silent; 2).
    """

    fs: float = 1024.0
    band: tuple[float, float] = (10.0, 500.0)
    band_order: int = 4
    mains: float = 50.0
    notch_q: float = 30.0
    envelope_cutoff: float = 6.0
    envelope_order: int = 2

    def __post_init__(self):
        fs = positive("fs", self.fs)
        nyq = fs / 2.0
        band = tuple(self.band)
        if len(band) != 2:
            raise ConfigError(f"band must be (low, high) [Hz], got {self.band!r}")
        low = in_open_interval("band[0]", band[0], 0.0, nyq)
        high = in_open_interval("band[1]", band[1], 0.0, nyq)
        if not low < high:
            raise ConfigError(f"band must have low < high, got {self.band!r}")
        _order("band_order", self.band_order)
        _order("envelope_order", self.envelope_order)
        mains = finite("mains", self.mains)
        if mains not in _MAINS:
            raise ConfigError(f"mains must be one of {_MAINS} [Hz], got {self.mains!r}")
        if not mains < nyq:
            raise ConfigError(f"mains must be below fs/2 = {nyq} Hz, got {self.mains!r}")
        positive("notch_q", self.notch_q)
        in_open_interval("envelope_cutoff", self.envelope_cutoff, 0.0, nyq)
        object.__setattr__(self, "band", (low, high))

    def bandpass_sos(self) -> np.ndarray:
        """Band-pass SOS, shape (band_order, 6)."""
        return signal.butter(self.band_order, self.band, btype="bandpass", fs=self.fs, output="sos")

    def notch_sos(self) -> np.ndarray:
        """Mains notch SOS, shape (1, 6)."""
        b, a = signal.iirnotch(self.mains, self.notch_q, fs=self.fs)
        return signal.tf2sos(b, a)

    def front_sos(self) -> np.ndarray:
        """Band-pass followed by the notch (the pre-rectification filter), SOS."""
        return np.vstack([self.bandpass_sos(), self.notch_sos()])

    def envelope_sos(self) -> np.ndarray:
        """Envelope low-pass SOS."""
        return signal.butter(self.envelope_order, self.envelope_cutoff, btype="lowpass", fs=self.fs,
                             output="sos")


def notch_decay_rate(config: EMGFilterConfig) -> float:
    """Decay rate of the notch transient, −20 log10(r) · fs [dB/s], r = notch pole radius."""
    r = float(np.abs(signal.sos2zpk(config.notch_sos())[1]).max())
    return -20.0 * math.log10(r) * config.fs


def notch_settling_time(config: EMGFilterConfig, attenuation_db: float = 40.0) -> float:
    """Time [s] for the notch transient to decay by ``attenuation_db`` [dB] (from the pole radius)."""
    return positive("attenuation_db", attenuation_db) / notch_decay_rate(config)


def envelope_group_delay(config: EMGFilterConfig) -> float:
    """DC group delay [s] of the causal envelope low-pass (closed form for an analogue Butterworth).

    τ = 1 / (2π f_c sin(π / (2n))); the bilinear warping at f_c / fs = 6 / 1024 is negligible.
    """
    return 1.0 / (2.0 * math.pi * config.envelope_cutoff * math.sin(math.pi / (2 * config.envelope_order)))


def _samples(name: str, x, channels: int | None) -> np.ndarray:
    """``x`` as a finite float array (channels, samples), checked against ``channels``."""
    a = np.asarray(x, dtype=float)
    if a.ndim != 2:
        raise ConfigError(f"{name} must have shape (channels, samples), got ndim {a.ndim}")
    if channels is not None and a.shape[0] != channels:
        raise ConfigError(f"{name} must have {channels} channels (rows), got {a.shape[0]}")
    if a.shape[0] == 0:
        raise ConfigError(f"{name} must have at least one channel")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} has non-finite samples")
    return a


def _checked(out: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(out)):
        raise FloatingPointError("EMG envelope overflowed (input amplitude too large)")
    return out


class EMGProcessor:
    """Raw EMG (channels, samples) → linear envelope u, optionally normalised by the MVC R.

    Parameters
    ----------
    config : EMGFilterConfig
        Filter parameters.
    mvc : array_like, shape (channels,), optional
        MVC envelope R per channel (same unit as the raw EMG, e.g. [mV]); see
        :func:`mvc_from_recording`. With R, outputs are u / R [-]; without, u in the raw unit.

    Notes
    -----
    The envelope is a linear low-pass of |x|: after an abrupt offset it can undershoot zero by a
    few percent of the step (Butterworth step response, 4.3 % for order 2). It is not clipped.
    """

    def __init__(self, config: EMGFilterConfig = EMGFilterConfig(), mvc=None):
        self.config = config
        self._front = config.front_sos()
        self._envelope = config.envelope_sos()
        if mvc is None:
            self.mvc = None
        else:
            r = np.asarray(mvc, dtype=float)
            if r.ndim != 1 or r.size == 0:
                raise ConfigError(f"mvc must be a vector of one R per channel, got shape {r.shape}")
            if not np.all(np.isfinite(r)) or np.any(r <= 0.0):
                raise ConfigError(f"mvc must be finite and > 0, got {r.tolist()}")
            r.setflags(write=False)
            self.mvc = r
        self.channels = None if self.mvc is None else self.mvc.size
        # scipy's default pad length, 3 (2 sections + 1) samples; the record must be longer
        self._front_pad = 3 * (2 * len(self._front) + 1)
        self._envelope_pad = math.ceil(_ENVELOPE_PAD_TIME_CONSTANTS * config.fs
                                       / (2.0 * math.pi * config.envelope_cutoff))

    def _normalise(self, u: np.ndarray) -> np.ndarray:
        return u if self.mvc is None else u / self.mvc[:, None]

    def offline(self, raw) -> np.ndarray:
        """Zero-phase envelope of a whole record, shape (channels, samples).

        Edges are padded by even reflection: the envelope is unbiased up to the first and last
        sample, with √2 times the mid-record fluctuation there (reflection reuses the samples).
        The first and last ~``notch_settling_time`` seconds carry the notch transient if the
        record has mains pickup.
        """
        x = _samples("raw", raw, self.channels)
        n = x.shape[1]
        if n <= self._front_pad:
            raise ConfigError(f"raw must have more than {self._front_pad} samples for zero-phase "
                              f"filtering, got {n}")
        y = np.abs(signal.sosfiltfilt(self._front, x, axis=-1, padtype="even", padlen=self._front_pad))
        u = signal.sosfiltfilt(self._envelope, y, axis=-1, padtype="even",
                               padlen=min(n - 1, self._envelope_pad))
        return _checked(self._normalise(u))

    def stream(self) -> "EMGStream":
        """A causal streaming processor with its own zero initial state."""
        return EMGStream(self)


class EMGStream:
    """Causal chunk-by-chunk envelope: ``process`` keeps the filter state between calls.

    Processing a signal in any split into chunks gives exactly (bitwise) the result of processing
    it in one chunk. The state starts at zero (the signal is taken as zero before the first
    sample); the channel count is fixed by R or, without R, by the first chunk.
    """

    def __init__(self, processor: EMGProcessor):
        self._p = processor
        self.reset()

    def reset(self) -> None:
        """Forget the filter state (and, without R, the channel count)."""
        self.channels = self._p.channels
        self._zf = None
        self._ze = None

    def process(self, chunk) -> np.ndarray:
        """Envelope of the next chunk (channels, samples) → (channels, samples); samples may be 0."""
        x = _samples("chunk", chunk, self.channels)
        if self._zf is None:
            self.channels = x.shape[0]
            self._zf = np.zeros((len(self._p._front), self.channels, 2))
            self._ze = np.zeros((len(self._p._envelope), self.channels, 2))
        if x.shape[1] == 0:
            return x.copy()
        y, self._zf = signal.sosfilt(self._p._front, x, axis=-1, zi=self._zf)
        u, self._ze = signal.sosfilt(self._p._envelope, np.abs(y), axis=-1, zi=self._ze)
        return _checked(self._p._normalise(u))


def mvc_from_recording(raw, config: EMGFilterConfig = EMGFilterConfig(), window: float = 0.5,
                       trim: float = 1.0) -> np.ndarray:
    """MVC envelope R per channel from an MVC recording, shape (channels,).

    R is the peak over time of the ``window``-second moving average of the zero-phase envelope
    (the usual "peak of the mean amplitude in a 0.5 s window"; the paper is silent), ignoring
    ``trim`` seconds at both ends, where an offline envelope carries the notch transient of any
    mains pickup and the reflection padding (up to ~5-10 % on a pure tone). ``window=0`` takes the
    plain envelope peak, which is biased upwards by the envelope's own noise (≈ +20-30 % on a
    5 s synthetic contraction with the defaults, against ≈ +3-6 % with 0.5 s).

    Parameters
    ----------
    raw : array_like, shape (channels, samples)
        Raw EMG of a maximum voluntary isometric contraction [raw unit, e.g. mV].
    config : EMGFilterConfig
    window : float
        Averaging window [s], >= 0.
    trim : float
        Ignored margin at each end [s], >= 0; the record must be longer than 2 trim + window.
    """
    u = EMGProcessor(config).offline(raw)
    n = int(round(nonnegative("window", window) * config.fs))
    m = int(round(nonnegative("trim", trim) * config.fs))
    if u.shape[1] - 2 * m < max(n, 1):
        raise ConfigError(f"the record ({u.shape[1] / config.fs} s) must be longer than 2 trim + window "
                          f"= {2 * trim + window} s")
    u = u[:, m:u.shape[1] - m]
    if n > 1:
        c = np.cumsum(np.pad(u, ((0, 0), (1, 0))), axis=1)
        u = (c[:, n:] - c[:, :-n]) / n
    r = u.max(axis=1)
    if np.any(r <= 0.0):
        raise ConfigError(f"the MVC recording has no positive envelope on channels "
                          f"{np.flatnonzero(r <= 0.0).tolist()}")
    return r


def envelope_lag(config: EMGFilterConfig = EMGFilterConfig(), *, seed: int = 0,
                 duration: float = 30.0) -> float:
    """Measured lag [s] of the causal envelope behind the zero-phase one.

    Synthetic EMG (:func:`aan.emg.synth.synthesize_emg`, seeded) amplitude-modulated by a smooth
    random activation (band-limited to 0–2 Hz, the band of voluntary movement) is processed in
    both modes; the lag is the peak of their cross-correlation over the record without its first
    and last 2 s, refined by a parabola through the three samples around the peak.
    """
    from .synth import SEMGModel, smooth_random_activation, synthesize_emg

    rng = np.random.default_rng(seed)
    a = smooth_random_activation(1, positive("duration", duration), fs=config.fs, bandwidth=2.0, rng=rng)
    raw = synthesize_emg(a, SEMGModel(fs=config.fs, mains_amplitude=0.0), rng=rng)
    p = EMGProcessor(config)
    causal = p.stream().process(raw)[0]
    zero_phase = p.offline(raw)[0]
    m = int(2 * config.fs)
    if causal.size <= 2 * m + 2:
        raise ConfigError(f"duration must exceed 4 s, got {duration!r}")
    x = zero_phase[m:-m] - zero_phase[m:-m].mean()
    max_lag = int(0.5 * config.fs)
    # xc[k] = Σ_i x[i] causal[m + k + i], k = 0..max_lag (x has zero mean, so the causal mean drops out)
    xc = signal.correlate(causal[m:m + x.size + max_lag], x, mode="valid")
    k = int(np.argmax(xc))
    peak = float(k)
    if 0 < k < max_lag:
        y0, y1, y2 = xc[k - 1:k + 2]
        peak += 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return peak / config.fs
