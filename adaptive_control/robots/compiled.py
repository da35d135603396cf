"""Compiled regressors of a URDF arm: a symbolic RNEA in CasADi, generated as C.

:class:`~adaptive_control.robots.urdf.UrdfModel` evaluates ``Y_a``, ``Y_1`` and ``Y_2``
through Pinocchio (3, 1 and 3 calls of ``computeJointTorqueRegressor`` and Python glue, about
80 us together on a 7-joint arm). This module builds the same three base regressors once as
straight-line C code and calls it through ctypes (a few microseconds each).

What is generated
-----------------
From the loaded ``pin.Model`` (joint placements, parents, motion subspaces; Pinocchio's
CasADi bindings are not in the ``pin`` wheel) a recursive Newton-Euler pass is written in
CasADi ``SX`` that is linear in the standard parameters ``pi_b = (m, m c, I_O)`` of every
body (Pinocchio's ``Inertia.toDynamicParameters`` order), so each body force is ``f_b =
A_b(v_b, a_b) pi_b`` with ``A_b`` the exact Jacobian of ``I(pi_b) a_b + v_b x* I(pi_b) v_b``
(a 6 x 10 block, free of ``pi_b``). The backward pass carries these blocks to the joints and
gives the rigid-body regressor ``Yrb(q, v, a)`` of ``Yrb theta = H(q) a + C(q, v) v + g(q)``
(``Yrb0`` without gravity), the same matrix as Pinocchio's ``computeJointTorqueRegressor``.
Continuous joints take the angle ``q`` (their ``cos q``, ``sin q`` are computed inside).

The three regressors are then, exactly (automatic differentiation, no finite difference;
the module docstring of :mod:`.urdf` defines them):

- ``Y_a = Yrb(q, 0, q_r_ddot) + B(q_dot, q_r_dot)`` (27), with ``B(v, w) = 1/2 d/dv [Yrb0(q,
  v, 0)] w`` (``casadi.jtimes``, forward mode): the symmetric bilinear form whose quadratic
  form is ``C(q, v) v``, i.e. the Christoffel ``C(q, q_dot) q_r_dot`` that :mod:`.urdf` gets by
  polarisation;
- ``Y_1 = Yrb0(q, 0, q_dot)`` (``H q_dot``);
- ``Y_2 = Yrb(q, q_dot, 0) - d/dq [Yrb0(q, 0, u)] q_dot |_(u = q_dot)`` (``C v + g - H_dot v``
  with ``H_dot = C + C^T``, so ``-C^T v + g``; :mod:`.urdf`'s ``y2='exact'``);

plus the friction columns as :mod:`.urdf` adds them (viscous ``q_r_dot_j`` / 0 / ``q_dot_j``,
Coulomb ``sgn_c(q_dot_j, v_c)`` / 0 / the same, with ``sgn_c = tanh(v / v_c)`` or the exact
sign when ``v_c = 0``), ``split_gravity``'s gravity columns, and the projection on the model's
base parameters: the independent columns ``ind`` of ``Y_full`` in their order, i.e. what
``UrdfModel._base`` takes with the index array of ``UrdfModel._index_base`` (an aligned
model's ``T^-1`` is applied by :class:`~.urdf.UrdfModel` after the call).

Each regressor is one CasADi function whose output is ``Y^T`` (dense, column-major), i.e. ``Y``
``n x p`` in C (row-major) order. :class:`CompiledRegressors` calls them through flat C
wrappers that this module generates next to CasADi's code::

    void ac_Y_a(const double *q, const double *q_dot, const double *q_r_dot,
                const double *q_r_ddot, double *out);      /* out: n * p doubles */
    void ac_Y_1(const double *q, const double *q_dot, double *out);
    void ac_Y_2(const double *q, const double *q_dot, double *out);

(the work arrays are on the stack: the functions are reentrant and thread-safe).

Calling them from numba
-----------------------
:attr:`CompiledRegressors.addresses` holds the three function addresses and
:attr:`CompiledRegressors.ctypes_functions` ctypes function objects of them (every argument
``c_void_p``). A kernel cached on disk cannot hold a ctypes function (its address is a
constant of the compiled code, another in the next process): pass the address as data and call
it with :func:`adaptive_control.jit.call_address`, the arguments the data pointers of
contiguous float64 arrays (:func:`adaptive_control.jit.pointer`), as
:func:`adaptive_control.laws.arteaga_tang_compiled_kernel.step_model` does::

    from adaptive_control.jit import call_address, njit, pointer
    fn = np.array([model.compiled.addresses['Y_a']], dtype=np.int64)

    @njit
    def kernel(fn, q, v, w, a, out):                   # out: (n, p) C-contiguous float64
        call_address(fn[0], (pointer(q, 0), pointer(v, 0), pointer(w, 0), pointer(a, 0),
                             pointer(out, 0)))

(an aligned model's ``T^-1`` is applied by the model after the call:
:attr:`~.urdf.UrdfModel.regressor_functions` is None for it).

Building and the cache
----------------------
Generating the code takes a few seconds; compiling it with ``$CC`` (default ``cc``, at
:data:`OPT_FLAGS`) about 5-20 s for a 7-joint arm. The shared library is cached on disk and
reused by every later process: its name is the sha256 of the URDF text, the base-parameter
selection, ``v_c``, the friction, gravity and ``split_gravity`` options, the CasADi version,
:data:`GENERATOR_VERSION` and the compiler command (:func:`cache_key`). The cache lives where
the numba kernels' cache does (:mod:`adaptive_control.jit`: numba's ``cache=True``): under
``$NUMBA_CACHE_DIR`` when that is set, else in the installed package's ``__pycache__``, else
(not writable) in the user's cache directory (:func:`cache_dir`). A build writes to a
temporary name and renames it (atomic), under a file lock, so two processes building the same
arm at once build it once; a checksum file next to the library is checked before each load,
so a truncated or corrupted library is rebuilt, never loaded. After loading, the three
regressors are compared with the Pinocchio path at one random state.

When CasADi is missing, no C compiler works, or the build fails, :func:`compile_for` returns
``None`` and warns once (one line: why), and the model keeps the Pinocchio path. A build logs
one line first (``compiling regressors for <robot>, ~N s``) on the logger of this module
(printed on stderr when logging is not configured).
"""
from __future__ import annotations

