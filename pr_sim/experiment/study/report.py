"""A study's report: ``report.md`` with the pass rate (Wilson 95 % interval), per-bound pass rates,
each metric's distribution (``metrics.png``), a heat map over two axes (``heatmap.png``) and the worst
runs with the command that replays each.

*Worst*: a run's score is its largest bound utilisation, ``|value| / limit``
for ``abs_max``, ``value / limit`` for ``max``, ``1 + (limit - value) / max(|limit|, 1)``
for ``min`` (above 1: the bound failed); a run that did not end ``ok`` or
whose metric is not finite scores infinity; among those, the one that ended earliest comes first.
"""
from __future__ import annotations

import math
import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pr_sim.experiment.study.plan import RunSpec, _text
from pr_sim.experiment.study.spec import Study
from pr_sim.io.atomic import atomic_write
from pr_sim.status import Status

HEATMAP_BINS = 8
HIST_METRICS_MAX = 9
FINISHED_EXCLUDE = (Status.NOT_RUN.value, Status.INTERRUPTED.value)


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a proportion k/n (95 % for the default z); (nan, nan) for n = 0."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z / den * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def score(row: dict[str, Any]) -> float:
    """How close the run came to (or how far past) its bounds; see the module's docstring."""
    if row["status"] != Status.OK:
        return math.inf
    worst = -math.inf
    for c in row.get("checks", []):
        v, lim, op = c["value"], c["limit"], c["op"]
        if op == "equals":
            u = 0.0 if c["pass"] else math.inf
        elif not isinstance(v, (int, float)) or v is None or not math.isfinite(v):
            u = math.inf
        elif op == "abs_max":
            u = abs(v) / lim if lim > 0 else (math.inf if v else 0.0)
        elif op == "max":
            u = v / lim if lim > 0 else 1 + (v - lim)
        else:
            u = 1 + (lim - v) / max(abs(lim), 1.0)
        worst = max(worst, u)
    return worst


def replay_command(study: Study, run: RunSpec) -> str:
    """The ``pr-sim run`` command that repeats one run alone, bit for bit (``pr-sim replay OUT/RUN`` for a run with
    its own ``[person]`` table, which ``--set`` cannot give)."""
    if run.person is not None:
        return f"pr-sim replay OUT/{run.name}"
    sets = " ".join(f"--set {shlex.quote(f'{k}={_text(v)}')}" for k, v in run.overrides.items())
    return f"pr-sim run {shlex.quote(study.scenario)} {sets}".strip()


def _finished(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r["status"] not in FINISHED_EXCLUDE]


def _number(v: Any) -> float:
    """A metric as a float (True/False as 1/0; missing or text: NaN)."""
    return float(v) if isinstance(v, (bool, int, float)) else math.nan


def _axis_bins(values: np.ndarray, categorical: bool) -> tuple[np.ndarray, list[str]]:
    """Bin index per value and the bins' labels."""
    if categorical:
        cats = sorted(set(values.tolist()), key=lambda x: (str(type(x)), x))
        return np.array([cats.index(v) for v in values.tolist()]), [_text(c) for c in cats]
    lo, hi = float(np.min(values)), float(np.max(values))
    edges = np.linspace(lo, hi if hi > lo else lo + 1.0, HEATMAP_BINS + 1)
    idx = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, HEATMAP_BINS - 1)
    return idx, [f"{0.5 * (a + b):.3g}" for a, b in zip(edges[:-1], edges[1:])]


