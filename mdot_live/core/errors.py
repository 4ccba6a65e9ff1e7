"""One exception tree for the project; every message names the file, device or servo concerned."""

from __future__ import annotations

__all__ = ["AudioError", "BusError", "CheckpointError", "ConfigError", "DataError", "MdotError"]


class MdotError(Exception):
    """Base of every error mdot-live raises on purpose."""


class DataError(MdotError, ValueError):
    """A dataset file or folder is missing, malformed or inconsistent, or an array has the wrong shape.

    Also a ``ValueError`` (as ``json.JSONDecodeError`` is): code that catches ``ValueError`` for bad
    input still catches it.
    """


class CheckpointError(MdotError):
    """A checkpoint is missing, corrupt, truncated or incompatible."""


class AudioError(MdotError, ValueError):
    """Audio cannot be read, decoded or captured, or its samples or rate are unusable.

    Also a ``ValueError`` (as ``json.JSONDecodeError`` is): code that catches ``ValueError`` for bad
    input still catches it.
    """


class BusError(MdotError):
    """The servo bus or a servo on it misbehaves (no reply, bad packet, hardware error)."""


class ConfigError(MdotError, ValueError):
    """A configuration, profile file, option or parameter is out of range or contradicts itself or the robot.

    Also a ``ValueError`` (as ``json.JSONDecodeError`` is): code that catches ``ValueError`` for a bad
    argument still catches it.
    """
