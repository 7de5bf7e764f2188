"""What every run ends with: one verdict line and its exit status; default output folders; early warnings.

The verdict is the last line on stdout:

- ``PASS``: the run reached its end (or fell as its scenario expects) and every bound held (exit 0);
- ``FAIL (n of m bounds)``: it reached its end but n of its m bounds failed (exit 1);
- the status otherwise, e.g. ``FELL (tilt beyond 0.7 rad at t = 3.2 s)`` (exit 1);
- with ``--no-bounds`` nothing is judged: ``OK (bounds not judged)`` (exit 0) or the status (exit 1).
"""
from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pr_sim.status import Status


def verdict(status: str, reason: str, checks: Sequence[Mapping[str, Any]], judged: bool = True) -> tuple[str, int]:
    """(line, exit status) of one run."""
    bounds = [c for c in checks if c.get("metric") not in ("status", "unstable")]
    implicit_ok = all(c["pass"] for c in checks if c.get("metric") in ("status", "unstable"))
    if judged and implicit_ok and all(c["pass"] for c in bounds):
        return "PASS", 0
    if judged and implicit_ok:
        n = sum(not c["pass"] for c in bounds)
        return f"FAIL ({n} of {len(bounds)} bounds)", 1
    if status == Status.OK:
        if not judged:
            return "OK (bounds not judged)", 0
        return "FAIL (expected the run to be unstable)", 1
    why = " ".join(str(reason).split())
    return f"{str(status).upper()}{f' ({why})' if why else ''}", 1


def compare_verdict(results: Sequence[tuple[str, int]]) -> tuple[str, int]:
    """One line for several variants: PASS if all passed, else FAIL (k of n variants)."""
    bad = sum(code != 0 for _, code in results)
    if not bad:
        return "PASS", 0
    return f"FAIL ({bad} of {len(results)} variants)", 1


def overrides_tag(overrides: Mapping[str, Any], extra: str = "") -> str:
    """A short, stable hash of the overrides (and e.g. a --compare spec): '' when there are none."""
    items = sorted((str(k), str(v)) for k, v in overrides.items())
    if not items and not extra:
        return ""
    text = "\n".join(f"{k}={v}" for k, v in items) + "\n" + extra
    return hashlib.sha256(text.encode()).hexdigest()[:6]


def default_out(scenario: str, overrides: Mapping[str, Any], extra: str = "", base: Path = Path("out")) -> Path:
    """``out/SCENARIO`` for a plain run; ``out/SCENARIO-HASH`` when overrides (or --compare) change it.

    Distinct commands get distinct folders, so the README's examples run one
    after another; the same command twice finds its folder occupied.
    """
    stem = Path(scenario).stem
    tag = overrides_tag(overrides, extra)
    return base / (f"{stem}-{tag}" if tag else stem)


def steady_warning(params: Mapping[str, Any]) -> str | None:
    """Warn when the run ends before the steady window starts (every steady_* metric would be nan); a
    ``steady_start`` equal to the duration says there is no steady window (the follow scenarios) and is not warned
    about."""
    d, s = float(params["duration"]), float(params["steady_start"])
    if math.isfinite(s) and d < s:
        return (f"duration {d:g} s ends before steady_start {s:g} s: the steady_* metrics will be nan "
                f"(and any bound on them fails); set duration > {s:g} or a smaller steady_start")
    w0, w1 = float(params.get("window_start", math.nan)), float(params.get("window_end", math.nan))
    if math.isfinite(w0) and math.isfinite(w1) and d < w0:
        return (f"duration {d:g} s ends before window_start {w0:g} s: the window_* metrics will be nan "
                f"(and any bound on them fails)")
    if math.isfinite(w0) and math.isfinite(w1) and d < w1:
        return f"duration {d:g} s ends inside the window {w0:g}-{w1:g} s: the window_* metrics cover only part of it"
    return None
