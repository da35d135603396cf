"""How a run ends and what the plant says when it cannot run as asked (real nodes).

- A normal two-process lock-step run ends without an ERROR: the plant removes its state
  publisher when its run is over and the controller's lock-step watchdog takes the end of the
  states for the end of the run; the plant's wall time and steps/s leave out its end-of-run
  wait; a lock-step summary gives no deadline misses (no deadline exists there).
- A plant that does not start names what it waits for, by node name from the graph (a
  controller that is there while the recorder is missing is not "no controller").
- In real time the plant reports the real-time factor it achieves and warns when it falls
  behind the wall clock (here: the process stopped for 1.5 s with SIGSTOP).
- After a torque outage the plant logs once that torques came back, and after how long.
"""
from __future__ import annotations

import re
import signal
import time

import pytest

from adaptive_control.testing import harness

pytestmark = [pytest.mark.ros]

LOG_TIME = re.compile(r'\[INFO\] \[(\d+\.\d+)\] \[sim_plant\]: (.*)')


def _log_time(output: str, starts: str) -> float:
    for stamp, text in LOG_TIME.findall(output):
        if text.startswith(starts):
            return float(stamp)
    raise AssertionError(f'no sim_plant line starting {starts!r} in:\n{output}')


def _wait_for_any(proc, texts, timeout: float) -> str | None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        out = proc.output()
        for t in texts:
            if t in out:
                return t
        time.sleep(0.1)
    return None


def test_lockstep_run_ends_without_error(launch):
    ctrl = launch('controller', '--ros-args', '-p', 'watchdog.mode:=lockstep',
                  name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=0.2',
                   name='sim_plant')
    assert plant.wait(120) == 0, plant.output()[-3000:]
    # the controller's lock-step watchdog (1 s) sees the states stop: end of run, or a trip
    seen = _wait_for_any(ctrl, ('joint states ended', 'watchdog: no valid joint state'), 30)
    assert ctrl.stop() == 0, ctrl.output()[-3000:]
    out = ctrl.output()
    assert seen == 'joint states ended', out[-3000:]
    assert '[ERROR]' not in out and '[WARN]' not in out, out[-3000:]
    done = harness.summary(ctrl.ros_log_dir, 'adaptive_controller')
    assert done['watchdog_trips'] == 0 and done['streams_ended'] == 1, done
    assert 'deadline_misses' not in done, done      # meaningless in lock-step
    # the plant's wall time ends at its last torque: the end-of-run wait (at least the 0.1 s
    # of quiet it waits for late torques) is outside it and given apart
    pout = plant.output()
    sp = harness.summary(plant.ros_log_dir, 'sim_plant')
    assert (sp['states_published'], round(sp['sim_time'], 6)) == (201, 0.201), sp
    wall, end_wait = sp['wall_time'], sp['end_wait']
    assert end_wait >= 0.09 and sp['steps_per_s'] == 201 / wall, sp
    between = (_log_time(pout, 'duration reached') - _log_time(pout, 'controller connected'))
    assert wall + end_wait <= between + 0.005, (wall, end_wait, between)


def test_plant_that_cannot_start_names_who_is_missing(launch):
    """The recorder is missing (``min_subscribers:=2``) while the controller runs."""
    ctrl = launch('controller', '--ros-args', '-p', 'watchdog.mode:=lockstep',
                  name='controller')
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p', 'duration:=0.2',
                   '-p', 'min_subscribers:=2', '-p', 'wait_for_controller:=6.0',
                   name='sim_plant')
    assert plant.wait(120) == 1, plant.output()[-3000:]
    assert ctrl.stop() == 0, ctrl.output()[-3000:]
    out = plant.output()
    assert 'no controller' not in out, out
    give_up = [line for line in out.splitlines() if 'giving up' in line]
    assert len(give_up) == 1, out
    line = give_up[0]
    assert 'not started after 6 s: controller /adaptive_controller on the graph' in line, line
    assert '2 matched readers of /joint_states (min_subscribers), 1 so far; on the graph: ' \
           '/adaptive_controller' in line, line
    # and while it waited (every 5 s)
    assert 'waiting for 2 matched readers of /joint_states' in out, out


def test_realtime_plant_reports_falling_behind_the_wall_clock(launch):
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=realtime', '-p', 'duration:=2.5',
                   '-p', 'wait_for_controller:=0.0', name='sim_plant')
    assert plant.wait_for_output('realtime at 1000 Hz', 60), plant.output()
    time.sleep(0.8)
    plant.send_signal(signal.SIGSTOP)       # descheduled for 1.5 s
    time.sleep(1.5)
    plant.send_signal(signal.SIGCONT)
    assert plant.wait(120) == 0, plant.output()[-3000:]
    out = plant.output()
    # 2.5 simulated seconds took at least 2.5 s of running plus the 1.5 s stopped
    m = re.search(r'steps/s\); real-time factor ([\d.]+)', out)
    assert m and float(m[1]) <= 2.5 / 4.0, out[-3000:]
    warnings = re.findall(r'\[WARN\].*real-time factor ([\d.]+) over the last ([\d.]+) s', out)
    assert warnings and min(float(f) for f, _ in warnings) < 0.9, out[-3000:]
    m = re.search(r'real-time factor below 0.9 in (\d+) periods', out)
    assert m and int(m[1]) == len(warnings), out[-3000:]


@pytest.mark.slow
def test_plant_logs_once_per_outage_that_torques_came_back(launch, ros_node):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from adaptive_control.nodes.common import labelled_array
    pub = ros_node.create_publisher(Float64MultiArray, '/joint_torques', harness.observe_qos())
    states: list = []
    enabled = [True]

    def on_state(msg):
        states.append(msg)
        if enabled[0]:
            pub.publish(labelled_array(['tau_joint1', 'tau_joint2'], (1.0, 0.1)))
    ros_node.create_subscription(JointState, '/joint_states', on_state, harness.observe_qos())
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=realtime', '-p',
                   'torque_timeout:=0.02', name='sim_plant')
    assert harness.spin_until(ros_node, lambda: len(states) > 300, 60), plant.output()
    enabled[0] = False                  # the "controller" goes silent for 0.3 s
    harness.spin_for(ros_node, 0.3)
    enabled[0] = True
    n = len(states)
    assert harness.spin_until(ros_node, lambda: len(states) > n + 300, 60), plant.output()
    assert plant.stop(signal.SIGINT) == 0, plant.output()[-3000:]
    out = plant.output()
    back = re.findall(r'\[INFO\].*torques came back after (\d+) ms without a torque '
                      r'\(\d+ ticks with zero torque\)(?:; (\d+) more outages)?', out)
    assert back, out[-3000:]
    # an outage is declared only after 20 ms without a torque; the silence of 0.3 s is one
    # (a loaded machine adds short ones: at most one message a second, counting the others)
    ms = [int(m) for m, _ in back]
    assert min(ms) > 20, back
    m = re.search(r'torque timeouts (\d+) \(outages ended (\d+), longest (\d+) ms\)', out)
    assert m and int(m[1]) > 0, out[-3000:]
    assert int(m[2]) >= sum(1 + int(more or 0) for _, more in back), (m[0], back)
    assert int(m[3]) >= 250 and int(m[3]) >= max(ms), (m[0], back)
