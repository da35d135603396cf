"""The MuJoCo plant: an independent physics engine integrating the arm of a URDF model.

MuJoCo loads the model's URDF text (:attr:`RobotModel.urdf`) itself, through its own URDF
importer, so the plant shares no dynamics code with the Pinocchio plant or the laws' regressors.
What it simulates, and how that differs from the Pinocchio plant
(:class:`~adaptive_control.plants.rigid.RigidPlant`):

- **Rigid-body dynamics** as in the URDF: link masses, centres of mass and inertia tensors
  exactly as written (``inertiafromgeom="false"``, ``balanceinertia="false"``: a tensor that
  breaks the triangle inequality is an error, not silently changed), except that a principal
  moment below ``1e-12`` kg m^2 is raised to it (``boundinertia``): a point mass (mass with
  a zero inertia tensor, as some links of SO-101, TALOS or Baxter are written), which
  Pinocchio takes as written, is refused by MuJoCo's compiler below ``mjMINVAL = 1e-15``;
  ``1e-12`` kg m^2 is 1 g at 0.03 mm, ``1e-7`` of a hobby arm's wrist inertia, and leaves
  every larger moment unchanged. ``<visual>`` and
  ``<collision>`` elements are dropped before loading (no meshes are read, no contacts exist),
  and contacts are disabled. Gravity ``(0, 0, -9.81)`` m/s^2, Pinocchio's default. Torque
  enters through ``qfrc_applied`` (no actuators), held for the whole period.
- **Viscous friction**: URDF ``<dynamics damping>`` becomes MuJoCo's joint ``damping``, the
  same ``D q_dot`` as the model's.
- **Coulomb friction**: URDF ``<dynamics friction>`` becomes MuJoCo's ``frictionloss``. That
  is *not* the model's ``f_c tanh(q_dot / v_c)`` (``model.v_c`` is not used here): it is a
  soft constraint of MuJoCo's solver, a force bounded by ``f_c`` that drives the joint's
  velocity to zero with a time constant (``solreffriction``). While that bound is reached it
  is ``-f_c sgn(q_dot)``; below, the force is what stops the joint, so it can also hold a
  joint still against a torque smaller than ``f_c`` (stiction), which tanh cannot. MuJoCo's
  default time constant, 0.02 s, leaves light joints far from Coulomb friction (the Panda's
  joint 7 reaches ``f_c`` only above several rad/s: a viscous damper in practice); this plant
  sets it to ``FRICTION_TIMECONST_STEPS = 2`` timesteps, the smallest MuJoCo calls safe
  (0.2 ms at 1 kHz with 10 substeps: each Panda joint moving alone feels the full ``-f_c``
  from 0.01 rad/s on, joint 7 from 0.13 rad/s). With friction on the two plants
  therefore differ near ``q_dot = 0``: a real model mismatch for the laws, by design.
- **Joint limits are off** (MuJoCo's limit constraint is disabled): the Pinocchio plant and the
  laws' models have none, so both plants see the same arm; a run that leaves the URDF's range
  shows it in its trajectory instead of hitting a wall that no model contains. Velocity limits
  are not enforced either; effort limits are (:meth:`MujocoPlant.apply`).
- **Integrator**: MuJoCo's ``implicitfast`` by default (the integrator MuJoCo recommends:
  damping taken implicitly), ``substeps`` MuJoCo steps of ``dt / substeps`` per period. On the
  Panda at 1 kHz with 10 substeps it costs about 116 us per period against 278 us for
  MuJoCo's RK4 (load 1.7 on 2 cores); it is first order in the step: over a 1 s open-loop
  run it departs from RK4 by 2.8e-3 rad without friction, 1.6e-4 rad with it.
  ``integrator='RK4'`` (bit for bit the RK4 of ``pinocchio.aba`` up to rounding, 1e-14 rad:
  the tests use it), ``'Euler'`` and ``'implicit'`` are MuJoCo's others. Around the one
  ``mj_step(..., nstep=substeps)`` call per period, :meth:`MujocoPlant.step` adds about 13 us
  of Python (66 us per Panda period against MuJoCo's own 53 us, load 1.8 on 2 cores;
  ``benchmarks/bench_plants.py``), with the same bits as before that was trimmed.

Divergence: MuJoCo resets its state to the initial one when an acceleration or state turns
non-finite. This plant does not let that hide a divergence: after such a step (or with a
non-finite torque, which passes saturation as in ``np.clip``) its state is NaN, as an RK4
integration of the model would be.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET  # noqa: N817 (the stdlib docs' alias)

import mujoco
import numpy as np

from .base import Plant

#: MuJoCo's URDF compiler settings this plant needs (injected into the URDF text in memory)
COMPILER = {
    'angle': 'radian',              # URDF angles are radians
    'discardvisual': 'true',
    'fusestatic': 'true',           # massless fixed links (a flange frame) fold into parents
    'inertiafromgeom': 'false',     # the URDF's <inertial>, never geometry
    'balanceinertia': 'false',      # a bad tensor is an error, not silently averaged
    'boundinertia': '1e-12',        # a point mass (zero moments), which MuJoCo refuses
}
#: names accepted by ``integrator=``
INTEGRATORS = {
    'RK4': mujoco.mjtIntegrator.mjINT_RK4,
    'Euler': mujoco.mjtIntegrator.mjINT_EULER,
    'implicit': mujoco.mjtIntegrator.mjINT_IMPLICIT,
    'implicitfast': mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
#: time constant of MuJoCo's frictionloss constraint, in timesteps (MuJoCo's safe minimum)
FRICTION_TIMECONST_STEPS = 2.0
#: Pinocchio's default gravity, m/s^2
GRAVITY = (0.0, 0.0, -9.81)

_ONE_DOF = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
_DIVERGED = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
             mujoco.mjtWarning.mjWARN_BADQVEL)


def urdf_for_mujoco(urdf: str, source: str = 'URDF') -> str:
    """Return the URDF text ``urdf`` as this plant gives it to MuJoCo (in memory).

    ``<visual>`` and ``<collision>`` are removed, and a ``<mujoco><compiler/></mujoco>``
    element inside ``<robot>`` gets :data:`COMPILER` (a ``<mujoco>`` element already there is
    kept; these attributes override the same ones in its ``<compiler>``, the others stay).

    Raises
    ------
    ValueError
        If the text is not XML or its root is not ``<robot>``; the message names ``source``.
    """
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise ValueError(f'{source}: not a valid URDF (XML): {exc}') from None
    if root.tag != 'robot':
        raise ValueError(f'{source}: the root element is <{root.tag}>, a URDF needs <robot>')
    for link in root.iter('link'):
        for child in list(link):
            if child.tag in ('visual', 'collision'):
                link.remove(child)
    ext = root.find('mujoco')
    if ext is None:
        ext = ET.Element('mujoco')
        root.insert(0, ext)
    compiler = ext.find('compiler')
    if compiler is None:
        compiler = ET.SubElement(ext, 'compiler')
    for key, value in COMPILER.items():
        compiler.set(key, value)
    return ET.tostring(root, encoding='unicode')


def _source(model) -> str:
    """Name the model's URDF for error messages: its file when the model knows it."""
    for attr in ('urdf_path', 'path', 'source'):
        where = getattr(model, attr, None)
        if where:
            return str(where)
    return f'URDF of robot {getattr(model, "name", "?")!r}'


