"""The trainer (Algorithm 3) on tiny synthetic data: OT falls, resume is exact, DDP == one process."""

from __future__ import annotations

import socket

import numpy as np
import pytest
import torch

from mdot_live.dance.checkpoint import load_checkpoint
from mdot_live.core.errors import CheckpointError, ConfigError
from mdot_live.dance.generator import Generator
from training import losses as L
from training.trainer import Trainer, train
from training.windows import build_window_data, window_batch
from training.config import TrainConfig, load_train_config

from synthetic_beats import synthetic_segments

TINY_MODEL = dict(local_dim=16, context_dim=16, latent_dim=16, decoder_dim=32, noise_dim=4)


def tiny_config(tmp_path, **kw) -> TrainConfig:
    base = dict(out_dir=str(tmp_path / "run"), batch_size=8, epochs=2, beats_per_sample=2, context_beats=3,
                checkpoint_every=1, n_gen=3, model=dict(TINY_MODEL), name="tiny")
    base.update(kw)
    return TrainConfig(**base)


def _segments():
    return synthetic_segments(n_sequences=4, n_beats=20, motion_only=1)


def test_windows_are_causal_and_canonical():
    segs = _segments()
    data = build_window_data(segs, beats_per_sample=2, context_beats=3)
    assert data.gen_starts.min() >= 1
    # motion-only sequences give real windows but no generated ones
    assert sum(len(v) for v in data.data_starts.values()) > len(data.gen_starts)
    b = window_batch(data, data.gen_starts[:5])
    g = data.gen_starts[0]
    # the generator's music for beat g is the interval that just ended (g - 1)
    torch.testing.assert_close(b["music"][0, 0], data.music[g - 1])
    torch.testing.assert_close(b["duration_s"][0, 0], data.duration_s[g])
    # windows start in their own heading frame: the seed faces +z at the floor origin
    fwd = b["seed_rotations"][:, 0, :, 2]
    torch.testing.assert_close(fwd[:, 0], torch.zeros(5), atol=1e-5, rtol=0)
    torch.testing.assert_close(b["seed_translation"][:, [0, 2]], torch.zeros(5, 2), atol=1e-6, rtol=0)
    assert int(b["context_lengths"][0]) == 0  # the first beat of a sequence has no earlier beats


def _fixed_ot(trainer: Trainer, seed: int = 123) -> float:
    data = trainer.data
    rng = np.random.default_rng(seed)
    g = rng.choice(data.gen_starts, 32)
    x = rng.choice(data.gen_starts, 32)
    gb, xb = window_batch(data, g), window_batch(data, x)
    noise = torch.randn(32, 2, trainer.model_config.noise_dim, generator=torch.Generator().manual_seed(seed))
    with torch.no_grad():
        rot, trans = trainer._generate(gb, noise)
        c = lambda ra, ta, rb, tb: L.dance_cost_matrix(ra, ta, rb, tb, translation_weight=10.0)  # noqa: E731
        a, b = slice(0, 16), slice(16, 32)
        ot = L.unbiased_ot(c(rot[a], trans[a], xb["rotations"][a], xb["root_translation"][a]),
                           c(rot[b], trans[b], xb["rotations"][a], xb["root_translation"][a]),
                           c(rot[a], trans[a], xb["rotations"][b], xb["root_translation"][b]),
                           c(rot[b], trans[b], xb["rotations"][b], xb["root_translation"][b]),
                           c(rot[a], trans[a], rot[b], trans[b]),
                           c(xb["rotations"][a], xb["root_translation"][a], xb["rotations"][b], xb["root_translation"][b]),
                           eps=0.1, n_iter=30)
    return float(ot.value)


def test_ot_falls_on_synthetic_data(tmp_path):
    cfg = tiny_config(tmp_path, batch_size=16)
    data = build_window_data(_segments(), beats_per_sample=2, context_beats=3)
    trainer = Trainer(cfg, data)
    before = _fixed_ot(trainer)
    for _ in range(8):
        for gen_b, real_b, noise in trainer._batches(trainer.epoch):
            out = trainer.train_step(gen_b, real_b, noise)
            assert out.phase in ("theta", "f")
            assert np.isfinite(out.gw)
        trainer.epoch += 1
    after = _fixed_ot(trainer)
    assert after < 0.7 * before, (before, after)


