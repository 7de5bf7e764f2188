"""Folder names derived from values (``--compare KEY=V``, sweep points): always one safe path component.

A value may hold ``/``, ``..``, a leading dot, control characters or be
hundreds of characters long; :func:`folder_name` turns it into a single
name that stays inside the output folder whatever the value, and
:func:`unique_names` refuses two values that would share a folder.
"""
from __future__ import annotations

import hashlib
import re
from collections.abc import Sequence
from pathlib import Path

from pr_sim.errors import InputError

MAX_NAME = 100
"""Longest folder name made [characters] (file systems allow 255 bytes)."""


def folder_name(text: str) -> str:
    """``text`` as one path component: only ``A-Za-z0-9_.,=+-``, no leading dot, at most :data:`MAX_NAME` chars.

    Anything longer is cut and given a short hash of the full text, so two
    long values that share their start still get different folders.
    """
    safe = re.sub(r"[^A-Za-z0-9_.,=+-]", "_", text).lstrip(".") or "_"
    if safe in (".", ".."):
        safe = "_"
    if len(safe) > MAX_NAME:
        digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:10]
        safe = f"{safe[:MAX_NAME - 11]}-{digest}"
    return safe


def unique_names(texts: Sequence[str], what: str) -> list[str]:
    """:func:`folder_name` of each text; :class:`InputError` if two texts give the same folder."""
    names = [folder_name(t) for t in texts]
    seen: dict[str, str] = {}
    for t, n in zip(texts, names):
        if n in seen:
            raise InputError(f"{what}: values '{seen[n]}' and '{t}' give the same folder name '{n}'")
        seen[n] = t
    return names


def inside(out: Path, name: str) -> Path:
    """``out / name``, checked to be a direct child of ``out``."""
    path = out / name
    if path.parent != out or name in ("", ".", "..") or "/" in name:
        raise InputError(f"folder name '{name}' would leave {out}")
    return path
