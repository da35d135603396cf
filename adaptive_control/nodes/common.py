"""Small pieces every node shares: QoS, labelled array layouts, the spin loop, clean exit,
parameter descriptors and start-up errors that name the parameter and the params file.

Facts measured on the PyPI rclpy 7.1 / Fast DDS 2.14 stack that shape this module:
``EventsExecutor.spin()`` hangs, while a ``spin_once`` loop on it holds 1 kHz with ~0.5 ms
round trips; KEEP_LAST depth 1 drops messages at 1 kHz (control topics use >= 10, the 1 kHz
streams :data:`QOS_STREAM` 1000); EventsExecutor cannot deliver a MessageInfo to a callback
(``SystemError``) and sometimes misses a "message ready" event (:func:`sweep`).
"""
from __future__ import annotations

import signal
import sys
import threading
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

#: QoS of the 1 kHz control topics (joint states, torques, estimates): reliable, depth 10.
QOS_CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

#: QoS of the 1 kHz streams (states, torques, estimates, references, internals, clock), for
#: publishers and subscribers: as :data:`QOS_CONTROL` but 1000 deep. A reliable KEEP_LAST
#: writer or reader drops samples beyond its depth, so with depth 10 a process descheduled for
#: 10 ms on a loaded machine loses messages; at depth 1000 it takes a whole second. The
#: controller still answers only the newest queued state (``skip_stale``), so a deep queue
#: does not add latency.
QOS_STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: aliases: the QoS for publishers of the streams and for observers (recorder, tests)
QOS_PUBLISH = QOS_STREAM
QOS_OBSERVE = QOS_STREAM

LABEL_SEPARATOR = ','


def labelled_layout(labels: Sequence[str]) -> MultiArrayLayout:
    """A one-dimensional layout whose ``dim[0].label`` lists the entries' names.

    ``dim[0].label = "tau_1,tau_2"``, ``size = stride = len(labels)``; :func:`labels_of`
    reads it back. (std_msgs has no per-entry label, this is the documented convention.)
    """
    n = len(labels)
    return MultiArrayLayout(dim=[MultiArrayDimension(label=LABEL_SEPARATOR.join(labels),
                                                     size=n, stride=n)], data_offset=0)


def labels_of(layout: MultiArrayLayout) -> list[str]:
    """Entry names of a layout made by :func:`labelled_layout` (empty list if none)."""
    if not layout.dim or not layout.dim[0].label:
        return []
    return layout.dim[0].label.split(LABEL_SEPARATOR)


def labelled_array(labels: Sequence[str], values) -> Float64MultiArray:
    """A Float64MultiArray with a :func:`labelled_layout`."""
    msg = Float64MultiArray(layout=labelled_layout(labels))
    msg.data = [float(v) for v in values]
    return msg


def make_executor():
    """The executor every node spins on (EventsExecutor, driven by :func:`spin`)."""
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


_STOP = threading.Event()


def stop_requested() -> bool:
    """True after SIGINT/SIGTERM in a node started with ``graceful=True``."""
    return _STOP.is_set()


def ok() -> bool:
    """``rclpy.ok()`` and no stop requested: the condition of every node loop."""
    return rclpy.ok() and not _STOP.is_set()


def _install_stop_handlers() -> None:
    """SIGINT/SIGTERM only set a flag (no exception, the context stays valid).

    The node loops (spin_once with a timeout <= 0.1 s) see :func:`stop_requested` and return;
    the node's ``close()`` then still has a valid context, e.g. to wait until its last
    messages are acknowledged (a writer that exits first takes unacknowledged samples with
    it: a recorder a little behind would lose the end of a run).
    """
    def handler(signum, _frame):
        _STOP.set()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)


def spin(node: Node, executor=None, timeout_sec: float = 0.1,
         until: Callable[[], bool] | None = None) -> None:
    """Spin ``node`` with a ``spin_once`` loop until shutdown (or ``until()`` is true)."""
    executor = executor or make_executor()
    executor.add_node(node)
    try:
        while ok() and not (until and until()):
            executor.spin_once(timeout_sec=timeout_sec)
    finally:
        executor.remove_node(node)