import ctypes
import fcntl
import hashlib
import json
import logging
import os
import shlex
import subprocess
import sys
import tempfile
import time
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from . import SHIPPED_URDFS, shipped_urdf
from .base import DEFAULT_GRAVITY

#: bump when the generated code changes (part of the cache key)
GENERATOR_VERSION = 1
#: optimisation flags of the C compiler (see benchmarks/bench_regressors.py for the choice)
OPT_FLAGS = ('-O1',)
#: environment variable naming the C compiler (the usual one), default ``cc``
CC_ENV = 'CC'
#: the three regressors, in the order of the generated functions
NAMES = ('Y_a', 'Y_1', 'Y_2')
#: relative agreement with the Pinocchio path required of a loaded library (one state)
SELF_CHECK_TOL = 1e-7

_log = logging.getLogger(__name__)
#: loaded libraries of this process, by cache key (a library is never unloaded)
_LOADED: dict = {}


# --- where, and under which name ---------------------------------------------------------------

def cache_dir() -> Path:
    """Return the directory of the compiled regressors (created if needed).

    The numba kernels' rule (:mod:`adaptive_control.jit`): ``$NUMBA_CACHE_DIR/adaptive_control/
    regressors`` when ``NUMBA_CACHE_DIR`` is set; else ``__pycache__/regressors`` next to this
    module (in the installed package); else, when that is not writable, ``$XDG_CACHE_HOME``
    (default ``~/.cache``) ``/adaptive_control/regressors``.
    """
    env = os.environ.get('NUMBA_CACHE_DIR')
    if env:
        candidates = [Path(env) / 'adaptive_control' / 'regressors']
    else:
        user = Path(os.environ.get('XDG_CACHE_HOME') or Path.home() / '.cache')
        candidates = [Path(__file__).resolve().parent / '__pycache__' / 'regressors',
                      user / 'adaptive_control' / 'regressors']
    for path in candidates:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(path, os.W_OK | os.X_OK):
            return path
    raise OSError(f'no writable cache directory for the compiled regressors (tried '
                  f'{", ".join(str(p) for p in candidates)})')


def compiler() -> list:
    """Return the C compiler command (``$CC``, default ``cc``) as a list of words."""
    return shlex.split(os.environ.get(CC_ENV, '').strip() or 'cc')


