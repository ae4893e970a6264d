"""Coupled 2-DOF gimbal on a 6-DOF base: numba kernels of the software plant (pure, no I/O).

The gimbal is a serial chain of four rigid bodies through the axes' centre O (thesis 2.2, 3.3.6):

    base --[0: azimuth bearing, z]--> Am --[1: azimuth compliance, z]--> Al
         --[2: elevation bearing, y]--> E --[3: elevation compliance, y]--> Ea

Am is the azimuth motor side, Al the rest of the azimuth (outer) gimbal, which carries the
elevation; E the elevation (inner) gimbal with the inertial sensors, Ea its compliant appendage.
Joints 0 and 2 carry the motor torque, Coulomb friction with stiction and optional cogging;
joints 1 and 3 a spring and damper, or are locked (rigid axis). The equations of motion are
Kane's form of the Newton-Euler equations (2.55-2.58) of all bodies with full inertia tensors,
centre-of-gravity offsets, gravity and the base's rotation (yaw-pitch-roll, 2.50-2.52) and
linear acceleration: M(q) q'' + h(q, q', base) = tau. The inertia coupling M_IO3 (2.84) and the
eta'^2 term (2.86) are entries of M and h; the uncoupled per-axis plants (2.92, 2.98) are the
limit of diagonal tensors, centred masses, zero elevation and single-axis base motion (tested),
and ``coupled = 0`` selects them explicitly.

Integration: semi-implicit Euler at the substep (0.125 ms in the shipped rig), friction by a stick/slip
state per bearing: a sliding bearing whose relative rate changes sign sticks at zero; a stuck
bearing is a constraint q'' = 0 whose holding torque, solved with the dynamics, is compared with
the stiction torque (break-away in the direction the net torque pushes). The drive is a
first-order lag on the DAC-quantized command (its exact mean over each substep acts), the gyros
and the accelerometers first-order lags on what they sense; transport delays are read from the sensor
history, between two substeps' rows where a delay is not a whole number of substeps.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hil import portable_math as pm
from hil.kernel_cache import drop_if_stale

pm.register()  # sin, cos and exp with the same bits on every machine, compiled in

N_JOINTS = 4
# history row (of the elevation body E): gyro-filtered body rate (3), body rate (3), body
# angular acceleration (3), specific force at O in body axes (3)
H_GYRO, H_RATE, H_ALPHA, H_FORCE = 0, 3, 6, 9
HIST = 12
# state vector (float64): time, joint angles q (4) and rates q' (4), the two bearings' stuck
# flags, the two drives' lagged torques, the gyro filter (3)
ST_T, ST_Q, ST_QD, ST_STUCK, ST_TM, ST_GYRO = 0, 1, 5, 9, 11, 13
N_STATE = 16


def _layout(*sizes: int) -> tuple[int, ...]:
    """Start offsets of regions of ``sizes`` laid end to end, then the total."""
    starts = [0]
    for n in sizes:
        starts.append(starts[-1] + n)
    return tuple(starts)


# advance()'s float64 work space, one region per working array (no allocation per call); a
# region ends where the next begins. The kernels take these as compile-time constants.

# parameter vector layout (float64), built by hil.plant.model.PlantParameters
P_G, P_DT_DRIVE, P_COUPLED, P_GYRO_TAU = 0, 1, 2, 3
P_FC0, P_FS0, P_FC2, P_FS2 = 4, 5, 6, 7
P_K1, P_C1, P_K3, P_C3 = 8, 9, 10, 11
P_LOCK1, P_LOCK3 = 12, 13
P_COG_A0, P_COG_N0, P_COG_A2, P_COG_N2 = 14, 15, 16, 17
P_J_AZ_M, P_J_AZ_L, P_J_EL_M, P_J_EL_A = 18, 19, 20, 21  # decoupled-model inertias
P_T0 = 22  # base motion start time
P_DT_STEP = 23  # substep length, s
P_TAB_DT = 24  # sample interval of the tabulated base motion (0: none)
P_ACCEL_TAU = 25  # accelerometer first-order lag (their bandwidth and the DAQ's input), s
P_BV0, P_BV2 = 26, 27  # the bearings' viscous friction, N m s/rad (0: none)
N_PARAMS = 28
(
    SC_INERTIA, SC_Q, SC_QD, SC_BM, SC_R_B, SC_W_B, SC_A_B, SC_A_O,  # bodies, joints, base
    SC_M, SC_HB, SC_R, SC_U, SC_W, SC_A0, SC_C,  # mass matrix, bias, the chain's kinematics
    SC_TAU, SC_RHS, SC_QDD, SC_ALPHA, SC_W_E, SC_FIXED, SC_RZ, SC_RY, SC_RZY,  # dynamics
    SC_IW, SC_V, SC_ACOG, SC_T1, SC_T2, SC_IW_W, SC_IA, SC_IU, SC_RI, SC_RJ, SC_TMP,  # Newton-Euler
    SC_SOL_A, SC_SOL_B,  # the constrained solve
    SCRATCH,
) = _layout(
    36, 4, 4, 18, 9, 3, 3, 3,
    16, 4, 36, 12, 12, 12, 12,
    4, 4, 4, 3, 3, 4, 9, 9, 9,
    36, 48, 3, 3, 3, 3, 3, 12, 9, 9, 3,
    16, 4,
)  # fmt: skip
# integer vector: substeps, history head, gyro lag, accel lag, gyro axes (3)
I_NSUB, I_HEAD, I_GLAG, I_ALAG, I_GAX = 0, 1, 2, 3, 4
# sensor table, per accelerometer channel: [position (3), direction (3), scale, bias_v, offset_v]
SE_POS, SE_DIR, SE_SCALE, SE_BIAS, SE_OFFSET = 0, 3, 6, 7, 8
# noise row: one value per accelerometer channel, then the three gyros
NOISE_GYRO = 12
N_NOISE = NOISE_GYRO + 3
# sensor parameters
S_NOISE, S_RANGE, S_ADC_LSB, S_ADC_RANGE, S_GYRO_STD, S_GYRO_RANGE = 0, 1, 2, 3, 4, 5
# the transport delays' fractions of a substep beyond the whole lags in iv (0: whole substeps)
S_GYRO_FRAC, S_ACCEL_FRAC = 6, 7
N_SENSOR_PARAMS = 8


@njit(cache=True, error_model="numpy")
def base_motion(t, amp, omega, phase, t0, table, tab_dt, out):
    """6-DOF base position/rate/acceleration: sums of sines plus a tabulated part.

    amp/omega/phase: (6, K) for [yaw, pitch, roll, x, y, z]; out (3, 6): rows value, rate, accel.
    Still before t0; each DOF is sum_k A sin(w (t - t0) + phi) - A sin(phi) (starts at zero).
    table: (3, 6, N) value/rate/acceleration sampled every tab_dt from t0 (chirps, random and
    recorded motion), linearly interpolated and held at its last sample; tab_dt = 0: none.
    """
    for d in range(6):
        out[0, d] = 0.0
        out[1, d] = 0.0
        out[2, d] = 0.0
    if t < t0:
        return
    tt = t - t0
    for d in range(6):
        for k in range(amp.shape[1]):
            a = amp[d, k]
            if a == 0.0:
                continue
            w = omega[d, k]
            arg = w * tt + phase[d, k]
            s = pm.sin(arg)
            c = pm.cos(arg)
            out[0, d] += a * (s - pm.sin(phase[d, k]))
            out[1, d] += a * w * c
            out[2, d] -= a * w * w * s
    if tab_dt > 0.0:
        n = table.shape[2]
        x = tt / tab_dt
        i = int(x)
        if i >= n - 1:
            i = n - 2
            f = 1.0
        else:
            f = x - i
        for r in range(3):
            for d in range(6):
                out[r, d] += table[r, d, i] + f * (table[r, d, i + 1] - table[r, d, i])


@njit(cache=True, error_model="numpy")
def _rot(axis, angle, out):
    c = pm.cos(angle)
    s = pm.sin(angle)
    for i in range(3):
        for j in range(3):
            out[i, j] = 0.0
    if axis == 2:  # z
        out[0, 0] = c
        out[0, 1] = -s
        out[1, 0] = s
        out[1, 1] = c
        out[2, 2] = 1.0
    elif axis == 1:  # y
        out[0, 0] = c
        out[0, 2] = s
        out[1, 1] = 1.0
        out[2, 0] = -s
        out[2, 2] = c
    else:  # x
        out[0, 0] = 1.0
        out[1, 1] = c
        out[1, 2] = -s
        out[2, 1] = s
        out[2, 2] = c


@njit(cache=True, error_model="numpy")
def _mm(A, B, out):
    """out = A B for 3x3 (explicit: BLAS calls cost more than the arithmetic here)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True, error_model="numpy")
