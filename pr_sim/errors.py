"""The package's errors, and the one-line messages the command line and the API give.

Every bad input, through the command line or the Python API, raises
:class:`InputError` before anything runs or is written; the command line
prints its message on one line and exits with status 2.
"""
from __future__ import annotations

import difflib
from collections.abc import Iterable


class PrSimError(Exception):
    """Base of pr-sim's own exceptions."""


class InputError(PrSimError, ValueError):
    """Bad input refused before a run starts (unknown key, bad value, bad file or path)."""


class OutputError(PrSimError):
    """The outputs could not be written (disk full, no permission); earlier files are kept."""


def one_line(text: object) -> str:
    """``text`` (an exception, MuJoCo's or a user's message) on one line, runs of whitespace collapsed."""
    return " ".join(str(text).split())


def describe(exc: BaseException) -> str:
    """``TypeName: message`` of an exception on one line (``TypeName`` alone when it has no message)."""
    text = one_line(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def closest(name: str, options: Iterable[str]) -> str:
    """' (did you mean: a, b?)' for a mistyped name, or ''."""
    near = difflib.get_close_matches(name, list(options), n=3, cutoff=0.5)
    return f" (did you mean: {', '.join(near)}?)" if near else ""
