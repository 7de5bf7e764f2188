"""The course suite's outputs: a Markdown table and a PNG of max |roll| per course for each controller."""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pr_sim.io.atomic import atomic_write

LABELS = {"robust": "new loop (lateral-accel-robust, heading hold)", "robust-rate": "lateral-accel-robust, yaw-rate C_omega", "printed": "printed loop (lateral-accel, guard off)",
          "guard": "lateral-accel with its 0.25 rad/s guard", "roll-angle": "roll-angle loop",
          "locked": "locked robot (roll_lock, none)"}


def _cell(row: dict[str, Any]) -> str:
    mx = row["max_abs_roll"]
    txt = "falls" if row["fell"] else (f"{mx:.3f}" if math.isfinite(mx) else "nan")
    if row["fell"]:
        txt = f"falls ({mx:.2f})"
    dev = row.get("max_abs_roll_dev")
    if dev is not None:
        txt += f" [{dev:.3f}]"
    return txt + (" ✗" if row.get("fails") else "")


def table(results: Sequence[dict[str, Any]], controllers: Sequence[str]) -> str:
    """Markdown: one row per course, max |roll| [rad] per controller (turning courses: [max |roll - balance
    angle|], which the bar judges); ✗ = fails the bar of issue 14."""
    head = "| course | CI | " + " | ".join(controllers) + " |\n|---|---|" + "---|" * len(controllers) + "\n"
    body = "".join(f"| {r['course']} | {'yes' if r['ci'] else ''} | "
                   + " | ".join(_cell(r[c]) for c in controllers) + " |\n" for r in results)
    return head + body


def _judged(row: dict[str, Any]) -> float:
    return row.get("max_abs_roll_dev", row["max_abs_roll"])


def summary(results: Sequence[dict[str, Any]], controllers: Sequence[str]) -> str:
    """Markdown: per family, the courses, each controller's passes of the bar and largest judged max |roll|
    (turning courses: about the balance angle) and, for the locked robot, its largest and its falls."""
    fams = list(dict.fromkeys(r["family"] for r in results))
    ctrls = [c for c in controllers if c != "locked"]
    head = ("| family | courses | " + " | ".join(f"{c} passes (max)" for c in ctrls)
            + " | locked max (falls) |\n|---|---|" + "---|" * (len(ctrls) + 1) + "\n")
    lines = []
    for fam in [*fams, None]:
        rows = [r for r in results if fam is None or r["family"] == fam]
        cells = [f"{sum(not r[c]['fails'] for r in rows)} ({max(_judged(r[c]) for r in rows):.3f})" for c in ctrls]
        lk = "" if fam is None else (f"{max(_judged(r['locked']) for r in rows):.3f} "
                                     f"({sum(r['locked']['fell'] for r in rows)})")
        lines.append(f"| {fam or 'all'} | {len(rows)} | " + " | ".join(cells) + f" | {lk} |\n")
    return head + "".join(lines)


def failures(results: Sequence[dict[str, Any]], controller: str) -> list[str]:
    """``course: reason; reason`` for every course ``controller`` fails."""
    return [f"{r['course']}: {'; '.join(r[controller]['fails'])}" for r in results if r[controller]["fails"]]


def write_table(path: Path, results: Sequence[dict[str, Any]], controllers: Sequence[str]) -> None:
    """The family summary, then every course."""
    text = summary(results, controllers) + "\n" + table(results, controllers)
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_png(path: Path, results: Sequence[dict[str, Any]], controllers: Sequence[str]) -> None:
    """Max |roll| per course (one row each, log scale), one marker per controller; a fall drawn at 1 rad."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    n = len(results)
    fig, ax = plt.subplots(figsize=(9, 0.13 * n + 1.6))
    y = np.arange(n)
    for c, mk in zip(controllers, "o^sDvx"):
        vals = [1.0 if r[c]["fell"] else max(r[c]["max_abs_roll"], 1e-4) for r in results]
        ax.plot(vals, y, mk, ms=4, mfc="none" if c != "robust" else None, label=LABELS.get(c, c))
    ax.set_yticks(y, [r["course"] for r in results], fontsize=5.5)
    ax.set_ylim(n, -1)
    ax.set_xscale("log")
    ax.axvline(0.45, color="k", lw=0.8, ls="--")
    ax.text(0.45, -1, " roll stop", fontsize=7, va="bottom")
    ax.set_xlabel("max |roll| of the upper body [rad] (a fall drawn at 1 rad)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, 1.0 + 1.2 / (0.13 * n + 1.6)), ncol=2)
    ax.grid(axis="x", which="both", alpha=0.3)
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, dpi=90, format="png", bbox_inches="tight"))
    plt.close(fig)
