"""The ``mdot`` command: a thin shell over library functions.

Each module in :mod:`mdot_live.commands` adds its subcommands through ``register(subparsers)``
and keeps heavy imports inside its handlers, so ``mdot --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import signal
import sys
import threading

from mdot_live import __version__, commands
from mdot_live.errors import MdotError


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with every command module's subcommands."""
    parser = argparse.ArgumentParser(prog="mdot", description="Music-to-dance, live (MDOT-Net).")
    parser.add_argument("--version", action="version", version=f"mdot-live {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def _terminated(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _exit_code(run, prog: str) -> int:
    """``run()``'s exit code; bad input (an MdotError, or an OSError: a file or device the user named
    cannot be read or written) ends it with one line ``PROG: error: ...`` naming the thing, exit 1.

    SIGTERM stops a command as Ctrl-C does (a performance closes its outputs, easing the servos to
    rest, and writes its recording) instead of killing it where it stands.
    """
    installed, previous = False, None
    if threading.current_thread() is threading.main_thread():
        previous, installed = signal.signal(signal.SIGTERM, _terminated), True
    try:
        return int(run() or 0)
    except (MdotError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    finally:
        if installed:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return _exit_code(lambda: args.func(args), f"mdot {args.command}")


def run_tool(tool_main, prog: str, argv: list[str] | None = None) -> int:
    """Run a ``python -m`` tool's ``main(argv)`` with the same clean errors as ``mdot``."""
    return _exit_code(lambda: tool_main(argv), prog)


if __name__ == "__main__":
    sys.exit(main())
