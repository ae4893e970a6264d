"""Steady-state analysis of the thesis's Kalman filters (3.2.3, 3.2.4): noise and bandwidth.

Pure numerics (scipy). The filter's angle state is unobservable from rate and acceleration and
feeds nothing else, so the analysis uses the [rate, acceleration, jerk] part of the model
(exactly the same gains and outputs). Two quantities, as the thesis defines them:

* output noise: white measurement noise of covariance R through the converged filter,
  x+ = A x+ + K v with A = (I - K H) F, gives the output covariance P_out from the discrete
  Lyapunov equation P_out = A P_out A' + K R K';
* frequency response to a true motion: the gyro sees the rate w, the array its derivative
  s*w; "rate -> rate" is the rate estimate over w, "acceleration -> acceleration" the
  acceleration estimate over s*w (for the rate-only filter the acceleration is derived from
  the rate, which is the thesis's point in Figs. 3.14 and 3.15). Bandwidth: the lowest
  frequency where the magnitude passes -3 dB or the phase passes -90 deg.

Which step and Q convention reproduce the thesis (worked out here, issue 3): Q is the jerk
variance added once per filter step (the thesis's "modeling noise covariance", Q[3,3]), in the
thesis's degree units, and the step is dt = 0.2 ms, the 5 kHz rate of the thesis's real-time
model (4.1.9). Then the rate-only filter gives acceleration variance 38.0 at Q = 125000 (thesis
38.6) and rate variance 0.000217 at Q = 750 (thesis 0.00022), and the fused filter at Q = 1e9
gives acceleration 37.4 (thesis 38.64, -3 %), all from white inputs of 0.0054 and 58.25. The
fused rate variance is 0.00011, half the thesis's 0.00022. It splits evenly between the gyro
noise (5.6e-5) and the array noise (5.4e-5); no step or Q convention (:func:`convention_table`)
reproduces 0.00022 together with the three figures that do match, so we report the thesis's
fused rate figure as not reproducible from its stated settings. At the 1 kHz loop rate the same
Q gives 5.2e-4 and 53.4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from hil.docstrings import filled
from hil.thesis import THESIS_FILTER, THESIS_FILTER_DT


_PARAMETERS = {  # the filter's settings, as :func:`steady_state` and :func:`analyze` take them
    "filter": """dt : float
    Filter step, s.
