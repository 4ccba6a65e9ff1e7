"""Causal music features (MFCC, MFCC delta, chroma, onset strength), streamed or whole-file.

Frame ``k`` is analysed from the ``n_fft`` samples that *end* at sample ``(k + 1) * hop_length``
(the signal is taken as silent before its start), and is stamped with that end time,
``times_s[k] = (k + 1) * hop_length / sr``: the moment the frame can first exist in a live stream.
Every quantity uses only the current and earlier frames, so the streaming class
:class:`StreamingFeatures` and the whole-file :func:`extract_features` run the same code and agree
whatever the block size.

Per frame (``dim = n_mfcc + n_mfcc + n_chroma + 1`` columns, in this order):

- MFCC: DCT-II (orthonormal) of the log mel power, dB with an absolute floor (no per-file
  reference, which would not be causal).
- MFCC delta: slope of a least-squares line through the last ``delta_width`` MFCC frames.
- Chroma: librosa's chroma filterbank on the power spectrum, each frame scaled to max 1.
- Onset strength: spectral flux, the mean over mel bands of the positive rise of the log mel power
  against the frame ``onset_lag`` frames earlier.

The filterbanks are librosa's (:func:`librosa.filters.mel`, :func:`librosa.filters.chroma`) and the
DCT is SciPy's; only the causal framing is our own.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from mdot_live.core.errors import AudioError, ConfigError, DataError

__all__ = [
    "FeatureConfig",
    "mfcc_basis",
    "StreamingFeatures",
    "beat_features",
    "extract_features",
    "load_audio",
]


@dataclass(frozen=True)
class FeatureConfig:
    """Sizes and rates of the music features; stored in every checkpoint.

    Parameters
    ----------
    sr : int
        Internal sample rate in Hz; all audio is resampled to it.
    hop_length : int
        Samples between frames (480 at 24 kHz = 50 fps, twice the 25 fps dance rate).
    n_fft : int
        Analysis window length in samples (Hann window ending at the frame time).
    n_mels : int
        Mel bands behind the MFCC and the onset strength.
    n_mfcc : int
        MFCC coefficients (and as many delta coefficients).
    n_chroma : int
        Chroma bins.
    delta_width : int
        Frames in the causal regression window of the delta (>= 2).
    onset_lag : int
        Frames back that the spectral flux compares against (>= 1).
    fmin_hz, fmax_hz : float
        Mel filterbank range.
    log_floor_db : float
        Floor of the log mel power, in dB of the raw power (a fixed, not per-file, reference).
    """

    sr: int = 24000
    hop_length: int = 480
    n_fft: int = 2048
    n_mels: int = 80
    n_mfcc: int = 20
    n_chroma: int = 12
    delta_width: int = 5
    onset_lag: int = 2
    fmin_hz: float = 27.5
    fmax_hz: float = 11000.0
    log_floor_db: float = -45.0

    def __post_init__(self) -> None:
        if self.sr <= 0 or self.hop_length <= 0 or self.n_fft < self.hop_length:
            raise ConfigError(f"bad feature config: sr={self.sr}, hop={self.hop_length}, n_fft={self.n_fft} "
                              "(sr and hop_length must be positive, n_fft at least hop_length)")
        if self.delta_width < 2 or self.onset_lag < 1:
            raise ConfigError(f"delta_width must be >= 2 and onset_lag >= 1, got delta_width={self.delta_width}, "
                              f"onset_lag={self.onset_lag}")
        if self.n_mfcc > self.n_mels:
            raise ConfigError(f"n_mfcc={self.n_mfcc} exceeds n_mels={self.n_mels}")

    @property
    def dim(self) -> int:
        """Columns per feature frame (MFCC + delta + chroma + onset)."""
        return 2 * self.n_mfcc + self.n_chroma + 1

    @property
    def fps(self) -> float:
        """Feature frames per second."""
        return self.sr / self.hop_length

    @property
    def onset_column(self) -> int:
        """Index of the onset-strength column."""
        return self.dim - 1

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "FeatureConfig":
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`~mdot_live.core.errors.ConfigError` naming them."""
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ConfigError(f"unknown feature config keys: {sorted(unknown)}")
        return cls(**data)


