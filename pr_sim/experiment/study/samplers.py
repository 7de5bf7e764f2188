"""Random axes of a study: ``uniform(a, b)``, ``normal(mu, sigma)``, ``loguniform(a, b)``, ``randint(a, b)``,
``choice([v1, v2, ...])``.

Sample ``j`` of axis ``KEY`` is drawn from its own stream,
``numpy.random.SeedSequence(study_seed, spawn_key=(j, crc32(KEY)))``: a draw
depends only on the study seed, the sample's number and the axis' name, so
adding samples or axes leaves the earlier draws as they were.
"""
from __future__ import annotations

import ast
import math
import re
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from pr_sim.errors import InputError

KINDS = ("uniform", "normal", "loguniform", "randint", "choice")
_CALL = re.compile(r"^\s*([a-z]+)\s*\((.*)\)\s*$", re.S)


@dataclass(frozen=True)
class Sampler:
    """One random axis: ``kind`` and its arguments (numbers, or the list of a ``choice``)."""

    kind: str
    args: tuple[Any, ...]

    def __str__(self) -> str:
        if self.kind == "choice":
            return f"choice({list(self.args)!r})"
        return f"{self.kind}({', '.join(repr(a) for a in self.args)})"

    def draw(self, rng: np.random.Generator) -> Any:
        """One value (a Python float, int, or the chosen item)."""
        a = self.args
        if self.kind == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.kind == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.kind == "randint":
            return int(rng.integers(a[0], a[1], endpoint=True))
        return a[int(rng.integers(len(a)))]


def _number(x: Any, key: str, text: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise InputError(f"{key}: '{text}' needs finite numbers as arguments")
    return x


def parse(key: str, text: str) -> Sampler:
    """``"uniform(0, 20)"`` -> :class:`Sampler`; a one-line :class:`InputError` if it is not one."""
    m = _CALL.match(text)
    if not m or m.group(1) not in KINDS:
        raise InputError(f"{key}: '{text}' is not a sampler; use one of uniform(a, b), normal(mu, sigma), "
                         "loguniform(a, b), randint(a, b), choice([v1, v2, ...])")
    kind, body = m.group(1), m.group(2)
    try:
        args = ast.literal_eval(f"({body},)") if body.strip() else ()
    except (ValueError, SyntaxError):
        raise InputError(f"{key}: cannot read the arguments of '{text}'") from None
    if kind == "choice":
        if len(args) != 1 or not isinstance(args[0], (list, tuple)) or not args[0]:
            raise InputError(f"{key}: choice needs one non-empty list, e.g. choice([1, 2, 3]), got '{text}'")
        items = tuple(args[0])
        if any(not isinstance(v, (str, int, float, bool)) for v in items):
            raise InputError(f"{key}: choice items must be numbers, text or true/false, got '{text}'")
        return Sampler(kind, items)
    if len(args) != 2:
        raise InputError(f"{key}: {kind} takes two numbers, got '{text}'")
    a, b = (_number(x, key, text) for x in args)
    if kind == "normal":
        if b < 0:
            raise InputError(f"{key}: normal(mu, sigma) needs sigma >= 0, got '{text}'")
    elif kind == "randint":
        if not (float(a).is_integer() and float(b).is_integer()) or a > b:
            raise InputError(f"{key}: randint(a, b) needs integers a <= b, got '{text}'")
        a, b = int(a), int(b)
    elif not a < b:
        raise InputError(f"{key}: {kind}(a, b) needs a < b, got '{text}'")
    if kind == "loguniform" and a <= 0:
        raise InputError(f"{key}: loguniform(a, b) needs 0 < a, got '{text}'")
    return Sampler(kind, (a, b))


def rng_for(study_seed: int, sample: int, key: str) -> np.random.Generator:
    """The stream of sample ``sample`` of axis ``key``."""
    ss = np.random.SeedSequence(study_seed, spawn_key=(sample, zlib.crc32(key.encode())))
    return np.random.Generator(np.random.PCG64(ss))


def draw_table(samplers: dict[str, Sampler], study_seed: int, n: int) -> list[dict[str, Any]]:
    """``n`` samples: one dict ``{KEY: value}`` per sample, axes in the order given."""
    return [{k: s.draw(rng_for(study_seed, j, k)) for k, s in samplers.items()} for j in range(n)]
