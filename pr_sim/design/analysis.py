"""Frequency-domain analysis of the roll loop (paper, section III-B; Fig. 7).

* Continuous transfer functions of the paper's 1-DOF roll model:
  (9) theta/tau, (11) a_y/tau, (13) a_d/tau with a_d = a_y + k theta'',
  (14) the ideal a_d/tau for k = h; their poles and zeros.
* Discrete plants tau -> [a_y, gyro_x] at 1 ms with the simulator's sensor
  timing (y_k = C x_k + D u_{k-1}): the paper's model (eqs. 6, 4 linearised),
  a variant with extra high-frequency feed-through, and the linearised MuJoCo
  model from :mod:`pr_sim.design.linearize` when it is available.
* The open loop L(z) broken at the plant input tau, with the discrete
  controller (:mod:`controllers.roll_lateral_accel`) in the loop; Nyquist
  encirclement count, closed-loop poles, gain and phase margins.
* A Fig. 7 style Nyquist figure (PNG, headless) and a JSON summary.
"""
from __future__ import annotations

import functools
import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from pr_sim.controllers.roll_lateral_accel import LateralAccelParams, controller_state_space
from pr_sim.interface import RobotInfo


@dataclass(frozen=True, slots=True)
class RollModel:
    """Parameters of the paper's roll model, eqs. (6)-(14) (paper values)."""

    M: float = 18.0
    """Upper-body mass [kg]."""
    h: float = 0.40
    """Roll axis to centre of gravity [m] (also the accelerometer's height)."""
    J: float = 2.85
    """Roll-axis inertia [kg m^2]."""
    g: float = 9.81
    """Gravity [m/s^2] (the paper's value; the simulator reads g from the model)."""


PAPER = RollModel()


# ---------------------------------------------------------------- eqs. (9)-(14)

def tf_roll_angle(m: RollModel = PAPER) -> ct.TransferFunction:
    """Eq. (9): theta_roll / tau_roll = 1 / (J s^2 - M g h)."""
    return ct.tf([1.0], [m.J, 0.0, -m.M * m.g * m.h])


def tf_compensated(k: float, m: RollModel = PAPER) -> ct.TransferFunction:
    """Eq. (13): a_d / tau = -(h - k) (s^2 - g/(h - k)) / (J s^2 - M g h).

    Written as (-(h - k) s^2 + g) / (J s^2 - M g h), valid for k = h too.
    """
    return ct.tf([-(m.h - k), 0.0, m.g], [m.J, 0.0, -m.M * m.g * m.h])


def tf_lateral_accel(m: RollModel = PAPER) -> ct.TransferFunction:
    """Eq. (11): a_y / tau = -h (s^2 - g/h) / (J s^2 - M g h), i.e. (13) with k = 0."""
    return tf_compensated(0.0, m)


def tf_ideal(m: RollModel = PAPER) -> ct.TransferFunction:
    """Eq. (14): a_d / tau = g / (J s^2 - M g h), the limit |h - k| -> 0."""
    return ct.tf([m.g], [m.J, 0.0, -m.M * m.g * m.h])


def unstable_zero(k: float, m: RollModel = PAPER) -> float:
    """+sqrt(g / (h - k)), the right-half-plane zero of (11)/(13) [rad/s] (inf for k >= h)."""
    return math.sqrt(m.g / (m.h - k)) if k < m.h else math.inf


def unstable_pole(m: RollModel = PAPER) -> float:
    """+sqrt(M g h / J), the unstable roll pole of (9) [rad/s]."""
    return math.sqrt(m.M * m.g * m.h / m.J)


def _sorted(values: np.ndarray) -> list[float]:
    """Real parts of (numerically real) roots, sorted; complex ones as [re, im]."""
    out = []
    for v in sorted(np.asarray(values, dtype=complex), key=lambda c: (c.real, c.imag)):
        out.append(float(v.real) if abs(v.imag) < 1e-9 else [float(v.real), float(v.imag)])
    return out


