"""Small pieces every node shares.

QoS, labelled array layouts, the spin loop, clean exit, and start-up errors that name the
parameter and where it was given (params file or ``-p``).

Facts measured on the PyPI rclpy 7.1 / Fast DDS 2.14 stack that shape this module:
``EventsExecutor.spin()`` hangs, while a ``spin_once`` loop on it holds 1 kHz with ~0.5 ms
round trips; KEEP_LAST depth 1 drops messages at 1 kHz (control topics use >= 10, the 1 kHz
streams :data:`QOS_STREAM` 1000); EventsExecutor cannot deliver a MessageInfo to a callback
(``SystemError``) and sometimes misses a "message ready" event (:func:`sweep`).
"""
from __future__ import annotations

import json
import os
import signal
import sys
import threading
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from .timing import percentiles_us, samples_ns  # noqa: F401 (the nodes import them from here)
from .. import entry
from ..config.files import (DEPRECATED_NAMES, _flatten, deprecation_message, load_params,
                            rename_deprecated)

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
#: QoS of ``robot_description``: reliable, transient local, depth 1 (as robot_state_publisher's):
#: a subscriber that comes later still gets the last message
QOS_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: aliases: the QoS for publishers of the streams and for observers (recorder, tests)
QOS_PUBLISH = QOS_STREAM
QOS_OBSERVE = QOS_STREAM

LABEL_SEPARATOR = ','


def labelled_layout(labels: Sequence[str]) -> MultiArrayLayout:
    """Return a one-dimensional layout whose ``dim[0].label`` lists the entries' names.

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
    """Return a Float64MultiArray with a :func:`labelled_layout`."""
    msg = Float64MultiArray(layout=labelled_layout(labels))
    msg.data = [float(v) for v in values]
    return msg


def make_executor():
    """Return the executor every node spins on (EventsExecutor, driven by :func:`spin`)."""
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


#: prefix of the keys of the template ``config/arm.yaml`` that no node has (the params command
#: expands them, as :func:`adaptive_control.config.robot.expand` drops every ``bandwidth.*``)
TEMPLATE_PREFIX = 'bandwidth.'

#: the ``schema`` key of a run summary file (see :func:`write_summary`)
SUMMARY_SCHEMA = 'adaptive_control/run_summary/1'


def summary_dir() -> Path:
    """Directory of the run summaries: ``summaries/`` in ROS' log directory (``ROS_LOG_DIR``)."""
    try:
        base = Path(rclpy.logging.get_logging_directory())
    except Exception:  # no logging directory available: the documented default
        base = Path(os.environ.get('ROS_LOG_DIR') or Path.home() / '.ros' / 'log')
    return base / 'summaries'


def write_summary(node_name: str, values: Mapping[str, Any]) -> Path | None:
    """Write a node's end-of-run summary as one JSON file; return its path (None if it failed).

    The machine-readable twin of the summary line a node logs at the end of a run: tests and
    benchmarks read this file, not the log text. The file is
    ``<log dir>/summaries/<node>.<pid>.json`` (:func:`summary_dir`), one JSON object with
    the keys ``schema`` (:data:`SUMMARY_SCHEMA`), ``node``, ``pid``, ``end`` (``duration`` /
    ``stopped``) and the node's own values (docs/architecture.md, *Run summaries*).
    Written atomically (a temporary file, then a rename); a failure is logged, not raised.
    """
    doc = {'schema': SUMMARY_SCHEMA, 'node': node_name, 'pid': os.getpid(), **values}
    path = summary_dir() / f'{node_name}.{os.getpid()}.json'
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix('.json.tmp')
        tmp.write_text(json.dumps(doc, indent=1, default=float) + '\n')
        tmp.replace(path)
    except OSError as exc:
        print(f'[WARN] [{node_name}]: cannot write the run summary {path}: {exc}',
              file=sys.stderr, flush=True)
        return None
    return path


_STOP = threading.Event()


def stop_requested() -> bool:
    """Return True after SIGINT/SIGTERM in a node started with ``graceful=True``."""
    return _STOP.is_set()


