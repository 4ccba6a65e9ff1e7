"""Audio block sources: arrays and files (fast and paced), and the microphone over a fake PortAudio."""

from __future__ import annotations

import sys
import threading
import time
import types

import numpy as np
import pytest
import soundfile as sf

from mdot_live.audio import sources as audio_in
from mdot_live.audio.sources import ArraySource, MicSource, file_source
from mdot_live.core.errors import AudioError

SR = 24000


def collect(source) -> np.ndarray:
    with source:
        return np.concatenate(list(source.blocks()))


@pytest.mark.parametrize("block_frames", [480, 1000])
def test_fast_array_source_gives_the_signal_in_padded_blocks(rng, block_frames):
    y = rng.standard_normal(SR // 2 + 123).astype(np.float32)
    src = ArraySource(y, sr=SR, block_frames=block_frames, fast=True)
    out = collect(src)
    assert len(out) % block_frames == 0 and len(out) - len(y) < block_frames
    np.testing.assert_array_equal(out[: len(y)], y)
    assert not out[len(y):].any()
    assert src.stats.blocks == len(out) // block_frames and src.stats.dropped_blocks == 0


def test_paced_source_gives_the_same_blocks_at_the_pace_of_the_music(rng):
    y = rng.standard_normal(int(0.3 * SR)).astype(np.float32)
    fast = collect(ArraySource(y, sr=SR, fast=True))
    paced_src = ArraySource(y, sr=SR, play=False)
    t0 = time.perf_counter()
    paced = collect(paced_src)
    elapsed = time.perf_counter() - t0
    np.testing.assert_array_equal(paced, fast)
    assert elapsed >= 0.3 - 0.02  # the last block is not released before its last sample is due
    assert paced_src.stats.dropped_blocks == 0


def test_a_consumer_that_falls_behind_loses_counted_blocks(rng):
    y = rng.standard_normal(int(0.4 * SR)).astype(np.float32)  # 20 blocks of 20 ms
    src = ArraySource(y, sr=SR, play=False, queue_blocks=2)
    with src:
        it = src.blocks()
        next(it)
        deadline = time.monotonic() + 5.0
        while src.stats.dropped_blocks == 0 and time.monotonic() < deadline:
            threading.Event().wait(0.01)  # poll the counter while not consuming
        rest = list(it)
    assert src.stats.dropped_blocks > 0
    assert src.stats.blocks == 1 + len(rest) == src.n_blocks - src.stats.dropped_blocks


def test_stop_ends_a_paced_stream_promptly(rng):
    y = np.zeros(10 * SR, dtype=np.float32)
    src = ArraySource(y, sr=SR, play=False)
    with src:
        it = src.blocks()
        next(it)
        src.stop()
        t0 = time.perf_counter()
        list(it)
    assert time.perf_counter() - t0 < 1.0


@pytest.mark.parametrize("file_sr,channels,ext", [(44100, 2, "wav"), (8000, 1, "flac"), (96000, 2, "wav"),
                                                   (22050, 1, "mp3")])
def test_files_of_any_rate_and_layout_come_out_mono_at_the_internal_rate(tmp_path, file_sr, channels, ext):
    duration_s = 0.5
    t = np.arange(int(duration_s * file_sr)) / file_sr
    tone = 0.5 * np.sin(2 * np.pi * 440.0 * t)
    data = np.stack([tone] * channels, axis=1) if channels > 1 else tone
    path = tmp_path / f"tone.{ext}"
    sf.write(path, data, file_sr)
    src = file_source(path, sr=SR, fast=True)
    assert src.sr == SR and src.y.ndim == 1
    assert src.duration_s == pytest.approx(duration_s, abs=0.06)  # mp3 adds encoder padding
    out = collect(src)
    spectrum = np.abs(np.fft.rfft(out[: int(0.4 * SR)]))
    assert np.fft.rfftfreq(int(0.4 * SR), 1 / SR)[spectrum.argmax()] == pytest.approx(440.0, abs=5.0)


def test_unreadable_and_missing_files_name_the_file(tmp_path):
    bad = tmp_path / "broken.wav"
    bad.write_bytes(b"RIFF....not audio at all")
    with pytest.raises(AudioError, match="broken.wav"):
        file_source(bad, sr=SR)
    with pytest.raises(AudioError, match="nothing.flac"):
        file_source(tmp_path / "nothing.flac", sr=SR)


def test_stereo_array_is_refused():
    with pytest.raises(AudioError, match="mono"):
        ArraySource(np.zeros((100, 2), np.float32), sr=SR)


# --------------------------------------------------------------------------- microphone


class FakePortAudioError(Exception):
    pass


class FakeStatus:
    def __init__(self, overflow: bool) -> None:
        self.input_overflow = overflow

    def __bool__(self) -> bool:
        return self.input_overflow


def fake_sounddevice(*, rate_hz=44100.0, channels=2, busy=False, n_callbacks=60, overflow_every=0):
    """A stand-in for the sounddevice module: one input device feeding a 1 kHz tone (left only)."""
    mod = types.SimpleNamespace(PortAudioError=FakePortAudioError)
    devices = [{"name": "Fake Mic", "index": 0, "max_input_channels": channels, "max_output_channels": 0,
                "default_samplerate": rate_hz}]
    mod.done = threading.Event()

    def query_devices(device=None, kind=None):
        if device is None:
            return devices[0] if kind == "input" else devices
        if device in (0, "Fake Mic"):
            return devices[0]
        raise ValueError(f"No input device matching {device!r}")

    class InputStream:
        def __init__(self, *, device, samplerate, channels, dtype, blocksize, callback):
            if busy:
                raise FakePortAudioError("Device unavailable [PaErrorCode -9985]")
            self.rate, self.channels, self.blocksize, self.callback = samplerate, channels, blocksize, callback
            self._thread = None

        def start(self):
            def feed():
                for i in range(n_callbacks):
                    n0 = i * self.blocksize
                    t = (n0 + np.arange(self.blocksize)) / self.rate
                    block = np.zeros((self.blocksize, self.channels), np.float32)
                    block[:, 0] = 0.5 * np.sin(2 * np.pi * 1000.0 * t)
                    overflow = bool(overflow_every) and i % overflow_every == 0
                    self.callback(block, self.blocksize, None, FakeStatus(overflow))
                mod.done.set()

            self._thread = threading.Thread(target=feed, daemon=True)
            self._thread.start()

        def stop(self):
            if self._thread is not None:
                self._thread.join()

        def close(self):
            pass

    mod.query_devices = query_devices
    mod.InputStream = InputStream
    return mod


def read_mic(src: MicSource, n_blocks: int) -> np.ndarray:
    out = []
    with src:
        for block in src.blocks():
            out.append(block)
            if len(out) == n_blocks:
                break
    return np.concatenate(out)


def test_mic_is_resampled_to_the_internal_rate_and_downmixed(monkeypatch):
    monkeypatch.setitem(sys.modules, "sounddevice", fake_sounddevice(rate_hz=44100.0, n_callbacks=60))
    src = MicSource(0, sr=SR, queue_blocks=128)
    y = read_mic(src, n_blocks=20)  # 0.4 s at 24 kHz out of 0.6 s at 44.1 kHz
    assert src.device_sr == 44100 and y.dtype == np.float32
    seg = y[2400:]  # past the resampler's start-up
    spectrum = np.abs(np.fft.rfft(seg))
    assert np.fft.rfftfreq(len(seg), 1 / SR)[spectrum.argmax()] == pytest.approx(1000.0, abs=10.0)
    assert np.max(np.abs(seg)) == pytest.approx(0.25, abs=0.02)  # (0.5 + 0) / 2: mono downmix
    assert src.stats.dropped_blocks == 0


def test_mic_counts_overflows_and_drops_when_the_consumer_is_slow(monkeypatch):
    sd = fake_sounddevice(n_callbacks=40, overflow_every=10)
    monkeypatch.setitem(sys.modules, "sounddevice", sd)
    src = MicSource(0, sr=SR, queue_blocks=8)
    with src:
        it = src.blocks()
        src._stream.start()  # the device runs while nobody reads
        sd.done.wait(5.0)
        src._stream.stop()
    assert src.stats.overflows == 4
    assert src.stats.dropped_blocks == 40 - (8 - 2)


def test_missing_and_busy_devices_give_clear_errors(monkeypatch):
    monkeypatch.setitem(sys.modules, "sounddevice", fake_sounddevice())
    with pytest.raises(AudioError, match="no audio input device 7"):
        MicSource(7, sr=SR).open()
    sd = fake_sounddevice()
    sd.query_devices = lambda device=None, kind=None: (_ for _ in ()).throw(sd.PortAudioError("Error querying device -1"))
    monkeypatch.setitem(sys.modules, "sounddevice", sd)
    with pytest.raises(AudioError, match=r"^no default audio input device: Error querying device -1"):
        MicSource(None, sr=SR).open()  # a machine with no input at all
    monkeypatch.setitem(sys.modules, "sounddevice", fake_sounddevice(busy=True))
    with pytest.raises(AudioError, match=r"cannot open input device 0 \(Fake Mic\).*busy"):
        MicSource(0, sr=SR).open()


def test_missing_portaudio_is_named(monkeypatch):
    monkeypatch.setitem(sys.modules, "sounddevice", None)  # import fails as without the library
    with pytest.raises(AudioError, match="PortAudio"):
        MicSource(None, sr=SR).open()
    assert audio_in.output_device_available() is False
