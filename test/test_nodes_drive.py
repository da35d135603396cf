"""The controller drives an arm it did not simulate: time origin, references, joints, commands.

ROS-free checks of :class:`~adaptive_control.nodes.session.ControlSession` first, then the
real controller process driven in lock-step from this test: publish a JointState, wait for the
torque answering it, step an offline plant (:func:`adaptive_control.plants.make_plant`) with
that torque, repeat.
"""
from __future__ import annotations

import math
import signal

import numpy as np
import pytest

from adaptive_control.config.controller import ControllerConfig, controller_defaults
from adaptive_control.nodes.session import ControlSession, Hold, activation_reference
from adaptive_control.plants import make_plant
from adaptive_control.testing import harness
from adaptive_control.timebase import NS_PER_S

#: a ROS-time epoch (s): stamps of a real robot's joint_state_broadcaster
EPOCH_S = 1_700_000_000
#: a posture of the paper's arm away from the trajectory's start q_d(0) = 0 (rad)
Q_AWAY = (0.15, -0.1)


def _config(**over) -> ControllerConfig:
    p = controller_defaults({'robot': over.get('robot', 'reyes_kelly')})
    p.update(over)
    return ControllerConfig(p)


def _session(cfg: ControllerConfig) -> ControlSession:
    return ControlSession(cfg.law, cfg.trajectory, cfg.period_ns, cfg.joint_names, cfg.limits,
                          cfg.safety, reference=cfg.reference, start=cfg.trajectory_start,
                          applied_torque=cfg.applied_torque)


def _run_offline(cfg, n, epoch_ns=0, q0=None, effort='plant', saturate_at=None):
    """Drive a session with an offline plant; return (tau, theta_hat, q, refs) per sample.

    ``effort``: ``'plant'`` the torque the plant applied, ``'none'`` an empty effort field,
    ``'zero'`` zeros (wrong on purpose); ``saturate_at``: the plant's torque limits.
    """
    s = _session(cfg)
    plant = make_plant('builtin', cfg.model, q0)
    if saturate_at is not None:
        plant.set_effort_limits(saturate_at)
    applied = np.zeros(cfg.model.n)
    taus, thetas, qs, refs = [], [], [], []
    for k in range(n):
        eff = {'plant': applied.tolist(), 'none': [],
               'zero': [0.0] * cfg.model.n}[effort]
        sample = s.check(cfg.joint_names, plant.q.tolist(), plant.q_dot.tolist(), eff,
                         epoch_ns + k * cfg.period_ns)
        a = s.step(sample, k * cfg.period_ns)
        taus.append(a.tau)
        thetas.append(a.theta_hat)
        qs.append(plant.q.copy())
        refs.append(a.ref)
        applied = plant.step(np.array(a.tau), cfg.period_ns / NS_PER_S)
    return np.array(taus), np.array(thetas), np.array(qs), refs


# --- ROS-free ----------------------------------------------------------------------------------

def test_time_counts_from_activation_at_any_epoch():
    """Stamps at ROS-time epoch 1.7e9 s give the torques and theta_hat of stamps from 0."""
    cfg = _config()
    a = _run_offline(cfg, 300)
    b = _run_offline(_config(), 300, epoch_ns=EPOCH_S * NS_PER_S)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert abs(a[0]).max() > 0.1   # the arm moves: the reference was followed


def test_activation_stamp_and_posture():
    cfg = _config(reference='hold')
    s = _session(cfg)
    ns0 = EPOCH_S * NS_PER_S + 123
    for k, q in enumerate(([0.2, -0.3], [0.25, -0.35])):
        a = s.step(s.check(cfg.joint_names, q, [0.0, 0.0], [], ns0 + k * cfg.period_ns), k)
        assert a.t == k * 1e-3
        np.testing.assert_array_equal(a.ref.q_d, [0.2, -0.3])    # the posture at activation
        np.testing.assert_array_equal(a.ref.q_d_dot, [0.0, 0.0])
        np.testing.assert_array_equal(a.ref.q_d_ddot, [0.0, 0.0])
    assert s.activation_ns == ns0 and s.activations == 1
    s.activate()    # the next accepted state is the activation again
    a = s.step(s.check(cfg.joint_names, [0.5, 0.5], [0.0, 0.0], [], ns0 + 5 * cfg.period_ns), 9)
    assert a.t == 0.0 and a.dt == 0.0 and s.activations == 2
    np.testing.assert_array_equal(a.ref.q_d, [0.5, 0.5])


