"""``benchmarks/bench_foxglove.py``'s client rates: over the loop's steady window, not bursts.

Synthetic arrival times only (the benchmark itself is run by ``test_benchmarks_smoke``): a
start-up burst, as ``/parameter_events`` has when the nodes declare their parameters, must not
read as a rate of thousands of messages per second, and a window too short for a rate gives
none.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))
import bench_foxglove  # noqa: E402


def _loop(t0: float, seconds: float, rate: float) -> list[float]:
    return list(t0 + np.arange(int(seconds * rate)) / rate)


def test_a_start_up_burst_is_not_a_rate():
    # the nodes start: 57 parameter events within 20 ms; then the loop runs 1 kHz for 10 s,
    # the bridge's transforms at 30 Hz; one more parameter event (a set) in the middle
    arrivals = {
        '/parameter_events': list(10.0 + np.linspace(0.0, 0.02, 57)) + [16.0],
        '/joint_states': _loop(10.5, 10.0, 1000.0),
        '/tf': _loop(10.5, 10.0, 30.0),
        '/robot_description': [10.0],
    }
    rates = bench_foxglove.client_rates(arrivals, settle=1.0)
    assert rates['/joint_states'] == pytest.approx(1000.0, rel=1e-3)
    assert rates['/tf'] == pytest.approx(30.0, rel=0.05)
    # one event in the 9 s steady window: about 0.1 msg/s, not 2900
    assert rates['/parameter_events'] == pytest.approx(1.0 / 9.0, rel=0.01)
    assert rates['/robot_description'] == 0.0


def test_no_rate_without_a_long_enough_window():
    arrivals = {'/joint_states': _loop(0.0, 2.5, 1000.0),
                '/parameter_events': list(np.linspace(0.0, 0.02, 57))}
    rates = bench_foxglove.client_rates(arrivals, settle=1.0, min_window=2.0)
    assert all(math.isnan(v) for v in rates.values()), rates
    rates = bench_foxglove.client_rates(arrivals, settle=0.0, min_window=2.0)
    assert rates['/joint_states'] == pytest.approx(1000.0, rel=1e-3)
    # without the loop topic, each topic's own window (after its settle time) is used
    rates = bench_foxglove.client_rates({'/x': _loop(0.0, 5.0, 100.0),
                                         '/burst': list(np.linspace(0.0, 0.01, 40))},
                                        settle=1.0)
    assert rates['/x'] == pytest.approx(100.0, rel=0.01) and math.isnan(rates['/burst'])
