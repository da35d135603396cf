"""``CommonGains.from_params`` checks its values by their table, ``COMMON_PARAMETERS``.

A bad gain gets the message the controller's schema gives for it, whether a node or an
offline tool (simulate, a study, ``bag rerun``) builds the law.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from adaptive_control.config.controller import SCHEMA
from adaptive_control.config.files import merged_params
from adaptive_control.laws.base import CommonGains

BAD = [
    ('K_p', [150.0], "parameter 'K_p': expected 2 values (one per joint), got 1"),
    ('K_p', [150.0, 0.0], "parameter 'K_p': must be > 0, got 0.0"),
    ('K_p', [150.0, True], "parameter 'K_p': expected a list of numbers, got [150.0, True]"),
    ('Lambda', [13.34, math.nan], "parameter 'Lambda': value nan is not finite"),
    ('Lambda', 'fast', "parameter 'Lambda': expected a list of numbers, got 'fast'"),
    ('gamma0', [0.1] * 8, "parameter 'gamma0': expected 9 values (one per model parameter), "
     'got 8'),
    ('gamma0', [0.1] * 8 + [-0.1], "parameter 'gamma0': must be > 0, got -0.1"),
    ('theta_hat0', [0.0] * 10, "parameter 'theta_hat0': expected 9 values (one per model "
     'parameter), got 10'),
    ('bounds.m', [0.0] * 8 + [math.inf], "parameter 'bounds.m': value inf is not finite"),
    ('bounds.M', ['x'] * 9, "parameter 'bounds.M': expected a list of numbers, got ['x', 'x', "
     "'x', 'x', 'x', 'x', 'x', 'x', 'x']"),
]


@pytest.fixture(scope='module')
def params():
    return dict(merged_params())


@pytest.mark.parametrize('key, value, message', BAD)
def test_a_bad_value_gets_the_schemas_message(params, key, value, message):
    bad = {**params, key: value}
    with pytest.raises(ValueError) as offline:
        CommonGains.from_params(bad)
    assert str(offline.value) == message
    with pytest.raises(ValueError) as node:
        SCHEMA.check(bad, [key])
    assert str(node.value) == message


def test_numbers_and_arrays_are_taken_as_in_the_node(params):
    """One number for an array is repeated; a numpy array is read as its values."""
    c = CommonGains.from_params({**params, 'gamma0': 0.5, 'K_p': np.array([3.0, 4.0]),
                                 'theta_hat0': np.zeros(9)})
    assert c.gamma0.tolist() == [0.5] * 9 and c.K_p.tolist() == [3.0, 4.0]
    assert c.theta_hat0.tolist() == [0.0] * 9


def test_the_cross_field_checks_stay(params):
    with pytest.raises(ValueError, match=r"parameter 'bounds.m': m\[0\] = 1.0 > M\[0\]"):
        CommonGains.from_params({**params, 'bounds.m': [1.0] + [0.0] * 8,
                                 'bounds.M': [0.5] + [1.0] * 8})
    no_gain = {k: v for k, v in params.items() if k != 'K_p'}
    with pytest.raises(ValueError, match=r"'K_p': missing \(neither K_p nor bandwidth.K_p"):
        CommonGains.from_params(no_gain)