def _spec(model) -> dict:
    """Everything of ``model`` (a :class:`~.urdf.UrdfModel`) the generated code depends on."""
    return {
        'urdf': model.urdf,
        'n': int(model.n),
        'p': int(len(model.ind)),
        'ind_rb': [int(k) for k in model._ind_rb],
        'fv_cols': None if model._fv_cols is None else [int(k) for k in model._fv_cols],
        'fc_cols': None if model._fc_cols is None else [int(k) for k in model._fc_cols],
        'gcols': [int(k) for k in model._gcols],
        'v_c': float(model.v_c),
        'friction': bool(model.friction),
        'split_gravity': bool(model.split_gravity),
        'gravity': [float(g) for g in model.gravity],
    }


def cache_key(model) -> str:
    """Return the sha256 (hex) naming ``model``'s compiled regressors in :func:`cache_dir`."""
    doc = dict(_spec(model), casadi=_casadi_version(), generator=GENERATOR_VERSION,
               cc=compiler(), flags=list(OPT_FLAGS))
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


# --- the symbolic model --------------------------------------------------------------------------

def _skew(ca, x):
    return ca.vertcat(ca.horzcat(0, -x[2], x[1]), ca.horzcat(x[2], 0, -x[0]),
                      ca.horzcat(-x[1], x[0], 0))


def _joint_axes(pin_model):
    """Per joint (1..nb): ``('R' | 'P', unit axis)`` from Pinocchio's motion subspace ``S``."""
    import pinocchio as pin

    out = []
    for i in range(1, pin_model.njoints):
        jm = pin_model.joints[i]
        jd = jm.createData()
        jm.calc(jd, pin.neutral(pin_model)[jm.idx_q:jm.idx_q + jm.nq])
        S = np.asarray(jd.S).reshape(6)                      # (linear, angular)
        lin, ang = S[:3], S[3:]
        if np.linalg.norm(ang) > 0.0 and np.linalg.norm(lin) == 0.0:
            out.append(('R', ang / np.linalg.norm(ang), float(np.linalg.norm(ang))))
        elif np.linalg.norm(lin) > 0.0 and np.linalg.norm(ang) == 0.0:
            out.append(('P', lin / np.linalg.norm(lin), float(np.linalg.norm(lin))))
        else:
            raise ValueError(f'joint {pin_model.names[i]!r}: motion subspace {S.tolist()} is '
                             'neither a rotation nor a translation')
    return out


