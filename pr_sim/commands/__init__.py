"""Subcommands of `pr-sim`; each module has register(subparsers)."""
