"""A small skeleton-graph convolutional classifier of the four dance styles; its features serve FID.

The paper (5.4) trains AGCN (Shi et al. 2019) to classify the styles from data clips of 100 to 250
frames and uses its features for FID, diversity and multimodality. This is a smaller network of the
same family: graph convolutions over the SMPL tree with the normalised adjacency plus a learned
adjacency offset (AGCN's adaptive graph), temporal convolutions, and global average pooling to a
64-dimensional feature vector.

Input per frame and joint (6 channels): the joint's position relative to the pelvis and its
global velocity (m/s), both in the body's heading frame (x = body left, y = up, z = facing
direction from the hip line), so features do not depend on where the dancer is or faces.

Train: ``python -m training.evaluation.style_classifier --cache DIR [--split configs/split.yaml] --out PATH``.
"""

from __future__ import annotations

import argparse
import io
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import nn

from mdot_live.core.errors import CheckpointError, DataError
from mdot_live.core.paths import ASSET_DIR
from mdot_live.core.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS

__all__ = [
    "CLIP_FRAMES",
    "DEFAULT_PATH",
    "STYLES",
    "ClassifierConfig",
    "StyleClassifier",
    "classifier_input",
    "load_style_classifier",
    "save_style_classifier",
    "train_style_classifier",
]

STYLES: tuple[str, ...] = ("waltz", "tango", "cha-cha", "rumba")
CLIP_FRAMES: tuple[int, int] = (100, 250)
"""Clip lengths (frames at 25 fps) the classifier is trained and evaluated on (paper 5.4)."""
DEFAULT_PATH = ASSET_DIR / "style_classifier.pt"
FORMAT = "mdot-style-classifier"
VERSION = 1
IN_CHANNELS = 6
VELOCITY_SCALE = 0.5  # m/s -> network units (typical dance joint speeds are 0.5-3 m/s)


def classifier_input(positions: np.ndarray, fps: float = 25.0) -> np.ndarray:
    """Network input ``(6, T, 24)`` float32 from global joint positions ``(T, 24, 3)`` in metres.

    Channels 0-2: position relative to the pelvis; 3-5: global velocity (central differences,
    m/s, times 0.5); both expressed in each frame's heading frame.
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (NUM_JOINTS, 3) or p.shape[0] < 3:
        raise DataError(f"classifier input needs joint positions (T>=3, 24, 3), got {p.shape}")
    left = p[:, JOINT_INDEX["left_hip"]] - p[:, JOINT_INDEX["right_hip"]]
    left[:, 1] = 0.0
    left /= np.linalg.norm(left, axis=-1, keepdims=True) + 1e-9
    up = np.broadcast_to([0.0, 1.0, 0.0], left.shape)
    fwd = np.cross(left, up)
    basis = np.stack([left, up, fwd], axis=1)  # (T, 3, 3): rows are the heading frame's axes
    rel = p - p[:, :1]
    vel = np.gradient(p, 1.0 / fps, axis=0) * VELOCITY_SCALE
    rel_h = np.einsum("tab,tjb->tja", basis, rel)
    vel_h = np.einsum("tab,tjb->tja", basis, vel)
    return np.concatenate([rel_h, vel_h], axis=-1).transpose(2, 0, 1).astype(np.float32)


def skeleton_adjacency() -> torch.Tensor:
    """The SMPL tree's adjacency with self-loops, symmetrically normalised ``D^-1/2 A D^-1/2``, (24, 24)."""
    a = np.eye(NUM_JOINTS)
    for j, p in enumerate(PARENTS):
        if p >= 0:
            a[j, p] = a[p, j] = 1.0
    d = 1.0 / np.sqrt(a.sum(1))
    return torch.tensor(d[:, None] * a * d[None, :], dtype=torch.float32)


@dataclass(frozen=True)
class ClassifierConfig:
    """Layer widths and temporal strides of the classifier (feature size = ``channels[-1]``)."""

    channels: tuple[int, ...] = (32, 64, 64)
    strides: tuple[int, ...] = (2, 2, 2)
    temporal_kernel: int = 9
    dropout: float = 0.2

    @property
    def feature_dim(self) -> int:
        return self.channels[-1]


