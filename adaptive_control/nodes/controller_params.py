"""The parameters of the ``adaptive_controller`` node (ROS-free).

Its schema and validated configuration.

:data:`SCHEMA` declares every parameter once (see :mod:`adaptive_control.nodes.schema`); the
node declares, describes and checks them from it. :class:`ControllerConfig` builds the whole
configuration from flat values: the schema's simple checks first, then the pieces, each
with its own cross-field checks (every law's ``from_params``, not only the selected one's;
``Trajectory.from_params``; ``ArmParams.from_params``; the input limits; ``SafetyConfig``).

Groups (what a run-time change rebuilds, see ``AdaptiveControllerNode._apply``): ``law`` a
new law object, reset at the next sample with the old ``theta_hat``; ``gains``
``law.configure(p)``; ``initial`` nothing until the law is reset; ``trajectory`` a new
reference; ``input_limits``, ``joints``, ``safety``, ``rate``, ``diagnostics``,
``skip_stale`` the matching piece of the node.
"""
from __future__ import annotations

from ..laws import LAW_NAMES, make_law
from ..model import ArmParams
from ..plant import period_ns
from ..trajectory import Trajectory
from .safety import WATCHDOG_MODES, SafetyConfig
from .schema import SHARED, Derived, Param, Schema, ge, gt, one_of, size_of
from .validation import InputLimits

NODE_NAME = 'adaptive_controller'

_JOINT = size_of('joint_names', 'one per joint')
_THETA = size_of('model.theta', 'one per model parameter')
_AT = 'Arteaga-Tang'

