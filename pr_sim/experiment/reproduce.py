"""`pr-sim reproduce`: every experiment of the paper, its figures and a table of paper against simulation.

Everything in the report is computed from the runs this command makes;
the only numbers typed in are the paper's own (``PAPER``), each with the
place in the paper it comes from.
"""
from __future__ import annotations

import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pr_sim.design.analysis import PAPER as PAPER_MODEL
from pr_sim.io.atomic import atomic_write, write_json


@dataclass(frozen=True)
class Experiment:
    """One run of the reproduction."""

    key: str
    scenario: str
    overrides: tuple[tuple[str, Any], ...]
    label: str


EXPERIMENTS = (
    Experiment("turn1-lateral-accel", "flat-turn", (("roll_controller", "lateral-accel"),), "lateral-accel (proposed)"),
    Experiment("turn1-roll-angle", "flat-turn", (("roll_controller", "roll-angle"),), "roll-angle (conventional)"),
    Experiment("turn2-lateral-accel", "flat-turn-2", (("roll_controller", "lateral-accel"),), "lateral-accel (proposed)"),
    Experiment("turn2-roll-angle", "flat-turn-2", (("roll_controller", "roll-angle"),), "roll-angle (conventional)"),
    Experiment("bump-lateral-accel", "bump", (), "lateral-accel (proposed)"),
    Experiment("bump-locked", "bump-locked", (), "locked roll (no posture actuator)"),
)

# The paper's numbers (section, figure) — the only typed-in values.
PAPER = {
    "zero": (4.95, "III-B-2: unstable zero +sqrt(g/h) of (11), h = 0.4"),
    "turn1_a": (1.67 * 1.6, "IV-A: centripetal acceleration v omega = 1.67 x 1.6 ('0.3 g') in Fig. 8"),
    "turn2_a": (1.39 * 1.06, "IV-A: centripetal acceleration v omega = 1.39 x 1.06 ('0.15 g') in Fig. 9"),
    "bump_max": (0.014, "IV-B: maximum roll on the bump, Fig. 12"),
    "bump_rigid": (0.075, "IV-B: roll without posture actuator, asin(0.03 / d)"),
}


_SHOW_PROGRESS = [True]
"""Whether :func:`_progress` prints (``pr-sim reproduce`` sets it from --progress / --quiet / a terminal)."""


def _progress(msg: str, t0: float) -> None:
    if not _SHOW_PROGRESS[0]:
        return
    print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)


def _run_one(exp: Experiment, out: Path) -> dict[str, Any]:
    """Worker: run one experiment, write its folder, return what the figures and report need."""
    from pr_sim.experiment.outputs import write
    from pr_sim.experiment.runner import execute

    run = execute(exp.scenario, dict(exp.overrides), from_text=False)
    write(run, out / "runs" / exp.key, overwrite=True, recording=True)
    r = run.result
    return {"metrics": run.metrics, "trace": run.trace, "body_pos": r.body_pos, "body_quat": r.body_quat,
            "pose_stride": r.pose_stride}


def run_all(out: Path, workers: int | None = None, t0: float | None = None) -> dict[str, dict[str, Any]]:
    """Run every experiment in parallel processes; results keyed by experiment key."""
    t0 = time.perf_counter() if t0 is None else t0
    workers = workers or os.cpu_count() or 1
    results: dict[str, dict[str, Any]] = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futs = {pool.submit(_run_one, e, out): e for e in EXPERIMENTS}
        for i, (fut, e) in enumerate(futs.items(), 1):
            results[e.key] = fut.result()
            m = results[e.key]["metrics"]
            _progress(f"run {i}/{len(EXPERIMENTS)} {e.key}: {m['status']}, max |roll| {m['max_abs_roll']:.4f} rad", t0)
    return results


