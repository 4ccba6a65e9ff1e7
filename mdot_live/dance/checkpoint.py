"""The one-file checkpoint of DESIGN.md: everything needed to run (and resume) a trained generator.

Layout on disk::

    b"MDOTCKPT" | format version (uint32, little endian) | payload length (uint64) | sha256 (32 bytes) | payload

The payload is a ``torch.save`` of a dict of plain Python values and tensors only (loaded with
``weights_only=True``, so a checkpoint cannot run code). Its keys:

- ``model_config``: :class:`mdot_live.dance.model.ModelConfig` as a dict; ``weights``: the generator's
  ``state_dict``;
- ``feature_config``: :class:`mdot_live.audio.features.FeatureConfig` as a dict;
- ``normalization``: ``music_mean (dim,)``, ``music_std (dim,)`` and ``seed_poses`` (per style, a
  few start poses ``rotations (k, 24, 3, 3)``, ``root_translation (k, 3)``);
- ``rest_offsets (24, 3)`` metres; ``styles`` (list of names, index = style id);
- ``metadata``: training data, epochs, commit, wall time, final losses, ...;
- ``training_state`` (optional): optimiser, critic and RNG states for ``--resume``.

A wrong magic, version or length, a checksum mismatch, a missing key or a shape that contradicts
the model config raises :class:`~mdot_live.core.errors.CheckpointError` naming the file.
"""

from __future__ import annotations

import hashlib
import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from mdot_live.core.errors import CheckpointError

__all__ = ["FORMAT_VERSION", "Checkpoint", "checkpoint_from_model", "save_checkpoint", "load_checkpoint"]

MAGIC = b"MDOTCKPT"
FORMAT_VERSION = 1
_HEADER = struct.Struct("<8sIQ32s")
_REQUIRED = ("model_config", "weights", "feature_config", "normalization", "rest_offsets", "styles", "metadata")


@dataclass
class Checkpoint:
    """The contents of a checkpoint file (see the module docstring)."""

    model_config: dict
    weights: dict[str, torch.Tensor]
    feature_config: dict
    normalization: dict[str, Any]
    rest_offsets: torch.Tensor
    styles: list[str]
    metadata: dict = field(default_factory=dict)
    training_state: dict | None = None

    def to_payload(self) -> dict:
        payload = {k: getattr(self, k) for k in _REQUIRED}
        if self.training_state is not None:
            payload["training_state"] = self.training_state
        return payload


def checkpoint_from_model(model, *, feature_config: dict, styles: list[str],
                          seed_poses: dict[str, tuple[torch.Tensor, torch.Tensor]], metadata: dict | None = None,
                          rest_offsets: torch.Tensor | None = None, training_state: dict | None = None) -> Checkpoint:
    """A :class:`Checkpoint` of ``model`` (an :class:`~mdot_live.dance.model.MDOTGenerator`) and its context.

    ``seed_poses`` maps every style to start poses ``(rotations (k, 24, 3, 3), root_translation (k, 3))``;
    the music normalisation is read from the model's buffers; ``rest_offsets`` defaults to the
    canonical skeleton.
    """
    from mdot_live.core.skeleton import rest_offsets as canonical_offsets

    offsets = torch.as_tensor(canonical_offsets() if rest_offsets is None else rest_offsets, dtype=torch.float32)
    return Checkpoint(
        model_config=model.config.to_dict(),
        weights={k: v.detach().clone() for k, v in model.state_dict().items()},
        feature_config=dict(feature_config),
        normalization={
            "music_mean": model.music_mean.detach().clone(),
            "music_std": model.music_std.detach().clone(),
            "seed_poses": {s: {"rotations": torch.as_tensor(r, dtype=torch.float32).clone(),
                               "root_translation": torch.as_tensor(t, dtype=torch.float32).clone()}
                           for s, (r, t) in seed_poses.items()},
        },
        rest_offsets=offsets,
        styles=list(styles),
        metadata=dict(metadata or {}),
        training_state=training_state,
    )