def _heatmap(path: Path, study: Study, runs: Sequence[RunSpec], rows: Sequence[dict[str, Any]]) -> str | None:
    axes = list(study.heatmap) if study.heatmap else study.axes[:2]
    if len(axes) < 2:
        return None
    fin = [(run, r) for run, r in zip(runs, rows) if r["status"] not in FINISHED_EXCLUDE]
    if not fin:
        return None
    from pr_sim.experiment.study.person_path import typed

    categorical = {k for k, _ in study.grid} | {k for k, smp in study.random
                                              if smp.kind == "choice" or (smp.kind == "randint" and
                                                                          smp.args[1] - smp.args[0] < HEATMAP_BINS)}
    what = study.heatmap_of
    cells = []
    for k in axes:
        vals = [typed(k, run.values[k]) for run, _ in fin]
        cat = k in categorical or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
        cells.append(_axis_bins(np.array(vals, dtype=object if cat else float), cat))
    (ix, xl), (iy, yl) = cells
    z = np.array([float(r["passed"]) if what == "passed" else _number(r["metrics"].get(what)) for _, r in fin])
    total = np.zeros((len(yl), len(xl)))
    count = np.zeros_like(total)
    for i, j, v in zip(iy, ix, z):
        if math.isfinite(v):
            total[i, j] += v
            count[i, j] += 1
    with np.errstate(invalid="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    im = ax.imshow(mean, origin="lower", aspect="auto", cmap="RdYlGn" if what == "passed" else "viridis",
                   vmin=0.0 if what == "passed" else None, vmax=1.0 if what == "passed" else None)
    for i in range(len(yl)):
        for j in range(len(xl)):
            if count[i, j]:
                ax.text(j, i, f"{mean[i, j]:.2g}\n(n={int(count[i, j])})", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(xl)), xl, rotation=45, ha="right")
    ax.set_yticks(range(len(yl)), yl)
    ax.set_xlabel(axes[0])
    ax.set_ylabel(axes[1])
    label = "pass rate" if what == "passed" else f"mean {what}"
    fig.colorbar(im, ax=ax, label=label)
    ax.set_title(f"{label} over {axes[0]} x {axes[1]} ({len(fin)} runs)")
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)
    return f"{label} over {axes[0]} (x) and {axes[1]} (y)"


def _metric_names(sc: Any, rows: Sequence[dict[str, Any]]) -> list[str]:
    names = [m for m in sc.bounds if m != "status"]
    for m in ("max_abs_roll", "steady_roll_error", "steady_a_y_true", "min_fz", "max_drift"):
        if m not in names:
            names.append(m)
    return names[:HIST_METRICS_MAX]


def _histograms(path: Path, sc: Any, rows: Sequence[dict[str, Any]]) -> list[str]:
    import matplotlib.pyplot as plt

    names = _metric_names(sc, rows)
    fin = _finished(rows)
    cols = 3
    nrow = math.ceil(len(names) / cols)
    fig, axs = plt.subplots(nrow, cols, figsize=(11, 3.0 * nrow), squeeze=False)
    for ax, name in zip(axs.flat, names):
        v = np.array([float(r["metrics"].get(name)) if isinstance(r["metrics"].get(name), (int, float)) else math.nan
                      for r in fin], dtype=float)
        v = v[np.isfinite(v)]
        if len(v):
            ax.hist(v, bins=min(40, max(5, len(v) // 5)), color="tab:blue", alpha=0.8)
        for op, lim in (sc.bounds.get(name) or {}).items():
            if op in ("max", "min"):
                ax.axvline(lim, color="tab:red", ls="--")
            elif op == "abs_max":
                ax.axvline(lim, color="tab:red", ls="--")
                ax.axvline(-lim, color="tab:red", ls="--")
        ax.set_title(f"{name} (n={len(v)})", fontsize=9)
    for ax in list(axs.flat)[len(names):]:
        ax.axis("off")
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, dpi=100, format="png"))
    plt.close(fig)
    return names


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)


