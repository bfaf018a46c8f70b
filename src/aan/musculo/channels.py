"""EMG channels of Xu et al. 2023 (Section 2) and their mapping onto the MyoLeg muscles.

The paper attaches electrodes to gluteus maximus, semimembranosus, biceps femoris,
iliopsoas, sartorius and rectus femoris (hip) and to rectus femoris, vastus
medialis, vastus lateralis, biceps femoris, semimembranosus and semitendinosus
(knee): 9 distinct muscles, :data:`CHANNELS`. The mapping (a muscle's activation is
a weighted sum of channel activations, ``a_muscle = S @ a_channel``):

* glmax1, glmax2, glmax3 ← glmax (one electrode for the three MyoLeg bundles);
* semimem ← semimem; bflh ← bflh; sart ← sart; recfem ← recfem; vasmed ← vasmed;
  vaslat ← vaslat; semiten ← semiten;
* iliacus, psoas ← iliopsoas (the paper's single "iliopsoas" electrode);
* bfsh ← bflh: the short head lies under the long head and has no surface electrode
  of its own; the paper's "biceps femoris" electrode is taken for both heads;
* vasint ← ½ (vasmed + vaslat): vastus intermedius lies under rectus femoris and has
  no surface electrode; the mean of its two neighbours is the usual surrogate.

The mapping acts on activations (after eq. (1)), not on envelopes.
"""

from __future__ import annotations

import numpy as np

from .._validate import ConfigError
from .geometry import MUSCLES

__all__ = ["CHANNELS", "CHANNEL_SOURCES", "channel_matrix"]

#: The paper's 9 distinct EMG electrodes.
CHANNELS: tuple[str, ...] = ("glmax", "semimem", "bflh", "iliopsoas", "sart", "recfem", "vasmed",
                             "vaslat", "semiten")

#: muscle -> {channel: weight}
CHANNEL_SOURCES: dict[str, dict[str, float]] = {
    "glmax1_r": {"glmax": 1.0}, "glmax2_r": {"glmax": 1.0}, "glmax3_r": {"glmax": 1.0},
    "semimem_r": {"semimem": 1.0}, "bflh_r": {"bflh": 1.0}, "bfsh_r": {"bflh": 1.0},
    "iliacus_r": {"iliopsoas": 1.0}, "psoas_r": {"iliopsoas": 1.0}, "sart_r": {"sart": 1.0},
    "recfem_r": {"recfem": 1.0}, "vasmed_r": {"vasmed": 1.0}, "vaslat_r": {"vaslat": 1.0},
    "semiten_r": {"semiten": 1.0}, "vasint_r": {"vasmed": 0.5, "vaslat": 0.5},
}


def channel_matrix(muscles=MUSCLES, channels=CHANNELS) -> np.ndarray:
    """Mapping S (M, C) with a_muscle = S @ a_channel (read-only)."""
    muscles, channels = tuple(muscles), tuple(channels)
    S = np.zeros((len(muscles), len(channels)))
    for i, m in enumerate(muscles):
        if m not in CHANNEL_SOURCES:
            raise ConfigError(f"no EMG channel mapping for muscle {m!r}")
        for ch, w in CHANNEL_SOURCES[m].items():
            if ch not in channels:
                raise ConfigError(f"muscle {m!r} needs channel {ch!r}, not in {channels}")
            S[i, channels.index(ch)] = w
    S.setflags(write=False)
    return S