q : float
    Modeling (jerk) noise covariance per step ((deg/s^3)^2 for the thesis's figures).
r_rate : float
    Gyro noise covariance ((deg/s)^2).
r_accel : float or None
    Array angular-acceleration noise covariance ((deg/s^2)^2; unused with ``rate_only``).
rate_only : bool, optional
    The rate-only filter of 3.2.4 (the gyro alone).""",
    "result": "f : SteadyStateFilter\n    A :func:`steady_state` result.",
}


def reduced_model(dt: float, rate_only: bool) -> tuple[np.ndarray, np.ndarray]:
    """F and H of the [rate, acceleration, jerk] part of eqs. 3.1-3.2.

    Parameters
    ----------
    dt : float
        Filter step, s.
    rate_only : bool
        Measure the rate alone (3.2.4) instead of rate and acceleration.

    Returns
    -------
    F : ndarray, shape (3, 3)
        State transition.
    H : ndarray, shape (1, 3) or (2, 3)
        Measurement matrix.
    """
    F = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    H = np.array([[1.0, 0.0, 0.0]]) if rate_only else np.eye(2, 3)
    return F, H


@dataclass
class SteadyStateFilter:
    dt: float
    rate_only: bool
    F: np.ndarray
    H: np.ndarray
    K: np.ndarray  # converged Kalman gain (3 x m)
    P_prior: np.ndarray
    R: np.ndarray

    @property
    def A(self) -> np.ndarray:
        return (np.eye(3) - self.K @ self.H) @ self.F


@filled(_PARAMETERS)
def steady_state(
    dt: float, q: float, r_rate: float, r_accel: float | None, rate_only: bool = False
) -> SteadyStateFilter:
    """Converged gain of the filter (units as given: use degree units for thesis numbers).

    Parameters
    ----------
    %(filter)s

    Returns
    -------
    SteadyStateFilter
        F, H, the converged gain K, the prior covariance and R.
    """
    F, H = reduced_model(dt, rate_only)
    Q = np.zeros((3, 3))
    Q[2, 2] = q
    R = np.array([[r_rate]]) if rate_only else np.diag([r_rate, r_accel])
    # prior covariance of the predict/update recursion: the filtering DARE in F', H'
    P = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    return SteadyStateFilter(dt, rate_only, F, H, K, P, R)


@filled(_PARAMETERS)
def output_variances(f: SteadyStateFilter) -> tuple[float, float]:
    """Variances of the estimates for white measurement noise of covariance R.

    Parameters
    ----------
    %(result)s

    Returns
    -------
    rate_var, accel_var : float
        Rate and acceleration estimate variances, in the units of R.
    """
    A = f.A
    # bilinear: the closed-loop poles sit close to 1, where the direct (Kronecker) form is
    # ill-conditioned
    P_out = scipy.linalg.solve_discrete_lyapunov(A, f.K @ f.R @ f.K.T, method="bilinear")
    return float(P_out[0, 0]), float(P_out[1, 1])


@filled(_PARAMETERS)
def motion_response(f: SteadyStateFilter, freq_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How the estimates follow the true motion: estimate / truth at each frequency.

    Parameters
    ----------
    %(result)s
    freq_hz : ndarray
        Frequencies, Hz.

    Returns
    -------
    rate, accel : ndarray of complex
        Rate estimate / true rate and acceleration estimate / true acceleration.
    """
    A, K = f.A, f.K
    s = 2j * np.pi * freq_hz
    z = np.exp(s * f.dt)
    rate = np.empty(len(freq_hz), dtype=complex)
    accel = np.empty(len(freq_hz), dtype=complex)
    eye = np.eye(3)
    for i in range(len(freq_hz)):
        y = np.array([1.0]) if f.rate_only else np.array([1.0, s[i]])  # measurements per unit rate
        x = z[i] * np.linalg.solve(z[i] * eye - A, K @ y)
        rate[i] = x[0]
        accel[i] = x[1] / s[i]
    return rate, accel


def bandwidths(freq_hz: np.ndarray, response: np.ndarray) -> tuple[float | None, float | None]:
    """Lowest frequencies (Hz) where |H| falls below -3 dB and where the phase passes -90 deg.

    Parameters
    ----------
    freq_hz : ndarray
        Frequencies, Hz, increasing.
    response : ndarray of complex
        H at those frequencies.

    Returns
    -------
    f_3db, f_90deg : float or None
        ``None`` when the response stays inside the bound up to the highest frequency analysed.
    """
    mag_db = 20 * np.log10(np.abs(response))
    phase = np.degrees(np.unwrap(np.angle(response)))
    return _first_crossing(freq_hz, mag_db, -3.0), _first_crossing(freq_hz, phase, -90.0)


def _first_crossing(freq: np.ndarray, values: np.ndarray, level: float) -> float | None:
    below = np.nonzero(values <= level)[0]
    if below.size == 0:
        return None
    i = below[0]
    if i == 0:
        return float(freq[0])
    # log-frequency interpolation between the bracketing points
    f0, f1, v0, v1 = np.log(freq[i - 1]), np.log(freq[i]), values[i - 1], values[i]
    return float(np.exp(f0 + (level - v0) * (f1 - f0) / (v1 - v0)))


def analysis_frequencies(dt: float, n: int = 2000) -> np.ndarray:
    """0.1 Hz to 0.45 of the filter's sample rate, log-spaced.

    Parameters
    ----------
    dt : float
        Filter step, s.
    n : int, optional
        Number of frequencies.

    Returns
    -------
    ndarray
        Frequencies, Hz.
    """
    return np.logspace(-1, np.log10(0.45 / dt), n)


@filled(_PARAMETERS)
def analyze(dt: float, q: float, r_rate: float, r_accel: float, rate_only: bool = False) -> dict:
    """What ``hil analyze filter`` reports (degree units in, degree units out).

    Parameters
    ----------
    %(filter)s

    Returns
    -------
    dict
        The settings, the estimate variances, the -3 dB and -90 deg bandwidths of the rate and
        acceleration responses and the converged gain.
    """
    f = steady_state(dt, q, r_rate, None if rate_only else r_accel, rate_only)
    rate_var, accel_var = output_variances(f)
    freq = analysis_frequencies(dt)
    h_rate, h_accel = motion_response(f, freq)
    r3, r90 = bandwidths(freq, h_rate)
    a3, a90 = bandwidths(freq, h_accel)

    def lowest(*values):  # the thesis's bandwidth: where either -3 dB or -90 deg is passed
        found = [v for v in values if v is not None]
        return min(found) if found else None

    return {
        "filter": "rate-only" if rate_only else "fused",
        "dt": dt,
        "q": q,
        "r_rate": r_rate,
        "r_accel": None if rate_only else r_accel,
        "rate_var": rate_var,
        "accel_var": accel_var,
        "rate_bw_3db_hz": r3,
        "rate_bw_90deg_hz": r90,
        "accel_bw_3db_hz": a3,
        "accel_bw_90deg_hz": a90,
        "rate_bandwidth_hz": lowest(r3, r90),
        "accel_bandwidth_hz": lowest(a3, a90),
        "max_frequency_hz": float(freq[-1]),
        "gain": f.K.tolist(),
    }


def thesis_comparison(res: dict) -> dict:
    """The thesis's figures beside an :func:`analyze` result, where the settings are the thesis's.

    Parameters
    ----------
    res : dict
        An :func:`analyze` result.

    Returns
    -------
    dict
        Per figure, the thesis's value and this result's (empty when the settings differ).
    """
    t = THESIS_FILTER
    thesis_r = res["r_rate"] == t["r_rate"] and (
        res["r_accel"] is None or res["r_accel"] == t["r_accel"]
    )
    if not thesis_r:
        return {}
    if res["filter"] == "fused" and res["q"] == t["q_fused"]:
        out: dict[str, float | str] = {
            "thesis_rate_var": t["fused_rate_var"],
            "thesis_accel_var": t["fused_accel_var"],
        }
        if res["dt"] == THESIS_FILTER_DT:
            out["note"] = (
                "the acceleration figure is reproduced at the thesis's 0.2 ms step; its "
                "fused rate figure 0.00022 is twice ours, which splits evenly between "
                "gyro and array noise, and no step or Q convention reproduces it "
                "together with the other three figures (see hil.estimation.filter_analysis)"
            )
        return out
    if res["filter"] == "rate-only" and res["q"] == t["q_rate_only_accel"]:
        return {"thesis_accel_var": t["rate_only_accel_var"]}
    if res["filter"] == "rate-only" and res["q"] == t["q_rate_only_rate"]:
        return {"thesis_rate_var": t["rate_only_rate_var"]}
    return {}


def convention_table() -> list[dict]:
    """The thesis's four variance figures under candidate steps and Q conventions.

    Returns
    -------
    list of dict
        One row per step (1, 0.5, 0.2 ms) and convention (Q per step, Q per second).
    """
    rows = []
    t = THESIS_FILTER
    for dt in (1e-3, 5e-4, 2e-4):
        for conv, scale in (("per step", 1.0), ("per second (q*dt)", dt)):
            fused = output_variances(
                steady_state(dt, t["q_fused"] * scale, t["r_rate"], t["r_accel"])
            )
            ro_a = output_variances(
                steady_state(dt, t["q_rate_only_accel"] * scale, t["r_rate"], None, True)
            )[1]
            ro_r = output_variances(
                steady_state(dt, t["q_rate_only_rate"] * scale, t["r_rate"], None, True)
            )[0]
            rows.append(
                {
                    "dt": dt,
                    "q_convention": conv,
                    "fused_rate_var": fused[0],
                    "fused_accel_var": fused[1],
                    "rate_only_accel_var": ro_a,
                    "rate_only_rate_var": ro_r,
                }
            )
    return rows


def plot_bode(path, results: list[tuple[str, SteadyStateFilter]]) -> None:
    """Bode plots of the motion responses (cf. Figs. 3.12-3.15): rate and acceleration.

    Parameters
    ----------
    path : path-like
        The PNG file to write.
    results : list of (label, SteadyStateFilter)
        The filters to draw.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for label, f in results:
        freq = analysis_frequencies(f.dt)
        h_rate, h_accel = motion_response(f, freq)
        for col, h in enumerate((h_rate, h_accel)):
            axes[0, col].semilogx(freq, 20 * np.log10(np.abs(h)), label=label)
            axes[1, col].semilogx(freq, np.degrees(np.unwrap(np.angle(h))), label=label)
    axes[0, 0].set_title("input rate -> output rate")
    axes[0, 1].set_title("input acceleration -> output acceleration")
    for col in range(2):
        axes[0, col].set_ylabel("magnitude, dB")
        axes[1, col].set_ylabel("phase, deg")
        axes[1, col].set_xlabel("frequency, Hz")
        axes[0, col].axhline(-3, color="grey", lw=0.5)
        axes[1, col].axhline(-90, color="grey", lw=0.5)
        for row in range(2):
            axes[row, col].grid(True, which="both", lw=0.3)
            axes[row, col].set_xlim(1, 1000)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
