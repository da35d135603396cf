"""The controller's prebuilt messages and the decimation of ~/internals and ~/theta_hat.

Unit checks of :mod:`adaptive_control.nodes.messages` (layouts built once, contents as the
node published them before, a wrong length refused with the message unchanged), and a real
lock-step run (sim_plant and controller processes) with ``publish.internals_every`` and
``publish.theta_hat_every``: those streams carry every N-th sample (by stamp, and theta_hat
equal to the offline simulator's at those samples) while torques and references still answer
every state.
"""
from __future__ import annotations

import signal
from array import array

import numpy as np
import pytest

from adaptive_control.testing import harness


# --- unit -------------------------------------------------------------------------------------

def _as_sent(out, msg_type):
    """Return what a reader gets from ``out`` (bytes or a message): the bytes, the message."""
    from rclpy.serialization import deserialize_message, serialize_message
    raw = out if isinstance(out, bytes) else serialize_message(out)
    return raw, deserialize_message(raw, msg_type)


def test_float64s_from_lists_and_arrays():
    from adaptive_control.nodes.messages import float64s

    for values in ([1.0, 2.5], (1, 2), np.array([1.0, 2.5]), np.array([1, 2], dtype=np.int32),
                   np.arange(6.0)[::2]):
        out = float64s(values)
        assert isinstance(out, array) and out.typecode == 'd'
        assert list(out) == [float(v) for v in values]


def test_labelled_array_bytes_equal_the_message_built_as_before():
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray
    from adaptive_control.nodes.common import labelled_array, labels_of
    from adaptive_control.nodes.messages import LabelledArray, _same_message

    labels = [f'theta_{i + 1}' for i in range(57)]
    out = LabelledArray(labels)
    assert out.raw            # rmw_fastrtps' CDR: the fast path is taken
    rng = np.random.default_rng(1)
    for values in (rng.normal(size=57), rng.normal(size=57).tolist(), [0.0] * 57,
                   [np.inf, -np.inf, np.nan] + [1e308] * 54):
        raw, got = _as_sent(out.fill(values), Float64MultiArray)
        # byte for byte but for the padding the serialiser leaves as it finds it
        assert _same_message(raw, serialize_message(labelled_array(labels, values)),
                             Float64MultiArray)
        assert labels_of(got.layout) == labels
        np.testing.assert_array_equal(np.asarray(got.data), np.asarray(values, dtype=float))
    with pytest.raises(ValueError, match=r"56 values for the 57 labels \['theta_1' .. "
                                         r"'theta_57'\]"):
        out.fill([1.0] * 56)
    small = LabelledArray(['a', 'b', 'c'])
    with pytest.raises(ValueError, match=r"2 values for the 3 labels \['a', 'b', 'c'\]"):
        small.fill([1.0, 2.0])
    marked = LabelledArray(['x'], mark='watchdog_safe_torque')
    _, got = _as_sent(marked.fill([3.0]), Float64MultiArray)
    assert [d.label for d in got.layout.dim] == ['x', 'watchdog_safe_torque']
    assert list(got.data) == [3.0]


def test_fast_path_taken_whatever_the_padding_bytes():
    """The serialiser leaves alignment padding as it finds it: the check reads the message back.

    Two serialisations of one message may differ in the padding after a label; the builder
    must still take the fast path (every label set here), and a changed number is no match.
    """
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray
    from adaptive_control.nodes.common import labelled_array
    from adaptive_control.nodes.messages import InternalsMessage, LabelledArray, _same_message

    for n in range(1, 120):
        assert LabelledArray([f'x_{i}' for i in range(n)]).raw, n
    assert InternalsMessage([f's_{i + 1}' for i in range(7)] + ['rho'] * 60, 7).raw
    ref = serialize_message(labelled_array(['abcd', 'f'], [1.0, 2.0]))
    end = ref.index(b'abcd,f') + 7            # the label 'abcd,f' and its NUL, 1 byte of padding
    padded = ref[:end] + bytes([ref[end] ^ 0xff]) + ref[end + 1:]
    assert padded != ref and _same_message(padded, ref, Float64MultiArray)
    changed = ref[:-1] + bytes([ref[-1] ^ 1])      # the last byte of the last number
    assert not _same_message(changed, ref, Float64MultiArray)
    assert not _same_message(ref + b'\0' * 4, ref, Float64MultiArray)