def sweep(subscription, callback: Callable) -> int:
    """Take the messages waiting in ``subscription`` without an executor event.

    rclpy 7.1's EventsExecutor sometimes misses a "message ready" event (found by the
    recorder's author); such a message waits in the reader queue until the next one comes --
    in lock-step, where nothing else comes, forever. Loops call this when ``spin_once``
    returned without the callback having run. Returns the number of messages handled.
    """
    n = 0
    while True:
        try:
            with subscription.handle:
                taken = subscription.handle.take_message(subscription.msg_type,
                                                         subscription.raw)
        except Exception:  # the subscription is being destroyed, or no such API
            return n
        if taken is None:
            return n
        callback(taken[0])
        n += 1


def wait_for_all_acked(publishers, timeout_sec: float = 1.0) -> bool:
    """Wait (at most ``timeout_sec`` in total) until every reliable reader has acknowledged
    everything ``publishers`` published. Returns True if all did."""
    import time

    from rclpy.duration import Duration
    end = time.monotonic() + timeout_sec
    done = True
    for pub in publishers:
        left = max(0.0, end - time.monotonic())
        try:
            done = pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and done
        except Exception:  # context already shut down
            return False
    return done


def run_node(factory: Callable[[], Node], args=None) -> int:
    """``main()`` body of a node: init, build, spin, clean shutdown; exit code 0 on SIGINT.

    ``factory`` may raise ``ValueError`` (bad parameters): the message is printed and the
    exit code is 2.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return code


# --- parameters: descriptors, params files, start-up errors ----------------------------------

#: Descriptions (and scalar ranges) of the parameters in config/*.yaml, for ParameterDescriptor.
#: ``(description, (from, to) or None)``; ranges are inclusive ROS ranges, the strict checks
#: (e.g. ``rho1 > 2``) are done by the validators of the numerical core.
PARAM_DOCS: dict[str, tuple[str, tuple | None]] = {
    # /** (shared)
    'model.theta': ('true arm parameters theta = [t1 .. t9] (SPEC 2; kg m^2, N m, N m s/rad)',
                    None),
    'model.v_c': ('Coulomb sign regularisation: sgn_c(v) = tanh(v / v_c), 0 = exact sign (rad/s)',
                  (0.0, 10.0)),
    'joint_names': ('names of the two joints, in JointState order', None),
    'tau_max': ('actuator torque limits (N m, per joint)', None),
    # sim_plant
    'rate': ('sampling rate (Hz); sample k has stamp k * round(1e9 / rate) ns', (1.0, 100000.0)),
    'q0': ('initial joint positions (rad)', None),
    'q_dot0': ('initial joint velocities (rad/s)', None),
    'saturate': ('clip the commanded torque to [-tau_max, tau_max]', None),
    'substeps': ('RK4 sub-steps per sampling period', (1, 10000)),
    'mode': ('realtime (1 kHz wall timer) or lockstep (wait for the torque of each state)', None),
    'duration': ('simulated seconds to run, then exit 0 (0 = forever)', (0.0, 1.0e9)),
    'noise.seed': ('seed of the measurement noise generator', (0, 2**31 - 1)),
    'noise.position_std': ('std. dev. of the noise added to the published position (rad)',
                           (0.0, 10.0)),
    'noise.velocity_std': ('std. dev. of the noise added to the published velocity (rad/s)',
                           (0.0, 100.0)),
    'payload.time': ('simulated time (s) of a payload change (theta := payload.theta); < 0 = none',
                     (-1.0, 1.0e9)),
    'payload.theta': ('true parameters after the payload change (9 values)', None),
    'torque_timeout': ('real time: no torque for this long (s) -> apply zero torque and warn; '
                       '0 = never', (0.0, 3600.0)),
    'wait_for_controller': ('wait up to this long (s) for a controller (subscribed to the '
                            'states, publishing torques) before sample 0; 0 = do not wait',
                            (0.0, 3600.0)),
    'lockstep_retry': ('lock-step: re-publish the current state if its torque has not come '
                       'within this long (s)', (0.01, 3600.0)),
    # adaptive_controller
    'law': ('adaptive law: arteaga_tang | yao_tomizuka | tomei (a change takes effect at the '
            'next sample, theta_hat carries over)', None),
    'trajectory.k1_deg': ('desired trajectory offsets k_i1 (deg), SPEC 3', None),
    'trajectory.k2_deg': ('desired trajectory amplitudes k_i2 (deg), SPEC 3', None),
    'trajectory.w': ('desired trajectory frequencies w_i (rad/s), SPEC 3', None),
    'trajectory.k_e': ('desired trajectory start-up rates k_ei (1/s^3, > 0), SPEC 3', None),
    'K_p': ('diagonal of K_p (> 0), control law (3)', None),
    'Lambda': ('diagonal of Lambda (> 0): s = q_tilde_dot + Lambda q_tilde', None),
    'gamma0': ('gamma_i(0): Gamma(0) = diag(gamma0) (> 0), eq. (10)', None),
    'theta_hat0': ('initial estimate theta_hat(0) (applied at start / reset only)', None),
    'bounds.m': ('known lower bounds m_i <= theta_i', None),
    'bounds.M': ('known upper bounds theta_i <= M_i', None),
    'arteaga_tang.lambda_f': ('filter W(s) = lambda_f / (s + lambda_f) pole (1/s), SPEC 4',
                              (0.0, 1.0e6)),
    'arteaga_tang.eps1': ('eps1 of the robust gain rho, eq. (9)', (0.0, 1.0e6)),
    'arteaga_tang.eps2': ('eps2 of the robust gain rho, eq. (9)', (0.0, 1.0e6)),
    'arteaga_tang.rho1': ('rho1 (> 2) of the robust gain rho, eq. (9)', (2.0, 1.0e9)),
    'arteaga_tang.rho2': ('rho2 of the robust gain rho, eq. (9)', (0.0, 1.0e9)),
    'arteaga_tang.lambda2': ('lambda2 of Z_dot and h_dot, eq. (7)-(8)', (0.0, 1.0e9)),
    'arteaga_tang.lambda': ('forgetting rate lambda of Z_dot and h_dot, eq. (7)-(8) (1/s)',
                            (0.0, 1.0e6)),
    'arteaga_tang.gamma_d': ('gamma_di (0 < gamma_di <= gamma_i(0)), eq. (10)', None),
    'arteaga_tang.a': ('a_i >= 0 (decay of gamma_i), eq. (10)', None),
    'arteaga_tang.kappa': ('kappa_i > 1 of the bounding term f_b, eq. (11)', None),
    'arteaga_tang.l_margin': ('l_i = m_i - l_margin, eq. (11)-(12)', (0.0, 1.0e9)),
    'arteaga_tang.L_margin': ('L_i = m_i - L_margin (> l_margin), eq. (11)-(12)', (0.0, 1.0e9)),
    'arteaga_tang.u_margin': ('u_i = M_i + u_margin, eq. (11)-(12)', (0.0, 1.0e9)),
    'arteaga_tang.U_margin': ('U_i = M_i + U_margin (> u_margin), eq. (11)-(12)', (0.0, 1.0e9)),
    'yao_tomizuka.delta': ('delta of the robust term tau_a, eq. (28)', (0.0, 1.0e9)),
    'yao_tomizuka.eps': ('eps of the robust term tau_a, eq. (28)', (0.0, 1.0e9)),
    'yao_tomizuka.norm': ('norm used for ||Y_a||: fro or 2', None),
    'tomei.k_s': ('damping gain k of - k s, eq. (30)', (0.0, 1.0e9)),
    'tomei.k_y': ('nonlinear damping gain k of - k Y_a Y_a^T s, eq. (30)', (0.0, 1.0e9)),
    'tomei.eps': ('eps of the smooth projection p(theta_hat), eq. (31)', (0.0, 1.0e9)),
    'min_subscribers': ('readers of the state topic (controller, recorder, ...) to wait for '
                        'before sample 0', (0, 1000)),
    'input_limits.position': ('reject joint states with |q| above this (rad)', (0.0, 1.0e9)),
    'input_limits.velocity': ('reject joint states with |q_dot| above this (rad/s)',
                              (0.0, 1.0e9)),
    'input_limits.effort': ('reject joint states with |effort| above this (N m)', (0.0, 1.0e12)),
    'diagnostics_period': ('period of the /diagnostics report (s)', (0.01, 3600.0)),
    'skip_stale': ('when several states are queued, answer only the newest (real time under '
                   'load); lock-step never queues', None),
}


def describe(name: str, value, *, read_only: bool = False):
    """A ParameterDescriptor for ``name`` (description and range from :data:`PARAM_DOCS`)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    text, bounds = PARAM_DOCS.get(name, (f'{name} (see config/paper.yaml)', None))
    desc = ParameterDescriptor(name=name, description=text, read_only=read_only)
    if bounds is not None and not isinstance(value, bool):
        if isinstance(value, int):
            desc.integer_range = [IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]),
                                               step=0)]
        elif isinstance(value, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(bounds[0]),
                                                            to_value=float(bounds[1]), step=0.0)]
    return desc


