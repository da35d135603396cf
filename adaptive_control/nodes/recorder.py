"""The ``recorder`` node: record topics, serialized, into a rosbag2 MCAP bag directory.

A thin node over :class:`adaptive_control.bag.writer.BagWriter` (format, chunking and crash
safety are described there). Per topic of the ``topics`` list, as soon as it has a publisher
(the graph is polled every ``poll_period`` s, default 0.1, so topics that appear later are
picked up; what was published before the subscription matched is not in the bag), the
node subscribes with ``raw=True`` -- no deserialization -- and writes each message with its
receive time (``time.time_ns()`` in the callback) as log and publish time. The subscription
asks for what every publisher offers (reliable if all publishers are reliable, transient-local
if all are), KEEP_LAST ``queue_depth`` (default 10000, 2 s of a 5 kHz topic: a recorder
starved of CPU for a while catches up instead of dropping); the publishers' offered QoS and
type hash go into the bag.

The robot. ``/robot_description`` (in the default ``topics``) is the URDF text the plant
publishes once, latched (reliable, TRANSIENT_LOCAL, depth 1). The subscription asks for
TRANSIENT_LOCAL whenever its publishers offer it (above), so the recorder gets that message
even when it starts after the plant; it is recorded like any other message, and
``metadata.yaml`` ``custom_data`` names the robot: ``robot_name`` (the URDF's ``<robot
name>``), ``robot_description_sha256`` and ``robot_description_bytes``
(:mod:`adaptive_control.bag.robot`); a later, different text is logged and marked
``robot_description_changed: true``.

Lost messages are counted two ways, logged at the end and stored in ``metadata.yaml``
``custom_data``:

- ``stamp_gaps``: missing samples in each ``sensor_msgs/JointState`` stream (the plant stamps
  sample ``k`` with ``k * period``, so a jump of ``n`` periods means ``n - 1`` lost states);
  the first stamp is reported too (> 0: the subscription matched after the stream began);
- ``message_lost``: the middleware's message-lost events of each subscription (Fast DDS
  reports the samples a reliable writer no longer had when the recorder asked for them),
  only with ``count_lost_events: true``. Off by default: with these event callbacks
  registered, rclpy 7.1's EventsExecutor hangs under overload (at 20 000 msg/s into one
  subscription the recorder stopped receiving and ignored SIGINT in 3 of 3 runs, blocked in
  ``EventHandler.take_data``; 0 of 3 without them, which also recorded 50 % more of the
  overload). ``metadata.yaml`` then says ``dropped_message_lost_events: not counted``.

Receive-side sequence numbers are not available: rclpy 7.1's EventsExecutor fails on
callbacks that take a MessageInfo (SystemError), so the message info is not requested. The
same executor sometimes misses a "message ready" event; a periodic sweep takes what is left
in the queues (see :meth:`RecorderNode._sweep`).

Parameters: ``output`` (bag directory, required; refused if it exists unless ``overwrite``),
``topics`` (string list), ``overwrite`` (bool), ``chunk_duration`` (s, <= 1),
``compression`` (none | lz4 | zstd), ``queue_depth``, ``poll_period``, ``count_lost_events``.

At the end (the bag closed, or closing it failed) the node logs what it recorded and writes
its run summary, ``<ROS_LOG_DIR>/summaries/<node>.<pid>.json`` (:func:`.common.write_summary`;
the keys are in docs/architecture.md, *Run summaries*): messages per topic, the drops, the
bag's files and bytes, and ``end`` (``stopped`` or ``write_error``). Tests and benchmarks read
that file, not the log text.

SIGINT/SIGTERM as for the other nodes (``run_node_with_loop(graceful=True)``): during
start-up they interrupt it (the bag, once created, is closed); once the loop runs they only
stop it, so the bag is closed while the context is still valid: the close takes what the
subscriptions hold and what still arrives, until none came for ``CLOSE_QUIET_SECONDS``
(0.1 s; at most ``CLOSE_SWEEP_SECONDS``, 1 s, while publishers go on). With rclpy's own
handlers (before) the context was shut down from rclpy's signal thread while the node could
still be using it; the recorder once died of a segmentation fault there (about 1 in 50 starts
at load 7) and once hung after a SIGINT at the end of its start-up (cause not found).

Exit codes: 0 after SIGINT/SIGTERM with the bag closed; 2 bad parameters or the bag cannot be
created (the message names the path); 1 the bag could not be written (e.g. disk full: the file
is cut at its last complete chunk and ``metadata.yaml`` describes what it holds).
"""
from __future__ import annotations

