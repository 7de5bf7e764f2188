"""The report's pass rate per band of an axis (``[report] bands``), and which bounds fail in each band.

``bands = { "person.speed" = [0.5, 0.9, 1.3, 1.8], "person_path.u_turn" = [] }``: a band is
``[edge_i, edge_i+1)`` (the last one closed); values outside every band get a row of their own;
``[]`` makes one band per value. Each row: runs finished, passed, the pass rate with its Wilson 95 %
interval, and per failed bound how many runs failed it (with the worst value) — a run that did not end
``ok`` is counted by its status.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from pr_sim.experiment.study.person_path import typed
from pr_sim.experiment.study.plan import RunSpec, _text
from pr_sim.experiment.study.spec import Study
from pr_sim.status import Status


def _label(v: Any, edges: tuple[float, ...]) -> tuple[int, str]:
    """(sort key, label) of the band that holds ``v``."""
    if not edges:
        return 0, _text(v)
    x = float(v)
    if x < edges[0]:
        return -1, f"< {edges[0]:g}"
    for i, (a, b) in enumerate(zip(edges, edges[1:])):
        if a <= x < b or (i == len(edges) - 2 and x == b):
            return i, f"{a:g} to {b:g}"
    return len(edges), f"> {edges[-1]:g}"


def _failures(rows: Sequence[dict[str, Any]]) -> str:
    """``metric op limit: n (worst value)`` per failed bound, most failed first; statuses other than ok."""
    count: dict[str, list[float]] = {}
    status: dict[str, int] = {}
    for r in rows:
        if r["status"] != Status.OK:
            status[r["status"]] = status.get(r["status"], 0) + 1
            continue
        for c in r.get("checks", []):
            if not c["pass"] and c["metric"] != "status":
                v = c["value"]
                count.setdefault(f"{c['metric']} {c['op']} {_text(c['limit'])}", []).append(
                    float(v) if isinstance(v, (int, float)) else math.nan)
    parts = [f"{s}: {n}" for s, n in sorted(status.items())]
    for name, vals in sorted(count.items(), key=lambda kv: -len(kv[1])):
        op = name.split()[1]
        finite = [v for v in vals if math.isfinite(v)]
        worst = (max(finite) if op == "max" else min(finite) if op == "min" else None) if finite else None
        parts.append(f"{name}: {len(vals)}" + (f" (worst {worst:.3g})" if worst is not None else ""))
    return "; ".join(parts)


def band_lines(study: Study, runs: Sequence[RunSpec], rows: Sequence[dict[str, Any]],
               finished: Sequence[str]) -> list[str]:
    """The report's section (empty without ``bands``); ``finished`` lists the statuses not counted."""
    if not study.bands:
        return []
    from pr_sim.experiment.study.report import wilson

    fin = [(run, r) for run, r in zip(runs, rows) if r["status"] not in finished]
    lines = ["## Pass rate by band", ""]
    for key, edges in study.bands:
        groups: dict[tuple[int, str], list[dict[str, Any]]] = {}
        for run, r in fin:
            v = typed(key, run.values[key])
            groups.setdefault(_label(v, edges) if edges else (0, _text(v)), []).append(r)
        lines += [f"| {key} | runs | passed | rate (Wilson 95 %) | failed bounds: runs (worst value) |",
                  "|---|---|---|---|---|"]
        for (_, label), rs in sorted(groups.items()):
            k, n = sum(bool(r["passed"]) for r in rs), len(rs)
            lo, hi = wilson(k, n)
            lines.append(f"| {label} | {n} | {k} | {k / n:.0%} ({lo:.0%} to {hi:.0%}) | {_failures(rs)} |")
        lines.append("")
    return lines