# ---------------------------------------------------------------------------------------------
# Audio input


def load_audio(
    path: str | Path, *, sr: int, offset_s: float = 0.0, duration_s: float | None = None
) -> np.ndarray:
    """Decode an audio file to mono float32 at ``sr`` Hz.

    Parameters
    ----------
    path : str or Path
        Any format libsndfile reads (wav, flac, ogg, mp3).
    sr : int
        Target sample rate in Hz.
    offset_s, duration_s : float
        Optional excerpt, in seconds.

    Returns
    -------
    y : np.ndarray, shape (n_samples,), float32

    Raises
    ------
    AudioError
        The file is missing, cannot be decoded, or holds no samples.
    """
    import librosa

    path = Path(path)
    if not path.is_file():
        raise AudioError(f"audio file not found: {path}")
    if path.stat().st_size == 0:
        raise AudioError(f"audio file {path} is empty (0 bytes)")
    try:
        with warnings.catch_warnings():  # librosa warns when it falls back to audioread
            warnings.simplefilter("ignore", UserWarning)
            warnings.simplefilter("ignore", FutureWarning)
            y, _ = librosa.load(str(path), sr=sr, mono=True, offset=offset_s, duration=duration_s)
    except Exception as exc:  # decoders raise many unrelated types; name the file in one
        reason = " ".join(str(exc).split()) or "no decoder reads it (not audio, or a format this build lacks)"
        raise AudioError(f"cannot decode audio file {path}: {reason} ({type(exc).__name__})") from exc
    if y.size == 0:
        raise AudioError(f"audio file {path} holds no samples")
    if not np.all(np.isfinite(y)):
        raise AudioError(f"audio file {path} holds NaN or infinite samples")
    return np.ascontiguousarray(y, dtype=np.float32)


def _resample(y: np.ndarray, *, sr: int, target_sr: int) -> np.ndarray:
    import librosa

    y = np.asarray(y, dtype=np.float32)
    if y.ndim != 1:
        raise AudioError(f"expected mono audio of shape (n,), got {y.shape}")
    if sr == target_sr:
        return y
    return librosa.resample(y, orig_sr=sr, target_sr=target_sr).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# The frame-wise analysis shared by both paths


def mfcc_basis(config: FeatureConfig) -> np.ndarray:
    """The MFCC's DCT-II basis (orthonormal), shape ``(n_mfcc, n_mels)``.

    ``mfcc = log_mel_db @ basis.T``; ``mfcc @ basis`` is the cepstrally smoothed log mel spectrum
    (dB) the frames carry, which the beat networks read (:func:`mdot_live.beats.activation.beat_net_inputs`).
    The one place the frames' mel-to-cepstrum map is defined.
    """
    import scipy.fft

    return scipy.fft.dct(np.eye(config.n_mels), type=2, norm="ortho", axis=0)[: config.n_mfcc]


