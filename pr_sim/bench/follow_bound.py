"""The least following error any follower could reach on a person's path: a kinematic bound with foresight.

``python -m pr_sim.bench.follow_bound TARGET [--lat 2.5] [--accel 1.5] [--v-max 1.9] [--omega-max 3] [--min-gap 0.5]
[--every 1] [--workers 2] [--json ROWS] [--plot PNG --run NAME]`` takes, as TARGET,

* a finished follow study's output folder (each run's ``metrics.json`` carries its person path and its measured
  ``follow_error_rms``, printed beside the bound),
* a study file with a ``[person_path]`` (``studies/follow-envelope.toml``: the paths its runs would walk, drawn
  without running them), or
* a scenario with a ``[person]`` (a name such as ``follow-street``, or a ``.toml`` file),

and, for every ``--every``-th path, finds the smallest rms following error a point robot could reach on the
person's own path, knowing the person's whole future:

* the robot drives along the person's path (the fillet arcs as walked), starting at rest where the scenario's robot
  does (the origin, on the path's backward extension), as the follow metrics measure it
  (:func:`pr_sim.sim.person.person_columns`);
* its speed is at most ``--v-max``, sqrt(``--lat`` / |kappa|) on the path's curvature kappa (its lateral
  acceleration, what the follower's corner cap limits) and ``--omega-max`` / |kappa| (its yaw rate, what the follower
  clips omega_ref to), its acceleration and braking at most ``--accel``; no jerk limit, no lag, no sensor;
* it keeps at least ``--min-gap`` along the path behind the person (issue 15: never closer than 0.5 m; the straight
  distance is never longer than the arc, so this is the weaker constraint and the bound stays a bound).

The error is issue 15's: along-path gap minus ``follow_distance``, rms over the samples where the person walks
(faster than :data:`pr_sim.experiment.follow_metrics.WALKING`). The minimum is found by dynamic programming over time
(``dt`` 0.05 s), speed (at most 0.025 m/s, a step that divides ``--accel`` dt) and position (0.01 m, in a 2.5 m band behind the ``--min-gap`` point).

``--plot PNG --run NAME`` draws one path's optimum (its following error and speed) against the person's speed, and,
for a study folder, against the run's own trace (``trace.parquet``): where the follower loses to the bound.

It prints, per speed band, how many paths a follower with foresight could hold to 0.15 m rms and how many the
study's follower did. A path whose bound is over 0.15 m is out of reach of any follower with those limits; one under
it that the study failed is the follower's to win. A follower cannot know the person's future, so the bound is not a
target it can reach everywhere: before a corner it closes up on a person it knows will speed up out of it
(docs/follow-envelope.md, "The kinematic bound").
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np

from pr_sim.errors import InputError
from pr_sim.experiment.follow_metrics import WALKING
from pr_sim.sim.person import PersonPath, build_path, validate


@dataclass(frozen=True)
class Limits:
    """The point robot's limits (SI units)."""

    lat: float = 2.5
    """Largest lateral acceleration v^2 |kappa| [m/s^2] (the follow scenarios' corner cap, ``turn_accel``)."""
    accel: float = 1.5
    """Largest |acceleration| [m/s^2] (the speed plan's)."""
    v_max: float = 1.9
    """Largest speed [m/s]."""
    omega_max: float = 3.0
    """Largest yaw rate v |kappa| [rad/s] (the follower's clip on omega_ref); inf: none."""
    min_gap: float = 0.5
    """Smallest along-path gap to the person [m]."""


@dataclass(frozen=True)
class Bound:
    """The optimum: its rms error and its trajectory, sampled every ``dt``."""

    rms: float
    """The least rms following error while the person walks [m]."""
    t: np.ndarray
    error: np.ndarray
    """Its following error [m] ..."""
    speed: np.ndarray
    """... and its speed [m/s]."""
    at_band_edge: bool
    """The optimum ran along the far edge of the position band (then it is not the optimum: widen ``band``)."""


DT, DV, DS, BAND = 0.05, 0.025, 0.01, 2.5
"""Time step [s], speed step [m/s] (at most; see :func:`speed_step`), position step [m] and band length [m] of the
dynamic programme."""


def speed_step(accel: float) -> tuple[float, int]:
    """The programme's speed step [m/s] and the number of steps per time step that is ``accel``: the step is at most
    :data:`DV` and divides accel DT, so the acceleration limit is exact (rounding it to a multiple of DV / DT
    allowed 1.0 m/s^2 for 0.8, and held 1.2 to 1.0)."""
    m = max(1, math.ceil(accel * DT / DV - 1e-9))
    return accel * DT / m, m


