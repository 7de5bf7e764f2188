"""The benchmark's figures (from :func:`pr_sim.bench.run.run_bench`) as text tables."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def table(head: Sequence[str], body: Sequence[Sequence[str]], left: int = 1) -> str:
    """Columns padded to their widest cell: the first ``left`` left-aligned, the others right-aligned."""
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]

    def fmt(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(w) if i < left else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))

    return "\n".join([fmt(head), fmt(["-" * w for w in widths]), *(fmt(b) for b in body)])


def _load(la: Any) -> str:
    """The load averages, or n/a."""
    return " ".join(f"{x:.2f}" for x in la) if la else "n/a"


def _header(res: dict[str, Any]) -> list[str]:
    """What was measured, and on which machine."""
    m = res["machine"]
    return [f"pr-sim bench: {res['scenario']}, {res['control_steps']} control steps "
            f"({res['sim_time_s']:.3f} s simulated, {res['physics_substeps']} physics substep(s) of "
            f"{res['physics_timestep_s'] * 1e3:g} ms), median of {res['repeat']} repetition(s)",
            f"{m['cpu_count']} CPU(s) {m['cpu']}; {m['platform']}; Python {m['python']}; MuJoCo {m['mujoco']}; "
            f"{m['date']}; load average {_load(m.get('load_average'))}", ""]


def _rows(res: dict[str, Any]) -> list[str]:
    """The rows, then what they ran on, the parts of the full row, the rollout and the replay check."""
    body = []
    for r in res["rows"]:
        us, rtf = r["us_per_step"], r["real_time_factor"]
        pr = r.get("ratio_per_round") or {"min": r["ratio_to_bare"], "max": r["ratio_to_bare"]}
        body.append([r["name"], f"{us['median']:.2f}", f"{us['min']:.2f}-{us['max']:.2f}",
                     f"{rtf['median']:.1f}", f"{rtf['min']:.1f}-{rtf['max']:.1f}", f"{r['ratio_to_bare']:.2f}",
                     f"{pr['min']:.2f}-{pr['max']:.2f}"])
    lines = [table(["row", "us/step", "min-max", "real-time x", "min-max", "x bare", "per round"], body)]
    fast = res["rows"][2]
    if fast.get("engine") != "compiled":
        lines.append(f"\nthe compiled rows ran the Python path: {fast.get('engine_note', '')} "
                     "(the Python loop row is this controller's cost)")
    else:
        lines.append(f"\ncompiled rows: {fast.get('engine_note', '')}")
    kr = res.get("kernel") or {}
    if kr:
        how = "compiled in this process" if kr["compiled"] else "loaded from the cache"
        lines.append(f"the kernel: {how} (first compiled run, load included: {kr['first_run_s']:.2f} s; "
                     f"cache {kr['cache_dir']})")
    full = res["rows"][3]
    tm, rec = full.get("truth_metrics_s"), full.get("recording_only_s")
    if tm and rec:
        steps = res["control_steps"]
        lines.append(f"of the full row: truth, metrics and checks {tm['median'] * 1e6 / steps:.2f} us/step, "
                     f"recording (record_runs) {rec['median'] * 1e6 / steps:.2f} us/step")
    b = [r for r in res["rows"] if r.get("threads")]
    if b:
        how = f" ({b[0]['method']})" if b[0].get("method") else ""
        lines.append(f"batch rows: {b[0]['robots']} robots (seeds 0-{b[0]['robots'] - 1}) stepped together on "
                     f"1 and 2 threads{how}; per robot-step")
    fl = res.get("loop_physics")
    if fl:
        lines.append(f"the loop's physics calls alone (compiled: mj_step2, mj_step1, mj_forwardSkip, "
                     f"mj_objectAcceleration; the floor): {fl['us_per_step']['median']:.2f} us/step, "
                     f"{fl['ratio_to_bare']:.2f} x bare")
    ro = res.get("bare_rollout")
    if ro:
        lines.append(f"bare physics in C (mujoco.rollout, no Python per step): {ro['us_per_step']['median']:.1f} "
                     f"us/step, {ro['real_time_factor']['median']:.0f}x real time")
    b0 = res["rows"][0]
    lines.append(f"bare physics replays the closed loop's controls ({b0['replay']}); final qpos deviation "
                 f"{b0['replay_max_qpos_deviation']:.3g}")
    return lines


def _startup(su: dict[str, Any]) -> list[str]:
    """Fixed start-up of pr-sim run, a whole run, fresh interpreters, the first prepare() and its parts [ms]."""
    body = []
    fx = su.get("fixed_run_s")
    if fx:
        body.append(["fixed start-up of pr-sim run (wall - loop, with outputs)", f"{fx['median'] * 1e3:.0f}",
                     f"{fx['min'] * 1e3:.0f}-{fx['max'] * 1e3:.0f}"])
    e2e = su.get("end_to_end_s")
    if e2e:
        body.append(["whole pr-sim run of the scenario (end to end)", f"{e2e['median'] * 1e3:.0f}",
                     f"{e2e['min'] * 1e3:.0f}-{e2e['max'] * 1e3:.0f}"])
    for r in su.get("subprocess", []):
        w = r["wall_s"]
        body.append([f"fresh python: {r['name']}", f"{w['median'] * 1e3:.0f}", f"{w['min'] * 1e3:.0f}-{w['max'] * 1e3:.0f}"])
    body.append(["first prepare() in the process (lazy imports)", f"{su['first_prepare_s'] * 1e3:.0f}", ""])
    for k, w in su["prepare"].items():
        body.append([f"prepare(): {k}" if not k.startswith("total") and not k.startswith("controller reset")
                     else k, f"{w['median'] * 1e3:.1f}", f"{w['min'] * 1e3:.1f}-{w['max'] * 1e3:.1f}"])
    return ["", "start-up", table(["what", "ms", "min-max"], body)]


def _profile(res: dict[str, Any]) -> list[str]:
    """The attribution profile's parts, with their share of the loop."""
    pf = res["profile"]
    total = next((p["us_per_step"] for p in pf["parts"] if p["part"].startswith("loop total")), None)
    lines = ["", f"profile of the closed loop (timing wrappers, their cost "
                 f"{pf['wrapper_cost_ns']['inside'] + pf['wrapper_cost_ns']['outside']:.0f} ns/call subtracted; "
                 f"median of {pf['runs']} run(s))"]
    body = []
    for p in pf["parts"]:
        share = f"{100 * p['us_per_step'] / total:.0f} %" if total and "after the run" not in p["part"] \
            and not p["part"].startswith("loop total") else ""
        cps = f"{p['calls_per_step']:g}" if p.get("calls_per_step") else ""
        body.append([p["part"], f"{p['us_per_step']:.2f}", share, cps])
    lines.append(table(["part", "us/step", "of loop", "calls/step"], body))
    est = pf.get("bookkeeping_estimate")
    if est:
        lines.append("of the bookkeeping, by a micro-benchmark of the same assignments: "
                     + "; ".join(f"{k} {v:.2f} us" for k, v in est.items()))
    lines.append(f"(the uninstrumented Python loop: {res['rows'][1]['us_per_step']['median']:.1f} us/step)")
    return lines