def straight_and_resumed(tmp_path, **kw):
    """Two epochs in one go (``a``) and one epoch then a resume for the second (``b``); asserts
    that both export the same weights, bit for bit, and returns the two exports."""
    segs = _segments()
    straight = train(tiny_config(tmp_path / "a", epochs=2, **kw), segments=segs, progress=False)
    train(tiny_config(tmp_path / "b", epochs=1, **kw), segments=segs, progress=False)
    resumed = train(tiny_config(tmp_path / "b", epochs=2, **kw), segments=segs, progress=False,
                    resume=tmp_path / "b" / "run" / "last.pt")
    wa, wb = load_checkpoint(straight).weights, load_checkpoint(resumed).weights
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], rtol=0, atol=0)
    return straight, resumed


@pytest.mark.parametrize("replay", [0.0, 0.5])
def test_resume_continues_exactly(tmp_path, replay):
    straight, resumed = straight_and_resumed(tmp_path, seed_replay=replay)
    meta = load_checkpoint(resumed).metadata
    assert meta["epochs"] == 2 and meta["steps"] > 0
    assert meta["config_name"] == "tiny" and meta["config"]["name"] == "tiny"  # which config made it
    assert (tmp_path / "b" / "run" / "log.csv").read_text().count("\n") == meta["steps"] + 1
    with pytest.raises(CheckpointError, match="no training state"):
        train(tiny_config(tmp_path / "c", epochs=2), segments=_segments(), progress=False, resume=resumed)


def test_seed_replay_starts_windows_from_generated_end_poses():
    from mdot_live.dance.model import heading_frame
    from training.trainer import REPLAY_PER_STYLE

    data = build_window_data(_segments(), beats_per_sample=2, context_beats=3)
    trainer = Trainer(TrainConfig(batch_size=8, beats_per_sample=2, context_beats=3, n_gen=3, seed_replay=1.0,
                                  model=dict(TINY_MODEL)), data)
    batches = trainer._batches(0)
    gen_b, real_b, noise = next(batches)  # empty buffer: real start poses
    starts = trainer._epoch_plan(0)[1][:16]
    torch.testing.assert_close(gen_b["seed_rotations"], window_batch(data, starts)["seed_rotations"])
    trainer.train_step(gen_b, real_b, noise)
    assert set(trainer.replay) == set(gen_b["style"].tolist())
    for rot, trans in trainer.replay.values():
        assert rot.shape[1:] == (24, 3, 3) and 0 < len(rot) <= REPLAY_PER_STYLE and not rot.requires_grad
        cos, sin = heading_frame(rot[:, 0])  # canonical: facing +z, over the origin
        torch.testing.assert_close(sin, torch.zeros_like(sin), atol=1e-5, rtol=0)
        assert (cos > 0).all()
        torch.testing.assert_close(trans[:, [0, 2]], torch.zeros(len(trans), 2), atol=1e-6, rtol=0)
    gen_b, _, _ = next(batches)  # share 1.0: every start is a stored end pose of its own style
    for j, style in enumerate(gen_b["style"].tolist()):
        stored = trainer.replay[style][0]
        assert (stored - gen_b["seed_rotations"][j]).abs().flatten(1).amax(1).min() == 0
    with pytest.raises(ConfigError, match="seed_replay"):
        TrainConfig(seed_replay=1.5)
    with pytest.raises(ConfigError, match="seed_replay"):
        TrainConfig(method="lstm_l2", seed_replay=0.5)


def test_wgan_with_seed_replay_fills_the_buffer_and_resumes_exactly(tmp_path):
    straight_and_resumed(tmp_path, method="wgan", n_critic=2, seed_replay=0.5)
    assert load_checkpoint(tmp_path / "b" / "run" / "last.pt").training_state["replay"]  # the buffer travels


