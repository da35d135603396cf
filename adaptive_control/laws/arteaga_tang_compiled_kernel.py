"""One sampled step of the Arteaga-Tang law for any arm, as a kernel that numba compiles (dt > 0).

This is :meth:`adaptive_control.laws.arteaga_tang.ArteagaTang.update` after the regressors
(items 1-4 of that module's docstring, then the torque (3) and the signals) written as explicit
loops over preallocated arrays, generic in the number of joints ``n`` and of parameters ``p``,
so that numba compiles it to machine code (:mod:`adaptive_control.jit`). :func:`step` takes
the regressors ``Y_a``, ``Y_1``, ``Y_2`` and the sliding variable ``s`` computed by the caller
(the model's own code); :func:`step_model` computes them first, the regressors by the model's
compiled C functions (:mod:`adaptive_control.robots.compiled`) called at their addresses.

Every step is the canonical form's arithmetic, in the same order, with the LAPACK routines
of scipy the canonical form calls (``dsyevr`` for ``lambda_min(P)`` and the tracker's
fallback, ``dpotrs`` for the tracker's inverse iteration and the implicit step; BLAS
``dsyrk`` for ``Y_f^T Y_f``, the routine numpy's ``Y_f.T @ Y_f`` calls), with one exception:
the Cholesky factors (the tracker's shifted ``P`` and its certificate, and ``Gamma + T rho P``
of the implicit step, where the canonical form calls ``dpotrf`` and ``dposv``) are LAPACK's
unblocked ``dpotf2``, about 1.4 us faster each for p = 57 and the same test (a factor exists,
or ``info`` names the first leading minor that is not positive definite), rounded
differently. The other products the canonical form leaves to BLAS (``Y_a^T s``,
``Y_f^T tau_f``, ``Z theta_hat``, the norms) are plain left-to-right sums here, so the two
forms agree to round-off, not bit for bit (``test/test_laws_compiled.py``: 1e-9 at every
sample; ``theta_hat`` as closely as the canonical form agrees with itself under a one-ulp
change of ``q`` where the implicit step is ill-conditioned). ``lambda_min(P)`` is either
``dsyevr`` (``SC_TRACK = 0``, what the canonical form does for at most
:data:`~adaptive_control.laws.arteaga_tang.TRACK_MIN_P` parameters) or the
:class:`~adaptive_control.laws.arteaga_tang.LambdaMinTracker` algorithm (``SC_TRACK = 1``).

This module exists only compiled: importing it imports numba and registers the LAPACK symbols;
:func:`adaptive_control.laws.arteaga_tang_compiled.compiled_class` imports it only when
:func:`adaptive_control.jit.enabled`. There are no bounds checks in compiled code: the caller
(:class:`~adaptive_control.laws.arteaga_tang_compiled.ArteagaTangCompiledStep`) checks every
shape before the call.

Array layout (``n`` joints, ``p`` parameters):

- ``s``, ``tau_h`` (torque held over the last period), ``K_p``, ``tau_f``, ``tau`` (out): n;
- ``Y_a``, ``Y_1``, ``Y_2``: n x p, this sample's regressors;
- ``scal``: the ``SC_*`` entries (hold weights of the period, gains, tracker settings);
- ``gp`` (``N_GP`` x p): rows ``gamma(0) - gamma_d, gamma_d, a, L, l, u, U, kappa, l - L,
  U - u`` (the ``GP_*`` indices);
- ``th``: ``theta_hat`` (p), updated in place;
- ``S`` (3 x p x p): ``Z``, then two slots for ``Y_f^T Y_f`` (the newest in slot
  ``xs[XS_SLOT]``, the previous sample's in the other);
- ``R`` (3 x p): ``r``, then the same two slots for ``Y_f^T tau_f``;
- ``fil`` (5 x n x p): ``w_1``, ``w_2``, ``Y_1`` and ``Y_2`` of the previous sample, ``Y_f``;
- ``xs``: law and tracker scalars (``XS_*``): elapsed time, guard clips, slot, "the tracker
  has an eigenvector", its last value, its calls and fallbacks; ``v`` (p): its eigenvector;
- ``sig`` (out): the signals, ordered as ``ArteagaTang.signal_names``;
- ``chars``: ``N V I L U`` (LAPACK character arguments); ``iw``/``fw``: LAPACK integers, work
  arrays and buffers (``IW_*``, and ``fw`` offsets from :func:`float_layout`).
"""
from __future__ import annotations

