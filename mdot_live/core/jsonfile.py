"""Standard JSON files: NaN and infinities written as ``null``, never half-written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["json_safe", "write_json"]


def json_safe(value):
    """``value`` with every NaN or infinite float (numpy's too) replaced by None, so that
    ``json.dumps(..., allow_nan=False)`` writes standard JSON (``null``, never a bare ``NaN``)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def write_json(path: str | Path, value, *, indent: int = 1) -> Path:
    """Write ``json_safe(value)`` to ``path`` through a ``.part`` file (atomic: a crash never leaves
    a half-written file under the real name)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    try:
        tmp.write_text(json.dumps(json_safe(value), indent=indent, allow_nan=False) + "\n")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
