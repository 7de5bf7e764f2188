"""The LQR gain cache (pr_sim.design.gain_cache): a cached design is the computed one bit for bit, a run is
the same with and without the cache, and the key changes with everything the design reads."""
from __future__ import annotations

import json

import numpy as np
import pytest

from pr_sim.design import gain_cache
from pr_sim.design.lqr import WheelGains, WipWeights, design_wheel_gains


@pytest.fixture
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("PR_SIM_CACHE_DIR", str(d))
    monkeypatch.delenv("PR_SIM_CACHE", raising=False)
    return d


def _nominal():
    from pr_sim.sim.model import DEFAULT_SCENE, compile_spec, load_spec

    return compile_spec(load_spec(DEFAULT_SCENE))


def _bits(g: WheelGains) -> list[str]:
    return [float(x).hex() for x in (g.k_pitch, g.k_wheel_rate, g.k_pitch_rate, g.k_int, g.k_yaw_rate,
                                     g.k_yaw_int, *g.feedforward)]


def test_cached_gains_are_the_computed_ones_bit_for_bit(cache, monkeypatch):
    m = _nominal()
    monkeypatch.setenv("PR_SIM_CACHE", "0")
    computed = design_wheel_gains(m, 0.001)
    assert not cache.exists()  # off: nothing written
    monkeypatch.delenv("PR_SIM_CACHE")
    first = design_wheel_gains(m, 0.001)  # computes and stores
    files = list((cache / "wheel-gains").glob("*.json"))
    assert len(files) == 1
    second = design_wheel_gains(m, 0.001)  # reads
    assert _bits(first) == _bits(second) == _bits(computed)
    assert first == second == computed and len(second.feedforward) == len(computed.feedforward) == 5
    assert computed.k_pitch < 0 < computed.k_yaw_rate  # the designed (stabilising) signs, not zeros


def test_the_cache_is_read_not_recomputed(cache):
    """A planted entry under the right key is what comes back: the second design is the file's."""
    m = _nominal()
    design_wheel_gains(m, 0.001)
    (f,) = (cache / "wheel-gains").glob("*.json")
    entry = json.loads(f.read_text())
    entry["value"][0] = {"f": (1.5).hex()}
    f.write_text(json.dumps(entry))
    assert design_wheel_gains(m, 0.001).k_pitch == 1.5


def test_a_corrupt_entry_is_ignored_and_rewritten(cache):
    m = _nominal()
    good = design_wheel_gains(m, 0.001)
    (f,) = (cache / "wheel-gains").glob("*.json")
    f.write_text("{not json")
    assert _bits(design_wheel_gains(m, 0.001)) == _bits(good)
    assert json.loads(f.read_text())["key"] == f.stem


def test_the_key_follows_the_model_the_period_and_the_weights():
    m = _nominal()
    base = gain_cache.key(m, "design_wheel_gains", 0.001, WipWeights())
    assert base == gain_cache.key(m, "design_wheel_gains", 0.001, WipWeights())
    assert base != gain_cache.key(m, "design_wheel_gains", 0.002, WipWeights())
    assert base != gain_cache.key(m, "design_wheel_gains", 0.001, WipWeights(pitch_max=0.06))
    upper = m.body("upper").id if m.body("upper") is not None else 1
    m.body_mass[upper] *= 1.0 + 1e-12  # one ulp-scale change of one mass
    assert gain_cache.key(m, "design_wheel_gains", 0.001, WipWeights()) != base
    m2 = _nominal()
    m2.tex_data[:] = 0  # texture pixels do not enter the dynamics (nor the key)
    assert gain_cache.key(m2, "design_wheel_gains", 0.001, WipWeights()) == base


def test_a_run_is_bit_identical_with_and_without_the_cache(cache, monkeypatch):
    """The whole trace and the metrics of a turn: cache off, cold (computed and stored), warm (read back)."""
    import pr_sim

    def run():
        r = pr_sim.run("flat-turn", duration=1.5, seed=3)
        return r.trace, {k: v for k, v in r.metrics.items() if "wall" not in k and "real_time" not in k}

    monkeypatch.setenv("PR_SIM_CACHE", "0")
    off_trace, off_metrics = run()
    monkeypatch.delenv("PR_SIM_CACHE")
    assert not cache.exists()
    cold_trace, cold_metrics = run()
    assert list((cache / "wheel-gains").glob("*.json"))
    warm_trace, warm_metrics = run()
    for other in (cold_trace, warm_trace):
        assert list(other) == list(off_trace) and other.rows == off_trace.rows == 1500
        for c in off_trace:
            assert np.asarray(other[c]).tobytes() == np.asarray(off_trace[c]).tobytes(), c
    assert json.dumps(cold_metrics, sort_keys=True, default=str) == json.dumps(off_metrics, sort_keys=True, default=str)
    assert json.dumps(warm_metrics, sort_keys=True, default=str) == json.dumps(off_metrics, sort_keys=True, default=str)
    assert abs(off_metrics["max_abs_roll"]) > 1e-3  # a real turn was simulated


def test_an_unwritable_cache_folder_changes_nothing(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("PR_SIM_CACHE_DIR", str(blocker / "cache"))  # cannot be created
    monkeypatch.delenv("PR_SIM_CACHE", raising=False)
    m = _nominal()
    monkeypatch.setenv("PR_SIM_CACHE", "off")
    ref = design_wheel_gains(m, 0.001)
    monkeypatch.delenv("PR_SIM_CACHE")
    assert _bits(design_wheel_gains(m, 0.001)) == _bits(ref)
