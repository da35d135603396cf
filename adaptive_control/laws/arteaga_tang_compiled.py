"""The Arteaga-Tang law for any arm with its sampled step compiled by numba.

:class:`ArteagaTangCompiledStep` is :class:`~adaptive_control.laws.arteaga_tang.ArteagaTang`
(same law, discretisation, parameters, signals and continuous-time form) whose sampled step
(``dt > 0``) runs as one compiled function,
:func:`adaptive_control.laws.arteaga_tang_compiled_kernel.step`: the filters, ``Z`` and ``r``,
``lambda_min(P)`` (``dsyevr``, or the tracker of
:class:`~adaptive_control.laws.arteaga_tang.LambdaMinTracker` for more than
:data:`~adaptive_control.laws.arteaga_tang.TRACK_MIN_P` parameters), ``rho`` (9), ``Gamma(t)``
(10), the implicit Cholesky step, the bounded step with ``f_b`` (11)-(12), the torque (3) and
the signals. When the model has compiled regressors
(:attr:`~adaptive_control.robots.urdf.UrdfModel.regressor_functions`: a URDF arm whose C
library is built), the sliding variable and ``Y_a``, ``Y_1``, ``Y_2`` are computed in the same
compiled call (:func:`~adaptive_control.laws.arteaga_tang_compiled_kernel.step_model` calls the
model's C functions by address), so one Python call does the whole sample: the same numbers,
bit for bit, as the model's methods give. Otherwise (the Pinocchio path, an aligned model, any
other model; or ``kernel_regressors = False``) the model's methods compute them, as in the
canonical form, and the kernel takes them as arrays (:meth:`~ArteagaTangCompiledStep.
step_arrays`).

The canonical form is the reference: the two agree to round-off at every sample (the kernel's
sums replace BLAS products; ``test/test_laws_compiled.py`` checks 1e-9 on the Panda and on the
paper's arm, and for ``theta_hat`` where the implicit step is ill-conditioned, the canonical
form's own sensitivity to one ulp of ``q``). The states live in arrays that the kernel updates
in place; the attributes the canonical form uses (``Z``, ``r``, ``filt.w_1``, the tracker's
``v``, ...) read and write the same arrays, so the canonical code runs unchanged on the first
sample (``dt = 0``) and every inspection (``law.Z``, ``law.h``, ``law._lambda_min.fallbacks``)
sees the compiled states.

Built by :func:`~adaptive_control.laws.make_law` for every arm except the closed-form two-link
arm (which has its own unrolled kernel, :mod:`~adaptive_control.laws.arteaga_tang_two_link`)
when :func:`adaptive_control.jit.enabled`; :func:`compiled_class` returns ``None`` otherwise
and the canonical form runs.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import LinAlgError

from .. import jit
from ..filters import FilteredRegressor
from ..robots.closed_form import hold_weights
from ..trajectory import Reference
from .arteaga_tang import TRACK_MIN_P, ArteagaTang, ArteagaTangGains, LambdaMinTracker, _evr_work
from .base import CommonGains, sliding_variable


def _view_property(array: str, index, kind=None):
    """Return an attribute that is ``self.<array>[index]``.

    Reading gives the stored view (``kind`` None) or ``kind(value)``; writing copies the value
    into the array, so the array the kernel works on stays the same object.
    """
    if index is Ellipsis:
        def get(self):
            return getattr(self, array)

        def put(self, value):
            getattr(self, array)[...] = value
    elif kind is None:
        def get(self):
            return getattr(self, array)[index]

        def put(self, value):
            getattr(self, array)[index] = value
    else:
        def get(self):
            return kind(getattr(self, array)[index])

        def put(self, value):
            getattr(self, array)[index] = float(value)
    return property(get, put)


class _ArrayFilteredRegressor(FilteredRegressor):
    """:class:`~adaptive_control.filters.FilteredRegressor` with its states in one array.

    ``fil`` (5 x n x p): ``w_1``, ``w_2``, ``Y_1`` and ``Y_2`` of the last sample, ``Y_f``;
    ``tau_f`` in its own array. The attributes read and write those arrays.
    """

    def __init__(self, model, lambda_f: float):
        self.fil = np.zeros((5, model.n, model.p))
        self.tf = np.zeros(model.n)
        super().__init__(model, lambda_f)

    w_1 = _view_property('fil', 0)
    w_2 = _view_property('fil', 1)
    _Y_1 = _view_property('fil', 2)
    _Y_2 = _view_property('fil', 3)
    Y_f = _view_property('fil', 4)
    tau_f = _view_property('tf', Ellipsis)


class _ArrayTracker(LambdaMinTracker):
    """:class:`~adaptive_control.laws.arteaga_tang.LambdaMinTracker` with its state in arrays.

    ``xs`` (the law's scalar array): "has an eigenvector", value, calls, fallbacks; ``vec``:
    the eigenvector. The compiled step runs the same algorithm on the same arrays.
    """

    def __init__(self, xs: np.ndarray, p: int, **options):
        from .arteaga_tang_compiled_kernel import (XS_CALLS, XS_FALLBACKS, XS_HAS_V,
                                                   XS_VALUE)
        self.xs, self.vec = xs, np.zeros(p)
        self._slots = (XS_HAS_V, XS_VALUE, XS_CALLS, XS_FALLBACKS)
        super().__init__(**options)

    @property
    def v(self):
        return self.vec.copy() if self.xs[self._slots[0]] != 0.0 else None

    @v.setter
    def v(self, value):
        if value is None:
            self.xs[self._slots[0]] = 0.0
        else:
            self.vec[...] = value
            self.xs[self._slots[0]] = 1.0

    value = property(lambda self: float(self.xs[self._slots[1]]),
                     lambda self, x: self.xs.__setitem__(self._slots[1], float(x)))
    calls = property(lambda self: int(self.xs[self._slots[2]]),
                     lambda self, x: self.xs.__setitem__(self._slots[2], float(x)))
    fallbacks = property(lambda self: int(self.xs[self._slots[3]]),
                         lambda self, x: self.xs.__setitem__(self._slots[3], float(x)))


class ArteagaTangCompiledStep(ArteagaTang):
    """:class:`~adaptive_control.laws.arteaga_tang.ArteagaTang` with a compiled sampled step.

    Same constructor, parameters and signals; see the module docstring.
    """

    def __init__(self, common: CommonGains, gains: ArteagaTangGains, model):
        from . import arteaga_tang_compiled_kernel as kernel

        n, p = model.n, model.p
        self._kernel = kernel
        self._xs = np.zeros(kernel.N_XS)
        self._xs[kernel.XS_SLOT] = 1.0
        self._S = np.zeros((3, p, p))          # Z | Y_f^T Y_f slot 1 | slot 2
        self._R = np.zeros((3, p))             # r | Y_f^T tau_f slot 1 | slot 2
        self._th = np.zeros(p)
        self._tau_buf = np.zeros(n)
        self._scal = np.zeros(kernel.N_SCAL)
        self._gp = np.zeros((kernel.N_GP, p))
        self._K_p = np.zeros(n)
        lwork, liwork = _evr_work(p)
        self._lay = np.array(kernel.float_layout(p, lwork)[:-1], dtype=np.int64)
        self._fw = np.zeros(kernel.float_layout(p, lwork)[-1])
        self._fw[kernel.FW_VU] = 1.0           # dsyevr: vl = 0, vu = 1, abstol = 0
        self._fw[kernel.FW_ONE] = 1.0          # dsyrk: alpha = 1, beta = 0
        self._iw = np.zeros(kernel.int_length(liwork), dtype=np.int32)
        self._iw[:12] = (p, p, 1, 1, 0, p, lwork, liwork, 0, 1, p, n)
        self._chars = np.frombuffer(b'NVILU', dtype=np.uint8).copy()
        # the sliding variable and the regressors computed in the kernel (step_model): Lambda,
        # the C functions' addresses (of the model's compiled regressors _fn_of), q_r_dot |
        # q_r_ddot | s, Y_a | Y_1 | Y_2, the held torque
        self._Lam = np.zeros(n)
        self._fn, self._fn_of = np.zeros(3, dtype=np.int64), None
        self._u = np.zeros((3, n))
        self._Y = np.zeros((3, n, p))
        self._held = np.zeros(n)
        self._shape_n = (n,)
        self._cached = (None, None)
        self._period = None
        super().__init__(common, gains, model)
        self.filt = _ArrayFilteredRegressor(model, gains.lambda_f)
        self._tracker = _ArrayTracker(self._xs, p) if p > TRACK_MIN_P else None
        if self._tracker is not None:           # the canonical form's choice, on arrays
            self._lambda_min = self._tracker
        self._vec = self._tracker.vec if self._tracker is not None else np.zeros(p)
        self._cache_gains()

    # the canonical form's states, stored in the kernel's arrays
    Z = _view_property('_S', 0)
    _r = _view_property('_R', 0)
    _elapsed = _view_property('_xs', 0, float)
    _clips = _view_property('_xs', 1, int)
    _theta_hat = _view_property('_th', Ellipsis)
    _tau = _view_property('_tau_buf', Ellipsis)

    @property
    def _YtY(self):  # noqa: N802 (Y_f^T Y_f)
        return self._S[int(self._xs[2])]

    @_YtY.setter
    def _YtY(self, value):  # noqa: N802 (Y_f^T Y_f)
        # the canonical step writes the new Y_f^T Y_f and Y_f^T tau_f together: both go into
        # the slot after the current one
        self._S[int(self._xs[2])] = value

    @property
    def _Ytt(self):  # noqa: N802 (Y_f^T tau_f)
        return self._R[int(self._xs[2])]

    @_Ytt.setter
    def _Ytt(self, value):  # noqa: N802 (Y_f^T tau_f)
        self._R[int(self._xs[2])] = value

    # --- parameters ------------------------------------------------------------------------
    def configure(self, p: dict) -> None:
        super().configure(p)
        self._cache_gains()

    def _cache_gains(self) -> None:
        """Copy the gains into the kernel's arrays (again after a gain change)."""
        k, g, c = self._kernel, self.gains, self.common
        sc = self._scal
        sc[k.SC_RHO1], sc[k.SC_EPS1], sc[k.SC_EPS2], sc[k.SC_RHO2] = (g.rho1, g.eps1, g.eps2,
                                                                      g.rho2)
        tr = self._tracker
        if tr is not None:
            sc[k.SC_TRACK] = 1.0
            sc[k.SC_ATOL], sc[k.SC_RTOL], sc[k.SC_MARGIN] = tr.atol, tr.rtol, tr.margin
            sc[k.SC_ITER] = tr.iterations
        else:
            sc[k.SC_TRACK] = 0.0
        self._gp[:] = [c.gamma0 - g.gamma_d, g.gamma_d, g.a, g.L, g.l, g.u, g.U, g.kappa,
                       g.l - g.L, g.U - g.u]
        self._K_p[:] = c.K_p
        self._Lam[:] = c.Lambda
        self._period = None
        self._cached = (g, c)

    def _set_period(self, dt: float) -> None:
        """Hold weights of the filters and of ``Z``, ``r`` for period ``dt`` (as the canonical)."""
        k, sc, g = self._kernel, self._scal, self.gains
        lf = self.filt.lambda_f
        e, w0, w1 = hold_weights(lf, dt)
        sc[k.SC_EF], sc[k.SC_C0F], sc[k.SC_C1F], sc[k.SC_LF] = e, lf * w0, lf * w1, lf
        e, w0, w1 = hold_weights(g.lam, dt)
        sc[k.SC_E], sc[k.SC_C0], sc[k.SC_C1] = e, g.lambda2 * w0, g.lambda2 * w1
        sc[k.SC_L2], sc[k.SC_W0], sc[k.SC_W1] = g.lambda2, w0, w1
        sc[k.SC_DT] = dt
        self._period = (dt, lf, g)

    # --- discrete time -------------------------------------------------------------------
    def reset(self, q, q_dot, theta_hat=None) -> None:
        if theta_hat is not None:      # refuse a bad estimate before any state changes
            th = np.asarray(theta_hat, dtype=float)
            if th.shape != (self.p,) or not np.all(np.isfinite(th)):
                raise ValueError(f'theta_hat must be {self.p} finite numbers, got {th}')
        super().reset(q, q_dot, theta_hat)

    def _reset_states(self, q, q_dot) -> None:
        self._xs[self._kernel.XS_SLOT] = 1.0
        super()._reset_states(q, q_dot)

    #: compute the regressors inside the kernel when the model has compiled ones
    #: (:attr:`~adaptive_control.robots.urdf.UrdfModel.regressor_functions`); False: always
    #: through the model's methods (the same numbers, bit for bit; slower)
    kernel_regressors = True

    def _functions(self):
        """Return the int64 addresses of the model's compiled Y_a, Y_1, Y_2, or None."""
        if not self.kernel_regressors:
            return None
        c = getattr(self.model, 'regressor_functions', None)
        if c is None:
            return None
        if c is not self._fn_of:
            if (c.n, c.p) != (self.n, self.p):
                return None
            self._fn[:] = [c.addresses[name] for name in ('Y_a', 'Y_1', 'Y_2')]
            self._fn_of = c
        return self._fn

    @property
    def regressor_path(self) -> str:
        """Where the next sampled step computes the regressors: ``'kernel'`` or ``'model'``.

        ``'kernel'``: the model's C functions, called inside the kernel; ``'model'``: the
        model's methods.
        """
        return 'model' if self._functions() is None else 'kernel'

    def update(self, t, q, q_dot, ref: Reference, dt, tau_applied=None) -> np.ndarray:
        if not dt > 0.0:               # the first sample: the canonical code, on the same arrays
            return super().update(t, q, q_dot, ref, dt, tau_applied)
        fn = self._functions()
        if fn is not None:
            return self._update_in_kernel(fn, q, q_dot, ref, dt, tau_applied)
        n = self.n
        q = np.asarray(q, dtype=float)
        q_dot = np.asarray(q_dot, dtype=float)
        held = self._tau_buf if tau_applied is None else np.asarray(tau_applied, dtype=float)
        for name, x in (('q', q), ('q_dot', q_dot), ('tau_applied', held)):
            if x.shape != (n,):        # before any state changes (the kernel checks nothing)
                raise ValueError(f'{name}: expected {n} values, got shape {x.shape}')
        _, _, q_r_dot, q_r_ddot, s = sliding_variable(self.common, q, q_dot, ref)
        model = self.model
        return self.step_arrays(dt, s, model.Y_a(q, q_dot, q_r_dot, q_r_ddot),
                                model.Y_1(q, q_dot), model.Y_2(q, q_dot), held)

    def step_arrays(self, dt: float, s, Y_a, Y_1, Y_2, held) -> np.ndarray:
        """Advance over ``dt > 0`` from this sample's sliding variable and regressors.

        What :meth:`update` does after it has computed ``s`` (n) and ``Y_a``, ``Y_1``, ``Y_2``
        (n x p); ``held`` is the torque that acted over the last period. Returns ``tau``. A
        shape that is not these is a ValueError before any state changes (the kernel has no
        bounds checks).
        """
        n, p = self.n, self.p
        s, Y_a, Y_1, Y_2, held = (_contiguous(x) for x in (s, Y_a, Y_1, Y_2, held))
        shape = (n, p)
        if Y_a.shape != shape or Y_1.shape != shape or Y_2.shape != shape:
            raise ValueError(f'{self.model!r}: regressors of shape {Y_a.shape}, {Y_1.shape}, '
                             f'{Y_2.shape}, expected {shape}')
        if s.shape != (n,) or held.shape != (n,):
            raise ValueError(f's and the held torque must have {n} values, got shapes '
                             f'{s.shape}, {held.shape}')
        if not dt > 0.0:
            raise ValueError(f'step_arrays: the period must be > 0, got {dt!r}')
        if self._cached[0] is not self.gains or self._cached[1] is not self.common:
            self._cache_gains()
        period = self._period
        if period is None or period[0] != dt or period[1] != self.filt.lambda_f:
            self._set_period(dt)
        if held is self._tau_buf:
            held = held.copy()         # the kernel overwrites tau
        kernel = self._kernel
        filt = self.filt
        code = kernel.step(s, Y_a, Y_1, Y_2, held, self._K_p,
                           self._scal, self._gp, self._th, self._S, self._R, filt.fil, filt.tf,
                           self._xs, self._vec, self._tau_buf, self._signals,
                           self._chars, self._iw, self._fw, self._lay)
        if code:
            self._raise(code)
        return self._tau_buf.copy()

    def _update_in_kernel(self, fn, q, q_dot, ref: Reference, dt, tau_applied) -> np.ndarray:
        """:meth:`update` (``dt > 0``) with the sliding variable and regressors in the kernel."""
        if tau_applied is None:
            np.copyto(self._held, self._tau_buf)   # the kernel overwrites tau
            tau_applied = self._held
        args = (q, q_dot, ref.q_d, ref.q_d_dot, ref.q_d_ddot, tau_applied)
        shape = self._shape_n
        for x in args:
            # carray: C-contiguous, aligned, writeable (the compiled signature); a float64
            # dtype is not always numpy's own object (Pinocchio's arrays): then compared
            if (x.__class__ is not np.ndarray or x.shape != shape or not x.flags.carray
                    or (x.dtype is not _F64 and x.dtype != _F64)):
                args = self._vectors(args)      # (rare) convert, or refuse before any change
                break
        if self._cached[0] is not self.gains or self._cached[1] is not self.common:
            self._cache_gains()
        period = self._period
        if period is None or period[0] != dt or period[1] != self.filt.lambda_f:
            self._set_period(dt)
        filt = self.filt
        code = self._kernel.step_model(*args, self._Lam, fn, self._u, self._Y, self._K_p,
                                       self._scal, self._gp, self._th, self._S, self._R,
                                       filt.fil, filt.tf, self._xs, self._vec, self._tau_buf,
                                       self._signals, self._chars, self._iw, self._fw,
                                       self._lay)
        if code:
            self._raise(code)
        return self._tau_buf.copy()

    _NAMES = ('q', 'q_dot', 'ref.q_d', 'ref.q_d_dot', 'ref.q_d_ddot', 'tau_applied')

    def _vectors(self, args) -> tuple:
        """``args`` as contiguous float64 n-vectors; a ValueError (naming one) if one is not."""
        out = []
        for name, x in zip(self._NAMES, args):
            try:
                x = np.array(x, dtype=float)   # a copy: writeable, contiguous
            except (TypeError, ValueError) as exc:
                raise ValueError(f'{name}: expected {self.n} numbers ({exc})') from None
            if x.shape != self._shape_n:
                raise ValueError(f'{name}: expected {self.n} values, got shape {x.shape}')
            out.append(x)
        return tuple(out)

    def _raise(self, code: int) -> None:
        """Raise the error of the kernel's non-zero return ``code``."""
        kernel = self._kernel
        info = int(self._iw[kernel.IW_INFO])
        if code == kernel.DSYEVR_FAILED:
            raise LinAlgError(f'dsyevr failed (info = {info}) for lambda_min(P)')
        if code == kernel.DPOSV_FAILED:
            raise LinAlgError(f'{info}-th leading minor of Gamma + T rho P is not '
                              'positive definite' if info > 0 else
                              f'dposv: illegal argument {-info}')
        raise RuntimeError(f'Arteaga-Tang kernel: inconsistent state (code {code})')


def _contiguous(x: np.ndarray) -> np.ndarray:
    """``x`` as a C-contiguous float64 array (``x`` itself when it is one)."""
    if (x.__class__ is np.ndarray and (x.dtype is _F64 or x.dtype == _F64)
            and x.flags.c_contiguous):
        return x
    return np.ascontiguousarray(x, dtype=float)


_F64 = np.dtype(np.float64)


def compiled_class():
    """Return :class:`ArteagaTangCompiledStep` if the kernels are compiled, else ``None``.

    Compiled in this process (:func:`adaptive_control.jit.enabled`); a kernel that cannot be
    built gives a warning and ``None`` (the canonical form is used).
    """
    return jit.compiled_once(_compiled, _compile_now, ArteagaTangCompiledStep,
                             'the compiled Arteaga-Tang step', 'the canonical form')


_compiled: dict = {}


def _compile_now() -> None:
    """Compile the kernel (or load it from numba's disk cache): one step of a small arm."""
    from . import arteaga_tang_compiled_kernel as kernel

    for track in (0.0, 1.0):
        n, p = 2, 3
        lwork, liwork = _evr_work(p)
        lay = np.array(kernel.float_layout(p, lwork)[:-1], dtype=np.int64)
        fw = np.zeros(kernel.float_layout(p, lwork)[-1])
        fw[kernel.FW_VU] = fw[kernel.FW_ONE] = 1.0
        iw = np.zeros(kernel.int_length(liwork), dtype=np.int32)
        iw[:12] = (p, p, 1, 1, 0, p, lwork, liwork, 0, 1, p, n)
        scal = np.ones(kernel.N_SCAL)
        scal[kernel.SC_TRACK] = track
        scal[kernel.SC_ITER] = 2.0
        xs = np.zeros(kernel.N_XS)
        xs[kernel.XS_SLOT] = 1.0
        gp = np.ones((kernel.N_GP, p))
        gp[kernel.GP_L], gp[kernel.GP_LO] = -2.0, -1.0
        gp[kernel.GP_UP], gp[kernel.GP_U] = 1.0, 2.0
        ya = np.ones((n, p))
        rest = (scal, gp, np.zeros(p), np.zeros((3, p, p)), np.zeros((3, p)),
                np.zeros((5, n, p)), np.zeros(n), xs, np.zeros(p), np.zeros(n),
                np.zeros(n + 7 + p), np.frombuffer(b'NVILU', dtype=np.uint8).copy(), iw, fw, lay)
        kernel.step(np.ones(n), ya, ya, ya, np.ones(n), np.ones(n), *rest)
    # step_model calls C functions at run-time addresses: compiled for its argument types
    # (or loaded from the cache) without a call
    import numba

    vec = np.zeros(n)
    args = (vec,) * 7 + (np.zeros(3, dtype=np.int64), np.zeros((3, n)), np.zeros((3, n, p)),
                         vec) + rest
    kernel.step_model.compile(tuple(numba.typeof(a) for a in args))
