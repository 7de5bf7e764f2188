"""Recordings made for the scenario: layouts from the TOML, the bump's Fig. 12 scale, compare colours, titles."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pr_sim.errors import InputError
from pr_sim.experiment.params import resolve
from pr_sim.experiment.scenario import Scenario, load
from pr_sim.io.panels import VARIANT_COLORS, layout_for


def _layout(name: str):
    sc = load(name)
    return layout_for(sc.name, resolve(sc.params, {}), sc.bounds, sc.recording)


def test_every_packaged_scenario_chooses_a_layout_that_names_it() -> None:
    from pr_sim.experiment.scenario import available

    for name in available():
        sc = load(name)
        assert sc.recording.get("layout") in ("turn", "bump", "drive"), name
        assert _layout(name).title.startswith(f"{name}: ")


def test_bump_shows_roll_on_the_fig12_scale_with_the_plateau_window() -> None:
    lay = _layout("bump")
    roll = lay.main[0]
    assert "roll" in roll.key and roll.y_range is not None
    lo, hi = roll.y_range
    assert lo <= -0.02 and hi >= 0.02 and hi - lo <= 0.06  # the paper's Fig. 12 scale, not +/-0.4
    window = [b for b in roll.bands if "window" in b.label]
    assert window and (window[0].t0, window[0].t1) == (2.5, 3.4) and 0.005 in window[0].levels
    on_bump = [b for b in roll.bands if "on the bump" in b.label]
    assert on_bump and abs(on_bump[0].t0 - 1.0) < 0.05 and abs(on_bump[0].t1 - 3.5) < 0.05
    assert all(s.column != "roll_balance" for s in roll.series)  # the spiky balance angle has its own panel
    assert any(s.column == "roll_balance" and s.smooth_s > 0 for t in lay.tabs for s in t.series)


def test_noisy_signals_are_drawn_first() -> None:
    for name in ("flat-turn", "bump"):
        for spec in _layout(name).plots:
            roles = [s.role for s in spec.series]
            if "noisy" in roles:
                assert roles.index("noisy") < roles.index("main")
                assert roles[-1] == "main", (name, spec.key)


def test_compare_colours_are_distinct_and_named() -> None:
    from pr_sim.io.recording.plots import _style

    lay = _layout("flat-turn")
    roll = next(s for s in lay.main[1].series if s.role == "main")
    colours = [_style(roll, k, 3)[0] for k in range(3)]
    assert len(set(colours)) == 3
    for a in range(3):
        for b in range(a + 1, 3):
            assert np.linalg.norm(np.subtract(colours[a], colours[b])) > 150  # far apart in RGB
    assert len({n for n, _ in VARIANT_COLORS}) == len(VARIANT_COLORS)


def test_recording_table_is_checked() -> None:
    with pytest.raises(InputError, match="recording.layout"):
        Scenario("x", "d", recording={"layout": "fancy"})
    with pytest.raises(InputError, match="columns"):
        Scenario("x", "d", recording={"panels": [{"title": "t", "columns": []}]})
    sc = Scenario("x", "d", params={"window_start": 1.0, "window_end": 2.0},
                  recording={"panels": [{"title": "roll", "columns": ["roll"], "y_range": [-0.1, 0.1],
                                         "window": True}]})
    lay = layout_for(sc.name, resolve(sc.params, {}), sc.bounds, sc.recording)
    assert lay.main[0].title == "roll" and lay.main[0].y_range == (-0.1, 0.1) and lay.main[0].bands


def test_smoothing_keeps_the_mean_and_cuts_the_noise() -> None:
    from pr_sim.io.recording.plots import smooth

    t = np.arange(0, 5, 1e-3)
    rng = np.random.default_rng(0)
    x = 0.3 + rng.normal(0, 1.0, t.size)
    y = smooth(x, t, 0.1)
    assert abs(np.mean(y) - 0.3) < 0.05 and np.std(y[200:-200]) < 0.15 and not np.isnan(y).any()
    assert math.isclose(float(smooth(np.ones(10), t[:10], 0.0)[3]), 1.0)