def compare_recordings(out: Path, results: dict[str, dict[str, Any]]) -> None:
    """One recording per figure with both variants side by side."""
    from pr_sim.experiment.runner import prepare
    from pr_sim.io.panels import layout_for
    from pr_sim.io.recording import RunRecord, write_recording

    groups = {"fig8-compare.rrd": ("turn1-lateral-accel", "turn1-roll-angle"),
              "fig9-compare.rrd": ("turn2-lateral-accel", "turn2-roll-angle"),
              "fig12-compare.rrd": ("bump-lateral-accel", "bump-locked")}
    by_key = {e.key: e for e in EXPERIMENTS}
    for fname, keys in groups.items():
        recs = []
        for k in keys:
            e, res = by_key[k], results[k]
            sc, params, sim = prepare(e.scenario, dict(e.overrides), from_text=False)
            recs.append(RunRecord(name=k, model=sim.model, t=res["trace"]["t"], body_pos=res["body_pos"],
                                  body_quat=res["body_quat"], pose_stride=res["pose_stride"], trace=res["trace"],
                                  layout=layout_for(f"{fname[:-4]}: {sc.name}", params, sc.bounds, sc.recording)))
        atomic_write(out / fname, lambda p: write_recording(p, recs))


# ------------------------------------------------------------------------------------------ figures

def _savefig(fig: Any, path: Path) -> None:
    atomic_write(path, lambda p: fig.savefig(p, dpi=110, format="png"))


def turn_figure(path: Path, fig_no: int, res_a: dict[str, Any], res_b: dict[str, Any], title: str) -> None:
    """(a) wheel speeds, (b) roll with reference and balance, (c) lateral acceleration; 4 s and 8 s marks."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(12, 9), sharex=True)
    for col, (res, name) in enumerate(((res_a, "lateral-accel (proposed)"), (res_b, "roll-angle (conventional)"))):
        c = res["trace"]
        t = c["t"]
        ax = axes[0][col]
        ax.plot(t, c["wheel_speed_left"], color="tab:red", lw=1, label="left wheel")
        ax.plot(t, c["wheel_speed_right"], color="tab:blue", lw=1, label="right wheel")
        ax.set_ylabel("(a) wheel angular velocity [rad/s]")
        ax.set_title(f"Fig. {fig_no} — {name}")
        ax = axes[1][col]
        ax.plot(t, c["roll_balance"], color="0.75", lw=0.6, label="true balance -atan(a_cg/g)")
        ax.plot(t, c["roll_ref"], color="tab:red", lw=1.2, label="reference (eq. 2)")
        ax.plot(t, c["roll"], color="tab:blue", lw=1.2, label="roll")
        ax.set_ylabel("(b) roll angle [rad]")
        ax = axes[2][col]
        ax.plot(t, c["a_y"], color="tab:blue", lw=0.5, alpha=0.7, label="a_y measured")
        ax.plot(t, _smooth(c["a_y_true"], 200), color="k", lw=1.2, label="a_y true, 0.2 s mean")
        ax.set_ylabel("(c) lateral acceleration [m/s²]")
        ax.set_xlabel("time [s]")
        ax.set_ylim(-2.0, 2.0)
        for a in axes[:, col]:
            for tm in (4.0, 8.0):
                a.axvline(tm, color="k", ls=":", lw=0.8)
            a.grid(True, lw=0.3)
            a.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def bump_figure(path: Path, res_a: dict[str, Any], res_b: dict[str, Any]) -> None:
    """Fig. 12: roll and lateral acceleration over the bump, 1.0 s and 3.5 s marks, locked robot beside."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for col, (res, name) in enumerate(((res_a, "lateral-accel (proposed)"),
                                       (res_b, "locked roll (no posture actuator)"))):
        c = res["trace"]
        t = c["t"]
        ax = axes[0][col]
        ax.plot(t, c["roll"], color="tab:blue", lw=1.2, label="roll")
        ax.axhline(0.075, color="tab:red", ls="--", lw=0.8, label="asin(0.03 / d) = 0.075 rad")
        ax.set_ylabel("(a) roll angle [rad]")
        ax.set_title(f"Fig. 12 — {name}")
        ax = axes[1][col]
        ax.plot(t, c["a_y"], color="tab:blue", lw=0.5, alpha=0.7, label="a_y measured")
        ax.plot(t, _smooth(c["a_y_true"], 50), color="k", lw=1.0, label="a_y true, 0.05 s mean")
        ax.set_ylabel("(b) lateral acceleration [m/s²]")
        ax.set_xlabel("time [s]")
        for a in axes[:, col]:
            for tm in (1.0, 3.5):
                a.axvline(tm, color="k", ls=":", lw=0.8)
            a.grid(True, lw=0.3)
            a.legend(loc="best", fontsize=8)
    fig.suptitle("Fig. 12: left wheel over a 0.03 m slope, plateau and edge at 1.11 m/s (on it 1.0 s to 3.5 s)")
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    k = np.ones(n) / n
    return np.convolve(x, k, mode="same")


