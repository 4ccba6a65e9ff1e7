"""Checks of the commands' options, run before any slow work, each failing as one ConfigError line.

A number out of range or an output that cannot be written is found here, in the first second, not
after minutes of generation or rendering.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

from mdot_live.core.errors import ConfigError

__all__ = ["check_number", "check_output", "check_seed"]

SEED_MAX = 2**32 - 1


def check_seed(seed: int, option: str = "--seed") -> int:
    """A seed numpy and torch both take: an integer in ``[0, 2**32 - 1]``."""
    if not 0 <= int(seed) <= SEED_MAX:
        raise ConfigError(f"{option} must be an integer from 0 to {SEED_MAX}, got {seed}")
    return int(seed)


def check_number(value, option: str, *, low: float | None = None, high: float | None = None,
                 low_open: bool = False, integer: bool = False) -> None:
    """``value`` (None: not given, fine) must be finite and within ``[low, high]`` (``(low, high]``
    with ``low_open``); ConfigError naming the option otherwise."""
    if value is None:
        return
    v = float(value)
    below = low is not None and (v <= low if low_open else v < low)
    above = high is not None and v > high
    if not math.isfinite(v) or below or above:
        fmt = (lambda x: f"{int(x)}") if integer else (lambda x: f"{x:g}")  # noqa: E731
        if low is not None and high is not None:
            want = f"in {'(' if low_open else '['}{fmt(low)}, {fmt(high)}]"
        elif low is not None:
            want = f"above {fmt(low)}" if low_open else f"at least {fmt(low)}"
        else:
            want = f"at most {fmt(high)}"
        raise ConfigError(f"{option} must be {'an integer ' if integer else ''}{want}, got {value}")


def check_output(path: str | Path, option: str, *, suffixes: tuple[str, ...] | None = None) -> Path:
    """An output file that can be written: a known suffix, not a folder, its folder makeable and
    writable (tried by creating and removing a scratch file, so it holds for root and odd file
    systems such as ``/proc`` alike). Creates the folder; writes nothing else."""
    path = Path(path)
    if str(path) in ("", "."):
        raise ConfigError(f"{option}: an output file name is needed, got {str(path)!r}")
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ConfigError(f"{option} {path}: unknown output format {path.suffix.lower() or '(none)'!r}; "
                          f"use one of {', '.join(suffixes)}")
    if path.is_dir():
        raise ConfigError(f"{option} {path}: is a folder, not a file")
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=parent, prefix=f".{path.name}.", suffix=".probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot write there ({exc.strerror or exc})") from exc
    return path