def _mv(A, v, out):
    for i in range(3):
        out[i] = A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2]


@njit(cache=True, error_model="numpy")
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, error_model="numpy")
def base_state(bm, R_B, w_B, a_B, a_O):
    """Base orientation (earth from base), angular velocity and acceleration (earth axes), and
    the linear acceleration of O, from ``bm`` = base_motion output."""
    _base_state(bm, R_B, w_B, a_B, a_O, np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)))


@njit(cache=True, error_model="numpy")
def _base_state(bm, R_B, w_B, a_B, a_O, Rz, Ry, Rzy):
    psi, th, ph = bm[0, 0], bm[0, 1], bm[0, 2]
    dps, dth, dph = bm[1, 0], bm[1, 1], bm[1, 2]
    ddps, ddth, ddph = bm[2, 0], bm[2, 1], bm[2, 2]
    sth, cth = pm.sin(th), pm.cos(th)
    sph, cph = pm.sin(ph), pm.cos(ph)
    p = dph - dps * sth
    q = dth * cph + dps * cth * sph
    r = -dth * sph + dps * cth * cph
    pd = ddph - ddps * sth - dps * dth * cth
    qd = (
        ddth * cph
        - dth * dph * sph
        + ddps * cth * sph
        - dps * dth * sth * sph
        + dps * dph * cth * cph
    )
    rd = (
        -ddth * sph
        - dth * dph * cph
        + ddps * cth * cph
        - dps * dth * sth * cph
        - dps * dph * cth * sph
    )
    _rot(2, psi, Rz)
    _rot(1, th, Ry)
    _mm(Rz, Ry, Rzy)
    _rot(0, ph, Ry)
    _mm(Rzy, Ry, R_B)
    for i in range(3):
        w_B[i] = R_B[i, 0] * p + R_B[i, 1] * q + R_B[i, 2] * r
        a_B[i] = R_B[i, 0] * pd + R_B[i, 1] * qd + R_B[i, 2] * rd
        a_O[i] = bm[2, 3 + i]


