"""The baggage envelope: each manoeuvre x baggage mass x cg height (x lateral offset), pass or fail.

A point is one run of a manoeuvre's scenario with the baggage as a ``[[payload]]`` box resting on the
carrier from t = 0; manoeuvre ``turn-load`` (scenario flat-turn-load) adds 10 kg at 0.6 m loaded at 9 s
and unloaded at 13 s in the steady turn, on top of that baggage.
It *holds* when every bound of :data:`CRITERIA` is met (issue 13, "Every point holds").

    python -m pr_sim.experiment.envelope --out envelope/            # the README's map (2 processes)
    python -m pr_sim.experiment.envelope --out e/ --masses 0,20 --heights 0.3,0.8 --jobs 1
"""
from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

MANOEUVRES: dict[str, str] = {
    "standing": "stand-still",
    "straight": "straight",
    "turn-1": "flat-turn",
    "turn-2": "flat-turn-2",
    "bump": "bump",
    "turn-load": "flat-turn-load",
}
"""Manoeuvre name -> scenario."""
CONFIGURATIONS: dict[str, dict[str, Any]] = {
    "lateral-accel": {"roll_controller": "lateral-accel", "wip_design": "nominal", "yaw_rate_gain": 1.0},
    "baggage": {"roll_controller": "lateral-accel-adaptive", "wip_design": "scheduled", "yaw_rate_gain": 0.5,
                "yaw_controller": "heading"},
}
"""Controller configuration name -> parameters: the paper's loop as printed (with the nominal C_WIP and C_omega)
and the one for baggage (the adaptive C_roll, the C_WIP scheduled on its load estimate, C_omega's rate gain
halved, with the heading hold of controllers/yaw_heading.py: on the bump's far edge it halves the yaw kick,
-2.8 -> -1.0 rad/s with 20 kg at 0.8 m, offset +0.05 m; docs/baggage.md section 4b), side by side."""
CONTROLLERS = tuple(CONFIGURATIONS)
LABELS = {"lateral-accel": "lateral-accel (paper)", "baggage": "adaptive + scheduled C_WIP"}
MASSES = (0.0, 5.0, 10.0, 15.0, 20.0)
HEIGHTS = (0.3, 0.55, 0.8)

CRITERIA = (
    ("no fall, not on the roll stop", "unstable", "equals", False),
    ("steady |a_y| <= 0.05 m/s^2", "steady_a_y_cg_true", "abs_max", 0.05),
    ("steady roll within 0.01 rad of balance", "steady_roll_error", "abs_max", 0.01),
    ("steady roll std <= 0.005 rad", "steady_roll_std", "max", 0.005),
    ("the manoeuvre as commanded (steady v and omega within 10 %)", "steady_omega_error", "rel_max", 0.1),
    ("after a load/unload |roll - balance| <= 0.05 rad", "load_transient_max", "max", 0.05),
    ("back within 0.01 rad in 1.5 s", "load_recovery_time", "max", 1.5),
)
"""(what, metric, op, limit); the load criteria apply only where the run has load events after t = 0.

a_y is judged where the baggage is: the specific force at the loaded upper body's cg (``steady_a_y_cg_true``),
the issue's "the baggage feels no sideways force". At the IMU (0.40 m above the roll axis, ``steady_a_y_true``,
reported in every row) the bound and "roll within 0.01 rad of the balance" cannot both hold with the cg raised
by baggage: in turn 1 the two points' specific forces differ by omega^2 (h_cg - l) sin(phi) cos(phi), 0.11-0.15
m/s^2 at 15-20 kg / 0.8 m (docs/baggage.md). Without baggage the two are the same point.

The manoeuvre check is not among the issue's bounds; it is there because a point where the robot did not
perform the manoeuvre says nothing: with 15 kg at 0.3 m or 20 kg at 0.8 m the yaw loop's wheel-slip check
locks up in turn 1 and the robot drives straight on (omega ~ 0 against 1.6 rad/s), which every roll bound
then passes trivially (docs/baggage.md)."""


def failures(m: dict[str, Any]) -> list[str]:
    """The criteria a run's metrics miss (empty: the point holds)."""
    out = []
    for what, key, op, lim in CRITERIA:
        if key.startswith("load_") and not m.get("load_events"):
            continue
        v = m.get(key, math.nan)
        if op == "rel_max":  # v and omega errors, each only where its reference is not 0 (nan: not commanded)
            errs = [m.get(k, math.nan) for k in ("steady_v_error", "steady_omega_error")]
            ok = all(abs(e) <= lim for e in errs if isinstance(e, float) and math.isfinite(e))
        elif op == "equals":
            ok = v == lim
        elif not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            ok = False
        else:
            ok = (abs(v) if op == "abs_max" else v) <= lim
        if not ok:
            out.append(what)
    return out


