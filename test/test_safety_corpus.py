"""A corpus of malformed inputs driven through the real nodes.

- ``STATES``: malformed ``sensor_msgs/JointState`` to the real controller, one at a time:
  each must get no torque, be counted under its kind in the ``input`` diagnostics, and leave
  the node answering the next good state;
- ``TORQUES``: malformed torque commands to the real plant: rejected, zero torque applied;
- ``PARAM_SETS``: parameter changes through the standard services (plain and atomic): each
  rejected with a reason naming the parameter, nothing changed;
- ``PARAM_FILES``: bad ``--params-file`` at start-up: exit code 2, ``error:`` naming the
  parameter and the file, no traceback.

Malformed bag files (truncated, corrupted, not MCAP, unknown types, missing metadata, disk
full, unwritable output, SIGKILL) are the recorder/replay tests' corpus
(``test_recorder.py``, ``test_replay.py``, ``test_bag_damage.py``). Every test prints its
tally (``-s``).
"""
from __future__ import annotations

import math
import signal

import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros]

CTRL = '/adaptive_controller'
J = ['joint1', 'joint2']
MS = 1_000_000


_spin_until = harness.spin_until


_spin_for = harness.spin_for


def _latest(diags, name):
    for arr in reversed(diags):
        for st in arr.status:
            if st.name == name:
                return {kv.key: kv.value for kv in st.values}
    return None


# --- joint states ------------------------------------------------------------------------------

G = dict(name=J, position=[0.1, 0.2], velocity=[0.0, 0.0], effort=[0.0, 0.0])


def _s(**kw):
    return {**G, **kw}


#: (id, fields of the JointState, stamp in ms or (sec, nanosec), expected kind)
STATES = [
    ('no-names', _s(name=[], position=[], velocity=[], effort=[]), None, 'names'),
    ('missing-joint', _s(name=['joint1'], position=[0.0], velocity=[0.0], effort=[0.0]), None,
     'names'),
    ('duplicated-name', _s(name=['joint1', 'joint1']), None, 'names'),
    # (a state naming an extra joint besides ours is not malformed: it is answered, the extra
    # joint ignored and counted, as joint_state_broadcaster's gripper; test_nodes_drive.py)
    ('renamed-joint', _s(name=['joint1', 'elbow']), None, 'names'),
    ('empty-name', _s(name=['joint1', '']), None, 'names'),
    ('10000-joints', _s(name=[f'j{i}' for i in range(10000)], position=[0.0] * 10000,
                        velocity=[0.0] * 10000, effort=[]), None, 'names'),
    ('short-position', _s(position=[0.0]), None, 'length'),
    ('long-velocity', _s(velocity=[0.0, 0.0, 0.0]), None, 'length'),
    ('no-velocity', _s(velocity=[]), None, 'length'),
    ('short-effort', _s(effort=[0.0]), None, 'length'),
    ('nan-position', _s(position=[math.nan, 0.0]), None, 'non_finite'),
    ('inf-velocity', _s(velocity=[0.0, math.inf]), None, 'non_finite'),
    ('minus-inf-effort', _s(effort=[-math.inf, 0.0]), None, 'non_finite'),
    ('nan-everywhere', _s(position=[math.nan] * 2, velocity=[math.nan] * 2,
                          effort=[math.nan] * 2), None, 'non_finite'),
    ('absurd-position', _s(position=[1.0e3, 0.0]), None, 'limits'),
    ('absurd-velocity', _s(velocity=[0.0, -1.0e4]), None, 'limits'),
    ('absurd-effort', _s(effort=[1.0e6, 0.0]), None, 'limits'),
    ('max-double-position', _s(position=[1.0e308, 0.0]), None, 'limits'),
    ('negative-stamp', _s(), (-1, 0), 'limits'),
    ('nanosec-out-of-range', _s(), (0, 1_500_000_000), 'limits'),
    ('older-stamp', _s(), 'older', 'stamp_order'),
    ('stamp-10s-ahead', _s(), 'jump', 'stamp_order'),
    ('duplicate-stamp', _s(), 'same', 'duplicate'),
]


