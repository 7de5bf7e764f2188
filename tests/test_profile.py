"""`pr-sim bench --profile` counts every MuJoCo call of the loop as physics (issue 17: mj_forwardSkip was once
missing, about 5 us per step put on the Python side). The loop's MuJoCo functions are read from the source of
pr_sim/sim/loop.py, so a call added to the loop later is checked too."""
from __future__ import annotations

import ast
import collections
import inspect

import pytest
from test_bench import _mujoco_calls_of_a_run  # what the interpreter sees the loop call (sys.setprofile)

import pr_sim.sim.loop as loop_mod
from pr_sim.bench.profile import PHYSICS, PHYSICS_TOTAL, profile_loop


def _mujoco_refs(node: ast.AST) -> set[str]:
    """Names ``mj...`` of every ``mujoco.NAME`` reference below ``node``."""
    return {n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name)
            and n.value.id == "mujoco" and n.attr.startswith("mj_")}


def loop_mujoco_functions() -> set[str]:
    """The MuJoCo functions that ClosedLoop.start and ClosedLoop.advance call, directly or through the
    module-level helpers of loop.py they call (e.g. ``_acc_stage``), from the source."""
    tree = ast.parse(inspect.getsource(loop_mod))
    helpers = {f.name: f for f in tree.body if isinstance(f, ast.FunctionDef)}
    cls = next(c for c in tree.body if isinstance(c, ast.ClassDef) and c.name == "ClosedLoop")
    methods = [f for f in cls.body if isinstance(f, ast.FunctionDef) and f.name in ("start", "advance")]
    assert len(methods) == 2
    names: set[str] = set()
    todo, seen = list(methods), set()
    while todo:
        fn = todo.pop()
        if fn.name in seen:
            continue
        seen.add(fn.name)
        names |= _mujoco_refs(fn)
        todo += [helpers[n.func.id] for n in ast.walk(fn) if isinstance(n, ast.Call)
                 and isinstance(n.func, ast.Name) and n.func.id in helpers]
    return names


def test_the_source_names_the_split_step():
    names = loop_mujoco_functions()
    assert {"mj_step1", "mj_step2", "mj_forwardSkip"} <= names, names


@pytest.mark.parametrize("scenario", ["flat-turn", "bump"])
def test_profile_physics_share_holds_every_mujoco_call_of_the_loop(scenario):
    ov = {"duration": 0.3, "engine": "python"}  # the profile instruments the Python loop
    steps, called = _mujoco_calls_of_a_run(scenario, ov)
    source = loop_mujoco_functions()
    pf = profile_loop(scenario, ov, 1)
    assert pf["steps"] == steps
    rows = [(p["part"].strip(), p["us_per_step"], p["calls_per_step"]) for p in pf["parts"]]
    timed = collections.Counter()
    physics_us = 0.0
    for part, us, cps in rows:
        if part.startswith(PHYSICS):
            timed[part[len(PHYSICS):]] += round(cps * steps)
            physics_us += us
    called = collections.Counter({n: c for n, c in called.items() if n.startswith("mj")})
    for name in source & set(called):  # what the loop's source calls, and this run reached
        assert timed[name] == called[name], f"{name}: called {called[name]} times, profiled {timed[name]}"
    assert {"mj_step1", "mj_step2", "mj_forwardSkip"} <= set(timed)
    assert timed["mj_forwardSkip"] >= steps and timed["mj_step1"] >= steps and timed["mj_step2"] == steps
    total = next(us for part, us, _ in rows if part == PHYSICS_TOTAL.strip())
    assert total == pytest.approx(physics_us, rel=1e-9, abs=1e-9)  # the share is the sum of those rows
    assert timed == collections.Counter({n: c for n, c in called.items() if not n.startswith(("get_", "set_"))})