def test_builtin_trajectory_from_the_measured_posture():
    """``trajectory.start: measured``: q_d(t) = q_a + (q_d(t) of the configured one - q0)."""
    cfg = _config(**{'trajectory.start': 'measured', 'trajectory.q0_deg': [10.0, -20.0]})
    traj = cfg.trajectory
    q_a = np.array([0.3, -0.4])
    measured = activation_reference('builtin', 'measured', traj, q_a)
    np.testing.assert_array_equal(measured.evaluate(0.0).q_d, q_a)
    for t in (0.0, 0.37, 1.5, 7.0):
        r, m = traj.evaluate(t), measured.evaluate(t)
        np.testing.assert_allclose(m.q_d - q_a, r.q_d - np.array(traj.q0), atol=1e-12)
        np.testing.assert_array_equal(m.q_d_dot, r.q_d_dot)
        np.testing.assert_array_equal(m.q_d_ddot, r.q_d_ddot)
    assert activation_reference('builtin', 'reference', traj, q_a) is traj
    assert isinstance(activation_reference('hold', 'measured', traj, q_a), Hold)
    # through a session, at an epoch: the first reference is the measured posture
    s = _session(cfg)
    a = s.step(s.check(cfg.joint_names, q_a.tolist(), [0.0, 0.0], [], EPOCH_S * NS_PER_S), 0)
    np.testing.assert_array_equal(a.ref.q_d, q_a)
    # new trajectory parameters at run time keep starting from that posture
    p = controller_defaults({})
    p['trajectory.k1_deg'] = [5.0, 5.0]
    s.set_trajectory(ControllerConfig(p).trajectory)
    np.testing.assert_array_equal(s.trajectory.evaluate(0.0).q_d, q_a)


def test_hold_keeps_the_posture_at_activation_offline():
    taus, _, qs, refs = _run_offline(_config(reference='hold'), 1000, q0=Q_AWAY)
    assert np.degrees(abs(qs - np.array(Q_AWAY))).max() < 0.05
    assert all((r.q_d == np.array(Q_AWAY)).all() for r in refs)


def test_commanded_applied_torque_is_the_published_one_clipped():
    """applied_torque commanded (or no effort in the state) == the plant's applied torque.

    The plant saturates at tau_max, as the session's estimate clips: identical runs. A wrong
    effort in the state with applied_torque effort gives another run.
    """
    ref_run = _run_offline(_config(), 400)
    commanded = _run_offline(_config(applied_torque='commanded'), 400, effort='zero')
    no_effort = _run_offline(_config(), 400, effort='none')
    wrong = _run_offline(_config(), 400, effort='zero')
    for run in (commanded, no_effort):
        np.testing.assert_array_equal(run[0], ref_run[0])
        np.testing.assert_array_equal(run[1], ref_run[1])
    assert not np.array_equal(wrong[1], ref_run[1])


def test_commanded_applied_torque_is_clipped_at_tau_max():
    """Torque limits the law's demand exceeds: the estimate is clipped as the plant saturates."""
    tau_max = [20.0, 2.0]
    runs = [_run_offline(_config(tau_max=tau_max, clip_torque=False, applied_torque=mode),
                         400, effort=effort, saturate_at=tau_max)
            for mode, effort in (('effort', 'plant'), ('commanded', 'zero'))]
    assert (abs(runs[0][0]) > np.array(tau_max)).any()   # the demand is beyond the limits
    np.testing.assert_array_equal(runs[1][0], runs[0][0])
    np.testing.assert_array_equal(runs[1][1], runs[0][1])


def test_new_parameters_are_checked():
    for name, value, text in (('reference', 'follow', 'reference'),
                              ('trajectory.start', 'here', 'trajectory.start'),
                              ('applied_torque', 'measured', 'applied_torque'),
                              ('command_joints', ['joint1'], 'command_joints'),
                              ('command_joints', ['joint1', 'joint3'], 'command_joints')):
        with pytest.raises(ValueError, match=text):
            _config(**{name: value})
    assert _config(command_joints=['joint2', 'joint1']).command_joints == ['joint2', 'joint1']


# --- the real controller, driven in lock-step from the test ------------------------------------