JOINT_AXIS = np.array([2, 2, 1, 1])  # z, z, y, y in the parent body's axes


@njit(cache=True, error_model="numpy")
def chain_kinematics(q, qd, R_B, w_B, a_B, R, u, w, a0):
    """Body orientations R[i], joint axes u[j] (earth), body rates w[i], and the body angular
    accelerations a0[i] that the rates alone produce (q'' = 0)."""
    Rj = np.empty((3, 3))
    tmp = np.empty(3)
    _chain(q, qd, R_B, w_B, a_B, R, u, w, a0, Rj, tmp)


@njit(cache=True, error_model="numpy")
def _chain(q, qd, R_B, w_B, a_B, R, u, w, a0, Rj, tmp):
    Rp = R_B
    wp = w_B
    ap = a_B
    for i in range(N_JOINTS):
        ax = JOINT_AXIS[i]
        for k in range(3):
            u[i, k] = Rp[k, ax]
        _rot(ax, q[i], Rj)
        _mm(Rp, Rj, R[i])
        for k in range(3):
            w[i, k] = wp[k] + u[i, k] * qd[i]
        _cross(wp, u[i], tmp)
        for k in range(3):
            a0[i, k] = ap[k] + tmp[k] * qd[i]
        Rp = R[i]
        wp = w[i]
        ap = a0[i]


@njit(cache=True, error_model="numpy")
def mass_and_bias(q, qd, R_B, w_B, a_B, a_O, g, mass, cog, inertia, M, h, R, u, w, a0, c):
    """Kane's equations of the chain: M (4x4) and h (4) with M q'' + h = tau."""
    ws = workspace()
    _mass_and_bias(q, qd, R_B, w_B, a_B, a_O, g, mass, cog, inertia, M, h, R, u, w, a0, c, ws)


@njit(cache=True, error_model="numpy")
def workspace():
    return (
        np.empty((N_JOINTS, 3, 3)),
        np.empty((N_JOINTS, N_JOINTS, 3)),
        np.empty(3),
        np.empty(3),
        np.empty(3),
        np.empty(3),
        np.empty(3),
        np.empty((N_JOINTS, 3)),
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty(3),
    )


@njit(cache=True, error_model="numpy")
def _mass_and_bias(q, qd, R_B, w_B, a_B, a_O, g, mass, cog, inertia, M, h, R, u, w, a0, c, ws):
    Iw, V, acog, t1, t2, Iw_w, Ia, Iu, RI, Rj, tmp = ws
    _chain(q, qd, R_B, w_B, a_B, R, u, w, a0, Rj, tmp)
    for i in range(N_JOINTS):
        Ri = R[i]
        _mm(Ri, inertia[i], RI)
        for a in range(3):
            for b in range(3):
                Iw[i, a, b] = RI[a, 0] * Ri[b, 0] + RI[a, 1] * Ri[b, 1] + RI[a, 2] * Ri[b, 2]
        for k in range(3):
            c[i, k] = Ri[k, 0] * cog[i, 0] + Ri[k, 1] * cog[i, 1] + Ri[k, 2] * cog[i, 2]
        for j in range(i + 1):
            _cross(u[j], c[i], V[i, j])
    for j in range(N_JOINTS):
        h[j] = 0.0
        for k in range(N_JOINTS):
            M[j, k] = 0.0
    for i in range(N_JOINTS):
        # COG acceleration with q'' = 0, minus gravity (earth z up)
        _cross(a0[i], c[i], t1)
        _cross(w[i], c[i], t2)
        _cross(w[i], t2, acog)
        for k in range(3):
            acog[k] += t1[k] + a_O[k]
        acog[2] += g
        # Euler: I alpha0 + w x I w
        _mv(Iw[i], w[i], Iw_w)
        _cross(w[i], Iw_w, t2)
        _mv(Iw[i], a0[i], Ia)
        for k in range(3):
            t2[k] += Ia[k]
        for jj in range(i + 1):
            _mv(Iw[i], u[jj], Iu[jj])
        for j in range(i + 1):
            hj = 0.0
            for k in range(3):
                hj += mass[i] * V[i, j, k] * acog[k] + u[j, k] * t2[k]
            h[j] += hj
            for jj in range(i + 1):
                mj = 0.0
                for k in range(3):
                    mj += mass[i] * V[i, j, k] * V[i, jj, k] + u[j, k] * Iu[jj, k]
                M[j, jj] += mj


