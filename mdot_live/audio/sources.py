"""Audio block sources for the live path: microphone, file, or an array (the demo music).

Every source yields mono float32 blocks of ``block_frames`` samples at the internal sample rate
``sr`` (the feature rate's, 24 kHz) and counts what it lost. Stream time is the number of
samples delivered divided by ``sr``; a real-time source also records ``start_wall_s``, the
``time.perf_counter()`` reading at stream time 0, so the control loop can share its clock.

- :class:`MicSource`: a sounddevice ``InputStream`` at the device's own rate. Its callback only
  copies the block into a preallocated ring and posts the slot number on a bounded queue (a full
  queue is a counted dropped block; PortAudio's input-overflow flag is a counted overflow).
  Downmixing and resampling (soxr, streaming) run on the consumer's thread.
- :class:`ArraySource`: a signal already in memory, paced in real time or, with ``fast=True``,
  delivered as fast as the consumer takes it (the same blocks either way). When paced it can play
  the music out loud on the default output device.
- :func:`file_source`: :class:`ArraySource` over a decoded file (wav, flac, mp3, ...).

sounddevice (PortAudio) is imported only when a device is used.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from mdot_live.core.errors import AudioError, ConfigError

__all__ = [
    "ArraySource",
    "AudioSource",
    "MicSource",
    "SourceStats",
    "file_source",
    "import_sounddevice",
    "output_device_available",
]

DEFAULT_BLOCK_FRAMES = 480  # 20 ms at 24 kHz: one feature hop


def import_sounddevice():
    """The sounddevice module; :class:`AudioError` when PortAudio is not installed."""
    try:
        import sounddevice
    except (OSError, ImportError) as exc:  # OSError: sounddevice is there, libportaudio is not
        raise AudioError(
            f"cannot use audio devices: PortAudio is missing ({exc}); install it with "
            "`sudo apt-get install libportaudio2`"
        ) from exc
    return sounddevice


def output_device_available() -> bool:
    """Whether a default output device exists (False when PortAudio itself is missing)."""
    try:
        sd = import_sounddevice()
    except AudioError:
        return False
    try:
        sd.query_devices(kind="output")
    except (ValueError, sd.PortAudioError):
        return False
    return True


@dataclass
class SourceStats:
    """Counters of one source: blocks delivered, blocks lost on a full queue, device overflows."""

    blocks: int = 0
    dropped_blocks: int = 0
    overflows: int = 0


class AudioSource:
    """Common interface: ``with source: for block in source.blocks(): ...``.

    Attributes
    ----------
    sr : int
        Sample rate of the blocks, Hz.
    block_frames : int
        Samples per block.
    realtime : bool
        Whether blocks arrive at the pace of the music.
    start_wall_s : float or None
        ``time.perf_counter()`` at stream time 0 (set when the stream starts).
    duration_s : float or None
        Length of the stream when known (files and arrays).
    stats : SourceStats
    name : str
        What the source reads, for messages.
    """

    sr: int
    block_frames: int
    realtime: bool
    duration_s: float | None = None
    name: str = "audio"

    def __init__(self) -> None:
        self.stats = SourceStats()
        self.start_wall_s: float | None = None
        self._stop = threading.Event()

    def open(self) -> "AudioSource":
        return self

    def close(self) -> None:
        self._stop.set()

    def stop(self) -> None:
        """Ask :meth:`blocks` to end after the current block (thread-safe)."""
        self._stop.set()

    def blocks(self) -> Iterator[np.ndarray]:  # pragma: no cover - interface
        raise NotImplementedError

    def __enter__(self) -> "AudioSource":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


class ArraySource(AudioSource):
    """Blocks cut from a mono signal already at ``sr``.

    Paced (the default), a producer thread releases block ``k`` when its last sample is due,
    ``start_wall_s + (k + 1) * block_frames / sr``, onto a bounded queue, exactly as a device
    would: a consumer that falls behind by more than ``queue_blocks`` blocks loses blocks, and
    they are counted. With ``fast=True`` the blocks are handed over as fast as they are taken.
    Both give the same blocks.

    Parameters
    ----------
    y : np.ndarray, shape (n_samples,)
        Mono audio at ``sr``.
    sr : int
        Its sample rate, Hz.
    block_frames : int
        Samples per block (the last block is zero-padded to full length).
    fast : bool
        No pacing, no queue, no playback.
    play : bool or None
        Play the music on the default output device while pacing: None plays when one exists,
        True requires one (:class:`AudioError` otherwise), False never plays. Ignored when fast.
    queue_blocks : int
        Blocks the paced queue holds before dropping.
    name : str
        What the signal is, for messages.
    """

    def __init__(self, y: np.ndarray, *, sr: int, block_frames: int = DEFAULT_BLOCK_FRAMES, fast: bool = False,
                 play: bool | None = None, queue_blocks: int = 64, name: str = "array") -> None:
        super().__init__()
        y = np.asarray(y, dtype=np.float32)
        if y.ndim != 1:
            raise AudioError(f"{name}: expected mono audio of shape (n,), got {y.shape}")
        if block_frames <= 0:
            raise ConfigError(f"{name}: block_frames must be positive, got {block_frames}")
        self.y = y
        self.sr = int(sr)
        self.block_frames = int(block_frames)
        self.realtime = not fast
        self.play = False if fast else play
        self.queue_blocks = int(queue_blocks)
        self.duration_s = len(y) / self.sr
        self.name = name
        self._player = None

    def open(self) -> "ArraySource":
        if self.play is not False:
            if output_device_available():
                self._player = import_sounddevice()
            elif self.play:
                raise AudioError(f"{self.name}: no audio output device to play the music on")
        return self

    def close(self) -> None:
        super().close()
        if self._player is not None:
            self._player.stop()
            self._player = None

    @property
    def n_blocks(self) -> int:
        return -(-len(self.y) // self.block_frames)

    def _block(self, k: int) -> np.ndarray:
        n = self.block_frames
        block = self.y[k * n:(k + 1) * n]
        if len(block) < n:
            block = np.concatenate([block, np.zeros(n - len(block), dtype=np.float32)])
        return block

    def blocks(self) -> Iterator[np.ndarray]:
        if not self.realtime:
            self.start_wall_s = time.perf_counter()
            for k in range(self.n_blocks):
                if self._stop.is_set():
                    return
                self.stats.blocks += 1
                yield self._block(k)
            return
        slots: queue.Queue = queue.Queue(maxsize=self.queue_blocks)
        if self._player is not None:
            self._player.play(self.y, self.sr)
        self.start_wall_s = time.perf_counter()
        producer = threading.Thread(target=self._produce, args=(slots,), name="mdot-audio-file", daemon=True)
        producer.start()
        try:
            while True:
                try:
                    k = slots.get(timeout=0.1)
                except queue.Empty:
                    if self._stop.is_set():
                        return
                    continue
                if k is None:
                    return
                self.stats.blocks += 1
                yield self._block(k)
        finally:
            self._stop.set()
            producer.join(timeout=1.0)

    def _produce(self, slots: queue.Queue) -> None:
        """Producer thread: post block numbers on their due time; count the ones a full queue drops."""
        for k in range(self.n_blocks):
            due = self.start_wall_s + (k + 1) * self.block_frames / self.sr
            left = due - time.perf_counter()
            if left > 0 and self._stop.wait(left):
                return
            try:
                slots.put_nowait(k)
            except queue.Full:
                self.stats.dropped_blocks += 1
        while not self._stop.is_set():  # the end marker must not be dropped
            try:
                slots.put(None, timeout=0.1)
                return
            except queue.Full:
                continue


def file_source(path: str | Path, *, sr: int, block_frames: int = DEFAULT_BLOCK_FRAMES, fast: bool = False,
                play: bool | None = None) -> ArraySource:
    """An :class:`ArraySource` over an audio file decoded to mono at ``sr`` (AudioError naming it)."""
    from mdot_live.audio.features import load_audio

    y = load_audio(path, sr=sr)
    return ArraySource(y, sr=sr, block_frames=block_frames, fast=fast, play=play, name=str(path))


class MicSource(AudioSource):
    """A live input device, resampled to ``sr`` and downmixed to mono.

    Parameters
    ----------
    device : int, str or None
        sounddevice device index or name substring; None is the default input.
    sr : int
        Output sample rate, Hz.
    block_frames : int
        Samples per output block.
    queue_blocks : int
        Device blocks the ring holds before the callback starts dropping (counted).
    device_block_s : float
        Duration of a device block, seconds.

    Raises
    ------
    AudioError
        PortAudio missing, no such input device, or the device cannot be opened (busy).
    """

    realtime = True

    def __init__(self, device: int | str | None = None, *, sr: int, block_frames: int = DEFAULT_BLOCK_FRAMES,
                 queue_blocks: int = 64, device_block_s: float = 0.01) -> None:
        super().__init__()
        if queue_blocks < 3:
            raise ConfigError(f"queue_blocks must be >= 3, got {queue_blocks}")
        self.device = device
        self.sr = int(sr)
        self.block_frames = int(block_frames)
        self.queue_blocks = int(queue_blocks)
        self.device_block_s = float(device_block_s)
        self.name = f"input device {device!r}" if device is not None else "default input device"
        self._stream = None

    def open(self) -> "MicSource":
        sd = import_sounddevice()
        try:
            info = sd.query_devices(self.device, kind="input")
        except (ValueError, sd.PortAudioError) as exc:
            which = "no default audio input device" if self.device is None else f"no audio input device {self.device!r}"
            raise AudioError(f"{which}: {exc} (see `mdot devices`)") from exc
        self.name = f"input device {info['index'] if 'index' in info else self.device!r} ({info['name']})"
        channels = min(int(info["max_input_channels"]), 2)
        if channels < 1:
            raise AudioError(f"{self.name} has no input channels (see `mdot devices`)")
        self.device_sr = int(round(float(info["default_samplerate"])))
        dev_block = max(1, int(round(self.device_block_s * self.device_sr)))
        # Ring of preallocated slots; the queue holds at most queue_blocks - 2 slot numbers, so a
        # slot being read by the consumer is never the one the callback overwrites.
        self._ring = np.zeros((self.queue_blocks, dev_block, channels), dtype=np.float32)
        self._slots: queue.Queue[int] = queue.Queue(maxsize=self.queue_blocks - 2)
        self._write = 0
        try:
            self._stream = sd.InputStream(device=self.device, samplerate=self.device_sr, channels=channels,
                                          dtype="float32", blocksize=dev_block, callback=self._callback)
        except (ValueError, sd.PortAudioError) as exc:
            raise AudioError(f"cannot open {self.name} at {self.device_sr} Hz (busy or unsupported?): {exc}") from exc
        return self

    def _callback(self, indata, frames, time_info, status) -> None:
        """PortAudio thread: count flags, copy into the next ring slot, post its number."""
        if status and status.input_overflow:
            self.stats.overflows += 1
        slot = self._write % self.queue_blocks
        # Never a slot still queued or being read: at most queue_blocks - 2 are queued, one is read.
        self._ring[slot, :frames] = indata[: self._ring.shape[1]]
        try:
            self._slots.put_nowait(slot)
        except queue.Full:
            self.stats.dropped_blocks += 1
            return
        self._write += 1

    def blocks(self) -> Iterator[np.ndarray]:
        import soxr

        if self._stream is None:
            raise AudioError(f"{self.name}: open() the source before reading blocks")
        resampler = soxr.ResampleStream(self.device_sr, self.sr, 1, dtype="float32")
        pending = np.zeros(0, dtype=np.float32)
        n = self.block_frames
        try:
            self._stream.start()
        except Exception as exc:  # PortAudioError: device vanished or taken since open()
            raise AudioError(f"cannot start {self.name}: {exc}") from exc
        self.start_wall_s = time.perf_counter()
        while not self._stop.is_set():
            try:
                slot = self._slots.get(timeout=0.1)
            except queue.Empty:
                continue
            mono = self._ring[slot].mean(axis=1)  # copy out at once: the slot is reused later
            out = resampler.resample_chunk(mono)
            pending = np.concatenate([pending, out]) if pending.size else out
            while len(pending) >= n:
                block, pending = pending[:n], pending[n:]
                self.stats.blocks += 1
                yield np.ascontiguousarray(block, dtype=np.float32)

    def close(self) -> None:
        super().close()
        if self._stream is not None:
            try:
                self._stream.stop()
                self._stream.close()
            finally:
                self._stream = None
