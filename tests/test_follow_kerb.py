"""The downward range finder and the kerb-aware follower (leg-tracker-kerb): what it sees, and how it crosses.

The issue's follow-street bounds with the 2 cm kerb are not met by it (tests/test_follow.py, the kerb xfail;
docs/follow.md, "The 2 cm kerb"); these tests hold what it does do.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pr_sim.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
_KERB = "".join(f'[[terrain]]\nkind = "step"\nside = "both"\nstart = {x}\nheight = {h}\nwidth = 0.10\n\n'
                for x, h in ((6.0, 0.02), (7.5, -0.02)))


def _cast(edge_x: float, dz: float, pitch: float, z_axis: float = 0.12, noise: float = 0.002, seed: int = 0):
    """A ground cast (the sensor's default geometry) over flat ground z_axis below the roll axis with a step of dz at
    edge_x ahead of it (0: none), the body pitched forward by ``pitch``."""
    from pr_sim.interface import Scan
    from pr_sim.sim.ground_ranger import GroundRangerParams

    p = GroundRangerParams()
    a = p.angle_min + p.angle_increment * np.arange(p.n_beams)
    c, s = math.cos(pitch), math.sin(pitch)
    ox, oz = p.forward * c + p.height * s, -p.forward * s + p.height * c  # sensor origin, heading frame
    ux, uz = np.cos(a) * c - np.sin(a) * s, -np.cos(a) * s - np.sin(a) * c  # beam directions (down: uz < 0)
    near, far = (-z_axis, -z_axis + dz) if dz else (-z_axis, -z_axis)
    r = np.empty(len(a))
    for i in range(len(a)):
        r_near = (near - oz) / uz[i]
        if ox + r_near * ux[i] <= edge_x or not dz:
            r[i] = r_near
            continue
        r_face = (edge_x - ox) / ux[i]
        z_face = oz + r_face * uz[i]
        r[i] = r_face if dz > 0 and z_face < far else (far - oz) / uz[i]
    rng = np.random.default_rng(seed)
    return Scan(angle_min=p.angle_min, angle_increment=p.angle_increment, range_max=p.range_max, height=p.height,
                forward=p.forward, ranges=r + noise * rng.standard_normal(len(a)), stamp=0.0, seq=1)


@pytest.mark.parametrize("pitch", [0.0, 0.1])
@pytest.mark.parametrize("dz", [0.02, -0.02])
def test_kerb_watch_finds_a_step_where_it_is(dz: float, pitch: float) -> None:
    """A 2 cm step 0.7 m ahead (up or down, body level or leaning 0.1 rad) is one edge within 5 cm of it, of its sign
    and height; flat ground gives none."""
    from pr_sim.controllers.kerb import KerbParams, KerbWatch

    w = KerbWatch(KerbParams(up_speed=0.55, down_speed=0.25))
    for k in range(3):
        g = _cast(0.7, dz, pitch, seed=k)
        g.seq = k + 1
        w.on_cast(g, pitch, (2.0, 1.0, 0.0))
    real = [e for e in w.edges if e[3] >= 2]
    assert len(real) == 1, w.edges
    x, y, h, _ = real[0]
    assert abs(x - 2.7) < 0.05 and abs(y - 1.0) < 1e-9
    assert abs(h - dz) < 0.005
    flat = KerbWatch(KerbParams(up_speed=0.55, down_speed=0.25))
    for k in range(5):
        g = _cast(0.0, 0.0, pitch, seed=10 + k)
        g.seq = k + 1
        flat.on_cast(g, pitch, (0.0, 0.0, 0.0))
    assert flat.edges == []
    # ahead of the edge the speed cap brakes toward the crossing speed; none on flat ground
    v_at = w.cap(x - 0.4, 1.0, 0.0)  # KerbParams.lead before the edge as seen
    assert v_at == pytest.approx(0.55 if dz > 0 else 0.25, abs=1e-9)
    assert math.isinf(flat.cap(0.0, 0.0, 0.0))


def test_kerb_follower_needs_the_ground_ranger() -> None:
    import pr_sim

    with pytest.raises(InputError, match="ground_ranger = true"):
        pr_sim.run("follow-street", follower="leg-tracker-kerb", duration=0.1)


def test_kerb_follower_crosses_both_edges_on_the_ground(tmp_path: Path) -> None:
    """follow-street with the 2 cm kerb, leg-tracker-kerb: the robot reaches the face up at <= 0.6 m/s and the edge
    down at <= 0.3 m/s (measured 0.47, 0.21), both wheels stay loaded within 0.3 m of each edge, it does not fall
    (leg-tracker-plan meets the face at 1.15-1.26 m/s and both wheels leave the ground 0.28-0.31 s)."""
    import pr_sim

    text = (ROOT / "scenarios" / "follow-street.toml").read_text()
    f = tmp_path / "follow-street-kerb.toml"
    f.write_text(text.replace("[bounds]", _KERB + "[bounds]", 1))
    r = pr_sim.run(str(f), follower="leg-tracker-kerb", ground_ranger=True)
    assert r.metrics["status"] == "ok" and not r.metrics["unstable"]
    T = r.trace
    bx, v = np.asarray(T["base_x"]), np.asarray(T["v"])
    off = (np.asarray(T["fz_left"]) <= 0) & (np.asarray(T["fz_right"]) <= 0)
    for x0, v_max in ((6.0, 0.6), (7.5, 0.3)):
        i = int(np.searchsorted(bx, x0 - 0.08))  # the tyre meets the face about 6-8 cm ahead of the axle
        assert i < len(bx) and 0.0 < v[i] <= v_max, (x0, v[i] if i < len(v) else None)
        near = (bx > x0 - 0.3) & (bx < x0 + 0.3)
        assert not off[near].any(), x0