class LockStep:
    """A test-side lock-step plant: JointState out, torque in, offline plant stepped."""

    def __init__(self, ros_node, launch, *params, name='controller'):
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from adaptive_control.nodes.common import QOS_STREAM
        self.node = ros_node
        self.JointState = JointState
        topic = f'/t{id(self) % 100000}'
        self.torques = harness.collect(ros_node, Float64MultiArray, f'{topic}/joint_torques')
        self.thetas = harness.collect(ros_node, Float64MultiArray,
                                      '/adaptive_controller/theta_hat')
        self.refs = harness.collect(ros_node, JointState, '/adaptive_controller/reference')
        self.pub = ros_node.create_publisher(JointState, f'{topic}/joint_states', QOS_STREAM)
        args = ['watchdog.mode:=lockstep', *params]
        cmd = ['controller', '--ros-args', '-r', f'joint_states:={topic}/joint_states',
               '-r', f'joint_torques:={topic}/joint_torques']
        for a in args:
            cmd += ['-p', a]
        self.proc = launch(*cmd, name=name)
        sub = next(s for s in ros_node.subscriptions
                   if s.topic_name == f'{topic}/joint_torques')
        assert harness.spin_until(ros_node, lambda: self.pub.get_subscription_count() > 0
                                  and sub.get_publisher_count() > 0, 60), self.proc.output()
        harness.spin_for(ros_node, 0.3)

    def answer(self, names, q, q_dot, effort, ns: int):
        """Publish one state; return the torque message answering it."""
        msg = self.JointState(name=list(names), position=[float(v) for v in q],
                              velocity=[float(v) for v in q_dot],
                              effort=[float(v) for v in effort])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), NS_PER_S)
        k = len(self.torques)
        self.pub.publish(msg)
        assert harness.spin_until(self.node, lambda: len(self.torques) > k, 20), \
            self.proc.output()
        return self.torques[k]

    def run(self, cfg, n, epoch_ns=0, q0=None, names=None, extra=None, effort='plant',
            before=None):
        """``n`` samples of the offline plant of ``cfg``; returns (tau, q) per sample.

        ``names``: the order of the joints in the messages; ``extra``: more joints (name,
        value), ignored by the controller; the torque is mapped back by its labels;
        ``before(k)`` is called before state ``k`` is published; ``effort`` as for
        :func:`_run_offline`.
        """
        plant = make_plant('builtin', cfg.model, q0)
        names = list(names or cfg.joint_names)
        extra = list(extra or ())
        order = [cfg.joint_names.index(j) for j in names]
        applied = np.zeros(cfg.model.n)
        taus, qs = [], []
        for k in range(n):
            if before is not None:
                before(k)
            q, q_dot = plant.q[order], plant.q_dot[order]
            eff = {'plant': applied[order], 'none': [],
                   'zero': np.zeros(len(order))}[effort]
            all_names = names + [e for e, _ in extra]
            msg = self.answer(all_names, [*q, *(v for _, v in extra)],
                              [*q_dot, *(0.0 for _ in extra)],
                              [*eff, *(0.0 for _ in extra)] if len(eff) else [],
                              epoch_ns + k * cfg.period_ns)
            assert len(msg.layout.dim) == 1, msg.layout   # an answer, no watchdog torque
            tau = self.to_model_order(cfg, msg)
            taus.append(tau)
            qs.append(plant.q.copy())
            applied = plant.step(tau, cfg.period_ns / NS_PER_S)
        assert harness.spin_until(self.node, lambda: len(self.thetas) >= n, 20)
        return np.array(taus), np.array(qs)

    @staticmethod
    def command_labels(msg) -> list[str]:
        """Return the joints of a torque message, from its labels (``tau_<joint>``)."""
        from adaptive_control.nodes.common import labels_of
        return [x[len('tau_'):] for x in labels_of(msg.layout)]

    def to_model_order(self, cfg, msg) -> np.ndarray:
        joints = self.command_labels(msg)
        data = dict(zip(joints, msg.data))
        return np.array([data[j] for j in cfg.joint_names])

    def stop(self):
        assert self.proc.stop(signal.SIGINT) == 0, self.proc.output()
        out = self.proc.output()
        assert 'Traceback' not in out, out
        return out


