"""C_WIP over the baggage envelope (issue 13): the nominal LQR's pitch loop fails with 15-20 kg at 0.8 m; the
envelope design and the scheduled blend keep every grid point stable (rigid-rolling model of the MuJoCo robot)."""
from __future__ import annotations

import numpy as np
import pytest

from pr_sim.controllers.wip_robust import ENVELOPE_GAINS, J_HEAVY, J_LIGHT


@pytest.fixture(scope="module")
def model():
    from pr_sim.sim.model import compile_spec, load_spec

    return compile_spec(load_spec())


@pytest.fixture(scope="module")
def nominal(model):
    from pr_sim.design.lqr import design_wip

    return np.array(design_wip(model, 1e-3))


def test_frozen_envelope_gains_are_the_design(model) -> None:
    from pr_sim.design.wip_envelope import design_envelope_wip

    assert np.allclose(design_envelope_wip(model, 1e-3), ENVELOPE_GAINS, rtol=1e-4)


def test_the_nominal_design_pitches_over_with_heavy_high_baggage(model, nominal) -> None:
    from pr_sim.design.wip_envelope import envelope_poles

    poles = envelope_poles(model, 1e-3, nominal)
    assert poles[(0.0, 0.3)] < -1.0  # the design point is fine
    assert poles[(15.0, 0.8)] > 0.5 and poles[(20.0, 0.8)] > 0.5  # unstable: what the envelope map showed


def test_the_envelope_design_is_stable_over_the_whole_grid(model) -> None:
    from pr_sim.design.wip_envelope import envelope_poles

    poles = envelope_poles(model, 1e-3, ENVELOPE_GAINS)
    assert len(poles) == 13
    assert max(poles.values()) < -1.0, poles


@pytest.mark.parametrize("alpha_error", [-0.3, 0.0, 0.3])
def test_the_scheduled_blend_is_stable_with_the_load_estimate_off(model, nominal, alpha_error) -> None:
    """alpha from the true J at each grid point, off by +-0.3 (a J_hat error of about 1.8 kg m^2)."""
    from pr_sim.design.wip_envelope import envelope_poles, loaded_model
    from pr_sim.sim.model import model_facts

    env = np.array(ENVELOPE_GAINS)
    for mass in (0.0, 5.0, 10.0, 15.0, 20.0):
        for h in (0.3, 0.55, 0.8):
            f = model_facts(loaded_model(model, mass, h))
            J = f.roll_inertia_axis
            a = float(np.clip((J - J_LIGHT) / (J_HEAVY - J_LIGHT) + alpha_error, 0.0, 1.0))
            pole = envelope_poles(model, 1e-3, nominal + a * (env - nominal), [(mass, h)])[(mass, h)]
            assert pole < -1.0, (mass, h, a, pole)


def test_the_scheduled_wip_without_a_load_estimate_is_refused_before_the_run() -> None:
    import pr_sim

    with pytest.raises(pr_sim.InputError, match="load estimate"):
        pr_sim.run("flat-turn", wip_design="scheduled", roll_controller="lateral-accel", duration=0.1)


def test_the_scheduled_wip_follows_the_load_estimate(run_scenario) -> None:
    """flat-turn-load: alpha 0 with the robot empty (J_hat ~3.5), toward the envelope gains with the 10 kg on."""
    tr = run_scenario("flat-turn-load").trace
    t, a = tr["t"], tr["wip_alpha"]
    assert a[(t > 5.0) & (t < 9.0)].max() == 0.0
    loaded = a[(t > 11.0) & (t < 13.0)].mean()
    assert 0.0 < loaded < 0.5  # J_hat ~7.2: (7.2 - 6.5) / 6
