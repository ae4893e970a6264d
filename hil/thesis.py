"""The thesis's figures, in one place: what the software reproduces and compares against.

- Table 3.1's disturbance profiles and Tables 3.2 (simulation, 20 s per run) and 4.2
  (experiment, 30 s per run): std of the stabilization error, urad; controllers 1-4 are
  ``standard``, ``lte``, ``accel-loop`` and ``sdf-lqr``.
- The identification of 3.1 (low-frequency gain, inertia, friction per axis).
- The Kalman filter's settings and output variances (3.2.3, 3.2.4).
- The design margins of each controller (3.4).

Each figure names its thesis section beside it.
"""

from __future__ import annotations

FREQUENCIES_HZ = (0.5, 1.0, 2.0, 5.0, 10.0)
AMPLITUDE_PP_DEG = {  # Table 3.1: yaw for azimuth tests, pitch for elevation tests
    "az": dict(zip(FREQUENCIES_HZ, (20.0, 9.5, 4.0, 0.65, 0.08))),
    "el": dict(zip(FREQUENCIES_HZ, (17.0, 8.0, 3.5, 0.6, 0.1))),
}
THESIS_CONTROLLERS = ("standard", "lte", "accel-loop", "sdf-lqr")

IDENTIFIED = {  # 3.1.2.3 (Bode low-frequency gain -> inertia) and 3.1.3.1 (Coulomb friction)
    "az": {"low_freq_gain_db": 62.5, "inertia_kgm2": 0.04, "friction_nm": 0.140},
    "el": {"low_freq_gain_db": 59.0, "inertia_kgm2": 0.0117, "friction_nm": 0.011},
}

THESIS_MARGINS = {  # (phase margin deg, gain margin dB) of each design, 3.4
    ("az", "standard"): (32.0, 4.5),
    ("el", "standard"): (37.0, 6.5),
    ("az", "lte"): (30.0, 4.5),
    ("el", "lte"): (40.0, 7.0),
    ("az", "accel-loop"): (45.0, 4.5),
    ("el", "accel-loop"): (50.0, 5.0),
    ("az", "sdf-lqr"): (24.0, 3.0),
    ("el", "sdf-lqr"): (25.0, 3.0),
}

THESIS_FILTER = {  # 3.2.3-3.2.4: Q and R in degree units, the estimates' variances
    "fused_rate_var": 0.00022,
    "fused_accel_var": 38.64,
    "rate_only_accel_var": 38.6,
    "rate_only_rate_var": 0.00022,
    "q_fused": 1e9,
    "q_rate_only_accel": 125000.0,
    "q_rate_only_rate": 750.0,
    "r_rate": 0.0054,
    "r_accel": 58.25,
}
THESIS_FILTER_DT = 2e-4
"""The step that reproduces the variance figures (5 kHz; :mod:`hil.estimation.filter_analysis`)."""

_T32 = {
    "az": ((23, 31, 44, 60, 63), (16, 22, 32, 50, 56), (13, 16, 22, 34, 45), (11, 14, 19, 29, 33)),
    "el": ((10, 13, 16, 19, 19), (7, 9, 12, 16, 17), (5, 5, 7, 9, 10), (4, 5, 6, 8, 8)),
}
_T42 = {
    "az": ((46, 62, 73, 59, 49), (21, 27, 35, 35, 38), (17, 23, 25, 26, 27), (19, 19, 20, 17, 17)),
    "el": ((45, 50, 64, 45, 41), (34, 39, 43, 37, 25), (16, 21, 25, 23, 18), (17, 16, 21, 17, 17)),
}


def _table(rows: dict) -> dict[tuple[str, str, float], float]:
    return {
        (axis, ctl, f): float(v)
        for axis, per in rows.items()
        for ctl, vals in zip(THESIS_CONTROLLERS, per)
        for f, v in zip(FREQUENCIES_HZ, vals)
    }


REFERENCES = {"table-3.2": _table(_T32), "table-4.2": _table(_T42)}
"""{reference name: {(axis, controller, frequency_hz): urad}}."""
REFERENCE_TITLES = {
    "table-3.2": "thesis Table 3.2 (simulation)",
    "table-4.2": "thesis Table 4.2 (experiment)",
}


def thesis_value(
    reference: str | None,
    axis: str,
    controller: str,
    frequency_hz: float | None,
    amplitude_pp_deg: float | None,
) -> float | None:
    """The thesis's figure for a run, when the run is one of Table 3.1's (same frequency and
    amplitude to 1e-6) and the reference has it; None otherwise."""
    if reference not in REFERENCES or frequency_hz is None or amplitude_pp_deg is None:
        return None
    for f in FREQUENCIES_HZ:
        if abs(f - frequency_hz) < 1e-6:
            if abs(AMPLITUDE_PP_DEG[axis][f] - amplitude_pp_deg) > 1e-6:
                return None
            return REFERENCES[reference].get((axis, controller, f))
    return None