class MujocoPlant(Plant):
    """An n-joint arm simulated by MuJoCo from the model's URDF (see the module docstring).

    Parameters
    ----------
    model : RobotModel
        The arm: ``model.urdf`` (URDF text) is what MuJoCo loads; ``model.joint_names`` map
        the state to MuJoCo's joints by name; ``model.tau_max`` saturates the torque.
    q0, q_dot0 : (n,) arrays, optional
        Initial state (default zeros).
    substeps : int
        MuJoCo steps per :meth:`step` (timestep ``dt / substeps``).
    saturate : bool
        Clip commanded torques at ``model.tau_max``.
    friction : bool
        Keep the URDF's damping and friction (MuJoCo ``damping`` and ``frictionloss``);
        ``False`` sets both to zero: the rigid-body dynamics alone.
    integrator : str
        One of :data:`INTEGRATORS` (default ``'implicitfast'``).

    Attributes
    ----------
    q, q_dot : (n,) arrays
        Current state, in the order of ``model.joint_names``.
    tau_applied : (n,) array
        The torque applied during the last :meth:`step` (after saturation).
    mjmodel, mjdata : mujoco.MjModel, mujoco.MjData
        The engine's model and data (read them; the plant owns them).

    Raises
    ------
    ValueError
        If the model has no URDF, MuJoCo rejects the URDF (bad XML, an inertia that is not
        positive definite or breaks the triangle inequality, ...: the message names the file
        and MuJoCo's element), a joint of ``model.joint_names`` is not a hinge or slide joint
        of the MuJoCo model, the MuJoCo model has other degrees of freedom, or a parameter is
        out of range.
    """

    kind = 'mujoco'

    def __init__(self, model, q0=None, q_dot0=None, substeps: int = 10, saturate: bool = True,
                 friction: bool = True, integrator: str = 'implicitfast'):
        if integrator not in INTEGRATORS:
            raise ValueError(f"parameter 'integrator': {integrator!r} is not one of "
                             f'{", ".join(INTEGRATORS)}')
        if getattr(model, 'urdf', None) is None:
            raise ValueError(f'robot {getattr(model, "name", "?")!r} has no URDF: the mujoco '
                             'plant needs one')
        self.friction = bool(friction)
        self.integrator = integrator
        source = _source(model)
        try:
            m = mujoco.MjModel.from_xml_string(urdf_for_mujoco(model.urdf, source))
        except ValueError as exc:      # MuJoCo's compiler errors name the element
            msg = ' '.join(str(exc).split())
            raise ValueError(f'{source}: MuJoCo rejects the URDF: {msg}') from None
        self.mjmodel = m
        self._qadr, self._dofadr = self._map_joints(m, tuple(model.joint_names), source)
        m.opt.gravity[:] = GRAVITY
        m.opt.integrator = INTEGRATORS[integrator]
        m.opt.disableflags |= (mujoco.mjtDisableBit.mjDSBL_CONTACT
                               | mujoco.mjtDisableBit.mjDSBL_LIMIT)
        if not self.friction:
            m.dof_damping[:] = 0.0
            m.dof_frictionloss[:] = 0.0
        self.mjdata = mujoco.MjData(m)
        self._dt = None
        self._views()
        super().__init__(model, q0, q_dot0, substeps, saturate)
        self._neg_tau_max = -self._tau_max

    def _views(self) -> None:
        """Keep views of the MjData arrays :meth:`_integrate` reads and writes (no copies).

        MuJoCo never reallocates them (``mj_resetData`` writes in place). With the joints in
        MuJoCo's own order (the usual case) the state is written as whole arrays, else
        through the address maps.
        """
        d = self.mjdata
        self._qpos, self._qvel, self._qfrc = d.qpos, d.qvel, d.qfrc_applied
        self._warning_numbers = d.warning.number
        idx = sorted(int(w) for w in _DIVERGED)
        # the counters of the divergence warnings: one slice when they are adjacent (they are)
        self._diverged = (slice(idx[0], idx[-1] + 1) if idx == list(range(idx[0], idx[-1] + 1))
                          else np.array(idx))
        n = len(self._qadr)
        self._in_order = (np.array_equal(self._qadr, np.arange(n))
                          and np.array_equal(self._dofadr, np.arange(n)))
        self._finite_buf = np.empty(3 * n)

    @staticmethod
    def _map_joints(m, names, source):
        """Return the qpos and dof addresses of the joints ``names`` in MuJoCo's ``m``."""
        mj_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
        qadr, dofadr = [], []
        for name in names:
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise ValueError(f'{source}: joint {name!r} of the model is not in the MuJoCo '
                                 f'model (its joints: {", ".join(mj_names) or "none"})')
            if int(m.jnt_type[j]) not in _ONE_DOF:
                raise ValueError(f'{source}: joint {name!r} is not a 1-DoF joint in MuJoCo '
                                 f'(type {mujoco.mjtJoint(m.jnt_type[j]).name})')
            qadr.append(int(m.jnt_qposadr[j]))
            dofadr.append(int(m.jnt_dofadr[j]))
        if m.nv != len(names) or m.nq != len(names):
            extra = [mj for mj in mj_names if mj not in names]
            raise ValueError(f'{source}: MuJoCo finds {m.nv} degrees of freedom, the model names '
                             f'{len(names)} joints (not in the model: '
                             f'{", ".join(extra) or "a free or ball joint"})')
        return np.array(qadr), np.array(dofadr)

    def reset(self, q0, q_dot0) -> None:
        """Set the state (finite, ``n`` values each); clear MuJoCo's data (warm start, time)."""
        super().reset(q0, q_dot0)
        mujoco.mj_resetData(self.mjmodel, self.mjdata)

    def set_effort_limits(self, tau_max) -> None:
        super().set_effort_limits(tau_max)
        self._neg_tau_max = -self._tau_max

    def apply(self, tau) -> np.ndarray:
        """Return the torque that reaches the joints for a commanded ``tau`` (saturation).

        As :meth:`Plant.apply <adaptive_control.plants.base.Plant.apply>`, with ``np.clip``
        written as the two ufuncs it is (``minimum(maximum(tau, -tau_max), tau_max)``: the same
        bits, NaN passes), without its wrapper's cost.
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n,):
            raise ValueError(f'torque: expected {self.n} values, got shape {tau.shape}')
        if self.saturate:
            return np.minimum(np.maximum(tau, self._neg_tau_max), self._tau_max)
        return tau.copy()

    def _integrate(self, tau_a: np.ndarray, dt: float) -> None:
        """``substeps`` MuJoCo steps of ``dt / substeps`` with ``tau_a`` applied.

        One ``mj_step(..., nstep=substeps)``; around it only writes into preallocated MjData
        views and one finiteness check of torque and state together.
        """
        if dt != self._dt:
            if not (dt > 0.0 and np.isfinite(dt)):
                raise ValueError(f'dt must be a finite number > 0, got {dt}')
            h = dt / self.substeps
            self.mjmodel.opt.timestep = h
            # frictionloss as close to Coulomb as MuJoCo allows (see the module docstring)
            self.mjmodel.dof_solref[:, 0] = FRICTION_TIMECONST_STEPS * h
            self.mjmodel.dof_solref[:, 1] = 1.0
            self._dt = dt
        n = self.n
        buf = self._finite_buf
        buf[:n] = tau_a
        buf[n:2 * n] = self.q
        buf[2 * n:] = self.q_dot
        if not np.isfinite(buf).all():
            self._diverge()
            return
        warn, idx = self._warning_numbers, self._diverged
        before = warn[idx].tolist()
        if self._in_order:
            self._qpos[:] = buf[n:2 * n]
            self._qvel[:] = buf[2 * n:]
            self._qfrc[:] = tau_a
            mujoco.mj_step(self.mjmodel, self.mjdata, nstep=self.substeps)
            if warn[idx].tolist() != before:
                self._diverge()
            else:
                self.q = self._qpos.copy()
                self.q_dot = self._qvel.copy()
            return
        self._qpos[self._qadr] = self.q
        self._qvel[self._dofadr] = self.q_dot
        self._qfrc[self._dofadr] = tau_a
        mujoco.mj_step(self.mjmodel, self.mjdata, nstep=self.substeps)
        if warn[idx].tolist() != before:
            self._diverge()
        else:
            self.q = self._qpos[self._qadr]          # (fancy indexing copies)
            self.q_dot = self._qvel[self._dofadr]

    def _diverge(self) -> None:
        """Make the state NaN (MuJoCo would have reset it) and clear MuJoCo's data."""
        self.q = np.full(self.n, np.nan)
        self.q_dot = np.full(self.n, np.nan)
        mujoco.mj_resetData(self.mjmodel, self.mjdata)