def _cprofile(rows: list[dict[str, Any]]) -> list[str]:
    """The cProfile table."""
    body = [[r["function"], f"{r['own_us_per_step']:.2f}", f"{r['cum_us_per_step']:.2f}", f"{r['calls_per_step']:g}"]
            for r in rows]
    return ["", "cProfile of one closed loop (own time; inflated by the profiler's cost per call)",
            table(["function", "own us/step", "cum us/step", "calls/step"], body)]


def _targets(res: dict[str, Any]) -> list[str]:
    """Issue 17's targets against this machine's medians (min-max), met or not (a machine under load is slower)."""
    full, two = res["rows"][3], res["rows"][5]
    out = ["", "targets (issue 17; the final figures are taken on a quiet machine)"]

    def line(what: str, value: str, ok: bool) -> None:
        out.append(f"  {'met    ' if ok else 'not met'}  {what}: {value}")

    ratio = full["ratio_to_bare"]
    rtf = full["real_time_factor"]
    line("compiled loop + truth, metrics, recording <= 1.8 x bare", f"{ratio:.2f} x", ratio <= 1.8)
    line("... and >= 80 x real time", f"{rtf['median']:.0f} x ({rtf['min']:.0f}-{rtf['max']:.0f})", rtf["median"] >= 80)
    line("batch <= 1.0 x bare per robot-step on 2 threads", f"{two['ratio_to_bare']:.2f} x", two["ratio_to_bare"] <= 1.0)
    e2e = res["startup"].get("end_to_end_s")
    if e2e:
        line(f"a {res['sim_time_s']:g} s pr-sim run {res['scenario']} <= 1.0 s end to end",
             f"{e2e['median']:.2f} s ({e2e['min']:.2f}-{e2e['max']:.2f})", e2e["median"] <= 1.0)
    return out


def format_report(res: dict[str, Any]) -> str:
    """The benchmark as text tables."""
    lines = _header(res) + _rows(res) + _startup(res["startup"]) + _targets(res)
    if res.get("profile"):
        lines += _profile(res)
    if res.get("cprofile"):
        lines += _cprofile(res["cprofile"])
    return "\n".join(lines)