def nyquist_fig7(path: Path, t0: float) -> dict[str, Any]:
    """Fig. 7 from the linearised MuJoCo plant and from the paper's model; returns the analysis."""
    from pr_sim.design import analysis as an

    from pr_sim.experiment.plants import plant_cases

    cases = plant_cases(include_mujoco=True)
    cases = [c for c in cases if c.name in ("paper", "mujoco_straight", "mujoco_turn")]
    result = an.analyse(cases=cases)
    from pr_sim.controllers.roll_lateral_accel import LateralAccelParams
    from dataclasses import replace

    params = LateralAccelParams()
    panels = {}
    titles = {"paper": "Fig. 7 — paper's 1-DOF model (eq. 13)", "mujoco_straight": "Fig. 7 — MuJoCo, straight 1.67 m/s",
              "mujoco_turn": "Fig. 7 — MuJoCo, steady turn 1"}
    for case in cases:
        kd = case.robot.imu_height if params.k is None else params.k
        panels[titles[case.name]] = tuple(an.open_loop(case.params(replace(params, k=k)), case.robot, case.plant)
                                          for k in (kd, 0.0))
    an.nyquist_figure(panels, path)
    _progress("Fig. 7 Nyquist analysis done", t0)
    return result


# ------------------------------------------------------------------------------------------ report

def _f(x: float, nd: int = 3) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def report_rows(analysis: dict[str, Any], results: dict[str, dict[str, Any]]) -> list[tuple[str, str, str, str]]:
    """(quantity, paper, simulation, comment) rows, all simulation values from this run."""
    from pr_sim.design import analysis as an

    rows: list[tuple[str, str, str, str]] = []
    z = an.unstable_zero(0.0)
    rows.append(("unstable zero of (11), h = 0.40 m [rad/s]", f"+{PAPER['zero'][0]:.2f}", f"+{z:.3f}",
                 "same (sqrt(g/h))"))
    zk = an.unstable_zero(0.3)
    rows.append(("zero of (13) with k = 0.3 m [rad/s]", "moves up (sqrt(g/(h-k)))", f"+{zk:.2f}",
                 "k = 0.4 = h sends it to infinity (eq. 14)"))
    loops = analysis["loops"]
    for case, name in (("paper", "paper's model"), ("mujoco_straight", "MuJoCo, straight"),
                       ("mujoco_turn", "MuJoCo, turn 1")):
        for lab, k_text, paper in (("derived", "k = 0.4", "stable (blue)"), ("k0", "k = 0", "unstable (red)")):
            e = loops.get(f"{case}/{lab}")
            if e is None:
                continue
            verdict = "stable" if e["stable"] else "unstable"
            extra = f", PM {e['pm_deg']:.0f} deg, GM {e['gm_up_db']:.1f}/{e['gm_down_db']:.1f} dB" if e["stable"] else ""
            rows.append((f"Nyquist verdict, {k_text}, {name}", paper,
                         f"{verdict} (N = {e['encirclements_N']:+d}, P = {e['open_loop_unstable_P']}{extra})",
                         "" if (verdict == "stable") == (lab == "derived") else "DIFFERS"))
    for key, label, a_key in (("turn1", "turn 1 (1.67 m/s, 1.6 rad/s)", "turn1_a"),
                              ("turn2", "turn 2 (1.39 m/s, 1.06 rad/s)", "turn2_a")):
        la, ra = results[f"{key}-lateral-accel"]["metrics"], results[f"{key}-roll-angle"]["metrics"]
        a_paper = PAPER[a_key][0]
        rows.append((f"{label}: centripetal acceleration [m/s^2]", f"{a_paper:.2f} (v omega)",
                     f"{la['steady_a_cg']:.3f} at the cg", "the cg moves inward by h sin(abs roll): omega^2 (R - h sin(abs roll))"))
        rows.append((f"{label}: steady a_y, proposed loop [m/s^2]", "0 (controlled to zero)",
                     _f(la["steady_a_y_true"], 4), ""))
        rows.append((f"{label}: steady roll, proposed loop [rad]", f"{-math.atan(a_paper / PAPER_MODEL.g):.3f} (eq. 3 with v omega)",
                     f"{la['steady_roll']:.4f} (balance {la['steady_roll_balance']:.4f})",
                     "leans to the true balance -atan(a_cg/g), not eq. 3: the 'small steady error' of Fig. 8(b)"))
        rows.append((f"{label}: steady roll, roll-angle loop [rad]", "follows eq. (2)",
                     f"{ra['steady_roll']:.4f} (ref {ra['steady_roll_ref']:.4f})", ""))
        rows.append((f"{label}: steady a_y, roll-angle loop [m/s^2]", "not zero (error of eq. 2)",
                     _f(ra["steady_a_y_true"], 4), "leans too far: eq. (2) ignores the cg's inward shift"))
    b, bl = results["bump-lateral-accel"]["metrics"], results["bump-locked"]["metrics"]
    rows.append(("bump: max abs(roll), proposed loop [rad]", f"{PAPER['bump_max'][0]:.3f}", f"{b['max_abs_roll']:.4f}",
                 "" if b["max_abs_roll"] <= 0.02 else "larger: see README, 'The bump'"))
    rows.append(("bump: roll on the plateau, proposed loop [rad]", "about 0", _f(b["window_mean_abs_roll"], 4),
                 "mean abs(roll) from 2.5 s to 3.4 s"))
    rows.append(("bump: max abs(roll) without posture actuator [rad]", f"{PAPER['bump_rigid'][0]:.3f}",
                 f"{bl['max_abs_roll']:.4f}", "the rigid axle tilts by asin(0.03 / d) plus tyre and impact dynamics"))
    return rows


