"""C_WIP's reference feed-forward (controllers/wip_feedforward.py): a speed ramp tracked without lag or overshoot."""
from __future__ import annotations

import numpy as np
import pytest


def _speed_error(run) -> np.ndarray:
    return np.asarray(run.trace["v"]) - np.asarray(run.trace["v_ref"])


def test_feedforward_tracks_the_straight_ramp(run_scenario) -> None:
    """straight: 0 -> 1 m/s over 2.5 s. Without feed-forward the speed lags, then overshoots by ~0.17 m/s
    (the non-minimum-phase zero at 4.2 rad/s); with it the lean is planned from the timeline ahead."""
    off = _speed_error(run_scenario("straight", wip_feedforward=False))
    on = _speed_error(run_scenario("straight", wip_feedforward=True))
    assert np.max(off) > 0.1
    assert np.max(np.abs(on)) <= 0.03


def test_feedforward_leaves_steady_driving_unchanged(run_scenario) -> None:
    off = run_scenario("flat-turn", wip_feedforward=False).metrics
    on = run_scenario("flat-turn", wip_feedforward=True).metrics
    for k in ("steady_v", "steady_omega", "steady_roll", "steady_a_y_true"):
        assert on[k] == pytest.approx(off[k], abs=1e-3), k


def test_zero_is_the_pendulum_zero() -> None:
    """w^2 = k22 / (m12 + m22): the zero of the torque -> wheel-angle transfer of the reduced model."""
    import pr_sim
    from pr_sim.design.lqr import reduced_models, wip_feedforward

    m = pr_sim.load("straight").model
    sag, _ = reduced_models(m)
    _, _, _, lean, w = wip_feedforward(m)
    M, K, B = sag.M, sag.K, sag.B[:, 0]
    s2 = w * w  # numerator of phi / u: (m22 s^2 - k22) b1 - m12 s^2 b2
    assert (M[1, 1] * s2 - K[1, 1]) * B[0] - M[0, 1] * s2 * B[1] == pytest.approx(0.0, abs=1e-9)
    assert 3.0 < w < 6.0 and 0.005 < lean < 0.03
