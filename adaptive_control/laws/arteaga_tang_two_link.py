"""The Arteaga-Tang law on the two-link arm: unrolled scalar code and a compiled kernel.

The same law and discretisation as the canonical matrix form,
:class:`adaptive_control.laws.arteaga_tang.ArteagaTang` (its module docstring has the
equations (3), (6)-(12) and the scheme); this is an optimisation for the Reyes-Kelly arm
(n = 2, p = 9), tested against the canonical form (``test/test_laws_generic.py``), and picked
by :func:`adaptive_control.laws.law_class` for that model.

Implementation (speed)
----------------------
:meth:`ArteagaTangTwoLink.update` runs at 1 kHz, so it is written for CPython: the 2-joint and
2 x 9 parts (sliding variable, ``Y_a`` and ``Y_f`` with only their 12 structurally non-zero
entries, ``Y_a^T s``, ``Y_f^T tau_f``, ``r``, the right-hand side of step 3) are scalar
Python; the 9 x 9 parts (``Y_f^T Y_f``, ``Z``, ``P``, ``Gamma + T rho P``) are numpy calls
into preallocated buffers; ``lambda_min(P)`` and the Cholesky solve are direct LAPACK calls
(``dsyevr`` with ``il = iu = 1``, ``dposv``: the routines behind ``scipy.linalg.eigvalsh(...,
subset_by_index=[0, 0])`` and ``cho_factor``/``cho_solve``, without their Python wrappers).
The per-component ``f_b`` step (item 4) only runs while some estimate is in a ramp or about
to leave ``(l, u)``: strictly inside, ``sigma = 0`` and ``f_b = 0`` exactly. No BLAS kernel
decides a rounding: ``Y_f^T Y_f`` is the sum of the rows' outer products (elementwise ufuncs)
and ``Y_a theta_hat`` a left-to-right scalar sum over the non-zero entries of ``Y_a``, so the
results do not depend on the CPU's BLAS dispatch, and :class:`ArteagaTangCompiled` (the same
step compiled by numba, :mod:`~adaptive_control.laws.arteaga_tang_kernel`, about 17 us
against 60 us) reproduces ``tau``, ``theta_hat`` and every state bit for bit. The signal norms
(``eps_norm``, ``h_norm``) use ``math.hypot``/``math.dist`` (equal to ``np.linalg.norm`` to
round-off), and ``f_b_norm`` is exactly 0 while ``f_b`` is.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import LinAlgError

from .. import jit
from ..robots.closed_form import N_JOINTS, N_PARAMS, FilteredRegressor, hold_weights
from ..robots.reyes_kelly import ReyesKelly
from ..trajectory import Reference
from .arteaga_tang import (ArteagaTang, ArteagaTangGains, _evr_work, _outward_root, lambda_min,
                           sigma, solve_spd)
from .base import AdaptiveLaw, CommonGains


class ArteagaTangTwoLink(ArteagaTang):
    """:class:`~adaptive_control.laws.arteaga_tang.ArteagaTang` on the two-link arm, unrolled.

    Same signals, parameters and continuous-time form (inherited); :meth:`update` is scalar
    code over the structurally non-zero entries of the 2 x 9 regressors.
    """

    _filter_class = FilteredRegressor

    def __init__(self, common: CommonGains, gains: ArteagaTangGains, model):
        if not isinstance(model, ReyesKelly):
            raise ValueError(f'{type(self).__name__} is the two-link arm\'s fast path, not for '
                             f'{model!r}')
        self.gains = gains
        self.filt = self._filter_class(gains.lambda_f, model.v_c)
        # Z and the last two Y_f^T Y_f in one stack, so that the first-order-hold step of Z
        # is three numpy calls: _S = [Z, YtY_a, YtY_b], the newest YtY in slot _slot
        self._S = np.zeros((3, N_PARAMS, N_PARAMS))
        self._S_views = (self._S[0], self._S[1], self._S[2])
        self._S_tmp = np.zeros((3, N_PARAMS, N_PARAMS))
        self._S_tmp_views = (self._S_tmp[0], self._S_tmp[1], self._S_tmp[2])
        self.Z = self._S_views[0]
        self._slot = 1
        self._YtY = self._S_views[1]
        self._r = [0.0] * N_PARAMS
        self._Ytt = [0.0] * N_PARAMS
        self._outer_tmp = np.zeros((N_PARAMS, N_PARAMS))
        # work buffers of the 9 x 9 part of :meth:`update`
        self._P = np.zeros((N_PARAMS, N_PARAMS))
        self._A = np.zeros((N_PARAMS, N_PARAMS))
        self._A_diag = self._A.reshape(-1)[::N_PARAMS + 1]
        self._c0d = np.zeros(())
        self._elapsed = 0.0
        self._clips = 0
        self._cached = (None, None)
        self._sigma_nonzero = True
        self._bounds = ([],) * 5
        AdaptiveLaw.__init__(self, common, model)
        self._cache_gains()

    # --- parameters ------------------------------------------------------------------------
    def configure(self, p: dict) -> None:
        common = CommonGains.from_params(p, self.model)
        gains = ArteagaTangGains.from_params(p, common)
        if gains.lambda_f != self.gains.lambda_f:
            self.filt.lambda_f = gains.lambda_f
        self.common, self.gains = common, gains
        self._cache_gains()

    def _cache_gains(self) -> None:
        """Per-gain constants of :meth:`update` as Python floats (refreshed on a gain change)."""
        g, c = self.gains, self.common
        self._Lambda = tuple(c.Lambda.tolist())
        self._K_p = tuple(c.K_p.tolist())
        self._bounds = (g.L.tolist(), g.l.tolist(), g.u.tolist(), g.U.tolist(),
                        g.kappa.tolist())
        # per component: (L, l, u, U, kappa, l - L, U - u)
        self._components = tuple(zip(*self._bounds, (g.l - g.L).tolist(),
                                     (g.U - g.u).tolist()))
        # gamma(t) of (10) is constant when every a_i = 0 (exp(-0 t) = 1 exactly)
        if np.any(g.a != 0.0):
            self._gamma_const = None
        else:
            gamma = self.gamma(0.0)
            self._gamma_const = (gamma, gamma.tolist(), float(gamma.min()))
        self._inside = self._strictly_inside(self._theta_hat)
        self._hw_lam = (None,)        # (dt, e, c0, c1, coefficients) of the Z and r steps
        self._cached = (g, c)

    # --- discrete time -------------------------------------------------------------------
    def _reset_states(self, q, q_dot) -> None:
        self.filt.reset(q, q_dot)
        self._S.fill(0.0)              # Z(0) = 0; Y_f(0) = 0, so Y_f^T Y_f = 0
        self._slot = 1
        self._YtY = self._S_views[1]
        self._r = [0.0] * N_PARAMS
        self._Ytt = self._Yf_T(self.filt.yf, *self.filt.tau_f_pair)    # tau_f(0) = 0
        self._elapsed = 0.0
        self._clips = 0
        self._inside = self._strictly_inside(self._theta_hat)
        self._sigma_nonzero = True

    def _strictly_inside(self, theta_hat) -> bool:
        """All ``l_i < theta_hat_i < u_i`` (then ``sigma = 0`` and ``f_b = 0``)."""
        return all([lo < x < hi for x, lo, hi in zip(np.asarray(theta_hat, dtype=float).tolist(),
                                                     self._bounds[1], self._bounds[2])])

    @staticmethod
    def _Yf_T(yf, x1: float, x2: float) -> list:  # noqa: N802 (the paper's Y_f)
        """``Y_f^T x`` for the 12 non-zero entries ``yf`` of ``Y_f`` (as in ``Y_f.T @ x``)."""
        f00, f01, f02, f03, f04, f05, f07, f11, f12, f14, f16, f18 = yf
        return [f00 * x1, f01 * x1 + f11 * x2, f02 * x1 + f12 * x2, f03 * x1,
                f04 * x1 + f14 * x2, f05 * x1, f16 * x2, f07 * x1, f18 * x2]

    def update(self, t, q, q_dot, ref: Reference, dt, tau_applied=None) -> np.ndarray:
        # Scalar code for the 2-joint and 2 x 9 parts (only the structurally non-zero entries
        # of Y_a and Y_f), numpy and LAPACK (dsyevr, dposv, called directly) for the 9 x 9
        # parts. Every operation that feeds tau or theta_hat is the floating-point operation
        # of the matrix form (same numpy call on the same array where a BLAS kernel decides
        # the rounding), so the results are bit-for-bit those of the matrix form.
        g = self.gains
        if self._cached[0] is not g or self._cached[1] is not self.common:
            self._cache_gains()
        try:                           # float arrays (the usual case): .tolist() is cheapest
            q1, q2 = q.tolist()
            v1, v2 = q_dot.tolist()
            qd1, qd2 = ref.q_d.tolist()
            vd1, vd2 = ref.q_d_dot.tolist()
            ad1, ad2 = ref.q_d_ddot.tolist()
        except AttributeError:         # sequences
            q1, q2 = _pair(q)
            v1, v2 = _pair(q_dot)
            qd1, qd2 = _pair(ref.q_d)
            vd1, vd2 = _pair(ref.q_d_dot)
            ad1, ad2 = _pair(ref.q_d_ddot)
        # sliding variable (base.sliding_variable): q_r_dot = q_d_dot - Lambda q_tilde
        lam1, lam2 = self._Lambda
        rd1 = vd1 - lam1 * (q1 - qd1)
        rd2 = vd2 - lam2 * (q2 - qd2)
        rdd1 = ad1 - lam1 * (v1 - vd1)
        rdd2 = ad2 - lam2 * (v2 - vd2)
        s_1 = v1 - rd1
        s_2 = v2 - rd2
        # control regressor Y_a (model.Y): its 12 non-zero entries
        c2 = math.cos(q2)
        sn2 = math.sin(q2)
        sn1 = math.sin(q1)
        s12 = math.sin(q1 + q2)
        v_c = self.v_c
        if v_c > 0.0:
            sg1 = math.tanh(v1 / v_c)
            sg2 = math.tanh(v2 / v_c)
        else:
            sg1 = float(v1 > 0.0) - float(v1 < 0.0)
            sg2 = float(v2 > 0.0) - float(v2 < 0.0)
        ya01 = c2 * (2.0 * rdd1 + rdd2) - sn2 * (v2 * rd1 + (v1 + v2) * rd2)
        ya11 = c2 * rdd1 + sn2 * v1 * rd1
        ya12 = rdd1 + rdd2
        # Y_a^T s and its norm
        Yas = (rdd1 * s_1, ya01 * s_1 + ya11 * s_2, rdd2 * s_1 + ya12 * s_2, sn1 * s_1,
               s12 * s_1 + s12 * s_2, rd1 * s_1, rd2 * s_2, sg1 * s_1, sg2 * s_2)
        y0, y1, y2, y3, y4, y5, y6, y7, y8 = Yas
        nrm = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2 + y3 * y3 + y4 * y4 + y5 * y5 + y6 * y6
                        + y7 * y7 + y8 * y8)
        filt = self.filt
        if dt > 0.0:
            # 1. filters (model.FilteredRegressor) at the new sample, with the held torque;
            # the entries of Y_1 and Y_2 as in model._y12_entries, from the trig values above
            held = self._tau if tau_applied is None else tau_applied
            try:
                tau1, tau2 = held.tolist()
            except AttributeError:
                tau1, tau2 = _pair(held)
            Y_f = filt.advance(dt, [v1, c2 * (2.0 * v1 + v2), v2, c2 * v1, v1 + v2],
                               [sn1, s12, v1, sg1, sn2 * v1 * (v1 + v2), s12, v2, sg2],
                               tau1, tau2)
            tf1, tf2 = filt.tau_f_pair
            f00, f01, f02, f03, f04, f05, f07, f11, f12, f14, f16, f18 = filt.yf
            Ytt = (f00 * tf1, f01 * tf1 + f11 * tf2, f02 * tf1 + f12 * tf2, f03 * tf1,
                   f04 * tf1 + f14 * tf2, f05 * tf1, f16 * tf2, f07 * tf1, f18 * tf2)
            # 2. Z <- e Z + (c0 YtY_prev + c1 YtY) and r likewise (exact first-order hold);
            # YtY goes into the slot of YtY_prev's predecessor
            key = self._hw_lam
            if key[0] != dt:
                e, w0, w1 = hold_weights(g.lam, dt)
                c0 = g.lambda2 * w0
                c1 = g.lambda2 * w1
                # full-size coefficient stacks (a contiguous multiply is faster than a
                # broadcast one): slot k holds the new YtY, the other slot YtY_prev
                shape = (3, N_PARAMS, N_PARAMS)
                coef = (None,
                        np.broadcast_to(np.array([e, c1, c0]).reshape(3, 1, 1), shape).copy(),
                        np.broadcast_to(np.array([e, c0, c1]).reshape(3, 1, 1), shape).copy())
                key = self._hw_lam = (dt, e, c0, c1, coef)
            _, e, c0, c1, coef = key
            k = 3 - self._slot
            S = self._S_views
            # Y_f^T Y_f as the sum of the two rows' outer products (elementwise IEEE
            # arithmetic, exactly symmetric; not a BLAS kernel, whose rounding varies by CPU)
            YtY = _outer(Y_f[0], Y_f[0], out=S[k])
            _add(YtY, _outer(Y_f[1], Y_f[1], out=self._outer_tmp), out=YtY)
            T = self._S_tmp_views
            _multiply(self._S, coef[k], out=self._S_tmp)    # e Z, c0 YtY_prev, c1 YtY
            _add(T[1], T[2], out=T[1])
            _add(T[0], T[1], out=S[0])
            self._slot = k
            r0, r1, r2, r3, r4, r5, r6, r7, r8 = self._r
            p0, p1, p2, p3, p4, p5, p6, p7, p8 = self._Ytt
            b0, b1, b2, b3, b4, b5, b6, b7, b8 = Ytt
            self._r = r = [r0 * e + (c0 * p0 + c1 * b0), r1 * e + (c0 * p1 + c1 * b1),
                           r2 * e + (c0 * p2 + c1 * b2), r3 * e + (c0 * p3 + c1 * b3),
                           r4 * e + (c0 * p4 + c1 * b4), r5 * e + (c0 * p5 + c1 * b5),
                           r6 * e + (c0 * p6 + c1 * b6), r7 * e + (c0 * p7 + c1 * b7),
                           r8 * e + (c0 * p8 + c1 * b8)]
            self._YtY, self._Ytt = YtY, Ytt
            self._elapsed += dt
        else:
            tf1, tf2 = filt.tau_f_pair
            f00, f01, f02, f03, f04, f05, f07, f11, f12, f14, f16, f18 = filt.yf
            r = self._r
        # robust gain (9) with P = Z + Y_f^T Y_f
        P = _add(self.Z, self._YtY, out=self._P)
        lam_min = max(lambda_min(P), 0.0)
        rho = g.rho1 * nrm / (g.eps1 * (lam_min + g.eps2)) + g.rho2
        if self._gamma_const is None:
            gamma = self.gamma(self._elapsed)
            gl = gamma.tolist()
            gamma_min = min(gl)
        else:
            gamma, gl, gamma_min = self._gamma_const
        th_arr = self._theta_hat
        th = th_arr.tolist()
        f_b_sq = 0.0
        if dt > 0.0:
            # 3. (Gamma + T rho P) theta_hat+ = Gamma theta_hat - T (Y_a^T s - rho b), b = r + Ytt
            c = self._c0d
            c[()] = dt * rho
            A = _multiply(P, c, out=self._A)
            _add(self._A_diag, gamma, out=self._A_diag)
            # (unrolled: 9 scalar expressions are about twice as fast as a comprehension)
            g0, g1, g2, g3, g4, g5, g6, g7, g8 = gl
            x0, x1, x2, x3, x4, x5, x6, x7, x8 = th
            r0, r1, r2, r3, r4, r5, r6, r7, r8 = r
            b0, b1, b2, b3, b4, b5, b6, b7, b8 = self._Ytt
            rhs = _array([g0 * x0 - dt * (y0 - rho * (r0 + b0)),
                          g1 * x1 - dt * (y1 - rho * (r1 + b1)),
                          g2 * x2 - dt * (y2 - rho * (r2 + b2)),
                          g3 * x3 - dt * (y3 - rho * (r3 + b3)),
                          g4 * x4 - dt * (y4 - rho * (r4 + b4)),
                          g5 * x5 - dt * (y5 - rho * (r5 + b5)),
                          g6 * x6 - dt * (y6 - rho * (r6 + b6)),
                          g7 * x7 - dt * (y7 - rho * (r7 + b7)),
                          g8 * x8 - dt * (y8 - rho * (r8 + b8))])
            sol = solve_spd(A, rhs)
            # nominal step: delta = sol - theta_hat, new = theta_hat + delta
            n0, n1, n2, n3, n4, n5, n6, n7, n8 = sol.tolist()
            new = [x0 + (n0 - x0), x1 + (n1 - x1), x2 + (n2 - x2), x3 + (n3 - x3),
                   x4 + (n4 - x4), x5 + (n5 - x5), x6 + (n6 - x6), x7 + (n7 - x7),
                   x8 + (n8 - x8)]
            # 4. f_b (11)-(12) is zero while theta_hat stays strictly inside (l, u), and then
            # no clip acts either ([l, u] lies in [L, U]); otherwise the per-component step
            if self._inside:
                l0, l1, l2, l3, l4, l5, l6, l7, l8 = self._bounds[1]
                u0, u1, u2, u3, u4, u5, u6, u7, u8 = self._bounds[2]
                t0, t1, t2, t3, t4, t5, t6, t7, t8 = new
                fast = (l0 < t0 < u0 and l1 < t1 < u1 and l2 < t2 < u2 and l3 < t3 < u3
                        and l4 < t4 < u4 and l5 < t5 < u5 and l6 < t6 < u6 and l7 < t7 < u7
                        and l8 < t8 < u8)
            else:
                fast = False
            if fast:
                th = new               # f_b_now = 0 (sigma = 0 in (11))
            else:
                th, clips, f_b_sq, self._inside, sig_ramp = self._bounded_step(
                    th, (n0, n1, n2, n3, n4, n5, n6, n7, n8), new, gl, dt)
                self._clips += clips
            th_arr = self._theta_hat = _array(th)
        # tau = Y_a theta_hat - K_p s  (3), over the non-zero entries of Y_a, left to right
        t0, t1, t2, t3, t4, t5, t6, t7, t8 = th
        kp1, kp2 = self._K_p
        tau1 = (rdd1 * t0 + ya01 * t1 + rdd2 * t2 + sn1 * t3 + s12 * t4 + rd1 * t5
                + sg1 * t7) - kp1 * s_1
        tau2 = (ya11 * t1 + ya12 * t2 + s12 * t4 + rd2 * t6 + sg2 * t8) - kp2 * s_2
        self._tau = tau = _array((tau1, tau2))
        # signals: ||eps|| with eps = Y_f theta_hat - tau_f, ||h|| with h = Z theta_hat - r
        # (norms by math.hypot / math.dist: equal to np.linalg.norm up to round-off)
        e1 = (f00 * t0 + f01 * t1 + f02 * t2 + f03 * t3 + f04 * t4 + f05 * t5 + f07 * t7) - tf1
        e2 = (f11 * t1 + f12 * t2 + f14 * t4 + f16 * t6 + f18 * t8) - tf2
        sig = self._signals
        (sig[0], sig[1], sig[2], sig[3], sig[4], sig[5], sig[6], sig[7],
         sig[8]) = (s_1, s_2, rho, lam_min, _hypot(e1, e2),
                    _dist(_dot(self.Z, th_arr).tolist(), r), math.sqrt(f_b_sq), gamma_min,
                    self._clips)
        if self._inside:
            if self._sigma_nonzero:
                sig[9:] = 0.0
                self._sigma_nonzero = False
        else:
            sig[9:] = sig_ramp if dt > 0.0 else sigma(th_arr, g)
            self._sigma_nonzero = True
        return tau.copy()

    def _bounded_step(self, th: list, sol, new: list, gl: list, dt: float):
        """Item 4 of the module docstring for every component, with the guard clip.

        ``th`` is ``theta_hat``, ``sol`` the solution of the implicit step (so ``delta =
        sol - th``), ``new = th + delta``. Returns ``(theta_hat+, guard clips, ||f_b_now||^2,
        all strictly inside (l, u), sigma(theta_hat+))`` with the arithmetic of the matrix
        form (``np.clip`` / ``np.maximum`` semantics, NaN propagates).
        """
        out = []
        sig = []
        clips = 0
        f_b_sq = 0.0
        inside = True
        for x0, x1, x, gi, (Lb, lb, ub, Ub, kappa, w_lo, w_hi) in zip(th, sol, new, gl,
                                                                      self._components):
            d = x1 - x0
            if d < 0.0:
                if x0 > ub:        # moving down from the upper ramp: towards the interior
                    x = x0 + d * (1.0 + kappa * min(max((x0 - ub) / w_hi, 0.0), 1.0))
                else:
                    x = _outward_root(x0, d, kappa, lb, Lb)
            elif d > 0.0:
                if x0 < lb:        # moving up from the lower ramp: towards the interior
                    x = x0 + d * (1.0 + kappa * min(max((lb - x0) / w_lo, 0.0), 1.0))
                else:
                    x = _outward_root(x0, d, kappa, ub, Ub)
            # guard: np.clip(x, L, U) = minimum(maximum(x, L), U)
            c = x if (x >= Lb or x != x) else Lb
            c = c if (c <= Ub or c != c) else Ub
            if c != x:
                clips += 1
            fb = gi * (c - x0 - d) / dt
            f_b_sq += fb * fb
            out.append(c)
            # sigma (12) at the new estimate: maximum(clip(lo, 0, 1), clip(hi, 0, 1))
            if lb < c < ub:
                sig.append(0.0)
            else:
                inside = False
                lo = (lb - c) / w_lo
                lo = lo if (lo >= 0.0 or lo != lo) else 0.0
                lo = lo if (lo <= 1.0 or lo != lo) else 1.0
                hi = (c - ub) / w_hi
                hi = hi if (hi >= 0.0 or hi != hi) else 0.0
                hi = hi if (hi <= 1.0 or hi != hi) else 1.0
                sig.append(lo if (lo >= hi or lo != lo) else hi)
        return out, clips, f_b_sq, inside, sig


def _array_property(array: str, start: int, stop: int | None = None, kind=None):
    """Return an attribute stored in the float array ``self.<array>``.

    Entries ``start:stop`` as a list, or (``stop`` None) entry ``start`` converted by ``kind``.
    """
    if stop is None:
        def get(self):
            return kind(getattr(self, array)[start])

        def put(self, value):
            getattr(self, array)[start] = float(value)
    else:
        def get(self):
            return getattr(self, array)[start:stop].tolist()

        def put(self, value):
            getattr(self, array)[start:stop] = value
    return property(get, put)


class _ArrayFilteredRegressor(FilteredRegressor):
    """:class:`~adaptive_control.robots.closed_form.FilteredRegressor`, its state in one array.

    The same object for the Python code (its attributes read and write ``fs``) and for the
    compiled kernel (which works on ``fs`` directly); layout in
    :mod:`~adaptive_control.laws.arteaga_tang_kernel`.
    """

    def __init__(self, lambda_f: float, v_c: float):
        self.fs = np.zeros(40)
        super().__init__(lambda_f, v_c)

    _w1 = _array_property('fs', 0, 5)
    _w2 = _array_property('fs', 5, 13)
    _y1 = _array_property('fs', 13, 18)
    _y2 = _array_property('fs', 18, 26)
    yf = _array_property('fs', 28, 40)

    @property
    def _tf(self):
        t1, t2 = self.fs[26:28].tolist()
        return (t1, t2)

    @_tf.setter
    def _tf(self, value):
        self.fs[26:28] = value


class ArteagaTangCompiled(ArteagaTangTwoLink):
    """:class:`ArteagaTangTwoLink` whose sampled step (``dt > 0``) runs as a numba-compiled kernel.

    Bit-for-bit the same ``tau``, ``theta_hat``, ``Z``, ``r``, ``Y_f`` and ``tau_f`` as the
    Python form (``eps_norm`` and ``h_norm`` to round-off), about ten times faster; see
    :mod:`~adaptive_control.laws.arteaga_tang_kernel`. The states live in arrays the kernel
    updates in place; the Python form (first sample, ``dt = 0``) reads and writes the same
    arrays through properties. Built by :func:`~adaptive_control.laws.make_law` when
    :func:`adaptive_control.jit.enabled`.
    """

    _filter_class = _ArrayFilteredRegressor

    def __init__(self, common: CommonGains, gains: ArteagaTangGains, model):
        from . import arteaga_tang_kernel as kernel

        self._kernel = kernel
        self._xs = np.zeros(kernel.N_XS)
        self._scal = np.zeros(kernel.N_SCAL)
        self._gam = np.zeros(N_PARAMS)
        self._bnd = np.zeros((7, N_PARAMS))
        self._chars, self._iw, self._fw = _lapack_buffers(kernel)
        self._dt_key = None
        super().__init__(common, gains, model)

    # the law's scalar states, as the Python form names them, stored in ``_xs``
    _r = _array_property('_xs', 0, 9)
    _Ytt = _array_property('_xs', 9, 18)
    _elapsed = _array_property('_xs', 18, kind=float)
    _clips = _array_property('_xs', 19, kind=int)
    _inside = _array_property('_xs', 20, kind=bool)
    _slot = _array_property('_xs', 21, kind=int)
    _sigma_nonzero = _array_property('_xs', 22, kind=bool)

    @property
    def _YtY(self):  # noqa: N802 (Y_f^T Y_f)
        return self._S_views[self._slot]

    @_YtY.setter
    def _YtY(self, value):  # noqa: N802 (Y_f^T Y_f)
        for k in (1, 2):
            if value is self._S_views[k]:
                self._slot = k
                return
        self._S_views[self._slot][...] = value

    def _cache_gains(self) -> None:
        super()._cache_gains()
        g, k = self.gains, self._kernel
        sc = self._scal
        sc[k.SC_VC] = self.v_c
        sc[k.SC_LAM1], sc[k.SC_LAM2] = self._Lambda
        sc[k.SC_KP1], sc[k.SC_KP2] = self._K_p
        sc[k.SC_LF] = self.filt.lambda_f
        sc[k.SC_RHO1], sc[k.SC_EPS1], sc[k.SC_EPS2], sc[k.SC_RHO2] = (g.rho1, g.eps1, g.eps2,
                                                                      g.rho2)
        self._bnd[:] = [g.L, g.l, g.u, g.U, g.kappa, g.l - g.L, g.U - g.u]
        if self._gamma_const is not None:
            self._gam[:] = self._gamma_const[0]
        self._dt_key = None

    def _set_period(self, dt: float) -> None:
        """Set the hold weights of the filters and of ``Z``, ``r`` for period ``dt``.

        They are computed as the Python form computes them.
        """
        k, sc, lf = self._kernel, self._scal, self.filt.lambda_f
        e, w0, w1 = hold_weights(lf, dt)
        sc[k.SC_LF] = lf
        sc[k.SC_EF], sc[k.SC_C0F], sc[k.SC_C1F] = e, lf * w0, lf * w1
        g = self.gains
        e, w0, w1 = hold_weights(g.lam, dt)
        sc[k.SC_E], sc[k.SC_C0], sc[k.SC_C1] = e, g.lambda2 * w0, g.lambda2 * w1
        sc[k.SC_DT] = dt
        self._dt_key = (dt, lf)

    def update(self, t, q, q_dot, ref: Reference, dt, tau_applied=None) -> np.ndarray:
        if self._cached[0] is not self.gains or self._cached[1] is not self.common:
            self._cache_gains()
        if not dt > 0.0:
            return super().update(t, q, q_dot, ref, dt, tau_applied)
        held = self._tau if tau_applied is None else tau_applied
        args = (q, q_dot, ref.q_d, ref.q_d_dot, ref.q_d_ddot, held)
        try:                           # the usual case: six float64 arrays of shape (2,)
            fast = all([a.dtype is _F64 and a.shape == _SHAPE2 for a in args])
        except AttributeError:
            fast = False
        if not fast:
            args = tuple(_vec2(a) for a in args)
            if any(a is None for a in args):  # not 2-vectors: the Python form raises the error
                return super().update(t, q, q_dot, ref, dt, tau_applied)
        key = self._dt_key
        if key is None or key[0] != dt or key[1] != self.filt.lambda_f:
            self._set_period(dt)
        if self._gamma_const is None:
            self._gam[:] = self.gamma(self._xs[18] + dt)
        code = self._kernel.step(*args, self._scal, self._S, self.filt.Y_f, self.filt.fs,
                                 self._xs, self._theta_hat, self._gam, self._bnd, self._tau,
                                 self._signals, self._chars, self._iw, self._fw)
        if code:
            info = int(self._iw[8])
            if code == self._kernel.DSYEVR_FAILED:
                raise LinAlgError(f'dsyevr failed (info = {info}) for lambda_min(P)')
            if code == self._kernel.DPOSV_FAILED:
                raise LinAlgError(f'{info}-th leading minor of Gamma + T rho P is not '
                                  'positive definite' if info > 0 else
                                  f'dposv: illegal argument {-info}')
            raise RuntimeError(f'Arteaga-Tang kernel: inconsistent state (code {code})')
        return self._tau.copy()


def compiled_class():
    """Return :class:`ArteagaTangCompiled` if the kernels are compiled, else ``None``.

    Compiled in this process (:func:`adaptive_control.jit.enabled`); a kernel that cannot be
    built gives a warning and ``None`` (the Python form is used).
    """
    return jit.compiled_once(_compiled, _compile_now, ArteagaTangCompiled,
                             'the compiled Arteaga-Tang kernel', 'the Python form')


_compiled: dict = {}


def _compile_now() -> None:
    """Compile the kernel (or load it from numba's disk cache) with one call on zeros."""
    from . import arteaga_tang_kernel as kernel

    zeros2 = np.zeros(N_JOINTS)
    xs = np.zeros(kernel.N_XS)
    xs[kernel.XS_SLOT] = 1
    bnd = np.zeros((7, N_PARAMS))
    bnd[5:] = 1.0
    kernel.step(zeros2, zeros2, zeros2, zeros2, zeros2, zeros2, np.ones(kernel.N_SCAL),
                np.zeros((3, N_PARAMS, N_PARAMS)), np.zeros((N_JOINTS, N_PARAMS)),
                np.zeros(kernel.N_FS), xs, np.zeros(N_PARAMS), np.ones(N_PARAMS), bnd,
                np.zeros(N_JOINTS), np.zeros(len(ArteagaTang._signal_names(N_JOINTS, N_PARAMS))),
                *_lapack_buffers(kernel))


def _lapack_buffers(kernel):
    """Return the kernel's ``(chars, iw, fw)`` (layout in its module docstring).

    They hold the LAPACK arguments that :func:`~.arteaga_tang.lambda_min` and
    :func:`~.arteaga_tang.solve_spd` of the Python form use.
    """
    lwork, liwork = _evr_work(N_PARAMS)
    n_iw, n_fw = kernel.work_sizes(lwork, liwork)
    iw = np.zeros(n_iw, dtype=np.int32)
    iw[:11] = (N_PARAMS, N_PARAMS, 1, 1, 0, 1, lwork, liwork, 0, 1, N_PARAMS)
    fw = np.zeros(n_fw)
    fw[kernel.FW_VU] = 1.0               # vl = 0, vu = 1, abstol = 0
    return np.frombuffer(b'NILU', dtype=np.uint8).copy(), iw, fw


def _vec2(x):
    """Return ``x`` as a float64 array of shape (2,), or ``None`` if it is not one.

    Any strides: the kernel is compiled for them too.
    """
    if x.__class__ is not np.ndarray or x.dtype is not _F64:
        try:
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            return None
    return x if x.shape == _SHAPE2 else None


_SHAPE2 = (N_JOINTS,)
_F64 = np.dtype(np.float64)
_array = np.array
_dot = np.dot
_add = np.add
_multiply = np.multiply
_outer = np.multiply.outer
_hypot = math.hypot
_dist = math.dist


def _pair(x):
    """Return a 2-vector (array or sequence) as two Python floats."""
    if x.__class__ is np.ndarray and x.dtype is _F64:
        a, b = x.tolist()
    else:
        a, b = np.asarray(x, dtype=float).tolist()
    return a, b