def point(manoeuvre: str, controller: str, mass: float, height: float, offset_y: float = 0.0) -> dict[str, Any]:
    """Run one point; its verdict and the numbers the map shows.

    ``controller``: a name of :data:`CONFIGURATIONS`, or any roll controller's name (with the scenario's C_WIP).
    """
    from pr_sim.experiment.runner import execute
    from pr_sim.experiment.scenario import Scenario, load

    base = load(MANOEUVRES[manoeuvre])
    payload = [dict(e) for e in _asdicts(base.payload)]
    if mass > 0:  # resting there from the start (turn-load: under the 10 kg loaded at 9 s and unloaded at 13 s)
        payload.insert(0, {"t": 0.0, "mass": mass, "height": height, "offset_y": offset_y})
    sc = Scenario(f"{base.name}-bag", base.description, params=dict(base.params), bounds=dict(base.bounds),
                  payload=payload, terrain=base.terrain, disturbances=base.disturbances)
    run = execute(sc, dict(CONFIGURATIONS.get(controller, {"roll_controller": controller})), from_text=False)
    m = run.metrics
    tr = run.trace
    # the colour: max |roll - balance| over the steady window and after each load or unload
    err = max((v for v in (m["steady_max_balance_error"], m["load_transient_max"])
               if isinstance(v, float) and math.isfinite(v)), default=math.nan)
    fails = failures(m)
    steady = tr["t"] >= float(run.params["steady_start"]) - 1e-9
    return {"manoeuvre": manoeuvre, "controller": controller, "mass": mass, "height": height, "offset_y": offset_y,
            "holds": not fails, "fails": "; ".join(fails), "status": str(getattr(m["status"], "value", m["status"])),
            "max_balance_error": err, "steady_roll_error": m["steady_roll_error"],
            "steady_roll_std": m["steady_roll_std"], "steady_a_y_true": m["steady_a_y_true"],
            "load_transient_max": m["load_transient_max"], "load_recovery_time": m["load_recovery_time"],
            "steady_a_y_cg_true": m["steady_a_y_cg_true"], "cg_height": m["cg_height"],
            "steady_roll": _steady_mean(tr, "roll", steady), "steady_omega": _steady_mean(tr, "omega", steady),
            "J": m["roll_inertia"], "J_hat": _steady_mean(tr, "J_hat", steady),
            "J_hat_end": float(tr["J_hat"][-1]) if "J_hat" in tr.keys() else math.nan,
            "Mh": m["upper_mass"] * m["cg_height"], "Mh_hat": _steady_mean(tr, "Mh_hat", steady),
            "max_abs_tau_roll": float(abs(tr["tau_roll"]).max()) if "tau_roll" in tr.keys() else math.nan,
            "max_abs_roll": float(abs(tr["roll"]).max())}


def _steady_mean(tr: Any, name: str, steady: Any) -> float:
    """Mean of trace column ``name`` over the steady window (nan without the column or the window): the
    estimate the schedule settles on; the last sample alone swung by up to 10 % within the run's last second."""
    if name not in tr.keys() or not steady.any():
        return math.nan
    return float(tr[name][steady].mean())


def _asdicts(events: Sequence[Any]) -> list[dict[str, Any]]:
    from dataclasses import asdict

    return [asdict(e) for e in events]


def _point(args: tuple[Any, ...]) -> dict[str, Any]:
    return point(*args)


def sweep(manoeuvres: Sequence[str] = tuple(MANOEUVRES), controllers: Sequence[str] = CONTROLLERS,
          masses: Sequence[float] = MASSES, heights: Sequence[float] = HEIGHTS, jobs: int = 2,
          offsets: Sequence[float] = (0.0,)) -> list[dict[str, Any]]:
    """Every point of the grid (height and offset are irrelevant without baggage: mass 0 is run once per
    manoeuvre and controller, with the first offset)."""
    todo = [(mv, c, m, h, y) for mv in manoeuvres for c in controllers for y in offsets for m in masses
            for h in heights if m > 0 or (h == heights[0] and y == offsets[0])]
    if jobs <= 1:
        rows = [_point(a) for a in todo]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            rows = list(pool.map(_point, todo))
    out = []
    for r in rows:  # mass 0: the same run for every height and offset
        hs, ys = (heights, offsets) if r["mass"] == 0 else ((r["height"],), (r["offset_y"],))
        out += [{**r, "height": h, "offset_y": y} for h in hs for y in ys]
    return out


