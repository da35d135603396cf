"""The ``replay`` executable (``adaptive-control replay``): play a bag back, or re-run a law on it.

Play (like ``ros2 bag play``)::

    replay BAG [--rate R] [--loop] [--start-offset S] [--topics T ...] [--clock [HZ]]
               [--delay S] [--ros-args ...]

republishes the bag's messages, serialized as recorded, on their topics with the recorded
timing: message ``i`` goes out at ``wall_0 + (t_i - t_start) / R`` where ``t_i`` is its receive
time in the bag and ``t_start`` the first message time plus ``--start-offset``. Each topic is
published with the QoS its recorded publishers offered (reliability, durability; KEEP_LAST
>= 100). ``--clock [HZ]`` (default 40 Hz) publishes ``/clock`` with the bag time
``min(t_start + (wall - wall_0) * R, t_last)``, so nodes with ``use_sim_time`` follow the bag;
a recorded ``/clock`` is then not replayed. ``--delay`` waits before the first message (discovery).

Re-run (offline, no ROS graph)::

    replay BAG --rerun-law NAME [--params FILE] [--json FILE] [--tolerance TOL]

feeds the recorded ``/joint_states`` into law NAME (:mod:`adaptive_control.bag.rerun`) and
reports how far its torques are from the recorded ``/joint_torques``, per joint. The law is
built for the bag's robot, rebuilt from its recorded ``/robot_description`` (any number of
joints; without one, the paper's two-link arm).

Exit codes: 0 done (or SIGINT); 3 the bag is truncated or corrupt: everything readable was
played, and each problem is printed as ``error: FILE: offset N: reason``; 2 bad usage / not a
bag; 1 nothing playable, or ``--tolerance`` exceeded. Topics whose type is not installed are
reported (``warning: ...``) and skipped.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from ..bag.reader import BagReader, message_class
from ..bag.writer import BagError
from ..bag import qos as qos_mod
from ..bag.rerun import rerun_law

EXIT_DAMAGED = 3
MIN_DEPTH = 100


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='replay', description='Republish a rosbag2 MCAP bag with its recorded timing, or '
        're-run an adaptive law on its joint states. ROS arguments go after --ros-args.')
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed factor (> 0)')
    parser.add_argument('--loop', action='store_true', help='play again and again')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='start S seconds into the bag')
    parser.add_argument('--topics', nargs='+', metavar='T', help='play only these topics')
    parser.add_argument('--clock', nargs='?', type=float, const=40.0, default=None, metavar='HZ',
                        help='publish /clock with the bag time at HZ (default 40)')
    parser.add_argument('--delay', type=float, default=1.0, metavar='S',
                        help='wait S seconds before the first message (discovery; default 1)')
    parser.add_argument('--rerun-law', metavar='NAME',
                        help='re-run law NAME on the recorded joint states (no playback)')
    parser.add_argument('--params', metavar='FILE', help='params file for --rerun-law')
    parser.add_argument('--state-topic', default='/joint_states')
    parser.add_argument('--torque-topic', default='/joint_torques')
    parser.add_argument('--json', metavar='FILE', help='--rerun-law: write the result as JSON')
    parser.add_argument('--tolerance', type=float, metavar='TOL',
                        help='--rerun-law: exit 1 if a torque differs by more than TOL N m')
    return parser


def _split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return argv, []


def _report_problems(problems) -> int:
    damaged = [p for p in problems if p.kind in ('truncated', 'corrupt')]
    for p in problems:
        if p not in damaged:
            print(f'warning: {p}', file=sys.stderr)
    for p in damaged:
        print(f'error: {p}', file=sys.stderr)
    return EXIT_DAMAGED if damaged else 0


# --- re-run ------------------------------------------------------------------------------------

def rerun(args) -> int:
    result = rerun_law(args.bag, args.rerun_law, args.params, state_topic=args.state_topic,
                       torque_topic=args.torque_topic)
    print(result.text())
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(result.as_dict(), f, indent=2)
    code = _report_problems(result.problems)
    if code:
        return code
    if args.tolerance is not None and not (result.compared and
                                           float(result.max_abs.max()) <= args.tolerance):
        print(f'error: torques differ by up to {float(result.max_abs.max()):.3e} N m '
              f'(tolerance {args.tolerance:g})', file=sys.stderr)
        return 1
    return 0


# --- playback ----------------------------------------------------------------------------------

class Player:
    """Publishers for the playable topics of a bag and the timed loop that feeds them."""

    def __init__(self, node, summary, messages, args):
        from rosgraph_msgs.msg import Clock

        self.node = node
        self.args = args
        self.messages = messages
        self.publishers = {}
        for name in sorted({m.topic for m in messages}):
            info = summary.topics[name]
            offer = qos_mod.adapt_offer(info.offered_qos_profiles) or qos_mod.profile()
            self.publishers[name] = node.create_publisher(
                message_class(info.type), name, qos_mod.to_rclpy(offer, MIN_DEPTH))
        self.clock_pub = None
        if args.clock is not None:
            self.clock_pub = node.create_publisher(Clock, '/clock', 10)
            self._clock_msg = Clock()
        self.published = 0
        self.clock_ticks = 0

    def _publish_clock(self, bag_ns: int) -> None:
        self._clock_msg.clock.sec = bag_ns // 1_000_000_000
        self._clock_msg.clock.nanosec = bag_ns % 1_000_000_000
        self.clock_pub.publish(self._clock_msg)
        self.clock_ticks += 1

    def play_once(self, bag_start: int, ok) -> bool:
        """One pass; False if interrupted."""
        rate = self.args.rate
        todo = [m for m in self.messages if m.log_time >= bag_start]
        bag_end = todo[-1].log_time if todo else bag_start
        period = 1.0 / self.args.clock if self.clock_pub is not None else None
        wall0 = time.monotonic()
        next_clock = wall0
        i = 0
        while ok():
            now = time.monotonic()
            if period is not None and now >= next_clock:
                self._publish_clock(min(bag_start + int((now - wall0) * rate * 1e9), bag_end))
                next_clock += period
                if next_clock < now:
                    next_clock = now + period
            if i >= len(todo):
                return True
            target = wall0 + (todo[i].log_time - bag_start) * 1e-9 / rate
            if now >= target:
                m = todo[i]
                self.publishers[m.topic].publish(m.data)
                self.published += 1
                i += 1
                continue
            deadline = min(target, next_clock) if period is not None else target
            wait = deadline - time.monotonic()
            if wait > 0:
                time.sleep(min(wait, 0.1))
        return False

    def finish(self, timeout: float = 2.0) -> None:
        """Give reliable subscribers time to acknowledge the last messages."""
        from rclpy.duration import Duration
        for pub in self.publishers.values():
            try:
                pub.wait_for_all_acked(Duration(seconds=timeout))
            except Exception:   # best effort: a publisher without readers, a shut-down context
                pass


def play(args, ros_args: list[str]) -> int:
    if not args.rate > 0.0:
        print(f'error: --rate must be > 0, got {args.rate}', file=sys.stderr)
        return 2
    if args.clock is not None and not args.clock > 0.0:
        print(f'error: --clock HZ must be > 0, got {args.clock}', file=sys.stderr)
        return 2
    reader = BagReader(args.bag)
    summary = reader.scan()
    problems = list(summary.problems)
    wanted = set(args.topics) if args.topics else set(summary.topics)
    for t in sorted(wanted - set(summary.topics)):
        print(f'warning: topic {t} is not in the bag', file=sys.stderr)
    if args.clock is not None and '/clock' in wanted:
        wanted.discard('/clock')
        print('warning: --clock: the recorded /clock is not replayed', file=sys.stderr)
    playable = set()
    for name in sorted(wanted & set(summary.topics)):
        type_name = summary.topics[name].type
        try:
            message_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            print(f'warning: topic {name}: type {type_name or "?"} is not installed here '
                  f'({exc}); not played', file=sys.stderr)
            continue
        playable.add(name)
    messages = sorted(reader.messages(playable), key=lambda m: m.log_time)
    if not messages and args.clock is None:
        code = _report_problems(problems)
        print(f'error: {args.bag}: nothing to play', file=sys.stderr)
        return code or 1
    first = messages[0].log_time if messages else summary.start_ns
    bag_start = first + int(round(args.start_offset * 1e9))
    span = (messages[-1].log_time - bag_start) * 1e-9 if messages else 0.0

    import rclpy
    from rclpy.executors import ExternalShutdownException
    try:
        rclpy.init(args=['replay'] + ros_args)
    except Exception as exc:   # rcl rejects the ROS arguments
        print(f'error: cannot initialise ROS with these arguments: {exc}', file=sys.stderr)
        return 2
    node = rclpy.create_node('replay')
    player = None
    interrupted = False
    try:
        player = Player(node, summary, messages, args)
        print(f'playing {len(messages)} messages on {len(player.publishers)} topics '
              f'({span:.3f} s of bag time) at rate {args.rate:g}'
              + (f', /clock at {args.clock:g} Hz' if args.clock else ''), flush=True)
        deadline = time.monotonic() + max(0.0, args.delay)
        while rclpy.ok() and time.monotonic() < deadline:
            time.sleep(0.01)
        t0 = time.monotonic()
        while rclpy.ok():
            if not player.play_once(bag_start, rclpy.ok):
                interrupted = True
                break
            if not args.loop:
                break
        if rclpy.ok():
            player.finish()
        print(f'played {player.published} messages in {time.monotonic() - t0:.3f} s'
              + (f', {player.clock_ticks} /clock ticks' if args.clock else '')
              + (' (interrupted)' if interrupted or not rclpy.ok() else ''), flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return _report_problems(problems + [p for p in reader.problems if p not in problems])


def main(argv=None) -> int:
    """Entry point of ``replay`` and ``adaptive-control replay``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = _split_ros_args(argv)
    args = build_parser().parse_args(own)
    try:
        if args.rerun_law:
            return rerun(args)
        return play(args, ros_args)
    except BagError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