def transfer_function_table(ks: tuple[float, ...] = (0.4, 0.3, 0.0),
                            m: RollModel = PAPER) -> dict[str, Any]:
    """Poles and zeros of (9), (11), (13) for each k, and (14) [rad/s]."""
    table: dict[str, Any] = {
        "model": asdict(m),
        "eq9_theta_over_tau": {"poles": _sorted(tf_roll_angle(m).poles()), "zeros": []},
        "eq11_ay_over_tau": {"poles": _sorted(tf_lateral_accel(m).poles()),
                             "zeros": _sorted(tf_lateral_accel(m).zeros())},
        "eq14_ideal": {"poles": _sorted(tf_ideal(m).poles()), "zeros": []},
        "unstable_pole": unstable_pole(m),
        "unstable_zero_k0": unstable_zero(0.0, m),
    }
    for k in ks:
        tf = tf_compensated(k, m)
        table[f"eq13_k{k:g}"] = {"k": k, "poles": _sorted(tf.poles()),
                                 "zeros": _sorted(tf.zeros()),
                                 "unstable_zero": unstable_zero(k, m)}
    return table


# ---------------------------------------------------------------- discrete plants

def discretise_with_sensor_timing(sys_c: ct.StateSpace, dt: float) -> ct.StateSpace:
    """Zero-order-hold plant with the simulator's IMU timing.

    x_{k+1} = Ad x_k + Bd u_k and y_k = C x_k + D u_{k-1}: every channel is
    sampled at t_k under the command held over [t_{k-1}, t_k). The held
    command becomes a state, so the discrete plant is strictly proper.
    """
    d = ct.c2d(ct.ss(sys_c.A, sys_c.B, sys_c.C, sys_c.D), dt, method="zoh")
    n, m = d.A.shape[0], d.B.shape[1]
    a = np.block([[d.A, np.zeros((n, m))], [np.zeros((m, n)), np.zeros((m, m))]])
    b = np.vstack([d.B, np.eye(m)])
    c = np.hstack([d.C, d.D])
    return ct.ss(a, b, c, np.zeros_like(d.D), dt, inputs=["tau"], outputs=["a_y", "gyro_x"])


def paper_plant_ct(m: RollModel = PAPER, hf_gain: float = 0.0,
                   hf_omega: float = 2 * math.pi * 30.0, hf_zeta: float = 0.5) -> ct.StateSpace:
    """Continuous tau -> [a_y, gyro_x] from eqs. (7) and (4) linearised (a = 0).

    J theta'' = tau + M g h theta; a_y = g theta - h theta''; gyro = theta'.
    hf_gain > 0 adds hf_gain * H(s) theta'' to a_y with the high-pass
    H = s^2 / (s^2 + 2 zeta w s + w^2): the roll axis pushed sideways through
    the tyres' lateral compliance, so a_y / theta'' -> -(h - hf_gain) in the
    first milliseconds (about -0.32 in a MuJoCo prototype, see
    shared/notes/roll-physics.md).
    """
    mgh = m.M * m.g * m.h
    thdd_x = np.array([mgh / m.J, 0.0])  # theta'' = thdd_x . [theta, theta'] + tau / J
    thdd_u = 1.0 / m.J
    w, z = hf_omega, hf_zeta
    # high-pass states p (p' = q, q' = thdd - 2 z w q - w^2 p); H thdd = thdd - 2 z w q - w^2 p
    a = np.zeros((4, 4))
    a[0, 1] = 1.0
    a[1, :2] = thdd_x
    a[2, 3] = 1.0
    a[3, :2] = thdd_x
    a[3, 2], a[3, 3] = -w * w, -2 * z * w
    b = np.array([[0.0], [thdd_u], [0.0], [thdd_u]])
    c_ay = np.zeros(4)
    c_ay[0] = m.g
    c_ay[:2] += -m.h * thdd_x + hf_gain * thdd_x
    c_ay[2], c_ay[3] = -hf_gain * w * w, -hf_gain * 2 * z * w
    d_ay = -m.h * thdd_u + hf_gain * thdd_u
    c = np.vstack([c_ay, [0.0, 1.0, 0.0, 0.0]])
    d = np.array([[d_ay], [0.0]])
    sys = ct.ss(a, b, c, d)
    return sys if hf_gain else ct.ss(a[:2, :2], b[:2], c[:, :2], d)


