"""How much of the follower's error is perception: envelope paths replayed with the person's true state.

``python -m pr_sim.bench.follow_oracle STUDY_OUT [--every 7] [--min-speed 0] [--set KEY=VALUE ...]
[--oracle-set KEY=VALUE ...] [--workers 2]`` replays every ``--every``-th run of a finished follow-envelope study
(``pr-sim study studies/follow-envelope.toml --out STUDY_OUT``; each run's ``metrics.json`` carries its person
path, noise seed and parameters) twice on the Python path:

* ``tracker``: ``leg-tracker-plan`` as the study ran it (with ``--set`` overrides of its
  :class:`~pr_sim.controllers.follower.FollowerParams`);
* ``oracle``: the same block, but at every follow update (100 Hz) its person track is overwritten with the
  person's true position, velocity and acceleration (:class:`OracleFollower`; ``--oracle-set`` overrides on top of
  ``--set``). Everything else is the tracker's: the footprint path from the scan, the odometry, the speed plan,
  the corner cap, C_WIP, C_roll.

It prints, per speed band, how many runs hold every issue-15 bound and the median following error. The gap
between the two is what the person's track costs; what the oracle still fails is the plan's and the plant's.

**A diagnostic, not a follower.** :class:`OracleFollower` reads ground truth (the scenario's person path), which
no controller may see; it is not registered under any follower name and only this bench builds it.
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from pr_sim.controllers.follower import FollowerBlock, FollowerParams, planned_params
from pr_sim.errors import InputError
from pr_sim.sim.person import KEYS as PERSON_KEYS
from pr_sim.sim.person import PersonPath, build_path, validate

BOUNDS = {"follow_error_rms": ("max", 0.15), "min_person_distance": ("min", 0.5), "person_lost_time": ("max", 1.0),
          "min_support_margin": ("min", 0.5)}
"""Issue 15's bounds (studies/follow-envelope.toml), with no fall, not unstable and at most 0.5 s on the stop."""
BANDS = ((0.5, 0.9), (0.9, 1.3), (1.3, 1.81))
PARAMS = ("duration", "follower", "wip_feedforward", "wip_coriolis", "preview", "follow_distance")
"""The run parameters carried over from each run's metrics.json (the rest are the defaults, as in the study)."""


class OracleFollower(FollowerBlock):
    """``FollowerBlock`` whose person track is the person's true state (bench only: it reads ground truth)."""

    def __init__(self, p: FollowerParams, path: PersonPath) -> None:
        super().__init__(p)
        self.path = path

    def _follow(self, t: float) -> None:
        if self.tracking:
            x, y, h, v, _ = (float(a) for a in self.path.pose(t))
            self.kf_x[:4] = (x, y, v * math.cos(h), v * math.sin(h))
            self.kf_t = t
            # the true acceleration along the path; the block's differencing and low-pass then return it unchanged
            a = (float(self.path.pose(t + 0.01)[3]) - float(self.path.pose(max(0.0, t - 0.01))[3])) / 0.02
            self._a_person = a
            self._vp_prev = v - a * self.p.update_steps * self.robot.dt
        super()._follow(t)


def _overrides(items: list[str], what: str) -> dict[str, Any]:
    names = set(FollowerParams.__dataclass_fields__)
    out: dict[str, Any] = {}
    for it in items:
        key, sep, raw = it.partition("=")
        if not sep or key not in names:
            raise InputError(f"{what} {it!r}: expected KEY=VALUE with KEY a FollowerParams field")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            raise InputError(f"{what} {it!r}: the value is not a number, true/false or a quoted string") from None
    return out


def _scenario(m: dict[str, Any]) -> str:
    pr, pe = m["params"], m["person"]
    lines = ['description = "a follow-envelope path, replayed"', "[params]"]
    for k in PARAMS:
        lines.append(f"{k} = {json.dumps(pr[k])}")
    d = pr["duration"]
    lines += [f"steady_start = {d}", "transient_start = 0.5", f"transient_end = {d}", "[person]"]
    lines += [f"{k} = {json.dumps(pe[k])}" for k in PERSON_KEYS if k in pe and k != "pauses"]  # pauses: below
    if pe.get("pauses"):
        lines.append("pauses = [" + ", ".join(f"{{ at = {q['at']}, duration = {q['duration']!r} }}"
                                                for q in pe["pauses"]) + "]")
    return "\n".join(lines) + "\n"


