"""The software plant's physics as an object: parameters from the rig file, state, one tick.

Pure (no I/O, no clock): :class:`GimbalPlant` holds the state of the coupled 2-DOF gimbal of
:mod:`hil.plant.dynamics` and advances it by one tick of held (zero-order-hold) motor torque.
The kernels are compiled with numba (cached on disk): the plant's substeps, its multibody
dynamics and the sensor model run ~100x faster than the same code in Python, which is what lets
campaigns run far faster than real time on one core.
"""

from __future__ import annotations

import math

import numpy as np

from hil import portable_math as pm
from hil.plant import dynamics as gd

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


class BaseMotionArrays:
    """A base motion in the kernels' form for [yaw, pitch, roll, x, y, z]: sums of sines per DOF,
    plus an optional table of samples (chirps, band-limited random and recorded motion).

    Each sine is A_k (sin(w_k (t - start) + phi_k) - sin(phi_k)) from ``start_s`` on, so it starts
    at zero displacement; still before. The table holds value, rate and acceleration (3, 6, N)
    every ``table_dt`` seconds from ``start_s``, interpolated linearly, held after its end.
    """

    def __init__(
        self,
        components: list[tuple[int, float, float, float]],
        start_s: float = 0.0,
        table: np.ndarray | None = None,
        table_dt: float = 0.0,
    ):
        """components: (dof index, amplitude (rad or m), angular frequency (rad/s), phase (rad))."""
        k = max(1, max((sum(1 for c in components if c[0] == d) for d in range(6)), default=1))
        self.amp = np.zeros((6, k))
        self.omega = np.zeros((6, k))
        self.phase = np.zeros((6, k))
        fill = [0] * 6
        for dof, a, w, ph in components:
            i = fill[dof]
            self.amp[dof, i], self.omega[dof, i], self.phase[dof, i] = a, w, ph
            fill[dof] += 1
        self.start_s = start_s
        if table is None:
            self.table, self.table_dt = np.zeros((3, 6, 2)), 0.0
        else:
            table = np.ascontiguousarray(table, dtype=float)
            if table.ndim != 3 or table.shape[:2] != (3, 6) or table.shape[2] < 2:
                raise ValueError(f"base-motion table shape {table.shape}: allowed (3, 6, N >= 2)")
            if not table_dt > 0:
                raise ValueError(f"table_dt = {table_dt}: allowed > 0")
            self.table, self.table_dt = table, float(table_dt)

    def delayed(self, start_s: float) -> BaseMotionArrays:
        out = BaseMotionArrays([], start_s + self.start_s)
        out.amp, out.omega, out.phase = self.amp.copy(), self.omega.copy(), self.phase.copy()
        out.table, out.table_dt = self.table, self.table_dt
        return out

    def sample(self, t: float) -> np.ndarray:
        """(3, 6): value, rate, acceleration of each DOF at t."""
        out = np.zeros((3, 6))
        gd.base_motion(
            t, self.amp, self.omega, self.phase, self.start_s, self.table, self.table_dt, out
        )
        return out

    def active_dofs(self) -> list[int]:
        """Indices of the DOFs that move."""
        moving = (self.amp != 0).any(axis=1)
        if self.table_dt > 0:
            moving |= (self.table != 0).any(axis=(0, 2))
        return [d for d in range(6) if moving[d]]

    def packed(self) -> np.ndarray:
        return np.ascontiguousarray(np.stack([self.amp, self.omega, self.phase]))


