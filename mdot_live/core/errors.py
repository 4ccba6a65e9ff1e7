"""One exception tree for the project; every message names the file, device or servo concerned."""

from __future__ import annotations

__all__ = ["AudioError", "BusError", "CheckpointError", "ConfigError", "DataError", "MdotError"]


class MdotError(Exception):
    """Base of every error mdot-live raises on purpose."""


class DataError(MdotError):
    """A dataset file or folder is missing, malformed or inconsistent."""


class CheckpointError(MdotError):
    """A checkpoint is missing, corrupt, truncated or incompatible."""


class AudioError(MdotError):
    """Audio cannot be read, decoded or captured."""


class BusError(MdotError):
    """The servo bus or a servo on it misbehaves (no reply, bad packet, hardware error)."""


class ConfigError(MdotError):
    """A configuration or profile file contradicts itself or the robot."""
