"""Robot models from a URDF, through Pinocchio: :class:`UrdfModel`.

A URDF gives a fixed-base kinematic tree of revolute, continuous and prismatic joints (fixed
joints are merged into their parent body by Pinocchio). Its dynamics (1) are linear in the 10
standard parameters of each moving body and in two friction parameters per joint::

    Y_full(q, q_dot, q_r_dot, q_r_ddot) theta_full = H q_r_ddot + C(q, q_dot) q_r_dot + g(q)
                                                   + D q_r_dot + f_c(q_dot)

Columns of ``Y_full``, in this order:

- rigid body: per moving body (Pinocchio's joint order) ``m, mx, my, mz, Ixx, Ixy, Iyy, Ixz,
  Iyz, Izz`` (Pinocchio's ``Inertia.toDynamicParameters``: mass, first moment ``m c`` and the
  inertia about the *joint frame's origin*, in the joint frame; a body is the joint's child link
  plus every link attached to it by fixed joints), named ``<child link>.<param>``, from
  ``pinocchio.computeJointTorqueRegressor``;
- friction (``friction=True``): per joint a viscous column ``<joint>.f_v`` (N m s/rad, row j =
  ``q_r_dot_j``) and a Coulomb column ``<joint>.f_c`` (N m, row j = ``sgn_c(q_dot_j, v_c)``);
  nominal values from the joint's ``<dynamics damping friction>`` (0 if absent). Prismatic
  joints: N s/m and N.

Reduction to base (identifiable) parameters
-------------------------------------------
Many standard parameters do not act on the torques at all or act only in fixed combinations,
so ``Y_full^T Y_full`` is singular for every motion and the law's ``Z`` could never become
positive definite. The model therefore works in *base parameters*:

1. ``Y_full`` is stacked at ``n_samples`` random states (``q`` uniform in the joint's position
   limits, or in ``[-pi, pi]`` where a limit is infinite; ``q_dot``, ``q_r_ddot`` standard
   normal; ``q_r_dot = q_dot``), with a fixed ``seed`` (deterministic by default);
2. each column is divided by its norm (``W = Y_full S^-1``), except a column whose norm is
   below ``base_tol`` times the largest: it is zero up to rounding in the URDF (an ``rpy`` of
   ``-1.57079632679`` for ``-pi/2`` leaves terms of ``5e-12`` that are structurally absent,
   as in the shipped Panda) and keeps the largest norm as its scale, so it is dropped below;
3. the rank: pivoted QR ``W P = Q R`` (``scipy.linalg.qr(..., pivoting=True)``), ``r`` = the
   number of ``|R_ii| > base_tol |R_00|`` (relative tolerance, default ``1e-8``: with random
   states the structurally independent columns have ``|R_ii| / |R_00|`` well above ``1e-6``
   and the dependent ones are at the rounding level, ``~1e-15``; the gap is kept in
   :attr:`UrdfModel.reduction`);
4. which columns: going through ``W`` in its column order, a column is independent (``ind``)
   when its residual after projection on the independent columns before it has a norm above
   ``base_tol`` (Gram-Schmidt, i.e. QR without pivoting as in Gautier's numerical method);
   this must find exactly ``r`` columns (else a ValueError). The choice depends on the column
   order only, not on the random states (the pivots of step 3 do), so the base parameters and
   their names are the same for every ``seed`` and ``n_samples``; earlier bodies absorb later
   ones (``link1.Iyy`` takes ``l1^2 link2.m``). ``dep`` = the other columns, ``K_s`` the
   least-squares solution of ``W_ind K_s = W_dep`` (the ``R11^-1 R12`` of that QR) with
   entries at the rounding level set to 0 (``|K_s| < 64 eps / (|R_rr| / |R_00|)``, the
   accuracy of that least-squares solution for the conditioning the pivoted QR shows; a
   larger cut, such as ``base_tol``, drops real coefficients: an ``rpy`` of ``-1.5708``
   instead of ``-pi/2`` moves dependencies by ``1e-9`` .. ``1e-6``, and dropping those left
   ``Y_b theta_b`` off by ``1e-7`` .. ``1e-5`` of the torque), unscaled to ``K = S_ind^-1 K_s
   S_dep``, so that ``Y_full[:, dep] = Y_full[:, ind] K``;
5. base parameters ``theta_b = theta_full[ind] + K theta_full[dep]`` and the base regressor
   ``Y_b = Y_full[:, ind]``, so ``Y_full theta_full = Y_b theta_b`` for every ``theta_full``;
6. verified on fresh random states (another stream of the same seed), for ``Y_a``, ``Y_1``
   and ``Y_2`` stacked: every dependent column, ``||w_dep_j - W_ind K_s e_j|| <= base_tol
   ||w_dep_j||``, and the nominal torques, ``||Y_full theta_full - Y_b theta_b|| <= base_tol
   ||Y_full theta_full||`` (else a ValueError; the errors are in :attr:`UrdfModel.reduction`,
   ``1e-12`` or below on the shipped Panda and on rounded-angle chains).

A base parameter is named after its leading standard parameter (the independent column it
keeps), e.g. ``link2.Iyy`` for ``Iyy`` of link 2 plus the multiples of the dependent parameters
it absorbs (the column of :attr:`UrdfModel.K`; :meth:`UrdfModel.base_expression` writes it
out); its unit is that of its kind (kg, kg m, kg m^2, or the friction units). ``ind`` is kept
in the order of ``Y_full`` (bodies, then friction).

The regressors (all ``n x p`` in base parameters)
-------------------------------------------------
Write ``Yrb(q, v, a)`` for Pinocchio's rigid-body regressor, ``Yrb theta = H(q) a + C(q, v) v +
g(q)``, and ``Yrb0`` for the same with gravity switched off (a second Pinocchio model).

- ``Y_a`` (27): ``C(q, v) w`` with Christoffel symbols, ``(C(q, v) w)_i = sum_jk Gamma_ijk v_j
  w_k`` with ``Gamma_ijk = Gamma_ikj``, is a *symmetric* bilinear form ``B(v, w)`` whose
  quadratic form is ``B(v, v) = C(q, v) v = Yrb0(q, v, 0) theta``. Polarisation,
  ``B(v, w) = [B(v + w, v + w) - B(v - w, v - w)] / 4``, gives::

      Y_a_rb = Yrb(q, 0, q_r_ddot) + [Yrb(q, q_dot + q_r_dot, 0) - Yrb(q, q_dot - q_r_dot, 0)] / 4

  (gravity appears in both brackets and cancels; here they use ``Yrb0``). 3 Pinocchio calls.
- ``Y_1 = Yrb0(q, 0, q_dot)`` (``H q_dot``; friction columns 0). 1 call.
- ``Y_2``: ``-C^T v + g + D v + f_c`` with ``v = q_dot``. From ``H_dot = C + C^T``,
  ``-C^T v = C v - H_dot v`` and ``H_dot v = d/de [H(q + e v) v]`` at ``e = 0``; with
  ``y2='fd'`` (default) the derivative is a central difference with a step ``h`` in ``q``
  (``e = h / max|v|``, ``h = FD_STEP = 1e-5`` rad)::

      Y_2_rb = Yrb(q, v, 0) - [Yrb0(q + e v, 0, v) - Yrb0(q - e v, 0, v)] / (2 e)

  3 calls; error ``O(h^2) + O(eps / h)``: against the exact form on a 7-joint arm, entries
  differ by ``1e-10`` of the largest entry (median; at most ``1e-9``), and so do the torques
  ``Y_2 theta`` (tested to ``1e-9``). ``y2='exact'`` uses
  ``(C^T v)_j = v^T C(q, v) e_j = v^T B(v, e_j)``, i.e. ``v^T [Yrb0(q, v + e_j, 0) - Yrb0(q,
  v - e_j, 0)] / 4`` for each ``j``: ``2 n + 1`` calls.

With ``split_gravity=True`` gravity gets parameters of its own: ``Yrb0`` for every term above
and ``Yrb(q, 0, 0) - Yrb0(q, 0, 0)``'s ``m, mx, my, mz`` columns as the extra columns
``<link>.m_g, .mx_g, .my_g, .mz_g`` (one more call in ``Y_a`` and ``Y_2``). A closed-form model
that treats its gravity coefficients as independent parameters (SPEC 2's ``t4``, ``t5`` next
to ``t2``) has exactly this parameterisation; ``zero_params`` removes standard parameters that
such a model assumes to be exactly zero (e.g. the first moments perpendicular to a planar
link). Both exist to express the URDF in the coordinates of a closed form
(:meth:`UrdfModel.aligned_to`); a law on a URDF arm needs neither.

Default bounds: ``m = theta - w``, ``M = theta + w``, ``w_i = max(bounds_scale |theta_i|,
bounds_floor)`` (``bounds_scale >= 1``, ``bounds_floor > 0`` in the parameter's SI unit), so
``theta_hat(0) = 0`` always lies in ``[m, M]``.

Per-call cost: ``Y_a`` 3 Pinocchio calls, ``Y_1`` 1, ``Y_2`` 3 (``split_gravity``: 4, 1, 4);
Python overhead is kept low with index arrays fixed at construction (one ``take`` builds the
base regressor). On a 7-joint arm (a Pinocchio call about 4.5 us) the three together take
about 65 us. The option ``regressors`` replaces these three by C code generated from the same
model (:mod:`.compiled`: the same matrices, ``Y_2`` exactly as ``y2='exact'``), a few us each.
"""
from __future__ import annotations

