"""Record a real lock-step run (sim_plant + controller + recorder), then re-run the law on it.

The re-run feeds the recorded joint states into a fresh law with the controller's protocol;
the same law must reproduce the recorded torques exactly, another law must not.
"""
from __future__ import annotations

import json
import signal

import pytest

from adaptive_control.bag.reader import BagReader, check_metadata

from test_bag_support import run_cli

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DURATION = 1.0
SAMPLES = int(DURATION * 1000) + 1
#: the controller's topics the recorder must have subscribed before the plant starts
CONTROLLER_TOPICS = ('/joint_torques', '/adaptive_controller/theta_hat',
                     '/adaptive_controller/reference', '/adaptive_controller/internals')
#: every topic of a lock-step run with one message per sample
PER_SAMPLE = ('/joint_states', '/clock') + CONTROLLER_TOPICS


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory):
    """Yield a bag of a real lock-step run (own domain and processes, module-scoped: slow)."""
    from adaptive_control.testing import harness
    tmp = tmp_path_factory.mktemp('lockstep')
    lease = harness.allocate_domain()
    env = harness.ros_env(lease.domain_id, tmp / 'ros_log')
    procs = []
    try:
        def start(name, *cmd):
            p = harness.RosProcess(list(cmd), env=env, log_path=tmp / f'{name}.log', name=name)
            procs.append(p)
            return p
        rec = start('recorder', 'recorder', '--ros-args', '-p', f'output:={tmp / "bag"}')
        ctl = start('controller', 'controller')
        # the plant starts as soon as the recorder reads /joint_states: let the recorder
        # subscribe to the controller's topics first, or their first samples are not in the bag
        for topic in CONTROLLER_TOPICS:
            assert rec.wait_for_output(f'subscribed to {topic} ', 30), rec.output()
        plant = start('plant', 'sim_plant', '--ros-args', '-p', 'mode:=lockstep', '-p',
                      f'duration:={DURATION}', '-p', 'min_subscribers:=2')
        assert plant.finish(120) == 0, plant.output()
        assert ctl.stop(signal.SIGINT) == 0, ctl.output()
        assert rec.stop(signal.SIGINT) == 0, rec.output()
        yield tmp / 'bag', rec.output()
    finally:
        for p in procs:
            p.finish(5) if not p.running() else p.stop(signal.SIGINT)
        lease.release()


def test_recorder_takes_every_message_of_a_real_run(lockstep_bag):
    bag, log = lockstep_bag
    reader = BagReader(bag)
    summary = reader.scan()
    assert summary.ok, summary.problems
    counts = summary.counts()
    for topic in PER_SAMPLE:
        assert counts.get(topic) == SAMPLES, (topic, counts, log)
    assert check_metadata(summary, reader.metadata) == []
    assert reader.metadata.custom_data['dropped_stamp_gaps'] == '0'


def test_same_law_reproduces_the_recorded_torques(lockstep_bag, tmp_path):
    bag, _ = lockstep_bag
    out = run_cli('replay', bag, '--rerun-law', 'arteaga_tang', '--json', tmp_path / 'r.json',
                  '--tolerance', '1e-9')
    assert out.returncode == 0, out.stdout + out.stderr
    result = json.loads((tmp_path / 'r.json').read_text())
    assert result['states'] == SAMPLES and result['compared'] == SAMPLES
    assert result['pairing'] == 'internals stamp' and result['unmatched_torques'] == 0
    assert max(result['max_abs']) <= 1e-9
    assert min(result['max_abs_recorded']) > 0.1      # the comparison is not 0 == 0


def test_another_law_does_not(lockstep_bag, tmp_path):
    bag, _ = lockstep_bag
    out = run_cli('replay', bag, '--rerun-law', 'tomei', '--json', tmp_path / 'r.json',
                  '--tolerance', '1e-9')
    assert out.returncode == 1
    assert 'torques differ by up to' in out.stderr
    result = json.loads((tmp_path / 'r.json').read_text())
    assert max(result['max_abs']) > 1e-3


def test_unknown_law_is_a_clear_error(lockstep_bag):
    bag, _ = lockstep_bag
    out = run_cli('replay', bag, '--rerun-law', 'pid')
    assert out.returncode == 2
    assert "unknown law 'pid'" in out.stderr
