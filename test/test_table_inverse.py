"""
The table's inverse, ``TireTable.deflection_for_load`` (issue 13): the compiled Newton.

For both shipped tires and both loss laws (the structural law's ``SidedTable`` adds two side
parts and switches branch at H_k): looking the answer up gives the requested load back within
the issue's bound, 0.1 % of the load or 1 N, on random points and on points crowded near the
contact onset and near the table's largest load; the answers and flags are the 48-step numpy
bisection's (``_deflection_for_load_bisection``, today's method), the deflections to four
bisection widths (the deflection range / 2^46, ~6e-16 m), for ordinary and awkward inputs;
scalars, 0-d arrays and broadcast arrays agree; threads do not disturb each other; and a point
costs a handful of load evaluations, not the bisection's 50.
"""

import collections
import threading
import warnings

import numpy as np
import pytest

from tire_shell_ros.model.flags import Flag
from tire_shell_ros.table import default_table, inverse_kernel
from tire_shell_ros.table.lookup import make_table

pytestmark = pytest.mark.skipif(not inverse_kernel.available(), reason='numba not installed')

TABLES = [(tire, law) for tire in ('bias_ply_7.50x14', 'belted_7.50x14')
          for law in ('viscous', 'structural', 'combined')]
KINDS = ('random', 'onset', 'largest')
# Every flag the inverse itself sets; anything else would be a cell flag leaking in.
INVERSE_FLAGS = int(Flag.NO_CONTACT | Flag.OUT_OF_TABLE | Flag.INPUT_INVALID
                    | Flag.REVERSED_ROTATION)


@pytest.fixture(scope='module', params=TABLES, ids=['-'.join(t) for t in TABLES])
def table(request):
    return default_table(*request.param)


def agreement_m(table):
    """Return four bisection widths of this table's deflection range [m]."""
    low, high = table.deflection_range
    return (high - low) * 2.0**-46


def operating_points(table, n, seed):
    """(Ω, p0) over the whole grid, 5 % of them at Ω = 0 exactly (the rest part, if any)."""
    rng = np.random.default_rng(seed)
    omega = rng.uniform(*table.omega_range, n)
    omega[rng.random(n) < 0.05] = 0.0
    return omega, rng.uniform(*table.pressure_range, n), rng


def reach(table, omega, pressure):
    """Return the smallest load with contact (at the onset), the load at the largest H."""
    onset = np.minimum(table.onset_deflection(omega, pressure), table.deflection_range[1])
    smallest = table.lookup(omega, onset, pressure)['load_N']
    largest = table.lookup(omega, table.deflection_range[1], pressure)['load_N']
    return smallest, largest


def loads(kind, smallest, largest, rng):
    """Return loads in (smallest, largest]: uniform, or 1e-12..1e-1 of the range off an end."""
    span = largest - smallest
    if kind == 'random':
        return smallest + span * rng.uniform(1e-9, 1.0, smallest.size)
    crowd = span * 10.0**rng.uniform(-12.0, -1.0, smallest.size)
    return smallest + crowd if kind == 'onset' else largest - crowd


def awkward_points(table, n, seed):
    """Return loads, speeds, pressures over and past the table, with NaN, ±Inf, ±0, extremes."""
    rng = np.random.default_rng(seed)
    omega, pressure, _rng = operating_points(table, n, seed)
    smallest, largest = reach(table, omega, pressure)
    load = smallest + (largest - smallest) * rng.uniform(-0.2, 1.2, n)
    special = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, -1.0, 1e308, -1e308, 5e-324])
    for column, scale in ((load, 1.0), (omega, table.omega_range[1]),
                          (pressure, table.pressure_range[1])):
        pick = rng.random(n) < 0.1
        column[pick] = rng.choice(special, pick.sum())
        far = rng.random(n) < 0.05
        column[far] = rng.uniform(-0.5, 1.5, far.sum()) * scale
    return load, omega, pressure


@pytest.mark.parametrize('kind', KINDS)
def test_lookup_at_the_answer_carries_the_load(table, kind):
    omega, pressure, rng = operating_points(table, 40_000, seed=KINDS.index(kind))
    smallest, largest = reach(table, omega, pressure)
    target = loads(kind, smallest, largest, rng)
    # Where the table reaches (a load <= 0 is no contact: the structural law's onset load is
    # 0 to within the interpolation's ~1e-7 N, either side).
    inside = (target > smallest) & (target <= largest) & (target > 0.0)
    assert inside.mean() > 0.95, 'the sample must be where the table reaches'
    deflection, flags = table.deflection_for_load(target, omega, pressure, return_flags=True)
    assert np.all(flags[inside] == 0)
    back = table.lookup(omega, deflection, pressure)
    error = np.abs(back['load_N'] - target)[inside]
    bound = np.maximum(1e-3 * target[inside], 1.0)
    assert np.all(error <= bound), (error.max(), target[inside][np.argmax(error / bound)])
    assert np.all(back['flags'][inside] & int(Flag.OUT_OF_TABLE) == 0)


