"""CPU cost of the causal streaming features against librosa's offline features, same audio, same run.

Prints CPU milliseconds per second of audio for: our streaming front end at several block sizes,
our whole-file path, and librosa's offline MFCC + delta + chroma_stft + onset_strength (centred,
non-causal) at the same sample rate, hop and FFT size; and the ratios.

Usage::

    python benchmarks/features.py [--seconds 60] [--file AUDIO]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mdot_live.audio.features import FeatureConfig, StreamingFeatures, extract_features, load_audio  # noqa: E402
from mdot_live.audio.synth import synth_music  # noqa: E402


def cpu_ms(fn, repeats: int = 3) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return 1000.0 * best


def librosa_offline(y: np.ndarray, c: FeatureConfig) -> np.ndarray:
    import librosa

    mel = librosa.feature.melspectrogram(y=y, sr=c.sr, n_fft=c.n_fft, hop_length=c.hop_length, n_mels=c.n_mels,
                                         fmin=c.fmin_hz, fmax=c.fmax_hz)
    mfcc = librosa.feature.mfcc(S=librosa.power_to_db(mel), n_mfcc=c.n_mfcc)
    delta = librosa.feature.delta(mfcc)
    chroma = librosa.feature.chroma_stft(y=y, sr=c.sr, n_fft=c.n_fft, hop_length=c.hop_length)
    onset = librosa.onset.onset_strength(y=y, sr=c.sr, n_fft=c.n_fft, hop_length=c.hop_length, n_mels=c.n_mels)
    n = min(mfcc.shape[1], chroma.shape[1], onset.shape[0])
    return np.concatenate([mfcc[:, :n], delta[:, :n], chroma[:, :n], onset[None, :n]]).T


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--file", type=Path, default=None, help="audio file (default: synthesised music)")
    args = parser.parse_args(argv)
    c = FeatureConfig()
    if args.file is not None:
        y = load_audio(args.file, sr=c.sr, duration_s=args.seconds)
    else:
        y = synth_music(bpm=120.0, duration_s=args.seconds, sr=c.sr).y
    dur = len(y) / c.sr

    def stream(block: int):
        s = StreamingFeatures(c)
        for i in range(0, len(y), block):
            s.push(y[i : i + block])

    base = cpu_ms(lambda: librosa_offline(y, c)) / dur
    print(f"{dur:.0f} s of audio at {c.sr} Hz, hop {c.hop_length}, n_fft {c.n_fft}")
    print(f"{'path':36s} {'cpu_ms/s':>9s} {'ratio vs librosa':>17s}")
    print(f"{'librosa offline (non-causal)':36s} {base:9.2f} {1.0:17.2f}")
    whole = cpu_ms(lambda: extract_features(y=y, sr=c.sr, config=c)) / dur
    print(f"{'ours whole-file':36s} {whole:9.2f} {whole / base:17.2f}")
    for block in (64, 256, 480, 1024, 4096):
        ms = cpu_ms(lambda block=block: stream(block)) / dur
        print(f"{'ours streaming, block ' + str(block):36s} {ms:9.2f} {ms / base:17.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