def _rnea_regressor(ca, pin_model, axes, q, v, a, gravity):
    """Return ``Yrb(q, v, a)`` (``n x 10 nb`` SX): RNEA linear in the standard parameters.

    Spatial vectors in Pinocchio's convention (linear part first) in each joint's frame;
    ``gravity`` a 3-vector or None (``Yrb0``).
    """
    nb = pin_model.njoints - 1
    pis = ca.SX.sym('pi', 10)
    m, h = pis[0], pis[1:4]
    inertia = ca.vertcat(ca.horzcat(pis[4], pis[5], pis[7]), ca.horzcat(pis[5], pis[6], pis[8]),
                         ca.horzcat(pis[7], pis[8], pis[9]))

    def body_force(vl, va, al, aa):
        """``I(pi) a + v x* I(pi) v``, its Jacobian in ``pi`` (6 x 10, free of ``pi``)."""
        pl = m * vl - ca.cross(h, va)                       # momentum (linear, angular)
        pa = ca.mtimes(inertia, va) + ca.cross(h, vl)
        fl = m * al - ca.cross(h, aa) + ca.cross(va, pl)
        fa = ca.mtimes(inertia, aa) + ca.cross(h, al) + ca.cross(va, pa) + ca.cross(vl, pl)
        return ca.jacobian(ca.vertcat(fl, fa), pis)

    zero3 = ca.SX.zeros(3)
    rot, pos, vel, acc, sub = {}, {}, {}, {}, {}
    g0 = zero3 if gravity is None else -ca.DM(np.asarray(gravity, dtype=float))
    vel[0], acc[0] = (zero3, zero3), (g0, zero3)
    for i in range(1, nb + 1):
        kind, u, _ = axes[i - 1]
        pl = pin_model.jointPlacements[i]
        r0 = ca.DM(np.asarray(pl.rotation))
        p0 = ca.DM(np.asarray(pl.translation))
        qi, vi, ai = q[i - 1], v[i - 1], a[i - 1]
        ud = ca.DM(u)
        if kind == 'R':
            k = _skew(ca, ud)
            rj = ca.DM.eye(3) + ca.sin(qi) * k + (1 - ca.cos(qi)) * ca.mtimes(k, k)
            rot[i], pos[i] = ca.mtimes(r0, rj), p0
            s_l, s_a = zero3, ud
        else:
            rot[i], pos[i] = r0, p0 + ca.mtimes(r0, ud) * qi
            s_l, s_a = ud, zero3
        par = pin_model.parents[i]
        rt = rot[i].T
        # motion from the parent's frame: w' = R^T w, v' = R^T (v - p x w)
        pvl, pva = vel[par]
        pal, paa = acc[par]
        vl = ca.mtimes(rt, pvl - ca.cross(pos[i], pva)) + s_l * vi
        va = ca.mtimes(rt, pva) + s_a * vi
        al = ca.mtimes(rt, pal - ca.cross(pos[i], paa)) + s_l * ai
        aa = ca.mtimes(rt, paa) + s_a * ai
        # + v x (S qd): (w x sl + vl x sa, w x sa) qd
        al = al + (ca.cross(va, s_l) + ca.cross(vl, s_a)) * vi
        aa = aa + ca.cross(va, s_a) * vi
        vel[i], acc[i] = (vl, va), (al, aa)
        sub[i] = {i: body_force(vl, va, al, aa)}         # body -> 6 x 10 block in frame i
    rows = [[ca.SX.zeros(1, 10) for _ in range(nb)] for _ in range(nb)]
    for i in range(nb, 0, -1):
        kind, u, _ = axes[i - 1]
        ud = ca.DM(u)
        sel = ca.horzcat(ud.T, ca.DM.zeros(1, 3)) if kind == 'P' else \
            ca.horzcat(ca.DM.zeros(1, 3), ud.T)
        for b, blk in sub[i].items():
            rows[i - 1][b - 1] = ca.mtimes(sel, blk)
        par = pin_model.parents[i]
        if par == 0:
            continue
        # force to the parent's frame: f' = R f, n' = R n + p x (R f)
        r, p = rot[i], pos[i]
        for b, blk in sub[i].items():
            fl = ca.mtimes(r, blk[0:3, :])
            fa = ca.mtimes(r, blk[3:6, :]) + ca.mtimes(_skew(ca, p), fl)
            moved = ca.vertcat(fl, fa)
            sub[par][b] = sub[par][b] + moved if b in sub[par] else moved
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])


def _functions(model):
    """Return the three CasADi functions of ``model``'s base regressors (outputs ``Y^T``)."""
    import casadi as ca

    pm = model.pin_model
    n = model.n
    axes = _joint_axes(pm)
    q, v, w, a = (ca.SX.sym(nm, n) for nm in ('q', 'q_dot', 'q_r_dot', 'q_r_ddot'))
    z = ca.SX.zeros(n)
    grav = None if model.split_gravity else model.gravity

    def rb(qq, vv, aa, g):
        return _rnea_regressor(ca, pm, axes, qq, vv, aa, g)

    quad = rb(q, v, z, None)                                # C(q, v) v, as Yrb0(q, v, 0)
    bil = 0.5 * ca.reshape(ca.jtimes(ca.vec(quad), v, w), quad.shape)
    y_a = rb(q, z, a, grav) + bil
    y_1 = rb(q, z, v, None)
    hdot_v = ca.reshape(ca.jtimes(ca.vec(y_1), q, v), y_1.shape)
    y_2 = rb(q, v, z, grav) - hdot_v
    spec = _spec(model)
    if model.split_gravity:
        gcols = spec['gcols']
        gr = rb(q, z, z, model.gravity)
        g_cols = ca.horzcat(*[gr[:, k] for k in gcols])
        y_a = ca.horzcat(y_a, g_cols)
        y_1 = ca.horzcat(y_1, ca.SX.zeros(n, len(gcols)))
        y_2 = ca.horzcat(y_2, g_cols)
    if model.v_c > 0.0:
        sgn = ca.tanh(v / model.v_c)
    else:
        sgn = ca.sign(v)

    def base(rbm, fv, fc):
        cols = [rbm[:, k] for k in spec['ind_rb']]
        if model.friction:
            extra = [None] * (2 * n)
            for j in range(n):
                cv, cc = ca.SX.zeros(n), ca.SX.zeros(n)
                cv[j] = fv[j]
                cc[j] = fc[j]
                extra[j], extra[n + j] = cv, cc
            order = {c: extra[j] for j, c in enumerate(spec['fv_cols'] + spec['fc_cols'])}
            cols = cols + [None] * (2 * n)
            for c, col in order.items():
                cols[c] = col
        yb = ca.horzcat(*cols)
        if yb.shape != (n, spec['p']):
            raise AssertionError(f'generated regressor is {yb.shape}, expected {(n, spec["p"])}')
        return ca.densify(yb.T)

    outs = {'Y_a': (base(y_a, w, sgn), [q, v, w, a]),
            'Y_1': (base(y_1, z, z), [q, v]),
            'Y_2': (base(y_2, v, sgn), [q, v])}
    return {nm: ca.Function(f'ac_cg_{nm}', args, [ca.cse(out)])
            for nm, (out, args) in outs.items()}