def params_files(args=None) -> list[str]:
    """The ``--params-file`` arguments inside ``--ros-args`` of ``args`` (default sys.argv)."""
    args = list(sys.argv if args is None else args)
    out, in_ros = [], False
    i = 0
    while i < len(args):
        a = args[i]
        if a == '--ros-args':
            in_ros = True
        elif a == '--':
            in_ros = False
        elif in_ros and a == '--params-file' and i + 1 < len(args):
            out.append(args[i + 1])
            i += 1
        i += 1
    return out


def check_params_files(node_name: str, args=None) -> None:
    """Read every ``--params-file`` with :func:`adaptive_control.params.load_params` first.

    rcl's own parser reports a bad file with a message that names neither file nor
    parameter; this raises ``ValueError`` naming the file instead.
    """
    from ..params import load_params
    for path in params_files(args):
        try:
            load_params(path, node_name)
        except FileNotFoundError as exc:
            raise ValueError(str(exc)) from None
        except ValueError as exc:
            if 'no parameters for node' in str(exc):
                continue  # a file for other nodes only: rcl ignores it too
            raise


def declared_overrides(node: Node) -> dict:
    """Values given on the command line / params files for ``node`` (name -> value)."""
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    return {name: p.value for name, p in overrides.items()}


def startup_error(exc: Exception, args=None) -> ValueError:
    """A ValueError for a parameter error at start-up, naming the parameter and the file(s)."""
    files = params_files(args)
    where = f" (params file: {', '.join(files)})" if files else ' (command line / defaults)'
    text = str(exc)
    return ValueError(f'invalid parameter{where}: {text}')