def test_malformed_joint_states_are_rejected_cleanly(launch, ros_node):
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    torques = harness.collect(ros_node, Float64MultiArray, '/joint_torques')
    diags = harness.collect(ros_node, DiagnosticArray, '/diagnostics', qos=100)
    pub = ros_node.create_publisher(JointState, '/joint_states', harness.observe_qos())
    ctrl = launch('controller', '--ros-args', '-p', 'diagnostics_period:=0.05',
                  name='controller')
    tsub = next(s for s in ros_node.subscriptions if s.topic_name == '/joint_torques')
    assert _spin_until(ros_node, lambda: pub.get_subscription_count() > 0 and
                       tsub.get_publisher_count() > 0, 30), ctrl.output()
    _spin_for(ros_node, 0.3)
    clock = {'k': 0}

    def send(fields, stamp=None):
        msg = JointState(**fields)
        if stamp is None:
            clock['k'] += 1
            stamp = divmod(clock['k'] * MS, 10**9)
        msg.header.stamp = Time(sec=stamp[0], nanosec=stamp[1])
        pub.publish(msg)

    def counts():
        return _latest(diags, 'adaptive_controller: input') or {}

    send(G)                                                  # a good state: answered
    accepted = clock['k']
    assert _spin_until(ros_node, lambda: len(torques) == 1 and counts().get('accepted') == '1',
                       10), ctrl.output()
    results = []
    for case_id, fields, stamp, kind in STATES:
        last = accepted                                      # the last accepted stamp
        if stamp == 'older':
            stamp = divmod((last - 1) * MS, 10**9)
        elif stamp == 'jump':
            stamp = divmod((last + 10_000) * MS, 10**9)
        elif stamp == 'same':
            stamp = divmod(last * MS, 10**9)
        before = dict(counts())
        n_tau = len(torques)
        send(fields, stamp if stamp is None or isinstance(stamp, tuple) else None)
        key = f'rejected_{kind}'
        counted = _spin_until(ros_node, lambda: int(counts().get(key, 0)) ==
                              int(before.get(key, 0)) + 1, 5)
        _spin_for(ros_node, 0.05)
        new = [list(t.data) for t in torques[n_tau:]]
        if kind == 'duplicate':   # a repeated state gets the same torque again (lock-step retry)
            no_torque = new == [list(torques[n_tau - 1].data)]
        else:
            no_torque = new == []
        others = {k: v for k, v in counts().items() if k not in (key, 'accepted')} == \
            {k: v for k, v in before.items() if k not in (key, 'accepted')}
        results.append((case_id, kind, counted and no_torque and others and
                        ctrl.running(), counted, no_torque))
    # the node still answers a good state, with a finite torque
    n_tau = len(torques)
    send(G)
    assert _spin_until(ros_node, lambda: len(torques) == n_tau + 1, 10), ctrl.output()
    assert all(math.isfinite(x) for t in torques for x in t.data)
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    out = ctrl.output()
    assert 'Traceback' not in out and 'rejected joint state' in out
    bad = [r for r in results if not r[2]]
    print(f'\ncorpus: {len(results) - len(bad)}/{len(results)} malformed joint states '
          'rejected cleanly by the controller (no torque, counted per kind)')
    assert not bad, bad


# --- torque commands to the plant ---------------------------------------------------------------

TORQUES = [
    ('nan-torque', ['tau_joint1', 'tau_joint2'], [math.nan, 0.0]),
    ('inf-torque', ['tau_joint1', 'tau_joint2'], [0.0, -math.inf]),
    ('three-torques', ['tau_1', 'tau_2', 'tau_3'], [1.0, 1.0, 1.0]),
    ('one-torque', ['tau_1'], [1.0]),
    ('wrong-labels', ['effort_1', 'effort_2'], [1.0, 1.0]),
]


def test_malformed_torques_rejected_by_the_plant(launch, ros_node):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import labelled_array

    states = harness.collect(ros_node, JointState, '/joint_states')
    diags = harness.collect(ros_node, DiagnosticArray, '/diagnostics', qos=100)
    pub = ros_node.create_publisher(Float64MultiArray, '/joint_torques', harness.observe_qos())
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=realtime', '-p',
                   'wait_for_controller:=0.0', '-p', 'torque_timeout:=0.0', name='sim_plant')
    assert _spin_until(ros_node, lambda: len(states) > 100 and pub.get_subscription_count(),
                       30), plant.output()
    results = []
    for case_id, labels, data in TORQUES:
        # a valid torque first
        pub.publish(labelled_array(['tau_joint1', 'tau_joint2'], [3.0, 0.3]))
        _spin_until(ros_node, lambda: list(states[-1].effort) == [3.0, 0.3], 5)
        msg = labelled_array(labels, [0.0] * len(labels))
        msg.data = data
        pub.publish(msg)
        n = len(states)
        zero = _spin_until(ros_node, lambda: len(states) > n + 20 and
                           list(states[-1].effort) == [0.0, 0.0], 5)
        results.append((case_id, zero and plant.running()))
    _spin_until(ros_node, lambda: (_latest(diags, 'sim_plant: simulation') or {}).get(
        'torques_rejected') == str(len(TORQUES)), 5)
    rejected = int((_latest(diags, 'sim_plant: simulation') or {}).get('torques_rejected', -1))
    assert plant.stop(signal.SIGINT) == 0, plant.output()
    assert 'Traceback' not in plant.output()
    ok = sum(1 for _, good in results if good)
    print(f'\ncorpus: {ok}/{len(TORQUES)} malformed torques rejected by the plant (zero '
          f'torque applied; {rejected} counted)')
    assert ok == len(TORQUES) and rejected == len(TORQUES), results