def test_labelled_array_message_path_when_bytes_unverified():
    """Without the fast path (:attr:`raw` False) the message itself is refilled."""
    from adaptive_control.nodes.messages import LabelledArray

    out = LabelledArray(['a', 'b'])
    out.raw = False
    msg = out.fill(np.array([1.0, 2.0]))
    assert msg is out.msg and isinstance(msg.data, array) and list(msg.data) == [1.0, 2.0]
    with pytest.raises(ValueError):
        out.fill([1.0])
    assert list(out.msg.data) == [1.0, 2.0]      # unchanged by the refused fill


def test_internals_message_labels_and_values_as_before():
    from std_msgs.msg import Float64MultiArray
    from adaptive_control.nodes.common import labels_of
    from adaptive_control.nodes.messages import InternalsMessage

    im = InternalsMessage(('s_1', 's_2', 'rho'), 2)
    assert im.raw
    raw, msg = _as_sent(im.fill_sample([0.5, -0.5, 2.0], 1.25, 0.001, 3e-5, [10.0, -20.0],
                                       False), Float64MultiArray)
    assert labels_of(msg.layout) == ['s_1', 's_2', 'rho', 'stamp', 'dt', 'compute_time',
                                     'tau_cmd_1', 'tau_cmd_2', 'fault']
    assert list(msg.data) == [0.5, -0.5, 2.0, 1.25, 0.001, 3e-5, 10.0, -20.0, 0.0]
    _, msg = _as_sent(im.fill_sample([0, 0, 0], 0.0, 0.0, 0.0, [0.0, 0.0], True),
                      Float64MultiArray)
    assert msg.data[-1] == 1.0
    with pytest.raises(ValueError, match='2 signals and 2 demands'):
        im.fill_sample([1.0, 2.0], 1.0, 0.001, 0.0, [1.0, 2.0], False)


