"""Open-loop crossings of a 2 cm kerb (both wheels at once), measured step by step (docs/kerb-physics.md).

``python -m pr_sim.bench.kerb [--speeds 0.3,0.5,...] [--direction up|down|both] [--variant NAME ...]`` runs the
``straight`` scenario at a held ``v_ref`` (= ``initial_speed``) over one step (up, or down alone) at
:data:`EDGE_X` and prints one row per run: time with both wheels off, peak wheel load, where the tyre touches
through the edge (geom and contact-normal angle), C_WIP's wheel torque there, and the pitch.

Variants (:data:`VARIANTS`) separate the causes: ``hold`` freezes C_WIP's output over the crossing at its
value before it, ``zero`` sets it to 0 there, ``cap=N`` caps it at N N m, ``brake=N`` lowers it by N N m (all
on the true axle position, see :data:`HOLD_FROM`); ``impact-cap`` installs the opt-in
:mod:`pr_sim.controllers.wip_impact` (measurements only), ``impact-cap=N`` with a cap of N N m; ``box`` builds
the kerb as MuJoCo boxes instead of the terrain library's prism meshes; ``c=N`` sets the tyre damping [N s/m],
``k=N`` its stiffness [N/m]. The rigid-wheel check is :mod:`pr_sim.bench.kerb_wheel`: a bare wheel (a mass at
its axle, no pendulum, no motor) coasting over the same terrain.
"""
from __future__ import annotations

import argparse
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

EDGE_X = 1.5
"""x of the kerb's edge [m] (the robot starts at x = 0 at its held speed)."""
HEIGHT = 0.02
"""Kerb height [m]."""
WIDTH = 0.10
"""Lane width of the terrain library's step [m]."""
HOLD_FROM, HOLD_TO = -0.07, 0.10
"""``hold``/``zero``: C_WIP's output is overridden while the axle is within [HOLD_FROM, HOLD_TO] of the edge [m]
(from the tyre's first touch of the face, r sin(alpha) = 0.06 m before the edge, to past the landing on the lower
level stepping down) ..."""
HOLD_MAX_S = 0.15
"""... for at most this long [s] (the pendulum, unbalanced, falls in a few tenths of a second)."""
VARIANTS = ("default", "hold", "zero", "box", "impact-cap")
"""Named variants; ``c=N``, ``k=N``, ``cap=N``, ``brake=N`` and ``impact-cap=N`` are accepted too."""


@dataclass
class Crossing:
    """One crossing's measurements (SI units; times in s, forces in N, angles in rad)."""

    v: float
    direction: str
    variant: str
    status: str
    both_off_s: float
    """Time with both touch sensors at 0."""
    one_off_s: float
    """Time with exactly one touch sensor at 0."""
    peak_load_N: float
    """Largest single-wheel normal load (touch sensor)."""
    margin: float
    """Smallest 20 ms mean of the trace's support_margin, airborne steps counted as 0."""
    edge_geoms: str
    """Terrain geoms the left tyre touched while its axle was within 0.12 m of the edge."""
    edge_normal_deg: float
    """Contact-normal angle from vertical (toward -x positive) at the left tyre's largest edge-zone force [deg]."""
    edge_force_N: float
    """That contact force's magnitude."""
    torque_edge_Nm: float
    """Mean wheel torque (both wheels) over the edge zone [N m] (positive drives forward)."""
    torque_pre_Nm: float
    """Mean wheel torque over the 0.2 m before the edge zone [N m]."""
    pitch_min: float
    pitch_max: float
    """Pitch of the housing over the crossing [rad] (positive forward)."""
    first_off_x: float
    """Axle x - edge x at the first step with both wheels off [m] (nan: none)."""
    v_min: float
    """Smallest forward speed of the axle over the crossing [m/s]."""


def kerb_terrain(direction: str) -> list[dict[str, Any]]:
    """The terrain library's step, up or down, both lanes."""
    h = HEIGHT if direction == "up" else -HEIGHT
    return [{"kind": "step", "side": "both", "start": EDGE_X, "height": h, "width": WIDTH}]


def _box_terrain(spec: mujoco.MjSpec, direction: str) -> None:
    """The same kerb as two MuJoCo boxes (one level each side of the edge), the floor plane below them."""
    floor = spec.geom("floor")
    z_floor = -0.05
    floor.pos = [floor.pos[0], floor.pos[1], z_floor]
    lo, hi = (0.0, HEIGHT) if direction == "up" else (0.0, -HEIGHT)
    for name, x0, x1, z in (("kerb_before", -20.0, EDGE_X, lo), ("kerb_after", EDGE_X, 400.0, hi)):
        spec.worldbody.add_geom(name=f"terrain_{name}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                size=[0.5 * (x1 - x0), 1.0, 0.5 * (z - z_floor)],
                                pos=[0.5 * (x0 + x1), 0.0, 0.5 * (z + z_floor)], contype=0, conaffinity=1, condim=3,
                                group=0, friction=[1.0, 0.005, 0.0001])