import math

from ..jit import blas_symbol, call_address, lapack_symbol, njit, pointer
# the scalar helpers of the two-link kernel, compiled once for both kernels
from .arteaga_tang_kernel import clip01 as _clip01
from .arteaga_tang_kernel import outward_root
from .arteaga_tang_kernel import py_max as _py_max
from .arteaga_tang_kernel import py_min as _py_min

# scal
SC_DT, SC_EF, SC_C0F, SC_C1F, SC_LF = 0, 1, 2, 3, 4          # filters: e, lf w0, lf w1, lf
SC_E, SC_C0, SC_C1, SC_L2, SC_W0, SC_W1 = 5, 6, 7, 8, 9, 10  # Z: e, l2 w0, l2 w1; r: l2, w0, w1
SC_RHO1, SC_EPS1, SC_EPS2, SC_RHO2 = 11, 12, 13, 14
SC_TRACK, SC_ATOL, SC_RTOL, SC_MARGIN, SC_ITER = 15, 16, 17, 18, 19
N_SCAL = 20
# gp rows
GP_GD0, GP_GD, GP_A, GP_L, GP_LO, GP_UP, GP_U, GP_KAPPA, GP_WLO, GP_WHI = range(10)
N_GP = 10
# xs
XS_ELAPSED, XS_CLIPS, XS_SLOT, XS_HAS_V, XS_VALUE, XS_CALLS, XS_FALLBACKS = range(7)
N_XS = 7
# fil slices
F_W1, F_W2, F_Y1, F_Y2, F_YF = range(5)
# chars
CH_N, CH_V, CH_I, CH_L, CH_U = range(5)
# iw: n (= p), lda, il, iu, m, ldz, lwork, liwork, info, nrhs, ldb, k (= n, dsyrk's inner
# dimension) | isuppz (2) | iwork
IW_N, IW_LDA, IW_IL, IW_IU, IW_M, IW_LDZ, IW_LWORK, IW_LIWORK, IW_INFO, IW_NRHS, IW_LDB, IW_K = \
    range(12)
IW_ISUPPZ = 12
IW_IWORK = 14
# fw scalars: dsyevr's vl, vu, abstol; dsyrk's alpha (1) and beta (0)
FW_VL, FW_VU, FW_ABSTOL, FW_ONE, FW_ZERO = 0, 1, 2, 3, 4
N_FW_SCALARS = 5

#: return codes of :func:`step`
OK, DSYEVR_FAILED, DPOSV_FAILED, BAD_STATE = 0, 1, 2, 3


def float_layout(p: int, lwork: int) -> tuple[int, ...]:
    """Offsets in ``fw`` of ``(w, z, rhs, y, yas, gam, nom, P, E, work)`` and its length.

    ``w``: dsyevr's eigenvalue; ``z``: its eigenvector (p); ``rhs``: right-hand side and
    solution of step 3; ``y``, ``nom``: the tracker's iterate and unit vector; ``yas``:
    ``Y_a^T s``; ``gam``: ``gamma(t)``; ``P``, ``E`` (p x p): ``E`` the copy LAPACK overwrites
    for ``lambda_min(P)``, then step 3's ``Gamma + T rho P`` (one p x p less to keep in cache).
    """
    sizes = (1, p, p, p, p, p, p, p * p, p * p, lwork)
    out, start = [], N_FW_SCALARS
    for size in sizes:
        out.append(start)
        start += size
    return tuple(out) + (start,)


def int_length(liwork: int) -> int:
    """Length of ``iw`` for dsyevr's integer workspace ``liwork``."""
    return IW_IWORK + liwork


#: LAPACK routines of scipy (the ones ``scipy.linalg.lapack`` wraps), as named external symbols
#: (so that the compiled kernel can be cached on disk)
_dsyevr = lapack_symbol('dsyevr', 21)
# the unblocked Cholesky factorisation: for p ~ 60 faster than the blocked dpotrf (one
# triangle, no GEMM kernels to set up), the same guarantee (a factor exists or the leading
# minor ``info`` is not positive definite)
_dpotf2 = lapack_symbol('dpotf2', 5)
_dpotrs = lapack_symbol('dpotrs', 8)
_dsyrk = blas_symbol('dsyrk', 10)


