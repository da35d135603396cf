"""JointState validation: the ROS-free checks, then bad states sent to the real controller."""
from __future__ import annotations

import math
import signal

import numpy as np
import pytest

from adaptive_control.testing import harness
from adaptive_control.nodes.validation import (REJECT_KINDS, InputLimits, InvalidSample,
                                               JointStateValidator)

J = ('joint1', 'joint2')


def _v(**limits):
    return JointStateValidator(J, InputLimits(**limits))


def test_accepts_and_maps_joints_by_name():
    v = _v()
    s = v.check(['joint2', 'joint1'], [2.0, 1.0], [20.0, 10.0], [0.2, 0.1], 5)
    np.testing.assert_array_equal(s.q, [1.0, 2.0])
    np.testing.assert_array_equal(s.q_dot, [10.0, 20.0])
    np.testing.assert_array_equal(s.effort, [0.1, 0.2])
    s = v.check(list(J), [1.0, 2.0], [0.0, 0.0], [], 6)  # effort may be absent
    assert s.effort is None and v.accepted == 2 and v.rejected == 0


def test_extra_joints_are_ignored_and_counted():
    """A JointState naming joints we do not control (a joint_state_broadcaster's) is accepted.

    Their values are not checked (a NaN there is no rejection), the samples are counted and
    the names kept; a joint of ours missing is still rejected.
    """
    v = _v(position=10.0)
    names = ['gripper', 'joint2', 'other_arm_j1', 'joint1']
    s = v.check(names, [math.nan, 2.0, 1e9, 1.0], [0.0, 20.0, 0.0, 10.0], [], 5)
    np.testing.assert_array_equal(s.q, [1.0, 2.0])
    np.testing.assert_array_equal(s.q_dot, [10.0, 20.0])
    v.check(list(J), [1.0, 2.0], [0.0, 0.0], [], 6)
    v.check(names, [0.0, 2.0, 0.0, 1.0], [0.0] * 4, [0.0] * 4, 7)
    assert v.accepted == 3 and v.rejected == 0
    assert v.with_extra_joints == 2 and v.extra_joints == ['gripper', 'other_arm_j1']
    with pytest.raises(InvalidSample, match='missing') as err:
        v.check(['gripper', 'joint2'], [0.0, 0.0], [0.0, 0.0], [], 8)
    assert err.value.kind == 'names'


@pytest.mark.parametrize('kind,names,pos,vel,eff,text', [
    ('names', [], [], [], [], 'no joint names'),
    ('names', ['joint1'], [0.0], [0.0], [], 'missing'),
    ('names', ['joint1', 'joint1'], [0.0, 0.0], [0.0, 0.0], [], 'duplicated'),
    ('length', list(J), [0.0], [0.0, 0.0], [], '1 positions'),
    ('length', list(J), [0.0, 0.0], [0.0, 0.0], [0.0], '1 efforts'),
    ('non_finite', list(J), [math.nan, 0.0], [0.0, 0.0], [], 'position'),
    ('non_finite', list(J), [0.0, 0.0], [0.0, math.inf], [], 'velocity'),
    ('non_finite', list(J), [0.0, 0.0], [0.0, 0.0], [-math.inf, 0.0], 'effort'),
    ('limits', list(J), [0.0, 11.0], [0.0, 0.0], [], 'input_limits.position'),
    ('limits', list(J), [0.0, 0.0], [-101.0, 0.0], [], 'input_limits.velocity'),
])
def test_rejects_with_kind_and_reason(kind, names, pos, vel, eff, text):
    v = _v(position=10.0, velocity=100.0)
    with pytest.raises(InvalidSample) as err:
        v.check(names, pos, vel, eff, 1)
    assert err.value.kind == kind and text in str(err.value)
    assert v.counts[kind] == 1 and v.rejected == 1 and v.last_ns is None


def test_stamps_must_increase():
    v = _v()
    v.check(list(J), [0.0, 0.0], [0.0, 0.0], [], 10)
    for ns, kind in ((10, 'duplicate'), (9, 'stamp_order')):
        with pytest.raises(InvalidSample) as err:
            v.check(list(J), [0.0, 0.0], [0.0, 0.0], [], ns)
        assert err.value.kind == kind
    v.check(list(J), [0.0, 0.0], [0.0, 0.0], [], 11)
    assert v.counts == dict.fromkeys(REJECT_KINDS, 0) | {'duplicate': 1, 'stamp_order': 1}


def test_limits_validated():
    with pytest.raises(ValueError, match='input_limits.position'):
        InputLimits(position=0.0)
    with pytest.raises(ValueError, match='input_limits.velocity'):
        InputLimits.from_params({'input_limits.velocity': math.nan})