@numba.njit(cache=True, nogil=True)
def _programme(sp: np.ndarray, walk: np.ndarray, scap: np.ndarray, vcap: np.ndarray, dt: float, dv: float,
               m_acc: int, n_s: int, n_v: int, ds: float, min_gap: float, distance: float,
               policy: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Backward dynamic programme: cost-to-go over (position in the band, speed) at t = 0, and the policy
    (acceleration steps) for every step. Position i of step k is sp[k] - min_gap - i ds; speed j is j dv."""
    n = len(sp)
    big = 1e12
    nxt = np.zeros((n_s, n_v))
    cur = np.empty((n_s, n_v))
    a_step = dv / dt
    s_lo, dsc, nc = scap[0], scap[1] - scap[0], len(scap)
    for k in range(n - 2, -1, -1):
        top, top_n = sp[k] - min_gap, sp[k + 1] - min_gap
        for i in range(n_s):
            s = top - i * ds
            e = sp[k] - s - distance
            cost = walk[k] * e * e
            q = int((s - s_lo) / dsc)
            cap = vcap[0] if q <= 0 else (vcap[nc - 1] if q >= nc - 1 else vcap[q])
            for j in range(n_v):
                v = j * dv
                if v > cap + 1e-9:
                    cur[i, j] = big
                    continue
                best, bm = big, 0
                for m in range(-m_acc, m_acc + 1):
                    j2 = j + m
                    if j2 < 0 or j2 >= n_v:
                        continue
                    s2 = s + v * dt + 0.5 * m * a_step * dt * dt
                    x = (top_n - s2) / ds
                    if x < 0.0 or x > n_s - 1:
                        continue
                    i0 = min(int(x), n_s - 2)
                    f = x - i0
                    val = (1.0 - f) * nxt[i0, j2] + f * nxt[i0 + 1, j2]
                    if val < best:
                        best, bm = val, m
                cur[i, j] = cost + best
                policy[k, i, j] = bm
        nxt[:, :] = cur
    return nxt


def _speed_cap(path: PersonPath, lim: Limits) -> tuple[np.ndarray, np.ndarray]:
    """The speed cap on a 1 cm grid along the path and 3 m beyond both ends (straight):
    min(v_max, sqrt(lat / kappa), omega_max / kappa), the largest curvature within each cell's neighbours (the
    fillets' ends are not smoothed away)."""
    s = np.arange(path.s[0] - 3.0, path.s[-1] + 3.0, 0.01)
    k = np.abs(np.interp(s, path.s, path.curvature, left=0.0, right=0.0))
    k = np.maximum(np.maximum(k, np.maximum(np.roll(k, 1), np.roll(k, -1))), 1e-9)
    return s, np.minimum(np.minimum(lim.v_max, np.sqrt(lim.lat / k)), lim.omega_max / k)


def follow_bound(path: PersonPath, duration: float, distance: float = 1.0, lim: Limits = Limits(),
                 robot_xy: tuple[float, float] = (0.0, 0.0)) -> Bound:
    """The least rms following error on ``path`` over ``duration`` seconds (see the module docstring)."""
    t = np.arange(0.0, duration, DT)
    _, _, _, pv, sp = path.pose(t)
    sp = np.asarray(sp, dtype=float)
    walk = (np.asarray(pv) > WALKING).astype(float)
    scap, vcap = _speed_cap(path, lim)
    c0, s0 = math.cos(float(path.heading[0])), math.sin(float(path.heading[0]))
    sr0 = min(0.0, (robot_xy[0] - path.x[0]) * c0 + (robot_xy[1] - path.y[0]) * s0)
    dv, m_acc = speed_step(lim.accel)
    n_v = math.ceil(lim.v_max / dv - 1e-9) + 1  # speeds over v_max are left out by the cap
    n_s = int(round(BAND / DS)) + 1
    policy = np.zeros((len(t), n_s, n_v), np.int8)
    cost0 = _programme(sp, walk, scap, vcap, DT, dv, m_acc, n_s, n_v, DS, lim.min_gap, distance, policy)
    x = (sp[0] - lim.min_gap - sr0) / DS
    if not 0.0 <= x <= n_s - 1:
        raise InputError(f"the robot starts {sp[0] - sr0:.2f} m behind the person, outside the bound's band "
                         f"({lim.min_gap:g}-{lim.min_gap + BAND:g} m)")
    i0 = min(int(x), n_s - 2)
    f = x - i0
    rms = math.sqrt(((1.0 - f) * cost0[i0, 0] + f * cost0[i0 + 1, 0]) / max(walk.sum(), 1.0))
    s, j = sr0, 0
    S, V = np.empty(len(t)), np.empty(len(t))
    for k in range(len(t)):
        S[k], V[k] = s, j * dv
        if k + 1 < len(t):
            i = min(max(int(round((sp[k] - lim.min_gap - s) / DS)), 0), n_s - 1)
            m = int(policy[k, i, j])
            s += j * dv * DT + 0.5 * m * (dv / DT) * DT * DT
            j += m
    err = sp - S - distance
    edge = bool(np.any(sp - S - lim.min_gap > BAND - 0.05))
    return Bound(rms, t, err, V, edge)


Walk = tuple[str, dict[str, Any], float, float, float]
"""A path to bound: (name, its [person] table, duration [s], follow_distance [m], measured follow_error_rms [m] or
NaN)."""


def walks_of(target: str) -> list[Walk]:
    """The paths of a study output folder, a study file or a scenario (see the module docstring)."""
    root = Path(target)
    if root.is_dir():
        runs = sorted(p for p in root.glob("run-*") if (p / "metrics.json").is_file())
        if not runs:
            raise InputError(f"study folder {target!r} has no run-*/metrics.json (run the study first)")
        out = []
        for p in runs:
            m = json.loads((p / "metrics.json").read_text())
            if not m.get("person"):
                raise InputError(f"{p}: not a follow run (no person path)")
            out.append((p.name, m["person"], float(m["params"]["duration"]), float(m["params"]["follow_distance"]),
                        float(m.get("follow_error_rms", math.nan))))
        return out
    from pr_sim.experiment.params import PARAMS, resolve
    from pr_sim.experiment.scenario import load as load_scenario

    if root.suffix == ".toml" and root.is_file() and _is_study(root):
        from pr_sim.experiment.study import plan
        from pr_sim.experiment.study.spec import load as load_study

        study = load_study(root)
        sc = load_scenario(study.scenario)
        out = []
        for r in plan.build(study, sc.person):
            if r.person is None:
                raise InputError(f"{target}: the study walks no person (its scenario has no [person])")
            p = resolve(dict(sc.params), {k: v for k, v in r.overrides.items() if k in PARAMS}, from_text=False)
            out.append((r.name, dict(r.person), float(p["duration"]), float(p["follow_distance"]), math.nan))
        return out
    sc = load_scenario(target)
    if sc.person is None:
        raise InputError(f"scenario {target!r} has no [person]")
    p = resolve(dict(sc.params), {})
    return [(sc.name, dict(sc.person), float(p["duration"]), float(p["follow_distance"]), math.nan)]


def _is_study(path: Path) -> bool:
    import tomllib

    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise InputError(f"{str(path)!r}: not a readable TOML file ({e})") from None
    return "scenario" in raw  # a study names its scenario; a scenario file has no such key


def bound_of(walk: Walk, lim: Limits) -> tuple[str, float, float, float]:
    """(name, person speed [m/s] (the fastest leg's), bound [m], measured follow_error_rms [m] or NaN) of one path."""
    name, person, duration, distance, measured = walk
    spec = validate(person, name)
    assert spec is not None
    return name, spec.speed, follow_bound(build_path(spec), duration, distance, lim).rms, measured


def _job(job: tuple[Walk, Limits]) -> tuple[str, float, float, float]:
    return bound_of(*job)


def plot(walk: Walk, lim: Limits, png: Path, trace: Path | None = None) -> float:
    """Draw ``walk``'s optimum (and the run's ``trace`` if given) into ``png``, written whole; returns the bound."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    name, person, duration, distance, measured = walk
    path = build_path(validate(person, name))
    b = follow_bound(path, duration, distance, lim)
    _, _, _, pv, _ = path.pose(b.t)
    fig, ax = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    if trace is not None:
        import pyarrow.parquet as pq

        tr = pq.read_table(trace, columns=["t", "follow_error", "v"]).to_pydict()
        ax[0].plot(tr["t"], tr["follow_error"], label=f"the run ({measured:.3f} m rms)", lw=1.0)
        ax[1].plot(tr["t"], tr["v"], label="the run's speed", lw=1.0)
    ax[0].plot(b.t, b.error, label=f"the optimum with foresight ({b.rms:.3f} m rms)", lw=1.5)
    ax[0].axhline(0.0, color="0.6", lw=0.5)
    ax[0].set_ylabel("following error [m]")
    ax[1].plot(b.t, b.speed, label="the optimum's speed", lw=1.5)
    ax[1].plot(b.t, pv, label="the person's speed", lw=1.0, color="0.3")
    ax[1].set_ylabel("speed [m/s]")
    ax[1].set_xlabel("t [s]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=8)
    ax[0].set_title(f"{name}: lateral <= {lim.lat:g} m/s^2, |accel| <= {lim.accel:g} m/s^2, v <= {lim.v_max:g} m/s, "
                    f"yaw rate <= {lim.omega_max:g} rad/s, gap >= {lim.min_gap:g} m", fontsize=9)
    fig.tight_layout()
    tmp = png.with_name(png.name + ".part")
    fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    tmp.replace(png)
    return b.rms


def _table(res: list[tuple[str, float, float, float]], bound: float = 0.15) -> list[str]:
    if len(res) == 1:
        n, v, b, m = res[0]
        return [f"{n}: person at {v:g} m/s, least following error {b:.3f} m rms"
                + ("" if math.isnan(m) else f" (measured {m:.3f})")]
    rows = ["| person speed [m/s] | paths | bound <= 0.15 m (held with foresight) | measured <= 0.15 m | "
            "median bound [m] | largest bound [m] | median measured [m] |", "|---|---|---|---|---|---|---|"]
    for lo, hi in ((0.5, 0.9), (0.9, 1.3), (1.3, 1.81), (0.0, 9.0)):
        r = [x for x in res if lo <= x[1] < hi]
        if not r:
            continue
        label = "all" if hi == 9.0 else f"{lo:g}-{min(hi, 1.8):g}"
        meas = [x[3] for x in r if not math.isnan(x[3])]
        rows.append(f"| {label} | {len(r)} | {sum(x[2] <= bound for x in r)} | "
                    f"{sum(m <= bound for m in meas) if meas else '-'} | {float(np.median([x[2] for x in r])):.3f} | "
                    f"{max(x[2] for x in r):.3f} | {f'{float(np.median(meas)):.3f}' if meas else '-'} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pr_sim.bench.follow_bound", description=__doc__.splitlines()[0])
    ap.add_argument("target", help="a finished follow study's output folder, a study file or a scenario")
    d = Limits()
    ap.add_argument("--lat", type=float, default=d.lat, help="largest lateral acceleration [m/s^2]")
    ap.add_argument("--accel", type=float, default=d.accel, help="largest |acceleration| [m/s^2]")
    ap.add_argument("--v-max", type=float, default=d.v_max, help="largest speed [m/s]")
    ap.add_argument("--omega-max", type=float, default=d.omega_max, help="largest yaw rate [rad/s]")
    ap.add_argument("--min-gap", type=float, default=d.min_gap, help="smallest along-path gap [m]")
    ap.add_argument("--every", type=int, default=1, help="every N-th run (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", help="write (run, speed, bound, measured) rows here")
    ap.add_argument("--plot", help="draw the optimum of --run into this PNG file (and nothing else)")
    ap.add_argument("--run", help="the path to draw (a run folder's name, or the scenario's name)")
    a = ap.parse_args(argv)
    try:
        if not (0.2 <= a.lat <= 10.0 and 0.1 <= a.accel <= 5.0 and 0.3 <= a.v_max <= 3.0 and 0.0 <= a.min_gap <= 1.0
                and 0.5 <= a.omega_max <= 100.0):
            raise InputError("limits out of range: --lat 0.2-10, --accel 0.1-5, --v-max 0.3-3, --omega-max 0.5-100, "
                             "--min-gap 0-1")
        if a.every < 1 or a.workers < 1:
            raise InputError("--every and --workers must be at least 1")
        if a.json and not Path(a.json).parent.is_dir():
            raise InputError(f"--json {a.json!r}: no such folder")
        if a.plot and not (a.plot.endswith(".png") and Path(a.plot).parent.is_dir()):
            raise InputError(f"--plot {a.plot!r}: a .png file in an existing folder")
        if bool(a.plot) != bool(a.run):
            raise InputError("--plot and --run go together")
        walks = walks_of(a.target)[::a.every]
        for w in walks:
            validate(w[1], w[0])
        if a.run:
            walks = [w for w in walks if w[0] == a.run]
            if not walks:
                raise InputError(f"--run {a.run!r}: no such path in {a.target!r}")
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    lim = Limits(a.lat, a.accel, a.v_max, a.omega_max, a.min_gap)
    if a.plot:
        trace = Path(a.target) / a.run / "trace.parquet"
        rms = plot(walks[0], lim, Path(a.plot), trace if trace.is_file() else None)
        print(f"{a.run}: least following error {rms:.3f} m rms; drawn into {a.plot}")
        return 0
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    jobs: list[Any] = [(w, lim) for w in walks]
    if a.workers == 1 or len(jobs) == 1:
        res = [_job(j) for j in jobs]
    else:
        with mp.get_context("fork").Pool(a.workers) as pool:
            res = pool.map(_job, jobs, chunksize=4)
    print(f"{len(res)} paths of {a.target}; a point robot with foresight: lateral <= {lim.lat:g} m/s^2, "
          f"|accel| <= {lim.accel:g} m/s^2, v <= {lim.v_max:g} m/s, yaw rate <= {lim.omega_max:g} rad/s, "
          f"gap >= {lim.min_gap:g} m")
    print("\n".join(_table(res)))
    if a.json:
        tmp = Path(a.json).with_suffix(".part")
        tmp.write_text(json.dumps(res))
        tmp.replace(a.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