def test_checkpoint_runs_in_the_generator(tmp_path):
    final = train(tiny_config(tmp_path, epochs=1), segments=_segments(), progress=False)
    gen = Generator.load(final)
    assert gen.styles == ["waltz", "tango", "cha-cha", "rumba"]
    state = gen.init("rumba", seed=1)
    beat, state = gen.step(state, np.zeros((10, 53), np.float32), 0.5)
    assert beat.rotations.shape == (10, 24, 3, 3) and np.isfinite(beat.root_translation).all()
    assert load_checkpoint(final).training_state is None  # the export drops the optimiser


def test_export_stores_style_stats_and_stamp_adds_them_to_older_checkpoints(tmp_path):
    from mdot_live.dance.checkpoint import save_checkpoint
    from mdot_live.dance.posture import foot_height_m, root_tilt_deg
    from training.stamp import stamp_checkpoint
    from training.windows import style_stats

    segs = _segments()
    final = train(tiny_config(tmp_path, epochs=1), segments=segs, progress=False)
    stats = load_checkpoint(final).metadata["style_stats"]
    data = build_window_data(segs, beats_per_sample=2, context_beats=3)
    assert stats == style_stats(data)
    for s_id, style in enumerate(data.styles):
        if style not in stats:
            assert not bool((data.style_id == s_id).any())
            continue
        mask = data.style_id == s_id
        rot = data.rotations[mask].flatten(0, 1).double().numpy()
        trans = data.root_translation[mask].flatten(0, 1).double().numpy()
        assert stats[style]["beat_interval_s"] == pytest.approx(float(np.median(data.duration_s[mask].numpy())))
        assert stats[style]["foot_height_m"] == pytest.approx(float(np.median(foot_height_m(rot, trans))))
        assert stats[style]["root_tilt_p99_deg"] == pytest.approx(float(np.percentile(root_tilt_deg(rot[:, 0]), 99)))
    old = load_checkpoint(final)
    del old.metadata["style_stats"]
    path = save_checkpoint(tmp_path / "old.pt", old)
    assert stamp_checkpoint(path, stats) and load_checkpoint(path).metadata["style_stats"] == stats
    assert not stamp_checkpoint(path, {})  # already stamped: left as it is
    np.testing.assert_array_equal(load_checkpoint(path).weights["out.bias"], old.weights["out.bias"])


@pytest.mark.parametrize("method", ["lstm_l2", "wgan"])
def test_baselines_train_and_export(tmp_path, method):
    cfg = tiny_config(tmp_path, method=method, epochs=1, n_critic=2)
    final = train(cfg, segments=_segments(), progress=False)
    meta = load_checkpoint(final).metadata
    assert meta["method"] == method and meta["steps"] >= 2
    rows = (tmp_path / "run" / "log.csv").read_text().strip().splitlines()[1:]
    assert all(np.isfinite(float(r.split(",")[5])) for r in rows)
    Generator.load(final)


def test_config_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("method: mdot\nlearning_rate: 0.1\n")
    with pytest.raises(ConfigError, match="learning_rate"):
        load_train_config(bad)
    with pytest.raises(ConfigError, match="unknown training method"):
        TrainConfig(method="vae")
    with pytest.raises(ConfigError, match="no such training config"):
        load_train_config(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match=r"unknown training config 'mdot_v99'.*shipped"):
        load_train_config("mdot_v99")


def test_config_by_name():
    """``mdot train --config shipped`` finds the shipped YAML wherever configs/ was installed, and the
    config keeps its name for the checkpoint."""
    cfg = load_train_config("shipped")
    assert cfg.name == "shipped" and cfg.seed_replay == 0.75