import copy
import math
import os
import tempfile
import xml.etree.ElementTree as ET  # noqa: N817 (the stdlib docs' alias)
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import scipy.linalg

from . import compiled
from .base import DEFAULT_GRAVITY, JointLimits, RobotModel, sgn_c

#: the 10 standard parameters of a body, Pinocchio's order (``Inertia.toDynamicParameters``)
STANDARD_PARAMS = ('m', 'mx', 'my', 'mz', 'Ixx', 'Ixy', 'Iyy', 'Ixz', 'Iyz', 'Izz')
STANDARD_UNITS = ('kg', 'kg m', 'kg m', 'kg m', 'kg m^2', 'kg m^2', 'kg m^2', 'kg m^2',
                  'kg m^2', 'kg m^2')
#: joint types a model can have (``fixed`` joints are merged by Pinocchio)
MOVABLE_TYPES = ('revolute', 'continuous', 'prismatic')
#: step in ``q`` (rad or m) of the central difference of ``y2='fd'``
FD_STEP = 1e-5
_ZERO1 = np.zeros(1)
#: relative residual of ``Y_2`` allowed by :meth:`UrdfModel.aligned_to` (finite differences)
Y2_ALIGN_TOL = 1e-7
#: |nominal value| a parameter of ``zero_params`` may have (rounding of Pinocchio's ``m c``)
ZERO_PARAM_TOL = 1e-12
#: who evaluates the regressors (option ``regressors``; :mod:`.compiled`)
REGRESSORS = ('auto', 'compiled', 'pinocchio')
#: environment variable giving the default of the option ``regressors``
REGRESSORS_ENV = 'ADAPTIVE_CONTROL_REGRESSORS'
#: a coefficient of ``K_s`` below ``K_ZERO_EPS eps / |R_rr / R_00|`` is rounding (set to 0)
K_ZERO_EPS = 64.0


@dataclass(frozen=True)
class _Joint:
    """A joint of the URDF as parsed here (SI units)."""

    name: str
    type: str
    parent: str
    child: str
    lower: float
    upper: float
    velocity: float
    effort: float
    damping: float
    friction: float


def _float_attr(elem, attr, where, default=None):
    """Attribute ``attr`` of ``elem`` as a finite float (``default`` if absent)."""
    text = elem.get(attr)
    if text is None:
        if default is None:
            raise ValueError(f'{where}: missing attribute {attr!r}')
        return default
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f'{where}: attribute {attr}={text!r} is not a number') from None
    if not math.isfinite(value):
        raise ValueError(f'{where}: attribute {attr}={text!r} is not finite')
    return value


#: largest mass (kg) and principal moment of inertia (kg m^2) a link may have: beyond them
#: the dynamics lose every lighter link to rounding (1e6 kg is a thousand times the heaviest
#: link of an industrial arm)
MAX_MASS = 1e6
MAX_INERTIA = 1e6
#: relative tolerance of the inertia checks (rounding of a tensor written in a rotated frame)
INERTIA_RTOL = 1e-9


def _check_inertial(link, where):
    """Check the mass and inertia of a link's ``<inertial>``.

    Mass in ``(0, MAX_MASS]`` and an inertia tensor (about the centre of mass) that is
    positive *semi*-definite with principal moments ``A, B, C`` satisfying the triangle
    inequality ``A + B >= C`` (both up to :data:`INERTIA_RTOL` of ``A + B + C``): every
    physical body, including the limits MuJoCo and Pinocchio build, a thin rod (one moment
    0) and a point mass (all moments 0, as SO-101's, TALOS' and Baxter's URDFs write some
    links). Or mass 0 and no inertia at all (a frame). Whether the joints then move any mass
    is checked on ``H(q)`` (:meth:`UrdfModel._check_H`).
    """
    inertial = link.find('inertial')
    if inertial is None:
        return
    mass = inertial.find('mass')
    if mass is None:
        raise ValueError(f'{where}: <inertial> without <mass>')
    m = _float_attr(mass, 'value', f'{where} <mass>')
    if m < 0.0:
        raise ValueError(f'{where}: mass must be >= 0, got {m}')
    if m > MAX_MASS:
        raise ValueError(f'{where}: mass {m:g} kg is out of range (at most {MAX_MASS:g} kg; '
                         'the lighter links would be lost to rounding)')
    inertia = inertial.find('inertia')
    if inertia is None:
        raise ValueError(f'{where}: <inertial> without <inertia>')
    w = f'{where} <inertia>'
    ixx, iyy, izz = (_float_attr(inertia, k, w) for k in ('ixx', 'iyy', 'izz'))
    ixy, ixz, iyz = (_float_attr(inertia, k, w, 0.0) for k in ('ixy', 'ixz', 'iyz'))
    if m == 0.0:
        # a massless link is a frame (a tool or sensor frame on a fixed joint, say): fine
        # when it has no inertia either; its joint's motion must then move other mass
        if any((ixx, iyy, izz, ixy, ixz, iyz)):
            raise ValueError(f'{where}: mass 0 with a non-zero inertia (ixx={ixx}, iyy={iyy}, '
                             f'izz={izz}, ixy={ixy}, ixz={ixz}, iyz={iyz})')
        return
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    moments = (np.array([ixx, iyy, izz]) if ixy == 0.0 and ixz == 0.0 and iyz == 0.0
               else np.linalg.eigvalsh(tensor))
    tol = INERTIA_RTOL * float(np.abs(moments).sum())
    given = f'(ixx={ixx}, iyy={iyy}, izz={izz}, ixy={ixy}, ixz={ixz}, iyz={iyz})'
    if moments.min() < -tol:
        raise ValueError(f'{where}: inertia is not positive semi-definite {given}: principal '
                         f'moments {moments.tolist()}')
    if moments.max() > MAX_INERTIA:
        raise ValueError(f'{where}: inertia {given} is out of range (principal moments up '
                         f'to {MAX_INERTIA:g} kg m^2)')
    a, b, c = moments
    if a + b < c - tol or a + c < b - tol or b + c < a - tol:
        raise ValueError(f'{where}: inertia breaks the triangle inequality of its principal '
                         f'moments (A + B >= C) {given}: principal moments {moments.tolist()}')