@njit
def _dsyevr_smallest(jobz, p, fw, o_e, o_w, o_z, o_work, chars, iw):
    """``dsyevr`` for the smallest eigenvalue of the p x p matrix at ``fw[o_e:]`` (destroyed).

    Its arguments are those of :func:`adaptive_control.laws.arteaga_tang._dsyevr_smallest`:
    range ``I`` with ``il = iu = 1``, lower triangle, ``abstol = 0``. Returns LAPACK's info.
    """
    _dsyevr(pointer(chars, jobz), pointer(chars, CH_I), pointer(chars, CH_L),
            pointer(iw, IW_N), pointer(fw, o_e), pointer(iw, IW_LDA), pointer(fw, FW_VL),
            pointer(fw, FW_VU), pointer(iw, IW_IL), pointer(iw, IW_IU),
            pointer(fw, FW_ABSTOL), pointer(iw, IW_M), pointer(fw, o_w), pointer(fw, o_z),
            pointer(iw, IW_LDZ), pointer(iw, IW_ISUPPZ), pointer(fw, o_work),
            pointer(iw, IW_LWORK), pointer(iw, IW_IWORK), pointer(iw, IW_LIWORK),
            pointer(iw, IW_INFO))
    return iw[IW_INFO]


@njit
def _shifted_factor(p, fw, o_p, o_e, shift, chars, iw):
    """Cholesky factor (lower) of ``P - shift I`` into ``fw[o_e:]``; True if P - shift I > 0.

    :meth:`LambdaMinTracker._factor <adaptive_control.laws.arteaga_tang.LambdaMinTracker>`.
    """
    p_v = fw[o_p:o_p + p * p]      # (views: loops over them compile to vector code)
    e_v = fw[o_e:o_e + p * p]
    for i in range(p * p):
        e_v[i] = p_v[i]
    for i in range(p):
        e_v[(p + 1) * i] -= shift
    _dpotf2(pointer(chars, CH_L), pointer(iw, IW_N), pointer(fw, o_e), pointer(iw, IW_LDA),
            pointer(iw, IW_INFO))
    return iw[IW_INFO] == 0


@njit
def _tracked_lambda_min(p, scal, xs, v, fw, lay, chars, iw):
    """:class:`~adaptive_control.laws.arteaga_tang.LambdaMinTracker` ``(P)``, P at ``fw[o_p:]``.

    Returns ``(lambda_min, info)``; ``info`` is dsyevr's when the fallback failed, else 0.
    """
    o_w, o_z, o_y, o_nom = lay[0], lay[1], lay[3], lay[6]
    o_p, o_e, o_work = lay[7], lay[8], lay[9]
    w_v, z_v, y_v, nom_v = fw[o_w:o_w + 1], fw[o_z:o_z + p], fw[o_y:o_y + p], fw[o_nom:o_nom + p]
    p_v, e_v = fw[o_p:o_p + p * p], fw[o_e:o_e + p * p]
    p_m = p_v.reshape((p, p))
    xs[XS_CALLS] += 1.0
    if xs[XS_HAS_V] != 0.0:
        # tol = atol + rtol max(1, max_i P_ii) (numpy's max propagates a NaN, Python's ignores)
        dmax = p_v[0]
        for i in range(1, p):
            d = p_v[(p + 1) * i]
            if d > dmax or d != d:
                dmax = d
                if d != d:
                    break
        tol = scal[SC_ATOL] + scal[SC_RTOL] * (dmax if dmax > 1.0 else 1.0)
        lam = xs[XS_VALUE]
        if _shifted_factor(p, fw, o_p, o_e, lam - scal[SC_MARGIN] * abs(lam) - tol, chars, iw):
            for i in range(p):
                nom_v[i] = v[i]
            for _ in range(int(scal[SC_ITER])):
                for i in range(p):
                    y_v[i] = nom_v[i]
                _dpotrs(pointer(chars, CH_L), pointer(iw, IW_N), pointer(iw, IW_NRHS),
                        pointer(fw, o_e), pointer(iw, IW_LDA), pointer(fw, o_y),
                        pointer(iw, IW_LDB), pointer(iw, IW_INFO))
                sq = 0.0
                for i in range(p):
                    sq += y_v[i] * y_v[i]
                norm = math.sqrt(sq)
                if not (norm > 0.0 and math.isfinite(norm)):
                    break
                for i in range(p):
                    nom_v[i] = y_v[i] / norm
            # mu = v^T (P v); P v by columns (P is symmetric: contiguous inner loops)
            for i in range(p):
                y_v[i] = 0.0
            for j in range(p):
                vj = nom_v[j]
                for i in range(p):
                    y_v[i] += p_m[j, i] * vj
            mu = 0.0
            for i in range(p):
                mu += nom_v[i] * y_v[i]
            if math.isfinite(mu) and _shifted_factor(p, fw, o_p, o_e, mu - tol, chars, iw):
                for i in range(p):
                    v[i] = nom_v[i]
                xs[XS_VALUE] = mu
                return mu, 0
    xs[XS_FALLBACKS] += 1.0
    for i in range(p * p):
        e_v[i] = p_v[i]
    info = _dsyevr_smallest(CH_V, p, fw, o_e, o_w, o_z, o_work, chars, iw)
    if info != 0:
        return 0.0, info
    xs[XS_VALUE] = w_v[0]
    for i in range(p):
        v[i] = z_v[i]
    xs[XS_HAS_V] = 1.0
    return w_v[0], 0