def _split_tensor(tensor: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    return tensor * fraction, tensor * (1.0 - fraction)


class PlantParameters:
    """Numeric arrays for the kernels, built from a validated rig file (``spec.plant``)."""

    def __init__(self, spec: RigFile) -> None:
        pl = spec.plant
        if pl is None:
            raise ValueError(f"a {spec.kind!r} rig file has no [plant] table: no software plant")
        az, el = pl.azimuth, pl.elevation
        J_O = np.array(az.inertia_kgm2, dtype=float)
        J_I = np.array(el.inertia_kgm2, dtype=float)
        f_a = az.motor_side_fraction
        f_e = el.appendage_fraction
        J_am, J_al = _split_tensor(J_O, f_a)
        J_ea, J_e = _split_tensor(J_I, f_e)
        self.mass = np.array(
            [az.mass_kg * f_a, az.mass_kg * (1 - f_a), el.mass_kg * (1 - f_e), el.mass_kg * f_e]
        )
        self.cog = np.array([az.cog_m, az.cog_m, el.cog_m, el.cog_m], dtype=float)
        self.inertia = np.array([J_am, J_al, J_e, J_ea])
        self.bodies = np.ascontiguousarray(
            np.column_stack([self.mass, self.cog, self.inertia.reshape(4, 9)])
        )
        p = np.zeros(gd.N_PARAMS)
        p[gd.P_DT_STEP] = spec.loop.substep_s(pl.substeps_per_tick)
        p[gd.P_G] = pl.gravity_mps2
        p[gd.P_DT_DRIVE] = pl.drive_time_constant_s
        p[gd.P_COUPLED] = 1.0 if pl.coupled else 0.0
        bw = pl.gyro_bandwidth_hz
        p[gd.P_GYRO_TAU] = 1.0 / (2 * math.pi * bw) if bw else 0.0
        bwa = pl.accel_bandwidth_hz
        p[gd.P_ACCEL_TAU] = 1.0 / (2 * math.pi * bwa) if bwa else 0.0
        p[gd.P_FC0], p[gd.P_FS0] = spec.axes.az.coulomb_friction_nm, spec.axes.az.stiction_nm
        p[gd.P_FC2], p[gd.P_FS2] = spec.axes.el.coulomb_friction_nm, spec.axes.el.stiction_nm
        p[gd.P_BV0] = spec.axes.az.viscous_friction_nms_per_rad
        p[gd.P_BV2] = spec.axes.el.viscous_friction_nms_per_rad
        p[gd.P_K1], p[gd.P_C1] = az.stiffness_nm_per_rad, az.damping_nms_per_rad
        p[gd.P_K3], p[gd.P_C3] = el.stiffness_nm_per_rad, el.damping_nms_per_rad
        p[gd.P_LOCK1] = 0.0 if az.stiffness_nm_per_rad > 0 else 1.0
        p[gd.P_LOCK3] = 0.0 if el.stiffness_nm_per_rad > 0 else 1.0
        p[gd.P_COG_A0], p[gd.P_COG_N0] = az.cogging_nm, float(az.cogging_cycles_per_rev)
        p[gd.P_COG_A2], p[gd.P_COG_N2] = el.cogging_nm, float(el.cogging_cycles_per_rev)
        # uncoupled model (2.92, 2.98): inertias about each axis at zero elevation
        p[gd.P_J_AZ_M] = J_am[2, 2]
        p[gd.P_J_AZ_L] = J_al[2, 2] + J_I[2, 2]
        p[gd.P_J_EL_M] = J_e[1, 1]
        p[gd.P_J_EL_A] = J_ea[1, 1]
        self.p = p


class GimbalPlant:
    """State and one-tick advance of the coupled gimbal; a history for delayed sensors."""

    def __init__(
        self,
        params: PlantParameters,
        base: BaseMotionArrays,
        substeps: int,
        period: float,
        history_len: int,
        initial_rad: tuple[float, float] = (0.0, 0.0),
    ):
        self.params = params
        self.p = params.p.copy()
        self.p[gd.P_T0] = base.start_s
        self.p[gd.P_TAB_DT] = base.table_dt
        self.base = base
        self.base_packed = base.packed()
        self.base_table = base.table
        self.substeps = substeps
        self.h = period / substeps
        self.p[gd.P_DT_STEP] = self.h
        self.iv = np.zeros(12, dtype=np.int64)
        self.scratch = np.zeros(gd.SCRATCH)
        self.iv[gd.I_NSUB] = substeps
        self.state = np.zeros(gd.N_STATE)
        self.state[gd.ST_Q] = initial_rad[0]  # azimuth bearing
        self.state[gd.ST_Q + 2] = initial_rad[1]  # elevation bearing
        self.state[gd.ST_STUCK : gd.ST_STUCK + 2] = 1.0  # both bearings start stuck (at rest)
        self.hist = np.zeros((history_len, gd.HIST))
        self.truth = np.zeros(4)
        self.cmd = np.zeros(2)
        # the history starts at the rest state: gravity on the sensors, nothing else
        g = params.p[gd.P_G]
        self.hist[:, gd.H_FORCE + 2] = g * pm.cos(initial_rad[1])
        self.hist[:, gd.H_FORCE] = -g * pm.sin(initial_rad[1])

    @property
    def t(self) -> float:
        return float(self.state[gd.ST_T])

    @property
    def q(self) -> np.ndarray:
        """[azimuth bearing, azimuth twist, elevation bearing, elevation twist], rad."""
        return self.state[gd.ST_Q : gd.ST_QD]

    @property
    def qd(self) -> np.ndarray:
        return self.state[gd.ST_QD : gd.ST_STUCK]

    @property
    def stuck(self) -> tuple[bool, bool]:
        s = gd.ST_STUCK
        return bool(self.state[s] > 0.5), bool(self.state[s + 1] > 0.5)

    def advance(self, tm_az: float, tm_el: float) -> None:
        """One tick with the motor torque commands held (N m, already DAC-quantized)."""
        cmd = self.cmd
        cmd[0] = tm_az
        cmd[1] = tm_el
        gd.advance(
            self.state,
            self.p,
            self.params.bodies,
            self.base_packed,
            self.base_table,
            cmd,
            self.hist,
            self.truth,
            self.iv,
            self.scratch,
        )

    @property
    def hist_head(self) -> int:
        return int(self.iv[gd.I_HEAD])

    def mass_and_bias(self) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and the bias torques h(q, q', base) of the chain at the current state and base
        (eqs. 2.78-2.86; for tests and analysis, not the hot path)."""
        M = np.empty((4, 4))
        h = np.empty(4)
        R_B, w_B, a_B, a_O = np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3)
        gd.base_state(self.base.sample(self.t), R_B, w_B, a_B, a_O)
        work = [np.empty((4, 3, 3))] + [np.empty((4, 3)) for _ in range(4)]
        q, qd, pr = self.q.copy(), self.qd.copy(), self.params
        if pr.p[gd.P_COUPLED] > 0.5:
            chain = (pr.p[gd.P_G], pr.mass, pr.cog, pr.inertia)
            gd.mass_and_bias(q, qd, R_B, w_B, a_B, a_O, *chain, M, h, *work)
        else:
            gd.decoupled_mass_and_bias(q, qd, R_B, w_B, a_B, self.p, M, h, *work[:4])
        return M, h

    def mass_matrix(self) -> np.ndarray:
        """M(q) of the chain at the current state and base (for tests and analysis)."""
        return self.mass_and_bias()[0]


def substep_lag(delay_s: float, substep_s: float) -> tuple[int, float]:
    """A transport delay as whole substeps of the sensor history and the fraction of one more
    (read between two rows, :func:`hil.plant.dynamics.read_sensors`); 0 when it is whole."""
    x = delay_s / substep_s
    whole = int(math.floor(x + 1e-9))
    frac = x - whole
    return whole, (frac if frac > 1e-9 else 0.0)