# --- parameter sets --------------------------------------------------------------------------

#: (id, {name: value}, atomic, needle the reason must contain)
PARAM_SETS = [
    ('unknown-law', {'law': 'pid'}, False, "'law'"),
    ('law-as-integer', {'law': 42}, False, 'type'),
    ('rho1-not-above-2', {'arteaga_tang.rho1': 2.0}, False, 'rho1'),
    ('L-not-below-l', {'arteaga_tang.l_margin': 2.0}, False, 'L_margin'),
    ('kappa-not-above-1', {'arteaga_tang.kappa': [1.0] * 9}, False, 'kappa'),
    ('gamma_d-above-gamma0', {'arteaga_tang.gamma_d': [0.2] * 9}, False, 'gamma_d'),
    ('bounds-m-above-M', {'bounds.m': [30.0] + [0.0] * 8}, False, 'bounds.m'),
    ('negative-K_p', {'K_p': [-1.0, 50.0]}, False, 'K_p'),
    ('Lambda-3-values', {'Lambda': [1.0, 1.0, 1.0]}, False, 'Lambda'),
    ('k_e-zero', {'trajectory.k_e': [0.0, 1.8]}, False, 'k_e'),
    ('other-law-gain', {'tomei.eps': 0.0}, False, 'tomei.eps'),
    ('bad-norm', {'yao_tomizuka.norm': 'max'}, False, 'norm'),
    ('nan-gain', {'arteaga_tang.eps1': math.nan}, False, 'eps1'),
    ('watchdog-timeout-zero', {'watchdog.timeout': 0.0}, False, 'watchdog.timeout'),
    ('watchdog-mode-bogus', {'watchdog.mode': 'sometimes'}, False, 'watchdog.mode'),
    ('safe-torque-beyond-tau_max', {'safe_torque': [0.0, 100.0]}, False, 'safe_torque'),
    ('guard-negative', {'guard.s_max': -1.0}, False, 's_max'),
    ('stamp-gap-below-2-periods', {'input_limits.max_stamp_gap': 0.0005}, False,
     'max_stamp_gap'),
    ('negative-tau_max', {'tau_max': [150.0, -1.0]}, False, 'tau_max'),
    ('same-joint-twice', {'joints': ['a', 'a']}, False, 'joints'),
    ('rate-as-integer', {'rate': 1000}, False, 'type'),
    ('bool-as-string', {'skip_stale': 'yes'}, False, 'type'),
    ('undeclared-parameter', {'arteaga_tang.rho_1': 3.0}, False, 'undeclared'),
    ('atomic-one-bad', {'K_p': [100.0, 40.0], 'Lambda': [0.0, 1.0]}, True, 'Lambda'),
    ('atomic-cross-constraint', {'bounds.m': [0.0] * 9, 'bounds.M': [-1.0] + [1.0] * 8}, True,
     'bounds'),
]


def _param_msgs(values):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]


