"""
The node's entry point, ``TireTable.lookup_values`` (``table/point_kernel.py``), against lookup.

For both shipped tires and both loss laws, and a one-part table with a rest part: every value
and the flags are the scalar ``lookup``'s, bit for bit, as plain Python floats and an int, for
ordinary and awkward inputs (NaN, ±Inf, -0.0, negative, far outside the table, the grid's
corners); the vector ``lookup`` agrees as it agrees with the scalar one; and the compiled
whole-point loops (one part; a SidedTable's sides on either branch) give what the stepwise
path (the one without numba) gives.
"""

import math
import struct

import numpy as np
import pytest

from tire_shell_ros.table import default_table, point_kernel
from tire_shell_ros.table.lookup import TireTable

TABLES = [(tire, law) for tire in ('bias_ply_7.50x14', 'belted_7.50x14')
          for law in ('viscous', 'structural', 'combined')]


def _bits(value):
    return struct.pack('<d', float(value))


@pytest.fixture(scope='module', params=TABLES, ids=['-'.join(t) for t in TABLES])
def table(request):
    return default_table(*request.param)


@pytest.fixture(scope='module')
def rest_table():
    """Return a one-part TireTable with a rest part: a structural table's forward part, rest."""
    sided = default_table('bias_ply_7.50x14', 'structural')
    assert sided.rest is not None
    return TireTable(sided.header, sided.tire, {'rolling': sided.parts['fwd_inner'],
                                                'rest': sided.rest})


def points(table, n, seed):
    """Random points over and past the grid, its corners, and awkward values, as floats."""
    rng = np.random.default_rng(seed)
    special = [math.nan, math.inf, -math.inf, -0.0, 0.0, -1.0, 1e308, -1e308, 5e-324]
    ranges = (table.omega_range, table.deflection_range, table.pressure_range)
    columns = []
    for lo, hi in ranges:
        span = hi - lo
        x = rng.uniform(lo - 0.2 * span - 1.0, hi + 0.2 * span, n)
        pick = rng.random(n) < 0.05
        x[pick] = rng.choice(special, pick.sum())
        columns.append(x.tolist())
    result = list(zip(*columns))
    corners = [(o, h, p) for o in ranges[0] for h in ranges[1] for p in ranges[2]]
    inside = [(0.5 * sum(ranges[0]), 0.5 * sum(ranges[1]), 0.5 * sum(ranges[2]))]
    at_rest = [(0.0, 0.5 * sum(ranges[1]), ranges[2][0]), (-0.0, ranges[1][1], ranges[2][1])]
    return result + corners + inside + at_rest


def _assert_same(table, point, values, flags, reference):
    assert type(flags) is int, point
    assert all(type(v) is float for v in values), point
    assert len(values) == len(table.value_fields), point
    assert flags == int(reference['flags']), point
    for name, value in zip(table.value_fields, values):
        assert _bits(value) == _bits(reference[name]), (name, point, value, reference[name])


def test_lookup_values_is_the_scalar_lookup(table):
    for point in points(table, 3000, seed=1):
        values, flags = table.lookup_values(*point)
        _assert_same(table, point, values, flags, table.lookup(*point))


def test_lookup_values_with_a_rest_part(rest_table):
    checked_rest = 0
    for point in points(rest_table, 1000, seed=2):
        values, flags = rest_table.lookup_values(*point)
        _assert_same(rest_table, point, values, flags, rest_table.lookup(*point))
        checked_rest += point[0] == 0.0
    assert checked_rest  # the rest part answered some points


def test_lookup_values_agrees_with_the_vector_lookup(table):
    pts = points(table, 2000, seed=3)
    vector = table.lookup(*(np.array(column) for column in zip(*pts)))
    for k, point in enumerate(pts):
        values, flags = table.lookup_values(*point)
        assert flags == int(vector['flags'][k]), point
        # As the scalar lookup agrees with it (test_fuzz_callbacks): equal, -0.0 == 0.0.
        np.testing.assert_array_equal(values, [vector[name][k] for name in table.value_fields],
                                      err_msg=str(point))


@pytest.mark.skipif(not point_kernel.available(), reason='numba not installed')
def test_compiled_point_is_the_stepwise_path(table):
    below_kink = 0
    for point in points(table, 3000, seed=4):
        values, flags = point_kernel.lookup_values(table, *point)
        stepwise, stepwise_flags = point_kernel.lookup_values_stepwise(table, *point)
        assert flags == stepwise_flags, point
        assert [_bits(v) for v in values] == [_bits(v) for v in stepwise], point
        if hasattr(table, 'kink_deflection') and flags != point_kernel._INVALID:
            below_kink += values[-2] < table.kink_deflection(values[-3], values[-1])
    # A SidedTable's points took both branches (outer parts below H_k, inner above).
    assert below_kink or not hasattr(table, 'kink_deflection')