@njit(cache=True, error_model="numpy")
def decoupled_mass_and_bias(q, qd, R_B, w_B, a_B, p, M, h, R, u, w, a0):
    """Uncoupled per-axis plants (2.92, 2.98) with the two-body compliance of each axis.

    Azimuth: J_m (eta_m'' + c_az') = tau_0 - spring, J_l (eta_m'' + d_a'' + c_az') = spring, with
    c_az' the base's inertial acceleration about the azimuth axis and the elevation lumped into
    J_l. Elevation likewise on the azimuth body's acceleration about the elevation axis.
    """
    Rj = np.empty((3, 3))
    tmp = np.empty(3)
    _decoupled(q, qd, R_B, w_B, a_B, p, M, h, R, u, w, a0, Rj, tmp)


@njit(cache=True, error_model="numpy")
def _decoupled(q, qd, R_B, w_B, a_B, p, M, h, R, u, w, a0, Rj, tmp):
    _chain(q, qd, R_B, w_B, a_B, R, u, w, a0, Rj, tmp)
    for j in range(N_JOINTS):
        h[j] = 0.0
        for k in range(N_JOINTS):
            M[j, k] = 0.0
    jm, jl, em, ea = p[P_J_AZ_M], p[P_J_AZ_L], p[P_J_EL_M], p[P_J_EL_A]
    # carrier accelerations about the axes (rates-only part of the chain's accelerations)
    caz = a0[0, 0] * u[0, 0] + a0[0, 1] * u[0, 1] + a0[0, 2] * u[0, 2]
    cel = a0[2, 0] * u[2, 0] + a0[2, 1] * u[2, 1] + a0[2, 2] * u[2, 2]
    # generalized coordinates: joint 1 is the twist relative to joint 0, so the load side's
    # acceleration is q0'' + q1''; same for 2, 3
    M[0, 0] = jm + jl
    M[0, 1] = jl
    M[1, 0] = jl
    M[1, 1] = jl
    M[2, 2] = em + ea
    M[2, 3] = ea
    M[3, 2] = ea
    M[3, 3] = ea
    h[0] = (jm + jl) * caz
    h[1] = jl * caz
    h[2] = (em + ea) * cel
    h[3] = ea * cel


@njit(cache=True, error_model="numpy")
def _solve_constrained(M, rhs, fixed, qdd, sol):
    """q'' with q''_j = 0 for fixed joints; returns nothing, fills qdd."""
    idx, A, b = sol
    n = 0
    for j in range(N_JOINTS):
        qdd[j] = 0.0
        if not fixed[j]:
            idx[n] = j
            n += 1
    if n == 0:
        return
    for r in range(n):
        b[r] = rhs[idx[r]]
        for s in range(n):
            A[r, s] = M[idx[r], idx[s]]
    # Gaussian elimination without pivoting: A is a principal block of the symmetric positive
    # definite mass matrix (a LAPACK call costs more than the arithmetic at this size)
    for k in range(n):
        piv = A[k, k]
        for r in range(k + 1, n):
            f = A[r, k] / piv
            for s in range(k, n):
                A[r, s] -= f * A[k, s]
            b[r] -= f * b[k]
    for r in range(n - 1, -1, -1):
        acc = b[r]
        for s in range(r + 1, n):
            acc -= A[r, s] * qdd[idx[s]]
        qdd[idx[r]] = acc / A[r, r]