def paper_plant(m: RollModel = PAPER, dt: float = 0.001, hf_gain: float = 0.0) -> ct.StateSpace:
    """The paper's 1-DOF roll plant discretised at dt with the sensor timing."""
    return discretise_with_sensor_timing(paper_plant_ct(m, hf_gain), dt)


def _peak_gain(sys: ct.StateSpace, omega: np.ndarray) -> float:
    """max over the grid of the largest |P_ij(e^{j w dt})|."""
    return float(np.max(np.abs(frequency_response(sys, omega))))


def drop_hidden_modes(sys: ct.StateSpace, rel_tol: float = 1e-5,
                      omega: np.ndarray | None = None) -> tuple[ct.StateSpace, list[dict[str, float]]]:
    """Remove real modes that contribute less than rel_tol of the peak gain to tau -> y.

    A mode lambda with right/left eigenvectors v, w (w v = 1) adds
    (C v)(w B) / (z - lambda) to the transfer function; if that term's peak
    on the unit circle is below rel_tol * max|P|, the mode is (numerically)
    uncontrollable or unobservable from the roll torque: the roll loop can
    neither see nor move it, so it is no part of the roll loop's stability.
    Such modes are projected out exactly onto the complementary invariant
    subspace ker(w). In the linearised MuJoCo plant they are, e.g., the
    pitch/longitudinal modes at straight drive (decoupled from roll by
    symmetry), the heading (lambda ~ 1) and, in one version of the
    linearisation, a spurious vertical-contact mode near z = -3.1 that the
    nonlinear simulation does not show. Without this step such a mode,
    counted in P but invisible to the loop, makes Z = N + P disagree with
    the closed-loop poles by a hair-width pole on the unit circle.
    Returns the reduced plant and what was dropped.
    """
    omega = frequency_grid(sys.dt, 400) if omega is None else omega
    scale = _peak_gain(sys, omega)
    z = np.exp(1j * omega * sys.dt)
    a, b, c = sys.A.copy(), sys.B.copy(), sys.C.copy()
    dropped: list[dict[str, float]] = []
    while a.shape[0] > 1:
        lam, vr = np.linalg.eig(a)
        wl = np.linalg.inv(vr)
        best = None
        for i in np.nonzero(np.abs(lam.imag) < 1e-12)[0]:
            res = np.linalg.norm(np.outer(c @ vr[:, i], wl[i] @ b))
            peak = res / max(np.min(np.abs(z - lam[i])), 1e-300) / scale
            if peak < rel_tol and (best is None or peak < best[1]):
                best = (i, peak)
        if best is None:
            break
        i = best[0]
        v, w = vr[:, i].real, wl[i].real
        t = np.linalg.svd(w[None, :])[2][1:].T          # orthonormal basis of ker(w)
        s_mat = np.linalg.inv(np.hstack([t, v[:, None]]))[:-1]
        a, b, c = s_mat @ a @ t, s_mat @ b, c @ t
        dropped.append({"eigenvalue": float(lam[i].real), "relative_contribution": float(best[1])})
    reduced = ct.ss(a, b, c, sys.D, sys.dt, inputs=sys.input_labels, outputs=sys.output_labels)
    return reduced, dropped


def paper_robot_info(m: RollModel = PAPER, dt: float = 0.001,
                     roll_torque_limit: float = 35.0) -> RobotInfo:
    """RobotInfo with the paper's numbers (r, d, M, h, J; IMU at h)."""
    return RobotInfo(dt=dt, wheel_radius=0.10, tread=0.40, upper_mass=m.M, cg_height=m.h,
                     roll_inertia=m.J, imu_height=m.h, wheel_torque_limit=20.0,
                     roll_torque_limit=roll_torque_limit, g=m.g)


# ---------------------------------------------------------------- the loop

def open_loop(params: LateralAccelParams, robot: RobotInfo, plant: ct.StateSpace) -> ct.StateSpace:
    """L(z) broken at the plant input: L = -K_y P.

    K_y is the discrete controller from [a_y, gyro_x] to tau with its
    disturbance observer closed on its own (unsaturated) command; the loop
    closes as tau = K_y P tau, so the return difference is 1 + L.
    """
    return -ct.series(ct.ss(plant.A, plant.B, plant.C, plant.D, plant.dt),
                      feedback_controller(params, robot))


