"""A training run's settings (``configs/train/*.yaml``): :class:`TrainConfig` and its loader."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

from mdot_live.core.errors import ConfigError
from mdot_live.core.paths import CONFIG_DIR

__all__ = ["METHODS", "STYLES", "TrainConfig", "load_train_config"]

STYLES: tuple[str, ...] = ("waltz", "tango", "cha-cha", "rumba")
METHODS = ("mdot", "lstm_l2", "wgan")


# ============================================================================ configuration

@dataclass
class TrainConfig:
    """Everything a training run depends on (``configs/train/*.yaml``; unknown keys are an error).

    ``name`` is the config file's name (``shipped`` for ``configs/train/shipped.yaml``), set by
    :func:`load_train_config` and recorded in every checkpoint; it is not a YAML key.
    """

    name: str = ""
    method: str = "mdot"
    seed: int = 0
    cache: str | None = None            # prepared data (default: cache_dir("prepared"))
    split: str = "configs/split.yaml"
    out_dir: str = "runs/mdot"
    threads: int = 1
    # data
    beats_per_sample: int = 4
    context_beats: int = 8
    # optimisation (paper 5.2)
    batch_size: int = 128
    epochs: int = 150
    max_minutes: float | None = None    # stop at the first epoch end past this wall time
    max_cpu_minutes: float | None = None  # stop at the first epoch end past this much process CPU time
    max_steps: int | None = None
    optimizer: str = "rmsprop"
    lr: float = 1e-3
    warmup_steps: int = 0               # linear learning-rate warm-up of both optimisers
    lr_final: float | None = None       # cosine decay from lr to lr_final over all epochs (None: constant)
    ema_decay: float | None = None      # export an exponential moving average of the generator (None: the weights)
    n_gen: int = 10
    # objectives
    eps: float = 0.01                   # relative to the mean data-data cost (training.losses)
    eps_gw: float = 0.01                # relative: GW runs on mean-normalised cost matrices
    sinkhorn_iters: int = 30
    gw_projections: int = 20
    gw_weight: float = 1.0
    translation_weight: float = 10.0    # squared radians per metre of L1 root displacement
    velocity_weight: float = 0.0        # weight of the frame-to-frame step cost (training.losses.dance_cost_matrix)
    style_cost: float = 1.0             # extra OT cost (in mean data costs) for pairs of different styles
    cost_method: str = "trace"
    embed_dim: int = 32
    seed_replay: float = 0.0            # share of generated windows started from an earlier generated window's last pose
    # WGAN baseline
    n_critic: int = 5
    gp_weight: float = 10.0
    # bookkeeping
    checkpoint_every: int = 10
    model: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"unknown training method {self.method!r}; expected one of {', '.join(METHODS)}")
        if self.optimizer not in ("rmsprop", "adam"):
            raise ConfigError(f"unknown optimizer {self.optimizer!r}; expected 'rmsprop' or 'adam'")
        if self.batch_size < 2 or self.beats_per_sample < 1 or self.context_beats < 0 or self.n_gen < 1:
            raise ConfigError("batch_size >= 2, beats_per_sample >= 1, context_beats >= 0 and n_gen >= 1 are required")
        if not 0.0 <= self.seed_replay <= 1.0:
            raise ConfigError(f"seed_replay must lie in [0, 1], got {self.seed_replay}")
        if self.seed_replay > 0 and self.method == "lstm_l2":
            raise ConfigError("seed_replay needs a generator that is scored on distributions (mdot, wgan); "
                              "lstm_l2 regresses each window onto its own real continuation")

    @property
    def uses_gw(self) -> bool:
        return self.method == "mdot" and self.gw_weight > 0


def load_train_config(path: str | Path, **overrides) -> TrainConfig:
    """Read a training YAML (a path, or the name of one in ``configs/train/``: ``shipped``);
    ``overrides`` (non-None values) replace its keys."""
    import yaml

    path = Path(path)
    if not path.is_file() and path.suffix == "" and len(path.parts) == 1:
        named = CONFIG_DIR / "train" / f"{path}.yaml"
        if not named.is_file():
            known = ", ".join(sorted(q.stem for q in (CONFIG_DIR / "train").glob("*.yaml")))
            raise ConfigError(f"unknown training config {str(path)!r} (known: {known}; or give a path)")
        path = named
    if not path.is_file():
        raise ConfigError(f"{path}: no such training config")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a training config must be a mapping of options, got {type(data).__name__}")
    known = {f.name for f in fields(TrainConfig)} - {"name"}
    unknown = set(data) - known
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {', '.join(sorted(map(str, unknown)))}")
    data.update({k: v for k, v in overrides.items() if v is not None})
    data["name"] = path.stem
    try:
        return TrainConfig(**data)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: {exc}") from exc