@njit(cache=True, error_model="numpy", inline="always")
def _scratch_views(sc):
    """advance()'s working arrays: views of the scratch regions (SC_*), shaped."""
    ws = (
        sc[SC_IW:SC_V].reshape((4, 3, 3)),
        sc[SC_V:SC_ACOG].reshape((4, 4, 3)),
        sc[SC_ACOG:SC_T1],
        sc[SC_T1:SC_T2],
        sc[SC_T2:SC_IW_W],
        sc[SC_IW_W:SC_IA],
        sc[SC_IA:SC_IU],
        sc[SC_IU:SC_RI].reshape((4, 3)),
        sc[SC_RI:SC_RJ].reshape((3, 3)),
        sc[SC_RJ:SC_TMP].reshape((3, 3)),
        sc[SC_TMP:SC_SOL_A],
    )
    base = (
        sc[SC_BM:SC_R_B].reshape((3, 6)),
        sc[SC_R_B:SC_W_B].reshape((3, 3)),
        sc[SC_W_B:SC_A_B],
        sc[SC_A_B:SC_A_O],
        sc[SC_A_O:SC_M],
        sc[SC_RZ:SC_RY].reshape((3, 3)),
        sc[SC_RY:SC_RZY].reshape((3, 3)),
        sc[SC_RZY:SC_IW].reshape((3, 3)),
    )
    chain = (
        sc[SC_R:SC_U].reshape((4, 3, 3)),
        sc[SC_U:SC_W].reshape((4, 3)),
        sc[SC_W:SC_A0].reshape((4, 3)),
        sc[SC_A0:SC_C].reshape((4, 3)),
        sc[SC_C:SC_TAU].reshape((4, 3)),
    )
    dyn = (
        sc[SC_M:SC_HB].reshape((4, 4)),
        sc[SC_HB:SC_R],
        sc[SC_TAU:SC_RHS],
        sc[SC_RHS:SC_QDD],
        sc[SC_QDD:SC_ALPHA],
        sc[SC_FIXED:SC_RZ],
    )
    return ws, base, chain, dyn


@njit(cache=True, error_model="numpy", inline="always")
def _sliding_friction(state, qd, fixed, fc, bv):
    """The bearings' friction torques (-Fc sign(q') - B q' when sliding, 0 when stuck; stuck
    ones are constraints, ``fixed``), as (bearing 0, bearing 2)."""
    fr0 = 0.0
    fr2 = 0.0
    for b in range(2):
        j = 2 * b  # the bearings are joints 0 and 2
        fixed[j] = state[ST_STUCK + b] > 0.5
        if not fixed[j]:
            f = -fc[b] if qd[j] > 0.0 else fc[b]
            if bv[b] != 0.0:
                f -= bv[b] * qd[j]
            if b == 0:
                fr0 = f
            else:
                fr2 = f
    return fr0, fr2


@njit(cache=True, error_model="numpy", inline="always")
def _accelerations(state, tau, hb, M, rhs, fixed, qdd, sol, fc, fs, fr0, fr2):
    """q'' of the constrained system, releasing a stuck bearing whose holding torque exceeds
    its stiction (then sliding at -Fc sign of the torque), at most three rounds."""
    for _it in range(3):
        for j in range(4):
            rhs[j] = tau[j] - hb[j]
        rhs[0] += fr0
        rhs[2] += fr2
        _solve_constrained(M, rhs, fixed, qdd, sol)
        changed = False
        for b in range(2):
            j = 2 * b
            if fixed[j] and state[ST_STUCK + b] > 0.5:
                # torque the bearing must hold: (M q'' + h - tau)_j
                need = hb[j] - tau[j]
                for k in range(4):
                    need += M[j, k] * qdd[k]
                if abs(need) > fs[b]:
                    state[ST_STUCK + b] = 0.0
                    fixed[j] = False
                    f = fc[b] if need > 0.0 else -fc[b]
                    if b == 0:
                        fr0 = f
                    else:
                        fr2 = f
                    changed = True
        if not changed:
            break


@njit(cache=True, error_model="numpy", inline="always")
def _step_joints(state, q, qd, qdd, fixed, h):
    """Semi-implicit Euler over one substep, a bearing sticking where its rate reverses."""
    for j in range(4):
        if fixed[j]:
            qd[j] = 0.0
            continue
        v_old = qd[j]
        v_new = v_old + qdd[j] * h
        if (j == 0 or j == 2) and v_old != 0.0 and v_old * v_new <= 0.0:
            v_new = 0.0
            state[ST_STUCK + (0 if j == 0 else 1)] = 1.0
        qd[j] = v_new
        q[j] += v_new * h


