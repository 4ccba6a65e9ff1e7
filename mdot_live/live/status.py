"""The performance's one self-overwriting status line (tempo, beats, latency, dropped blocks)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

import numpy as np

__all__ = ["StatusLine"]


class StatusLine:
    """A single status line rewritten in place, at most every ``period_s`` seconds.

    Parameters
    ----------
    stream : text stream
        Where it goes (stderr by default); nothing is drawn when ``enabled`` is False.
    period_s : float
        Minimum time between redraws.
    """

    def __init__(self, stream: TextIO | None = None, *, period_s: float = 0.5, enabled: bool = True) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.period_s = period_s
        self.enabled = enabled
        self._last = -np.inf
        self._width = 0

    @staticmethod
    def format(*, time_s: float, tempo_bpm: float | None, beats: int, latency_ms: float | None,
               dropped_blocks: int, underruns: int, style: str | None = None) -> str:
        tempo = f"{tempo_bpm:5.1f} BPM" if tempo_bpm else "  no beat"
        lat = f"{latency_ms:+6.1f} ms" if latency_ms is not None and np.isfinite(latency_ms) else "     -   "
        sty = f" {style}" if style else ""
        return (f"[{time_s:7.1f} s]{sty} {tempo} | beats {beats:5d} | beat->pose {lat} | "
                f"dropped {dropped_blocks} | underruns {underruns}")

    def show(self, text: str, *, force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (not force and now - self._last < self.period_s):
            return
        self._last = now
        pad = max(self._width - len(text), 0)
        self._width = len(text)
        self.stream.write("\r" + text + " " * pad)
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0