def test_malformed_parameter_sets_are_rejected(launch, ros_node):
    from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
    from rclpy.parameter import parameter_value_to_python

    from adaptive_control.nodes.controller import controller_defaults

    defaults = controller_defaults()
    ctrl = launch('controller', name='controller')
    assert harness.wait_for_node(ros_node, 'adaptive_controller', 30), ctrl.output()
    set_client = ros_node.create_client(SetParameters, f'{CTRL}/set_parameters')
    atomic_client = ros_node.create_client(SetParametersAtomically,
                                           f'{CTRL}/set_parameters_atomically')
    get_client = ros_node.create_client(GetParameters, f'{CTRL}/get_parameters')
    assert _spin_until(ros_node, lambda: set_client.service_is_ready() and
                       atomic_client.service_is_ready() and get_client.service_is_ready(), 30)

    def call(client, request):
        future = client.call_async(request)
        assert _spin_until(ros_node, future.done, 10)
        return future.result()

    results = []
    for case_id, values, atomic, needle in PARAM_SETS:
        msgs = _param_msgs(values)
        if atomic:
            res = [call(atomic_client, SetParametersAtomically.Request(parameters=msgs)).result]
        else:
            res = list(call(set_client, SetParameters.Request(parameters=msgs)).results)
        names = [n for n in values if n in defaults]
        now = [parameter_value_to_python(v) for v in
               call(get_client, GetParameters.Request(names=names)).values] if names else []
        unchanged = now == [defaults[n] for n in names]
        rejected = all(not r.successful for r in res) and any(needle in r.reason for r in res)
        results.append((case_id, rejected and unchanged, [r.reason for r in res]))
    assert ctrl.running()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    assert 'Traceback' not in ctrl.output()
    bad = [r for r in results if not r[1]]
    print(f'\ncorpus: {len(results) - len(bad)}/{len(results)} malformed parameter sets '
          'rejected with a reason naming the parameter, nothing changed')
    assert not bad, bad


# --- params files ------------------------------------------------------------------------------

C = 'adaptive_controller:\n  ros__parameters:\n'
P = 'sim_plant:\n  ros__parameters:\n'
#: (id, executable, YAML text, strings the error must contain)
PARAM_FILES = [
    ('ctrl-unknown-typo', 'controller', C + '    arteaga_tang:\n      rho_1: 3.0\n',
     ["'arteaga_tang.rho_1'", "did you mean 'arteaga_tang.rho1'"]),
    ('ctrl-int-for-double-array', 'controller', C + '    K_p: [150, 50]\n',
     ["'K_p'", 'double array', '1.0, not 1']),
    ('ctrl-string-for-number', 'controller', C + '    arteaga_tang:\n      eps1: small\n',
     ["'arteaga_tang.eps1'", 'string']),
    ('ctrl-L-l-cross-constraint', 'controller', C + '    arteaga_tang:\n      l_margin: 2.0\n',
     ['L_margin', 'l_margin']),
    ('ctrl-safe-torque-beyond-limit', 'controller', C + '    safe_torque: [0.0, 20.0]\n',
     ["'safe_torque'", 'tau_max']),
    ('ctrl-watchdog-mode', 'controller', C + '    watchdog:\n      mode: maybe\n',
     ["'watchdog.mode'", 'maybe']),
    ('ctrl-bool-as-string', 'controller', C + "    skip_stale: 'yes'\n",
     ["'skip_stale'", 'bool']),
    ('ctrl-other-law-gain', 'controller', C + '    yao_tomizuka:\n      eps: -250.0\n',
     ['yao_tomizuka.eps']),
    ('ctrl-not-a-mapping', 'controller', '- just\n- a list\n', ['mapping']),
    ('ctrl-no-ros__parameters', 'controller', 'adaptive_controller:\n  law: tomei\n',
     ['ros__parameters']),
    ('plant-unknown-typo', 'sim_plant', P + '    torque_timout: 0.05\n',
     ["'torque_timout'", "did you mean 'torque_timeout'"]),
    ('plant-double-for-int', 'sim_plant', P + '    substeps: 10.5\n', ["'substeps'", 'integer']),
    ('plant-negative-noise', 'sim_plant', P + '    noise:\n      position_std: -1.0\n',
     ['noise.position_std']),
    ('plant-shared-tau_max-ints', 'sim_plant', '/**:\n  ros__parameters:\n    tau_max: [150, 15]\n',
     ["'tau_max'", '/**']),
]


@pytest.mark.parametrize('case_id,exe,text,needles', PARAM_FILES,
                         ids=[c[0] for c in PARAM_FILES])
def test_malformed_params_file_fails_at_startup(launch, tmp_path, case_id, exe, text, needles):
    path = tmp_path / f'{case_id}.yaml'
    path.write_text(text)
    harness.assert_params_file_rejected(launch, exe, path, needles)


def test_unknown_parameter_on_the_command_line(launch):
    proc = launch('controller', '--ros-args', '-p', 'watchdog.timout:=0.01', name='controller')
    assert proc.wait(30) == 2
    out = proc.output()
    assert "invalid parameter (command line: -p watchdog.timout:=0.01): unknown parameter " \
        "'watchdog.timout'" in out, out
    assert "did you mean 'watchdog.timeout'" in out and 'Traceback' not in out