def ok() -> bool:
    """Return True while rclpy is ok and no stop is requested (the condition of node loops)."""
    return rclpy.ok() and not _STOP.is_set()


#: set while the nodes are being built (before their loop runs): a stop request interrupts
_STARTING = threading.Event()


def _install_stop_handlers() -> None:
    """SIGINT/SIGTERM set a flag; during start-up they also interrupt it.

    While the nodes are being built (loading a URDF model, compiling or loading kernels,
    declaring parameters: seconds on a loaded machine) the handler raises
    ``KeyboardInterrupt``, so that start-up stops at once and the process exits 0 after
    destroying what was built. Once the loop runs, it only sets the flag (no exception, the
    context stays valid): the node loops (spin_once with a timeout <= 0.1 s) see
    :func:`stop_requested` and return; the node's ``close()`` then still has a valid
    context, e.g. to wait until its last messages are acknowledged (a writer that exits first
    takes unacknowledged samples with it: a recorder a little behind would lose the end of a
    run).
    """
    def handler(signum, _frame):
        _STOP.set()
        if _STARTING.is_set():
            _STARTING.clear()
            raise KeyboardInterrupt
    _STARTING.set()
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
    """Wait until every reliable reader has acknowledged everything ``publishers`` published.

    Waits at most ``timeout_sec`` in total. Returns True if all did.
    """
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
    """Run a node's ``main()`` body: init, build, spin, clean shutdown; exit code 0 on SIGINT.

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


# --- parameters: params files, where an override comes from, start-up errors ---------------
# (the parameters themselves, their descriptors and checks: adaptive_control.config.schema)

#: parameters rclpy itself declares on every node, and prefixes it interprets: never unknown
ROS_BUILTIN_PARAMETERS = frozenset(['use_sim_time', 'start_type_description_service'])
ROS_BUILTIN_PREFIXES = ('qos_overrides.',)


def _ros_args(args=None) -> list[tuple[str, str]]:
    """Return the ``--params-file`` and ``-p``/``--param`` arguments inside ``--ros-args``.

    Those of ``args`` (default sys.argv), in order, as ``(option, value)`` pairs.
    """
    args = list(sys.argv if args is None else args)
    out, in_ros = [], False
    i = 0
    while i < len(args):
        a = args[i]
        if a == '--ros-args':
            in_ros = True
        elif a == '--':
            in_ros = False
        elif in_ros and a in ('--params-file', '-p', '--param') and i + 1 < len(args):
            out.append(('--params-file' if a == '--params-file' else '-p', args[i + 1]))
            i += 1
        i += 1
    return out


def params_files(args=None) -> list[str]:
    """Return the ``--params-file`` arguments inside ``--ros-args`` of ``args``.

    ``args`` defaults to sys.argv.
    """
    return [v for opt, v in _ros_args(args) if opt == '--params-file']


def check_params_files(node_name: str, args=None) -> None:
    """Read every ``--params-file`` with :func:`adaptive_control.config.files.load_params` first.

    rcl's own parser reports a bad file with a message that names neither file nor
    parameter; this raises ``ValueError`` naming the file instead.
    """
    for path in params_files(args):
        try:
            with warnings.catch_warnings():  # a deprecated name: the node warns, once
                warnings.simplefilter('ignore', FutureWarning)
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


class ParamSources:
    """Where each parameter override of one node comes from, resolved as rcl and rclpy do.

    A params file (its node section or its ``/**`` section) or the command line (``-p``).

    rcl collects every ``--params-file`` and ``-p`` into one table of node sections, in the
    order of their first appearance (a plain ``-p name:=value`` is a ``/**`` entry, ``-p
    node:name:=value`` a node entry); within a section a later value replaces an earlier one,
    and of the sections that match the node the later one wins (measured with rclpy 7.1: a
    params file's node section beats an earlier ``-p``, whatever the order of the values).

    Parameters
    ----------
    node_name : str
        The node's name; ``fq_name`` its fully qualified name (default ``/node_name``).
    args : list of str, optional
        The command line (default ``sys.argv``).
    """

    def __init__(self, node_name: str, args=None, fq_name: str | None = None):
        import yaml

        self.node = node_name
        self._names = {node_name, (fq_name or '/' + node_name).lstrip('/')}
        #: section key -> list of (label, flat values) in argument order; keys in order of
        #: first appearance
        self._sections: dict[str, list[tuple[str, dict]]] = {}
        for opt, value in _ros_args(args):
            if opt == '--params-file':
                try:
                    with open(value) as f:
                        doc = yaml.safe_load(f)
                except (OSError, yaml.YAMLError):
                    continue  # reported by check_params_files / rcl
                if not isinstance(doc, dict):
                    continue
                for key, body in doc.items():
                    if isinstance(body, dict) and isinstance(body.get('ros__parameters'), dict):
                        flat: dict = {}
                        _flatten('', body['ros__parameters'], flat)
                        key = self._key(str(key))
                        label = (f'params file: {value}, section /**' if key == '/**'
                                 else f'params file: {value}')
                        self._sections.setdefault(key, []).append((label, flat))
            else:
                rule, sep, text = value.partition(':=')
                if not sep:
                    continue
                node, colon, name = rule.rpartition(':')
                try:
                    parsed = yaml.safe_load(text)
                except yaml.YAMLError:
                    parsed = text
                key = self._key(node) if colon else '/**'
                self._sections.setdefault(key, []).append((f'command line: -p {value}',
                                                           {name: parsed}))

    @staticmethod
    def _key(key: str) -> str:
        # as written: rcl keeps ``node`` and ``/node`` apart (two sections, each ranked by its
        # own first appearance; measured)
        return key

    def _matches(self, key: str) -> bool:
        if key == '/**':
            return True
        bare = key[:-len('/**')] if key.endswith('/**') else key
        return bare in self._names or key.endswith('/' + self.node)

    def sources(self, name: str) -> list[tuple[str, bool]]:
        """Return ``(label, shared)`` of every entry setting ``name`` for this node.

        Lowest precedence first (the last one is in force); ``shared``: a ``/**`` section.
        """
        out = []
        for key, entries in self._sections.items():
            if self._matches(key):
                out += [(label, key == '/**') for label, flat in entries if name in flat]
        return out

    def winner(self, name: str) -> str | None:
        """Where the value of ``name`` in force comes from (None: not overridden)."""
        found = self.sources(name)
        return found[-1][0] if found else None

    def shadowed(self) -> list[tuple[str, str, str]]:
        """Return ``(name, -p label, winner)`` of every plain ``-p`` a node section sets again.

        A plain ``-p`` is a ``/**`` entry: ROS ignores such a ``-p`` (``-p node:name:=value``
        is needed).
        """
        out = []
        for label, flat in self._sections.get('/**', []):
            if not label.startswith('command line'):
                continue
            for name in flat:
                found = self.sources(name)
                if found and not found[-1][1] and (name, label, found[-1][0]) not in out:
                    out.append((name, label, found[-1][0]))
        return out

    def only_shared(self, name: str) -> bool:
        """Return whether ``name`` is set only in ``/**`` sections of params files.

        Those are shared by every node: not necessarily a parameter of this one.
        """
        found = self.sources(name)
        return bool(found) and all(shared and label.startswith('params file')
                                   for label, shared in found)

    def summary(self) -> str:
        """Every source of an override, or ``defaults``."""
        labels: list[str] = []
        for key, entries in self._sections.items():
            if self._matches(key):
                for label, _ in entries:
                    if label not in labels:
                        labels.append(label)
        return '; '.join(labels) if labels else 'defaults'

    def where(self, exc: Exception) -> str:
        """Return where the parameter ``exc`` names was given.

        Its :meth:`winner`, else :meth:`summary`.
        """
        name = getattr(exc, 'parameter', None)
        if name is None:
            import re
            m = re.search(r"parameter '([^']+)'", str(exc))
            name = m.group(1) if m else None
        return (self.winner(name) if name else None) or self.summary()


class ParameterError(ValueError):
    """A bad parameter at start-up; ``parameter`` is its name."""

    def __init__(self, parameter: str, message: str):
        super().__init__(message)
        self.parameter = parameter


def startup_error(exc: Exception, node_name: str = '', args=None,
                  sources: ParamSources | None = None) -> ValueError:
    """Return a ValueError for a parameter error at start-up.

    It names the parameter and where it was given: the params file (or its ``/**`` section)
    or the command line (``-p``).
    """
    sources = sources or ParamSources(node_name, args)
    return ValueError(f'invalid parameter ({sources.where(exc)}): {exc}')


def _build(make):
    """Return ``make()``; if it raises, destroy the node it had begun to build first.

    A stop request during start-up interrupts a node's constructor (``KeyboardInterrupt``),
    and so can a bad parameter. The half-built node is not the caller's to close, and left
    to the garbage collector its handles go in any order, after the context is shut down (a
    recorder stopped that way died of a segmentation fault, once in about 50 such starts).
    """
    try:
        return make()
    except BaseException as exc:
        tb, seen = exc.__traceback__, set()
        while tb is not None:
            node = tb.tb_frame.f_locals.get('self')
            if isinstance(node, Node) and id(node) not in seen:
                seen.add(id(node))
                try:
                    node.destroy_node()
                except Exception:    # already destroyed, or its context is gone
                    pass
            tb = tb.tb_next
        raise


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
        if entry.requested():   # a SIGINT during the imports that some import swallowed
            raise KeyboardInterrupt
        for make in factories:
            nodes.append(_build(make))
        drivers = [n for n in nodes if callable(getattr(n, 'run', None))]
        if drivers:
            executor = make_executor()
            for n in nodes:
                if n is not drivers[-1]:
                    executor.add_node(n)
            _STARTING.clear()
            code = int(drivers[-1].run(executor) or 0)
        elif len(nodes) == 1:
            _STARTING.clear()
            spin(nodes[0])
        else:
            raise ValueError('several nodes in one process need one with a run() loop')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError as exc:
        if len(nodes) < len(factories) and (stop_requested() or not rclpy.ok()):
            # a stop request interrupted the start-up inside rcl (with rclpy's own handlers
            # the context is shut down: "rcl node's context is invalid"): a clean stop
            pass
        elif len(nodes) < len(factories):
            # rcl could not create the node (e.g. SROS2 enforced with an RMW built without
            # DDS Security, or a broken keystore): a clear error, not a traceback
            print(f'error: cannot create the node: {exc}', file=sys.stderr)
            code = 1
        # EventsExecutor.spin_once can raise while SIGINT/SIGTERM shuts the context down
        # ("Unable to convert call argument '0' to Python object"): that is a clean stop.
        elif rclpy.ok():
            raise
    except ParameterException as exc:
        print(f'error: {startup_error(exc, names[0] if names else "", argv)}', file=sys.stderr)
        code = 2
    except (ValueError, FileNotFoundError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        code = 2
    except Exception:
        # a stop request that interrupted the start-up inside an extension module's
        # initialisation comes out as that module's error (mujoco: "ImportError:
        # initialization failed"): a clean stop too; anything else is a bug to show
        if not (stop_requested() and len(nodes) < len(factories)):
            raise
    finally:
        _STARTING.clear()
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

def _type_name(t) -> str:
    return t.name.lower().replace('_array', ' array')


def _shown(value) -> str:
    if isinstance(value, (str, bool, int, float)):
        return repr(value)
    try:
        return repr(list(value))
    except TypeError:
        return repr(value)


def check_overrides(node: Node, schema, args=None) -> None:
    """Reject overrides (params files, ``-p``) that ``node`` does not declare, or of a wrong type.

    A wrong type: one that differs from the schema's
    (:class:`~adaptive_control.config.schema.Schema`).

    rclpy ignores an override for an undeclared parameter silently (a typo such as
    ``arteaga_tang.rho_1`` would leave the default in force) and reports a wrong type with a
    message that names no file. Here the :class:`ParameterError` names the parameter (and,
    for a typo, the closest known names); :func:`startup_error` adds where it was given.
    Names only in a ``/**`` section of a params file are exempt from the unknown check (that
    section is shared by every node: the recorder's parameters are not the controller's).
    """
    import difflib

    overrides = getattr(node, '_parameter_overrides', {}) or {}
    sources = ParamSources(node.get_name(), args, node.get_fully_qualified_name())
    for name, param in overrides.items():
        if name in ROS_BUILTIN_PARAMETERS or name.startswith(ROS_BUILTIN_PREFIXES):
            continue
        if name not in schema:
            if sources.only_shared(name) or DEPRECATED_NAMES.get(name) in schema:
                continue
            close = difflib.get_close_matches(name, schema.names, n=3, cutoff=0.75)
            hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ''
            if name.startswith(TEMPLATE_PREFIX):
                hint = ('; it is a key of the template config/arm.yaml, which is not a params '
                        'file: `adaptive-control params --robot NAME > FILE.yaml` expands it '
                        'into the complete parameters of a robot (its K_p, Lambda and '
                        'gamma0 from these bandwidths)')
            raise ParameterError(name, f'unknown parameter {name!r}: {node.get_name()} has no '
                                       f'such parameter{hint}')
        expected = schema.ros_type(name)
        got = getattr(param, 'type_', None)
        if got is not None and got != expected and got.name != 'NOT_SET':
            hint = ''
            if expected.name in ('DOUBLE', 'DOUBLE_ARRAY') and got.name in (
                    'INTEGER', 'INTEGER_ARRAY'):
                hint = ' (write 1.0, not 1)'
            raise ParameterError(name, f'parameter {name!r}: expected a '
                                       f'{_type_name(expected)}{hint}, got a {_type_name(got)} '
                                       f'{_shown(param.value)}')


def startup_values(node: Node, schema, defaults, validate: Callable[[dict], object]):
    """Return the parameter values ``node`` starts with, validated before any is declared.

    The overrides are checked against ``schema`` (:func:`check_overrides`), laid over
    ``defaults``, and the whole set is passed to ``validate`` (which raises ``ValueError``
    naming the parameter), so that the error names the offending parameter and where it was
    given (:func:`startup_error`), not the first one rclpy happens to declare.
    ``defaults`` may be a callable ``defaults(overrides) -> dict``: defaults that depend on
    the overrides (the robot's, :mod:`adaptive_control.config.robot`).

    Returns
    -------
    values : dict
        Flat plain values: the defaults with the overrides.
    config
        What ``validate(values)`` returned.
    defaults : dict
        The defaults used.
    """
    sources = ParamSources(node.get_name(), None, node.get_fully_qualified_name())
    for name, given, winner in sources.shadowed():
        node.get_logger().warn(
            f'{given} has no effect: {winner} sets {name!r} for {node.get_name()}, and ROS '
            "gives a node's own section priority over -p without a node name; write -p "
            f'{node.get_name()}:{name}:=...')
    try:
        check_overrides(node, schema)
        overrides = {k: plain(v) for k, v in declared_overrides(node).items()
                     if k in schema or DEPRECATED_NAMES.get(k) in schema}
        renamed = rename_deprecated(overrides)
        for old, new in renamed:
            node.get_logger().warn(deprecation_message(old, new, sources.winner(old) or ''))
        if callable(defaults):
            defaults = defaults(overrides)
        # ROS has no override under the new name: it is declared with the value as default
        defaults = {**defaults, **{new: overrides[new] for _, new in renamed}}
        values = dict(defaults)
        values.update(overrides)
        return values, validate(values), defaults
    except (ValueError, TypeError, KeyError) as exc:
        raise startup_error(exc, sources=sources) from None


def declare_parameters(node: Node, schema, defaults: dict) -> dict:
    """Declare every parameter of ``schema`` with its default and descriptor.

    The overrides apply; returns the values in force (plain Python).
    """
    for name in schema.names:
        node.declare_parameter(name, defaults[name], schema.descriptor(name))
    return {name: plain(node.get_parameter(name).value) for name in schema.names}


def plain(value):
    """Convert an rclpy parameter value to plain Python (arrays become lists)."""
    if isinstance(value, (str, bool, int, float)) or value is None:
        return value
    if hasattr(value, 'tolist'):
        return value.tolist()
    try:
        return list(value)
    except TypeError:
        return value
