"""Where the project's own files and the user's caches live."""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_DIR.parent
CONFIG_DIR = REPO_ROOT / "configs"
ASSET_DIR = PACKAGE_DIR / "assets"


def cache_dir(*parts: str) -> Path:
    """User cache folder (``$MDOT_CACHE`` or ``$XDG_CACHE_HOME/mdot-live``), created on demand.

    Caches never go beside the data: the shared data folder is read-only in CI.
    """
    root = os.environ.get("MDOT_CACHE")
    if root is None:
        xdg = os.environ.get("XDG_CACHE_HOME", str(Path.home() / ".cache"))
        root = str(Path(xdg) / "mdot-live")
    path = Path(root, *parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def shared_dance_dataset() -> Path | None:
    """The developers' copy of the Tang et al. dataset (``$MDOT_DANCE_DATA`` or ``../shared``), if present."""
    env = os.environ.get("MDOT_DANCE_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(REPO_ROOT.parent / "shared" / "dance_dataset")
    for c in candidates:
        if c.is_dir() and any(c.glob("DANCE_*")):
            return c
    return None


def shared_beat_dataset() -> Path | None:
    """The developers' beat-annotated music (``$MDOT_BEAT_DATA`` or ``../shared/beat_dataset``), if present."""
    env = os.environ.get("MDOT_BEAT_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(REPO_ROOT.parent / "shared" / "beat_dataset")
    for c in candidates:
        if c.is_dir():
            return c
    return None