@contextmanager
def _box_kerb(direction: str) -> Iterator[None]:
    """Within: the plant's terrain is :func:`_box_terrain` (whatever the scenario's tables say)."""
    from pr_sim.sim import plant

    orig = plant.add_terrain

    def boxes(spec: mujoco.MjSpec, p: dict[str, Any], terrain: Sequence[dict[str, Any]] = (),
              tread: float = 0.4) -> None:
        _box_terrain(spec, direction)

    plant.add_terrain = boxes
    try:
        yield
    finally:
        plant.add_terrain = orig


def _params(v: float, variant: str) -> dict[str, Any]:
    """The run's parameters: ``v`` held from t = 0, 1 m past the edge plus 1 s; the Python engine (the overrides
    and the impact cap replace Python blocks; the compiled engine gives the same bits for the default)."""
    p: dict[str, Any] = {"v_ref": v, "initial_speed": v, "duration": (EDGE_X + 1.0) / v + 1.0,
                         "engine": "python", "steady_start": 0.0}
    if variant.startswith("c="):
        p["tyre_damping"] = float(variant[2:])
    elif variant.startswith("k="):
        p["tyre_stiffness"] = float(variant[2:])
    return p


def _override(sim: Any, edge_x: float, mode: str) -> None:
    """Over the crossing (the true axle x within HOLD_FROM..HOLD_TO of the edge, for at most HOLD_MAX_S) C_WIP's
    output is frozen at its last value before (``hold``), set to 0 (``zero``: the wheels coast), lowered by N N m
    (``brake=N``) or capped at N N m (``cap=N``)."""
    wip = sim.controller.wip
    orig = wip.update
    state: dict[str, float] = {"last": 0.0, "t0": math.nan}
    d, base = sim.data, sim.handles.base

    def update(s: Any, v_ref: float) -> float:
        u = orig(s, v_ref)
        dx = float(d.xpos[base, 0]) - edge_x
        if HOLD_FROM <= dx <= HOLD_TO:
            if math.isnan(state["t0"]):
                state["t0"] = float(d.time)
            if float(d.time) - state["t0"] <= HOLD_MAX_S:
                if mode.startswith("brake="):
                    return u - float(mode[6:])
                if mode.startswith("cap="):
                    return min(u, float(mode[4:]))
                return state["last"] if mode == "hold" else 0.0
        state["last"] = u
        return u

    wip.update = update


def crossing(v: float, direction: str = "up", variant: str = "default", seed: int = 0) -> Crossing:
    """Run ``straight`` at ``v`` [m/s] over the kerb (``direction`` up or down) with ``variant``."""
    import pr_sim
    from pr_sim.experiment.scenario import load

    sc = replace(load("straight"), terrain=tuple(kerb_terrain(direction)), bounds={})
    if variant == "box":
        with _box_kerb(direction):
            sim = pr_sim.load(sc, seed=seed, **_params(v, variant))
    else:
        sim = pr_sim.load(sc, seed=seed, **_params(v, variant))
    if variant in ("hold", "zero") or variant.startswith(("brake=", "cap=")):
        _override(sim, EDGE_X, variant)
    elif variant.startswith("impact-cap"):
        from pr_sim.controllers.wip_impact import ImpactCapParams, install

        install(sim.controller, ImpactCapParams(cap=float(variant.split("=")[1])) if "=" in variant else None)
    rows = _record(sim)
    return _summarize(sim, rows, v, direction, variant)


def _terrain_ids(m: mujoco.MjModel) -> dict[int, str]:
    out = {}
    for g in range(m.ngeom):
        name = m.geom(g).name or ""
        if name.startswith("terrain_") or name == "floor":
            out[g] = name
    return out


def _record(sim: Any) -> dict[str, np.ndarray]:
    """Step the run to its end, one control period at a time; per step the quantities of :class:`Crossing`."""
    m, d, h = sim.model, sim.data, sim.handles
    names = _terrain_ids(m)
    f6 = np.zeros(6)
    cols: dict[str, list[Any]] = {k: [] for k in ("x", "vx", "pitch", "fz_l", "fz_r", "tau", "geom", "fn", "ang")}
    sl, sr = h.sadr["fz_left"], h.sadr["fz_right"]
    while not sim.done:
        if sim.step(1) == 0:
            break
        q = d.xquat[h.base]
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (q[0] * q[2] - q[3] * q[1]))))
        best = (-1, 0.0, math.nan)
        for i in range(d.ncon):
            c = d.contact[i]
            if h.tyre_left not in (c.geom1, c.geom2):
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            n = np.array(c.frame[:3])
            if c.geom1 == h.tyre_left:
                n = -n  # normal from the terrain toward the tyre
            if f6[0] > best[1]:
                other = c.geom2 if c.geom1 == h.tyre_left else c.geom1
                best = (int(other), float(f6[0]), math.atan2(-n[0], n[2]))
        cols["x"].append(float(d.xpos[h.base, 0]))
        cols["vx"].append(float(d.qvel[h.vadr_root]))
        cols["pitch"].append(pitch)
        cols["fz_l"].append(float(d.sensordata[sl]))
        cols["fz_r"].append(float(d.sensordata[sr]))
        cols["tau"].append(0.5 * float(d.qfrc_actuator[h.vadr_wheel_left] + d.qfrc_actuator[h.vadr_wheel_right]))
        cols["geom"].append(names.get(best[0], "-"))
        cols["fn"].append(best[1])
        cols["ang"].append(best[2])
    return {k: np.asarray(v) for k, v in cols.items()}