def test_reference_message_bytes_equal_the_message_built_as_before():
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from adaptive_control.nodes.messages import ReferenceMessage, _same_message

    names = [f'panda_joint{i + 1}' for i in range(7)]
    ref = ReferenceMessage(names)
    assert ref.raw
    buf = np.random.default_rng(2).normal(size=21)
    for sec, nanosec in ((0, 0), (3, 7), (2**31 - 1, 999_999_999)):
        stamp = Time(sec=sec, nanosec=nanosec)
        raw, got = _as_sent(ref.fill(stamp, buf[:7], buf[7:14], buf[14:]), JointState)
        before = JointState(name=names)       # as the node built it before
        before.header.stamp = stamp
        before.position = buf[:7].tolist()
        before.velocity = buf[7:14].tolist()
        before.effort = buf[14:].tolist()
        assert _same_message(raw, serialize_message(before), JointState)
        assert list(got.name) == names and (got.header.stamp.sec, got.header.stamp.nanosec) \
            == (sec, nanosec)
        assert list(got.effort) == buf[14:].tolist()
    with pytest.raises(ValueError, match=r"3, 2, 2 values for the 2 joints \['j1', 'j2'\]"):
        ReferenceMessage(('j1', 'j2')).fill(Time(sec=4), [1.0, 2.0, 3.0], [1.0, 2.0],
                                            [1.0, 2.0])
    ref.set_joint_names(['a', 'b'])
    assert ref.raw
    _, got = _as_sent(ref.fill(Time(sec=1), [1.0, 2.0], [3.0, 4.0], [5.0, 6.0]), JointState)
    assert list(got.name) == ['a', 'b'] and list(got.velocity) == [3.0, 4.0]
    ref.raw = False                           # the message path
    msg = ref.fill(Time(sec=5), [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    assert msg is ref.msg and msg.header.stamp.sec == 5 and list(msg.position) == [1.0, 2.0]


def test_reference_message_same_from_any_sequence_of_numbers():
    """float64 vectors (bytes as they are), strided, float32, lists: the same message."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from adaptive_control.nodes.messages import ReferenceMessage, _same_message

    names = ['a', 'bb', 'ccc']
    ref = ReferenceMessage(names)
    assert ref.raw
    buf = np.array([0.5, -1.25, 3.0, 1e-300, -0.0, 7.75, 2.5, np.pi, -4.0])
    before = JointState(name=names)
    before.header.stamp = Time(sec=12, nanosec=345)
    before.position, before.velocity, before.effort = (buf[:3].tolist(), buf[3:6].tolist(),
                                                       buf[6:].tolist())
    want = serialize_message(before)
    strided = np.repeat(buf, 2)[::2]
    for q_d, q_d_dot, q_d_ddot in ((buf[:3], buf[3:6], buf[6:]),
                                   (strided[:3], strided[3:6], strided[6:]),
                                   (buf[:3].tolist(), buf[3:6].tolist(), buf[6:].tolist()),
                                   (buf[:3], buf[3:6].tolist(), tuple(buf[6:]))):
        raw = ref.fill(Time(sec=12, nanosec=345), q_d, q_d_dot, q_d_ddot)
        assert _same_message(raw, want, JointState)
    small = np.float32([1.5, 2.5, -3.5])
    raw = ref.fill(Time(sec=1), small, small, small)
    from rclpy.serialization import deserialize_message
    assert list(deserialize_message(raw, JointState).velocity) == [1.5, 2.5, -3.5]
    for wrong in (buf[:2], buf[:4], buf[:6].reshape(2, 3)):
        with pytest.raises(ValueError, match='values for the 3 joints'):
            ref.fill(Time(sec=1), buf[:3], wrong, buf[:3])


def test_decimator_first_then_every_nth():
    from adaptive_control.nodes.messages import Decimator

    assert [Decimator(1).due() for _ in range(3)] == [True] * 3
    d = Decimator(3)
    assert [d.due() for _ in range(7)] == [True, False, False, True, False, False, True]
    d.set_every(2)          # the next due call at most 2 calls later
    assert [d.due() for _ in range(4)] == [False, True, False, True]
    for bad in (0, -1):
        with pytest.raises(ValueError, match='positive integer'):
            d.set_every(bad)
    assert d.every == 2


def test_decimation_parameters_checked_by_name():
    from adaptive_control.config.controller import ControllerConfig, controller_defaults

    p = controller_defaults()
    assert p['publish.internals_every'] == 1 and p['publish.theta_hat_every'] == 1
    cfg = ControllerConfig({**p, 'publish.internals_every': 10})
    assert (cfg.internals_every, cfg.theta_hat_every) == (10, 1)
    with pytest.raises(ValueError, match=r"'publish.theta_hat_every'.*\[1, 1000000\].*got 0"):
        ControllerConfig({**p, 'publish.theta_hat_every': 0})
    with pytest.raises(ValueError, match="'publish.internals_every': expected an integer"):
        ControllerConfig({**p, 'publish.internals_every': 2.5})


# --- a real node ------------------------------------------------------------------------------

RATE = 1000.0
DURATION = 0.1          # 101 samples


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.ros
@pytest.mark.slow
def test_lockstep_decimated_internals_and_theta_hat(launch, ros_node):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.config.files import merged_params
    from adaptive_control.nodes.common import labels_of
    from adaptive_control.simulate import simulate
    from adaptive_control.timebase import period_ns

    every_i, every_t = 3, 4
    data = {
        'torques': harness.collect(ros_node, Float64MultiArray, '/joint_torques'),
        'theta_hat': harness.collect(ros_node, Float64MultiArray,
                                     '/adaptive_controller/theta_hat'),
        'reference': harness.collect(ros_node, JointState, '/adaptive_controller/reference'),
        'internals': harness.collect(ros_node, Float64MultiArray,
                                     '/adaptive_controller/internals'),
        # the plant waits for two readers of its states: the controller and this node
        'states': harness.collect(ros_node, JointState, '/joint_states'),
    }
    ctrl = launch('controller', '--ros-args', '-p', 'law:=arteaga_tang',
                  '-p', f'publish.internals_every:={every_i}',
                  '-p', f'publish.theta_hat_every:={every_t}', name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p',
                   f'duration:={DURATION}', '-p', 'min_subscribers:=2', name='sim_plant')
    subs = [s for s in ros_node.subscriptions if s.topic_name != '/parameter_events']
    assert harness.spin_until(ros_node, lambda: all(s.get_publisher_count() > 0 for s in subs),
                              20.0, period=0.05), (ctrl.output(), plant.output())
    n = int(round(DURATION * RATE)) + 1
    n_i, n_t = len(range(0, n, every_i)), len(range(0, n, every_t))
    ok = harness.spin_until(ros_node, lambda: plant.returncode is not None and (
        len(data['torques']), len(data['reference']), len(data['internals']),
        len(data['theta_hat'])) >= (n, n, n_i, n_t), 90.0)
    assert ok, ({k: len(v) for k, v in data.items()}, plant.output()[-3000:],
                ctrl.output()[-3000:])
    assert plant.wait(5) == 0, plant.output()
    harness.spin_for(ros_node, 0.3)     # nothing more is to come
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()

    T = period_ns(RATE)
    # torques and references answer every state
    assert len(data['torques']) == n
    assert [_stamp_ns(m) for m in data['reference']] == [k * T for k in range(n)]
    # internals: samples 0, 3, 6, ... by their stamp entry, labels unchanged
    labels = labels_of(data['internals'][0].layout)
    i_stamp = labels.index('stamp')
    assert len(data['internals']) == n_i
    assert [m.data[i_stamp] for m in data['internals']] == \
        pytest.approx([k * T * 1e-9 for k in range(0, n, every_i)], abs=1e-12)
    # theta_hat: samples 0, 4, 8, ... equal the offline simulator's estimate there
    p_ctrl = merged_params(None, 'adaptive_controller')
    p_plant = merged_params(None, 'sim_plant')
    run = simulate('arteaga_tang', p_ctrl, DURATION, RATE, saturate=bool(p_plant['saturate']),
                   plant_params=p_plant)
    assert len(data['theta_hat']) == n_t
    theta_hat = np.array([m.data for m in data['theta_hat']])
    np.testing.assert_allclose(theta_hat, run.theta_hat[::every_t], rtol=0, atol=1e-9)
    assert np.ptp(theta_hat, axis=0).max() > 1e-6     # the estimate moved
    tau = np.array([m.data for m in data['torques']])
    np.testing.assert_allclose(tau, run.tau, rtol=0, atol=1e-9)


@pytest.mark.ros
def test_decimation_changed_at_run_time(ros_domain, ros_log_dir):
    """``publish.*_every`` set on a running node: applied from the next sample, 0 refused."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import labels_of
    from adaptive_control.nodes.controller import AdaptiveControllerNode

    rclpy.init(args=['--ros-args', '-p', 'publish.internals_every:=1'], domain_id=ros_domain,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = AdaptiveControllerNode()
        reader = rclpy.create_node('decimation_reader')
        published = []
        reader.create_subscription(Float64MultiArray, '/adaptive_controller/internals',
                                   published.append, QoSProfile(depth=100))
        assert harness.spin_until(reader, lambda: node.internals_pub.get_subscription_count(),
                                  10.0)

        def received(n):
            harness.spin_until(reader, lambda: len(published) >= n, 10.0)
            harness.spin_for(reader, 0.2)        # nothing more is to come
            return len(published)

        def state(k):
            msg = JointState(name=list(node.joint_names))
            msg.header.stamp.nanosec = k * 1_000_000
            msg.position = [0.0] * len(node.joint_names)
            msg.velocity = [0.0] * len(node.joint_names)
            return msg

        for k in range(3):
            node._on_state(state(k))
        assert received(3) == 3
        res = node.set_parameters([Parameter('publish.internals_every', value=4)])
        assert res[0].successful, res[0].reason
        for k in range(3, 12):
            node._on_state(state(k))
        assert received(6) == 3 + 3             # samples 3, 7, 11
        i_stamp = labels_of(published[0].layout).index('stamp')
        assert [m.data[i_stamp] for m in published] == \
            pytest.approx([0.0, 0.001, 0.002, 0.003, 0.007, 0.011], abs=1e-12)
        res = node.set_parameters([Parameter('publish.theta_hat_every', value=0)])
        assert not res[0].successful and 'publish.theta_hat_every' in res[0].reason
        assert node._theta_due.every == 1
        assert node.session.state != 'FAULT'
        reader.destroy_node()
        node.destroy_node()
    finally:
        rclpy.shutdown()
