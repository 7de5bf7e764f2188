"""`pr-sim bench`: a smoke test (figures present and sane; no timing is asserted)."""
from __future__ import annotations

import collections
import json
import math
import sys
import types

from pr_sim.bench.timing import JSON_KEYS, ROWS
from pr_sim.cli.main import main


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_bench_rows_startup_profile(tmp_path, capsys):
    out = tmp_path / "bench.json"
    rc = main(["bench", "--repeat", "2", "--set", "duration=0.5", "--profile", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    res = json.loads(out.read_text())
    assert [r["name"] for r in res["rows"]] == list(ROWS)
    assert res["control_steps"] == 500
    for r in res["rows"]:
        assert _positive(r["us_per_step"]["median"]) and _positive(r["real_time_factor"]["median"])
        assert _positive(r["ratio_to_bare"])
        assert r["us_per_step"]["min"] <= r["us_per_step"]["median"] <= r["us_per_step"]["max"]
        rtf = r["real_time_factor"]
        assert rtf["min"] <= rtf["median"] <= rtf["max"]
        # consistent: real-time factor = 1e6 us / (us per step) / 1000 steps per simulated second
        assert math.isclose(rtf["median"] * r["us_per_step"]["median"], 1e3, rel_tol=1e-9)
        assert r["name"] in text
        pr = r["ratio_per_round"]
        assert pr["n"] == 2 and 0 < pr["min"] <= pr["median"] <= pr["max"]
    assert res["rows"][0]["ratio_to_bare"] == 1.0 and res["rows"][0]["ratio_per_round"]["median"] == 1.0
    assert res["rows"][0]["replay_max_qpos_deviation"] == 0.0  # the replay retraces the closed loop exactly
    assert res["rows"][2]["engine"] == "compiled" and res["rows"][3]["engine"] == "compiled"
    assert [r["threads"] for r in res["rows"][4:]] == [1, 2]
    assert all("one compiled call per segment" in r["method"] for r in res["rows"][4:])  # the batch names its method
    assert "one compiled call per segment" in text
    assert _positive(res["loop_physics"]["us_per_step"]["median"]) and "physics calls alone" in text
    assert res["kernel"]["compiled"] or res["kernel"]["from_cache"]  # the bench says how the kernel came
    assert "the kernel: " in text
    # the --json keys: each row's median
    med = [r["us_per_step"]["median"] for r in res["rows"]]
    assert [res[k] for k in JSON_KEYS[:4]] == med[:4]
    assert res["batch_us_per_robot_step"] == {"1": med[4], "2": med[5]}
    assert res["loop_full_us"] > res["loop_compiled_us"]  # the full row adds truth, metrics, recording to the loop
    assert _positive(res["startup_s"]) and res["startup_s"] == res["startup"]["fixed_run_s"]["median"]
    assert _positive(res["startup"]["end_to_end_s"]["median"])
    assert res["startup"]["end_to_end_s"]["median"] > res["startup"]["end_to_end_s"]["loop_s"]["median"]
    assert "fixed start-up of pr-sim run" in text and "targets (issue 17" in text
    assert all(_positive(s["wall_s"]["median"]) for s in res["startup"]["subprocess"])
    assert _positive(res["startup"]["prepare"]["total prepare()"]["median"])
    parts = {p["part"].strip(): p["us_per_step"] for p in res["profile"]["parts"]}
    assert _positive(parts["loop total (Simulation.run)"])
    assert _positive(parts["sensors (SensorSuite.sample)"])
    assert any(k.startswith("C_roll") and _positive(v) for k, v in parts.items())
    assert {"cpu_count", "platform", "python", "mujoco", "date"} <= set(res["machine"])


def test_bench_reports_a_python_controller_on_the_python_path(tmp_path, capsys):
    """A controller without a compiled twin: the compiled rows run the Python path and say why (once on stderr,
    though the bench builds the run many times)."""
    out = tmp_path / "bench.json"
    (tmp_path / "mine.py").write_text("class Zero:\n    def reset(self, robot): pass\n"
                                      "    def update(self, meas, theta_ref): return 0.0\n")
    rc = main(["bench", "--repeat", "1", "--no-startup", "--set", "duration=0.2", "--set",
               f"roll_controller={tmp_path / 'mine.py'}:Zero", "--json", str(out)])
    cap = capsys.readouterr()
    text = cap.out
    assert rc == 0
    res = json.loads(out.read_text())
    assert res["rows"][2]["engine"] == "python" and "no compiled twin" in res["rows"][2]["engine_note"]
    assert cap.err.count("running the Python path") == 1, cap.err
    assert "ran the Python path" in text and res["startup_s"] is None


def test_bench_bad_repeat(capsys):
    assert main(["bench", "--repeat", "0"]) == 2
    assert "--repeat" in capsys.readouterr().err


def _mujoco_calls_of_a_run(scenario: str, overrides: dict) -> tuple[int, collections.Counter]:
    """The MuJoCo functions one plain Simulation.run calls, as the interpreter sees them (whatever their binding)."""
    import mujoco

    from pr_sim.experiment.runner import prepare

    names = {id(f): n for n, f in vars(mujoco).items() if callable(f)}
    _, _, sim = prepare(scenario, overrides)
    seen: collections.Counter = collections.Counter()

    def hook(frame, event, arg):
        if event == "c_call" and id(arg) in names:
            seen[names[id(arg)]] += 1

    sys.setprofile(hook)
    try:
        res = sim.run()
    finally:
        sys.setprofile(None)
    return res.n, seen


def test_profile_times_every_mujoco_call_of_the_loop():
    from pr_sim.bench.profile import PHYSICS, profile_loop

    ov = {"duration": 0.2, "engine": "python"}  # the profile instruments the Python loop
    steps, seen = _mujoco_calls_of_a_run("flat-turn", ov)
    physics = {n: c for n, c in seen.items() if not n.startswith(("get_", "set_"))}  # not the warning hook
    assert {"mj_step1", "mj_step2", "mj_forwardSkip"} <= set(physics)
    pf = profile_loop("flat-turn", ov, 1)
    assert pf["steps"] == steps
    timed: collections.Counter = collections.Counter()
    for p in pf["parts"]:
        if p["part"].strip().startswith(PHYSICS):
            timed[p["part"].strip()[len(PHYSICS):]] += round(p["calls_per_step"] * steps)
    assert timed == physics, (f"the loop's MuJoCo calls {dict(physics)} != the profile's timed calls {dict(timed)}")


def test_patch_functions_finds_every_binding():
    import mujoco

    from pr_sim.bench.instrument import Patches, patch_functions

    fake = types.ModuleType("pr_sim._bench_fake")
    fake.step = mujoco.mj_step  # as `from mujoco import mj_step as step` would bind it
    fake.nothing = None
    sys.modules[fake.__name__] = fake
    try:
        with Patches() as p:
            patch_functions(p, [mujoco.mj_step], lambda f: (lambda *a: f(*a)))
            assert fake.step is mujoco.mj_step
            assert fake.step.__name__ == "<lambda>"
            assert fake.nothing is None
        assert fake.step is mujoco.mj_step and mujoco.mj_step.__name__ == "mj_step"
    finally:
        del sys.modules[fake.__name__]


def test_bench_engines_reports_one_result_and_the_ratios(capsys):
    """`pr-sim bench --engines N`: every engine's summary identical, the speed-up and Dask ratio printed."""
    import pytest as _pytest

    _pytest.importorskip("distributed")
    from pr_sim.bench.engines import bench_engines, format_engines

    res = bench_engines("stand-still", 4, log=lambda s: None)
    assert res["same_summary"] is True
    assert set(res["rows"]) == {"local, 1 worker", "local, 2 workers", "dask LocalCluster, 2 workers"}
    assert all(r["wall_s"] > r["run_wall_s"] > 0 for r in res["rows"].values())
    text = format_engines(res)
    assert "speed-up from 1 to 2 workers" in text and "Dask LocalCluster / local pool" in text


def test_bench_engines_batch_row_gives_the_pools_summary():
    """`pr-sim bench --engines N` with numba: the study in batch mode too, the same summary, its ratio printed."""
    import pytest as _pytest

    _pytest.importorskip("numba")
    from pr_sim.bench.engines import BATCH_ROW, bench_engines, format_engines

    res = bench_engines("stand-still", 4, log=lambda s: None, dask=False, batch=True)
    assert res["same_summary"] is True
    assert set(res["rows"]) == {"local, 1 worker", "local, 2 workers", BATCH_ROW}
    assert res["rows"][BATCH_ROW]["wall_s"] > res["rows"][BATCH_ROW]["run_wall_s"] > 0
    assert res["batch_over_local"] > 0 and "batch mode / local pool" in format_engines(res)