def feedback_controller(params: LateralAccelParams, robot: RobotInfo) -> ct.StateSpace:
    """K_y: the discrete C_roll from [a_y, gyro_x] to tau (theta_ref = 0), observer closed."""
    k = controller_state_space(params, robot)
    return ct.ss(k.A, k.B[:, :2], k.C, k.D[:, :2], k.dt)


def closed_loop_matrix(k_y: ct.StateSpace, plant: ct.StateSpace) -> np.ndarray:
    """State matrix of tau = K_y y, y = P tau for a strictly proper plant (D_P = 0)."""
    if np.any(plant.D):
        raise ValueError("the discrete plant must be strictly proper (sensor timing y_k = C x_k + D u_{k-1})")
    ap, bp, cp = plant.A, plant.B, plant.C
    return np.block([[ap + bp @ k_y.D @ cp, bp @ k_y.C], [k_y.B @ cp, k_y.A]])


def open_loop_unstable_poles(L: ct.StateSpace) -> int:
    """P for Z = N + P, counted exactly as nyquist_response indents its contour.

    python-control maps z-poles to s = log(z)/dt and treats Re s > 0 as
    unstable (a pole exactly on the circle as stable); the observer's pole
    at z = 1 can land a hair either side, so count with the same rule.
    """
    p = L.poles()
    p = p[~np.isclose(np.abs(p), 0.0)]
    return int(np.sum(np.log(p.astype(complex)).real / L.dt > 0))


def closed_loop_poles(L: ct.StateSpace, gain: float = 1.0) -> np.ndarray:
    """Poles of gain*L / (1 + gain*L) (negative unity feedback)."""
    return ct.feedback(gain * L, 1).poles()


