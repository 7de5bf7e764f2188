"""`pr-sim bench`: a smoke test (figures present and sane; no timing is asserted)."""
from __future__ import annotations

import json
import math

from pr_sim.bench.harness import ROWS
from pr_sim.cli.main import main


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_bench_rows_startup_profile(tmp_path, capsys):
    out = tmp_path / "bench.json"
    rc = main(["bench", "--repeat", "1", "--set", "duration=0.5", "--profile", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    res = json.loads(out.read_text())
    assert [r["name"] for r in res["rows"]] == list(ROWS)
    assert res["control_steps"] == 500
    for r in res["rows"]:
        assert _positive(r["us_per_step"]["median"]) and _positive(r["real_time_factor"]["median"])
        assert _positive(r["ratio_to_bare"])
        assert r["us_per_step"]["min"] <= r["us_per_step"]["median"] <= r["us_per_step"]["max"]
        assert r["name"] in text
    assert res["rows"][0]["ratio_to_bare"] == 1.0
    assert res["rows"][0]["replay_max_qpos_deviation"] == 0.0  # the replay retraces the closed loop exactly
    assert all(_positive(s["wall_s"]["median"]) for s in res["startup"]["subprocess"])
    assert _positive(res["startup"]["prepare"]["total prepare()"]["median"])
    parts = {p["part"].strip(): p["us_per_step"] for p in res["profile"]["parts"]}
    assert _positive(parts["loop total (Simulation.run)"])
    assert _positive(parts["sensors (SensorSuite.sample)"])
    assert any(k.startswith("C_roll") and _positive(v) for k, v in parts.items())
    assert {"cpu_count", "platform", "python", "mujoco", "date"} <= set(res["machine"])


def test_bench_bad_repeat(capsys):
    assert main(["bench", "--repeat", "0"]) == 2
    assert "--repeat" in capsys.readouterr().err