def table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table: one row per manoeuvre x controller x mass, one column per height (max |roll - balance|)."""
    heights = sorted({r["height"] for r in rows})
    lines = ["| manoeuvre | controller | mass [kg] | " + " | ".join(f"h = {h:g} m" for h in heights) + " |",
             "|---|---|---|" + "---|" * len(heights)]
    keys = sorted({(r["manoeuvre"], r["controller"], r.get("offset_y", 0.0), r["mass"]) for r in rows},
                  key=lambda k: (list(MANOEUVRES).index(k[0]) if k[0] in MANOEUVRES else 99, k[1], k[2], k[3]))
    for mv, c, y, m in keys:
        cells = []
        for h in heights:
            r = next((x for x in rows if (x["manoeuvre"], x["controller"], x.get("offset_y", 0.0), x["mass"],
                                          x["height"]) == (mv, c, y, m, h)), None)
            if r is None:
                cells.append("")
            elif r["holds"]:
                cells.append(f"ok {r['max_balance_error']:.3f}")
            else:
                cells.append(f"**FAIL** {r['status'] if r['status'] != 'ok' else _short(r['fails'])}"
                             + (f" {r['max_balance_error']:.3f}" if math.isfinite(r["max_balance_error"]) else ""))
        lines.append(f"| {mv} | {_label(c, y)} | {m:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _label(controller: str, offset_y: float) -> str:
    """A controller's name, with the baggage's lateral offset when it is not 0."""
    return controller if not offset_y else f"{controller}, offset {offset_y:+g} m"


def _short(fails: str) -> str:
    words = {"manoeuvre": "no-turn", "steady |a_y|": "a_y", "steady roll within": "roll", "std": "std", "after a load": "transient",
             "back within": "recovery", "no fall": "stop"}
    return ",".join(v for k, v in words.items() if k in fails)


def heat_map(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """PNG: one panel per manoeuvre x controller, mass x height cells coloured by max |roll - balance|."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    mvs = [m for m in MANOEUVRES if any(r["manoeuvre"] == m for r in rows)]
    ctls = sorted({(r["controller"], r.get("offset_y", 0.0)) for r in rows},
                  key=lambda k: (list(CONTROLLERS).index(k[0]) if k[0] in CONTROLLERS else 99, k[1]))
    masses = sorted({r["mass"] for r in rows})
    heights = sorted({r["height"] for r in rows})
    fig, axes = plt.subplots(len(ctls), len(mvs), figsize=(2.3 * len(mvs) + 1.5, 2.6 * len(ctls) + 0.4), squeeze=False,
                             layout="constrained")
    norm = matplotlib.colors.LogNorm(vmin=1e-3, vmax=0.5)
    im = None
    for i, (c, y) in enumerate(ctls):
        for j, mv in enumerate(mvs):
            ax = axes[i][j]
            z = np.full((len(heights), len(masses)), np.nan)
            mine = [r for r in rows if r["manoeuvre"] == mv and r["controller"] == c and r.get("offset_y", 0.0) == y]
            for r in mine:
                v = r["max_balance_error"]
                z[heights.index(r["height"]), masses.index(r["mass"])] = v if math.isfinite(v) else 0.5
            im = ax.imshow(z, origin="lower", cmap="viridis_r", norm=norm, aspect="auto")
            for r in mine:
                px, py = masses.index(r["mass"]), heights.index(r["height"])
                ax.text(px, py, "ok" if r["holds"] else ("fell" if r["status"] == "fell" else "x"),
                        ha="center", va="center", fontsize=8, color="white" if r["holds"] else "red",
                        fontweight="bold")
            ax.set_xticks(range(len(masses)), [f"{m:g}" for m in masses], fontsize=7)
            ax.set_yticks(range(len(heights)), [f"{h:g}" for h in heights], fontsize=7)
            ax.set_title(f"{mv}\n{LABELS.get(c, c)}" + (f", y {y:+g} m" if y else ""), fontsize=8)
            if j == 0:
                ax.set_ylabel("cg height [m]", fontsize=8)
            if i == len(ctls) - 1:
                ax.set_xlabel("baggage [kg]", fontsize=8)
    fig.colorbar(im, ax=axes, shrink=0.8, label="max |roll - balance|, steady window and after loads [rad] (fell: 0.5)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pr_sim.experiment.envelope", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("envelope"))
    ap.add_argument("--masses", default=",".join(f"{m:g}" for m in MASSES))
    ap.add_argument("--heights", default=",".join(f"{h:g}" for h in HEIGHTS))
    ap.add_argument("--manoeuvres", default=",".join(MANOEUVRES))
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--offsets", default="0", help="lateral offsets of the baggage's cg [m], comma-separated")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    rows = sweep(a.manoeuvres.split(","), a.controllers.split(","), [float(x) for x in a.masses.split(",")],
                 [float(x) for x in a.heights.split(",")], a.jobs, [float(x) for x in a.offsets.split(",")])
    a.out.mkdir(parents=True, exist_ok=True)
    import csv

    with open(a.out / "envelope.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (a.out / "envelope.md").write_text(table(rows))
    heat_map(rows, a.out / "envelope.png")
    held = {c: sum(r["holds"] for r in rows if r["controller"] == c) for c in {r["controller"] for r in rows}}
    n = {c: sum(1 for r in rows if r["controller"] == c) for c in held}
    print("; ".join(f"{c}: {held[c]}/{n[c]} points hold" for c in sorted(held)))
    print(f"wrote {a.out / 'envelope.png'}, {a.out / 'envelope.md'}, {a.out / 'envelope.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
