"""Per-tick traces of a simulated run: what was commanded, what the simulated robot did.

A :class:`SimTrace` grows one row per control tick (:meth:`SimTrace.append`, from
:meth:`sim.simulator.Simulator.snapshot` and the joint angles) and is written as an ``.npz``
(:meth:`SimTrace.save`, atomically: a temporary file in the same folder, then a rename, so a
crash never leaves half a file). The keys (docs/robot.md, "Traces"):

======================  ==============  ===========================================================
``time_s``              (T,) float64    stream time of the tick's pose (s)
``commanded_rad``       (T, J) float64  angles sent for it (profile order, after the driver's clip)
``measured_rad``        (T, J) float64  simulated joint angles at the end of the tick
``joint_names``         (J,) str        profile order
``torso_pos``           (T, 3) float64  torso link frame origin, world (m, z up)
``torso_quat_xyzw``     (T, 4) float64  torso orientation, world
``sole_centers``        (T, 2, 3)       centre of each sole (left, right), world (m)
``foot_contact``        (T, 2) bool     the foot touches the ground (left, right)
``com``                 (T, 3) float64  whole-body centre of mass, world (m)
``smpl_rotations``      (T, 24, 3, 3)   float32, the SMPL pose the tick was retargeted from
``fps``                 ()              rows per second (the control rate)
``control_rate_hz``     ()              the same
``mode``, ``profile``   () str          retargeting mode, robot profile name
======================  ==============  ===========================================================
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

import numpy as np

from mdot_live.core.errors import DataError, MdotError

__all__ = ["SimTrace", "TRACE_KEYS", "lift_offs_s", "load_trace"]

_ROWS = {  # per-tick key: (shape after T, dtype)
    "time_s": ((), np.float64),
    "commanded_rad": (("J",), np.float64),
    "measured_rad": (("J",), np.float64),
    "torso_pos": ((3,), np.float64),
    "torso_quat_xyzw": ((4,), np.float64),
    "sole_centers": ((2, 3), np.float64),
    "foot_contact": ((2,), np.bool_),
    "com": ((3,), np.float64),
    "smpl_rotations": ((24, 3, 3), np.float32),
}
TRACE_KEYS = (*_ROWS, "joint_names", "fps", "control_rate_hz", "mode", "profile")
"""Every key of a trace file."""


class SimTrace:
    """Rows of a simulated run at the control rate, in growing arrays (no per-row objects kept).

    Parameters
    ----------
    joint_names : sequence of str
        The profile's joints (``J``), in profile order.
    control_rate_hz : float
    mode, profile : str
        Recorded with the rows.
    """

    def __init__(self, joint_names, *, control_rate_hz: float, mode: str, profile: str) -> None:
        self.joint_names = [str(j) for j in joint_names]
        self.control_rate_hz = float(control_rate_hz)
        self.mode = str(mode)
        self.profile = str(profile)
        self._n = 0
        j = len(self.joint_names)
        self._buf = {k: np.zeros((256, *(j if d == "J" else d for d in shape)), dtype)
                     for k, (shape, dtype) in _ROWS.items()}

    def __len__(self) -> int:
        return self._n

    def append(self, time_s: float, commanded_rad, measured_rad, snapshot: dict, smpl_rotations=None) -> None:
        """One control tick: its pose's time, the angles sent and simulated, a ``Simulator.snapshot()``."""
        if self._n == len(self._buf["time_s"]):
            self._buf = {k: np.concatenate([v, np.zeros_like(v)]) for k, v in self._buf.items()}
        row = dict(snapshot, time_s=time_s, commanded_rad=commanded_rad, measured_rad=measured_rad,
                   smpl_rotations=np.eye(3) if smpl_rotations is None else smpl_rotations)
        for k, buf in self._buf.items():
            buf[self._n] = row[k]
        self._n += 1

    def arrays(self) -> dict:
        """The trace as a dict of arrays (the keys of :data:`TRACE_KEYS`; rows copied)."""
        out = {k: v[: self._n].copy() for k, v in self._buf.items()}
        out.update(joint_names=np.array(self.joint_names, dtype=str), fps=np.float64(self.control_rate_hz),
                   control_rate_hz=np.float64(self.control_rate_hz), mode=np.array(self.mode),
                   profile=np.array(self.profile))
        return out

    def save(self, path: str | Path) -> Path:
        """Write the ``.npz`` atomically (temporary file beside it, then rename); returns the path."""
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.part")
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)   # the umask applies, as to any file
        except OSError as exc:
            raise MdotError(f"cannot write the trace {path}: {exc}") from exc
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **self.arrays())
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException as exc:
            Path(tmp).unlink(missing_ok=True)
            if isinstance(exc, OSError):
                raise MdotError(f"cannot write the trace {path}: {exc}") from exc
            raise
        return path


def load_trace(path: str | Path) -> dict:
    """A trace file as a dict of arrays (strings as ``str``, rates as ``float``); DataError when not one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise DataError(f"{path}: cannot read the trace ({exc})") from exc
    missing = [k for k in TRACE_KEYS if k not in data]
    if missing:
        raise DataError(f"{path}: not a simulator trace (missing {', '.join(missing)})")
    for k in ("mode", "profile"):
        data[k] = str(data[k])
    for k in ("fps", "control_rate_hz"):
        data[k] = float(data[k])
    return data


def lift_offs_s(time_s, contact, *, min_off_s: float = 0.1) -> list[float]:
    """Times at which a contact flag goes off and stays off at least ``min_off_s`` seconds.

    Parameters
    ----------
    time_s : array-like, shape (T,)
        Row times (s), increasing, evenly spaced.
    contact : array-like of bool, shape (T,)
        One foot's contact flag per row.
    min_off_s : float
        Shorter gaps (a foot skimming the ground) are not lift-offs. A gap still open at the end
        counts when it already lasted that long (the last row counts for one row's duration).

    Returns
    -------
    list of float
        The time of the first row without contact of each lift-off. A trace that starts off the
        ground has no lift-off there (the foot was never down).
    """
    t = np.asarray(time_s, float)
    on = np.asarray(contact, bool)
    if t.size < 2:
        return []
    dt = float(np.median(np.diff(t)))
    out = []
    k = 1
    while k < on.size:
        if on[k - 1] and not on[k]:
            end = k
            while end < on.size and not on[end]:
                end += 1
            off_s = (t[end] if end < on.size else t[-1] + dt) - t[k]
            if off_s >= min_off_s - 1e-9:
                out.append(float(t[k]))
            k = end
        k += 1
    return out
