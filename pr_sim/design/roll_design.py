"""Reproducible design of C_fb's gains Kp, Kd and roll-off (paper, eq. 17) and of the
disturbance observer's bandwidth (eq. 16).

The paper says only that "Kp and Kd are selected to stabilize the feedback
control system" and sets a bandwidth target of 1 Hz (6.28 rad/s). This
module makes the choice a re-runnable grid search on the roll loop broken
at the plant input, with the whole discrete controller (observer, C_fb,
differenced gyro) in the loop, on the design plants (by default the
linearised MuJoCo roll plant at the straight-drive and steady-turn
operating points, with the nominal J the simulator gives the controller).

Constraints, on every design plant:

* closed loop stable (eigenvalues of the closed-loop state matrix);
* gain margin >= 6 dB upward *and* downward (the plant is open-loop
  unstable, so a gain reduction destabilises too);
* phase margin >= 35 deg;
* every gain crossover at or above the 1 Hz bandwidth target;
* integral action: Kp / Kd >= the target crossover / 4. Through the
  disturbance observer (1 - Q has a zero at s = 0) C_fb acts as a PID on
  the a_d error whose integral zero is Kp / Kd; the usual rule puts it no
  lower than a quarter of the crossover, so a steady a_y error (turn,
  v != v_ref, payload) is removed within about a second.

Objective (``DesignSpec.objective``):

* ``"margin"`` (default): the largest worst-case normalised margin
  min(GM+/6 dB, GM-/6 dB, PM/35 deg) among the points whose closed-loop RMS
  roll torque from the simulator's sensor noise (accelerometer 0.01 m/s^2,
  gyro 0.0017 rad/s per sample) stays within ``noise_budget`` (1 N m, 3 %
  of the actuator's 35 N m). Differencing the gyro turns its noise into
  about 1 m/s^2 on a_d, so without a roll-off C_fb's high-frequency gain
  Kd * omega_a gives over 100 N m of torque noise; the roll-off corner
  trades that noise against phase margin, and is the main knob.
* ``"noise"``: the smallest torque noise; it lands exactly on a margin bound.
* ``"bandwidth"``: the highest worst-case crossover. On the MuJoCo plant the
  margins stay above spec up to crossovers near 30 rad/s, so this runs to the
  edge of the grid with hundreds of N m of torque noise; it is not the default.

Ties go to the larger worst-case normalised margin.

The observer's bandwidth is on the grid since the compliant tyres (issue 12): with the paper's
2 Hz Q(s) no (Kp, Kd, roll-off) meets the margins, because the axle housing's roll-bounce mode on
its tyres (25 Hz) reaches the loop through a_d; a faster observer (its J theta'' - tau path is
collocated with the torque) lets C_fb run with half the gain. See docs/roll-loop.md.
``pr-sim design-roll`` re-runs it on the linearised MuJoCo plants and prints the result.
"""
from __future__ import annotations

import itertools
import sys
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pr_sim.controllers.roll_lateral_accel import LateralAccelParams
from pr_sim.design import analysis as an


@dataclass(frozen=True, slots=True)
class DesignSpec:
    """Targets and search grid of the gain design (SI units)."""

    gm_db: float = 6.0
    """Minimum gain margin, upward and downward [dB]."""
    pm_deg: float = 35.0
    """Minimum phase margin [deg]."""
    min_crossover: float = 2.0 * math.pi * 1.0
    """Bandwidth target: every gain crossover at or above this [rad/s]."""
    integral_zero: float = 2.0 * math.pi * 1.0 / 4.0
    """Minimum Kp / Kd, the integral zero of C_fb through the observer [rad/s]."""
    objective: str = "margin"
    """'margin' (largest margin within the noise budget), 'noise' or 'bandwidth'."""
    noise_budget: float = 1.0
    """Largest closed-loop RMS roll torque from sensor noise, objective 'margin' [N m]."""
    sensor_sigma: tuple[float, float] = (0.01, 0.0017)
    """Per-sample noise of the accelerometer [m/s^2] and gyro [rad/s] (simulator defaults)."""
    kp_grid: tuple[float, ...] = tuple(float(x) for x in np.geomspace(1.5, 30.0, 14))
    """Candidate Kp [N m / (m/s^2)]."""
    kd_grid: tuple[float, ...] = tuple(float(x) for x in np.geomspace(0.8, 6.0, 16))
    """Candidate Kd [N m s / (m/s^2)]."""
    rolloff_hz: tuple[float | None, ...] = (None, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0)
    """Candidate corners of the second-order roll-off C_r [Hz]; None = the paper's C_fb."""
    rolloff_zeta: tuple[float, ...] = (0.5, 0.7, 0.9)
    """Candidate damping ratios of C_r."""
    observer_hz: tuple[float, ...] = (2.0, 3.0, 4.0, 5.0, 6.0)
    """Candidate bandwidths of the disturbance observer's Q(s) [Hz] (the paper's is 2 Hz). Capped at
    6 Hz, a quarter of the axle housing's roll-bounce mode on its tyres (160 rad/s, 25 Hz, zeta 0.53
    in the linearised MuJoCo plant), above which the plant is no longer J s^2 for the observer."""
    n_freq: int = 2500
    """Frequency points for the margins."""