import sys
import time

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..bag import qos as qos_mod
from ..bag import robot as robot_mod
from ..bag.definitions import type_hash
from ..bag.drops import StampGaps
from ..bag.reader import message_class
from ..bag.writer import BagError, BagWriteError, BagWriter
from .common import ok, run_node_with_loop, write_summary

NODE_NAME = 'recorder'
DEFAULT_TOPICS = ['/joint_states', '/joint_torques', '/adaptive_controller/theta_hat',
                  '/adaptive_controller/reference', '/adaptive_controller/internals',
                  '/diagnostics', '/parameter_events', '/clock', robot_mod.TOPIC]
JOINT_STATE = 'sensor_msgs/msg/JointState'
EXIT_WRITE_FAILED = 1
#: ``end`` of the run summary: stopped by SIGINT/SIGTERM, or by a failure to write the bag
END_STOPPED = 'stopped'
END_WRITE_ERROR = 'write_error'
#: at shutdown, take queued messages for at most this long (s)
CLOSE_SWEEP_SECONDS = 1.0
#: ... and until none came for this long (s): the messages still in flight when the stop came
CLOSE_QUIET_SECONDS = 0.1


def request_qos(offers: list, depth: int) -> QoSProfile:
    """Return the subscription QoS that connects to every offer.

    As rosbag2's ``adapt_request_to_offers``.
    """
    reliable = bool(offers) and all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    transient = bool(offers) and all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                     for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=int(depth),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


class _Topic:
    """Book-keeping of one recorded topic."""

    def __init__(self, name: str, type_name: str):
        self.name = name
        self.type_name = type_name
        self.received = 0
        self.swept = 0
        self.lost_events = 0
        self.callback = None
        self.gaps = StampGaps() if type_name == JOINT_STATE else None
        self.subscription = None


