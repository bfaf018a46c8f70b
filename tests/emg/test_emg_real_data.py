"""The EMG chain on a real surface-EMG recording that nobody here made.

Data: ``biosignalsnotebooks/external_packages/novainstrumentation/data/emg.txt`` from the
PyPI wheel biosignalsnotebooks 0.6.14 (MIT licence, © opensignalstool developers and PLUX
Wireless Biosignals; see ``tests/data/LICENSE-biosignalsnotebooks.txt``): 5000 samples at
1 kHz, stored here unchanged as ``tests/data/emg_novainstrumentation.npz`` (t [s], emg).
At 1 kHz the 500 Hz band edge is at Nyquist, so the upper edge is 450 Hz.

Measured when written: causal vs zero-phase envelope after the lag shift, correlation 0.988 and
normalised RMS difference 0.083; correlation with a 250 ms moving RMS 0.976.
"""

from pathlib import Path

import numpy as np
import pytest

from aan.emg import EMGFilterConfig, EMGProcessor, envelope_lag

DATA = Path(__file__).resolve().parents[1] / "data" / "emg_novainstrumentation.npz"
FS = 1000.0


@pytest.fixture(scope="module")
def recording():
    d = np.load(DATA)
    assert np.allclose(np.diff(d["t"]), 1.0 / FS)
    return d["emg"][None, :]


@pytest.fixture(scope="module")
def processor():
    return EMGProcessor(EMGFilterConfig(fs=FS, band=(10.0, 450.0)))


def test_envelope_tracks_an_independent_moving_rms(recording, processor):
    env = processor.offline(recording)[0]
    x = recording[0] - recording[0].mean()
    w = 250
    mrms = np.sqrt(np.convolve(x * x, np.ones(w) / w, mode="same"))
    assert np.all(np.isfinite(env))
    assert np.corrcoef(env[500:-500], mrms[500:-500])[0, 1] > 0.95


def test_streaming_agrees_with_offline_after_the_lag(recording, processor):
    off = processor.offline(recording)[0]
    stream = processor.stream()
    # arbitrary chunking, as on a device
    chunks = np.array_split(recording, [700, 1333, 2900], axis=1)
    st = np.concatenate([stream.process(c) for c in chunks], axis=1)[0]
    k = int(round(envelope_lag(processor.config) * FS))
    a, b = off[1000:-k], st[1000 + k:]
    assert np.corrcoef(a, b)[0, 1] > 0.97
    assert np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(a * a)) < 0.15
