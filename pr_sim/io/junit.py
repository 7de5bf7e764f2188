"""JUnit XML for `pr-sim check`: one test case per scenario, one failure per failed bound.

The layout is the common JUnit one (``testsuites`` > ``testsuite`` >
``testcase`` > ``failure``) that CI systems (GitHub Actions test reporters,
GitLab, Jenkins) read. Each failure's ``message`` names the bound and the
measured value; a run that ended early (fell, diverged, ...) also gets its
status as a failure of the implicit bound ``status equals ok``.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from typing import Any


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def bound_text(check: Mapping[str, Any]) -> str:
    """'steady_a_y_true abs_max 0.05: measured -0.2737'."""
    return f"{check['metric']} {check['op']} {_fmt(check['limit'])}: measured {_fmt(check['value'])}"


def junit_xml(results: Sequence[Mapping[str, Any]], suite: str = "pr-sim check") -> str:
    """The report of ``results`` (each: scenario, checks, status, reason, wall_s, seed, verdict)."""
    failures = sum(any(not c["pass"] for c in r["checks"]) for r in results)
    total_time = sum(float(r.get("wall_s") or 0.0) for r in results)
    root = ET.Element("testsuites", name=suite, tests=str(len(results)), failures=str(failures),
                      errors="0", time=f"{total_time:.3f}")
    ts = ET.SubElement(root, "testsuite", name=suite, tests=str(len(results)), failures=str(failures),
                       errors="0", skipped="0", time=f"{total_time:.3f}")
    for r in results:
        tc = ET.SubElement(ts, "testcase", classname="pr_sim.scenarios", name=str(r["scenario"]),
                           time=f"{float(r.get('wall_s') or 0.0):.3f}")
        props = ET.SubElement(tc, "properties")
        for key in ("status", "seed", "verdict"):
            ET.SubElement(props, "property", name=key, value=_fmt(r.get(key, "")))
        for c in r["checks"]:
            if not c["pass"]:
                f = ET.SubElement(tc, "failure", message=bound_text(c), type="bound")
                f.text = (f"{bound_text(c)}\nscenario {r['scenario']}: status {r.get('status')}"
                          + (f" ({r['reason']})" if r.get("reason") else ""))
        out = [f"{c['metric']} {c['op']} {_fmt(c['limit'])}: measured {_fmt(c['value'])} "
               f"{'ok' if c['pass'] else 'FAIL'}" for c in r["checks"]]
        ET.SubElement(tc, "system-out").text = "\n".join(out)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