def generate_c(model) -> str:
    """Return the C source of ``model``'s regressors: CasADi's code and the flat wrappers."""
    import casadi as ca

    funcs = _functions(model)
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            gen = ca.CodeGenerator('ac_regressors.c', {'with_header': False,
                                                       'casadi_real': 'double',
                                                       'casadi_int': 'long long int'})
            for f in funcs.values():
                gen.add(f)
            gen.generate()
            text = Path(tmp, 'ac_regressors.c').read_text()
        finally:
            os.chdir(cwd)
    wrap = ['', '/* flat wrappers (adaptive_control.robots.compiled) */']
    params = {'Y_a': ('q', 'q_dot', 'q_r_dot', 'q_r_ddot'), 'Y_1': ('q', 'q_dot'),
              'Y_2': ('q', 'q_dot')}
    for nm, f in funcs.items():
        args = params[nm]
        sig = ', '.join(f'const double *{x}' for x in args)
        wrap += [f'void ac_{nm}({sig}, double *out) {{',
                 f'  const double *arg[{max(f.sz_arg(), len(args))}] = {{{", ".join(args)}}};',
                 f'  double *res[{max(f.sz_res(), 1)}] = {{out}};',
                 f'  long long int iw[{max(f.sz_iw(), 1)}];',
                 f'  double w[{max(f.sz_w(), 1)}];',
                 f'  ac_cg_{nm}(arg, res, iw, w, 0);',
                 '}']
    # one-pointer forms for Python (ctypes costs ~0.15 us per argument): buffer
    # [q | q_dot | q_r_dot | q_r_ddot | Y_a | Y_1 | Y_2]
    n, p = model.n, len(model.ind)
    offsets = {'Y_a': 4 * n, 'Y_1': 4 * n + n * p, 'Y_2': 4 * n + 2 * n * p}
    for nm, args in params.items():
        ptrs = ', '.join(f'buf + {k * n}' for k in range(len(args)))
        wrap.append(f'void ac_{nm}_buf(double *buf) {{ ac_{nm}({ptrs}, buf + {offsets[nm]}); }}')
    # for benchmarks: the C cost alone (reps calls of regressor `which` = 0, 1, 2)
    wrap += ['void ac_repeat(int which, long reps, double *buf) {',
             '  for (long r = 0; r < reps; ++r) {',
             '    if (which == 0) ac_Y_a_buf(buf);',
             '    else if (which == 1) ac_Y_1_buf(buf);',
             '    else ac_Y_2_buf(buf);',
             '  }',
             '}']
    wrap.append(f'int ac_shape(int i) {{ return i == 0 ? {model.n} : {len(model.ind)}; }}')
    return text + '\n'.join(wrap) + '\n'


# --- building and loading -----------------------------------------------------------------------

def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, 'rb') as f:
        for chunk in iter(lambda: f.read(1 << 20), b''):
            h.update(chunk)
    return h.hexdigest()


@contextmanager
def _file_lock(path: Path):
    with open(path, 'a+') as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _paths(root: Path, key: str):
    return root / f'{key}.so', root / f'{key}.sha256', root / f'{key}.lock'


