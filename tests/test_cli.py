"""The ``mdot`` entry point."""

from __future__ import annotations

import subprocess
import sys

from mdot_live.cli import build_parser, main


def test_help_lists_and_exits_cleanly(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_console_module_runs():
    out = subprocess.run([sys.executable, "-m", "mdot_live.cli", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and "mdot-live" in out.stdout


def test_every_command_has_a_handler():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        assert p.get_default("func") is not None or p._subparsers is not None, name