def save_checkpoint(path: str | Path, ckpt: Checkpoint) -> Path:
    """Write ``ckpt`` atomically (a crash never leaves a half-written file under ``path``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save(ckpt.to_payload(), buf)
    payload = buf.getvalue()
    try:  # refuse to write what load_checkpoint could not read back
        torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001
        raise CheckpointError(f"{path}: checkpoint holds objects other than tensors and plain values ({exc})") from exc
    header = _HEADER.pack(MAGIC, FORMAT_VERSION, len(payload), hashlib.sha256(payload).digest())
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as fh:
        fh.write(header)
        fh.write(payload)
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)
    return path


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Read and check a checkpoint; every problem raises :class:`CheckpointError` naming ``path``."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    data = path.read_bytes()
    if len(data) < _HEADER.size:
        raise CheckpointError(f"{path}: truncated checkpoint ({len(data)} bytes, shorter than the header)")
    magic, version, length, digest = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise CheckpointError(f"{path}: not an mdot-live checkpoint (bad magic {magic!r})")
    if version != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format version {version}, this mdot-live reads version "
                              f"{FORMAT_VERSION}")
    payload = data[_HEADER.size:]
    if len(payload) < length:
        raise CheckpointError(f"{path}: truncated checkpoint ({len(payload)} of {length} payload bytes)")
    if len(payload) > length:
        raise CheckpointError(f"{path}: corrupt checkpoint ({len(payload) - length} unexpected trailing bytes)")
    if hashlib.sha256(payload).digest() != digest:
        raise CheckpointError(f"{path}: corrupt checkpoint (checksum mismatch)")
    try:
        raw = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many types for a bad pickle
        raise CheckpointError(f"{path}: unreadable checkpoint payload ({exc})") from exc
    if not isinstance(raw, dict):
        raise CheckpointError(f"{path}: checkpoint payload is a {type(raw).__name__}, expected a dict")
    missing = [k for k in _REQUIRED if k not in raw]
    if missing:
        raise CheckpointError(f"{path}: checkpoint lacks {', '.join(missing)}")
    ckpt = Checkpoint(**{k: raw[k] for k in _REQUIRED}, training_state=raw.get("training_state"))
    _validate(path, ckpt)
    return ckpt


def _validate(path: Path, ckpt: Checkpoint) -> None:
    from mdot_live.dance.model import ModelConfig

    try:
        config = ModelConfig.from_dict(dict(ckpt.model_config))
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: incompatible model config ({exc})") from exc
    if not isinstance(ckpt.styles, list) or len(ckpt.styles) != config.num_styles:
        raise CheckpointError(f"{path}: {len(ckpt.styles)} style names for a model of {config.num_styles} styles")
    offsets = ckpt.rest_offsets
    if not isinstance(offsets, torch.Tensor) or tuple(offsets.shape) != (24, 3):
        raise CheckpointError(f"{path}: rest_offsets must be a (24, 3) tensor")
    norm = ckpt.normalization
    for key in ("music_mean", "music_std"):
        value = norm.get(key)
        if not isinstance(value, torch.Tensor) or tuple(value.shape) != (config.music_dim,):
            raise CheckpointError(f"{path}: normalization[{key!r}] must be a ({config.music_dim},) tensor")
    if not bool((norm["music_std"] > 0).all()):
        raise CheckpointError(f"{path}: normalization['music_std'] has non-positive entries")
    seeds = norm.get("seed_poses")
    if not isinstance(seeds, dict) or set(seeds) != set(ckpt.styles):
        raise CheckpointError(f"{path}: normalization['seed_poses'] must hold start poses for every style")
    for style, pose in seeds.items():
        rot, trans = pose.get("rotations"), pose.get("root_translation")
        if (not isinstance(rot, torch.Tensor) or rot.ndim != 4 or tuple(rot.shape[1:]) != (24, 3, 3)
                or not isinstance(trans, torch.Tensor) or tuple(trans.shape) != (rot.shape[0], 3) or rot.shape[0] == 0):
            raise CheckpointError(f"{path}: seed poses of style {style!r} have the wrong shape")
    from mdot_live.dance.model import MDOTGenerator

    expected = MDOTGenerator(config).state_dict()
    weights = ckpt.weights
    missing = sorted(set(expected) - set(weights))
    extra = sorted(set(weights) - set(expected))
    if missing or extra:
        raise CheckpointError(f"{path}: weights do not match the model config (missing {missing[:3]}, "
                              f"unexpected {extra[:3]})")
    for key, ref in expected.items():
        if tuple(weights[key].shape) != tuple(ref.shape):
            raise CheckpointError(f"{path}: weight {key} has shape {tuple(weights[key].shape)}, the model config "
                                  f"needs {tuple(ref.shape)}")