def _load(root: Path, key: str, n: int, p: int):
    """Return the library of ``key`` if on disk, intact (checksum) and ``n x p``, else None."""
    so, digest, _ = _paths(root, key)
    try:
        expected = digest.read_text().strip()
        if not so.is_file() or _sha256_file(so) != expected:
            return None
        lib = ctypes.CDLL(str(so))
        shape = lib.ac_shape
        shape.restype, shape.argtypes = ctypes.c_int, [ctypes.c_int]
        if (shape(0), shape(1)) != (n, p):
            return None
        for nm in NAMES:                      # every entry point (AttributeError if absent)
            getattr(lib, f'ac_{nm}')
            getattr(lib, f'ac_{nm}_buf')
        lib.ac_repeat
    except (OSError, AttributeError):
        return None
    return lib


def estimated_build_seconds(n: int) -> float:
    """Return a rough build time (s) of an arm of ``n`` joints (generate, compile)."""
    return 2.0 + 0.2 * n * n


def _say(message: str):
    """Log ``message`` (INFO); on stderr when logging is not configured."""
    if _log.hasHandlers():
        _log.info(message)
    else:
        print(f'[adaptive_control] {message}', file=sys.stderr, flush=True)


def _build(model, root: Path, key: str) -> dict:
    """Generate, compile and install ``key``'s library (under its lock); return timings."""
    so, digest, _ = _paths(root, key)
    _say(f'compiling regressors for {model.name} ({model.n} joints, {len(model.ind)} base '
         f'parameters), ~{estimated_build_seconds(model.n):.0f} s')
    t0 = time.perf_counter()
    source = generate_c(model)
    t1 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix=f'.{key[:16]}.', dir=root))
    try:
        c_file = tmp / 'regressors.c'
        c_file.write_text(source)
        out = tmp / 'regressors.so'
        cmd = compiler() + list(OPT_FLAGS) + ['-shared', '-fPIC', '-o', str(out), str(c_file),
                                              '-lm']
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        except (OSError, subprocess.SubprocessError) as exc:
            raise RuntimeError(f'the C compiler {cmd[0]!r} cannot run ({exc})') from None
        if proc.returncode != 0 or not out.is_file():
            err = ' '.join(proc.stderr.split())[:300]
            raise RuntimeError(f'the C compiler {cmd[0]!r} failed (exit {proc.returncode}'
                               f'{": " + err if err else ""})')
        sha = _sha256_file(out)
        tmp_digest = tmp / 'sha256'
        tmp_digest.write_text(sha + '\n')
        os.replace(out, so)
        os.replace(tmp_digest, digest)
    finally:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
    t2 = time.perf_counter()
    return {'generate_s': t1 - t0, 'compile_s': t2 - t1, 'c_bytes': len(source)}


