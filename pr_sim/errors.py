"""Errors the command line turns into one-line messages with exit status 2."""
from __future__ import annotations


class InputError(Exception):
    """Bad input refused before a run starts (unknown key, bad value, bad file)."""


class RunFault(Exception):
    """A fault that ends a run early (MuJoCo warning, NaN, controller exception)."""

    def __init__(self, status: str, reason: str) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason
