"""The parameters of the ``adaptive_controller`` node (ROS-free).

Its schema and validated configuration.

:data:`SCHEMA` declares every parameter once (see :mod:`adaptive_control.config.schema`); the
node declares, describes and checks them from it. :class:`ControllerConfig` builds the whole
configuration from flat values. The schema composes the tables of the pieces (the
trajectory's, the common gains and every law's from :func:`adaptive_control.laws.parameters`,
the input limits and the safety parameters from :mod:`adaptive_control.config.safety`) with
the node's own; each piece resolves its table in its ``from_params`` (type, range,
validators) and adds its cross-field checks, so a value is checked once: every law's
``from_params``, not only the selected one's; the input limits; ``SafetyConfig``.
:class:`ControllerConfig` itself checks the ``/**`` section, the node's own parameters, and the
robot model and its consistency with ``joints`` and ``model.theta``
(:mod:`adaptive_control.config.robot`).

Groups (what a run-time change rebuilds, see ``AdaptiveControllerNode._apply``): ``law`` a
new law object, reset at the next sample with the old ``theta_hat``; ``gains``
``law.configure(p)``; ``initial`` nothing until the law is reset; ``trajectory`` a new
reference; ``input_limits``, ``joints`` (the parameters ``joints``, ``command_joints``), ``safety``,
``rate``, ``diagnostics``, ``skip_stale``, ``applied_torque``, ``publish`` the matching piece
of the node; ``reference`` is read-only.
"""
from __future__ import annotations

from .. import laws, trajectory
from ..laws import LAW_NAMES, make_law
from ..timebase import period_ns
from ..trajectory import Trajectory
from .robot import check_model_params, load_model, schema_defaults
from .safety import INPUT_LIMITS, SAFETY, InputLimits, SafetyConfig
from .schema import SHARED, Derived, Param, Schema, gt, one_of, unique

#: values of ``reference`` (see :mod:`adaptive_control.nodes.session`)
REFERENCE_MODES = ('builtin', 'hold', 'trajectory')
#: values of ``trajectory.start``
START_MODES = ('reference', 'measured')
#: values of ``applied_torque``
APPLIED_TORQUE_MODES = ('effort', 'commanded')

NODE_NAME = 'adaptive_controller'

SCHEMA = Schema(NODE_NAME, [
    *SHARED,
    Param('law', 'string', 'adaptive law; a change takes effect at the next sample, theta_hat '
          'carries over', validators=(one_of(*LAW_NAMES, what='law'),), group='law'),
    Param('rate', 'double', 'control rate: the period 1 / rate is the deadline of one sample',
          'Hz', range=(1.0, 100000.0), validators=(gt(0.0),), group='rate'),
    *trajectory.PARAMETERS,
    Param('reference', 'string', 'what the law follows from its activation (the first accepted '
          'state): builtin = the trajectory.* trajectory (SPEC 3); hold = the posture measured '
          'at activation; trajectory = hold until a JointTrajectory goal arrives, then the '
          'goal', default='builtin', read_only=True,
          validators=(one_of(*REFERENCE_MODES, what='reference'),), group='reference'),
    Param('trajectory.start', 'string', 'where the builtin trajectory starts: reference = at '
          'q_d(0) = trajectory.q0_deg; measured = at the posture measured at activation '
          '(q0 := that posture)', default='reference', read_only=True,
          validators=(one_of(*START_MODES, what='trajectory.start'),), group='reference'),
    Param('applied_torque', 'string', "the law's tau_applied (the filtered torque's input): "
          'effort = the effort of the JointState; commanded = the torque last published, '
          'clipped at tau_max (also used when a JointState has no effort)', default='effort',
          validators=(one_of(*APPLIED_TORQUE_MODES, what='applied_torque'),),
          group='applied_torque'),
    Param('command_joints', 'string_array', 'the joints of the published torque, in this order '
          "(a forward command controller's joints list; JTC's command_joints); the joints of "
          'joints in any order',
          default=Derived(lambda d: list(d['joints']), 'joints'),
          validators=(unique(),), group='joints'),
    *laws.parameters(),
    *INPUT_LIMITS,
    # the node
    Param('diagnostics_period', 'double', 'period of the /diagnostics report', 's', default=1.0,
          range=(0.01, 3600.0), validators=(gt(0.0),), group='diagnostics'),
    Param('publish.internals_every', 'int', 'publish ~/internals at every N-th answered state '
          '(the first one included); 1 = every sample, which bags and the comparison need',
          default=1, range=(1, 1000000), group='publish'),
    Param('publish.theta_hat_every', 'int', 'publish ~/theta_hat at every N-th answered state '
          '(the first one included); 1 = every sample, which bags and the comparison need',
          default=1, range=(1, 1000000), group='publish'),
    Param('skip_stale', 'bool', 'when several states are queued, answer only the newest (real '
          'time under load); lock-step never queues', default=True, group='skip_stale'),
    *SAFETY,
    Param('autostart', 'bool', 'lifecycle: configure and activate at start (as a node without '
          'a lifecycle); false: wait in unconfigured for ~/change_state', default=True,
          read_only=True, group='lifecycle'),
])


def controller_defaults(values: dict | None = None) -> dict:
    """Return every parameter of the node with its default, for the robot ``values`` name.

    The schema's defaults; deployment data from the shipped params file for that robot
    (:func:`adaptive_control.config.robot.complete_params`: ``config/paper.yaml`` for the paper's
    arm).
    """
    return schema_defaults(SCHEMA, values or {})


class ControllerConfig:
    """The validated configuration built from flat parameters (ROS-free).

    Raises
    ------
    ValueError
        Naming the parameter: the schema's checks first, then the cross-field checks.
    """

    #: the parameters that no piece resolves itself, checked here: all but the laws' gains
    #: (common and own), the trajectory, the input limits and the safety parameters (their
    #: from_params check them)
    OWN = tuple(p.name for p in SCHEMA
                if p not in (*laws.parameters(), *laws.COMMON_PARAMETERS,
                             *trajectory.PARAMETERS, *INPUT_LIMITS, *SAFETY))

    def __init__(self, p: dict):
        missing = [n for n in SCHEMA.names if n not in p]
        if missing:
            raise ValueError(f'parameter {missing[0]!r}: missing')
        SCHEMA.check(p, self.OWN)
        self.model = load_model(p)
        check_model_params(p, self.model)
        self.joint_names = list(self.model.joint_names)
        self.reference = p['reference']
        self.trajectory_start = p['trajectory.start']
        self.applied_torque = p['applied_torque']
        self.command_joints = [str(j) for j in p['command_joints']]
        if sorted(self.command_joints) != sorted(self.joint_names):
            raise ValueError(f"parameter 'command_joints': the joints {self.joint_names} in any "
                             f'order, got {self.command_joints}')
        self.law_name = p['law']
        self.law = make_law(self.law_name, p, self.model)
        # the other laws' gains too: a swap to them must not be the first check of their values
        for other in LAW_NAMES:
            if other != self.law_name:
                make_law(other, p, self.model)
        self.trajectory = Trajectory.from_params(p, self.model.n)
        self.rate = float(p['rate'])
        self.period_ns = period_ns(self.rate)
        self.limits = InputLimits.from_params(p)
        if self.limits.max_stamp_gap < 2.0 / self.rate:
            raise ValueError(f"parameter 'input_limits.max_stamp_gap': must be at least two "
                             f'periods (2 / rate = {2.0 / self.rate:g} s), got '
                             f'{self.limits.max_stamp_gap:g}')
        self.diagnostics_period = float(p['diagnostics_period'])
        self.skip_stale = p['skip_stale']
        self.autostart = bool(p['autostart'])
        self.internals_every = int(p['publish.internals_every'])
        self.theta_hat_every = int(p['publish.theta_hat_every'])
        self.safety = SafetyConfig.from_params(p)