class CompiledRegressors:
    """The compiled ``Y_a``, ``Y_1``, ``Y_2`` of one model (base parameters, ``n x p``).

    Made by :func:`compile_for`. Each call copies its inputs into preallocated buffers, calls
    the C function and returns a new array (a copy of the output buffer), so results are never
    shared between calls; :meth:`clone` gives an object with its own buffers (for a copy of
    the model).

    Attributes
    ----------
    key : str
        The cache key (:func:`cache_key`).
    path : pathlib.Path
        The shared library.
    addresses : dict
        ``'Y_a'``, ``'Y_1'``, ``'Y_2'`` -> address (int) of the flat C function.
    ctypes_functions : dict
        The same as ctypes function objects (arguments ``c_void_p``, no result).
    build : dict or None
        ``generate_s``, ``compile_s``, ``c_bytes`` when this process built the library.
    """

    def __init__(self, lib, key: str, path: Path, n: int, p: int, build=None):
        self._lib, self.key, self.path, self.n, self.p, self.build = lib, key, path, n, p, build
        proto = {'Y_a': ctypes.CFUNCTYPE(None, *[ctypes.c_void_p] * 5),
                 'Y_1': ctypes.CFUNCTYPE(None, *[ctypes.c_void_p] * 3),
                 'Y_2': ctypes.CFUNCTYPE(None, *[ctypes.c_void_p] * 3)}
        self.addresses = {nm: ctypes.cast(getattr(lib, f'ac_{nm}'), ctypes.c_void_p).value
                          for nm in NAMES}
        self.ctypes_functions = {nm: proto[nm](self.addresses[nm]) for nm in NAMES}
        # PYFUNCTYPE: the call keeps the GIL, as Pinocchio's bindings do; a CFUNCTYPE call
        # would release it for ~2 us and then wait for it behind any other Python thread (up
        # to the 5 ms switch interval: a latency spike in a node's 1 kHz loop)
        one = ctypes.PYFUNCTYPE(None, ctypes.c_void_p)
        self._fa, self._f1, self._f2 = (
            one(ctypes.cast(getattr(lib, f'ac_{nm}_buf'), ctypes.c_void_p).value) for nm in NAMES)
        # [q | q_dot | q_r_dot | q_r_ddot | Y_a | Y_1 | Y_2], the layout of ac_*_buf
        self._buf = np.zeros(4 * n + 3 * n * p)
        self._ptr = self._buf.ctypes.data
        self._q, self._v, self._w, self._a = (self._buf[k * n:(k + 1) * n] for k in range(4))
        self._ya, self._y1, self._y2 = (
            self._buf[4 * n + k * n * p:4 * n + (k + 1) * n * p].reshape(n, p) for k in range(3))

    def __reduce__(self):
        # pickle / deepcopy: the library is found again by its key (and loaded if need be)
        return (_reload, (self.key, str(self.path), self.n, self.p))

    def clone(self) -> 'CompiledRegressors':
        """Return the same functions with buffers of their own."""
        return CompiledRegressors(self._lib, self.key, self.path, self.n, self.p, self.build)

    def c_seconds(self, name: str, reps: int = 20, batches: int = 500) -> float:
        """Median seconds per call of regressor ``name`` in C alone (for benchmarks).

        ``batches`` loops in C of ``reps`` calls each; the median batch (short batches, so
        that a loaded machine's preemption hits few of them).
        """
        fn = self._lib.ac_repeat
        fn.restype, fn.argtypes = None, [ctypes.c_int, ctypes.c_long, ctypes.c_void_p]
        which, ptr, clock = NAMES.index(name), self._ptr, time.perf_counter_ns
        times = []
        for _ in range(batches):
            t0 = clock()
            fn(which, reps, ptr)
            times.append(clock() - t0)
        return float(np.median(times)) * 1e-9 / reps

    def Y_a(self, q, q_dot, q_r_dot, q_r_ddot) -> np.ndarray:  # noqa: N802 (the paper's Y_a)
        """``Y_a`` (27): ``H q_r_ddot + C(q, q_dot) q_r_dot + g + D q_r_dot + f_c``."""
        self._q[:] = q
        self._v[:] = q_dot
        self._w[:] = q_r_dot
        self._a[:] = q_r_ddot
        self._fa(self._ptr)
        return self._ya.copy()

    def Y_1(self, q, q_dot) -> np.ndarray:  # noqa: N802 (the paper's Y_1)
        """``Y_1 theta = H(q) q_dot``."""
        self._q[:] = q
        self._v[:] = q_dot
        self._f1(self._ptr)
        return self._y1.copy()

    def Y_2(self, q, q_dot) -> np.ndarray:  # noqa: N802 (the paper's Y_2)
        """``Y_2 theta = -C(q, q_dot)^T q_dot + g + D q_dot + f_c``, exact."""
        self._q[:] = q
        self._v[:] = q_dot
        self._f2(self._ptr)
        return self._y2.copy()


def _reload(key: str, path: str, n: int, p: int) -> CompiledRegressors:
    """Return the regressors of ``key`` from this process or from ``path`` (unpickling)."""
    if key in _LOADED:
        lib, so, _ = _LOADED[key]
        return CompiledRegressors(lib, key, so, n, p)
    so = Path(path)
    lib = _load(so.parent, key, n, p)
    if lib is None:
        raise RuntimeError(f'compiled regressors {so} are missing or damaged')
    _LOADED[key] = (lib, so, None)
    return CompiledRegressors(lib, key, so, n, p)


def _casadi_version() -> str | None:
    """Return the installed version of CasADi, or None when it is not installed.

    Read from the package's metadata: loading a cached library never imports CasADi.
    """
    from importlib import metadata

    try:
        return metadata.version('casadi')
    except metadata.PackageNotFoundError:
        return None


def available() -> str | None:
    """Return None if regressors can be compiled here, else why not (one phrase)."""
    if _casadi_version() is None:
        return 'casadi is not installed'
    return None


