"""Subcommands of ``mdot``: one module per area, each with ``register(subparsers)``."""