@pytest.mark.ros
def test_epoch_does_not_change_the_run(launch, ros_node):
    """Lock-step through the real node: plant stamps from 1.7e9 s == stamps from 0."""
    cfg = _config()
    runs = []
    for epoch in (0, EPOCH_S * NS_PER_S):
        ls = LockStep(ros_node, launch)
        tau, _ = ls.run(cfg, 300, epoch_ns=epoch)
        runs.append((tau, np.array([list(m.data) for m in ls.thetas[-300:]])))
        ls.stop()
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    # and they are the offline session's numbers
    offline = _run_offline(cfg, 300)
    np.testing.assert_array_equal(runs[0][0], offline[0])


@pytest.mark.ros
def test_hold_keeps_the_measured_posture(launch, ros_node):
    """``reference: hold`` on the paper's arm started away from q_d(0): |q - q_a| < 0.05 deg."""
    cfg = _config(reference='hold')
    ls = LockStep(ros_node, launch, 'reference:=hold')
    _, qs = ls.run(cfg, 1000, epoch_ns=EPOCH_S * NS_PER_S, q0=Q_AWAY)
    assert np.degrees(abs(qs - np.array(Q_AWAY))).max() < 0.05
    assert harness.spin_until(ros_node, lambda: len(ls.refs) >= 1000, 10)
    for r in (ls.refs[0], ls.refs[-1]):   # ~/reference publishes the held posture
        assert list(r.position) == list(Q_AWAY)
        assert list(r.velocity) == [0.0, 0.0] and list(r.effort) == [0.0, 0.0]
    ls.stop()


@pytest.mark.ros
def test_ros2_control_joint_states_and_commands(launch, ros_node):
    """Extra joints ignored and counted, any order, torques in ``command_joints`` order."""
    from diagnostic_msgs.msg import DiagnosticArray
    diags = harness.collect(ros_node, DiagnosticArray, '/diagnostics', qos=100)
    cfg = _config()
    ls = LockStep(ros_node, launch, 'command_joints:=[joint2, joint1]',
                  'diagnostics_period:=0.2')
    tau, _ = ls.run(cfg, 200, names=['joint2', 'joint1'],
                    extra=[('gripper_finger', math.nan), ('other_arm_j1', 0.7)])
    assert LockStep.command_labels(ls.torques[0]) == ['joint2', 'joint1']
    t0 = ls.torques[5]
    np.testing.assert_array_equal(list(t0.data), [tau[5][1], tau[5][0]])
    # the same run as the plain one
    np.testing.assert_array_equal(tau, _run_offline(cfg, 200)[0])

    def latest_input():
        for arr in reversed(diags):
            for st in arr.status:
                if st.name == 'adaptive_controller: input':
                    return st
        return None
    assert harness.spin_until(ros_node, lambda: latest_input() is not None and dict(
        (kv.key, kv.value) for kv in latest_input().values).get('with_extra_joints') == '200',
        10), latest_input()
    st = latest_input()
    values = {kv.key: kv.value for kv in st.values}
    assert values['accepted'] == '200' and values['rejected_names'] == '0'
    assert "['gripper_finger', 'other_arm_j1']" in st.message
    ls.stop()


@pytest.mark.ros
def test_commanded_torque_instead_of_the_states_effort(launch, ros_node):
    """applied_torque commanded, the states' efforts wrong (zero): the run with right efforts."""
    cfg = _config()
    ls = LockStep(ros_node, launch, 'applied_torque:=commanded')
    tau, _ = ls.run(cfg, 300, effort='zero')
    ls.stop()
    np.testing.assert_array_equal(tau, _run_offline(cfg, 300)[0])


