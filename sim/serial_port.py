"""Ways in to the virtual bus without a device.

- :class:`VirtualSerial` / :class:`VirtualPortHandler`: an in-process pyserial-like object and a
  dynamixel-sdk ``PortHandler`` that uses it, so the SDK talks to the bus directly.
- :class:`PtyBusServer`: the bus on a pseudo-terminal, so any Dynamixel software can connect.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty



from dynamixel_sdk import PortHandler as _SdkPortHandler

from sim.virtual_bus import VirtualBus


class SerialLost(OSError):
    """The in-process port was unplugged (as pyserial raises SerialException on a lost device)."""


class VirtualSerial:
    """The part of ``serial.Serial`` that dynamixel-sdk's PortHandler uses, backed by a bus."""

    def __init__(self, bus: VirtualBus, port: str = "virtual", baudrate: int = 1_000_000,
                 clock=time.monotonic):
        self.bus = bus
        self.port = port
        self.baudrate = baudrate
        self.timeout = 0
        self.is_open = True
        self.clock = clock
        self._rx: list[tuple[float, bytes]] = []
        self._ready = bytearray()
        self.unplugged = False
        self.injected = bytearray()   # bytes to prepend to the next reply stream (fuzzing)
        self._lock = threading.Lock()

    def _check(self) -> None:
        if self.unplugged:
            raise SerialLost(f"{self.port}: device disconnected")

    def _collect(self) -> None:
        now = self.clock()
        keep = []
        for t, b in self._rx:
            if t <= now:
                self._ready.extend(b)
            else:
                keep.append((t, b))
        self._rx = keep

    def write(self, data) -> int:
        self._check()
        data = bytes(data)
        replies = self.bus.handle(data, self.clock())
        with self._lock:
            if self.injected:
                self._ready.extend(self.injected)
                self.injected.clear()
            self._rx.extend(replies)
        return len(data)

    def read(self, size: int = 1) -> bytes:
        self._check()
        with self._lock:
            self._collect()
            out = bytes(self._ready[:size])
            del self._ready[:size]
        return out

    @property
    def in_waiting(self) -> int:
        with self._lock:
            self._collect()
            return len(self._ready)

    def reset_input_buffer(self) -> None:
        with self._lock:
            self._collect()
            self._ready.clear()

    def reset_output_buffer(self) -> None:
        pass

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.is_open = False


class VirtualPortHandler(_SdkPortHandler):
    """dynamixel-sdk's ``PortHandler`` on an in-process :class:`VirtualSerial`.

    Only the transport differs: ``setupPort`` builds the virtual serial object instead of opening
    a device, and the packet timeout drops the 16 ms USB latency timer that an in-process port
    does not have. Everything else (packet timing rules, reads, writes) is the SDK's own.
    """

    latency_ms = 1.0

    def __init__(self, bus: VirtualBus, port_name: str = "virtual"):
        super().__init__(port_name)
        self.bus = bus

    def setupPort(self, cflag_baud):  # noqa: N802 (the SDK's name)
        if self.is_open:
            self.closePort()
        self.ser = VirtualSerial(self.bus, self.port_name, self.baudrate)
        self.is_open = True
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def setPacketTimeout(self, packet_length):  # noqa: N802
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (self.tx_time_per_byte * packet_length) + self.latency_ms * 2.0 + 2.0


class PtyBusServer:
    """Serve a :class:`VirtualBus` on a pseudo-terminal; ``path`` is the device to open.

    A thread reads instruction bytes from the pty master, lets the bus answer, and writes each
    status packet when it is due. ``on_idle(now_s)`` (optional) is called every loop, e.g. to
    step a simulator in real time.
    """

    def __init__(self, bus: VirtualBus, *, on_idle=None, poll_s: float = 0.0005):
        self.bus = bus
        self.on_idle = on_idle
        self.poll_s = poll_s
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pty-bus", daemon=True)
        self.errors = 0

    def start(self) -> "PtyBusServer":
        self._thread.start()
        return self

    def _run(self) -> None:
        pending: list[tuple[float, bytes]] = []
        while not self._stop.is_set():
            timeout = self.poll_s
            if pending:
                timeout = max(0.0, min(timeout, min(t for t, _ in pending) - time.monotonic()))
            try:
                r, _, _ = select.select([self.master], [], [], timeout)
                now = time.monotonic()
                if r:
                    data = os.read(self.master, 4096)
                    pending.extend(self.bus.handle(data, now))
                due = [p for p in pending if p[0] <= now]
                if due:
                    pending = [p for p in pending if p[0] > now]
                    for _, pkt in sorted(due, key=lambda p: p[0]):
                        os.write(self.master, pkt)
                if self.on_idle is not None:
                    self.on_idle(now)
            except OSError:
                self.errors += 1
                if self._stop.wait(0.01):
                    break

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> "PtyBusServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