SCHEMA = Schema(NODE_NAME, [
    *SHARED,
    Param('law', 'string', 'adaptive law; a change takes effect at the next sample, theta_hat '
          'carries over', validators=(one_of(*LAW_NAMES, what='law'),), group='law'),
    Param('rate', 'double', 'control rate: the period 1 / rate is the deadline of one sample',
          'Hz', range=(1.0, 100000.0), validators=(gt(0.0),), group='rate'),
    # desired trajectory, SPEC 3
    Param('trajectory.k1_deg', 'double_array', 'desired trajectory offsets k_i1, SPEC 3', 'deg',
          validators=(_JOINT,), group='trajectory'),
    Param('trajectory.k2_deg', 'double_array', 'desired trajectory amplitudes k_i2, SPEC 3',
          'deg', validators=(_JOINT,), group='trajectory'),
    Param('trajectory.w', 'double_array', 'desired trajectory frequencies w_i, SPEC 3', 'rad/s',
          validators=(_JOINT,), group='trajectory'),
    Param('trajectory.k_e', 'double_array', 'desired trajectory start-up rates k_ei, SPEC 3',
          '1/s^3', validators=(_JOINT, gt(0.0)), group='trajectory'),
    # common to the three laws, SPEC 8
    Param('K_p', 'double_array', 'diagonal of K_p, control law (3)', validators=(_JOINT, gt(0.0)),
          group='gains'),
    Param('Lambda', 'double_array', 'diagonal of Lambda: s = q_tilde_dot + Lambda q_tilde',
          '1/s', validators=(_JOINT, gt(0.0)), group='gains'),
    Param('gamma0', 'double_array', 'gamma_i(0): Gamma(0) = diag(gamma0), eq. (10)',
          validators=(_THETA, gt(0.0)), group='gains'),
    Param('theta_hat0', 'double_array', 'initial estimate theta_hat(0), applied at start and at '
          'a reset only', validators=(_THETA,), group='initial'),
    Param('bounds.m', 'double_array', 'known lower bounds m_i <= theta_i (<= M_i)',
          validators=(_THETA,), group='gains'),
    Param('bounds.M', 'double_array', 'known upper bounds theta_i <= M_i', validators=(_THETA,),
          group='gains'),
    # law A: Arteaga & Tang (3), (6)-(12)
    Param('arteaga_tang.lambda_f', 'double', f'{_AT}: pole of the filter W(s) = lambda_f / (s + '
          'lambda_f), SPEC 4', '1/s', range=(0.0, 1.0e6), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.eps1', 'double', f'{_AT}: eps1 of the robust gain rho, eq. (9)',
          range=(0.0, 1.0e6), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.eps2', 'double', f'{_AT}: eps2 of the robust gain rho, eq. (9)',
          range=(0.0, 1.0e6), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.rho1', 'double', f'{_AT}: rho1 of the robust gain rho, eq. (9)',
          range=(2.0, 1.0e9), validators=(gt(2.0),), group='gains'),
    Param('arteaga_tang.rho2', 'double', f'{_AT}: rho2 of the robust gain rho, eq. (9)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.lambda2', 'double', f'{_AT}: lambda2 of Z_dot and h_dot, eq. (7)-(8)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.lambda', 'double', f'{_AT}: forgetting rate lambda of Z_dot and h_dot, '
          'eq. (7)-(8)', '1/s', range=(0.0, 1.0e6), group='gains'),
    Param('arteaga_tang.gamma_d', 'double_array', f'{_AT}: gamma_di (gamma_di <= gamma_i(0)), '
          'eq. (10)', validators=(_THETA, gt(0.0)), group='gains'),
    Param('arteaga_tang.a', 'double_array', f'{_AT}: a_i, the decay of gamma_i, eq. (10)',
          validators=(_THETA, ge(0.0)), group='gains'),
    Param('arteaga_tang.kappa', 'double_array', f'{_AT}: kappa_i of the bounding term f_b, '
          'eq. (11)', validators=(_THETA, gt(1.0)), group='gains'),
    Param('arteaga_tang.l_margin', 'double', f'{_AT}: l_i = m_i - l_margin, eq. (11)-(12)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.L_margin', 'double', f'{_AT}: L_i = m_i - L_margin (L_margin > '
          'l_margin), eq. (11)-(12)', range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.u_margin', 'double', f'{_AT}: u_i = M_i + u_margin, eq. (11)-(12)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('arteaga_tang.U_margin', 'double', f'{_AT}: U_i = M_i + U_margin (U_margin > '
          'u_margin), eq. (11)-(12)', range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    # law B: Yao & Tomizuka (27)-(29)
    Param('yao_tomizuka.delta', 'double', 'Yao-Tomizuka: delta of the robust term tau_a, '
          'eq. (28)', range=(0.0, 1.0e9), group='gains'),
    Param('yao_tomizuka.eps', 'double', 'Yao-Tomizuka: eps of the robust term tau_a, eq. (28)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('yao_tomizuka.norm', 'string', "Yao-Tomizuka: norm used for ||Y_a||: 'fro' (an upper "
          "bound of the 2-norm) or '2' (checked by the law)", group='gains'),
    # law C: Tomei (30)-(31)
    Param('tomei.k_s', 'double', 'Tomei: damping gain k of - k s, eq. (30)', range=(0.0, 1.0e9),
          validators=(gt(0.0),), group='gains'),
    Param('tomei.k_y', 'double', 'Tomei: nonlinear damping gain k of - k Y_a Y_a^T s, eq. (30)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    Param('tomei.eps', 'double', 'Tomei: eps of the smooth projection p(theta_hat), eq. (31)',
          range=(0.0, 1.0e9), validators=(gt(0.0),), group='gains'),
    # baselines (issue 13): slotine_li and computed_torque have no gains of their own
    Param('composite.lambda_f', 'double', 'composite (Slotine-Li 1989): pole of the torque '
          'filter W(s) = lambda_f / (s + lambda_f)', '1/s', range=(0.0, 1.0e6),
          validators=(gt(0.0),), group='gains'),
    Param('composite.R', 'double', 'composite: weight R of the prediction error, theta_hat_dot '
          '= -Gamma^-1 (Y_a^T s + R Y_f^T eps)', range=(0.0, 1.0e12), validators=(ge(0.0),),
          group='gains'),
    Param('pd_gravity.theta_scale', 'double', 'PD + gravity: nominal parameters theta_nom = '
          'theta_scale model.theta of tau = g(q; theta_nom) - K_p s', range=(0.0, 1.0e6),
          validators=(ge(0.0),), group='gains'),
    # input validation (issue 5)
    Param('input_limits.position', 'double', 'reject joint states with |q| above this', 'rad',
          default=50.0, range=(0.0, 1.0e9), validators=(gt(0.0),), group='input_limits'),
    Param('input_limits.velocity', 'double', 'reject joint states with |q_dot| above this',
          'rad/s', default=500.0, range=(0.0, 1.0e9), validators=(gt(0.0),),
          group='input_limits'),
    Param('input_limits.effort', 'double', 'reject joint states with |effort| above this', 'N m',
          default=1.0e4, range=(0.0, 1.0e12), validators=(gt(0.0),), group='input_limits'),
    Param('input_limits.max_stamp_gap', 'double', 'reject a joint state whose stamp jumps more '
          'than this ahead of the last accepted one (at least 2 / rate); the law never '
          'integrates over more', 's', default=0.1, range=(0.0, 1.0e9), validators=(gt(0.0),),
          group='input_limits'),
    # the node
    Param('diagnostics_period', 'double', 'period of the /diagnostics report', 's', default=1.0,
          range=(0.01, 3600.0), validators=(gt(0.0),), group='diagnostics'),
    Param('skip_stale', 'bool', 'when several states are queued, answer only the newest (real '
          'time under load); lock-step never queues', default=True, group='skip_stale'),
    # safety (issue 5)
    Param('watchdog.timeout', 'double', 'real time: no valid joint state for this long (wall '
          'clock) -> publish safe_torque and an ERROR diagnostic', 's', default=0.005,
          range=(1.0e-4, 3600.0), validators=(gt(0.0),), group='safety'),
    Param('watchdog.lockstep_timeout', 'double', 'lock-step: no joint state for this long -> '
          'ERROR diagnostic only (the plant waits for us; no torque is sent unasked)', 's',
          default=1.0, range=(1.0e-3, 3600.0), validators=(gt(0.0),), group='safety'),
    Param('watchdog.mode', 'string', 'auto: lock-step if the state source publishes /clock; '
          'realtime; lockstep', default='auto',
          validators=(one_of(*WATCHDOG_MODES),), group='safety'),
    Param('safe_torque', 'double_array', 'torque published by the watchdog and in FAULT '
          '(|safe_torque_j| <= tau_max_j)', 'N m',
          default=Derived(lambda d: [0.0] * len(d['joint_names']), 'zero, one per joint'),
          validators=(_JOINT,), group='safety'),
    Param('clip_torque', 'bool', "clip the published torque to [-tau_max, tau_max] (the law's "
          'demand is in the internals tau_cmd_*)', default=False, group='safety'),
    Param('guard.theta_hat_max', 'double', 'divergence guard: FAULT if max |theta_hat_i| '
          'exceeds this', default=1.0e4, range=(0.0, 1.0e300), validators=(gt(0.0),),
          group='safety'),
    Param('guard.s_max', 'double', 'divergence guard: FAULT if |s_i| exceeds this', 'rad/s',
          default=1.0e3, range=(0.0, 1.0e300), validators=(gt(0.0),), group='safety'),
    Param('guard.rho_max', 'double', 'divergence guard: FAULT if the robust gain rho '
          '(Arteaga-Tang, eq. (9)) exceeds this', default=1.0e13, range=(0.0, 1.0e300),
          validators=(gt(0.0),), group='safety'),
])


def controller_defaults() -> dict:
    """Return every parameter of the node with its default.

    The schema's defaults; deployment data from the shipped config/paper.yaml.
    """
    return SCHEMA.defaults()


class ControllerConfig:
    """The validated configuration built from flat parameters (ROS-free).

    Raises
    ------
    ValueError
        Naming the parameter: the schema's checks first, then the cross-field checks.
    """

    def __init__(self, p: dict):
        SCHEMA.check(p)
        self.law_name = p['law']
        self.law = make_law(self.law_name, p)
        # the other laws' gains too: a swap to them must not be the first check of their values
        for other in LAW_NAMES:
            if other != self.law_name:
                make_law(other, p)
        self.trajectory = Trajectory.from_params(p)
        self.arm = ArmParams.from_params(p)
        self.rate = float(p['rate'])
        self.period_ns = period_ns(self.rate)
        self.limits = InputLimits.from_params(p)
        if self.limits.max_stamp_gap < 2.0 / self.rate:
            raise ValueError(f"parameter 'input_limits.max_stamp_gap': must be at least two "
                             f'periods (2 / rate = {2.0 / self.rate:g} s), got '
                             f'{self.limits.max_stamp_gap:g}')
        self.diagnostics_period = float(p['diagnostics_period'])
        self.skip_stale = p['skip_stale']
        self.safety = SafetyConfig.from_params(p)