@pytest.mark.ros
def test_controller_rejects_bad_states_and_counts_them(launch, ros_node):
    """Bad JointStates to the real controller: no torque for them, counted per kind."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    torques = harness.collect(ros_node, Float64MultiArray, '/joint_torques')
    diags = harness.collect(ros_node, DiagnosticArray, '/diagnostics', qos=100)
    pub = ros_node.create_publisher(JointState, '/joint_states', harness.observe_qos())
    ctrl = launch('controller', '--ros-args', '-p', 'diagnostics_period:=0.2',
                  name='controller')
    torque_sub = next(s for s in ros_node.subscriptions if s.topic_name == '/joint_torques')
    assert harness.spin_until(ros_node, lambda: pub.get_subscription_count() > 0 and
                              torque_sub.get_publisher_count() > 0, 30), ctrl.output()
    harness.spin_for(ros_node, 0.3)

    def state(_k, names=J, pos=(0.0, 0.0), vel=(0.0, 0.0), eff=(0.0, 0.0)):
        return JointState(name=list(names), position=list(pos), velocity=list(vel),
                          effort=list(eff))

    def send(msg, k):
        msg.header.stamp = Time(sec=0, nanosec=k * 1_000_000)
        pub.publish(msg)
        harness.spin_for(ros_node, 0.1)  # one at a time (a burst is answered newest-only)

    good = 0
    send(state(0), 0)
    good += 1
    bad = [
        (state(1, names=('joint1',), pos=(0.0,), vel=(0.0,), eff=(0.0,)), 1),   # names
        (state(1, pos=(0.0,)), 1),                                             # length
        (state(1, pos=(math.nan, 0.0)), 1),                                    # non_finite
        (state(1, vel=(1e6, 0.0)), 1),                                         # limits
        (state(0), 0),                                                         # duplicate
    ]
    for msg, k in bad:
        send(msg, k)
    send(state(2, names=('joint2', 'joint1')), 2)   # reordered: fine
    good += 1
    send(state(1), 1)                                          # older than 2: stamp_order
    assert harness.spin_until(ros_node, lambda: len(torques) >= good + 1, 10)
    harness.spin_for(ros_node, 0.5)
    # one torque per good state, plus the repeated answer to the duplicate of stamp 0
    assert len(torques) == good + 1, [list(t.data) for t in torques]
    assert all(all(math.isfinite(x) for x in t.data) for t in torques)

    def latest_input():
        for arr in reversed(diags):
            for st in arr.status:
                if st.name == 'adaptive_controller: input':
                    return {kv.key: int(kv.value) for kv in st.values}
        return None
    assert harness.spin_until(ros_node, lambda: (latest_input() or {}).get(
        'rejected_stamp_order') == 1, 5), latest_input()
    counts = latest_input()
    assert counts == {'rejected_names': 1, 'rejected_length': 1, 'rejected_non_finite': 1,
                      'rejected_limits': 1, 'rejected_duplicate': 1,
                      'rejected_stamp_order': 1, 'accepted': 2, 'with_extra_joints': 0}, counts
    assert ctrl.stop(signal.SIGINT) == 0
    out = ctrl.output()
    assert 'rejected joint state' in out and 'Traceback' not in out


@pytest.mark.ros
@pytest.mark.parametrize('skip_stale', [True, False])
def test_burst_of_states_newest_first_or_all(launch, ros_node, skip_stale):
    """A burst of queued states: with skip_stale only the newest are answered.

    None lost: answered + skipped = sent; without skip_stale every one is answered in order.
    """
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import labels_of

    internals = harness.collect(ros_node, Float64MultiArray, '/adaptive_controller/internals')
    pub = ros_node.create_publisher(JointState, '/joint_states', harness.observe_qos())
    ctrl = launch('controller', '--ros-args', '-p', f'skip_stale:={str(skip_stale).lower()}',
                  name='controller')
    sub = next(s for s in ros_node.subscriptions if s.topic_name.endswith('internals'))
    assert harness.spin_until(ros_node, lambda: pub.get_subscription_count() > 0 and
                              sub.get_publisher_count() > 0, 30), ctrl.output()
    harness.spin_for(ros_node, 0.3)
    n = 200
    for k in range(n):
        msg = JointState(name=list(J), position=[0.0, 0.0], velocity=[0.0, 0.0],
                         effort=[0.0, 0.0])
        msg.header.stamp = Time(sec=0, nanosec=k * 1_000_000)
        pub.publish(msg)
    harness.spin_until(ros_node, lambda: internals and round(
        internals[-1].data[labels_of(internals[-1].layout).index('stamp')] * 1e3) == n - 1, 20)
    harness.spin_for(ros_node, 0.3)
    i = labels_of(internals[0].layout).index('stamp')
    stamps = [round(m.data[i] * 1e3) for m in internals]
    assert stamps[-1] == n - 1 and stamps == sorted(stamps)
    assert ctrl.stop(signal.SIGINT) == 0
    out = ctrl.output()
    if skip_stale:
        skipped = int(out.split('states skipped (stale) ')[1].split(';')[0])
        assert len(stamps) + skipped == n, out
    else:
        assert stamps == list(range(n))
        assert 'states skipped (stale) 0;' in out