def _self_check(model, compiled) -> float:
    """Largest relative difference to the Pinocchio path at one random state."""
    rng = np.random.default_rng(12345)
    q, v, w, a = model._sample_states(rng, 1)[0]
    saved, model._compiled = model._compiled, None
    y2 = model.y2
    try:
        model.y2 = 'exact'
        ref = [model.Y_a(q, v, w, a), model.Y_1(q, v), model.Y_2(q, v)]
    finally:
        model.y2 = y2
        model._compiled = saved
    got = [compiled.Y_a(q, v, w, a), compiled.Y_1(q, v), compiled.Y_2(q, v)]
    if model._T_inv is not None:
        got = [g @ model._T_inv for g in got]
    return max(float(np.abs(g - r).max()) / max(1.0, float(np.abs(r).max()))
               for g, r in zip(got, ref))


def compile_for(model, build: bool = True) -> CompiledRegressors | None:
    """Return the compiled regressors of ``model`` (a :class:`~.urdf.UrdfModel`), or None.

    Loads them from the cache (:func:`cache_dir`), or, when ``build`` is True and they are not
    there (or the file there is damaged), builds them (logging one line first). None when
    ``build`` is False and nothing valid is cached (silently), or when CasADi is missing, the
    compiler fails or the result disagrees with the Pinocchio path (then a ``RuntimeWarning``
    of one line says why; the model then keeps the Pinocchio path).
    """
    why = available()
    if why is not None:
        if build:
            _fallback(model, why)
        return None
    n, p = int(model.n), int(len(model.ind))
    try:
        key = cache_key(model)
        if key in _LOADED:
            lib, path, timings = _LOADED[key]
            return CompiledRegressors(lib, key, path, n, p)
        root = cache_dir()
        so, _, lock = _paths(root, key)
        timings = None
        lib = _load(root, key, n, p)
        if lib is None:
            if not build:
                return None
            with _file_lock(lock):
                lib = _load(root, key, n, p)          # another process may have built it
                if lib is None:
                    timings = _build(model, root, key)
                    lib = _load(root, key, n, p)
            if lib is None:
                raise RuntimeError(f'the library built at {so} does not load')
        compiled = CompiledRegressors(lib, key, so, n, p, timings)
        err = _self_check(model, compiled)
        if not err <= SELF_CHECK_TOL:
            raise RuntimeError(f'{so} disagrees with the Pinocchio path (relative {err:.3g})')
    except (ImportError, OSError, RuntimeError, ValueError) as exc:
        if build:
            _fallback(model, str(exc))
        return None
    _LOADED[key] = (lib, so, timings)
    return compiled


def _fallback(model, why: str):
    warnings.warn(f'{model.source}: compiled regressors unavailable ({why}); using the '
                  'Pinocchio path', RuntimeWarning, stacklevel=4)


def is_shipped(model) -> bool:
    """Return True if ``model`` is a shipped arm as shipped.

    Its URDF text is one of ``robots/data/*.urdf`` and its options are those
    :func:`~.build_regressors.build_shipped` builds with (the defaults of
    :class:`~.urdf.UrdfModel`: friction, default gravity and ``v_c``, no ``split_gravity``,
    no ``zero_params``).
    """
    defaults = (model.friction and not model.split_gravity and not model.zero_params
                and model.v_c == 1e-3 and tuple(model.gravity) == DEFAULT_GRAVITY)
    text = str(model.urdf).strip()
    return defaults and any(text == shipped_urdf(name).read_text().strip()
                            for name in SHIPPED_URDFS)


def choose(model, option: str) -> CompiledRegressors | None:
    """Return the compiled regressors ``model``'s option ``regressors`` asks for, or None.

    ``'compiled'``: :func:`compile_for` (build if needed); ``'auto'``: the cached library if
    there is one; else a build only for a shipped arm as shipped (:func:`is_shipped`, what
    ``run.sh`` builds at set-up); else None (Pinocchio, silently). So a test or a tool that
    makes many models of new URDFs (or of a shipped one with other options) never waits for
    a compiler unless it asks.
    """
    if option == 'compiled':
        return compile_for(model, build=True)
    if option == 'auto':
        if available() is not None:
            return None
        return compile_for(model, build=is_shipped(model))
    return None