class _FrameAnalyser:
    """Precomputed window, filterbanks and DCT; turns windowed frames into feature rows."""

    def __init__(self, config: FeatureConfig) -> None:
        import librosa
        import scipy.fft
        import scipy.signal

        c = config
        self.config = c
        self.window = scipy.signal.get_window("hann", c.n_fft, fftbins=True).astype(np.float64)
        mel = librosa.filters.mel(sr=c.sr, n_fft=c.n_fft, n_mels=c.n_mels, fmin=c.fmin_hz, fmax=c.fmax_hz)
        self.mel_t = np.ascontiguousarray(mel.T, dtype=np.float64)  # (n_bins, n_mels)
        chroma = librosa.filters.chroma(sr=c.sr, n_fft=c.n_fft, n_chroma=c.n_chroma)
        self.chroma_t = np.ascontiguousarray(chroma.T, dtype=np.float64)  # (n_bins, n_chroma)
        self.dct_t = np.ascontiguousarray(mfcc_basis(c).T)  # (n_mels, n_mfcc)
        x = np.arange(c.delta_width, dtype=np.float64)
        x -= x.mean()
        self.delta_w = x / np.sum(x**2)  # oldest .. newest frame
        self.amin = 10.0 ** (c.log_floor_db / 10.0)

    def spectra(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(n, n_fft) raw frames -> log mel dB (n, n_mels), MFCC (n, n_mfcc), chroma (n, n_chroma)."""
        spec = np.fft.rfft(windows * self.window, axis=1)
        power = spec.real**2 + spec.imag**2
        log_mel = 10.0 * np.log10(np.maximum(power @ self.mel_t, self.amin))
        mfcc = log_mel @ self.dct_t
        chroma = power @ self.chroma_t
        peak = chroma.max(axis=1, keepdims=True)
        chroma = np.where(peak > self.amin, chroma / np.maximum(peak, self.amin), 0.0)
        return log_mel, mfcc, chroma


class StreamingFeatures:
    """Causal feature extractor fed with audio blocks of any size.

    Parameters
    ----------
    config : FeatureConfig
        Blocks passed to :meth:`push` must be mono at ``config.sr``.

    Examples
    --------
    >>> sf = StreamingFeatures(FeatureConfig())
    >>> frames = sf.push(np.zeros(4800, dtype=np.float32))
    >>> frames.shape
    (10, 53)
    """

    def __init__(self, config: FeatureConfig | None = None) -> None:
        self.config = config or FeatureConfig()
        c = self.config
        self._an = _FrameAnalyser(c)
        self._buf = np.zeros(c.n_fft, dtype=np.float64)  # the last n_fft samples (silence before t=0)
        self._pending = np.zeros(0, dtype=np.float64)  # samples not yet part of a complete hop
        self.n_frames = 0
        silent_log_mel, silent_mfcc, _ = self._an.spectra(np.zeros((1, c.n_fft)))
        self._mfcc_hist = np.repeat(silent_mfcc, c.delta_width - 1, axis=0)  # (delta_width-1, n_mfcc)
        self._mel_hist = np.repeat(silent_log_mel, c.onset_lag, axis=0)  # (onset_lag, n_mels)

    @property
    def time_s(self) -> float:
        """Stream time of the latest emitted frame (0 before the first)."""
        return self.n_frames * self.config.hop_length / self.config.sr

    def push(self, block: np.ndarray) -> np.ndarray:
        """Add audio; return the feature frames completed by it.

        Parameters
        ----------
        block : np.ndarray, shape (n_samples,)
            Mono audio at ``config.sr``; any length, including 0.

        Returns
        -------
        frames : np.ndarray, shape (n_new_frames, dim), float32
        """
        c = self.config
        block = np.asarray(block, dtype=np.float64).reshape(-1)
        data = np.concatenate([self._pending, block]) if self._pending.size else block
        n_new = data.size // c.hop_length
        if n_new == 0:
            self._pending = data.copy()
            return np.zeros((0, c.dim), dtype=np.float32)
        used = n_new * c.hop_length
        self._pending = data[used:].copy()
        # All windows ending at the n_new new hop boundaries.
        stream = np.concatenate([self._buf, data[:used]])
        starts = c.hop_length * np.arange(1, n_new + 1)  # window j ends at stream index n_fft + j*hop
        windows = np.lib.stride_tricks.sliding_window_view(stream, c.n_fft)[starts]
        self._buf = stream[-c.n_fft :].copy()
        log_mel, mfcc, chroma = self._an.spectra(windows)

        mfcc_all = np.concatenate([self._mfcc_hist, mfcc])
        delta = np.lib.stride_tricks.sliding_window_view(mfcc_all, c.delta_width, axis=0) @ self._an.delta_w
        self._mfcc_hist = mfcc_all[-(c.delta_width - 1) :]

        mel_all = np.concatenate([self._mel_hist, log_mel])
        rise = mel_all[c.onset_lag :] - mel_all[: -c.onset_lag]
        onset = np.maximum(rise, 0.0).mean(axis=1, keepdims=True)
        self._mel_hist = mel_all[-c.onset_lag :]

        self.n_frames += n_new
        return np.concatenate([mfcc, delta, chroma, onset], axis=1).astype(np.float32)


def extract_features(*, y: np.ndarray, sr: int, config: FeatureConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Features of a whole signal, exactly as :class:`StreamingFeatures` would stream them.

    Parameters
    ----------
    y : np.ndarray, shape (n_samples,)
        Mono audio.
    sr : int
        Sample rate of ``y`` in Hz (resampled to ``config.sr`` when different).
    config : FeatureConfig, optional

    Returns
    -------
    frames : np.ndarray, shape (n_frames, dim), float32
        ``n_frames = len(y_resampled) // hop_length``.
    times_s : np.ndarray, shape (n_frames,)
        Time of each frame: the end of its analysis window, in seconds.
    """
    config = config or FeatureConfig()
    y = _resample(y, sr=sr, target_sr=config.sr)
    frames = StreamingFeatures(config).push(y)
    return frames, frame_times_s(len(frames), config=config)


def frame_times_s(n_frames: int, *, config: FeatureConfig) -> np.ndarray:
    """Time stamp of frames ``0 .. n_frames-1``: ``(k + 1) * hop_length / sr`` seconds."""
    return (np.arange(n_frames) + 1) * (config.hop_length / config.sr)


# ---------------------------------------------------------------------------------------------
# Per-beat segments


def beat_features(
    frames: np.ndarray, *, feature_fps: float, beat_times_s: np.ndarray, frames_per_beat: int = 10
) -> np.ndarray:
    """Features of each inter-beat interval, resampled to ``frames_per_beat`` rows.

    Frame ``k`` (time stamp ``(k + 1) / feature_fps``) is held from its time stamp until the next
    frame's. Interval ``[b_i, b_{i+1})`` is cut into ``frames_per_beat`` equal parts and each row
    is the time average of that held signal over its part, so only frames stamped before
    ``b_{i+1}`` contribute (causal), and short or long intervals are handled alike.

    Parameters
    ----------
    frames : np.ndarray, shape (n_frames, dim)
    feature_fps : float
        Frame rate of ``frames`` in Hz.
    beat_times_s : np.ndarray, shape (n_beats,)
        Increasing beat times in seconds.
    frames_per_beat : int

    Returns
    -------
    segments : np.ndarray, shape (n_beats - 1, frames_per_beat, dim), float32
    """
    frames = np.asarray(frames, dtype=np.float64)
    beats = np.asarray(beat_times_s, dtype=np.float64).reshape(-1)
    if frames.ndim != 2 or len(frames) == 0:
        raise DataError(f"frames must be a non-empty (n_frames, dim) array, got {frames.shape}")
    if beats.size >= 2 and np.any(np.diff(beats) <= 0):
        bad = int(np.flatnonzero(np.diff(beats) <= 0)[0])
        raise DataError(f"beat_times_s must be strictly increasing (beat {bad + 1} at {beats[bad + 1]:g} s "
                        f"follows {beats[bad]:g} s)")
    if beats.size < 2:
        return np.zeros((0, frames_per_beat, frames.shape[1]), dtype=np.float32)
    # Knots of the held signal: value frames[k] on [t_k, t_{k+1}); frames[0] before t_0, last after.
    t = (np.arange(len(frames)) + 1) / feature_fps
    cum = np.concatenate([np.zeros((1, frames.shape[1])), np.cumsum(frames[:-1] * np.diff(t)[:, None], axis=0)])

    def integral(x: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(t, x, side="right") - 1, 0, len(t) - 1)
        before = x < t[0]
        val = cum[k] + frames[k] * (x - t[k])[:, None]
        val[before] = frames[0] * (x[before] - t[0])[:, None]
        return val

    frac = np.arange(frames_per_beat + 1) / frames_per_beat
    edges = beats[:-1, None] + (beats[1:] - beats[:-1])[:, None] * frac  # (N-1, fpb+1)
    integ = integral(edges.reshape(-1)).reshape(len(beats) - 1, frames_per_beat + 1, -1)
    width = np.diff(edges, axis=1)[..., None]
    return (np.diff(integ, axis=1) / width).astype(np.float32)