@njit
def step(s, Y_a, Y_1, Y_2, tau_h, K_p, scal, gp, th, S, R, fil, tau_f, xs, v, tau, sig,
         chars, iw, fw, lay):
    """Advance the law over ``scal[SC_DT] > 0`` and write ``tau`` and ``sig``; return a code.

    ``lay`` holds the offsets of :func:`float_layout`. On a non-zero code (LAPACK failed:
    ``iw[IW_INFO]`` has its info) the states are those the canonical form leaves when it
    raises at the same point.
    """
    n, p = Y_a.shape
    dt = scal[SC_DT]
    o_rhs, o_yas, o_gam = lay[2], lay[4], lay[5]
    o_p, o_e = lay[7], lay[8]
    o_a = o_e                      # Gamma + T rho P: in E, free once lambda_min(P) is known
    o_w, o_z, o_work = lay[0], lay[1], lay[9]
    # views of the work array (loops over them compile to vector code; LAPACK gets pointers)
    rhs_v, yas_v, gam_v = fw[o_rhs:o_rhs + p], fw[o_yas:o_yas + p], fw[o_gam:o_gam + p]
    p_v, e_v, a_v = fw[o_p:o_p + p * p], fw[o_e:o_e + p * p], fw[o_a:o_a + p * p]
    w_v, y_v = fw[o_w:o_w + 1], fw[lay[3]:lay[3] + p]
    p_m = p_v.reshape((p, p))
    k = 3 - int(xs[XS_SLOT])       # slot of the new Y_f^T Y_f, Y_f^T tau_f (the other: previous)
    if k != 1 and k != 2:
        return BAD_STATE
    kp = 3 - k
    # Y_a^T s and its norm
    sq = 0.0
    for i in range(p):
        acc = 0.0
        for j in range(n):
            acc += Y_a[j, i] * s[j]
        yas_v[i] = acc
        sq += acc * acc
    nrm = math.sqrt(sq)
    # 1. filters: w <- e w + (lf w0) Y_prev + (lf w1) Y (first-order hold), tau_f zero-order
    # hold, Y_f = lf (Y_1 - w_1) + w_2
    ef, c0f, c1f, lf = scal[SC_EF], scal[SC_C0F], scal[SC_C1F], scal[SC_LF]
    for j in range(n):
        for i in range(p):
            y1 = Y_1[j, i]
            y2 = Y_2[j, i]
            w1 = ef * fil[F_W1, j, i] + c0f * fil[F_Y1, j, i] + c1f * y1
            w2 = ef * fil[F_W2, j, i] + c0f * fil[F_Y2, j, i] + c1f * y2
            fil[F_W1, j, i] = w1
            fil[F_W2, j, i] = w2
            fil[F_Y1, j, i] = y1
            fil[F_Y2, j, i] = y2
            fil[F_YF, j, i] = lf * (y1 - w1) + w2
        tau_f[j] = ef * tau_f[j] + (1.0 - ef) * tau_h[j]
    # Y_f^T Y_f into slot k: BLAS dsyrk, as numpy's Y_f.T @ Y_f (the row-major n x p Y_f is
    # the column-major p x n Y_f^T: C = X X^T, its column-major lower triangle = the row-major
    # upper one), then mirrored (exactly symmetric); Y_f^T tau_f into R[k]
    o_s = k * p * p
    _dsyrk(pointer(chars, CH_L), pointer(chars, CH_N), pointer(iw, IW_N), pointer(iw, IW_K),
           pointer(fw, FW_ONE), pointer(fil, F_YF * n * p), pointer(iw, IW_LDA),
           pointer(fw, FW_ZERO), pointer(S, o_s), pointer(iw, IW_LDA))
    for i in range(p):
        for j in range(i + 1, p):
            S[k, j, i] = S[k, i, j]
    for i in range(p):
        R[k, i] = fil[F_YF, 0, i] * tau_f[0]
    for m in range(1, n):
        for i in range(p):
            R[k, i] += fil[F_YF, m, i] * tau_f[m]
    # 2. Z <- e Z + (l2 w0) YtY_prev + (l2 w1) YtY; r <- e r + l2 (w0 Ytt_prev + w1 Ytt)
    e, c0, c1 = scal[SC_E], scal[SC_C0], scal[SC_C1]
    l2, w0, w1 = scal[SC_L2], scal[SC_W0], scal[SC_W1]
    for i in range(p):
        for j in range(p):
            z = S[0, i, j] * e + c0 * S[kp, i, j] + c1 * S[k, i, j]
            S[0, i, j] = z
            p_m[i, j] = z + S[k, i, j]          # P = Z + Y_f^T Y_f
        R[0, i] = e * R[0, i] + l2 * (w0 * R[kp, i] + w1 * R[k, i])
    xs[XS_SLOT] = k
    xs[XS_ELAPSED] += dt
    # robust gain (9)
    if scal[SC_TRACK] != 0.0:
        lam_min, info = _tracked_lambda_min(p, scal, xs, v, fw, lay, chars, iw)
        if info != 0:
            return DSYEVR_FAILED
    else:
        for i in range(p * p):
            e_v[i] = p_v[i]
        if _dsyevr_smallest(CH_N, p, fw, o_e, o_w, o_z, o_work, chars, iw) != 0:
            return DSYEVR_FAILED
        lam_min = w_v[0]
    lam_min = 0.0 if 0.0 > lam_min else lam_min
    rho = scal[SC_RHO1] * nrm / (scal[SC_EPS1] * (lam_min + scal[SC_EPS2])) + scal[SC_RHO2]
    # gamma(t) of (10)
    t = xs[XS_ELAPSED]
    gamma_min = 0.0
    for i in range(p):
        a_i = gp[GP_A, i]
        # a = 0 (a constant gain, the shipped default): exp(-0 t) = 1 exactly, so no exp
        g = (gp[GP_GD0, i] * math.exp(-a_i * t) if a_i != 0.0 else gp[GP_GD0, i]) \
            + gp[GP_GD, i]
        gam_v[i] = g
        if i == 0 or g < gamma_min:
            gamma_min = g
    # 3. (Gamma + T rho P) theta_hat+ = Gamma theta_hat - T (Y_a^T s - rho b), b = r + Ytt
    c = dt * rho
    for i in range(p * p):
        a_v[i] = c * p_v[i]
    for i in range(p):
        a_v[(p + 1) * i] += gam_v[i]
        rhs_v[i] = gam_v[i] * th[i] - dt * (yas_v[i] - rho * (R[0, i] + R[k, i]))
    # dposv: the factor (dpotf2, see above), then the two triangular solves
    _dpotf2(pointer(chars, CH_U), pointer(iw, IW_N), pointer(fw, o_a), pointer(iw, IW_LDA),
            pointer(iw, IW_INFO))
    if iw[IW_INFO] != 0:
        return DPOSV_FAILED
    _dpotrs(pointer(chars, CH_U), pointer(iw, IW_N), pointer(iw, IW_NRHS), pointer(fw, o_a),
            pointer(iw, IW_LDA), pointer(fw, o_rhs), pointer(iw, IW_LDB), pointer(iw, IW_INFO))
    if iw[IW_INFO] != 0:
        return DPOSV_FAILED
    # 4. the bounding term f_b (11)-(12), per component (bounded_step), and sigma (12)
    clips = 0
    f_b_sq = 0.0
    n_sig = n + 7
    for i in range(p):
        x0 = th[i]
        d = rhs_v[i] - x0
        out = x0 + d
        Lb, lb, ub, Ub = gp[GP_L, i], gp[GP_LO, i], gp[GP_UP, i], gp[GP_U, i]
        kappa = gp[GP_KAPPA, i]
        x = out
        if not (lb < x0 < ub and lb <= out <= ub):
            if d < 0.0:
                if x0 > ub:        # from the upper ramp, towards the interior
                    ramp = _py_min(_py_max((x0 - ub) / gp[GP_WHI, i], 0.0), 1.0)
                    x = x0 + d * (1.0 + kappa * ramp)
                else:
                    x = outward_root(x0, d, kappa, lb, Lb)
            elif d > 0.0:
                if x0 < lb:        # from the lower ramp, towards the interior
                    ramp = _py_min(_py_max((lb - x0) / gp[GP_WLO, i], 0.0), 1.0)
                    x = x0 + d * (1.0 + kappa * ramp)
                else:
                    x = outward_root(x0, d, kappa, ub, Ub)
        # guard: np.clip(x, L, U)
        cl = x if (x >= Lb or x != x) else Lb
        cl = cl if (cl <= Ub or cl != cl) else Ub
        if cl != x:
            clips += 1
        fb = gam_v[i] * (cl - out) / dt
        f_b_sq += fb * fb
        th[i] = cl
        lo = _clip01((lb - cl) / gp[GP_WLO, i])
        hi = _clip01((cl - ub) / gp[GP_WHI, i])
        sig[n_sig + i] = lo if (lo != lo or lo >= hi) else hi
        if hi != hi:
            sig[n_sig + i] = hi
    xs[XS_CLIPS] += clips
    # control (3): tau = Y_a theta_hat - K_p s; eps = Y_f theta_hat - tau_f; h = Z theta_hat - r
    eps_sq = 0.0
    for j in range(n):
        acc = 0.0
        acc_f = 0.0
        for i in range(p):
            acc += Y_a[j, i] * th[i]
            acc_f += fil[F_YF, j, i] * th[i]
        tau[j] = acc - K_p[j] * s[j]
        eps = acc_f - tau_f[j]
        eps_sq += eps * eps
        sig[j] = s[j]
    # h = Z theta_hat - r, Z theta_hat by columns (Z is symmetric)
    for i in range(p):
        y_v[i] = 0.0
    for j in range(p):
        tj = th[j]
        for i in range(p):
            y_v[i] += S[0, j, i] * tj
    h_sq = 0.0
    for i in range(p):
        h = y_v[i] - R[0, i]
        h_sq += h * h
    sig[n] = rho
    sig[n + 1] = lam_min
    sig[n + 2] = math.sqrt(eps_sq)
    sig[n + 3] = math.sqrt(h_sq)
    sig[n + 4] = math.sqrt(f_b_sq)
    sig[n + 5] = gamma_min
    sig[n + 6] = xs[XS_CLIPS]
    return OK


