"""The ``mdot`` command: a thin shell over library functions.

Each module in :mod:`mdot_live.commands` adds its subcommands through ``register(subparsers)``
and keeps heavy imports inside its handlers, so ``mdot --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from mdot_live import __version__, commands
from mdot_live.core.entry import exit_code, exit_now


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with every command module's subcommands."""
    parser = argparse.ArgumentParser(prog="mdot", description="Music-to-dance, live (MDOT-Net).")
    parser.add_argument("--version", action="version", version=f"mdot-live {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue  # helpers shared by the commands, not a command
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    prog = " ".join(["mdot", args.command, *(str(getattr(args, f"{args.command}_command", None) or "").split())])
    code = exit_code(lambda: args.func(args), prog)
    if argv is None and code == 130:
        exit_now(code)
    return code


if __name__ == "__main__":
    sys.exit(main())
