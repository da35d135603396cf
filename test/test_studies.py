"""The any-arm study runs end to end and reports the project's own metrics."""
from __future__ import annotations

import math

from adaptive_control.studies import any_arm


def test_any_arm_study_on_the_two_link_urdf_through_mujoco():
    """A short study of the shipped two-link arm: one law, one plant, the numbers it asks."""
    result = any_arm.study('reyes_kelly', duration=2.0, plants=('mujoco',),
                           laws=('arteaga_tang',))
    assert (result['n'], result['p']) == (2, 9)
    row = result['runs']['mujoco']['arteaga_tang']
    assert len(row['q_tilde_max_deg_0_2s']) == 2 and len(row['tau_peak_Nm']) == 2
    assert 0.0 < row['q_tilde_max_deg_0_2s'][0] < 1.0          # the paper's ~0.16 deg
    assert row['theta_tilde_rel']['2s'] < 0.1 and math.isnan(row['theta_tilde_rel']['5s'])
    assert row['saturation_time_s'] == 0.0
    assert list(row['lambda_min_Z']) == ['2s'] and row['lambda_min_Z']['2s'] > 0.0
    table = any_arm.table(result)
    assert '| mujoco | arteaga_tang |' in table