@pytest.mark.parametrize('kind', KINDS)
def test_same_answers_as_the_bisection(table, kind):
    omega, pressure, rng = operating_points(table, 4000, seed=10 + KINDS.index(kind))
    smallest, largest = reach(table, omega, pressure)
    target = loads(kind, smallest, largest, rng)
    new, new_flags = table.deflection_for_load(target, omega, pressure, return_flags=True)
    old, old_flags = table._deflection_for_load_bisection(target, omega, pressure,
                                                          return_flags=True)
    np.testing.assert_array_equal(new_flags, old_flags)
    np.testing.assert_allclose(new, old, rtol=0.0, atol=agreement_m(table))


def test_awkward_inputs_get_the_bisections_answers_and_flags(table):
    load, omega, pressure = awkward_points(table, 20_000, seed=3)
    with np.errstate(over='raise', invalid='raise', divide='raise'):
        new, new_flags = table.deflection_for_load(load, omega, pressure, return_flags=True)
    old, old_flags = table._deflection_for_load_bisection(load, omega, pressure,
                                                          return_flags=True)
    np.testing.assert_array_equal(new_flags, old_flags)
    np.testing.assert_allclose(new, old, rtol=0.0, atol=agreement_m(table))
    # Every outcome occurred, so the comparison covered it.
    invalid = (new_flags & int(Flag.INPUT_INVALID)) != 0
    assert np.all(np.isnan(new) == invalid) and invalid.any()
    for flag in (Flag.NO_CONTACT, Flag.OUT_OF_TABLE, Flag.REVERSED_ROTATION):
        assert np.any(new_flags & int(flag)), flag
    assert np.any(new_flags == 0)
    assert np.all(new_flags & ~INVERSE_FLAGS == 0)
    valid = ~invalid
    low, high = table.deflection_range
    assert np.all((new[valid] >= low) & (new[valid] <= high))


def test_ends_of_the_table(table):
    omega, pressure = 40.0, 2.0e5
    onset = float(table.onset_deflection(omega, pressure))
    h_max = table.deflection_range[1]
    largest = float(table.lookup(omega, h_max, pressure)['load_N'])
    none, no_flags = table.deflection_for_load(0.0, omega, pressure, return_flags=True)
    assert none == onset and no_flags == int(Flag.NO_CONTACT)
    full, full_flags = table.deflection_for_load(largest, omega, pressure, return_flags=True)
    assert full_flags == 0 and full == pytest.approx(h_max, abs=agreement_m(table))
    past, past_flags = table.deflection_for_load(np.nextafter(largest, np.inf), omega,
                                                 pressure, return_flags=True)
    assert past == h_max and past_flags == int(Flag.OUT_OF_TABLE)
    clamped, clamped_flags = table.deflection_for_load(1000.0, -1e6, 1e9, return_flags=True)
    assert clamped_flags & int(Flag.OUT_OF_TABLE | Flag.REVERSED_ROTATION) == int(
        Flag.OUT_OF_TABLE | Flag.REVERSED_ROTATION)
    bad, bad_flags = table.deflection_for_load(1000.0, omega, -1.0, return_flags=True)
    assert np.isnan(bad) and bad_flags == int(Flag.INPUT_INVALID)


@pytest.mark.parametrize('kind', ['py', 'np', 'array'])
def test_scalar_points_are_the_batch_bit_for_bit(table, kind):
    load, omega, pressure = awkward_points(table, 300, seed=4)
    batch, batch_flags = table.deflection_for_load(load, omega, pressure, return_flags=True)
    convert = {'py': float, 'np': np.float64, 'array': np.array}[kind]
    for i in range(load.size):
        one, flags = table.deflection_for_load(convert(load[i]), convert(omega[i]),
                                               convert(pressure[i]), return_flags=True)
        # As before: 0-d arrays for a scalar point.
        assert one.shape == () and one.dtype == np.float64
        assert flags.shape == () and flags.dtype == np.int64
        np.testing.assert_array_equal(one, batch[i])
        assert flags == batch_flags[i]
        np.testing.assert_array_equal(
            table.deflection_for_load(convert(load[i]), convert(omega[i]),
                                      convert(pressure[i])), one)


def test_broadcasting_and_default_pressure(table):
    load = np.array([[500.0], [2000.0], [4000.0]])
    omega = np.array([0.0, 20.0, 80.0, 150.0])
    with warnings.catch_warnings():
        # No warning from numba inspecting a broadcast view, none for read-only inputs.
        warnings.simplefilter('error')
        grid, flags = table.deflection_for_load(load, omega, return_flags=True)
        frozen = omega.copy()
        frozen.flags.writeable = False
        np.testing.assert_array_equal(table.deflection_for_load(load, frozen), grid)
        np.testing.assert_array_equal(
            table.deflection_for_load(np.broadcast_to(load, (3, 4)), list(omega)), grid)
    assert grid.shape == flags.shape == (3, 4)
    p0 = table.tire.inflation_pressure_Pa
    for i in range(3):
        for j in range(4):
            assert grid[i, j] == table.deflection_for_load(float(load[i, 0]), float(omega[j]),
                                                           p0)
    assert table.deflection_for_load([], 10.0).shape == (0,)
    assert table.deflection_for_load(np.zeros((2, 0)), 10.0, return_flags=True)[1].shape == (
        2, 0)
    # More load, more deflection.
    largest = float(table.lookup(60.0, table.deflection_range[1])['load_N'])
    more = table.deflection_for_load(np.linspace(500, 0.99 * largest, 50), 60.0)
    assert np.all(np.diff(more) > 0)


