"""The nodes' timing records: windows and the whole run, in place, with deadline misses."""
from __future__ import annotations

import math

from adaptive_control.nodes.timing import TimingStats


def test_window_and_run_records():
    st = TimingStats()
    st.add(100, None, 1000)
    st.add(2000, 5, 1000)          # a deadline miss
    w = st.take_window()
    assert w == {'compute': [100, 2000], 'period': [5], 'misses': 1}
    st.add(300, 7, 1000)           # after take_window: the same records, cleared in place
    assert st.take_window() == {'compute': [300], 'period': [7], 'misses': 0}
    assert st.take_window() == {'compute': [], 'period': [], 'misses': 0}
    assert list(st.run['compute']) == [100, 2000, 300] and list(st.run['period']) == [5, 7]
    assert (st.samples, st.deadline_misses) == (3, 1)
    v = st.values()
    assert v['samples'] == 3 and v['deadline_misses'] == 1
    assert math.isclose(v['compute_time_p50_us'], 0.3) and v['compute_time_max_us'] == 2.0
    assert math.isclose(v['input_period_max_us'], 0.007)