@njit(cache=True, error_model="numpy", inline="always")
def _record_sensor_body(state, hist, head, R, u, w, a0, qdd, a_O, g, kg, ka, alpha, wE, truth, h):
    """The sensor body E's inertial rate, angular acceleration and specific force at O into
    history row ``head`` (the gyro and accelerometer lags applied), and the ground truth."""
    RE = R[2]
    for k in range(3):
        wE[k] = w[2, k]
        alpha[k] = a0[2, k] + u[0, k] * qdd[0] + u[1, k] * qdd[1] + u[2, k] * qdd[2]
    # the accelerometers' lag acts on the angular acceleration and the specific force at O
    # (their state is the previous history row); the small centripetal part of each
    # sensor's reading is formed from the unfiltered rate when the sensors are read
    prev = hist[head - 1]  # index -1 is the last row: the history is a ring
    row = hist[head]
    for k in range(3):
        wb = RE[0, k] * wE[0] + RE[1, k] * wE[1] + RE[2, k] * wE[2]
        state[ST_GYRO + k] += (wb - state[ST_GYRO + k]) * kg
        row[H_GYRO + k] = state[ST_GYRO + k]
        row[H_RATE + k] = wb
        ab = RE[0, k] * alpha[0] + RE[1, k] * alpha[1] + RE[2, k] * alpha[2]
        fb = RE[0, k] * a_O[0] + RE[1, k] * a_O[1] + RE[2, k] * (a_O[2] + g)
        row[H_ALPHA + k] = prev[H_ALPHA + k] + (ab - prev[H_ALPHA + k]) * ka
        row[H_FORCE + k] = prev[H_FORCE + k] + (fb - prev[H_FORCE + k]) * ka
    # ground truth: inertial rates of the sensor body about the azimuth and elevation axes
    raz = wE[0] * u[0, 0] + wE[1] * u[0, 1] + wE[2] * u[0, 2]
    rel = wE[0] * u[2, 0] + wE[1] * u[2, 1] + wE[2] * u[2, 2]
    truth[0] += 0.5 * (truth[2] + raz) * h
    truth[1] += 0.5 * (truth[3] + rel) * h
    truth[2] = raz
    truth[3] = rel


@njit(cache=True, error_model="numpy", inline="always")
def _lag_gains(p, h):
    """Per-substep gains of the first-order lags: the drive's state (kd) and its mean over the
    substep (km), the gyro's (kg), the accelerometers' (ka)."""
    # drive lag, exact over a substep of held command: the lag's state moves by kd of the way,
    # and the torque that acts during the substep is its mean, km of the way (kd - km -> 0 as
    # the lag -> 0); integrating with the end value would advance the drive by ~h/2
    tau_d = p[P_DT_DRIVE]
    kd = 1.0 - pm.exp(-h / tau_d) if tau_d > 0.0 else 1.0
    km = 1.0 - tau_d / h * kd if tau_d > 0.0 else 1.0
    kg = 1.0 - pm.exp(-h / p[P_GYRO_TAU]) if p[P_GYRO_TAU] > 0.0 else 1.0
    ka = 1.0 - pm.exp(-h / p[P_ACCEL_TAU]) if p[P_ACCEL_TAU] > 0.0 else 1.0
    return kd, km, kg, ka


@njit(cache=True, error_model="numpy", inline="always")
def _joint_torques(state, cmd, q, qd, p, tau, fixed, kd, km):
    """The substep's joint torques without friction: the drives' lagged torques (their mean
    over the substep), cogging ripple (Fig 3.4), the twists' springs and dampers, the locks."""
    tau[0] = state[ST_TM] + (cmd[0] - state[ST_TM]) * km
    tau[2] = state[ST_TM + 1] + (cmd[1] - state[ST_TM + 1]) * km
    state[ST_TM] += (cmd[0] - state[ST_TM]) * kd
    state[ST_TM + 1] += (cmd[1] - state[ST_TM + 1]) * kd
    if p[P_COG_A0] != 0.0:  # cogging ripple (Fig 3.4)
        tau[0] += p[P_COG_A0] * pm.sin(p[P_COG_N0] * q[0])
    if p[P_COG_A2] != 0.0:
        tau[2] += p[P_COG_A2] * pm.sin(p[P_COG_N2] * q[2])
    tau[1] = -p[P_K1] * q[1] - p[P_C1] * qd[1]
    tau[3] = -p[P_K3] * q[3] - p[P_C3] * qd[3]
    fixed[1] = p[P_LOCK1] > 0.5
    fixed[3] = p[P_LOCK3] > 0.5


