"""The beat activation: how likely a beat is in each feature frame, causally.

An ensemble of small GRU networks (:class:`BeatActivationEnsemble` of :class:`BeatActivationNet`,
weights in ``mdot_live/assets/beat_net_seed*.npz`` and ``beat_net_flux_seed*.npz``, trained by
``training/train_beat_net.py``) reads the shared feature frames (MFCC, delta, chroma, onset
strength; the "flux" nets also a band-wise spectral flux of the features' mel bands, see
:func:`beat_net_inputs`). When only onset strength is available, :class:`OnsetActivation`
normalises it adaptively instead.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from mdot_live.audio.features import FeatureConfig, mfcc_basis
from mdot_live.core.errors import CheckpointError, ConfigError
from mdot_live.core.paths import ASSET_DIR

__all__ = ["BeatActivationEnsemble", "BeatActivationNet", "DEFAULT_BEAT_NETS", "FLUX_BANDS", "INPUT_RECIPES",
           "N_SHIPPED_NETS", "OnsetActivation", "SHIPPED_TAGS", "beat_net_file_name", "beat_net_inputs",
           "input_dim", "whole_file_inputs"]

N_SHIPPED_NETS = 4
#: Training recipes of the shipped ensemble, by file-name tag ("": the first recipe, ``beat_net_seed{S}``).
SHIPPED_TAGS = ("", "flux")


def beat_net_file_name(seed: int, tag: str = "", fold: int | None = None) -> str:
    """File name of the beat network of recipe ``tag`` and ``seed``, trained on all the data or, with
    ``fold``, without that GTZAN fold: ``beat_net_[TAG_][foldF_]seedS.npz``."""
    return f"beat_net_{tag + '_' if tag else ''}{'' if fold is None else f'fold{fold}_'}seed{seed}.npz"


#: The shipped ensemble: for each tag, the networks trained on all the beat data with seeds 0..N-1.
DEFAULT_BEAT_NETS = tuple(ASSET_DIR / beat_net_file_name(s, t) for t in SHIPPED_TAGS for s in range(N_SHIPPED_NETS))


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _fresh_copy(activation):
    """A shallow copy sharing the weights, with its own stream state (one per tracker)."""
    new = object.__new__(type(activation))
    new.__dict__.update(activation.__dict__)
    new._run = activation._run.fresh()
    return new


#: Input recipes of the beat networks (the weights file's ``inputs``; files without it are "frames+d2").
#: "frames+d2": ``[f_t, f_t - f_{t-2}]``. "frames+d2+flux": also the positive rise of a 20-band
#: log-mel spectrum (rebuilt from the MFCC by the inverse DCT, 4 mel bands a band) over 1 and 4
#: frames, ``max(0, L_t - L_{t-1})`` and ``max(0, L_t - L_{t-4})``: a spectral flux per band.
INPUT_RECIPES = {"frames+d2": 2, "frames+d2+flux": 4}  # recipe -> frames of history it needs
FLUX_BANDS = 20


def _flux_basis(config: FeatureConfig) -> np.ndarray:
    """(n_mfcc, FLUX_BANDS): MFCC -> the frames' smoothed log mel dB (:func:`mfcc_basis`), averaged
    over groups of mel bands."""
    inverse = mfcc_basis(config)
    groups = np.array_split(np.arange(config.n_mels), FLUX_BANDS)
    return np.stack([inverse[:, g].mean(axis=1) for g in groups], axis=1)


def input_dim(inputs: str, config: FeatureConfig) -> int:
    """Number of network inputs of recipe ``inputs`` on frames of ``config``."""
    if inputs not in INPUT_RECIPES:
        raise ConfigError(f"unknown beat network inputs {inputs!r} (known: {sorted(INPUT_RECIPES)})")
    return 2 * config.dim + (2 * FLUX_BANDS if inputs == "frames+d2+flux" else 0)


def beat_net_inputs(frames: np.ndarray, history: np.ndarray, inputs: str, config: FeatureConfig,
                    basis: np.ndarray | None = None) -> np.ndarray:
    """Network inputs of new frames, given the frames before them (causal: no frame after ``t``).

    Parameters
    ----------
    frames : np.ndarray, shape (n, dim)
        New feature frames.
    history : np.ndarray, shape (INPUT_RECIPES[inputs], dim)
        The frames just before them, oldest first (a stream's start repeats its first frame).
    inputs : str
        A key of :data:`INPUT_RECIPES`.
    config : FeatureConfig
        The frames' config (MFCC columns for the flux bands).
    basis : np.ndarray, optional
        :func:`_flux_basis` of ``config`` (computed when omitted).

    Returns
    -------
    x : np.ndarray, shape (n, input_dim(inputs, config))
    """
    lag = INPUT_RECIPES[inputs]
    both = np.concatenate([history[-lag:], frames])
    n = len(frames)
    parts = [frames, frames - both[lag - 2 : lag - 2 + n]]
    if inputs == "frames+d2+flux":
        basis = _flux_basis(config) if basis is None else basis
        bands = both[:, : config.n_mfcc] @ basis  # (lag + n, FLUX_BANDS)
        now = bands[lag:]
        parts += [np.maximum(0.0, now - bands[lag - 1 : lag - 1 + n]), np.maximum(0.0, now - bands[:n])]
    return np.concatenate(parts, axis=1)


def whole_file_inputs(frames: np.ndarray, inputs: str, config: FeatureConfig) -> np.ndarray:
    """:func:`beat_net_inputs` of a whole file (its first frame repeated before the start), float32."""
    history = np.repeat(frames[:1], INPUT_RECIPES[inputs], axis=0)
    return beat_net_inputs(frames, history, inputs, config).astype(np.float32)


class BeatActivationNet:
    """Weights of one causal beat-activation network: input layer, one GRU layer, sigmoid output.

    ``x_t`` (:func:`beat_net_inputs`: the feature frame, its change over two frames and, with the
    "frames+d2+flux" recipe, band-wise spectral flux) is standardised, mapped by a dense tanh
    layer, fed to a GRU (PyTorch's gate equations) and read out as ``a_t = sigmoid(w·h_t + b)``.
    Pure numpy at inference; streaming state is the GRU state and the last few frames. A single
    network is the ensemble of one (:class:`BeatActivationEnsemble`).

    Parameters
    ----------
    weights : dict of np.ndarray
        Keys ``mean, std, w_in, b_in, w_ih, b_ih, w_hh, b_hh, w_out, b_out``, ``feature_config``
        (JSON of the :class:`FeatureConfig` the network was trained on) and optionally ``inputs``
        (a key of :data:`INPUT_RECIPES`; "frames+d2" when absent).
    """

    KEYS = ("mean", "std", "w_in", "b_in", "w_ih", "b_ih", "w_hh", "b_hh", "w_out", "b_out")

    def __init__(self, weights: dict) -> None:
        import json

        missing = [k for k in self.KEYS + ("feature_config",) if k not in weights]
        if missing:
            raise CheckpointError(f"beat network weights lack {missing}")
        self.feature_config = FeatureConfig.from_dict(json.loads(str(weights["feature_config"])))
        self.inputs = str(weights["inputs"]) if "inputs" in weights else "frames+d2"
        if self.inputs not in INPUT_RECIPES:
            raise CheckpointError(f"beat network inputs {self.inputs!r} unknown (known: {sorted(INPUT_RECIPES)})")
        self.params = {k: np.asarray(weights[k], dtype=np.float64) for k in self.KEYS}
        p = self.params
        self.hidden_size = p["w_hh"].shape[1]
        dim = input_dim(self.inputs, self.feature_config)
        h = self.hidden_size
        shapes = {"mean": (dim,), "std": (dim,), "w_in": (h, dim), "b_in": (h,), "w_ih": (3 * h, h),
                  "b_ih": (3 * h,), "w_hh": (3 * h, h), "b_hh": (3 * h,), "w_out": (1, h), "b_out": (1,)}
        wrong = {k: p[k].shape for k, shape in shapes.items() if p[k].shape != shape}
        if wrong:
            raise CheckpointError(f"beat network weights have shapes {wrong}; with {dim} inputs and "
                                  f"hidden size {h} they must be {[shapes[k] for k in wrong]}")
        self._run = _StackedGRU([self])

    @classmethod
    def load(cls, path: str | Path) -> "BeatActivationNet":
        """Load one network's weights from an ``.npz`` file.

        Raises
        ------
        CheckpointError
            The file is missing, unreadable or lacks a weight.
        """
        path = Path(path)
        if not path.is_file():
            raise CheckpointError(f"beat network weights not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as data:
                weights = {k: data[k] for k in data.files}
        except Exception as exc:  # zip, pickle and format errors alike
            raise CheckpointError(f"cannot read beat network weights {path}: {exc}") from exc
        try:
            return cls(weights)
        except (CheckpointError, ValueError, KeyError, IndexError) as exc:
            raise CheckpointError(f"bad beat network weights {path}: {exc}") from exc

    def reset(self) -> None:
        """Forget the stream (GRU state and frame history)."""
        self._run.reset()

    def push(self, frames: np.ndarray) -> np.ndarray:
        """Activations of new feature frames.

        Parameters
        ----------
        frames : np.ndarray, shape (n, dim)

        Returns
        -------
        activation : np.ndarray, shape (n,), in [0, 1]
        """
        return self._run.push(frames)[0]

    def __copy__(self) -> "BeatActivationNet":
        return _fresh_copy(self)


class BeatActivationEnsemble:
    """Mean activation of several beat networks trained on the same features (e.g. other seeds).

    ``a_t = (1/K) Σ_k a_t^(k)``, as madmom averages its networks. Networks of the same input
    recipe and hidden size run as one stacked recurrence, so an ensemble costs much less than K
    separate networks; networks of other recipes or sizes form further stacks.

    Parameters
    ----------
    nets : sequence of BeatActivationNet
        At least one; all with the same feature config.
    """

    def __init__(self, nets) -> None:
        nets = list(nets)
        if not nets:
            raise ConfigError("a beat network ensemble needs at least one network, got none")
        if any(n.feature_config != nets[0].feature_config for n in nets):
            raise CheckpointError("beat networks of an ensemble were trained on different feature configs")
        self.nets = nets
        self.feature_config = nets[0].feature_config
        self._run = _GroupedGRU(nets)

    @classmethod
    def load(cls, paths=None) -> "BeatActivationEnsemble":
        """Load the networks in ``paths`` (default: the shipped :data:`DEFAULT_BEAT_NETS`).

        Raises
        ------
        CheckpointError
            A file is missing, unreadable or lacks a weight, or was trained on another feature config.
        """
        paths = [Path(p) for p in (DEFAULT_BEAT_NETS if paths is None else paths)]
        if not paths:
            raise CheckpointError("no beat network files given")
        nets = [BeatActivationNet.load(p) for p in paths]
        for p, net in zip(paths, nets):
            if net.feature_config != nets[0].feature_config:
                raise CheckpointError(f"beat network {p} was trained on another feature config than {paths[0]}")
        return cls(nets)

    def __len__(self) -> int:
        return len(self.nets)

    def reset(self) -> None:
        """Forget the stream."""
        self._run.reset()

    def push_each(self, frames: np.ndarray) -> np.ndarray:
        """Each network's activations of new frames, shape (K, n)."""
        return self._run.push(frames)

    def push(self, frames: np.ndarray) -> np.ndarray:
        """Mean activation of new feature frames ``(n, dim)``, shape (n,), in [0, 1]."""
        return self.push_each(frames).mean(axis=0)

    def __copy__(self) -> "BeatActivationEnsemble":
        return _fresh_copy(self)


class _StackedGRU:
    """K beat networks of one hidden size run side by side on the same frames (streaming state)."""

    def __init__(self, nets) -> None:
        sizes = {n.hidden_size for n in nets}
        if len(sizes) != 1:
            raise CheckpointError(f"beat networks of an ensemble differ in hidden size: {sorted(sizes)}")
        recipes = {n.inputs for n in nets}
        if len(recipes) != 1:
            raise CheckpointError(f"beat networks of an ensemble differ in inputs: {sorted(recipes)}")
        P = [n.params for n in nets]
        self.hidden_size = sizes.pop()
        self.inputs = recipes.pop()
        self.config = nets[0].feature_config
        self._basis = _flux_basis(self.config) if self.inputs == "frames+d2+flux" else None
        self._mean = np.stack([p["mean"] for p in P])  # (K, D)
        self._scale = np.stack([1.0 / p["std"] for p in P])
        self._w_in_t = np.stack([p["w_in"].T for p in P])  # (K, D, H)
        self._b_in = np.stack([p["b_in"] for p in P])[:, None]  # (K, 1, H)
        self._w_ih_t = np.stack([p["w_ih"].T for p in P])  # (K, H, 3H)
        self._b_ih = np.stack([p["b_ih"] for p in P])[:, None]
        self._w_hh_t = np.stack([p["w_hh"].T for p in P])  # (K, H, 3H)
        self._b_hh = np.stack([p["b_hh"] for p in P])[:, None]  # (K, 1, 3H)
        self._w_out = np.stack([p["w_out"].reshape(-1) for p in P])  # (K, H)
        self._b_out = np.array([float(p["b_out"].reshape(-1)[0]) for p in P])  # (K,)
        self.reset()

    def fresh(self) -> "_StackedGRU":
        """The same weights with a new stream state."""
        new = copy.copy(self)
        new.reset()
        return new

    def reset(self) -> None:
        self._h = np.zeros((len(self._mean), 1, self.hidden_size))
        self._hist: np.ndarray | None = None  # the last frames the input recipe needs

    def push(self, frames: np.ndarray) -> np.ndarray:
        frames = np.asarray(frames, dtype=np.float64)
        K = len(self._mean)
        if len(frames) == 0:
            return np.zeros((K, 0))
        lag = INPUT_RECIPES[self.inputs]
        if self._hist is None:
            self._hist = np.repeat(frames[:1], lag, axis=0)
        x = beat_net_inputs(frames, self._hist, self.inputs, self.config, self._basis)  # (n, D)
        self._hist = np.concatenate([self._hist, frames])[-lag:]
        u = np.tanh(((x[None] - self._mean[:, None]) * self._scale[:, None]) @ self._w_in_t + self._b_in)
        gi = u @ self._w_ih_t + self._b_ih  # (K, n, 3H): r, z, n gates from the input
        H = self.hidden_size
        h = self._h  # (K, 1, H)
        out = np.empty((K, len(frames), H))
        for t in range(len(frames)):
            gh = h @ self._w_hh_t + self._b_hh  # (K, 1, 3H)
            g = gi[:, t : t + 1]
            rz = _sigmoid(g[..., : 2 * H] + gh[..., : 2 * H])
            n = np.tanh(g[..., 2 * H :] + rz[..., :H] * gh[..., 2 * H :])
            h = n + rz[..., H:] * (h - n)
            out[:, t] = h[:, 0]
        self._h = h
        return _sigmoid(np.einsum("knh,kh->kn", out, self._w_out) + self._b_out[:, None])


class _GroupedGRU:
    """Stacks of beat networks, one per (input recipe, hidden size); activations in the nets' order."""

    def __init__(self, nets) -> None:
        keys = [(n.inputs, n.hidden_size) for n in nets]
        self._index = [[i for i, k in enumerate(keys) if k == key] for key in dict.fromkeys(keys)]
        self._stacks = [_StackedGRU([nets[i] for i in idx]) for idx in self._index]
        self._order = np.argsort(np.concatenate(self._index))

    def fresh(self) -> "_GroupedGRU":
        new = copy.copy(self)
        new._stacks = [s.fresh() for s in self._stacks]
        return new

    def reset(self) -> None:
        for s in self._stacks:
            s.reset()

    def push(self, frames: np.ndarray) -> np.ndarray:
        return np.concatenate([s.push(frames) for s in self._stacks])[self._order]


class OnsetActivation:
    """Activation from raw onset strength: positive part over a slowly decaying running peak."""

    def __init__(self, fps: float) -> None:
        self._decay = np.exp(-1.0 / (3.0 * fps))  # running peak forgets over ~3 s
        self.reset()

    def reset(self) -> None:
        self._peak = 0.0

    def push(self, onset: np.ndarray) -> np.ndarray:
        out = np.empty(len(onset))
        for i, v in enumerate(np.asarray(onset, dtype=np.float64)):
            self._peak = max(float(v), self._peak * self._decay, 1e-3)
            out[i] = min(1.0, max(0.0, v) / self._peak)
        return out
