"""End to end: a lock-step bag of the real ROS graph equals the simulator.

A bag recorded from the real ROS graph in lock-step gives the same run and the same metrics
as the reference simulator's arrays.

Real processes (sim_plant, controller, recorder via ``adaptive-control bringup``), real DDS,
the real recorder's MCAP file; decoded by compare.from_bag, compared with
``adaptive_control.simulate.simulate`` for the same parameters.
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from adaptive_control.testing import harness
from adaptive_control.compare import metrics
from adaptive_control.compare.from_bag import run_from_bag
from adaptive_control.run import Run
from adaptive_control.simulate import load_setup, simulate

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DURATION = 1.0


@pytest.mark.parametrize('law', ['arteaga_tang', 'tomei'])
def test_lockstep_bag_equals_simulator(law, launch, ros_domain, tmp_path):
    bag = tmp_path / 'bags' / law
    proc = launch(harness.executable('adaptive-control'), 'bringup', '--mode', 'lockstep',
                  '--law', law, '--duration', str(DURATION), '--record', str(bag),
                  '--domain-id', str(ros_domain), '--log-dir', str(tmp_path / 'log'),
                  '--quiet', name='bringup')
    code = proc.finish(timeout=180)
    assert code == 0, proc.output()[-3000:]

    run = run_from_bag(bag)
    p_ctrl, p_plant = load_setup()
    sim = simulate(law, p_ctrl, DURATION, saturate=bool(p_plant['saturate']),
                   plant_params=p_plant)
    n_sim = int(round(DURATION * 1000)) + 1
    assert run.law == law and sim.t.size == n_sim
    assert run.meta['dropped_samples'] == 0 and run.meta['repeated_states'] == 0
    n = run.t.size
    if n < n_sim:
        # The recorder is stopped (SIGINT) right after the plant's last state; on a loaded
        # machine it can miss the tail of every topic. That is the recorder's business (its
        # own round-trip tests); here the bag's samples must still equal the simulator's.
        warnings.warn(f'{law}: the bag holds {n} of {n_sim} samples (recorder lost the tail '
                      f'at shutdown; counts {run.meta["counts"]})')
        assert n > n_sim // 2
        sim = _head(sim, n)
    for name in ('t', 'q', 'q_dot', 'q_d', 'q_d_dot', 'tau', 'theta_hat'):
        np.testing.assert_allclose(getattr(run, name), getattr(sim, name), rtol=0,
                                   atol=1e-9, err_msg=name)
    # the plant stops after stepping the last sample: its applied torque is not in the bag
    np.testing.assert_allclose(run.tau_applied[:-1], sim.tau_applied[:-1], rtol=0, atol=1e-9)

    m_bag, m_sim = metrics.compute(run), metrics.compute(sim)
    for key, value in m_sim.items():
        if key.startswith('tau_applied_'):
            continue  # may differ only through the unobservable last applied torque
        if isinstance(value, float):
            assert m_bag[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        else:
            assert m_bag[key] == value, key
    # the bag adds the controller's timing
    assert m_bag['timing_compute_p50_us'] > 0
    assert 'timing_diag_deadline_misses' in m_bag


def _head(run: Run, n: int) -> Run:
    """Return the first ``n`` samples of ``run``."""
    return dataclasses.replace(
        run, t=run.t[:n], q=run.q[:n], q_dot=run.q_dot[:n], q_d=run.q_d[:n],
        q_d_dot=run.q_d_dot[:n], tau=run.tau[:n], tau_applied=run.tau_applied[:n],
        theta_hat=run.theta_hat[:n], signals={k: v[:n] for k, v in run.signals.items()})
