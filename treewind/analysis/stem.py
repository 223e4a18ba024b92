"""Stem motion of a run's trees in the frequency domain, in the measures of Jackson et
al. (2021; VALIDATION.md "Measured stem motion"): how much of the trunk top's
displacement variance lies below a frequency, and the log-log slope of its spectrum
(and of the base moment's, the strain gauges' analogue) above the peak.

Spectra are Welch's (Hann windows of `segment` seconds, half overlapping; the mean
removed), one-sided, of the downwind trunk-top displacement (m^2/Hz) and of the base
moment's cross-wind axis (the bending of a downwind push; (N m)^2/Hz).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import welch

from treewind.io.cache import open_run
from treewind.trees.measures import trunk_path


@dataclass(frozen=True)
class StemSpectrum:
    """One tree's stem spectra and their measures."""

    frequency: np.ndarray  #: (F,) Hz
    displacement: np.ndarray  #: (F,) m^2/Hz, downwind trunk-top displacement
    moment: np.ndarray  #: (F,) (N m)^2/Hz, the base moment about the cross-wind axis
    first_frequency: float  #: Hz, the tree's f0 (the topology's)
    sway_std: float  #: m, the displacement's standard deviation

    def variance_below(self, f: float, which: str = "displacement") -> float:
        """The share of the spectrum's variance below f (Hz)."""
        p = getattr(self, which)
        df = np.gradient(self.frequency)
        total = float(np.sum(p * df))
        return float(np.sum((p * df)[self.frequency < f]) / total) if total > 0 else float("nan")

    def peak(self, which: str = "displacement") -> float:
        """Hz: the spectrum's largest value (the zero frequency excluded)."""
        p = getattr(self, which)
        return float(self.frequency[1:][np.argmax(p[1:])])

    def slope(self, low: float, high: float, which: str = "displacement") -> float:
        """Least-squares slope of log P against log f over low <= f <= high (Hz)."""
        p = getattr(self, which)
        inside = (self.frequency >= low) & (self.frequency <= high) & (p > 0)
        if inside.sum() < 3:
            return float("nan")
        return float(np.polyfit(np.log(self.frequency[inside]), np.log(p[inside]), 1)[0])


def stem_spectra(run: Path, skip: float = 4.0, segment: float = 8.0) -> list[StemSpectrum]:
    """Each tree's `StemSpectrum` from a run folder's cache, the first `skip` seconds
    (the wind's start) left out."""
    cache = open_run(run)
    topology = cache.topology
    fps = float(cache.fps)
    first = topology["tree_first"]
    tops = [
        int(trunk_path(topology["segment_parent"], topology["segment_order"],
                       topology["segment_radius_base"], int(first[t]))[-1])
        for t in range(len(first) - 1)
    ]  # fmt: skip
    tips, moments, times = [], [], []
    for frame in cache:
        if frame["time"] < skip:
            continue
        times.append(float(frame["time"]))
        tips.append(frame["segment_tip"][tops])
        moments.append(frame["base_moment"])
    if len(times) < 8:
        raise ValueError(f"{run}: fewer than 8 frames after {skip} s; run longer")
    tips, moments = np.array(tips), np.array(moments)
    nper = min(len(times), int(round(segment * fps)))
    out = []
    for t in range(len(tops)):
        x = tips[:, t, 0]
        f, p = welch(x, fs=fps, nperseg=nper, detrend="constant")
        _, m = welch(moments[:, t, 1], fs=fps, nperseg=nper, detrend="constant")
        out.append(
            StemSpectrum(f, p, m, float(topology["tree_first_frequency"][t]), float(x.std()))
        )
    return out