def test_iterations_set_the_width(table):
    omega, pressure, rng = operating_points(table, 2000, seed=5)
    smallest, largest = reach(table, omega, pressure)
    target = loads('random', smallest, largest, rng)
    fine = table.deflection_for_load(target, omega, pressure)
    low, high = table.deflection_range
    # Out of range counts are clamped (0..inverse_kernel.MAX_ITERATIONS), never an error.
    for huge in (10**30, inverse_kernel.MAX_ITERATIONS + 1):
        np.testing.assert_allclose(table.deflection_for_load(target, omega, pressure,
                                                             iterations=huge),
                                   fine, rtol=0.0, atol=agreement_m(table))
    assert table.deflection_for_load(2000.0, 40.0, iterations=-3) == table.deflection_for_load(
        2000.0, 40.0, iterations=0)
    for steps in (0, 8, 20):
        coarse, flags = table.deflection_for_load(target, omega, pressure, return_flags=True,
                                                  iterations=steps)
        assert np.all(flags == 0)
        assert np.all(np.abs(coarse - fine) <= (high - low) * 2.0**-steps)


def test_threads_and_a_table_packed_by_two_at_once(table):
    load, omega, pressure = awkward_points(table, 3 * inverse_kernel.PARALLEL_MIN_POINTS + 7,
                                           seed=6)
    expected = table.deflection_for_load(load, omega, pressure, return_flags=True)
    # A table made as a reload makes it, packed for the inverse by whichever thread is first.
    fresh = make_table(table.header, table.tire, getattr(table, 'parts', None) or {
        'rolling': table.rolling, **({'rest': table.rest} if table.rest is not None else {})})
    results, errors = [], []
    barrier = threading.Barrier(3)

    def batch(subject):
        try:
            barrier.wait()
            for _ in range(3):
                results.append(subject.deflection_for_load(load, omega, pressure,
                                                           return_flags=True))
        except Exception as exc:  # reported below, from the main thread
            errors.append(exc)

    def points(subject):
        try:
            barrier.wait()
            for i in range(0, load.size, 97):
                h, f = subject.deflection_for_load(float(load[i]), float(omega[i]),
                                                   float(pressure[i]), return_flags=True)
                assert f == expected[1][i]
                np.testing.assert_array_equal(h, expected[0][i])
        except Exception as exc:  # reported below, from the main thread
            errors.append(exc)

    workers = [threading.Thread(target=batch, args=(fresh,)),
               threading.Thread(target=batch, args=(table,)),
               threading.Thread(target=points, args=(fresh,))]
    for w in workers:
        w.start()
    for w in workers:
        w.join(timeout=120)
    assert not errors, errors
    assert len(results) == 6
    for h, f in results:
        np.testing.assert_array_equal(h, expected[0])
        np.testing.assert_array_equal(f, expected[1])


def test_without_numba_the_bisection_answers(table, monkeypatch):
    load, omega, pressure = awkward_points(table, 500, seed=7)
    old = table._deflection_for_load_bisection(load, omega, pressure, return_flags=True)
    monkeypatch.setattr(inverse_kernel, 'SOLVE_ONE', None)
    for got, want in zip(table.deflection_for_load(load, omega, pressure, return_flags=True),
                         old):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(table.deflection_for_load(float(load[0]), 50.0),
                                  table._deflection_for_load_bisection(float(load[0]), 50.0))


def test_a_point_costs_a_handful_of_load_evaluations(table, monkeypatch):
    """The same solver run as Python with its load evaluations counted: 3 to 8 on these tables."""
    table.deflection_for_load(1000.0, 50.0)   # compiled before the patch below
    packed = table._inverse_tables()
    counts = collections.Counter()
    calls = [0]
    load_fn = inverse_kernel._load

    def counted(*args):
        calls[0] += 1
        return load_fn(*args)

    monkeypatch.setattr(inverse_kernel, '_load', counted)
    cf, ci = inverse_kernel._work(packed.hi)
    for kind in KINDS:
        omega, pressure, rng = operating_points(table, 150, seed=20 + KINDS.index(kind))
        smallest, largest = reach(table, omega, pressure)
        target = loads(kind, smallest, largest, rng)
        for i in range(target.size):
            calls[0] = 0
            inverse_kernel._solve_point(target[i], omega[i], pressure[i], 48,
                                        *packed.arrays(), cf, ci)
            counts[calls[0]] += 1
    evaluations = np.array(list(counts.elements()))
    # At least the bracket's two ends (so the count did count), at most 10 in all.
    assert evaluations.min() >= 2 and evaluations.max() <= 10, counts
    assert evaluations.mean() <= 6.5, counts
