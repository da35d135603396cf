"""The validator's fast paths decide as the element-by-element checks would.

The fast paths: joints already in the configured order, and the min/max/sum checks. Same
kind, same message, same sample.
"""
from __future__ import annotations

import math
from array import array

import numpy as np
import pytest

from adaptive_control.nodes.validation import InputLimits, InvalidSample, JointStateValidator

J = ('j1', 'j2', 'j3')
SPECIAL = (0.0, 1.0, -1.0, 5.0, -5.0, 5.000001, 1e308, -1e308, math.inf, -math.inf, math.nan)


def _plain(names, pos, vel, eff, lim):
    """Check element by element, in the documented order (the reference)."""
    index = [list(names).index(j) for j in J]
    q = [float(pos[i]) for i in index]
    q_dot = [float(vel[i]) for i in index]
    e = [float(eff[i]) for i in index] if len(eff) else None
    for label, vals, bound in (('position', q, lim.position), ('velocity', q_dot, lim.velocity),
                               ('effort', e, lim.effort)):
        if vals is None:
            continue
        if any(not math.isfinite(v) for v in vals):
            return 'non_finite', f'non-finite {label} {vals}'
        if any(abs(v) > bound for v in vals):
            return 'limits', f'{label} {vals} beyond the limit {bound:g} (input_limits.{label})'
    return None, (q, q_dot, e)


@pytest.mark.parametrize('container', [list, lambda v: array('d', v)],
                         ids=['list', 'array_d'])
@pytest.mark.parametrize('limits', [dict(position=5.0, velocity=5.0, effort=5.0), {}])
def test_fast_paths_decide_as_the_plain_checks(limits, container):
    """Lists, and ``array('d')`` (what a ROS message's float64[] fields hold), in both orders."""
    rng = np.random.default_rng(3)
    lim = InputLimits(**limits)
    v = JointStateValidator(J, lim)
    orders = (list(J), ['j3', 'j1', 'j2'])
    for k in range(3000):
        names = orders[k % 2]
        pos, vel, eff = (list(rng.choice(SPECIAL, 3)) if rng.random() < 0.3 else
                         list(rng.normal(0.0, 3.0, 3)) for _ in range(3))
        if k % 5 == 0:
            eff = []
        kind, want = _plain(names, pos, vel, eff, lim)
        try:
            s = v.check(names, container(pos), container(vel), container(eff), k + 1)
        except InvalidSample as exc:
            assert (exc.kind, str(exc)) == (kind, want), (names, pos, vel, eff)
            continue
        assert kind is None, (names, pos, vel, eff, kind, want)
        q, q_dot, e = want
        assert s.q.dtype == s.q_dot.dtype == np.float64
        np.testing.assert_array_equal(s.q, q)
        np.testing.assert_array_equal(s.q_dot, q_dot)
        assert (s.effort is None) == (e is None)
        if e is not None:
            np.testing.assert_array_equal(s.effort, e)


@pytest.mark.parametrize('container', [list, lambda v: array('d', v)],
                         ids=['list', 'array_d'])
def test_overflowing_sum_of_finite_values_accepted(container):
    """1e308 + 1e308 overflows to inf: finite values, no limit, so accepted (slow path)."""
    v = JointStateValidator(J, InputLimits())
    s = v.check(list(J), container([1e308, 1e308, 1e308]), container([0.0] * 3), container([]),
                1)
    assert list(s.q) == [1e308] * 3
