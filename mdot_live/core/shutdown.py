"""Stop requests: SIGINT (Ctrl-C) and SIGTERM set one event that long-running code checks.

A ``KeyboardInterrupt`` raised by a signal handler can be lost: raised inside a ctypes callback
(llvmlite compiling librosa's numba code during start-up) it is printed as "Exception ignored"
and the program carries on. So a stop request is first of all an event, :func:`requested`, set by
the handler :func:`routed` installs, and code that must stop checks it (:func:`check` raises
:class:`StopRequested` at a safe point). Outside a :func:`deferred` section the handler also raises
:class:`StopRequested` at once, so ordinary commands stop where they stand; inside one (a
performance, a robot moving) it only sets the event, and the code ends through its own safe
shutdown (servos eased to rest, torque off, recording written) without being cut short. A second
signal there raises nothing either; it only hurries the robot: code that asks :func:`since` (the
robot's ease to rest at close) stops easing, holds, and turns torque off at once.

Example
-------
::

    with routed():                      # the CLI does this for every command
        load_things()                   # a signal here raises StopRequested
        check()                         # a signal lost in a C callback is noticed here
        with deferred():
            while not requested():      # a signal here only sets the event
                step()
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Callable, Iterator

__all__ = ["StopRequested", "check", "deferred", "request", "requested", "requests", "routed", "signal_name", "since",
           "wait"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

_event = threading.Event()
_state = {"deferred": 0, "signum": None, "count": 0}


class StopRequested(KeyboardInterrupt):
    """A stop request (SIGINT or SIGTERM) noticed; a ``KeyboardInterrupt``, so Ctrl-C handlers see it."""


def requested() -> bool:
    """Whether a stop was requested since :func:`routed` was entered."""
    return _event.is_set()


def requests() -> int:
    """How many stop requests came since :func:`routed` was entered (each signal, each :func:`request`)."""
    return _state["count"]


def since() -> Callable[[], bool]:
    """A callable, true once a stop is requested after this call: the *next* stop, not the one
    already in. Code that is shutting down because of a stop asks it whether a second one came
    (the robot's ease to rest at close, cut short by a second Ctrl-C)."""
    before = _state["count"]
    return lambda: _state["count"] > before


def signal_name() -> str | None:
    """The name of the signal that asked to stop ("SIGINT", "SIGTERM"), None when none did."""
    signum = _state["signum"]
    return None if signum is None else signal.Signals(signum).name


def check() -> None:
    """Raise :class:`StopRequested` when a stop was requested (a safe point to stop at)."""
    if _event.is_set():
        raise StopRequested(signal_name() or "stop requested")


def wait(timeout_s: float) -> bool:
    """Sleep up to ``timeout_s`` seconds, waking at once on a stop request; True when one came."""
    return _event.wait(max(0.0, float(timeout_s)))


def request(signum: int | None = None) -> None:
    """Ask to stop, as a signal does (thread-safe; tests and embedding code use it)."""
    if _state["signum"] is None:
        _state["signum"] = signum
    _state["count"] += 1
    _event.set()


def _handler(signum, frame) -> None:
    request(signum)
    if not _state["deferred"]:
        raise StopRequested(signal.Signals(signum).name)


@contextmanager
def deferred() -> Iterator[None]:
    """Within: a stop signal only sets the event (the code polls :func:`requested`).

    Entered with a stop already requested, it still enters: the code inside decides how to end.
    """
    _state["deferred"] += 1
    try:
        yield
    finally:
        _state["deferred"] -= 1


@contextmanager
def routed() -> Iterator[None]:
    """Route SIGINT and SIGTERM to the stop event for the duration (main thread only; elsewhere
    a no-op); the previous handlers are restored and the event cleared on leaving."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _event.clear()
    _state["signum"], _state["count"] = None, 0
    previous = {s: signal.signal(s, _handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        _event.clear()
        _state["signum"], _state["count"] = None, 0
