"""Where the project's own files and the user's caches live."""

from __future__ import annotations

import os
import site
import sys
from pathlib import Path

__all__ = ["ASSET_DIR", "CONFIG_DIR", "PACKAGE_DIR", "REPO_ROOT", "cache_dir", "find_config_dir", "project_file", "shared_beat_dataset", "shared_dance_dataset"]

PACKAGE_DIR = Path(__file__).resolve().parents[1]
REPO_ROOT = PACKAGE_DIR.parent
ASSET_DIR = PACKAGE_DIR / "assets"
INSTALLED_CONFIGS = Path("share") / "mdot-live" / "configs"
"""Where a wheel puts ``configs/`` under its install prefix (pyproject.toml's ``data-files``)."""


def find_config_dir(repo_root: Path = REPO_ROOT, prefixes: tuple[str, ...] | None = None) -> Path:
    """The project's ``configs/``: the source tree's (a checkout or an editable install), else the copy
    a wheel installed under ``sys.prefix`` or the user base (``pip install --user``).

    When neither exists the source tree's path is returned, so that the error that follows names it.
    """
    if prefixes is None:
        prefixes = (sys.prefix, site.getuserbase())
    for c in (repo_root / "configs", *(Path(p) / INSTALLED_CONFIGS for p in prefixes)):
        if c.is_dir():
            return c
    return repo_root / "configs"


CONFIG_DIR = find_config_dir()


def project_file(path: str | Path) -> Path:
    """A path as configs name them: absolute as is; ``configs/...`` inside :data:`CONFIG_DIR`, wherever
    that was installed; anything else relative to the source tree."""
    p = Path(path)
    if p.is_absolute():
        return p
    if p.parts and p.parts[0] == "configs":
        return CONFIG_DIR.joinpath(*p.parts[1:])
    return REPO_ROOT / p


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
