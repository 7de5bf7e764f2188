"""Estimate of the upper body's roll inertia J and M h from a two-tone torque dither (lock-in), sensors only.

The roll dynamics about the pivot (linear, small angles) are

    J theta'' = tau + M h a_d - c theta' (+ Coulomb friction)

with a_d = a_y + l theta'' the specific force at the pivot (eq. 12 with k = l). A least-squares fit of
that relation on the closed loop's own signals is biased: without an external excitation the loop's
signals obey the *controller's* relation as much as the plant's, and under the lateral-accel loop
a_d ~ l theta'' makes the two regressors nearly collinear. (Measured: the band-passed RLS of the first
version drifted from J 6.4, right at 1 s, to 4.0 in a steady turn with 10 kg at 0.55 m; true 6.33.)

Here the controller adds a known dither, two small sines at :attr:`LockInParams.freqs`, and the
estimator demodulates the applied torque, the differenced gyro theta'' and a_d at each frequency
(lock-in: multiply by cos and sin, two cascaded first-order low-passes). Every signal at a dither
frequency obeys the plant relation whatever the loop does, and the sensor noise and the manoeuvres,
uncorrelated with the dither, average out (an instrumental-variable estimate). The complex amplitudes
give, per frequency, T = J H - (M h) A + c H / (i w) (T, H, A: tau, theta'', a_d); the two frequencies
give four real equations, solved by least squares at each :meth:`LoadEstimator.estimate`. J is well
identified (J w^2 is 5-30 times M h g at 4-7 Hz); M h is the small, nearly collinear remainder: fitted
freely it swung by +-20 kg m and dragged J by +-20 % with it (measured), so it is tied to J by a prior
(the baggage's cg at 0.55 m) and the fit is over J and c. Pure Python floats per step (no allocation).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class LockInParams:
    """Dither and demodulation settings (SI units)."""

    freqs: tuple[float, float] = (4.0, 7.0)
    """The two dither frequencies [Hz]. Measured (turn 1, straight, turn-load; docs/baggage.md): at 2.5 and
    4 Hz the cg's vibration shows in the balance angle (smoothed over 0.2 s) as +-0.01 rad; at 8-16 Hz the
    estimate is biased high by 25-35 % unloaded (more sticking of the joint's Coulomb friction at the smaller
    motion); 4 and 7 Hz: within 2-11 %."""
    amplitude: float = 0.6
    """Amplitude of each sine for the nominal J [N m]; the controller scales it with its gain scale, so the
    roll acceleration it causes stays about the same whatever the load (0.2 rad/s^2, 0.3 mrad at 4 Hz).
    Smaller is less felt but more biased by the joint's 0.3 N m Coulomb friction (0.3 N m: J_hat +15-20 %
    unloaded; 1.0 N m: +3-6 %, with +-0.006 rad of the cg's vibration in the smoothed balance angle)."""
    tau_avg: float = 0.3
    """Time constant of each of the two cascaded low-passes of the lock-in [s]."""
    min_excitation: float = 1e-4
    """Smallest sum of |theta''|^2 amplitudes [(rad/s^2)^2] for an estimate (below: the last is kept)."""


class LoadEstimator:
    """Lock-in estimate of J [kg m^2] and M h [kg m] (see the module docstring)."""

    def __init__(self, p: LockInParams, dt: float) -> None:
        self.p = p
        self.dt = dt
        self._a = dt / p.tau_avg
        self._rot = [(math.cos(2 * math.pi * f * dt), math.sin(2 * math.pi * f * dt)) for f in p.freqs]
        self._w = [2 * math.pi * f for f in p.freqs]
        self.reset()

    def reset(self) -> None:
        self._ph = [[1.0, 0.0] for _ in self.p.freqs]  # cos, sin of each tone's phase
        # per tone: 6 products (tau c, tau s, thdd c, thdd s, ad c, ad s) x 2 low-pass stages
        self._z = [[0.0] * 12 for _ in self.p.freqs]
        self.excitation = 0.0
        """Sum over the tones of |theta''|^2 at the last estimate [(rad/s^2)^2]."""

    def dither(self, scale: float) -> float:
        """The dither torque for the current phase [N m] (``scale`` x amplitude x sum of the sines)."""
        return scale * self.p.amplitude * sum(ph[1] for ph in self._ph)

    def advance(self) -> None:
        """Move the tones' phases one control period on (call once per step, after :meth:`dither`)."""
        for ph, (c, s) in zip(self._ph, self._rot):
            ph[0], ph[1] = ph[0] * c - ph[1] * s, ph[0] * s + ph[1] * c

    def update(self, tau: float, thdd: float, ad: float) -> None:
        """Demodulate one sample: the torque applied over the last period, theta'' over it, a_d at its end."""
        a = self._a
        for ph, z in zip(self._ph, self._z):
            c, s = ph
            for i, x in enumerate((tau * c, tau * s, thdd * c, thdd * s, ad * c, ad * s)):
                z[i] += a * (x - z[i])
                z[6 + i] += a * (z[i] - z[6 + i])

    def renormalise(self) -> None:
        """Keep the tones' phasors on the unit circle (rounding drift; call now and then)."""
        for ph in self._ph:
            n = 1.0 / math.hypot(ph[0], ph[1])
            ph[0] *= n
            ph[1] *= n

    def estimate(self, mh_of_j: tuple[float, float]) -> tuple[float, float] | None:
        """(J, M h) from the demodulated amplitudes by least squares, or None without enough excitation.

        M h is not identified apart from J at these frequencies (its term is the small remainder and is
        nearly collinear with J's); it is tied to J by the prior ``mh_of_j`` = (M h at J = 0, 1 / h_prior):
        M h = mh_of_j[0] + J mh_of_j[1] (baggage at h_prior above the roll axis), and the fit is over J and c.
        """
        m0, m1 = mh_of_j
        rows, rhs, exc = [], [], 0.0
        for z, w in zip(self._z, self._w):
            tr, ti, hr, hi, ar, ai = z[6:]
            exc += hr * hr + hi * hi
            # T = J H - (m0 + m1 J) A + c H / (i w);  H / (i w) = (hi - i hr) / w
            rows += [(hr - m1 * ar, hi / w), (hi - m1 * ai, -hr / w)]
            rhs += [tr + m0 * ar, ti + m0 * ai]
        self.excitation = exc
        if exc < self.p.min_excitation:
            return None
        sol, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
        J = float(sol[0])
        return J, m0 + m1 * J