def write_report(path: Path, rows: list[tuple[str, str, str, str]], results: dict[str, dict[str, Any]],
                 elapsed: float) -> str:
    lines = ["# pr-sim reproduction of the paper", "",
             "Generated by `pr-sim reproduce`; every simulation value comes from the runs of this invocation.", "",
             "| quantity | paper | simulation | comment |", "|---|---|---|---|"]
    lines += [f"| {q} | {p} | {s} | {c} |" for q, p, s, c in rows]
    lines += ["", "Runs (status, max |roll|):", ""]
    for e in EXPERIMENTS:
        m = results[e.key]["metrics"]
        lines.append(f"- `{e.key}` ({e.scenario}, {e.label}): {m['status']}, {m['max_abs_roll']:.4f} rad — "
                     f"`runs/{e.key}/recording.rrd`")
    lines += ["", f"Wall time: {elapsed:.0f} s.", ""]
    text = "\n".join(lines)
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))
    return text


def reproduce(out: Path, workers: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Run everything into ``out``; return the rows and results (``progress``: stage lines on stderr)."""
    _SHOW_PROGRESS[0] = progress
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    _progress(f"running {len(EXPERIMENTS)} experiments on {workers or os.cpu_count()} workers", t0)
    results = run_all(out, workers, t0)
    analysis = nyquist_fig7(out / "fig7-nyquist.png", t0)
    write_json(out / "analysis.json", analysis)
    turn_figure(out / "fig8-turn.png", 8, results["turn1-lateral-accel"], results["turn1-roll-angle"],
                "Fig. 8: left turn at 1.67 m/s, 1.6 rad/s (turn command from 4 s, steady from 8 s)")
    turn_figure(out / "fig9-turn.png", 9, results["turn2-lateral-accel"], results["turn2-roll-angle"],
                "Fig. 9: left turn at 1.39 m/s, 1.06 rad/s (turn command from 4 s, steady from 8 s)")
    bump_figure(out / "fig12-bump.png", results["bump-lateral-accel"], results["bump-locked"])
    _progress("figures written", t0)
    compare_recordings(out, results)
    _progress("side-by-side recordings written", t0)
    rows = report_rows(analysis, results)
    text = write_report(out / "report.md", rows, results, time.perf_counter() - t0)
    _progress(f"report written to {out / 'report.md'}", t0)
    return {"rows": rows, "results": results, "report": text}