@njit(cache=True, error_model="numpy")
def advance(state, p, bodies, base, table, cmd, hist, truth, iv, scratch):
    """Integrate one tick of ``iv[I_NSUB]`` substeps; the history head moves in ``iv``.

    state: [t, q(4), qd(4), stuck0, stuck2, Tm0, Tm2, gyro filter (3)] (N_STATE values, ST_*).
    bodies: (4, 13) [mass, cog (3), inertia (9)] of Am, Al, E, Ea. base: (3, 6, K) amplitudes,
    angular frequencies and phases of the base DOFs; table: its tabulated part (see
    :func:`base_motion`). cmd: the DAC-quantized torques (2).
    truth: [az angle, el angle, az rate, el rate] inertial, updated in place. scratch: float64
    work space of SCRATCH values (no allocation per call); iv[8:12] is integer work space.
    """
    h = p[P_DT_STEP]
    mass = bodies[:, 0]
    cog = bodies[:, 1:4]
    sc = scratch
    inertia = sc[SC_INERTIA:SC_Q].reshape((4, 3, 3))
    for i in range(4):
        for a in range(3):
            for b in range(3):
                inertia[i, a, b] = bodies[i, 4 + 3 * a + b]
    amp, omega, phase, t0, tab_dt = base[0], base[1], base[2], p[P_T0], p[P_TAB_DT]
    hist_head = iv[I_HEAD]
    q = sc[SC_Q:SC_QD]
    qd = sc[SC_QD:SC_BM]
    q[:] = state[ST_Q:ST_QD]
    qd[:] = state[ST_QD:ST_STUCK]
    ws, (bm, R_B, w_B, a_B, a_O, Rz, Ry, Rzy), chain, dyn = _scratch_views(sc)
    R, u, w, a0, c = chain
    M, hb, tau, rhs, qdd, fixed = dyn
    alpha = sc[SC_ALPHA:SC_W_E]
    wE = sc[SC_W_E:SC_FIXED]
    sol = (iv[8:12], sc[SC_SOL_A:SC_SOL_B].reshape((4, 4)), sc[SC_SOL_B:SCRATCH])
    g = p[P_G]
    kd, km, kg, ka = _lag_gains(p, h)
    fc = (p[P_FC0], p[P_FC2])
    fs = (p[P_FS0], p[P_FS2])
    bv = (p[P_BV0], p[P_BV2])
    t = state[ST_T]
    for _ in range(iv[I_NSUB]):
        # the base at the substep's midpoint (midpoint rule: second order in h for the carrier)
        base_motion(t + 0.5 * h, amp, omega, phase, t0, table, tab_dt, bm)
        _base_state(bm, R_B, w_B, a_B, a_O, Rz, Ry, Rzy)
        if p[P_COUPLED] > 0.5:
            _mass_and_bias(
                q, qd, R_B, w_B, a_B, a_O, g, mass, cog, inertia, M, hb, R, u, w, a0, c, ws
            )
        else:
            _decoupled(q, qd, R_B, w_B, a_B, p, M, hb, R, u, w, a0, ws[9], ws[10])
        _joint_torques(state, cmd, q, qd, p, tau, fixed, kd, km)
        fr0, fr2 = _sliding_friction(state, qd, fixed, fc, bv)
        _accelerations(state, tau, hb, M, rhs, fixed, qdd, sol, fc, fs, fr0, fr2)
        _step_joints(state, q, qd, qdd, fixed, h)
        t += h
        # sensor body E (index 2) at the end of the substep: kinematics with the base and the
        # joints at t + h; angular acceleration with the substep's joint accelerations
        base_motion(t, amp, omega, phase, t0, table, tab_dt, bm)
        _base_state(bm, R_B, w_B, a_B, a_O, Rz, Ry, Rzy)
        _chain(q, qd, R_B, w_B, a_B, R, u, w, a0, ws[9], ws[10])
        _record_sensor_body(
            state, hist, hist_head, R, u, w, a0, qdd, a_O, g, kg, ka, alpha, wE, truth, h
        )
        hist_head = (hist_head + 1) % hist.shape[0]
    state[ST_T] = t
    state[ST_Q:ST_QD] = q
    state[ST_QD:ST_STUCK] = qd
    iv[I_HEAD] = hist_head


