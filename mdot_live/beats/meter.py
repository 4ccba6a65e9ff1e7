"""Meter (3 or 4 beats a bar) and the downbeat, from beat-synchronous accents and harmonic change."""

from __future__ import annotations

import numpy as np

__all__ = ["MeterGuess"]


class MeterGuess:
    """Meter (3 or 4) and downbeat phase from beat-synchronous accents and harmonic change.

    Each beat contributes the chroma of the interval that starts on it and its activation peak
    (accent); a chord change at a beat, and less surely a strong accent, point to a downbeat. Among meters
    3 and 4 and their phases, the one whose "downbeats" stand out most from the other beats wins.
    """

    def __init__(self, memory_beats: int = 48, accent_weight: float = 0.25) -> None:
        self.memory = memory_beats
        self.accent_weight = accent_weight
        self.reset()

    def reset(self) -> None:
        self.accent: list[float] = []
        self.chroma: list[np.ndarray | None] = []
        self.count = 0
        self.meter: int | None = None
        self.phase = 0
        #: best downbeat contrast of meter 3 minus that of meter 4 at the last beat (0 until 13 beats):
        #: the graded evidence behind :attr:`meter`, read by the style recogniser.
        self.evidence = 0.0

    def add_beat(self, accent: float, previous_interval_chroma: np.ndarray | None) -> None:
        """Beat number ``count`` has passed; the chroma is that of the interval it closed."""
        self.accent.append(accent)
        self.chroma.append(None)
        if previous_interval_chroma is not None and len(self.chroma) >= 2:
            c = previous_interval_chroma
            self.chroma[-2] = c / (np.linalg.norm(c) + 1e-9)
        self.accent = self.accent[-self.memory :]
        self.chroma = self.chroma[-self.memory :]
        self.count += 1
        if len(self.accent) < 13:
            return
        acc = np.asarray(self.accent[:-1])
        chg = np.zeros(len(acc))
        for j in range(1, len(acc)):
            a, b = self.chroma[j], self.chroma[j - 1]
            if a is not None and b is not None:
                chg[j] = 1.0 - float(a @ b)
        acc = (acc - acc.mean()) / (acc.std() + 1e-9)
        chg = (chg - chg.mean()) / (chg.std() + 1e-9)
        score = chg + self.accent_weight * acc  # harmonic change is the surer downbeat cue
        idx = np.arange(self.count - len(self.accent), self.count - 1)
        best = (-np.inf, None, 0)
        per_meter = {3: -np.inf, 4: -np.inf}
        for m in (3, 4):
            usable = len(score) - len(score) % m
            sc, ix = score[-usable:], idx[-usable:]
            for ph in range(m):
                on = (ix % m) == ph
                contrast = sc[on].mean() - sc[~on].mean()
                per_meter[m] = max(per_meter[m], contrast)
                if contrast > best[0]:
                    best = (contrast, m, ph)
        self.evidence = float(per_meter[3] - per_meter[4])
        if best[0] > 0.5:
            self.meter, self.phase = best[1], best[2]

    def beat_in_bar(self, beat_index: int) -> int | None:
        if self.meter is None:
            return None
        return (beat_index - self.phase) % self.meter + 1