def write_report(out: Path, study: Study, sc: Any, runs: Sequence[RunSpec], rows: Sequence[dict[str, Any]]) -> None:
    """``report.md``, ``metrics.png`` and ``heatmap.png`` in ``out``."""
    fin = _finished(rows)
    k, n = sum(bool(r["passed"]) for r in fin), len(fin)
    lo, hi = wilson(k, n)
    lines = [f"# Study report: {study.scenario}", "", study.description or "", "",
             f"{len(runs)} run(s) planned, {n} finished, {len(rows) - n} interrupted or not run.", "",
             f"**Pass rate: {k}/{n} = {k / n:.1%}** (Wilson 95 % interval {lo:.1%} to {hi:.1%})" if n else
             "**Pass rate: no finished runs**", "", "| bound | passed | rate |", "|---|---|---|"]
    per: dict[str, list[bool]] = {}
    for r in fin:
        for c in r.get("checks", []):
            per.setdefault(f"{c['metric']} {c['op']} {c['limit']}", []).append(bool(c["pass"]))
    for name, oks in per.items():
        lines.append(f"| {name} | {sum(oks)}/{len(oks)} | {sum(oks) / len(oks):.1%} |")
    statuses: dict[str, int] = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    lines += ["", "Statuses: " + ", ".join(f"{s} {c}" for s, c in sorted(statuses.items())), "",
              "Axes: " + ", ".join([f"{k} grid {list(v)}" for k, v in study.grid] +
                                   [f"{k} ~ {s}" for k, s in study.random]) +
              f"; study seed {study.study_seed}, {study.samples} sample(s) per grid point." +
              (f" Each sample's path drawn by [person_path] {study.person_path.to_json()}."
               if study.person_path is not None else "") +
              (" Bounds: the study's [bounds]." if study.bounds is not None else ""), ""]
    names = _histograms(out / "metrics.png", sc, rows)
    lines += ["## Distributions", "", f"![metrics](metrics.png)", "", "Metrics: " + ", ".join(names)
              + " (dashed: the scenario's bounds).", ""]
    hm = _heatmap(out / "heatmap.png", study, runs, rows)
    if hm:
        lines += ["## Heat map", "", f"![heat map](heatmap.png)", "", hm + ".", ""]
    from pr_sim.experiment.study.bands import band_lines

    lines += band_lines(study, runs, rows, FINISHED_EXCLUDE)
    lines += _worst(study, runs, rows)
    text = "\n".join(lines) + "\n"
    atomic_write(out / "report.md", lambda p: p.write_text(text, encoding="utf-8"))


def _rank(item: tuple[RunSpec, dict[str, Any]]) -> tuple:
    """Worst first: highest score; among runs that did not end ok, the earliest end, then the largest roll."""
    run, r = item
    m = r.get("metrics") or {}
    t_end = m.get("t_end") if isinstance(m.get("t_end"), (int, float)) else math.inf
    roll = m.get("max_abs_roll") if isinstance(m.get("max_abs_roll"), (int, float)) else 0.0
    return (-score(r), t_end if r["status"] != Status.OK else 0.0, -(roll if math.isfinite(roll) else 0.0), run.index)


def _worst(study: Study, runs: Sequence[RunSpec], rows: Sequence[dict[str, Any]]) -> list[str]:
    fin = [(run, r) for run, r in zip(runs, rows) if r["status"] not in FINISHED_EXCLUDE]
    fin.sort(key=_rank)
    lines = [f"## Worst {min(study.worst, len(fin))} run(s)", "",
             "Score: the largest bound utilisation (> 1: a bound failed; inf: the run did not end ok).", "",
             "| run | " + " | ".join(study.axes) + " | status | score | failed bounds |",
             "|---|" + "---|" * len(study.axes) + "---|---|---|"]
    cmds = []
    for run, r in fin[:study.worst]:
        failed = "; ".join(f"{c['metric']}={_fmt(c['value'])} ({c['op']} {c['limit']})"
                           for c in r.get("checks", []) if not c["pass"])
        if r["status"] != Status.OK:  # its metrics are NaN: say how it ended
            failed = f"{r['status']}: {r.get('reason', '')}"
        lines.append(f"| {run.name} | " + " | ".join(_fmt(run.values[k]) for k in study.axes) +
                     f" | {r['status']} | {score(r):.3g} | {failed or r.get('reason', '')} |")
        cmds.append(f"{run.name}: {replay_command(study, run)}")
    if cmds:
        lines += ["", "Replay one alone (or `pr-sim replay OUT/RUN`):", "", "```"] + cmds + ["```"]
    return lines
