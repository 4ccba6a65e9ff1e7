"""Dynamixel packets at the byte level, from the servo's side: encode, decode, resynchronise.

Protocol 2.0 (ROBOTIS e-Manual, "DYNAMIXEL Protocol 2.0"): ``FF FF FD 00 ID LEN_L LEN_H INST
PARAMS... CRC_L CRC_H``; ``LEN`` counts INST..CRC; byte stuffing inserts ``FD`` after any
``FF FF FD`` inside INST..PARAMS; CRC-16 with polynomial 0x8005 (not reflected, initial 0) over
everything before the CRC, stuffed. Status packets use INST 0x55 followed by an error byte.

Protocol 1.0 (e-Manual, "DYNAMIXEL Protocol 1.0"): ``FF FF ID LEN INST PARAMS... CHK`` with
``LEN = len(PARAMS) + 2`` and ``CHK = ~(ID + LEN + INST + sum(PARAMS)) & 0xFF``; status packets
carry the error byte where the instruction would be.

The CRC table is derived here from the polynomial (bit by bit) on purpose: the emulator must be
an independent implementation, so that tests of dynamixel-sdk against it can fail.
"""

from __future__ import annotations

from dataclasses import dataclass, field

HEADER_V2 = b"\xff\xff\xfd\x00"
HEADER_V1 = b"\xff\xff"
BROADCAST_ID = 0xFE
INST_STATUS = 0x55
MAX_LENGTH_V2 = 1024 - 7   # dynamixel-sdk's TXPACKET_MAX_LEN minus the fixed header
MAX_LENGTH_V1 = 250 - 4