@dataclass(frozen=True, slots=True)
class Candidate:
    """One evaluated gain set with its per-plant loop data."""

    params: LateralAccelParams
    loops: dict[str, dict[str, float]] = field(default_factory=dict)
    feasible: bool = False

    def worst(self, key: str) -> float:
        """Smallest value of one margin/crossover entry over the plants."""
        return min(v[key] for v in self.loops.values())

    def margin_ratio(self, spec: DesignSpec) -> float:
        """Worst normalised margin min(GM+/gm, GM-/gm, PM/pm) over the plants."""
        return min(min(v["gm_up_db"] / spec.gm_db, v["gm_down_db"] / spec.gm_db,
                       v["pm_deg"] / spec.pm_deg) for v in self.loops.values())


@dataclass(frozen=True)
class _Prepared:
    """A design case with its plant's frequency response computed once."""

    case: an.PlantCase
    omega: np.ndarray
    plant_resp: np.ndarray


def _prepare(cases: list[an.PlantCase], spec: DesignSpec) -> list[_Prepared]:
    out = []
    for c in cases:
        omega = an.frequency_grid(c.plant.dt, spec.n_freq)
        out.append(_Prepared(c, omega, an.frequency_response(c.plant, omega)))
    return out


def evaluate(params: LateralAccelParams, cases: list[an.PlantCase] | list[_Prepared],
             spec: DesignSpec) -> Candidate:
    """Closed-loop stability and margins of ``params`` on every case; feasible if all specs hold.

    L(e^{jw}) = -K_y(e^{jw}) P(e^{jw}) from the two frequency responses;
    stability from the eigenvalues of the closed-loop state matrix.
    """
    prepared = [c if isinstance(c, _Prepared) else _prepare([c], spec)[0] for c in cases]
    loops: dict[str, dict[str, float]] = {}
    for pc in prepared:
        case = pc.case
        k_y = an.feedback_controller(case.params(params), case.robot)
        if np.max(np.abs(np.linalg.eigvals(an.closed_loop_matrix(k_y, case.plant)))) >= 1.0:
            return Candidate(params, loops, False)
        resp = -(an.frequency_response(k_y, pc.omega) @ pc.plant_resp)[:, 0, 0]
        m = an.margins_from_response(pc.omega, resp)
        loops[case.name] = {k: m[k] for k in ("gm_up_db", "gm_down_db", "pm_deg", "crossover")}
        loops[case.name]["min_crossover"] = min(m["crossovers"], default=math.nan)
        loops[case.name]["torque_noise_rms"] = an.torque_noise_rms(k_y, case.plant, spec.sensor_sigma)
    ok = params.Kp >= spec.integral_zero * params.Kd and all(
        v["gm_up_db"] >= spec.gm_db and v["gm_down_db"] >= spec.gm_db
        and v["pm_deg"] >= spec.pm_deg and v["min_crossover"] >= spec.min_crossover
        for v in loops.values())
    return Candidate(params, loops, ok)


def _score(c: Candidate, spec: DesignSpec) -> tuple[float, float]:
    """Objective, then the worst normalised margin as tie-break."""
    noise = max(v["torque_noise_rms"] for v in c.loops.values())
    if spec.objective == "margin":
        return (float(noise <= spec.noise_budget), c.margin_ratio(spec))
    primary = -noise if spec.objective == "noise" else c.worst("crossover")
    return (primary, c.margin_ratio(spec))


def design_gains(cases: list[an.PlantCase], spec: DesignSpec = DesignSpec(),
                 base: LateralAccelParams = LateralAccelParams(),
                 verbose: bool = False) -> tuple[Candidate, list[Candidate]]:
    """Grid search of (observer bandwidth, roll-off, Kd, Kp); returns the best feasible candidate and all feasible ones.

    Raises RuntimeError if no grid point meets the specification.
    """
    prepared = _prepare(cases, spec)
    feasible: list[Candidate] = []
    for fob, fr, zr in itertools.product(spec.observer_hz, spec.rolloff_hz, spec.rolloff_zeta):
        if fr is None and zr != spec.rolloff_zeta[0]:
            continue  # no roll-off: its damping is irrelevant
        omega_r = None if fr is None else 2.0 * math.pi * fr
        point = replace(base, omega_r=omega_r, zeta_r=zr, omega_ob=2.0 * math.pi * fob)
        for kd in spec.kd_grid:
            for kp in (kp for kp in spec.kp_grid if kp >= spec.integral_zero * kd):
                c = evaluate(replace(point, Kp=kp, Kd=kd), prepared, spec)
                if c.feasible:
                    feasible.append(c)
        if verbose:
            print(f"observer {fob} Hz, roll-off {fr} Hz, zeta {zr}: {len(feasible)} feasible so far",
                  file=sys.stderr)
    if not feasible:
        raise RuntimeError("no (Kp, Kd, roll-off, observer bandwidth) on the grid meets the margins")
    best = max(feasible, key=lambda c: _score(c, spec))
    return best, feasible


def report(best: Candidate, extra: list[an.PlantCase] | None = None,
           spec: DesignSpec = DesignSpec()) -> dict[str, Any]:
    """The chosen gains with margins on the design plants and on ``extra`` plants (e.g. the paper's)."""
    p = best.params
    out: dict[str, Any] = {
        "Kp": p.Kp, "Kd": p.Kd,
        "rolloff_hz": None if p.omega_r is None else p.omega_r / (2 * math.pi),
        "zeta_r": p.zeta_r, "observer_hz": p.omega_ob / (2 * math.pi), "design_loops": best.loops,
    }
    if extra:
        out["other_loops"] = evaluate(p, extra, spec).loops
    return out