def nyquist_verdict(L: ct.StateSpace) -> dict[str, Any]:
    """Nyquist criterion Z = N + P, cross-checked by the closed-loop poles."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        count = int(ct.nyquist_response(L, omega_num=4000).count)
    p = open_loop_unstable_poles(L)
    cl = closed_loop_poles(L)
    cl_unstable = int(np.sum(np.abs(cl) > 1.0 + 1e-9))
    return {"encirclements_N": count, "open_loop_unstable_P": p, "Z": count + p,
            "closed_loop_unstable": cl_unstable,
            "closed_loop_max_abs_pole": float(np.max(np.abs(cl))),
            "stable": count + p == 0 and cl_unstable == 0,
            "nyquist_agrees_with_poles": (count + p == 0) == (cl_unstable == 0)}


def frequency_grid(dt: float, n: int = 6000, w_min: float = 0.05) -> np.ndarray:
    """Log-spaced frequencies up to the Nyquist frequency pi/dt [rad/s]."""
    return np.logspace(math.log10(w_min), math.log10(math.pi / dt), n)


def frequency_response(sys: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """G(e^{j w dt}) for every w, shape (len(omega), outputs, inputs), by one batched solve."""
    z = np.exp(1j * omega * sys.dt)
    n = sys.A.shape[0]
    zi_a = z[:, None, None] * np.eye(n) - sys.A[None, :, :]
    x = np.linalg.solve(zi_a, np.broadcast_to(sys.B.astype(complex), (len(z),) + sys.B.shape))
    return sys.C[None] @ x + sys.D[None]


def loop_response(L: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """L(e^{j w dt}) on the grid (SISO)."""
    return frequency_response(L, omega)[:, 0, 0]


def _crossings(omega: np.ndarray, f: np.ndarray) -> list[tuple[int, float]]:
    """Indices and linearly interpolated frequencies where f changes sign."""
    idx = np.nonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)[0]
    out = []
    for i in idx:
        t = f[i] / (f[i] - f[i + 1])
        out.append((int(i), float(omega[i] + t * (omega[i + 1] - omega[i]))))
    return out


def margins(L: ct.StateSpace, omega: np.ndarray | None = None) -> dict[str, Any]:
    """Gain margins (upward and downward), phase margin and crossover of L.

    Every crossing of the negative real axis at -1/c gives a critical gain c:
    c > 1 bounds the gain increase (gm_up_db = 20 log10 c), c < 1 the
    decrease (gm_down_db = -20 log10 c), which is what an open-loop unstable
    loop has. Phase margins are 180 deg + arg L at every |L| = 1 crossing;
    the smallest is reported with its frequency, and the highest crossover
    is the loop bandwidth. ct.stability_margins is not used: it can miss the
    downward gain margin on unstable discrete loops.
    """
    omega = frequency_grid(L.dt) if omega is None else omega
    return margins_from_response(omega, loop_response(L, omega))


def margins_from_response(omega: np.ndarray, resp: np.ndarray) -> dict[str, Any]:
    """:func:`margins` from L(e^{j w dt}) sampled on ``omega``."""
    ups, downs = [], []
    for i, w in _crossings(omega, resp.imag):
        re = float(np.interp(w, omega[i:i + 2], resp.real[i:i + 2]))
        if re < 0:
            c = -1.0 / re
            (ups if c > 1 else downs).append((20 * math.log10(c) if c > 1 else -20 * math.log10(c), w))
    pms = []
    for i, w in _crossings(omega, np.abs(resp) - 1.0):
        z = resp[i] + (resp[i + 1] - resp[i]) * (w - omega[i]) / (omega[i + 1] - omega[i])
        pms.append((math.degrees(math.atan2(z.imag, z.real)) % 360.0 - 180.0, w))
    gm_up = min(ups) if ups else (math.inf, math.nan)
    gm_down = min(downs) if downs else (math.inf, math.nan)
    pm = min(pms) if pms else (math.inf, math.nan)
    return {"gm_up_db": gm_up[0], "w_gm_up": gm_up[1],
            "gm_down_db": gm_down[0], "w_gm_down": gm_down[1],
            "pm_deg": pm[0], "w_pm": pm[1],
            "crossover": max((w for _, w in pms), default=math.nan),
            "crossovers": [w for _, w in pms]}


def torque_noise_rms(k_y: ct.StateSpace, plant: ct.StateSpace,
                     sigma: tuple[float, float] = (0.01, 0.0017)) -> float:
    """RMS of tau_roll [N m] caused by white sensor noise in the closed loop.

    n = [accelerometer, gyro] noise per sample with standard deviations
    ``sigma`` (the simulator's defaults: 0.01 m/s^2, 0.0017 rad/s);
    tau = (I - K_y P)^-1 K_y n. Variance from the discrete Lyapunov equation
    X = A X A' + B W B', var = C X C' + D W D'. The differenced gyro makes
    the gyro term dominate: 0.0017 rad/s per sample is about 1 m/s^2 on k theta''.
    inf if the closed loop is unstable.
    """
    from scipy.linalg import solve_discrete_lyapunov
    a = closed_loop_matrix(k_y, plant)
    if np.max(np.abs(np.linalg.eigvals(a))) >= 1.0:
        return math.inf  # unstable: the noise grows without bound
    b = np.vstack([plant.B @ k_y.D, k_y.B])
    c = np.hstack([k_y.D @ plant.C, k_y.C])
    w = np.diag(np.square(sigma))
    x = solve_discrete_lyapunov(a, b @ w @ b.T)
    return float(np.sqrt((c @ x @ c.T + k_y.D @ w @ k_y.D.T)[0, 0]))


def check_gain_range(L: ct.StateSpace, low: float = 0.5, high: float = 2.0) -> bool:
    """True if the closed loop is stable for the loop gain scaled by low and high (6 dB)."""
    return all(np.max(np.abs(closed_loop_poles(L, g))) < 1.0 for g in (low, high))


def analyse_loop(L: ct.StateSpace) -> dict[str, Any]:
    """Nyquist verdict plus margins for one open loop."""
    out = nyquist_verdict(L)
    out.update(margins(L))
    out["stable_at_gain_x0.5_and_x2"] = check_gain_range(L)
    return out


# ---------------------------------------------------------------- cases and output

@dataclass(frozen=True, slots=True)
class PlantCase:
    """A plant to analyse with the robot data the controller is built from."""

    name: str
    plant: ct.StateSpace
    robot: RobotInfo
    J_nominal: float | None = None
    """Nominal J the controller runs with on this plant when params.J is None (None: robot.roll_inertia)."""
    dropped_modes: tuple[dict[str, float], ...] = ()
    """Modes removed from the plant by :func:`drop_hidden_modes`."""

    def params(self, params: LateralAccelParams) -> LateralAccelParams:
        """``params`` as the controller runs on this plant (J filled from J_nominal)."""
        if params.J is None and self.J_nominal is not None:
            return replace(params, J=self.J_nominal)
        return params


def paper_cases() -> list[PlantCase]:
    """The paper's 1-DOF model (eq. 13), and the same with a high-frequency feed-through of a_y."""
    paper_robot = paper_robot_info()
    return [PlantCase("paper", paper_plant(), paper_robot),
            PlantCase("paper_hf", paper_plant(hf_gain=0.08), paper_robot)]


def analyse(params: LateralAccelParams | None = None,
            cases: list[PlantCase] | None = None) -> dict[str, Any]:
    """Nyquist/margins for the derived k (params.k or robot.imu_height) and k = 0 on every plant."""
    params = LateralAccelParams() if params is None else params
    cases = paper_cases() if cases is None else cases
    result: dict[str, Any] = {"transfer_functions": transfer_function_table(),
                              "controller": asdict(params), "loops": {}}
    for case in cases:
        k_derived = case.robot.imu_height if params.k is None else params.k
        for label, k in (("derived", k_derived), ("k0", 0.0)):
            L = open_loop(case.params(replace(params, k=k)), case.robot, case.plant)
            entry = analyse_loop(L)
            entry["k"] = k
            entry["controller_J"] = case.params(params).J or case.robot.roll_inertia
            entry["dropped_plant_modes"] = list(case.dropped_modes)
            result["loops"][f"{case.name}/{label}"] = entry
    return result


COMPRESS_FROM = 2.0
"""In the whole-locus row of Fig. 7, magnitudes above this are drawn compressed: at 2 + ln(|L| / 2)."""


def _compress(r: np.ndarray, m0: float = COMPRESS_FROM) -> np.ndarray:
    """Radially compress a locus: |L| <= m0 unchanged, beyond it m0 + ln(|L| / m0) (continuous, slope 1)."""
    mag = np.abs(r)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(mag > m0, (m0 + np.log(mag / m0)) / mag, 1.0)
    return r * scale


def _verdict_text(L: ct.StateSpace) -> str:
    e = nyquist_verdict(L)
    word = "stable" if e["stable"] else "unstable"
    return f"{word}: N = {e['encirclements_N']:+d}, P = {e['open_loop_unstable_P']}"


def _draw_locus(ax: Any, resp: dict[str, np.ndarray], compress: bool) -> None:
    """k = 0 (red, thinner, below) then the compensated locus (blue, on top); w < 0 dashed."""
    styles = {"k = 0": ("tab:red", 1.3, 2), "compensated k": ("tab:blue", 2.2, 3)}
    for lab in ("k = 0", "compensated k"):
        r = _compress(resp[lab]) if compress else resp[lab]
        colour, lw, z = styles[lab]
        ax.plot(r.real, r.imag, color=colour, lw=lw, zorder=z)
        ax.plot(r.real, -r.imag, color=colour, lw=lw * 0.6, ls="--", zorder=z)
    t = np.linspace(0, 2 * math.pi, 400)
    ax.plot(np.cos(t), np.sin(t), "k:", lw=1.2, zorder=4)
    if compress:
        for m in (10.0, 100.0, 1000.0):
            rad = COMPRESS_FROM + math.log(m / COMPRESS_FROM)
            ax.plot(rad * np.cos(t), rad * np.sin(t), color="0.6", lw=0.6, zorder=1)
            ax.annotate(f"|L| = {m:g}", (rad * math.cos(0.9), rad * math.sin(0.9)), color="0.4", fontsize=8)
    ax.plot([-1], [0], "k+", ms=14, mew=2.2, zorder=5)


def nyquist_figure(loops: dict[str, tuple[ct.StateSpace, ct.StateSpace]], path: Path,
                   zoom: float = 3.0, wide_max: float = 1e4) -> None:
    """Fig. 7 style: compensated k blue (on top), k = 0 red, unit circle dotted black, -1 marked.

    ``loops`` maps a column title to (L_compensated, L_k0). Top row: the
    whole locus with magnitudes above :data:`COMPRESS_FROM` compressed
    logarithmically (grey rings mark |L| = 10, 100, 1000; the observer's pole
    at z = 1 sends both loci to infinity, clipped at ``wide_max``); bottom row:
    the unit-circle region unscaled, +/- ``zoom``. Positive frequencies
    solid, negative frequencies (the mirror image) dashed. Each title gives
    both verdicts by the Nyquist count (N encirclements of -1, P unstable
    open-loop poles); one legend below the panels explains every line.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, axes = plt.subplots(2, len(loops), figsize=(5.2 * len(loops), 10.8), squeeze=False)
    for col, (title, (lc, l0)) in enumerate(loops.items()):
        resp = {}
        for lab, L in (("compensated k", lc), ("k = 0", l0)):
            r = loop_response(L, frequency_grid(L.dt))
            resp[lab] = np.where(np.abs(r) <= wide_max, r, r / np.abs(r) * wide_max)
        verdicts = f"blue {_verdict_text(lc)}; red {_verdict_text(l0)}"
        wide = float(max(np.max(np.abs(_compress(r))) for r in resp.values())) + 0.8
        for row, lim in enumerate((wide, zoom)):
            ax = axes[row][col]
            _draw_locus(ax, resp, compress=row == 0)
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_aspect("equal")
            ax.grid(True, lw=0.3)
            ax.set_xlabel("Re L" + (" (|L| > 2 compressed)" if row == 0 else ""))
            ax.set_ylabel("Im L" + (" (|L| > 2 compressed)" if row == 0 else ""))
            ax.set_title(f"{title}\n{verdicts}" if row == 0 else f"{title}: around -1, unscaled", fontsize=10)
    handles = [Line2D([], [], color="tab:blue", lw=2.2, label="compensated loop, k = h (eq. 12), w > 0"),
               Line2D([], [], color="tab:red", lw=1.3, label="k = 0 (no unstable-zero compensation), w > 0"),
               Line2D([], [], color="0.3", lw=1.0, ls="--", label="dashed: the same locus for w < 0 (mirror image)"),
               Line2D([], [], color="k", lw=1.2, ls=":", label="unit circle |L| = 1"),
               Line2D([], [], color="k", marker="+", ms=12, mew=2, ls="", label="critical point -1"),
               Line2D([], [], color="0.6", lw=0.6, label="top row: rings at |L| = 10, 100, 1000")]
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=10, frameon=False)
    fig.suptitle("Fig. 7: Nyquist loci of the roll loop L(z) (stable when N = -P)", fontsize=13)
    fig.tight_layout(rect=(0, 0.06, 1, 0.97), h_pad=3.0)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _jsonable(obj: Any) -> Any:
    """Replace inf/nan by strings so the JSON is strict."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return _jsonable(obj.item())
    return obj


def write_report(out_dir: Path, params: LateralAccelParams | None = None,
                 cases: list[PlantCase] | None = None) -> dict[str, Any]:
    """Write nyquist.png and analysis.json into out_dir; return the summary."""
    params = LateralAccelParams() if params is None else params
    cases = paper_cases() if cases is None else cases
    out_dir.mkdir(parents=True, exist_ok=True)
    result = analyse(params, cases)
    panels = {}
    for case in cases:
        k_derived = case.robot.imu_height if params.k is None else params.k
        panels[case.name] = tuple(open_loop(case.params(replace(params, k=k)), case.robot, case.plant)
                                  for k in (k_derived, 0.0))
    nyquist_figure(panels, out_dir / "nyquist.png")
    (out_dir / "analysis.json").write_text(json.dumps(_jsonable(result), indent=2))
    return result


def summary_lines(result: dict[str, Any]) -> list[str]:
    """One line per loop: verdict, N, P, margins, crossover."""
    lines = []
    for name, e in result["loops"].items():
        lines.append(
            f"{name:24s} {'STABLE  ' if e['stable'] else 'UNSTABLE'} N={e['encirclements_N']:+d} "
            f"P={e['open_loop_unstable_P']} Z={e['Z']} cl_unstable={e['closed_loop_unstable']} "
            f"GM+={e['gm_up_db']:.1f} dB GM-={e['gm_down_db']:.1f} dB PM={e['pm_deg']:.1f} deg "
            f"wc={e['crossover']:.2f} rad/s")
    return lines

