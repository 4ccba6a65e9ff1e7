"""The recording of a performance: every pose as it is sent, kept safe through a crash.

:class:`Recorder` appends each pose to a raw spill file as it arrives (flushed every second, so an
interrupted run loses at most that), and on ``close`` writes the AIST++ ``.npz``
(:func:`mdot_live.export.npz.save_npz`) and optionally a ``.bvh`` (:mod:`mdot_live.export.bvh`).
The ``.npz`` also keeps the keys its ``extra`` callable gives at close (``mdot perform``: what the
performance heard, :meth:`mdot_live.live.performance.Performance.recording_keys`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mdot_live.core.errors import MdotError
from mdot_live.core.motion import POSE_ROW, Motion
from mdot_live.core.skeleton import NUM_JOINTS
from mdot_live.export.bvh import save_bvh
from mdot_live.export.npz import save_npz

__all__ = ["Recorder"]


class Recorder:
    """Records the emitted poses at the control rate; writes ``.npz`` (and ``.bvh``) on close.

    Parameters
    ----------
    npz_path : str or Path
        The AIST++-style motion file written on close.
    rate_hz : float
        Control rate; frame ``k`` of the recording is the pose of stream time ``k / rate_hz``
        (a skipped tick repeats the previous pose, so the file keeps the music's clock).
    bvh_path : str or Path, optional
        Also write a BVH file.
    extra : callable, optional
        Asked on close for more keys of the ``.npz`` (a dict of arrays, strings, numbers), so they
        are what is known when the recording ends, an interrupted one too. May be set after
        construction (``recorder.extra = performance.recording_keys``). If it fails the motion is
        still written, without them, and that is said.
    """

    def __init__(self, npz_path: str | Path, *, rate_hz: float, bvh_path: str | Path | None = None,
                 extra: Callable[[], dict] | None = None) -> None:
        self.npz_path = Path(npz_path)
        self.extra = extra
        self.bvh_path = Path(bvh_path) if bvh_path is not None else None
        self.rate_hz = float(rate_hz)
        self.spill_path = self.npz_path.with_name(self.npz_path.name + ".frames")
        self.n_frames = 0
        self._fh = None
        self._last_row: np.ndarray | None = None
        self._last_flush = 0.0
        self.motion: Motion | None = None

    def open(self) -> "Recorder":
        if self._fh is None:
            self.npz_path.parent.mkdir(parents=True, exist_ok=True)
            try:
                self._fh = open(self.spill_path, "wb")
            except OSError as exc:
                raise MdotError(f"cannot record to {self.npz_path}: {exc}") from exc
            self._last_flush = time.monotonic()
        return self

    def send(self, rotations: np.ndarray, root_translation: np.ndarray, time_s: float) -> None:
        if self._fh is None:
            self.open()
        row = np.concatenate([np.asarray(rotations, np.float32).reshape(-1),
                              np.asarray(root_translation, np.float32).reshape(-1)])
        index = int(round(time_s * self.rate_hz))
        if index < self.n_frames:
            return  # a repeated tick
        fill = row if self._last_row is None else self._last_row
        while self.n_frames < index:  # ticks not seen (before the start, or skipped) hold a pose
            self._fh.write(fill.tobytes())
            self.n_frames += 1
        self._fh.write(row.tobytes())
        self.n_frames += 1
        self._last_row = row
        now = time.monotonic()
        if now - self._last_flush >= 1.0:
            self._fh.flush()
            self._last_flush = now

    def close(self) -> Motion | None:
        """Write the files (once); returns the recorded motion (None when nothing was recorded)."""
        if self._fh is None:
            return self.motion
        self._fh.close()
        self._fh = None
        data = np.fromfile(self.spill_path, dtype=np.float32)
        n = data.size // POSE_ROW
        if n == 0:
            self.spill_path.unlink(missing_ok=True)
            return None
        data = data[: n * POSE_ROW].reshape(n, POSE_ROW)
        rot = data[:, : NUM_JOINTS * 9].reshape(n, NUM_JOINTS, 3, 3)
        self.motion = Motion(rot, data[:, NUM_JOINTS * 9:], self.rate_hz, meta={"source": "mdot perform"})
        save_npz(self.npz_path, self.motion, self._extra_keys())
        if self.bvh_path is not None:
            save_bvh(self.bvh_path, self.motion)
        self.spill_path.unlink(missing_ok=True)
        return self.motion

    def _extra_keys(self) -> dict:
        if self.extra is None:
            return {}
        try:
            return dict(self.extra())
        except Exception as exc:  # the motion matters more than its annotations: write it all the same
            print(f"recorder: {self.npz_path} written without its extra keys ({type(exc).__name__}: {exc})",
                  file=sys.stderr, flush=True)
            return {}

    def __enter__(self) -> "Recorder":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()