@njit(cache=True, error_model="numpy")
def read_sensors(hist, iv, sens, sp, noise, accel_v, gyro_dps):
    """Raw accelerometer volts and gyro deg/s from the delayed history (eq. 2.10 per sensor).

    sens: (channels, 9) [position (3), direction (3), scale, bias_v, true offset_v];
    sp: [channel noise std, range (m/s^2), ADC LSB (V), ADC range (V), gyro noise std (deg/s),
    gyro range (deg/s), gyro and accelerometer delay fractions of a substep beyond the whole
    lags ``iv[I_GLAG]``, ``iv[I_ALAG]`` (linear interpolation in the history)]. Returns status
    bits (gyro saturation). The accelerometer output ends at its range; the ADC quantizes
    within +-range.
    """
    n_hist = hist.shape[0]
    head = iv[I_HEAD]
    status = 0
    gyro_std, gyro_range = sp[S_GYRO_STD], sp[S_GYRO_RANGE]
    gr = hist[(head - 1 - iv[I_GLAG]) % n_hist]
    gf = sp[S_GYRO_FRAC]  # a fraction of a substep more: between this row and the one before
    gr2 = hist[(head - 2 - iv[I_GLAG]) % n_hist] if gf != 0.0 else gr
    for i in range(3):
        x = gr[H_GYRO + iv[I_GAX + i]]
        if gf != 0.0:
            x += (gr2[H_GYRO + iv[I_GAX + i]] - x) * gf
        v = x * 57.29577951308232 + gyro_std * noise[NOISE_GYRO + i]
        if v > gyro_range:
            v = gyro_range
            status |= 2
        elif v < -gyro_range:
            v = -gyro_range
            status |= 2
        gyro_dps[i] = v
    ar = hist[(head - 1 - iv[I_ALAG]) % n_hist]
    wx, wy, wz = ar[H_RATE], ar[H_RATE + 1], ar[H_RATE + 2]
    ax, ay, az = ar[H_ALPHA], ar[H_ALPHA + 1], ar[H_ALPHA + 2]
    fx0, fy0, fz0 = ar[H_FORCE], ar[H_FORCE + 1], ar[H_FORCE + 2]
    af = sp[S_ACCEL_FRAC]
    if af != 0.0:
        a2 = hist[(head - 2 - iv[I_ALAG]) % n_hist]
        wx, wy, wz = (
            wx + (a2[H_RATE] - wx) * af,
            wy + (a2[H_RATE + 1] - wy) * af,
            wz + (a2[H_RATE + 2] - wz) * af,
        )
        ax, ay, az = (
            ax + (a2[H_ALPHA] - ax) * af,
            ay + (a2[H_ALPHA + 1] - ay) * af,
            az + (a2[H_ALPHA + 2] - az) * af,
        )
        fx0, fy0, fz0 = (
            fx0 + (a2[H_FORCE] - fx0) * af,
            fy0 + (a2[H_FORCE + 1] - fy0) * af,
            fz0 + (a2[H_FORCE + 2] - fz0) * af,
        )
    noise_std, accel_range = sp[S_NOISE], sp[S_RANGE]
    adc_lsb, adc_range = sp[S_ADC_LSB], sp[S_ADC_RANGE]
    for ch in range(accel_v.shape[0]):
        rx, ry, rz = sens[ch, SE_POS], sens[ch, SE_POS + 1], sens[ch, SE_POS + 2]
        cx, cy, cz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        fx = fx0 + (ay * rz - az * ry) + (wy * cz - wz * cy)
        fy = fy0 + (az * rx - ax * rz) + (wz * cx - wx * cz)
        fz = fz0 + (ax * ry - ay * rx) + (wx * cy - wy * cx)
        d = SE_DIR
        f = sens[ch, d] * fx + sens[ch, d + 1] * fy + sens[ch, d + 2] * fz
        f += noise_std * noise[ch]
        if f > accel_range:
            f = accel_range
        elif f < -accel_range:
            f = -accel_range
        v = sens[ch, SE_BIAS] + sens[ch, SE_OFFSET] + sens[ch, SE_SCALE] * f
        if adc_lsb > 0.0:
            if v > adc_range:
                v = adc_range
            elif v < -adc_range:
                v = -adc_range
            v = math.floor(v / adc_lsb + 0.5) * adc_lsb
        accel_v[ch] = v
    return status


@njit(cache=True, error_model="numpy")
def read_earlier(hist, iv, iv_scratch, every, sens, sp, noise, accel_v, gyro_dps, status):
    """The tick's earlier sensor samples (estimator.rate_hz above the loop rate): row k of
    ``accel_v`` / ``gyro_dps`` is :func:`read_sensors` ``(n - k) * every`` substeps before the
    tick's own sample (n rows, oldest first), with noise row k; status bits into ``status``."""
    n = accel_v.shape[0]
    for k in range(n):
        for i in range(iv.shape[0]):
            iv_scratch[i] = iv[i]
        back = (n - k) * every
        iv_scratch[I_GLAG] += back
        iv_scratch[I_ALAG] += back
        status[k] = read_sensors(hist, iv_scratch, sens, sp, noise[k], accel_v[k], gyro_dps[k])


@njit(cache=True, error_model="numpy")
def tick(
    state, p, bodies, base, table, cmd, hist, truth, iv, scratch, sens, sp, noise, accel_v, gyro_dps
):
    """One tick of physics followed by the sensor sample at its end (one call per tick)."""
    advance(state, p, bodies, base, table, cmd, hist, truth, iv, scratch)
    return read_sensors(hist, iv, sens, sp, noise, accel_v, gyro_dps)


drop_if_stale((advance, read_sensors, tick), ("hil/portable_math.py",))