class RecorderNode(Node):
    """See the module docstring."""

    def __init__(self):
        super().__init__(NODE_NAME)
        self._summary_name = self.get_name()   # the summary is written when the node may be gone
        p = self._declare()
        if not p['output']:
            raise ValueError("parameter 'output' is required: the bag directory to create "
                             '(--ros-args -p output:=DIR)')
        if not p['topics']:
            raise ValueError("parameter 'topics': no topic to record")
        if p['queue_depth'] < 1:
            raise ValueError(f"parameter 'queue_depth': must be >= 1, got {p['queue_depth']}")
        if not p['poll_period'] > 0.0:
            raise ValueError(f"parameter 'poll_period': must be > 0, got {p['poll_period']}")
        self.wanted = [self.resolve_topic_name(t) for t in p['topics']]
        self.queue_depth = int(p['queue_depth'])
        self.count_lost_events = bool(p['count_lost_events'])
        self.gap_topics = {self.resolve_topic_name(t) for t in p['gap_topics']}
        self.robot_topic = self.resolve_topic_name(robot_mod.TOPIC)
        self.robot_text: str | None = None
        self.robot_changed = False
        try:
            self.bag = BagWriter(p['output'], overwrite=p['overwrite'],
                                 chunk_duration=p['chunk_duration'],
                                 compression=p['compression'])
        except BagError as exc:
            raise ValueError(str(exc)) from None
        self.topics: dict[str, _Topic] = {}
        self._reported: set[str] = set()
        self.exit_code = 0
        self.failed = False
        self._closed = False
        self._t_start = time.monotonic()
        self.poll_timer = self.flush_timer = None
        try:
            self.poll_timer = self.create_timer(float(p['poll_period']), self._poll)
            self.flush_timer = self.create_timer(self.bag.chunk_duration / 4.0,
                                                 self._flush_tick)
            self.get_logger().info(f'recording to {self.bag.bag_dir}: ' + ', '.join(self.wanted))
            self._poll()
        except BaseException:
            # SIGINT at the end of start-up (KeyboardInterrupt): the node never reaches its
            # loop nor the caller's close(), so the bag is closed here (a valid bag, 0 exit)
            self.close()
            raise

    def _declare(self) -> dict:
        string_array = ParameterDescriptor(type=ParameterType.PARAMETER_STRING_ARRAY,
                                           description='topics to record', read_only=True)
        specs = {
            'output': ('', 'bag directory to create (required)'),
            'overwrite': (False, 'replace an existing bag directory'),
            'chunk_duration': (0.5, 'close a chunk after this many seconds (<= 1): the most a '
                               'crash can lose'),
            'compression': ('none', 'chunk compression: none | lz4 | zstd'),
            'queue_depth': (10000, 'KEEP_LAST depth of every subscription'),
            'poll_period': (0.1, 'look for new topics this often (s)'),
            'count_lost_events': (False, "count the middleware's message-lost events (rclpy "
                                  "7.1's EventsExecutor can hang with them under overload)"),
        }
        out = {}
        self.declare_parameter('topics', list(DEFAULT_TOPICS), string_array)
        out['topics'] = [str(t) for t in self.get_parameter('topics').value]
        self.declare_parameter('gap_topics', ['/joint_states'], ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
            description='JointState streams published at every sample, whose stamp gaps count '
                        'as drops (other streams, e.g. a controller that skips stale states on '
                        'purpose, still report their gaps per topic)'))
        out['gap_topics'] = [str(t) for t in self.get_parameter('gap_topics').value]
        for name, (default, text) in specs.items():
            self.declare_parameter(name, default,
                                   ParameterDescriptor(description=text, read_only=True))
            out[name] = self.get_parameter(name).value
        return out

    # --- discovery --------------------------------------------------------------------------
    def _report_once(self, key: str, text: str) -> None:
        if key not in self._reported:
            self._reported.add(key)
            self.get_logger().warn(text)

    def _poll(self) -> None:
        if self.failed:
            return
        available = dict(self.get_topic_names_and_types())
        for name in self.wanted:
            if name in self.topics or name not in available:
                continue
            types = available[name]
            if len(types) > 1:
                self._report_once(f'types:{name}', f'topic {name} has several types {types}: '
                                  f'recording {types[0]}')
            self._subscribe(name, types[0])

    def _subscribe(self, name: str, type_name: str) -> None:
        try:
            msg_type = message_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            self._report_once(f'type:{name}', f'topic {name}: type {type_name} is not installed '
                              f'here ({exc}); not recording it')
            return
        infos = self.get_publishers_info_by_topic(name)
        if not infos:
            return   # only subscribers so far: wait for a publisher (its QoS is needed)
        offers = [i.qos_profile for i in infos]
        local_hash = type_hash(type_name)
        remote = infos[0].topic_type_hash
        remote_hash = str(remote) if getattr(remote, 'version', 0) else ''
        if remote_hash and local_hash and remote_hash != local_hash:
            self._report_once(f'hash:{name}', f'topic {name}: the publisher type hash '
                              f'{remote_hash} differs from the installed {type_name} '
                              f'({local_hash}); the stored definition may not match')
        try:
            self.bag.add_topic(name, type_name, [qos_mod.from_rclpy(q) for q in offers],
                               remote_hash or local_hash)
        except BagWriteError as exc:
            self._on_write_error(exc)
            return
        topic = _Topic(name, type_name)
        events = (SubscriptionEventCallbacks(message_lost=self._lost_callback(topic))
                  if self.count_lost_events else None)
        topic.callback = self._message_callback(topic)
        topic.subscription = self.create_subscription(
            msg_type, name, topic.callback, request_qos(offers, self.queue_depth),
            raw=True, event_callbacks=events)
        self.topics[name] = topic
        self.get_logger().info(f'subscribed to {name} [{type_name}]')

    def _message_callback(self, topic: _Topic):
        write = self.bag.write
        name = topic.name
        gaps = topic.gaps
        clock = time.time_ns
        robot = name == self.robot_topic and topic.type_name == robot_mod.TYPE

        def on_message(data: bytes) -> None:
            if self.failed:
                return
            topic.received += 1
            try:
                write(name, data, clock())
            except BagError as exc:
                self._on_write_error(exc)
                return
            if gaps is not None:
                gaps.add_message(data)
            if robot:
                self._on_robot_description(data)
        return on_message

    def _on_robot_description(self, data: bytes) -> None:
        """Keep the first URDF text (for ``custom_data``); note a different later one."""
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import String
        try:
            text = deserialize_message(data, String).data
        except Exception as exc:   # recorded as it came; only the metadata misses it
            self._report_once('robot:decode', f'{self.robot_topic}: cannot decode ({exc})')
            return
        if self.robot_text is None:
            self.robot_text = text
            info = robot_mod.custom_data(text)
            self.get_logger().info(f'robot {info[robot_mod.NAME_KEY] or "(unnamed)"}: '
                                   f'{self.robot_topic} sha256 {info[robot_mod.SHA_KEY]}')
        elif text != self.robot_text and not self.robot_changed:
            self.robot_changed = True
            self.get_logger().warn(f'{self.robot_topic}: a different URDF text arrived; '
                                   'metadata.yaml names the first one')

    def _lost_callback(self, topic: _Topic):
        def on_lost(info) -> None:
            topic.lost_events += int(getattr(info, 'total_count_change', 0) or 0)
        return on_lost

    def _sweep(self) -> int:
        """Take what waits in the subscriptions' queues without an executor event.

        rclpy 7.1's EventsExecutor sometimes misses a "message ready" event when several
        messages arrive together; those messages then sit in the reader's queue until the
        next one arrives -- for the last messages of a run, forever (measured: 1-2 messages
        per lock-step run still queued 1.5 s after the last one arrived; before this sweep a
        run lost its last ~200 JointStates that way). So every flush tick, and before the bag
        is closed, each subscription is emptied with ``take_message`` directly.
        """
        n = 0
        for topic in self.topics.values():
            sub = topic.subscription
            # bounded: messages that keep arriving must not hold the node here (a sweep at
            # shutdown while publishers go on would never end otherwise)
            for _ in range(self.queue_depth):
                if sub is None or self.failed:
                    break
                try:
                    with sub.handle:
                        taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:   # the subscription is being destroyed (shutdown)
                    break
                if taken is None:
                    break
                topic.swept += 1
                n += 1
                topic.callback(taken[0])
        return n

    def _flush_tick(self) -> None:
        if self.failed:
            return
        self._sweep()
        try:
            self.bag.maybe_flush()
        except BagError as exc:
            self._on_write_error(exc)

    def _on_write_error(self, exc: Exception) -> None:
        if self.failed:
            return
        self.failed = True
        self.exit_code = EXIT_WRITE_FAILED
        self.get_logger().error(f'recording stopped: {exc}')
        for topic in self.topics.values():
            if topic.subscription is not None:
                self.destroy_subscription(topic.subscription)
                topic.subscription = None

    # --- results ----------------------------------------------------------------------------
    def drop_report(self) -> dict:
        """Per topic: received, written, stamp gaps, message-lost events."""
        written = self.bag.counts()
        out = {}
        for name, t in self.topics.items():
            entry = {'received': t.received, 'written': written.get(name, 0),
                     'message_lost': t.lost_events, 'swept': t.swept}
            if t.gaps is not None:
                entry['stamp_gaps'] = t.gaps.as_dict()
            out[name] = entry
        return out

    def custom_data(self) -> dict:
        report = self.drop_report()
        missing = sum(e.get('stamp_gaps', {}).get('missing', 0) for name, e in report.items()
                      if name in self.gap_topics)
        lost = (str(sum(e['message_lost'] for e in report.values()))
                if self.count_lost_events else 'not counted')
        data = {'recorder': 'adaptive_control', 'dropped_stamp_gaps': str(missing),
                'dropped_message_lost_events': lost,
                'swept_messages': str(sum(e['swept'] for e in report.values())),
                'recorded_for_s': f'{time.monotonic() - self._t_start:.3f}'}
        for name, e in report.items():
            if 'stamp_gaps' in e:
                g = e['stamp_gaps']
                data[f'stamp_gaps{name}'] = (f"first_ns={g['first_ns']} "
                                             f"missing={g['missing']} gaps={g['gaps']} "
                                             f"repeated={g['repeated']} "
                                             f"backwards={g['backwards']} "
                                             f"period_ns={g['period_ns']}")
        if self.robot_text is not None:
            data.update(robot_mod.custom_data(self.robot_text))
            if self.robot_changed:
                data['robot_description_changed'] = 'true'
        if self.failed and self.bag.failure is not None:
            data['write_error'] = str(self.bag.failure)
        return data

    def summary_values(self, meta, custom: dict, close_error: str | None = None) -> dict:
        """Return the run summary's values (docs/architecture.md, *Run summaries*).

        ``meta`` is the bag's metadata as closed, ``custom`` its ``custom_data``;
        ``close_error`` the message of a failure to close the bag.
        """
        counted = self.count_lost_events
        topics = {}
        for name, e in self.drop_report().items():
            entry = {'type': self.topics[name].type_name, 'received': e['received'],
                     'written': e['written'], 'swept': e['swept'],
                     'message_lost': e['message_lost'] if counted else None}
            if 'stamp_gaps' in e:
                entry['stamp_gaps'] = e['stamp_gaps']
            topics[name] = entry
        files = {}
        for f in sorted(self.bag.bag_dir.iterdir()) if self.bag.bag_dir.is_dir() else ():
            if f.is_file():
                files[f.name] = f.stat().st_size
        error = close_error or (str(self.bag.failure) if self.bag.failure is not None else None)
        robot = robot_mod.custom_data(self.robot_text) if self.robot_text is not None else {}
        return {
            'end': END_WRITE_ERROR if error is not None else END_STOPPED,
            'bag': str(self.bag.bag_dir), 'messages': meta.message_count,
            'duration_s': meta.duration_ns * 1e-9, 'bytes': sum(files.values()),
            'mcap_bytes': self.bag.committed_bytes, 'files': files,
            'recorded_for_s': float(custom['recorded_for_s']),
            'dropped_stamp_gaps': int(custom['dropped_stamp_gaps']),
            'dropped_message_lost_events': (int(custom['dropped_message_lost_events'])
                                            if counted else None),
            'swept_messages': int(custom['swept_messages']),
            'topics': topics,
            'robot_name': robot.get(robot_mod.NAME_KEY),
            'robot_description_sha256': robot.get(robot_mod.SHA_KEY),
            'robot_description_changed': self.robot_changed,
            'write_error': error,
        }

    def _log(self, level: str, text: str) -> None:
        """Log through the node while ROS is up, else to stderr (no rosout after shutdown)."""
        if self.context.ok():
            getattr(self.get_logger(), level)(text)
        else:
            print(f'[{level.upper()}] [{NODE_NAME}]: {text}', file=sys.stderr, flush=True)

    def close(self) -> int:
        """Close the bag (idempotent); returns the exit code."""
        if self._closed:
            return self.exit_code
        self._closed = True
        for timer in (self.poll_timer, self.flush_timer):
            if timer is not None:
                timer.cancel()
        # what the subscriptions hold, and what is still on its way: until none came for
        # CLOSE_QUIET_SECONDS (a loaded machine delivers late), at most CLOSE_SWEEP_SECONDS
        now = time.monotonic()
        deadline, quiet_until = now + CLOSE_SWEEP_SECONDS, now + CLOSE_QUIET_SECONDS
        while not self.failed and now < deadline:
            if self._sweep():
                quiet_until = time.monotonic() + CLOSE_QUIET_SECONDS
            elif now >= quiet_until:
                break
            else:
                time.sleep(0.002)
            now = time.monotonic()
        custom = self.custom_data()
        try:
            meta = self.bag.close(custom)
        except BagError as exc:
            self._log('error', str(exc))
            self.exit_code = EXIT_WRITE_FAILED
            write_summary(self._summary_name,
                          self.summary_values(self.bag.metadata(custom), custom, str(exc)))
            return self.exit_code
        write_summary(self._summary_name, self.summary_values(meta, custom))
        lines = [f'bag {self.bag.bag_dir} closed: {meta.message_count} messages, '
                 f'{meta.duration_ns * 1e-9:.3f} s, {self.bag.committed_bytes} bytes; '
                 f"lost: {custom['dropped_stamp_gaps']} by stamp gaps, "
                 f"{custom['dropped_message_lost_events']} by message-lost events"]
        for name, e in self.drop_report().items():
            gaps = e.get('stamp_gaps')
            extra = (f", stamp gaps missing {gaps['missing']}, first stamp "
                     f"{gaps['first_ns'] * 1e-9:.6f} s" if gaps and gaps['count'] else '')
            lost = e['message_lost'] if self.count_lost_events else 'not counted'
            lines.append(f"  {name}: received {e['received']}, written {e['written']}, "
                         f"message-lost {lost}{extra}, taken by the sweep {e['swept']}")
        self._log('info', '\n'.join(lines))
        return self.exit_code

    def run(self, executor) -> int:
        """Spin until SIGINT/SIGTERM or a write failure, then close the bag; the exit code."""
        executor.add_node(self)
        try:
            while ok() and not self.failed:
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            executor.remove_node(self)
        return self.close()


def main(args=None) -> int:
    """Entry point of the ``recorder`` executable."""
    return run_node_with_loop(RecorderNode, args, node_name=NODE_NAME, graceful=True)


if __name__ == '__main__':
    sys.exit(main())