@njit
def step_model(q, q_dot, q_d, q_d_dot, q_d_ddot, tau_h, lam, fn, u, Y, K_p, scal, gp, th, S, R,
               fil, tau_f, xs, v, tau, sig, chars, iw, fw, lay):
    """:func:`step` from the measurement: sliding variable and regressors computed here.

    ``q_r_dot``, ``q_r_ddot`` and ``s`` as :func:`adaptive_control.laws.base.sliding_variable`
    computes them (the same operations: bit for bit) into ``u`` (3 x n), ``lam`` the diagonal
    of ``Lambda``; then ``Y_a``, ``Y_1``, ``Y_2`` into ``Y`` (3 x n x p) by the C functions at
    the addresses ``fn`` (int64: :attr:`~adaptive_control.robots.compiled.CompiledRegressors.
    addresses` of ``Y_a``, ``Y_1``, ``Y_2``, the model's own regressors); then :func:`step`
    on them. Returns :func:`step`'s code.
    """
    n = q.shape[0]
    p = Y.shape[2]
    for j in range(n):
        q_r_dot = q_d_dot[j] - lam[j] * (q[j] - q_d[j])
        u[0, j] = q_r_dot
        u[1, j] = q_d_ddot[j] - lam[j] * (q_dot[j] - q_d_dot[j])
        u[2, j] = q_dot[j] - q_r_dot
    call_address(fn[0], (pointer(q, 0), pointer(q_dot, 0), pointer(u, 0), pointer(u, n),
                         pointer(Y, 0)))
    call_address(fn[1], (pointer(q, 0), pointer(q_dot, 0), pointer(Y, n * p)))
    call_address(fn[2], (pointer(q, 0), pointer(q_dot, 0), pointer(Y, 2 * n * p)))
    return step(u[2], Y[0], Y[1], Y[2], tau_h, K_p, scal, gp, th, S, R, fil, tau_f, xs, v, tau,
                sig, chars, iw, fw, lay)