def run_node_with_loop(factory, args=None, node_name=None, graceful: bool = False) -> int:
    """Like :func:`run_node`, for nodes that may drive their own loop.

    Before ``rclpy.init`` the params files are checked (:func:`check_params_files`). A node
    with a ``run(executor) -> int`` method is driven by it (its return value is the exit
    code); others are spun by :func:`spin`. ``graceful=True``: rclpy installs no signal
    handlers, SIGINT/SIGTERM set :func:`stop_requested` instead (see
    :func:`_install_stop_handlers`; the node's loops must test :func:`ok`).
    ``ValueError``, ``FileNotFoundError`` and rclpy ``ParameterException`` from ``factory``
    print ``error: ...`` naming the parameter and file, exit code 2.

    ``factory`` (and ``node_name``) may also be a sequence: several nodes in one process on
    one executor (composition, as in ros2/examples' ``composed.py``); the last node with a
    ``run`` method drives the loop, the others are added to its executor first. Nodes are
    closed in reverse order.
    """
    from rclpy.exceptions import ParameterException

    factories = list(factory) if isinstance(factory, (list, tuple)) else [factory]
    if node_name is None:
        names = []
    else:
        names = list(node_name) if isinstance(node_name, (list, tuple)) else [node_name]
    argv = list(sys.argv if args is None else args)
    try:
        for name in names:
            check_params_files(name, argv)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    try:
        if graceful:
            from rclpy.signals import SignalHandlerOptions
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
            _install_stop_handlers()
        else:
            rclpy.init(args=argv)
    except Exception as exc:  # rcl rejects the arguments or a params file it cannot parse
        print(f'error: cannot initialise ROS with these arguments: {exc}', file=sys.stderr)
        return 2
    nodes: list = []
    code = 0
    try:
        for make in factories:
            nodes.append(make())
        drivers = [n for n in nodes if callable(getattr(n, 'run', None))]
        if drivers:
            executor = make_executor()
            for n in nodes:
                if n is not drivers[-1]:
                    executor.add_node(n)
            code = int(drivers[-1].run(executor) or 0)
        elif len(nodes) == 1:
            spin(nodes[0])
        else:
            raise ValueError('several nodes in one process need one with a run() loop')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError as exc:
        if len(nodes) < len(factories):
            # rcl could not create the node (e.g. SROS2 enforced with an RMW built without
            # DDS Security, or a broken keystore): a clear error, not a traceback
            print(f'error: cannot create the node: {exc}', file=sys.stderr)
            code = 1
        # EventsExecutor.spin_once can raise while SIGINT/SIGTERM shuts the context down
        # ("Unable to convert call argument '0' to Python object"): that is a clean stop.
        elif rclpy.ok():
            raise
    except ParameterException as exc:
        print(f'error: {startup_error(exc, argv)}', file=sys.stderr)
        code = 2
    except (ValueError, FileNotFoundError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        code = 2
    finally:
        for node in reversed(nodes):
            close = getattr(node, 'close', None)
            try:
                if callable(close):
                    close()
                node.destroy_node()
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
        if rclpy.ok():
            rclpy.try_shutdown()
    return code


# --- unknown and mistyped parameters ----------------------------------------------------------

#: parameters rclpy itself declares on every node, and prefixes it interprets: never unknown
ROS_BUILTIN_PARAMETERS = frozenset(['use_sim_time', 'start_type_description_service'])
ROS_BUILTIN_PREFIXES = ('qos_overrides.',)


def _own_sections(doc, node: Node) -> dict:
    """Flat parameters of the sections of a params file that name ``node`` (not ``/**``)."""
    from ..params import _flatten
    names = {node.get_name(), node.get_fully_qualified_name()}
    out: dict = {}
    if not isinstance(doc, dict):
        return out
    for key, body in doc.items():
        key = str(key)
        if key == '/**':
            continue
        bare = key[:-len('/**')] if key.endswith('/**') else key
        if bare in names or bare.lstrip('/') in names or key.endswith('/' + node.get_name()):
            if isinstance(body, dict) and isinstance(body.get('ros__parameters'), dict):
                _flatten('', body['ros__parameters'], out)
    return out


def _type_name(t) -> str:
    return t.name.lower().replace('_array', ' array')


def _shown(value) -> str:
    if isinstance(value, (str, bool, int, float)):
        return repr(value)
    try:
        return repr(list(value))
    except TypeError:
        return repr(value)


def check_overrides(node: Node, defaults: dict, args=None) -> None:
    """Reject overrides (params files, ``-p``) that ``node`` does not declare, or whose type
    differs from the declared default's.

    rclpy ignores an override for an undeclared parameter silently (a typo such as
    ``arteaga_tang.rho_1`` would leave the default in force) and reports a wrong type with a
    message that names no file. Here the ``ValueError`` names the parameter, where it was
    given (the params file, or the command line) and, for a typo, the closest known names.
    Names in a ``/**`` section are exempt from the unknown check (that section is shared by
    every node: the recorder's parameters are not the controller's).
    """
    import difflib

    import yaml
    from rclpy.parameter import Parameter

    overrides = getattr(node, '_parameter_overrides', {}) or {}
    from ..params import _flatten
    own: list[tuple[str, dict]] = []
    shared: list[tuple[str, dict]] = []
    for path in params_files(args):
        try:
            with open(path) as f:
                doc = yaml.safe_load(f)
        except (OSError, yaml.YAMLError):
            continue  # reported by check_params_files / rcl
        own.append((path, _own_sections(doc, node)))
        body = doc.get('/**') if isinstance(doc, dict) else None
        flat: dict = {}
        if isinstance(body, dict) and isinstance(body.get('ros__parameters'), dict):
            _flatten('', body['ros__parameters'], flat)
        shared.append((path, flat))

    def where(name: str) -> tuple[str, bool]:
        """(where ``name`` was given, whether only in a shared ``/**`` section)."""
        for path, params in reversed(own):  # the node's own section wins, as in rcl
            if name in params:
                return f'params file {path}', False
        for path, params in reversed(shared):
            if name in params:
                return f'the /** section of params file {path}', True
        return 'the command line (-p)', False

    for name, param in overrides.items():
        if name in ROS_BUILTIN_PARAMETERS or name.startswith(ROS_BUILTIN_PREFIXES):
            continue
        source, only_shared = where(name)
        if name not in defaults:
            if only_shared:
                continue
            close = difflib.get_close_matches(name, list(defaults), n=3, cutoff=0.75)
            hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ''
            raise ValueError(f'unknown parameter {name!r} in {source}: {node.get_name()} '
                             f'has no such parameter{hint}')
        expected = Parameter.Type.from_parameter_value(defaults[name])
        got = getattr(param, 'type_', None)
        if got is not None and got != expected and got != Parameter.Type.NOT_SET:
            hint = ''
            if expected in (Parameter.Type.DOUBLE, Parameter.Type.DOUBLE_ARRAY) and got in (
                    Parameter.Type.INTEGER, Parameter.Type.INTEGER_ARRAY):
                hint = ' (write 1.0, not 1)'
            raise ValueError(f'parameter {name!r} in {source}: expected a '
                             f'{_type_name(expected)}{hint}, got a {_type_name(got)} '
                             f'{_shown(param.value)}')


# --- descriptors of the safety parameters (issue 5) -------------------------------------------

PARAM_DOCS.update({
    'input_limits.max_stamp_gap': ('reject a joint state whose stamp jumps more than this (s) '
                                   'ahead of the last accepted one (>= 2 periods)',
                                   (0.0, 1.0e9)),
    'watchdog.timeout': ('real time: no valid joint state for this long (s, wall clock) -> '
                         'publish safe_torque and an ERROR diagnostic', (1.0e-4, 3600.0)),
    'watchdog.lockstep_timeout': ('lock-step: no joint state for this long (s) -> ERROR '
                                  'diagnostic only (the plant waits for us; no torque is sent '
                                  'unasked)', (1.0e-3, 3600.0)),
    'watchdog.mode': ('auto (lock-step if /clock is published) | realtime | lockstep', None),
    'safe_torque': ('torque published by the watchdog and in FAULT (N m, |.| <= tau_max)',
                    None),
    'clip_torque': ('clip the published torque to [-tau_max, tau_max] (the law\'s demand is in '
                    'the internals tau_cmd_1, tau_cmd_2)', None),
    'guard.theta_hat_max': ('divergence guard: FAULT if max |theta_hat_i| exceeds this',
                            (0.0, 1.0e300)),
    'guard.s_max': ('divergence guard: FAULT if |s_i| exceeds this (rad/s)', (0.0, 1.0e300)),
    'guard.rho_max': ('divergence guard: FAULT if the robust gain rho (Arteaga-Tang, eq. (9)) '
                      'exceeds this', (0.0, 1.0e300)),
})


def samples_ns():
    """A compact record of per-sample durations in ns (8 bytes each, not a list of ints).

    The nodes keep every sample of a run for their end-of-run percentiles; a Python list costs
    ~36 bytes per int and grew the plant's RSS 5.7 % between 10 s and 60 s at 1 kHz.
    """
    from array import array
    return array('q')


def percentiles_us(values_ns) -> tuple[float, float, float]:
    """p50, p99 and max of durations in ns, in microseconds; NaN when there are none."""
    import math

    import numpy as np
    if len(values_ns) == 0:
        return (math.nan, math.nan, math.nan)
    a = np.asarray(values_ns, dtype=float) * 1e-3
    p50, p99 = np.percentile(a, [50, 99])
    return float(p50), float(p99), float(a.max())
