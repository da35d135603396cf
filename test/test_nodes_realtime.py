"""Real-time mode and process life cycle.

- real time: the plant's 1 kHz wall timer for a few seconds; every torque the controller
  publishes reaches the plant (none lost), every state reaches an observer, and both nodes
  publish their timing diagnostics and write their run summaries (the timing itself is
  measured by ``benchmarks/bench_ros.py``, not asserted here);
- SIGINT / SIGTERM stop each node cleanly with exit code 0 (mid-run, in both modes).
"""
from __future__ import annotations

import signal

import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros]


def _values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


@pytest.mark.slow
def test_realtime_1khz_without_lost_torques(launch, ros_node, ros_log_dir):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    # a reader queue for the whole run: every state must reach this process, also when it
    # does not spin for a second or more (a loaded machine: 549 in a row lost at depth 1000)
    states = harness.collect(ros_node, JointState, '/joint_states',
                             qos=harness.observe_qos(depth=5000))
    diags = harness.collect(ros_node, DiagnosticArray, '/diagnostics', qos=100)
    ctrl = launch('controller', name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=realtime', '-p', 'duration:=3.0',
                   '-p', 'min_subscribers:=2', name='sim_plant')
    assert harness.spin_until(ros_node, lambda: plant.returncode is not None, 60), \
        plant.output()
    harness.spin_until(ros_node, lambda: len(states) >= 3001, 5)
    assert plant.returncode == 0, plant.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()
    out_p, out_c = plant.output(), ctrl.output()
    sp = harness.summary(ros_log_dir, 'sim_plant')
    sc = harness.summary(ros_log_dir, 'adaptive_controller')
    assert sp['end'] == 'duration' and sc['end'] == 'stopped'
    published, received, rejected = (sp['states_published'], sp['torques_received'],
                                     sp['torques_rejected'])
    answered = sc['samples_published']
    assert published == 3001
    # no torque lost between controller and plant (the controller may skip stale states
    # when the machine is overloaded; every torque it does publish must arrive)
    assert received == answered, (out_p, out_c)
    assert rejected == 0
    assert answered > 0.5 * published, (out_p, out_c)
    # the real-time figures are reported (their values are the benchmarks' business:
    # benchmarks/bench_ros.py measures the tick period and the latency against floors)
    for key in ('tick_period_p50_us', 'tick_period_p99_us', 'latency_p50_us',
                'ticks_without_torque', 'torque_timeouts'):
        assert key in sp, sp
    assert sp['tick_period_p50_us'] > 0.0
    # every state reached the observer, in order, with consecutive stamps
    stamps = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states]
    assert stamps == [k * 1_000_000 for k in range(3001)]
    # timing diagnostics of both nodes
    by_name = {}
    for arr in diags:
        for st in arr.status:
            by_name.setdefault(st.name, []).append(st)
    assert 'adaptive_controller: timing' in by_name, list(by_name)
    assert 'adaptive_controller: input' in by_name
    assert 'sim_plant: simulation' in by_name
    timing = _values(by_name['adaptive_controller: timing'][-1])
    for key in ('compute_time_p50_us', 'compute_time_p99_us', 'compute_time_max_us',
                'input_period_p50_us', 'input_period_p99_us', 'deadline_misses',
                'deadline_miss_percent', 'states_skipped', 'states_lost'):
        assert key in timing, timing
    assert int(timing['states_lost']) == 0
    inputs = _values(by_name['adaptive_controller: input'][-1])
    assert all(int(v) == 0 for k, v in inputs.items() if k.startswith('rejected_')), inputs
    sim = _values(by_name['sim_plant: simulation'][-1])
    for key in ('latency_p50_us', 'latency_p99_us', 'latency_max_us', 'tick_period_p50_us',
                'ticks_without_torque', 'torques_received'):
        assert key in sim, sim
    assert float(sim['latency_p50_us']) > 0.0


@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_clean_shutdown_mid_run(launch, ros_node, ros_log_dir, mode):
    from std_msgs.msg import Float64MultiArray

    torques = harness.collect(ros_node, Float64MultiArray, '/joint_torques')
    ctrl = launch('controller', name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', f'mode:={mode}', name='sim_plant')
    assert harness.spin_until(ros_node, lambda: len(torques) > 300, 60), (plant.output(),
                                                                          ctrl.output())
    # SIGTERM for one, SIGINT for the other: both are a clean stop
    assert plant.stop(signal.SIGTERM if mode == 'realtime' else signal.SIGINT) == 0, \
        plant.output()
    assert ctrl.stop(signal.SIGINT if mode == 'realtime' else signal.SIGTERM) == 0, \
        ctrl.output()
    assert harness.summary(ros_log_dir, 'sim_plant')['end'] == 'stopped'
    assert harness.summary(ros_log_dir, 'adaptive_controller')['end'] == 'stopped'
    for out in (plant.output(), ctrl.output()):
        assert 'Traceback' not in out, out


def test_controller_stops_cleanly_without_plant(launch, ros_node):
    ctrl = launch('controller', name='controller')
    assert harness.wait_for_node(ros_node, 'adaptive_controller', 20), ctrl.output()
    assert ctrl.stop(signal.SIGINT) == 0, ctrl.output()


def test_lockstep_plant_gives_up_without_controller(launch):
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p',
                   'wait_for_controller:=1.0', name='sim_plant')
    assert plant.wait(30) == 1, plant.output()
    assert 'no controller' in plant.output()