@pytest.mark.ros
def test_trajectory_reference_holds_until_a_goal(launch, ros_node):
    """``reference: trajectory``: the posture at activation, then a ~/joint_trajectory goal."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    cfg = _config()
    ls = LockStep(ros_node, launch, 'reference:=trajectory')
    goal_pub = ros_node.create_publisher(JointTrajectory, '/adaptive_controller/joint_trajectory',
                                         10)
    assert harness.spin_until(ros_node, lambda: goal_pub.get_subscription_count() > 0, 20)
    target = [0.3, 0.2]

    def before(k):
        if k == 200:    # after 0.2 s of holding: a goal, reached at 0.2 + 0.5 s
            goal_pub.publish(JointTrajectory(joint_names=['joint2', 'joint1'], points=[
                JointTrajectoryPoint(positions=target[::-1],
                                     time_from_start=Duration(sec=0, nanosec=500_000_000))]))
            harness.spin_for(ros_node, 0.5)   # the controller takes it before the next state
    _, qs = ls.run(cfg, 1200, epoch_ns=EPOCH_S * NS_PER_S, q0=Q_AWAY, before=before)
    assert harness.spin_until(ros_node, lambda: len(ls.refs) >= 1200, 10)
    refs = np.array([list(r.position) for r in ls.refs[-1200:]])
    assert (refs[:200] == np.array(Q_AWAY)).all()         # held until the goal came
    assert not (refs[200:700] == np.array(Q_AWAY)).all(axis=1).any()   # moving
    np.testing.assert_allclose(refs[750:], np.tile(target, (450, 1)), atol=1e-12)
    assert np.degrees(abs(qs[-1] - target)).max() < 0.5
    out = ls.stop()
    assert 'refused' not in out, out


# --- lifecycle ---------------------------------------------------------------------------------

def _lifecycle_state(node) -> str:
    from lifecycle_msgs.srv import GetState
    res = harness.call_service(node, GetState, '/adaptive_controller/get_state',
                               GetState.Request())
    return res.current_state.label


def _transition(node, transition_id: int) -> bool:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    res = harness.call_service(node, ChangeState, '/adaptive_controller/change_state',
                               ChangeState.Request(transition=Transition(id=transition_id)))
    return res.success


@pytest.mark.ros
def test_autostart_is_active(launch, ros_node):
    """Today's command line: the controller is active at once and answers (lifecycle default)."""
    ls = LockStep(ros_node, launch)
    assert _lifecycle_state(ros_node) == 'active'
    ls.run(_config(), 5)
    ls.stop()


@pytest.mark.ros
def test_lifecycle_configure_activate_deactivate(launch, ros_node):
    """With autostart false: no torque until configured and activated; deactivate: a safe torque.

    Each activation starts from the posture of its first state (``reference: hold``), with the
    time counted from there.
    """
    from lifecycle_msgs.msg import Transition

    from adaptive_control.nodes.controller import SAFE_TORQUE_MARK
    cfg = _config(reference='hold')
    ls = LockStep(ros_node, launch, 'autostart:=false', 'reference:=hold',
                  'safe_torque:=[0.5, -0.25]')
    assert _lifecycle_state(ros_node) == 'unconfigured'
    ns0 = EPOCH_S * NS_PER_S
    ls.pub.publish(ls.JointState(name=list(cfg.joint_names), position=[0.1, 0.1],
                                 velocity=[0.0, 0.0]))
    harness.spin_for(ros_node, 0.5)
    assert ls.torques == []                  # not active: not answered
    assert _transition(ros_node, Transition.TRANSITION_CONFIGURE)
    assert _lifecycle_state(ros_node) == 'inactive'
    assert _transition(ros_node, Transition.TRANSITION_ACTIVATE)
    assert _lifecycle_state(ros_node) == 'active'
    for k in range(3):
        ls.answer(cfg.joint_names, [0.2, -0.3], [0.0, 0.0], [], ns0 + k * cfg.period_ns)
    assert harness.spin_until(ros_node, lambda: len(ls.refs) >= 3, 10)
    assert list(ls.refs[0].position) == [0.2, -0.3]
    assert _transition(ros_node, Transition.TRANSITION_DEACTIVATE)
    assert harness.spin_until(ros_node, lambda: len(ls.torques) >= 4, 10)
    safe = ls.torques[3]
    assert list(safe.data) == [0.5, -0.25] and safe.layout.dim[1].label == SAFE_TORQUE_MARK
    ls.pub.publish(ls.JointState(name=list(cfg.joint_names), position=[0.2, -0.3],
                                 velocity=[0.0, 0.0]))
    harness.spin_for(ros_node, 0.5)
    assert len(ls.torques) == 4             # inactive: no answer
    assert _transition(ros_node, Transition.TRANSITION_ACTIVATE)
    # a new activation, later stamps: held at its own first posture, time from there
    ls.answer(cfg.joint_names, [0.4, 0.1], [0.0, 0.0], [], ns0 + 10 * NS_PER_S)
    ls.answer(cfg.joint_names, [0.41, 0.1], [0.0, 0.0], [], ns0 + 10 * NS_PER_S + 10**6)
    assert harness.spin_until(ros_node, lambda: len(ls.refs) >= 5, 10)
    assert list(ls.refs[3].position) == [0.4, 0.1] and list(ls.refs[4].position) == [0.4, 0.1]
    assert len(ls.torques) == 6
    ls.stop()