class _GraphBlock(nn.Module):
    """Graph convolution (fixed + learned adjacency) -> BN -> ReLU -> temporal conv -> BN, residual."""

    def __init__(self, c_in: int, c_out: int, stride: int, kernel: int, adjacency: torch.Tensor):
        super().__init__()
        self.register_buffer("adjacency", adjacency)
        self.adaptive = nn.Parameter(torch.zeros_like(adjacency))
        self.spatial = nn.Conv2d(c_in, c_out, 1)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.temporal = nn.Conv2d(c_out, c_out, (kernel, 1), stride=(stride, 1), padding=(kernel // 2, 0))
        self.bn2 = nn.BatchNorm2d(c_out)
        self.residual = (nn.Identity() if c_in == c_out and stride == 1
                         else nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride=(stride, 1)), nn.BatchNorm2d(c_out)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # x: (N, C, T, V)
        y = torch.einsum("nctv,vw->nctw", x, self.adjacency + self.adaptive)
        y = torch.relu(self.bn1(self.spatial(y)))
        y = self.bn2(self.temporal(y))
        return torch.relu(y + self.residual(x))


class StyleClassifier(nn.Module):
    """Skeleton-graph CNN: ``(N, 6, T, 24)`` -> logits ``(N, n_styles)``; :meth:`features` -> ``(N, D)``."""

    def __init__(self, config: ClassifierConfig = ClassifierConfig(), styles: Sequence[str] = STYLES):
        super().__init__()
        self.config = config
        self.styles = tuple(styles)
        adj = skeleton_adjacency()
        self.input_bn = nn.BatchNorm1d(IN_CHANNELS * NUM_JOINTS)
        blocks, c = [], IN_CHANNELS
        for c_out, s in zip(config.channels, config.strides):
            blocks.append(_GraphBlock(c, c_out, s, config.temporal_kernel, adj))
            c = c_out
        self.blocks = nn.Sequential(*blocks)
        self.dropout = nn.Dropout(config.dropout)
        self.head = nn.Linear(c, len(self.styles))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        n, c, t, v = x.shape
        x = self.input_bn(x.permute(0, 1, 3, 2).reshape(n, c * v, t)).reshape(n, c, v, t).permute(0, 1, 3, 2)
        return self.blocks(x).mean(dim=(2, 3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.dropout(self.features(x)))

    @torch.no_grad()
    def embed(self, clips: Sequence[np.ndarray], fps: float = 25.0, batch_size: int = 64) -> np.ndarray:
        """Features ``(n, D)`` float64 of clips of joint positions ``(T_i, 24, 3)`` (any lengths).

        Clips of equal length are batched together.
        """
        self.eval()
        feats = np.zeros((len(clips), self.config.feature_dim))
        by_len: dict[int, list[int]] = {}
        for i, c in enumerate(clips):
            by_len.setdefault(len(c), []).append(i)
        for idx_all in by_len.values():
            for start in range(0, len(idx_all), batch_size):
                idx = idx_all[start:start + batch_size]
                x = torch.from_numpy(np.stack([classifier_input(clips[i], fps) for i in idx]))
                feats[idx] = self.features(x).double().numpy()
        return feats


def _random_clip(rng: np.random.Generator, x: np.ndarray, length: int) -> np.ndarray:
    start = rng.integers(0, max(x.shape[1] - length, 0) + 1)
    return x[:, start:start + length]


def train_style_classifier(sequences: Sequence[tuple[np.ndarray, str]], *, steps: int = 400,
                           batch_size: int = 32, lr: float = 2e-3, seed: int = 0,
                           config: ClassifierConfig = ClassifierConfig(), fps: float = 25.0,
                           clip_frames: tuple[int, int] = CLIP_FRAMES,
                           log_every: int = 0) -> StyleClassifier:
    """Train on clips of ``clip_frames`` frames from ``(positions (T, 24, 3), style)`` pairs.

    Each batch draws one clip length, then per clip a style uniformly (the data is mostly waltz),
    a sequence of that style and a start frame. Adam, cosine learning-rate decay. Deterministic
    for a given ``seed``.
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    inputs: dict[str, list[np.ndarray]] = {}
    for positions, style in sequences:
        if style not in STYLES:
            raise DataError(f"unknown style {style!r}; expected one of {STYLES}")
        if len(positions) < clip_frames[0]:
            continue
        inputs.setdefault(style, []).append(classifier_input(positions, fps))
    if not inputs:
        raise DataError(f"no training sequence of at least {clip_frames[0]} frames")
    present = sorted(inputs)
    model = StyleClassifier(config)
    opt = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    model.train()
    for step in range(steps):
        longest = min(max(x.shape[1] for xs in inputs.values() for x in xs), clip_frames[1])
        length = int(rng.integers(clip_frames[0], max(longest, clip_frames[0]) + 1))
        xs, ys = [], []
        for _ in range(batch_size):
            style = present[rng.integers(len(present))]
            cands = [x for x in inputs[style] if x.shape[1] >= length] or inputs[style]
            x = _random_clip(rng, cands[rng.integers(len(cands))], length)
            if x.shape[1] < length:
                x = np.pad(x, ((0, 0), (0, length - x.shape[1]), (0, 0)), mode="edge")
            xs.append(x)
            ys.append(STYLES.index(style))
        logits = model(torch.from_numpy(np.stack(xs)))
        loss = nn.functional.cross_entropy(logits, torch.tensor(ys))
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if log_every and (step + 1) % log_every == 0:
            acc = (logits.argmax(1) == torch.tensor(ys)).float().mean().item()
            print(f"step {step + 1}/{steps}  loss {loss.item():.3f}  batch acc {acc:.2f}", flush=True)
    model.eval()
    return model


@torch.no_grad()
def clip_accuracy(model: StyleClassifier, sequences: Sequence[tuple[np.ndarray, str]], *,
                  n_clips: int = 40, seed: int = 1, fps: float = 25.0) -> dict[str, float]:
    """Accuracy on random clips (100-250 frames) of each style's sequences, per style and overall."""
    rng = np.random.default_rng(seed)
    correct: dict[str, list[bool]] = {}
    for positions, style in sequences:
        if len(positions) < CLIP_FRAMES[0]:
            continue
        clips = []
        for _ in range(n_clips):
            length = int(rng.integers(CLIP_FRAMES[0], min(CLIP_FRAMES[1], len(positions)) + 1))
            start = int(rng.integers(0, len(positions) - length + 1))
            clips.append(positions[start:start + length])
        feats = torch.from_numpy(model.embed(clips, fps)).float()
        pred = model.head(feats).argmax(1).numpy()
        correct.setdefault(style, []).extend(list(pred == STYLES.index(style)))
    out = {s: float(np.mean(v)) for s, v in correct.items()}
    if correct:
        out["all"] = float(np.mean([b for v in correct.values() for b in v]))
    return out


def save_style_classifier(path: str | Path, model: StyleClassifier, meta: dict | None = None) -> Path:
    """Write the classifier (format tag, config, styles, weights, ``meta``) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {"format": FORMAT, "version": VERSION, "config": asdict(model.config), "styles": list(model.styles),
            "state_dict": model.state_dict(), "meta": meta or {}}
    tmp = path.with_name(path.name + ".part")
    torch.save(blob, tmp)
    tmp.replace(path)
    return path


def load_style_classifier(path: str | Path | None = None) -> StyleClassifier:
    """Load a saved classifier (the shipped one by default); CheckpointError naming the file."""
    path = Path(path) if path is not None else DEFAULT_PATH
    if not path.is_file():
        raise CheckpointError(f"{path}: no style classifier here (train one: python -m training.evaluation.style_classifier)")
    try:
        blob = torch.load(io.BytesIO(path.read_bytes()), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for truncated or foreign files
        # (not torch's own text: it advises weights_only=False, which would let the file run code)
        raise CheckpointError(f"{path}: not a readable style classifier (truncated, damaged, or not a "
                              f"weights-only torch file: {type(exc).__name__})") from exc
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a style classifier file (format tag missing)")
    if blob.get("version") != VERSION:
        raise CheckpointError(f"{path}: style classifier version {blob.get('version')}, expected {VERSION}")
    cfg = blob["config"]
    config = ClassifierConfig(channels=tuple(cfg["channels"]), strides=tuple(cfg["strides"]),
                              temporal_kernel=int(cfg["temporal_kernel"]), dropout=float(cfg["dropout"]))
    model = StyleClassifier(config, blob["styles"])
    try:
        model.load_state_dict(blob["state_dict"])
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not fit the stored config ({exc})") from exc
    model.meta = dict(blob.get("meta", {}))
    model.eval()
    return model


def main(argv: list[str] | None = None) -> int:
    from training.evaluation.sequences import load_split_sequences, sequence_positions

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", required=True, help="prepared data cache (mdot data prepare)")
    parser.add_argument("--split", default=None, help="train/test split YAML (default configs/split.yaml)")
    parser.add_argument("--out", default=str(DEFAULT_PATH))
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    from mdot_live.core.checks import check_number, check_output, check_seed

    check_number(args.steps, "--steps", low=1, high=10**7, integer=True)
    check_seed(args.seed)
    check_output(args.out, "--out")
    torch.set_num_threads(1)
    train, test = load_split_sequences(args.cache, args.split)
    train_data = [(sequence_positions(s), s.style) for s in train]
    test_data = [(sequence_positions(s), s.style) for s in test]
    t0 = time.time()
    model = train_style_classifier(train_data, steps=args.steps, seed=args.seed, log_every=50)
    wall = time.time() - t0
    acc_train = clip_accuracy(model, train_data)
    acc_test = clip_accuracy(model, test_data)
    meta = {"steps": args.steps, "seed": args.seed, "train_wall_s": round(wall, 1),
            "train_sequences": [s.name for s in train], "test_sequences": [s.name for s in test],
            "clip_accuracy_train": acc_train, "clip_accuracy_test": acc_test}
    save_style_classifier(args.out, model, meta)
    print(f"trained in {wall:.0f} s; clip accuracy train {acc_train}, test {acc_test}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    from mdot_live.core.entry import run_tool

    raise SystemExit(run_tool(main, "python -m training.evaluation.style_classifier"))
