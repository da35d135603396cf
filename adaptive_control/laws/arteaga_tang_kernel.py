"""One sampled step of the Arteaga-Tang law as a kernel that numba compiles (dt > 0).

This is :meth:`adaptive_control.laws.arteaga_tang_two_link.ArteagaTangTwoLink.update` (items
1-4 of that module's docstring, then the torque (3) and the signals) written with scalars and
explicit loops over preallocated arrays, so that numba compiles it to machine code
(:mod:`adaptive_control.jit`). Every operation that feeds ``tau``, ``theta_hat``, ``Z``, ``r``,
``Y_f`` and ``tau_f`` is the floating-point operation of the Python form, in the same order,
with the same LAPACK routines (``dsyevr``, ``dposv``) called with the same arguments: the two
forms agree bit for bit (``test/test_jit.py``). Two signals are computed here with libm and
plain loops where the Python form uses ``math.hypot`` and a BLAS product, so ``eps_norm`` and
``h_norm`` agree to round-off only.

Python's ``min``/``max`` and ``np.clip`` keep a NaN operand in a fixed position; the helpers
below reproduce that, so even a NaN propagates the same way. Float division by zero raises
``ZeroDivisionError`` as in Python (numba's default error model).

This module exists only compiled: importing it imports numba and registers the LAPACK symbols;
:func:`adaptive_control.laws.arteaga_tang_two_link.compiled_class` imports it only when
:func:`adaptive_control.jit.enabled`.

Array layout (filled by :class:`~adaptive_control.laws.arteaga_tang_two_link.ArteagaTangCompiled`):

- ``scal``: see the ``SC_*`` indices; ``bnd``: rows ``L, l, u, U, kappa, l - L, U - u``;
- ``fs`` (filter state): ``w_1`` entries 0:5, ``w_2`` 5:13, ``Y_1`` and ``Y_2`` entries of the
  previous sample 13:18 and 18:26, ``tau_f`` 26:28, the 12 entries of ``Y_f`` 28:40;
- ``xs`` (law state): ``r`` 0:9, ``Y_f^T tau_f`` 9:18, elapsed time 18, guard clips 19,
  "strictly inside (l, u)" 20, slot of the newest ``Y_f^T Y_f`` in ``S`` 21, "sigma was
  non-zero" 22;
- ``S`` (3 x 9 x 9): ``Z``, then the last two ``Y_f^T Y_f``;
- ``chars``: ``N I L U`` (LAPACK character arguments); ``iw``/``fw``: LAPACK integers, work
  arrays and buffers (``IW_*``, ``FW_*``).
"""
from __future__ import annotations

import math

from ..jit import lapack_symbol, njit, pointer
from .arteaga_tang import _outward_root

# scal
SC_DT, SC_VC, SC_LAM1, SC_LAM2, SC_KP1, SC_KP2, SC_LF = 0, 1, 2, 3, 4, 5, 6
SC_EF, SC_C0F, SC_C1F, SC_E, SC_C0, SC_C1 = 7, 8, 9, 10, 11, 12
SC_RHO1, SC_EPS1, SC_EPS2, SC_RHO2 = 13, 14, 15, 16
N_SCAL = 17
# xs
XS_ELAPSED, XS_CLIPS, XS_INSIDE, XS_SLOT, XS_SIGMA_NONZERO = 18, 19, 20, 21, 22
N_XS = 23
N_FS = 40
# iw: n, lda, il, iu, m, ldz, lwork, liwork, info, nrhs, ldb | isuppz (2) | iwork
IW_N, IW_LDA, IW_IL, IW_IU, IW_M, IW_LDZ, IW_LWORK, IW_LIWORK, IW_INFO, IW_NRHS, IW_LDB = \
    range(11)
IW_ISUPPZ = 11
IW_IWORK = 13
# fw: vl, vu, abstol | w (9) | z (1) | rhs (9) | P (81) | dsyevr's copy (81) | A (81) | work
FW_VL, FW_VU, FW_ABSTOL = 0, 1, 2
FW_W = 3
FW_Z = 12
FW_RHS = 13
FW_P = 22
FW_E = 103
FW_A = 184
FW_WORK = 265

#: return codes of :func:`step`
OK, DSYEVR_FAILED, DPOSV_FAILED, BAD_STATE = 0, 1, 2, 3