def _margin(sim: Any) -> float:
    from pr_sim.sim.truth import trace_columns

    res = sim.loop.result()
    col = trace_columns(res, sim.handles, sim.facts.cg_height, sim.facts.imu_height, sim.robot.g, sim.model)
    sm = np.nan_to_num(np.asarray(col["support_margin"], dtype=float), nan=0.0)
    n = 20
    if len(sm) < n:
        return float(np.min(sm))
    return float(np.min(np.convolve(sm, np.ones(n) / n, mode="valid")))


def _summarize(sim: Any, r: dict[str, np.ndarray], v: float, direction: str, variant: str) -> Crossing:
    dt = sim.config.control_dt
    dx = r["x"] - EDGE_X
    both = (r["fz_l"] <= 0.0) & (r["fz_r"] <= 0.0)
    one = (r["fz_l"] <= 0.0) ^ (r["fz_r"] <= 0.0)
    zone = (dx > -0.12) & (dx < 0.12)
    pre = (dx > -0.32) & (dx <= -0.12)
    cross = (dx > -0.3) & (dx < 0.5)
    geoms = sorted({g for g, z in zip(r["geom"], zone) if z and g != "-"})
    if zone.any() and np.any(r["fn"][zone] > 0):
        k = int(np.flatnonzero(zone)[np.argmax(r["fn"][zone])])
        ang, fmax = math.degrees(float(r["ang"][k])), float(r["fn"][k])
    else:
        ang, fmax = math.nan, 0.0
    off = np.flatnonzero(both)
    return Crossing(
        v=v, direction=direction, variant=variant, status=sim.status.value,
        both_off_s=float(np.count_nonzero(both & cross)) * dt, one_off_s=float(np.count_nonzero(one & cross)) * dt,
        peak_load_N=float(max(r["fz_l"][cross].max(initial=0.0), r["fz_r"][cross].max(initial=0.0))),
        margin=_margin(sim), edge_geoms=",".join(g.replace("terrain_", "") for g in geoms),
        edge_normal_deg=ang, edge_force_N=fmax,
        torque_edge_Nm=float(r["tau"][zone].mean()) if zone.any() else math.nan,
        torque_pre_Nm=float(r["tau"][pre].mean()) if pre.any() else math.nan,
        pitch_min=float(r["pitch"][cross].min(initial=math.inf)),
        pitch_max=float(r["pitch"][cross].max(initial=-math.inf)),
        first_off_x=float(dx[off[0]]) if len(off) else math.nan,
        v_min=float(r["vx"][cross].min(initial=math.inf)))


HEADER = ("| v [m/s] | dir | variant | status | both off [s] | one off [s] | peak load [N] | margin | edge geoms "
          "| normal [deg] / force [N] | torque pre / edge [N m] | pitch [rad] | first off at [m] | v_min [m/s] |")


def row(c: Crossing) -> str:
    """One Markdown table row."""
    return (f"| {c.v:.2f} | {c.direction} | {c.variant} | {c.status} | {c.both_off_s:.3f} | {c.one_off_s:.3f} | "
            f"{c.peak_load_N:.0f} | {c.margin:.2f} | {c.edge_geoms} | {c.edge_normal_deg:+.0f} / {c.edge_force_N:.0f} | "
            f"{c.torque_pre_Nm:+.1f} / {c.torque_edge_Nm:+.1f} | {c.pitch_min:+.3f}..{c.pitch_max:+.3f} | "
            f"{c.first_off_x:+.3f} | {c.v_min:.2f} |")


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m pr_sim.bench.kerb", description=__doc__.split("\n")[0])
    ap.add_argument("--speeds", default="0.3,0.4,0.5,0.6,0.7,0.8,0.9,1.0,1.2")
    ap.add_argument("--direction", choices=("up", "down", "both"), default="both")
    ap.add_argument("--variant", action="append", default=None)
    a = ap.parse_args(argv)
    speeds = [float(s) for s in a.speeds.split(",")]
    dirs = ("up", "down") if a.direction == "both" else (a.direction,)
    print(HEADER)
    print("|" + "---|" * (HEADER.count("|") - 1))
    for variant in a.variant or ["default"]:
        for direction in dirs:
            for v in speeds:
                print(row(crossing(v, direction, variant)), flush=True)


if __name__ == "__main__":
    main()
