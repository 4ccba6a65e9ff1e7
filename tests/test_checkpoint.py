"""The one-file checkpoint: round trip, and clear errors for corrupt, truncated or incompatible files."""

from __future__ import annotations

import io

import pytest
import torch

from mdot_live.core import rotations as R
from mdot_live.dance.checkpoint import (FORMAT_VERSION, MAGIC, _HEADER, checkpoint_from_model, load_checkpoint,
                                  save_checkpoint)
from mdot_live.core.errors import CheckpointError
from mdot_live.audio.features import FeatureConfig
from mdot_live.dance.model import MDOTGenerator, ModelConfig

STYLES = ["waltz", "tango", "cha-cha", "rumba"]


def small_checkpoint(seed: int = 0, **model_kw):
    """A checkpoint of an untrained small generator with the real feature config."""
    torch.manual_seed(seed)
    fc = FeatureConfig()
    kw = dict(local_dim=16, context_dim=16, latent_dim=16, decoder_dim=32)
    kw.update(model_kw)
    model = MDOTGenerator(ModelConfig(music_dim=fc.dim, **kw))
    model.music_mean.normal_()
    model.music_std.uniform_(0.5, 2.0)
    gen = torch.Generator().manual_seed(seed)
    seeds = {s: (R.axis_angle_to_matrix(0.2 * torch.randn(3, 24, 3, generator=gen)),
                 torch.tensor([[0.0, 0.9, 0.0]]).repeat(3, 1)) for s in STYLES}
    return checkpoint_from_model(model, feature_config=fc.to_dict(), styles=STYLES, seed_poses=seeds,
                                 metadata={"epochs": 0, "note": "test"}), model


def visible_checkpoint(path, seed: int = 3):
    """:func:`small_checkpoint` with its output layer scaled up (motion a test can see), saved at ``path``."""
    ckpt, model = small_checkpoint(seed=seed)
    with torch.no_grad():
        model.out.weight.mul_(10.0)
    ckpt = checkpoint_from_model(model, feature_config=ckpt.feature_config, styles=ckpt.styles,
                                 seed_poses={s: (p["rotations"], p["root_translation"])
                                             for s, p in ckpt.normalization["seed_poses"].items()},
                                 metadata={"note": "test"})
    return save_checkpoint(path, ckpt)


def test_round_trip(tmp_path):
    ckpt, model = small_checkpoint()
    path = save_checkpoint(tmp_path / "a.pt", ckpt)
    back = load_checkpoint(path)
    assert back.styles == STYLES and back.metadata["note"] == "test"
    assert back.model_config == model.config.to_dict()
    for k, v in model.state_dict().items():
        torch.testing.assert_close(back.weights[k], v)
    torch.testing.assert_close(back.normalization["music_std"], model.music_std)
    assert back.training_state is None
    assert not (tmp_path / "a.pt.part").exists()


def test_missing_file(tmp_path):
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "nope.pt")


def test_truncated(tmp_path):
    path = save_checkpoint(tmp_path / "a.pt", small_checkpoint()[0])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated"):
        load_checkpoint(path)
    path.write_bytes(data[:10])
    with pytest.raises(CheckpointError, match="truncated"):
        load_checkpoint(path)


def test_corrupt_byte(tmp_path):
    path = save_checkpoint(tmp_path / "a.pt", small_checkpoint()[0])
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(path)


def test_not_a_checkpoint_and_wrong_version(tmp_path):
    path = tmp_path / "x.pt"
    path.write_bytes(b"hello world, this is not a checkpoint at all" * 3)
    with pytest.raises(CheckpointError, match="bad magic"):
        load_checkpoint(path)
    good = save_checkpoint(tmp_path / "a.pt", small_checkpoint()[0]).read_bytes()
    magic, version, length, digest = _HEADER.unpack_from(good)
    path.write_bytes(_HEADER.pack(MAGIC, FORMAT_VERSION + 1, length, digest) + good[_HEADER.size:])
    with pytest.raises(CheckpointError, match="format version"):
        load_checkpoint(path)


def _rewrite(tmp_path, payload: dict):
    """Write a payload with a valid header (so only the content checks can catch it)."""
    import hashlib

    buf = io.BytesIO()
    torch.save(payload, buf)
    data = buf.getvalue()
    path = tmp_path / "edited.pt"
    path.write_bytes(_HEADER.pack(MAGIC, FORMAT_VERSION, len(data), hashlib.sha256(data).digest()) + data)
    return path


def test_incompatible_contents(tmp_path):
    ckpt, _ = small_checkpoint()
    payload = ckpt.to_payload()
    bad = dict(payload)
    del bad["styles"]
    with pytest.raises(CheckpointError, match="lacks styles"):
        load_checkpoint(_rewrite(tmp_path, bad))
    bad = dict(payload, model_config=dict(payload["model_config"], decoder_dim=64))
    with pytest.raises(CheckpointError, match="shape"):
        load_checkpoint(_rewrite(tmp_path, bad))
    bad = dict(payload, model_config=dict(payload["model_config"], wings=2))
    with pytest.raises(CheckpointError, match="incompatible model config"):
        load_checkpoint(_rewrite(tmp_path, bad))
    bad = dict(payload, styles=["waltz"])
    with pytest.raises(CheckpointError, match="style names"):
        load_checkpoint(_rewrite(tmp_path, bad))
    norm = dict(payload["normalization"], music_std=torch.zeros(53))
    with pytest.raises(CheckpointError, match="non-positive"):
        load_checkpoint(_rewrite(tmp_path, dict(payload, normalization=norm)))
    weights = {k: v for k, v in payload["weights"].items() if not k.startswith("cell.")}
    with pytest.raises(CheckpointError, match="missing"):
        load_checkpoint(_rewrite(tmp_path, dict(payload, weights=weights)))


def test_pickled_code_is_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    import hashlib
    import pickle

    data = pickle.dumps({"model_config": Evil()})
    path = tmp_path / "evil.pt"
    path.write_bytes(_HEADER.pack(MAGIC, FORMAT_VERSION, len(data), hashlib.sha256(data).digest()) + data)
    with pytest.raises(CheckpointError, match="unreadable"):
        load_checkpoint(path)
