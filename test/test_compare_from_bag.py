"""compare.from_bag on real MCAP bags (real CDR, written with mcap_ros2.writer.Writer).

The central check: the metrics of a bag equal the metrics of the Run arrays it
was written from, for runs of the reference simulator.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from adaptive_control.compare import metrics
from adaptive_control.compare.from_bag import BagError, run_from_bag
from adaptive_control.laws import PAPER_LAWS
from adaptive_control.simulate import simulate
from test_compare_common import paper_params, synthetic_run, write_bag

ARRAYS = ('t', 'q', 'q_dot', 'q_d', 'q_d_dot', 'tau', 'theta_hat', 'theta', 'tau_max')


@pytest.fixture(scope='module')
def params():
    return paper_params()


@pytest.fixture(scope='module', params=PAPER_LAWS)
def sim_run(request):
    return simulate(request.param, duration=0.6, saturate=True)


def test_bag_metrics_equal_run_metrics(sim_run, params, tmp_path):
    # The plant publishes the torque applied over the last period in one more state.
    bag = write_bag(sim_run, tmp_path / 'bag', final_state=True)
    run = run_from_bag(bag, params)
    assert run.law == sim_run.law and run.meta['law_source'] == 'MCAP metadata record'
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(run, name), getattr(sim_run, name), err_msg=name)
    np.testing.assert_array_equal(run.tau_applied, sim_run.tau_applied)
    assert list(run.signals) == list(sim_run.signals)
    for name, values in sim_run.signals.items():
        np.testing.assert_array_equal(run.signals[name], values, err_msg=name)
    assert run.meta['warnings'] == []
    assert metrics.compute(run) == metrics.compute(sim_run)


def test_last_applied_torque_unknown_without_a_later_state(params, tmp_path):
    # sim_plant in lock-step stops after stepping sample N: no state N + 1 in the bag.
    src = simulate('arteaga_tang', duration=0.3, saturate=True)
    run = run_from_bag(write_bag(src, tmp_path / 'bag', final_state=False), params)
    np.testing.assert_array_equal(run.tau_applied[:-1], src.tau_applied[:-1])
    assert np.all(np.isnan(run.tau_applied[-1]))
    assert run.meta['tau_applied_unknown_at_end'] == 1 and run.meta['warnings'] == []
    m, m_src = metrics.compute(run), metrics.compute(src)
    differ = {k for k in m if m[k] != m_src[k]}
    assert differ <= {'tau_applied_1_peak_Nm', 'tau_applied_2_peak_Nm'}
    assert m['stable'] is True


def test_missing_and_repeated_messages_are_resolved(params, tmp_path):
    src = synthetic_run(duration=0.2, law='tomei')
    n = src.t.size
    bag = write_bag(src, tmp_path / 'bag', repeat_states=(50, 120),
                    drop={'/joint_torques': (n - 1, n - 2),            # tail lost
                          '/adaptive_controller/theta_hat': (0,),      # head lost
                          '/joint_states': (80,),                      # one state lost
                          '/adaptive_controller/internals': (10,)})
    run = run_from_bag(bag, params)
    w = ' | '.join(run.meta['warnings'])
    assert 're-published' in w and 'removed 2 repeated messages' in w
    assert 'at the tail' in w and 'at the head' in w
    assert 'dropped 1 controller samples with no /joint_states' in w
    assert 'dropped 2 controller samples with no /joint_torques' in w
    assert 'dropped 1 controller samples with no /adaptive_controller/theta_hat' in w
    assert run.meta['repeated_states'] == 2 and run.meta['dropped_samples'] == 4
    # every kept sample carries exactly the data of its own stamp
    kept = np.round(run.t * 1e9).astype(np.int64)
    src_k = np.searchsorted(np.round(src.t * 1e9).astype(np.int64), kept)
    assert sorted(set(range(n)) - set(src_k.tolist())) == [0, 80, n - 2, n - 1]
    np.testing.assert_array_equal(run.tau, src.tau[src_k])
    np.testing.assert_array_equal(run.theta_hat, src.theta_hat[src_k])
    np.testing.assert_array_equal(run.q, src.q[src_k])
    rho = run.signals['rho']
    assert np.isnan(rho[src_k == 10]).all()
    np.testing.assert_array_equal(rho[src_k != 10], src.signals['rho'][src_k[src_k != 10]])
    # the state after a lost one still gives the applied torque of the period before it
    j = int(np.nonzero(src_k == 79)[0][0])
    np.testing.assert_array_equal(run.tau_applied[j], src.tau_applied[80])


def test_internals_without_time_entry_align_by_order(params, tmp_path):
    src = synthetic_run(duration=0.05)
    run = run_from_bag(write_bag(src, tmp_path / 'bag', time_label=None), params)
    np.testing.assert_array_equal(run.signals['rho'], src.signals['rho'])
    assert any('aligned by order' in w for w in run.meta['warnings'])
    # the controller's own label for the sample time is `stamp`
    run2 = run_from_bag(write_bag(src, tmp_path / 'bag2', time_label='stamp'), params)
    assert 'stamp' not in run2.signals and run2.meta['warnings'] == []


def test_law_name_sources_and_diagnostics(params, tmp_path):
    src = synthetic_run(duration=0.05, law='yao_tomizuka')
    # from the directory name (demo layout DIR/bags/<law>/)
    run = run_from_bag(write_bag(src, tmp_path / 'bags' / 'tomei', law_in_metadata=False),
                       params)
    assert (run.law, run.meta['law_source']) == ('tomei', 'bag directory name')
    # nothing to go by
    run = run_from_bag(write_bag(src, tmp_path / 'anon', law_in_metadata=False), params)
    assert run.law == 'unknown' and any('law name not found' in w for w in run.meta['warnings'])
    # an explicit argument wins
    assert run_from_bag(tmp_path / 'anon', params, law='tomei').law == 'tomei'
    # parameter events of the controller, with a swap; diagnostics with timing
    value = {'type': 4, 'string_value': 'arteaga_tang'}
    events = [('/parameter_events', 'rcl_interfaces/msg/ParameterEvent',
               {'stamp': {'sec': 0, 'nanosec': 0}, 'node': '/adaptive_controller',
                'new_parameters': [{'name': 'law', 'value': value}]}),
              ('/parameter_events', 'rcl_interfaces/msg/ParameterEvent',
               {'stamp': {'sec': 1, 'nanosec': 0}, 'node': '/adaptive_controller',
                'changed_parameters': [{'name': 'law',
                                        'value': dict(value, string_value='tomei')}]})]
    diag = [('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray',
             {'header': {'stamp': {'sec': 0, 'nanosec': 0}},
              'status': [{'level': 0, 'name': 'adaptive_controller: timing',
                          'message': '', 'hardware_id': 'adaptive_controller',
                          'values': [{'key': 'law', 'value': 'yao_tomizuka'},
                                     {'key': 'compute_time_p99_us', 'value': str(p99)},
                                     {'key': 'deadline_misses', 'value': str(miss)}]}]})
            for p99, miss in ((80.0, 0), (120.0, 3), (90.0, 3))]
    run = run_from_bag(write_bag(src, tmp_path / 'ev', law_in_metadata=False, extra=events),
                       params)
    assert (run.law, run.meta['law_source']) == ('arteaga_tang', '/parameter_events')
    assert any('arteaga_tang -> tomei' in w for w in run.meta['warnings'])
    assert run.meta['law_changes'] == [[0.0, 'arteaga_tang'], [1.0, 'tomei']]
    run = run_from_bag(write_bag(src, tmp_path / 'diag', law_in_metadata=False,
                                 extra=diag + events), params)
    assert (run.law, run.meta['law_source']) == ('yao_tomizuka', '/diagnostics')
    m = metrics.compute(run)
    assert 'timing_diag_compute_time_p99_us' not in m                # one window only
    assert m['timing_diag_compute_time_p99_us_worst'] == 120.0     # worst window
    assert m['timing_diag_deadline_misses'] == 3.0


def test_compute_time_signal_gives_timing(params, tmp_path):
    src = synthetic_run(duration=0.1)
    src.signals['compute_time'] = np.full(src.t.size, 50e-6)
    src.signals['compute_time'][7] = 1.5e-3                      # one deadline miss
    run = run_from_bag(write_bag(src, tmp_path / 'bag'), params)
    m = metrics.compute(run)
    assert m['timing_compute_p50_us'] == pytest.approx(50.0)
    assert m['timing_compute_max_us'] == pytest.approx(1500.0)
    assert m['timing_deadline_misses'] == 1


def test_truncated_bag_reads_what_is_readable(params, tmp_path):
    src = synthetic_run(duration=2.0)
    bag = write_bag(src, tmp_path / 'bag')
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * 0.6)])               # recorder killed mid-file
    run = run_from_bag(bag, params)
    w = ' | '.join(run.meta['warnings'])
    assert str(mcap) in w and 'stopped reading' in w and 'no readable summary' in w
    assert 0.3 * src.t.size < run.t.size < 0.7 * src.t.size
    k = run.t.size
    np.testing.assert_array_equal(run.tau, src.tau[:k])
    np.testing.assert_array_equal(run.q, src.q[:k])
    assert metrics.compute(run)['diverged_at_s'] is None      # (tau_2 saturates by design)


def test_undecodable_optional_topic_is_reported_not_fatal(params, tmp_path):
    src = synthetic_run(duration=0.5)
    run = run_from_bag(write_bag(src, tmp_path / 'bag', broken_topic='/diagnostics'), params)
    w = ' | '.join(run.meta['warnings'])
    assert 'stopped reading' in w and 'read the required topics again' in w
    np.testing.assert_array_equal(run.tau, src.tau)          # nothing required was lost


def test_joints_map_by_name(params, tmp_path):
    src = synthetic_run(duration=0.02)
    bag = write_bag(src, tmp_path / 'bag')
    swapped = dict(params, joints=['joint2', 'joint1'])
    run = run_from_bag(bag, swapped)
    np.testing.assert_array_equal(run.q, src.q[:, ::-1])
    with pytest.raises(BagError, match='joint names'):
        run_from_bag(bag, dict(params, joints=['shoulder', 'elbow']))


def test_bad_bags_are_clear_errors(params, tmp_path):
    with pytest.raises(FileNotFoundError, match='bag not found'):
        run_from_bag(tmp_path / 'nope', params)
    (tmp_path / 'empty').mkdir()
    with pytest.raises(FileNotFoundError, match='no .mcap file'):
        run_from_bag(tmp_path / 'empty', params)
    src = synthetic_run(duration=0.02)
    n = src.t.size
    bag = write_bag(src, tmp_path / 'notau', drop={'/joint_torques': range(n)})
    with pytest.raises(BagError, match=r'no messages on /joint_torques.*the bag has: '
                                       r'/adaptive_controller/internals'):
        run_from_bag(bag, params)
    # a .mcap file path works as well as its directory
    ok = write_bag(src, tmp_path / 'ok')
    run = run_from_bag(next(ok.glob('*.mcap')), params)
    assert run.t.size == n and math.isclose(run.t[-1], src.t[-1])