def test_the_shipped_config_is_what_made_the_shipped_checkpoint():
    """configs/train/shipped.yaml holds every setting the shipped checkpoint was trained with, seed
    included (only the machine's folders differ)."""
    from dataclasses import asdict

    from mdot_live.dance.checkpoint import load_checkpoint
    from mdot_live.dance.generator import DEFAULT_CHECKPOINT

    meta = load_checkpoint(DEFAULT_CHECKPOINT).metadata
    assert meta["config_name"] == "shipped"
    recorded = meta["config"]
    ours = asdict(load_train_config("shipped"))
    differ = {k for k in set(recorded) | set(ours) if recorded.get(k, ours.get(k)) != ours.get(k, recorded.get(k))}
    assert differ <= {"cache", "out_dir"}, {k: (ours.get(k), recorded.get(k)) for k in differ}


def test_a_name_is_not_a_config_key(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("name: other\n")
    with pytest.raises(ConfigError, match="unknown key.*name"):
        load_train_config(path)


@pytest.mark.parametrize("name,epochs,batch", [("mdot", 150, 128), ("shipped", 50, 128), ("no_gw", 50, 128),
                                               ("lstm_l2", 50, 128), ("wgan", 50, 128)])
def test_shipped_configs_load(name, epochs, batch):
    from mdot_live.core.paths import CONFIG_DIR

    cfg = load_train_config(CONFIG_DIR / "train" / f"{name}.yaml")
    assert cfg.batch_size == batch and cfg.epochs == epochs and cfg.name == name


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_worker(rank: int, world: int, port: int, out_dir: str, replay: float = 0.0) -> None:
    import os

    os.environ.update(RANK=str(rank), WORLD_SIZE=str(world), LOCAL_RANK=str(rank), MASTER_ADDR="127.0.0.1",
                      MASTER_PORT=str(port))
    import torch.distributed as dist

    from pathlib import Path

    try:
        train(tiny_config(Path(out_dir), epochs=1, seed_replay=replay), segments=_segments(), progress=False)
        dist.barrier()  # rank 0 saves the export after the last step: tear down together, not while it works
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()


@pytest.mark.parametrize("replay", [0.0, 0.5])
def test_ddp_two_processes_match_one(tmp_path, replay):
    import torch.multiprocessing as mp

    mp.spawn(_ddp_worker, args=(2, _free_port(), str(tmp_path / "ddp"), replay), nprocs=2, join=True)
    single = train(tiny_config(tmp_path / "one", epochs=1, seed_replay=replay), segments=_segments(), progress=False)
    w2 = load_checkpoint(tmp_path / "ddp" / "run" / "final.pt")
    w1 = load_checkpoint(single)
    assert w2.metadata["processes"] == 2 and w1.metadata["processes"] == 1
    assert w2.metadata["steps"] == w1.metadata["steps"] >= 2
    # Same global batches -> the same losses step by step (OT and GW see the gathered batch) ...
    rows1 = (tmp_path / "one" / "run" / "log.csv").read_text().strip().splitlines()[1:]
    rows2 = (tmp_path / "ddp" / "run" / "log.csv").read_text().strip().splitlines()[1:]
    assert len(rows1) == len(rows2)
    for r1, r2 in zip(rows1, rows2):
        v1 = [float(x) for x in r1.split(",")[3:6]]
        v2 = [float(x) for x in r2.split(",")[3:6]]
        np.testing.assert_allclose(v2, v1, rtol=2e-3, atol=1e-5)
    # ... and the same weights, up to RMSprop's sign-of-noise steps on parameters without gradient
    for k in w1.weights:
        torch.testing.assert_close(w2.weights[k], w1.weights[k], rtol=0, atol=0.05)


def test_learning_rate_warms_up_then_decays_to_lr_final(tmp_path):
    segs = _segments()
    cfg = tiny_config(tmp_path, lr=1e-3, warmup_steps=4, lr_final=1e-4, epochs=10)
    trainer = Trainer(cfg, build_window_data(segs, beats_per_sample=2, context_beats=3))
    total = cfg.epochs * trainer.steps_per_epoch
    lrs = [trainer.learning_rate(s) for s in range(total + 1)]
    assert lrs[0] == pytest.approx(1e-3 * 0.25, rel=1e-2)  # warm-up: (step + 1) / 4 of the cosine value
    assert max(lrs) <= 1e-3 + 1e-12
    after = lrs[4:]
    assert all(a >= b - 1e-15 for a, b in zip(after, after[1:]))  # monotone decay after the warm-up
    assert lrs[-1] == pytest.approx(1e-4)
    constant = Trainer(tiny_config(tmp_path, lr=1e-3), trainer.data)
    assert constant.learning_rate(0) == constant.learning_rate(50) == 1e-3


def test_cpu_budget_stops_at_an_epoch_end_and_is_recorded(tmp_path):
    cfg = tiny_config(tmp_path, epochs=50, max_cpu_minutes=1e-6)
    final = train(cfg, segments=_segments(), progress=False)
    meta = load_checkpoint(final).metadata
    assert meta["epochs"] == 1  # the budget is checked at each epoch end
    assert meta["cpu_s"] > 0


def test_ema_export_averages_the_weights_and_resumes_exactly(tmp_path):
    segs, kw = _segments(), dict(ema_decay=0.5)
    straight, resumed = straight_and_resumed(tmp_path, **kw)
    last = load_checkpoint(tmp_path / "a" / "run" / "last.pt")
    raw = last.training_state["weights"]
    # the export is the average, not the last weights, and the same network the Generator runs
    assert any(not torch.equal(raw[k], last.weights[k]) for k in raw if raw[k].is_floating_point())
    plain = train(tiny_config(tmp_path / "c", epochs=2), segments=segs, progress=False)
    wp = load_checkpoint(plain).weights
    for k in wp:  # EMA changes only what is exported: the trained weights match a run without it
        torch.testing.assert_close(wp[k], raw[k], rtol=0, atol=0)
    Generator.load(straight)
    with pytest.raises(CheckpointError, match="without an EMA"):
        train(tiny_config(tmp_path / "c", epochs=3, **kw), segments=segs, progress=False,
              resume=tmp_path / "c" / "run" / "last.pt")
    # resumed without the EMA, a run continues from its trained weights (not from the average)
    cont = Trainer(tiny_config(tmp_path / "e", epochs=3), build_window_data(segs, beats_per_sample=2, context_beats=3))
    cont.restore(tmp_path / "a" / "run" / "last.pt")
    for k, v in cont.model.state_dict().items():
        torch.testing.assert_close(v, raw[k], rtol=0, atol=0)
    with pytest.raises(ConfigError, match="ema_decay"):
        Trainer(tiny_config(tmp_path / "d", ema_decay=1.0), build_window_data(segs, beats_per_sample=2, context_beats=3))


def test_loss_balance_measures_both_terms_without_training(tmp_path):
    from training.loss_balance import gradient_balance

    cfg = tiny_config(tmp_path, batch_size=8, gw_weight=7.0)
    trainer = Trainer(cfg, build_window_data(_segments(), beats_per_sample=2, context_beats=3))
    before = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    rows = gradient_balance(trainer, batches=2)
    assert len(rows) == 2
    for r in rows:
        assert r["grad_ot"] > 0 and r["grad_gw"] > 0 and np.isfinite(r["ratio"])
        assert r["ratio"] == pytest.approx(r["grad_gw"] / r["grad_ot"])
        assert -1.0 <= r["cosine"] <= 1.0
    for k, v in trainer.model.state_dict().items():  # measured, not trained
        torch.testing.assert_close(v, before[k], rtol=0, atol=0)
    assert trainer.cfg.gw_weight == 7.0 and trainer.step == 0
    for batch, _ in zip(trainer._batches(0), range(2)):  # step 0 is the embedding's; step 1 the generator's
        trainer.train_step(*batch)  # the optimiser steps again afterwards
    assert any(not torch.equal(v, before[k]) for k, v in trainer.model.state_dict().items())
    with pytest.raises(ValueError, match="no GW"):
        gradient_balance(Trainer(tiny_config(tmp_path, method="lstm_l2"),
                                 build_window_data(_segments(), beats_per_sample=2, context_beats=3)))