def _top_speed(person: dict[str, Any]) -> float:
    """The person's walking speed [m/s]: the number, or the fastest leg's where ``speed`` gives one per leg
    (:attr:`~pr_sim.sim.person.PersonSpec.speed`)."""
    spec = validate(person, "metrics.json")
    assert spec is not None
    return spec.speed


def _one(job: tuple[str, str, dict[str, Any], dict[str, Any]]) -> tuple[str, float, dict[str, Any], dict[str, Any]]:
    import pr_sim

    run_dir, name, over, oracle_over = job
    m = json.loads((Path(run_dir) / "metrics.json").read_text())
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "path.toml"
        f.write_text(_scenario(m))
        seed = int(m["params"]["seed"])
        base = replace(planned_params(m["params"]["follow_distance"]), **over)
        path = build_path(validate(m["person"], "metrics.json"))
        out = []
        for follower in (FollowerBlock(base), OracleFollower(replace(base, **oracle_over), path)):
            r = pr_sim.run(str(f), seed=seed, follower=follower, engine="python").metrics
            out.append({k: r.get(k) for k in (*BOUNDS, "status", "unstable", "stop_time")})
    return name, _top_speed(m["person"]), out[0], out[1]


def passed(o: dict[str, Any]) -> bool:
    if str(o.get("status")) not in ("ok", "Status.OK") or o.get("unstable") or (o.get("stop_time") or 0.0) > 0.5:
        return False
    return all(o.get(k) is not None and (o[k] <= b if w == "max" else o[k] >= b) for k, (w, b) in BOUNDS.items())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pr_sim.bench.follow_oracle", description=__doc__.splitlines()[0])
    ap.add_argument("study_out", help="a finished follow-envelope study's output folder")
    ap.add_argument("--every", type=int, default=7, help="replay every N-th run (default 7: 143 of 1000)")
    ap.add_argument("--min-speed", type=float, default=0.0, help="only paths at least this fast [m/s]")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="FollowerParams override, both")
    ap.add_argument("--oracle-set", action="append", default=[], metavar="KEY=VALUE", help="... the oracle's only")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    try:
        over, oracle_over = _overrides(a.set, "--set"), _overrides(a.oracle_set, "--oracle-set")
        root = Path(a.study_out)
        runs = sorted(p for p in root.glob("run-*") if (p / "metrics.json").is_file()) if root.is_dir() else []
        if not runs:
            raise InputError(f"study folder {str(root)!r} has no run-*/metrics.json (run the study first)")
        if a.every < 1 or a.workers < 1:
            raise InputError("--every and --workers must be at least 1")
        runs = runs[::a.every]
        jobs = []
        for p in runs:
            m = json.loads((p / "metrics.json").read_text())
            if not m.get("person") or m["params"].get("follower") != "leg-tracker-plan":
                raise InputError(f"{p}: not a follow-envelope run (no person path or not leg-tracker-plan)")
            if _top_speed(m["person"]) >= a.min_speed:
                jobs.append((str(p), p.name, over, oracle_over))
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    with mp.get_context("fork").Pool(a.workers) as pool:
        res = pool.map(_one, jobs, chunksize=1)
    print(f"{len(res)} paths of {root} (every {a.every}-th, person speed >= {a.min_speed:g} m/s); "
          f"--set {over or '{}'}, --oracle-set {oracle_over or '{}'}")
    print("| person speed [m/s] | paths | tracker: every bound | oracle: every bound | "
          "tracker: median follow_error_rms [m] | oracle: median |")
    print("|---|---|---|---|---|---|")
    for lo, hi in (*BANDS, (0.0, 9.0)):
        rows = [r for r in res if lo <= r[1] < hi]
        if not rows:
            continue
        med = [float(np.median([r[i]["follow_error_rms"] for r in rows])) for i in (2, 3)]
        label = "all" if hi == 9.0 else f"{lo:g}-{min(hi, 1.8):g}"
        print(f"| {label} | {len(rows)} | {sum(passed(r[2]) for r in rows)} | {sum(passed(r[3]) for r in rows)} | "
              f"{med[0]:.3f} | {med[1]:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