def _parse(text: str, source: str):
    """Robot name, link names and joints of the URDF ``text``, with this module's checks."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        head = text.lstrip()[:40]
        what = ('not XML' if not head.startswith('<') else 'not valid XML')
        raise ValueError(f'{source}: not a URDF: {what} ({err}; it starts with {head!r})'
                         ) from None
    if root.tag != 'robot':
        raise ValueError(f'{source}: not a URDF: root element <{root.tag}> (a URDF has '
                         '<robot>)')
    links = {}
    for link in root.findall('link'):
        name = link.get('name')
        if not name:
            raise ValueError(f'{source}: a <link> without a name')
        if name in links:
            raise ValueError(f'{source}: link {name!r} is defined twice')
        _check_inertial(link, f'{source}: link {name!r}')
        links[name] = link
    joints = []
    seen = set()
    parent_joint = {}            # child link -> (joint, parent link)
    for elem in root.findall('joint'):
        name = elem.get('name')
        if not name:
            raise ValueError(f'{source}: a <joint> without a name')
        where = f'{source}: joint {name!r}'
        if name in seen:
            raise ValueError(f'{where}: defined twice')
        seen.add(name)
        jtype = elem.get('type')
        if jtype in ('floating', 'planar'):
            raise ValueError(f'{where}: joint type {jtype!r} is not supported (only '
                             f'{", ".join(MOVABLE_TYPES)} and fixed joints, fixed base)')
        if jtype not in MOVABLE_TYPES + ('fixed',):
            raise ValueError(f'{where}: unknown joint type {jtype!r}')
        ends = {}
        for end in ('parent', 'child'):
            e = elem.find(end)
            link = None if e is None else e.get('link')
            if not link:
                raise ValueError(f'{where}: no <{end} link=...>')
            if link not in links:
                raise ValueError(f'{where}: {end} link {link!r} is not defined')
            ends[end] = link
        if ends['child'] in parent_joint:
            raise ValueError(f"{where}: link {ends['child']!r} already has a parent, through "
                             f"joint {parent_joint[ends['child']][0]!r}: a link of a URDF has "
                             'one parent joint (a tree; closed chains are not supported)')
        if ends['child'] == ends['parent']:
            raise ValueError(f"{where}: link {ends['child']!r} is its own parent (a kinematic "
                             'loop; a URDF is a tree)')
        parent_joint[ends['child']] = (name, ends['parent'])
        if jtype == 'fixed':
            continue
        if elem.find('mimic') is not None:
            raise ValueError(f'{where}: <mimic> joints are not supported')
        axis = elem.find('axis')
        if axis is not None:
            try:
                xyz = np.array([float(x) for x in axis.get('xyz', '1 0 0').split()])
            except ValueError:
                xyz = np.zeros(0)
            if xyz.shape != (3,) or not np.all(np.isfinite(xyz)) or not np.any(xyz):
                raise ValueError(f'{where}: <axis xyz={axis.get("xyz")!r}> is not a '
                                 'non-zero 3-vector')
        limit = elem.find('limit')
        if limit is None and jtype != 'continuous':
            raise ValueError(f'{where}: a {jtype} joint needs a <limit> (lower, upper, '
                             'effort, velocity)')
        lower, upper = -math.inf, math.inf
        effort = velocity = math.inf
        if limit is not None:
            w = f'{where} <limit>'
            for attr in ('effort', 'velocity'):
                if limit.get(attr) is None:
                    raise ValueError(f'{w}: missing attribute {attr!r} (required by URDF; '
                                     'write 0 for "not given")')
            effort = _float_attr(limit, 'effort', w)
            velocity = _float_attr(limit, 'velocity', w)
            if effort < 0.0 or velocity < 0.0:
                raise ValueError(f'{w}: effort and velocity must be >= 0, got effort={effort}'
                                 f', velocity={velocity}')
            effort = math.inf if effort == 0.0 else effort
            velocity = math.inf if velocity == 0.0 else velocity
            if jtype != 'continuous':
                lower = _float_attr(limit, 'lower', w, 0.0)
                upper = _float_attr(limit, 'upper', w, 0.0)
                if lower > upper:
                    raise ValueError(f'{w}: lower = {lower} > upper = {upper}')
        damping = friction = 0.0
        dyn = elem.find('dynamics')
        if dyn is not None:
            w = f'{where} <dynamics>'
            damping = _float_attr(dyn, 'damping', w, 0.0)
            friction = _float_attr(dyn, 'friction', w, 0.0)
            if damping < 0.0 or friction < 0.0:
                raise ValueError(f'{w}: damping and friction must be >= 0, got '
                                 f'damping={damping}, friction={friction}')
        joints.append(_Joint(name, jtype, ends['parent'], ends['child'], lower, upper,
                             velocity, effort, damping, friction))
    _check_tree(parent_joint, source)
    if not joints:
        raise ValueError(f'{source}: no movable joint (revolute, continuous or prismatic)')
    return root.get('name') or 'robot', list(links), {j.name: j for j in joints}


def _check_tree(parent_joint, source):
    """Refuse a kinematic loop: following parents from a link must end at a root link."""
    done = set()
    for start in parent_joint:
        path, link = [], start
        while link in parent_joint and link not in done:
            if link in path:
                loop = path[path.index(link):]
                joints = [parent_joint[x][0] for x in loop]
                raise ValueError(f'{source}: joints {", ".join(map(repr, joints))} form a '
                                 f'kinematic loop through links {", ".join(map(repr, loop))}'
                                 ' (a URDF is a tree; closed chains are not supported)')
            path.append(link)
            link = parent_joint[link][1]
        done.update(path)


def _build_pinocchio(text: str, source: str) -> pin.Model:
    """Call ``pinocchio.buildModelFromXML``, its C++ messages caught.

    The messages (printed by urdfdom on stderr) go into a ValueError naming ``source``.
    """
    with tempfile.TemporaryFile(mode='w+b') as err:
        saved = os.dup(2)
        try:
            os.dup2(err.fileno(), 2)
            try:
                return pin.buildModelFromXML(text)
            except Exception as exc:            # Boost.Python maps C++ exceptions to these
                failure = exc
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        err.seek(0)
        detail = ' '.join(line.strip() for line in err.read().decode(errors='replace')
                          .splitlines() if line.strip() and not line.strip().startswith('at '))
    raise ValueError(f'{source}: Pinocchio cannot build a model from this URDF: {failure}'
                     + (f' ({detail})' if detail else '')) from None


class UrdfModel(RobotModel):
    """A fixed-base arm from a URDF, in base parameters, through Pinocchio.

    See the module docstring for the parameterisation, the reduction and the regressors.
    Build it with :meth:`from_file` or :meth:`from_string` (or
    :func:`adaptive_control.robots.load`).

    Parameters
    ----------
    urdf : str
        The URDF text.
    source : str
        Where it came from, for error messages (a path, or ``'<string>'``).
    v_c : float
        Coulomb sign regularisation (:func:`~adaptive_control.robots.base.sgn_c`), default
        ``1e-3`` rad/s.
    friction : bool
        Viscous and Coulomb columns per joint (default True). False: no friction parameters,
        and :meth:`forward_dynamics` is frictionless too (the model's arm has none).
    gravity : 3 floats
        Gravity in the base frame (m/s^2), default ``(0, 0, -9.81)``.
    base_tol : float
        Relative rank tolerance of the reduction (default ``1e-8``), in ``(0, 1e-2]``.
    n_samples : int or None
        Random states of the reduction (and as many for its verification); default
        ``max(100, ceil(5 P / n))`` for ``P`` standard parameters and ``n`` joints.
    seed : int or None
        Seed of those states (default 0: deterministic); None draws fresh ones.
    bounds_scale : float
        ``>= 1``; default bounds ``theta -+ max(bounds_scale |theta|, bounds_floor)``.
    bounds_floor : float
        ``> 0``, default ``0.1`` (in each parameter's SI unit).
    y2 : {'fd', 'exact'}
        How :meth:`Y_2` gets ``-C^T q_dot`` (module docstring): central difference (default,
        3 Pinocchio calls, ~1e-10 relative) or exact polarisation (``2 n + 1`` calls).
    split_gravity : bool
        Gravity columns as parameters of their own (default False; see the module docstring).
    zero_params : sequence of str
        Standard parameters (``<link>.<param>``, e.g. ``'link1.mx'``) assumed exactly zero and
        left out before the reduction; each must be zero in the URDF. Default none.
    regressors : {'auto', 'compiled', 'pinocchio'} or None
        Who evaluates :meth:`Y_a`, :meth:`Y_1`, :meth:`Y_2` (:mod:`.compiled`). ``'compiled'``:
        C code generated for this model, loaded from the disk cache or built now (10-20 s for
        7 joints, never later on first use); ``'pinocchio'``: the Pinocchio calls of the module
        docstring; ``'auto'``: compiled when this model's library is already cached, or when
        the model is a shipped arm (``robots/data/*.urdf``) with the default options (built
        now if not cached; ``run.sh`` builds them at set-up), else Pinocchio, so that a new
        URDF (or other options) never waits for a compiler unless asked. With compiled
        regressors, ``Y_2`` is exact whatever ``y2`` says. Where compiling is impossible (no
        CasADi, no C compiler, a failed build) the model warns once and keeps Pinocchio. None
        (default): ``$ADAPTIVE_CONTROL_REGRESSORS`` or ``'auto'``. :attr:`regressors` tells
        which one runs; :meth:`compile_regressors` switches later.

    Attributes
    ----------
    source : str
        File path or ``'<string>'``.
    pin_model : pinocchio.Model
        The arm (with gravity), for plants; :meth:`pin_configuration` maps ``q`` to its
        configuration vector (continuous joints have 2 entries there).
    damping, coulomb : (n,) arrays
        Nominal viscous (``D`` diagonal) and Coulomb friction of the joints (0 when
        ``friction=False``); :meth:`forward_dynamics` applies them.
    joint_types : tuple of str
        ``revolute``, ``continuous`` or ``prismatic`` per joint.
    full_names, full_units : tuple of str
        Names and units of the columns of ``Y_full``; ``theta_full`` their nominal values.
    ind, dep : int arrays
        Independent and dependent columns of ``Y_full`` (zero-params are in neither).
    K : (p, len(dep)) array
        ``Y_full[:, dep] = Y_full[:, ind] K``; ``theta_b = theta_full[ind] + K theta_full[dep]``.
    reduction : dict
        ``rank``, ``n_full``, ``R_diag`` (``|R_ii| / |R_00|`` of the pivoted QR),
        ``gap`` (smallest kept, largest dropped), ``min_residual`` (smallest residual of an
        independent column in step 4), ``k_zero`` (the rounding cut of ``K_s``),
        ``verify_error`` (step 6: the larger of ``verify_column_error`` and
        ``verify_torque_error``).
    T : array or None
        For an aligned model (:meth:`aligned_to`): ``theta = T theta_b``; else None.
    regressors : str
        ``'compiled'`` or ``'pinocchio'``: who evaluates the regressors.

    Notes
    -----
    Joint limits: position limits from ``<limit lower upper>`` (continuous joints: ``-inf,
    inf``); velocity and effort from ``<limit velocity effort>``. A ``<limit>`` without
    ``effort`` or ``velocity`` is a ValueError (URDF requires both, and so does Pinocchio's
    parser); the value 0 means "not given" and becomes ``inf``, as does a continuous joint
    without ``<limit>``, so a plant does not saturate such a joint.
    """

    def __init__(self, urdf: str, source: str = '<string>', *, v_c: float = 1e-3,
                 friction: bool = True, gravity=DEFAULT_GRAVITY, base_tol: float = 1e-8,
                 n_samples: int | None = None, seed: int | None = 0,
                 bounds_scale: float = 1.0, bounds_floor: float = 0.1, y2: str = 'fd',
                 split_gravity: bool = False, zero_params=(), regressors: str | None = None):
        self.source = str(source)
        src = self.source
        self.v_c = _option_float(src, 'v_c', v_c, lo=0.0)
        self.base_tol = _option_float(src, 'base_tol', base_tol, lo=0.0, hi=1e-2, open_lo=True)
        bounds_scale = _option_float(src, 'bounds_scale', bounds_scale, lo=1.0)
        bounds_floor = _option_float(src, 'bounds_floor', bounds_floor, lo=0.0, open_lo=True)
        if y2 not in ('fd', 'exact'):
            raise ValueError(f"{src}: option y2 must be 'fd' or 'exact', got {y2!r}")
        if regressors is None:
            regressors = os.environ.get(REGRESSORS_ENV, '').strip() or 'auto'
        if regressors not in REGRESSORS:
            raise ValueError(f'{src}: option regressors must be one of {", ".join(REGRESSORS)}'
                             f' (or ${REGRESSORS_ENV}), got {regressors!r}')
        self.y2 = y2
        grav = np.asarray(gravity, dtype=float)
        if grav.shape != (3,) or not np.all(np.isfinite(grav)):
            raise ValueError(f'{src}: option gravity must be 3 finite numbers, got {gravity!r}')
        self.gravity = grav
        self.friction = bool(friction)
        self.split_gravity = bool(split_gravity)
        self.urdf = str(urdf)

        self.name, self.link_names, joints = _parse(self.urdf, src)
        model = _build_pinocchio(self.urdf, src)
        model.gravity = pin.Motion(np.concatenate([grav, np.zeros(3)]))
        model0 = pin.Model(model)
        model0.gravity = pin.Motion.Zero()
        self.pin_model = model
        self._model0 = model0
        self._new_data()

        # joints in Pinocchio's order
        names, types, qi, vi, cont = [], [], [], [], []
        for i in range(1, model.njoints):
            jm = model.joints[i]
            jname = model.names[i]
            if jname not in joints or jm.nv != 1:
                raise ValueError(f'{src}: joint {jname!r}: Pinocchio made a '
                                 f'{jm.shortname()} of it, which this model does not support')
            names.append(jname)
            types.append(joints[jname].type)
            qi.append(jm.idx_q)
            vi.append(jm.idx_v)
            cont.append(jm.nq == 2)
        if vi != list(range(model.nv)):
            raise ValueError(f'{src}: unexpected velocity layout of the Pinocchio model')
        n = model.nv
        self._rows = np.arange(n)
        self.joint_names = tuple(names)
        self.joint_types = tuple(types)
        jl = [joints[j] for j in names]
        self.link_of_joint = tuple(j.child for j in jl)
        # configuration map: continuous joints are (cos, sin) in Pinocchio's q
        cont = np.array(cont, dtype=bool)
        self._has_cont = bool(cont.any())
        qi = np.array(qi)
        self._nq = model.nq
        self._q_plain_src = np.flatnonzero(~cont)
        self._q_plain_dst = qi[~cont]
        self._q_cont_src = np.flatnonzero(cont)
        self._q_cos_dst = qi[cont]
        self._q_sin_dst = qi[cont] + 1

        self.limits = JointLimits(lower=np.array([j.lower for j in jl]),
                                  upper=np.array([j.upper for j in jl]),
                                  velocity=np.array([j.velocity for j in jl]),
                                  effort=np.array([j.effort for j in jl]))
        if self.friction:
            self.damping = np.array([j.damping for j in jl])
            self.coulomb = np.array([j.friction for j in jl])
        else:
            self.damping = np.zeros(n)
            self.coulomb = np.zeros(n)

        # columns of Y_full
        nb = model.njoints - 1
        full_names, full_units, theta = [], [], []
        for b in range(nb):
            dyn = model.inertias[b + 1].toDynamicParameters()
            full_names += [f'{self.link_of_joint[b]}.{k}' for k in STANDARD_PARAMS]
            full_units += STANDARD_UNITS
            theta += list(dyn)
        self._n_kin = 10 * nb
        gcols = []
        if self.split_gravity:
            for b in range(nb):
                full_names += [f'{self.link_of_joint[b]}.{k}_g' for k in STANDARD_PARAMS[:4]]
                full_units += STANDARD_UNITS[:4]
                theta += theta[10 * b:10 * b + 4]
                gcols += range(10 * b, 10 * b + 4)
        self._gcols = np.array(gcols, dtype=int)
        self._n_rb = len(full_names)
        if self.friction:
            for j, t in zip(names, types):
                lin = t == 'prismatic'
                full_names.append(f'{j}.f_v')
                full_units.append('N s/m' if lin else 'N m s/rad')
            for j, t in zip(names, types):
                full_names.append(f'{j}.f_c')
                full_units.append('N' if t == 'prismatic' else 'N m')
            theta += list(self.damping) + list(self.coulomb)
        self.full_names = tuple(full_names)
        self.full_units = tuple(full_units)
        self.theta_full = np.array(theta)
        P = len(full_names)

        # parameters held at zero
        cand = np.ones(P, dtype=bool)
        if isinstance(zero_params, str):
            zero_params = (zero_params,)
        for zp in zero_params:
            hits = [k for k, nm in enumerate(full_names)
                    if nm == zp or (self.split_gravity and nm == f'{zp}_g')]
            if not hits or zp in full_names[self._n_rb:]:
                raise ValueError(f'{src}: zero_params: {zp!r} is not a standard parameter of '
                                 f'this model (e.g. {full_names[1]!r})')
            for k in hits:
                if abs(self.theta_full[k]) > ZERO_PARAM_TOL:
                    raise ValueError(f'{src}: zero_params: {full_names[k]} is '
                                     f'{self.theta_full[k]!r} in the URDF, not zero')
                cand[k] = False
        self.zero_params = tuple(full_names[k] for k in np.flatnonzero(~cand))

        if n_samples is None:
            n_samples = max(100, math.ceil(5 * P / n))
        if (not isinstance(n_samples, (int, np.integer)) or isinstance(n_samples, bool)
                or n_samples * n < 2 * P):
            raise ValueError(f'{src}: option n_samples must be an integer >= {math.ceil(2 * P / n)}'
                             f' (2 P / n for P = {P} standard parameters), got {n_samples!r}')
        self.n_samples = int(n_samples)
        self.seed = seed
        self._reduce(cand, np.random.default_rng(seed))

        # base parameters
        ind = self.ind
        self._ind_rb = ind[ind < self._n_rb]
        self._p_rb = len(self._ind_rb)
        fric_pos = np.searchsorted(ind, np.arange(self._n_rb, P))
        if self.friction and (len(ind) - self._p_rb != 2 * n):
            raise ValueError(f'{src}: the reduction made a friction column dependent; '
                             'increase n_samples')
        self._fv_cols = fric_pos[:n] if self.friction else None
        self._fc_cols = fric_pos[n:] if self.friction else None
        self._index_base()
        self.base_names = tuple(full_names[k] for k in ind)
        self.param_names = self.base_names
        self.param_units = tuple(full_units[k] for k in ind)
        self.theta_b = self.theta_full[ind] + self.K @ self.theta_full[self.dep]
        self.theta = self.theta_b.copy()
        w = np.maximum(bounds_scale * np.abs(self.theta), bounds_floor)
        self.m = self.theta - w
        self.M = self.theta + w
        self.T = None
        self._T_inv = None
        self._compiled = None
        self.regressors = 'pinocchio'
        if regressors != 'pinocchio':
            self._compiled = compiled.choose(self, regressors)
            if self._compiled is not None:
                self.regressors = 'compiled'

    def compile_regressors(self) -> bool:
        """Use the compiled regressors from now on (built now if not cached).

        Returns True if they run, False if this machine cannot compile them (one warning;
        the Pinocchio path stays).
        """
        if self._compiled is None:
            self._compiled = compiled.compile_for(self, build=True)
        self.regressors = 'pinocchio' if self._compiled is None else 'compiled'
        return self._compiled is not None

    @property
    def compiled(self):
        """The :class:`~.compiled.CompiledRegressors` in use, or None (Pinocchio)."""
        return self._compiled

    @property
    def regressor_functions(self):
        """The compiled regressors when they alone give :meth:`Y_a`, :meth:`Y_1`, :meth:`Y_2`.

        The :class:`~.compiled.CompiledRegressors` whose C functions (``addresses``) write
        exactly this model's regressors, so that compiled code may call them instead of these
        methods; None on the Pinocchio path, for an aligned model (whose ``T^-1`` is applied
        here, after the call) and for a subclass that overrides one of the three methods.
        """
        if self._compiled is None or self._T_inv is not None:
            return None
        cls = type(self)
        if cls is not UrdfModel and any(getattr(cls, nm) is not getattr(UrdfModel, nm)
                                        for nm in ('Y_a', 'Y_1', 'Y_2')):
            return None
        return self._compiled

    # --- construction ---------------------------------------------------------------------
    @classmethod
    def from_file(cls, path, **options) -> 'UrdfModel':
        """Return the model of the URDF file ``path``; options as for :class:`UrdfModel`."""
        p = Path(path).expanduser()
        if p.is_dir():
            raise ValueError(f'{p}: is a directory, not a URDF file')
        try:
            text = p.read_text(encoding='utf-8')
        except FileNotFoundError:
            raise ValueError(f'{p}: no such URDF file') from None
        except UnicodeDecodeError as err:
            raise ValueError(f'{p}: not a URDF: not text (UTF-8: {err.reason} at byte '
                             f'{err.start})') from None
        except OSError as err:
            raise ValueError(f'{p}: cannot read the URDF: {err}') from None
        return cls(text, source=str(p), **options)

    @classmethod
    def from_string(cls, xml: str, **options) -> 'UrdfModel':
        """Return the model of the URDF text ``xml`` (the ``robot_description`` convention).

        Errors name the source ``'<string>'``; options as for :class:`UrdfModel`.
        """
        if not isinstance(xml, str):
            raise ValueError(f'<string>: the URDF must be text, got {type(xml).__name__}')
        return cls(xml, source='<string>', **options)

    def _new_data(self):
        """Fresh Pinocchio data (one per use, so copies never share buffers)."""
        self._data = self.pin_model.createData()
        self._data0 = self._model0.createData()
        self._data_fd = self.pin_model.createData()
        self._zero = np.zeros(self.pin_model.nv)
        if getattr(self, '_compiled', None) is not None:
            self._compiled = self._compiled.clone()

    def __copy__(self):
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new._new_data()
        return new

    def _sample_states(self, rng, count):
        """Return ``count`` random ``(q, q_dot, q_r_dot, q_r_ddot)``.

        ``q`` in the position limits (``[-pi, pi]`` where infinite), the rest standard normal.
        """
        lo = np.where(np.isfinite(self.limits.lower), self.limits.lower, -math.pi)
        hi = np.where(np.isfinite(self.limits.upper), self.limits.upper, math.pi)
        n = self.n
        return [(rng.uniform(lo, hi), rng.standard_normal(n), rng.standard_normal(n),
                 rng.standard_normal(n)) for _ in range(count)]

    def _reduce(self, cand, rng):
        """Reduce to the base parameters (module docstring, steps 1-6).

        Sets ``ind``, ``dep``, ``K``, ``reduction``; checks ``H(q)`` on the way.
        """
        src = self.source
        states = self._sample_states(rng, self.n_samples)
        rows = []
        for q, v, _, a in states:
            rows.append(self._full_Y_a(q, v, v, a))
            self._check_H(q)
        cols = np.flatnonzero(cand)
        W = np.vstack(rows)[:, cols]
        scale = np.linalg.norm(W, axis=0)
        # a column this small is zero up to rounding in the URDF (rpy="-1.57079632679" for
        # -pi/2 leaves 5e-12 of a structurally absent term): not scaled up, so it is dropped
        tiny = scale <= self.base_tol * scale.max()
        scale[tiny] = scale.max() if scale.max() > 0.0 else 1.0
        Ws = W / scale  # noqa: N806 (W scaled)
        _, R, _ = scipy.linalg.qr(Ws, mode='economic', pivoting=True)
        d = np.abs(np.diag(R))
        d = d / d[0]
        r = int(np.argmin(d > self.base_tol)) if np.any(d <= self.base_tol) else len(d)
        # which r columns: in the order of Y_full, those independent of the ones before them
        basis = np.empty((Ws.shape[0], r))
        ind_l, resid = [], []
        for j in range(Ws.shape[1]):
            x = Ws[:, j]
            for _ in range(2):                     # Gram-Schmidt, twice for orthogonality
                x = x - basis[:, :len(ind_l)] @ (basis[:, :len(ind_l)].T @ x)
            nrm = float(np.linalg.norm(x))
            if nrm > self.base_tol:
                if len(ind_l) == r:
                    ind_l = None
                    break
                basis[:, len(ind_l)] = x / nrm
                ind_l.append(j)
                resid.append(nrm)
        if ind_l is None or len(ind_l) != r:
            raise ValueError(f'{src}: the rank of the regressor ({r} by pivoted QR) is not '
                             f'clear at base_tol {self.base_tol:g}; change base_tol or n_samples')
        ind_l = np.array(ind_l, dtype=int)
        dep_l = np.setdiff1d(np.arange(Ws.shape[1]), ind_l)
        Ks = np.linalg.lstsq(Ws[:, ind_l], Ws[:, dep_l], rcond=None)[0]  # noqa: N806 (K scaled)
        # only rounding is set to 0: a coefficient of a dependency that a rounded angle
        # (rpy="-1.5708") puts at 1e-9 is real, and dropping it leaves Y_b theta_b off by as
        # much (1e-5 of the torque on an xArm7-like chain with the former cut at base_tol)
        k_zero = K_ZERO_EPS * np.finfo(float).eps / float(d[r - 1])
        Ks[np.abs(Ks) < k_zero] = 0.0
        self.ind, self.dep = cols[ind_l], cols[dep_l]
        s_i, s_d = scale[ind_l], scale[dep_l]
        self.K = Ks * s_d[None, :] / s_i[:, None]
        # step 6: verify on fresh states, all three regressors: each dependent column, and the
        # nominal torques Y_full theta_full = Y_b theta_b
        fresh = self._sample_states(rng, self.n_samples)
        blocks = []
        for q, v, w, a in fresh:
            blocks += [self._full_Y_a(q, v, w, a), self._full_Y_1(q, v), self._full_Y_2(q, v)]
        V = np.vstack(blocks)[:, cols] / scale
        # (a column of rounding-level terms, ``tiny``, is measured against a typical one)
        norms = np.linalg.norm(V, axis=0)
        typical = float(np.median(norms[~tiny])) if np.any(~tiny) else 1.0
        col_norm = np.maximum(np.where(tiny[dep_l], typical, norms[dep_l]),
                              np.finfo(float).tiny)
        col_err = (np.linalg.norm(V[:, dep_l] - V[:, ind_l] @ Ks, axis=0) / col_norm
                   if dep_l.size else np.zeros(1))
        theta_s = self.theta_full[cols] * scale
        tau = V @ theta_s
        tau_b = V[:, ind_l] @ (theta_s[ind_l] + Ks @ theta_s[dep_l])
        tau_err = np.linalg.norm(tau - tau_b) / max(np.linalg.norm(tau), np.finfo(float).tiny)
        err = max(float(col_err.max()), float(tau_err))
        self.reduction = {'rank': r, 'n_full': len(cols), 'R_diag': d,
                          'gap': (float(d[r - 1]), float(d[r]) if r < len(d) else 0.0),
                          'min_residual': float(min(resid)), 'k_zero': float(k_zero),
                          'verify_error': err, 'verify_column_error': float(col_err.max()),
                          'verify_torque_error': float(tau_err)}
        if not err <= self.base_tol:
            raise ValueError(f'{src}: the reduction to base parameters does not verify on '
                             f'fresh states (relative error {err:.3g} > base_tol '
                             f'{self.base_tol:g}); change base_tol or n_samples')

    def _check_H(self, q):  # noqa: N802 (the paper's H)
        """``H(q)`` positive definite, else a ValueError naming the joints that move no mass."""
        Hq = pin.crba(self.pin_model, self._data, self.pin_configuration(q))
        Hq = np.triu(Hq) + np.triu(Hq, 1).T
        diag = np.diag(Hq)
        dead = [self.joint_names[j] for j in np.flatnonzero(diag <= 1e-12 * diag.max())]
        if dead or diag.max() <= 0.0:
            raise ValueError(f'{self.source}: joint(s) {", ".join(dead or self.joint_names)} '
                             'move no mass (no <inertial> beyond them): H(q) is singular')
        try:
            np.linalg.cholesky(Hq)
        except np.linalg.LinAlgError:
            raise ValueError(f'{self.source}: H(q) is not positive definite at q = '
                             f'{q.tolist()}') from None

    # --- Pinocchio configuration ----------------------------------------------------------
    def pin_configuration(self, q) -> np.ndarray:
        """Return Pinocchio's configuration vector of the joint positions ``q`` (n,).

        A continuous joint's angle becomes ``(cos, sin)``.
        """
        q = np.asarray(q, dtype=float)
        if not self._has_cont:
            return q
        out = np.empty(self._nq)
        out[self._q_plain_dst] = q[self._q_plain_src]
        qc = q[self._q_cont_src]
        out[self._q_cos_dst] = np.cos(qc)
        out[self._q_sin_dst] = np.sin(qc)
        return out

    # --- full regressors (all columns of Y_full) ------------------------------------------
    def _rb_a(self, qp, v, w, a):
        """Rigid-body columns of ``Y_a`` (module docstring)."""
        reg = pin.computeJointTorqueRegressor
        m0, d0, z = self._model0, self._data0, self._zero
        cw = reg(m0, d0, qp, v + w, z)
        cw -= reg(m0, d0, qp, v - w, z)
        cw *= 0.25
        if self.split_gravity:
            cw += reg(m0, d0, qp, z, a)
            return np.hstack([cw, self._gravity_cols(qp)])
        cw += reg(self.pin_model, self._data, qp, z, a)
        return cw

    def _gravity_cols(self, qp):
        """``m, mx, my, mz`` columns of the gravity regressor (``split_gravity``)."""
        return pin.computeJointTorqueRegressor(self.pin_model, self._data, qp, self._zero,
                                               self._zero)[:, self._gcols]

    def _rb_1(self, qp, v):
        """Rigid-body columns of ``Y_1``: ``Yrb0(q, 0, v)``."""
        y = pin.computeJointTorqueRegressor(self._model0, self._data0, qp, self._zero, v)
        if self.split_gravity:
            return np.hstack([y, np.zeros((self.n, len(self._gcols)))])
        return y

    def _rb_2(self, q, qp, v):
        """Rigid-body columns of ``Y_2``: ``-C^T v + g``."""
        reg = pin.computeJointTorqueRegressor
        m0, d0, z = self._model0, self._data0, self._zero
        split = self.split_gravity
        vmax = float(np.max(np.abs(v)))
        if vmax == 0.0:
            y = reg(m0, d0, qp, z, z) if split else reg(self.pin_model, self._data, qp, z, z)
        elif self.y2 == 'fd':
            e = FD_STEP / vmax
            y = reg(m0, d0, self.pin_configuration(q - e * v), z, v)
            y -= reg(m0, d0, self.pin_configuration(q + e * v), z, v)
            y *= 0.5 / e
            y += reg(m0, d0, qp, v, z) if split else reg(self.pin_model, self._data, qp, v, z)
        else:
            y = np.empty((self.n, self._n_kin))
            ej = np.zeros(self.n)
            for j in range(self.n):
                ej[j] = 1.0
                bj = reg(m0, d0, qp, v + ej, z)
                bj -= reg(m0, d0, qp, v - ej, z)
                y[j] = -0.25 * (v @ bj)
                ej[j] = 0.0
            if not split:
                y += reg(self.pin_model, self._data, qp, z, z)
        if split:
            return np.hstack([y, self._gravity_cols(qp)])
        return y

    def _with_friction(self, rb, fv, fc):
        """``[rb | diag(fv) | diag(fc)]`` (the friction block when ``friction``)."""
        if not self.friction:
            return rb
        n = self.n
        out = np.zeros((n, self._n_rb + 2 * n))
        out[:, :self._n_rb] = rb
        out[self._rows, self._n_rb + self._rows] = fv
        out[self._rows, self._n_rb + n + self._rows] = fc
        return out

    def _full_Y_a(self, q, v, w, a):  # noqa: N802 (the paper's Y_a)
        q, v, w, a = (np.asarray(x, dtype=float) for x in (q, v, w, a))
        rb = self._rb_a(self.pin_configuration(q), v, w, a)
        return self._with_friction(rb, w, sgn_c(v, self.v_c))

    def _full_Y_1(self, q, v):  # noqa: N802 (the paper's Y_1)
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        rb = self._rb_1(self.pin_configuration(q), v)
        return self._with_friction(rb, 0.0, 0.0)

    def _full_Y_2(self, q, v):  # noqa: N802 (the paper's Y_2)
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        rb = self._rb_2(q, self.pin_configuration(q), v)
        return self._with_friction(rb, v, sgn_c(v, self.v_c))

    # --- the regressors in base parameters -------------------------------------------------
    def _base(self, rb, fv, fc):
        """Return the base columns ``[rb[:, ind_rb] | diag(fv) | diag(fc)]``.

        One ``take`` from the flattened pieces with the index array of :meth:`_index_base`;
        times ``T^-1`` if aligned.
        """
        if self.friction:
            src = np.concatenate((rb.ravel(), fv, fc, _ZERO1))
        else:
            src = rb.ravel()
        out = src.take(self._take).reshape(self.n, self._p_b)
        if self._T_inv is not None:
            return out @ self._T_inv
        return out

    def _index_base(self):
        """Return the index array of :meth:`_base`.

        Output entry ``(i, k)`` of the base regressor comes from ``rb[i, ind_rb[k]]``, from
        ``fv[i]`` / ``fc[i]`` on the friction diagonals, or from the trailing zero.
        """
        n, nr = self.n, self._n_rb
        p_b = len(self.ind)
        take = np.empty((n, p_b), dtype=np.intp)
        take[:, :self._p_rb] = np.arange(n)[:, None] * nr + self._ind_rb[None, :]
        if self.friction:
            zero = n * nr + 2 * n
            take[:, self._p_rb:] = zero
            take[self._rows, self._fv_cols] = n * nr + self._rows
            take[self._rows, self._fc_cols] = n * nr + n + self._rows
        self._p_b = p_b
        self._take = take.ravel()

    def Y_a(self, q, q_dot, q_r_dot, q_r_ddot) -> np.ndarray:
        """Control regressor (27), ``n x p`` (Christoffel ``C``, by polarisation).

        ``Y_a theta = H q_r_ddot + C(q, q_dot) q_r_dot + g + D q_r_dot + f_c(q_dot)``.
        """
        c = self._compiled
        if c is not None:
            y = c.Y_a(q, q_dot, q_r_dot, q_r_ddot)
            return y if self._T_inv is None else y @ self._T_inv
        q, v, w, a = (np.asarray(x, dtype=float) for x in (q, q_dot, q_r_dot, q_r_ddot))
        rb = self._rb_a(self.pin_configuration(q), v, w, a)
        return self._base(rb, w, sgn_c(v, self.v_c) if self.friction else None)

    def Y_1(self, q, q_dot) -> np.ndarray:
        """Momentum regressor, ``Y_1 theta = H(q) q_dot`` (friction columns 0)."""
        c = self._compiled
        if c is not None:
            y = c.Y_1(q, q_dot)
            return y if self._T_inv is None else y @ self._T_inv
        q, v = np.asarray(q, dtype=float), np.asarray(q_dot, dtype=float)
        return self._base(self._rb_1(self.pin_configuration(q), v), self._zero, self._zero)

    def Y_2(self, q, q_dot) -> np.ndarray:
        """``Y_2 theta = -C(q, q_dot)^T q_dot + g + D q_dot + f_c(q_dot)`` (``y2`` method)."""
        c = self._compiled
        if c is not None:
            y = c.Y_2(q, q_dot)
            return y if self._T_inv is None else y @ self._T_inv
        q, v = np.asarray(q, dtype=float), np.asarray(q_dot, dtype=float)
        rb = self._rb_2(q, self.pin_configuration(q), v)
        return self._base(rb, v, sgn_c(v, self.v_c) if self.friction else None)

    def forward_dynamics(self, q, q_dot, tau) -> np.ndarray:
        """Return the accelerations of the URDF's arm (``pinocchio.aba``).

        Under ``tau - D q_dot - f_c sgn_c(q_dot)`` (the nominal friction); independent of
        later changes to :attr:`theta`.
        """
        q, v = np.asarray(q, dtype=float), np.asarray(q_dot, dtype=float)
        t = np.asarray(tau, dtype=float) - self.damping * v - self.coulomb * sgn_c(v, self.v_c)
        return np.array(pin.aba(self.pin_model, self._data_fd, self.pin_configuration(q), v, t))

    # --- description ----------------------------------------------------------------------
    def base_expression(self, i: int) -> str:
        """Return base parameter ``i`` (of the unaligned model) as a sum of standard parameters.

        E.g. ``'link1.Iyy + 0.2025 link2.m + ...'``.
        """
        terms = [self.full_names[self.ind[i]]]
        for k, c in zip(self.dep, self.K[i]):
            if c != 0.0:
                terms.append(f'{"-" if c < 0 else "+"} {abs(c):.6g} {self.full_names[k]}')
        return ' '.join(terms)

    # --- another model's coordinates --------------------------------------------------------
    def aligned_to(self, reference: RobotModel, n_samples: int | None = None,
                   seed: int | None = 1, tol: float = 1e-9) -> 'UrdfModel':
        """Return this arm in the parameter coordinates of ``reference``.

        The adaptive laws are not invariant under a change of parameter coordinates, so a
        URDF-path run compares with a run of ``reference`` only in the same coordinates. The
        two regressors must span the same space: ``T`` (``p_ref x p``) is fitted by least
        squares to ``Y(x) = Y_ref(x) T`` over ``Y_a``, ``Y_1`` and ``Y_2`` stacked at random
        states ``x``; the relative residual must be below ``tol`` and ``T`` invertible. The
        result has ``Y'(x) = Y(x) T^-1`` (numerically ``Y_ref(x)``), ``theta' = T theta``,
        and the reference's parameter names, units and bounds; its dynamics
        (:meth:`forward_dynamics`) are still the URDF's.

        Parameters
        ----------
        reference : RobotModel
            Same number of joints (positional correspondence) and the same ``v_c``.
        n_samples : int, optional
            Random states (default as for the reduction).
        seed : int or None
            Their seed (default 1).
        tol : float
            Relative residual allowed (default ``1e-9``).

        Raises
        ------
        ValueError
            If the two models do not describe the same identifiable parameters (naming the
            parameters of either side that the other cannot express), or differ in ``n`` or
            ``v_c``.
        """
        src = self.source
        if reference.n != self.n:
            raise ValueError(f'{src}: cannot align to {reference!r}: {reference.n} joints, '
                             f'this model has {self.n}')
        if reference.v_c != self.v_c:
            raise ValueError(f'{src}: cannot align to {reference!r}: v_c = {reference.v_c} '
                             f'there, {self.v_c} here (the Coulomb columns differ)')
        base = copy.copy(self)
        base._T_inv = None
        count = n_samples or self.n_samples
        rng = np.random.default_rng(seed)
        A, B, A2, B2 = [], [], [], []  # noqa: N806 (matrices)
        for q, v, w, a in self._sample_states(rng, count):
            A += [base.Y_a(q, v, w, a), base.Y_1(q, v)]
            B += [reference.Y_a(q, v, w, a), reference.Y_1(q, v)]
            A2.append(base.Y_2(q, v))
            B2.append(reference.Y_2(q, v))
        A, B, A2, B2 = np.vstack(A), np.vstack(B), np.vstack(A2), np.vstack(B2)  # noqa: N806
        sa = np.linalg.norm(A, axis=0)
        sb = np.linalg.norm(B, axis=0)
        sa[sa == 0] = 1.0
        sb[sb == 0] = 1.0
        As, Bs = A / sa, B / sb  # noqa: N806 (A, B scaled)
        Ts, *_ = np.linalg.lstsq(Bs, As, rcond=None)  # noqa: N806 (T scaled)
        res = np.linalg.norm(As - Bs @ Ts) / np.linalg.norm(As)
        sv = np.linalg.svd(Ts, compute_uv=False) if Ts.shape[0] == Ts.shape[1] else None
        if res > tol or sv is None or sv[-1] <= 1e-9 * sv[0]:
            raise ValueError(self._span_message(reference, As, Bs, res, tol))
        # Y_2 (a finite difference here and maybe there) must follow, to its own accuracy
        res2 = np.linalg.norm(A2 / sa - (B2 / sb) @ Ts) / max(np.linalg.norm(A2 / sa), 1e-300)
        if res2 > max(tol, Y2_ALIGN_TOL):
            raise ValueError(f'{self.source}: Y_2 of this model and of {reference!r} disagree '
                             f'after the fit of Y_a and Y_1 (relative residual {res2:.3g}); '
                             'they do not describe the same identifiable parameters')
        T = Ts * sa[None, :] / sb[:, None]          # A = B T
        aligned = base
        aligned.T = T
        aligned._T_inv = np.linalg.inv(T)
        aligned.theta = T @ self.theta_b
        aligned.param_names = tuple(reference.param_names)
        aligned.param_units = tuple(reference.param_units)
        aligned.m = np.array(reference.m, dtype=float)
        aligned.M = np.array(reference.M, dtype=float)
        return aligned

    def _span_message(self, reference, As, Bs, res, tol):  # noqa: N803 (A, B scaled)
        """Why ``aligned_to(reference)`` fails: the columns each side cannot express."""
        def outside(X, Y, names):
            coef, *_ = np.linalg.lstsq(Y, X, rcond=None)
            r = np.linalg.norm(X - Y @ coef, axis=0)
            return [nm for nm, e in zip(names, r) if e > max(tol, 1e-9)]
        ours = outside(As, Bs, self.base_names)
        theirs = outside(Bs, As, reference.param_names)
        parts = [f'{src_name}: {", ".join(names)}' for src_name, names in
                 (('not expressible by the reference', ours),
                  ('reference parameters not expressible by this model', theirs)) if names]
        why = '; '.join(parts) or 'the fitted map is singular'
        return (f'{self.source}: this model ({len(self.base_names)} base parameters) and '
                f'{reference!r} ({reference.p}) do not describe the same identifiable '
                f'parameters (relative residual {res:.3g}, tol {tol:g}); {why}')


def _option_float(src, name, value, lo=None, hi=None, open_lo=False):
    """Option ``name`` as a finite float within ``[lo, hi]`` (``(lo, hi]`` if ``open_lo``)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{src}: option {name} must be a number, got {value!r}') from None
    bad = (not math.isfinite(x) or (lo is not None and (x < lo or (open_lo and x == lo)))
           or (hi is not None and x > hi))
    if bad:
        rng = f'{"(" if open_lo else "["}{lo}, {hi if hi is not None else "inf"}]'
        raise ValueError(f'{src}: option {name} must be in {rng}, got {value!r}')
    return x


#: radius of the solid sphere :func:`with_payload` gives the payload's inertia (m)
PAYLOAD_RADIUS = 0.02


def with_payload(urdf: str, mass: float, link: str | None = None, offset=(0.0, 0.0, 0.0),
                 joint_names=None, source: str = 'URDF') -> str:
    """Return ``urdf`` with a payload: a mass fixed to ``link`` at ``offset`` (its frame).

    The payload is a link ``payload`` on a fixed joint ``payload_joint``: a solid sphere of
    ``mass`` kg and radius :data:`PAYLOAD_RADIUS` (inertia ``2/5 mass r^2`` about its centre),
    so Pinocchio and MuJoCo add it to ``link`` alike. ``link`` defaults to the child link of
    the last joint of ``joint_names`` (default: the last joint of the file that is not fixed).

    Raises
    ------
    ValueError
        Bad XML, no such link, a non-positive or non-finite mass or offset.
    """
    if not (math.isfinite(mass) and mass > 0.0):
        raise ValueError(f"parameter 'payload.mass': must be a finite number > 0, got {mass}")
    offset = [float(v) for v in offset]
    if len(offset) != 3 or not all(math.isfinite(v) for v in offset):
        raise ValueError(f"parameter 'payload.offset': expected 3 finite numbers, got {offset}")
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise ValueError(f'{source}: not valid XML ({exc})') from None
    links = [e.get('name') for e in root.findall('link')]
    if link is None:
        joints = [j for j in root.findall('joint') if j.get('type') != 'fixed']
        if joint_names:
            joints = [j for j in joints if j.get('name') in joint_names] or joints
        if not joints:
            raise ValueError(f'{source}: no movable joint to carry the payload')
        child = joints[-1].find('child')
        link = child.get('link') if child is not None else None
    if link not in links:
        raise ValueError(f"parameter 'payload.link': {source} has no link {link!r} (its links: "
                         f'{", ".join(str(n) for n in links)})')
    if 'payload' in links:
        raise ValueError(f"{source}: already has a link named 'payload'")
    inertia = 0.4 * mass * PAYLOAD_RADIUS ** 2
    body = ET.SubElement(root, 'link', name='payload')
    inertial = ET.SubElement(body, 'inertial')
    ET.SubElement(inertial, 'origin', xyz='0 0 0', rpy='0 0 0')
    ET.SubElement(inertial, 'mass', value=repr(float(mass)))
    ET.SubElement(inertial, 'inertia', ixx=repr(inertia), iyy=repr(inertia), izz=repr(inertia),
                  ixy='0', ixz='0', iyz='0')
    joint = ET.SubElement(root, 'joint', name='payload_joint', type='fixed')
    ET.SubElement(joint, 'parent', link=link)
    ET.SubElement(joint, 'child', link='payload')
    ET.SubElement(joint, 'origin', xyz=' '.join(repr(v) for v in offset), rpy='0 0 0')
    return ET.tostring(root, encoding='unicode')
