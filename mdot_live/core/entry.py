"""Running a command: its exit code, bad input as one line naming the thing, and SIGINT/SIGTERM
as a clean stop. The ``mdot`` CLI and every ``python -m`` tool go through :func:`run_tool`."""

from __future__ import annotations

import sys

from mdot_live.core.errors import MdotError

__all__ = ["exit_code", "exit_now", "run_tool"]


def _error_text(exc: BaseException) -> str:
    """One line naming the bad thing: an OSError names the file the user gave (never the hidden
    ``.part`` file it was being written through), an exception with no message says what it is."""
    if isinstance(exc, OSError) and exc.filename is not None:
        name = str(exc.filename)
        for hidden in (".part", ".frames"):
            if name.endswith(hidden):
                name = name[: -len(hidden)]
        reason = exc.strerror or type(exc).__name__
        return f"{name}: {reason}"
    text = " ".join(str(exc).split())
    return text or f"{type(exc).__name__} (no details)"


def exit_code(run, prog: str) -> int:
    """``run()``'s exit code; bad input (an MdotError, or an OSError: a file or device the user named
    cannot be read or written) ends it with one line ``PROG: error: ...`` naming the thing, exit 1.

    SIGINT and SIGTERM are routed to a stop event (:mod:`mdot_live.core.shutdown`) from the first line:
    a command stops as after Ctrl-C (a performance closes its outputs, easing the servos to rest,
    and writes its recording) instead of being killed where it stands, and a stop lost on its way
    (a ``KeyboardInterrupt`` swallowed by a C callback) still ends the command with exit 130.
    """
    from mdot_live.core import shutdown

    with shutdown.routed():
        try:
            code = int(run() or 0)
        except (MdotError, OSError) as exc:
            if shutdown.requested():
                print(f"{prog}: interrupted", file=sys.stderr)
                return 130
            print(f"{prog}: error: {_error_text(exc)}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print(f"{prog}: interrupted", file=sys.stderr)
            return 130
        except Exception:
            # a stop that lands inside an import or a C extension can surface as another error
            # (numpy's ImportError, say): after a stop request it is the stop, not a bug
            if shutdown.requested():
                print(f"{prog}: interrupted", file=sys.stderr)
                return 130
            raise
        if shutdown.requested() and code != 130:
            print(f"{prog}: interrupted ({shutdown.signal_name() or 'stop'} came in while it finished)",
                  file=sys.stderr)
            return 130
        return code


def exit_now(code: int) -> None:
    """End the process at once after a stop request and the command's safe shutdown (outputs
    closed, servos at rest, child processes gone): the interpreter's own teardown of torch and
    its modules takes another 0.5-1 s, and a stopped show should be gone within 2 s."""
    import logging
    import os

    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def run_tool(tool_main, prog: str, argv: list[str] | None = None) -> int:
    """Run a ``python -m`` tool's ``main(argv)`` with the same clean errors as ``mdot``."""
    return exit_code(lambda: tool_main(argv), prog)