def _crc_table() -> tuple[int, ...]:
    """The 256 CRC-16 remainders of single bytes, from the polynomial 0x8005 bit by bit."""
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16/BUYPASS (polynomial 0x8005, initial ``crc``, no reflection), as Protocol 2.0 uses."""
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[(crc >> 8) ^ byte]
    return crc


def checksum_v1(body: bytes | bytearray) -> int:
    """Protocol 1.0 checksum of ``ID LEN INST PARAMS`` (everything between header and checksum)."""
    return (~sum(body)) & 0xFF


def add_stuffing(body: bytes, before: bytes = b"") -> bytes:
    """Insert ``FD`` after each ``FF FF FD`` in ``body`` (``before``: the bytes preceding it)."""
    out = bytearray()
    hist = bytearray(before[-2:])
    for b in body:
        out.append(b)
        if b == 0xFD and len(hist) >= 2 and hist[-2] == 0xFF and hist[-1] == 0xFF:
            out.append(0xFD)
        hist.append(b)
        del hist[:-2]
    return bytes(out)


def remove_stuffing(body: bytes, before: bytes = b"") -> bytes:
    """Undo :func:`add_stuffing`: drop the ``FD`` that follows each ``FF FF FD``."""
    out = bytearray()
    hist = bytearray(before[-2:])
    skip = False
    for i, b in enumerate(body):
        if skip:
            skip = False
            continue
        out.append(b)
        if b == 0xFD and len(hist) >= 2 and hist[-2] == 0xFF and hist[-1] == 0xFF \
                and i + 1 < len(body) and body[i + 1] == 0xFD:
            skip = True
        hist.append(b)
        del hist[:-2]
    return bytes(out)


def encode_v2(dxl_id: int, instruction: int, params: bytes = b"", error: int | None = None) -> bytes:
    """A Protocol 2.0 packet; with ``error`` it is a status packet (INST 0x55 then ERR)."""
    body = bytes([instruction]) + (bytes([error]) if error is not None else b"") + bytes(params)
    pre_len = HEADER_V2 + bytes([dxl_id])
    body = add_stuffing(body, before=pre_len + b"\x00\x00")
    length = len(body) + 2
    head = pre_len + bytes([length & 0xFF, length >> 8])
    crc = crc16(head + body)
    return head + body + bytes([crc & 0xFF, crc >> 8])


def encode_status_v2(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    return encode_v2(dxl_id, INST_STATUS, params, error=error)


def encode_v1(dxl_id: int, instruction_or_error: int, params: bytes = b"") -> bytes:
    """A Protocol 1.0 packet (instruction, or the error byte of a status packet)."""
    body = bytes([dxl_id, len(params) + 2, instruction_or_error]) + bytes(params)
    return HEADER_V1 + body + bytes([checksum_v1(body)])


@dataclass
class Packet:
    """A decoded packet; ``valid`` is False when its CRC/checksum failed (header still readable)."""

    protocol: float
    id: int
    instruction: int
    params: bytes
    error: int = 0
    valid: bool = True
    raw: bytes = b""


@dataclass
class ParserStats:
    packets: int = 0          # well-formed packets returned
    bad_packets: int = 0      # a header was found but the packet was malformed, corrupt or cut short
    junk_bytes: int = 0       # bytes discarded outside any packet


@dataclass
class StreamParser:
    """Incremental parser for one protocol: feed bytes as they arrive, get whole packets out.

    A malformed packet (bad reserved byte, impossible length, CRC or checksum mismatch, or a packet
    still incomplete ``timeout_s`` after its header arrived) is counted in ``stats.bad_packets``;
    parsing then resumes one byte after its header, so a good packet swallowed by a corrupted
    length field is still found. Nothing raises on any input.
    """

    protocol: float = 2.0
    status: bool = False          # parse status packets (driver side) instead of instructions
    timeout_s: float = 0.05
    stats: ParserStats = field(default_factory=ParserStats)

    def __post_init__(self) -> None:
        self._buf = bytearray()
        self._pending_since: float | None = None

    def feed(self, data: bytes, now_s: float = 0.0) -> list[Packet]:
        """Append ``data`` (arrived at ``now_s``) and return the packets completed so far."""
        self._buf.extend(data)
        out: list[Packet] = []
        while True:
            pkt = self._next(now_s)
            if pkt is None:
                return out
            if pkt is not False:
                out.append(pkt)

    def poll(self, now_s: float) -> list[Packet]:
        """Expire a stale incomplete packet without new data."""
        return self.feed(b"", now_s)

    def pending(self) -> int:
        return len(self._buf)

    # -- internals -------------------------------------------------------------------------
    def _drop_bad(self) -> bool:
        self.stats.bad_packets += 1
        del self._buf[0]
        self._pending_since = None
        return False

    def _next(self, now_s: float):
        """One step: a Packet, False (progress but nothing to return), or None (need bytes)."""
        buf = self._buf
        hdr = HEADER_V2[:3] if self.protocol == 2.0 else HEADER_V1
        idx = buf.find(hdr)
        if idx < 0:
            keep = 0
            for k in range(min(len(hdr) - 1, len(buf)), 0, -1):
                if buf[-k:] == hdr[:k]:
                    keep = k
                    break
            self.stats.junk_bytes += len(buf) - keep
            del buf[:len(buf) - keep]
            self._pending_since = None
            return None
        if idx > 0:
            self.stats.junk_bytes += idx
            del buf[:idx]
            self._pending_since = None
        return self._parse_v2(now_s) if self.protocol == 2.0 else self._parse_v1(now_s)

    def _wait(self, now_s: float):
        if self._pending_since is None:
            self._pending_since = now_s
            return None
        if now_s - self._pending_since > self.timeout_s:
            return self._drop_bad()
        return None

    def _parse_v2(self, now_s: float):
        buf = self._buf
        if len(buf) < 4:
            return self._wait(now_s)
        if buf[3] != 0x00:          # FF FF FD FD is stuffing, anything else a broken header
            return self._drop_bad()
        if len(buf) < 7:
            return self._wait(now_s)
        length = buf[5] | (buf[6] << 8)
        min_len = 4 if self.status else 3
        if length < min_len or length > MAX_LENGTH_V2 or buf[4] == 0xFF or buf[4] == 0xFD:
            return self._drop_bad()
        total = 7 + length
        if len(buf) < total:
            return self._wait(now_s)
        raw = bytes(buf[:total])
        crc_ok = crc16(raw[:-2]) == (raw[-2] | (raw[-1] << 8))
        if not crc_ok:
            pkt = Packet(2.0, raw[4], raw[7], b"", valid=False, raw=raw)
            self._drop_bad()
            return pkt
        body = remove_stuffing(raw[7:-2], before=raw[:7])
        del buf[:total]
        self._pending_since = None
        self.stats.packets += 1
        if self.status:
            if len(body) < 2 or body[0] != INST_STATUS:
                self.stats.packets -= 1
                self.stats.bad_packets += 1
                return False
            return Packet(2.0, raw[4], INST_STATUS, bytes(body[2:]), error=body[1], raw=raw)
        return Packet(2.0, raw[4], body[0], bytes(body[1:]), raw=raw)

    def _parse_v1(self, now_s: float):
        buf = self._buf
        if len(buf) < 4:
            return self._wait(now_s)
        dxl_id, length = buf[2], buf[3]
        if dxl_id == 0xFF or length < 2 or length > MAX_LENGTH_V1:
            return self._drop_bad()
        total = 4 + length
        if len(buf) < total:
            return self._wait(now_s)
        raw = bytes(buf[:total])
        if checksum_v1(raw[2:-1]) != raw[-1]:
            pkt = Packet(1.0, dxl_id, raw[4], b"", valid=False, raw=raw)
            self._drop_bad()
            return pkt
        del buf[:total]
        self._pending_since = None
        self.stats.packets += 1
        if self.status:
            return Packet(1.0, dxl_id, INST_STATUS, bytes(raw[5:-1]), error=raw[4], raw=raw)
        return Packet(1.0, dxl_id, raw[4], bytes(raw[5:-1]), raw=raw)