def work_sizes(lwork: int, liwork: int) -> tuple[int, int]:
    """Lengths of ``iw`` and ``fw`` for the LAPACK workspace sizes ``lwork``, ``liwork``."""
    return IW_IWORK + liwork, FW_WORK + lwork


#: LAPACK routines of scipy (the ones ``scipy.linalg.lapack`` wraps), as named external symbols
#: (so that the compiled kernel can be cached on disk)
_dsyevr = lapack_symbol('dsyevr', 21)
_dposv = lapack_symbol('dposv', 8)


@njit
def py_max(a, b):
    """``max(a, b)`` with Python's semantics (``a`` unless ``b > a``)."""
    return b if b > a else a


@njit
def py_min(a, b):
    """``min(a, b)`` with Python's semantics (``a`` unless ``b < a``)."""
    return b if b < a else a


@njit
def clip01(x):
    """``np.clip(x, 0, 1)`` (NaN stays NaN)."""
    x = x if (x >= 0.0 or x != x) else 0.0
    return x if (x <= 1.0 or x != x) else 1.0


#: :func:`adaptive_control.laws.arteaga_tang._outward_root`, the same function compiled
outward_root = njit(_outward_root)


@njit
def step(q, q_dot, q_d, q_d_dot, q_d_ddot, tau_h, scal, S, Y_f, fs, xs, th, gam, bnd,
         tau, sig, chars, iw, fw):
    dt = scal[SC_DT]
    q1, q2, v1, v2 = q[0], q[1], q_dot[0], q_dot[1]
    # sliding variable: q_r_dot = q_d_dot - Lambda q_tilde, s = q_dot - q_r_dot
    lam1, lam2 = scal[SC_LAM1], scal[SC_LAM2]
    rd1 = q_d_dot[0] - lam1 * (q1 - q_d[0])
    rd2 = q_d_dot[1] - lam2 * (q2 - q_d[1])
    rdd1 = q_d_ddot[0] - lam1 * (v1 - q_d_dot[0])
    rdd2 = q_d_ddot[1] - lam2 * (v2 - q_d_dot[1])
    s_1 = v1 - rd1
    s_2 = v2 - rd2
    # Y_a: its 12 non-zero entries
    c2 = math.cos(q2)
    sn2 = math.sin(q2)
    sn1 = math.sin(q1)
    s12 = math.sin(q1 + q2)
    v_c = scal[SC_VC]
    if v_c > 0.0:
        sg1 = math.tanh(v1 / v_c)
        sg2 = math.tanh(v2 / v_c)
    else:
        sg1 = (1.0 if v1 > 0.0 else 0.0) - (1.0 if v1 < 0.0 else 0.0)
        sg2 = (1.0 if v2 > 0.0 else 0.0) - (1.0 if v2 < 0.0 else 0.0)
    ya01 = c2 * (2.0 * rdd1 + rdd2) - sn2 * (v2 * rd1 + (v1 + v2) * rd2)
    ya11 = c2 * rdd1 + sn2 * v1 * rd1
    ya12 = rdd1 + rdd2
    # Y_a^T s and its norm
    y0 = rdd1 * s_1
    y1 = ya01 * s_1 + ya11 * s_2
    y2 = rdd2 * s_1 + ya12 * s_2
    y3 = sn1 * s_1
    y4 = s12 * s_1 + s12 * s_2
    y5 = rd1 * s_1
    y6 = rd2 * s_2
    y7 = sg1 * s_1
    y8 = sg2 * s_2
    nrm = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2 + y3 * y3 + y4 * y4 + y5 * y5 + y6 * y6
                    + y7 * y7 + y8 * y8)
    # 1. filters: w <- e w + c0 Y_prev + c1 Y_new; tau_f zero-order hold
    n1_0, n1_1, n1_2, n1_3, n1_4 = v1, c2 * (2.0 * v1 + v2), v2, c2 * v1, v1 + v2
    n2_0, n2_1, n2_2, n2_3 = sn1, s12, v1, sg1
    n2_4, n2_5, n2_6, n2_7 = sn2 * v1 * (v1 + v2), s12, v2, sg2
    ef, c0f, c1f = scal[SC_EF], scal[SC_C0F], scal[SC_C1F]
    w1_0 = fs[0] * ef + c0f * fs[13] + c1f * n1_0
    w1_1 = fs[1] * ef + c0f * fs[14] + c1f * n1_1
    w1_2 = fs[2] * ef + c0f * fs[15] + c1f * n1_2
    w1_3 = fs[3] * ef + c0f * fs[16] + c1f * n1_3
    w1_4 = fs[4] * ef + c0f * fs[17] + c1f * n1_4
    w2_0 = fs[5] * ef + c0f * fs[18] + c1f * n2_0
    w2_1 = fs[6] * ef + c0f * fs[19] + c1f * n2_1
    w2_2 = fs[7] * ef + c0f * fs[20] + c1f * n2_2
    w2_3 = fs[8] * ef + c0f * fs[21] + c1f * n2_3
    w2_4 = fs[9] * ef + c0f * fs[22] + c1f * n2_4
    w2_5 = fs[10] * ef + c0f * fs[23] + c1f * n2_5
    w2_6 = fs[11] * ef + c0f * fs[24] + c1f * n2_6
    w2_7 = fs[12] * ef + c0f * fs[25] + c1f * n2_7
    one_e = 1.0 - ef
    tf1 = fs[26] * ef + one_e * tau_h[0]
    tf2 = fs[27] * ef + one_e * tau_h[1]
    fs[0], fs[1], fs[2], fs[3], fs[4] = w1_0, w1_1, w1_2, w1_3, w1_4
    fs[5], fs[6], fs[7], fs[8] = w2_0, w2_1, w2_2, w2_3
    fs[9], fs[10], fs[11], fs[12] = w2_4, w2_5, w2_6, w2_7
    fs[13], fs[14], fs[15], fs[16], fs[17] = n1_0, n1_1, n1_2, n1_3, n1_4
    fs[18], fs[19], fs[20], fs[21] = n2_0, n2_1, n2_2, n2_3
    fs[22], fs[23], fs[24], fs[25] = n2_4, n2_5, n2_6, n2_7
    fs[26], fs[27] = tf1, tf2
    # Y_f = lambda_f (Y_1 - w_1) + w_2: its 12 entries (FilteredRegressor.YF_FLAT)
    lf = scal[SC_LF]
    f00 = (n1_0 - w1_0) * lf
    f01 = (n1_1 - w1_1) * lf
    f02 = (n1_2 - w1_2) * lf
    f03, f04, f05, f07 = w2_0, w2_1, w2_2, w2_3
    f11 = (n1_3 - w1_3) * lf + w2_4
    f12 = (n1_4 - w1_4) * lf
    f14, f16, f18 = w2_5, w2_6, w2_7
    fs[28], fs[29], fs[30], fs[31], fs[32], fs[33] = f00, f01, f02, f03, f04, f05
    fs[34], fs[35], fs[36], fs[37], fs[38], fs[39] = f07, f11, f12, f14, f16, f18
    Y_f[0, 0], Y_f[0, 1], Y_f[0, 2], Y_f[0, 3], Y_f[0, 4] = f00, f01, f02, f03, f04
    Y_f[0, 5], Y_f[0, 7] = f05, f07
    Y_f[1, 1], Y_f[1, 2], Y_f[1, 4], Y_f[1, 6], Y_f[1, 8] = f11, f12, f14, f16, f18
    # Y_f^T tau_f
    b0 = f00 * tf1
    b1 = f01 * tf1 + f11 * tf2
    b2 = f02 * tf1 + f12 * tf2
    b3 = f03 * tf1
    b4 = f04 * tf1 + f14 * tf2
    b5 = f05 * tf1
    b6 = f16 * tf2
    b7 = f07 * tf1
    b8 = f18 * tf2
    # 2. Z <- e Z + (c0 YtY_prev + c1 YtY) (exact first-order hold), r likewise
    e, c0, c1 = scal[SC_E], scal[SC_C0], scal[SC_C1]
    k = 3 - int(xs[XS_SLOT])
    if k != 1 and k != 2:          # (no bounds checks in compiled code: refuse a bad slot)
        return BAD_STATE
    w_k = c1
    w_kp = c0
    for i in range(9):
        for j in range(9):
            S[k, i, j] = Y_f[0, i] * Y_f[0, j] + Y_f[1, i] * Y_f[1, j]
    for i in range(9):
        for j in range(9):
            if k == 1:
                t12 = S[1, i, j] * w_k + S[2, i, j] * w_kp
            else:
                t12 = S[1, i, j] * w_kp + S[2, i, j] * w_k
            S[0, i, j] = S[0, i, j] * e + t12
    xs[XS_SLOT] = k
    r0 = xs[0] * e + (c0 * xs[9] + c1 * b0)
    r1 = xs[1] * e + (c0 * xs[10] + c1 * b1)
    r2 = xs[2] * e + (c0 * xs[11] + c1 * b2)
    r3 = xs[3] * e + (c0 * xs[12] + c1 * b3)
    r4 = xs[4] * e + (c0 * xs[13] + c1 * b4)
    r5 = xs[5] * e + (c0 * xs[14] + c1 * b5)
    r6 = xs[6] * e + (c0 * xs[15] + c1 * b6)
    r7 = xs[7] * e + (c0 * xs[16] + c1 * b7)
    r8 = xs[8] * e + (c0 * xs[17] + c1 * b8)
    xs[0], xs[1], xs[2], xs[3], xs[4], xs[5], xs[6], xs[7], xs[8] = \
        r0, r1, r2, r3, r4, r5, r6, r7, r8
    xs[9], xs[10], xs[11], xs[12], xs[13], xs[14], xs[15], xs[16], xs[17] = \
        b0, b1, b2, b3, b4, b5, b6, b7, b8
    xs[XS_ELAPSED] += dt
    # robust gain (9) with P = Z + Y_f^T Y_f; lambda_min(P) by dsyevr (uplo L)
    for i in range(9):
        for j in range(9):
            p = S[0, i, j] + S[k, i, j]
            fw[FW_P + 9 * i + j] = p
            fw[FW_E + 9 * i + j] = p
    _dsyevr(pointer(chars, 0), pointer(chars, 1), pointer(chars, 2), pointer(iw, IW_N),
            pointer(fw, FW_E), pointer(iw, IW_LDA), pointer(fw, FW_VL), pointer(fw, FW_VU),
            pointer(iw, IW_IL), pointer(iw, IW_IU), pointer(fw, FW_ABSTOL), pointer(iw, IW_M),
            pointer(fw, FW_W), pointer(fw, FW_Z), pointer(iw, IW_LDZ), pointer(iw, IW_ISUPPZ),
            pointer(fw, FW_WORK), pointer(iw, IW_LWORK), pointer(iw, IW_IWORK),
            pointer(iw, IW_LIWORK), pointer(iw, IW_INFO))
    if iw[IW_INFO] != 0:
        return DSYEVR_FAILED
    lam_min = py_max(fw[FW_W], 0.0)
    rho = scal[SC_RHO1] * nrm / (scal[SC_EPS1] * (lam_min + scal[SC_EPS2])) + scal[SC_RHO2]
    gamma_min = gam[0]
    for i in range(1, 9):
        if gam[i] < gamma_min:
            gamma_min = gam[i]
    # 3. (Gamma + T rho P) theta_hat+ = Gamma theta_hat - T (Y_a^T s - rho b), b = r + Ytt
    c = dt * rho
    for i in range(81):
        fw[FW_A + i] = fw[FW_P + i] * c
    for i in range(9):
        fw[FW_A + 10 * i] = fw[FW_A + 10 * i] + gam[i]
    fw[FW_RHS + 0] = gam[0] * th[0] - dt * (y0 - rho * (r0 + b0))
    fw[FW_RHS + 1] = gam[1] * th[1] - dt * (y1 - rho * (r1 + b1))
    fw[FW_RHS + 2] = gam[2] * th[2] - dt * (y2 - rho * (r2 + b2))
    fw[FW_RHS + 3] = gam[3] * th[3] - dt * (y3 - rho * (r3 + b3))
    fw[FW_RHS + 4] = gam[4] * th[4] - dt * (y4 - rho * (r4 + b4))
    fw[FW_RHS + 5] = gam[5] * th[5] - dt * (y5 - rho * (r5 + b5))
    fw[FW_RHS + 6] = gam[6] * th[6] - dt * (y6 - rho * (r6 + b6))
    fw[FW_RHS + 7] = gam[7] * th[7] - dt * (y7 - rho * (r7 + b7))
    fw[FW_RHS + 8] = gam[8] * th[8] - dt * (y8 - rho * (r8 + b8))
    _dposv(pointer(chars, 3), pointer(iw, IW_N), pointer(iw, IW_NRHS), pointer(fw, FW_A),
           pointer(iw, IW_LDA), pointer(fw, FW_RHS), pointer(iw, IW_LDB), pointer(iw, IW_INFO))
    if iw[IW_INFO] != 0:
        return DPOSV_FAILED
    # 4. f_b (11)-(12): zero while theta_hat stays strictly inside (l, u)
    fast = xs[XS_INSIDE] != 0.0
    if fast:
        for i in range(9):
            x0 = th[i]
            new = x0 + (fw[FW_RHS + i] - x0)
            if not (bnd[1, i] < new < bnd[2, i]):
                fast = False
                break
    f_b_sq = 0.0
    if fast:
        for i in range(9):
            x0 = th[i]
            th[i] = x0 + (fw[FW_RHS + i] - x0)
    else:
        clips = 0
        inside = True
        for i in range(9):
            x0 = th[i]
            x1 = fw[FW_RHS + i]
            x = x0 + (x1 - x0)
            Lb, lb, ub, Ub = bnd[0, i], bnd[1, i], bnd[2, i], bnd[3, i]
            kappa, w_lo, w_hi = bnd[4, i], bnd[5, i], bnd[6, i]
            d = x1 - x0
            if d < 0.0:
                if x0 > ub:
                    x = x0 + d * (1.0 + kappa * py_min(py_max((x0 - ub) / w_hi, 0.0), 1.0))
                else:
                    x = outward_root(x0, d, kappa, lb, Lb)
            elif d > 0.0:
                if x0 < lb:
                    x = x0 + d * (1.0 + kappa * py_min(py_max((lb - x0) / w_lo, 0.0), 1.0))
                else:
                    x = outward_root(x0, d, kappa, ub, Ub)
            cl = x if (x >= Lb or x != x) else Lb
            cl = cl if (cl <= Ub or cl != cl) else Ub
            if cl != x:
                clips += 1
            fb = gam[i] * (cl - x0 - d) / dt
            f_b_sq += fb * fb
            th[i] = cl
            if lb < cl < ub:
                sig[9 + i] = 0.0
            else:
                inside = False
                lo = clip01((lb - cl) / w_lo)
                hi = clip01((cl - ub) / w_hi)
                sig[9 + i] = lo if (lo >= hi or lo != lo) else hi
        xs[XS_CLIPS] += clips
        xs[XS_INSIDE] = 1.0 if inside else 0.0
    # tau = Y_a theta_hat - K_p s  (3), over the non-zero entries of Y_a, left to right
    t0, t1, t2, t3, t4, t5, t6, t7, t8 = th[0], th[1], th[2], th[3], th[4], th[5], th[6], \
        th[7], th[8]
    tau[0] = (rdd1 * t0 + ya01 * t1 + rdd2 * t2 + sn1 * t3 + s12 * t4 + rd1 * t5
              + sg1 * t7) - scal[SC_KP1] * s_1
    tau[1] = (ya11 * t1 + ya12 * t2 + s12 * t4 + rd2 * t6 + sg2 * t8) - scal[SC_KP2] * s_2
    # signals
    e1 = (f00 * t0 + f01 * t1 + f02 * t2 + f03 * t3 + f04 * t4 + f05 * t5 + f07 * t7) - tf1
    e2 = (f11 * t1 + f12 * t2 + f14 * t4 + f16 * t6 + f18 * t8) - tf2
    h_sq = 0.0
    for i in range(9):
        acc = 0.0
        for j in range(9):
            acc += S[0, i, j] * th[j]
        h_i = acc - xs[i]
        h_sq += h_i * h_i
    sig[0], sig[1], sig[2], sig[3] = s_1, s_2, rho, lam_min
    sig[4] = math.hypot(e1, e2)
    sig[5] = math.sqrt(h_sq)
    sig[6] = math.sqrt(f_b_sq)
    sig[7] = gamma_min
    sig[8] = xs[XS_CLIPS]
    if xs[XS_INSIDE] != 0.0:
        if xs[XS_SIGMA_NONZERO] != 0.0:
            for i in range(9, 18):
                sig[i] = 0.0
            xs[XS_SIGMA_NONZERO] = 0.0
    else:
        xs[XS_SIGMA_NONZERO] = 1.0
    return OK
