"""
The compiled loops in ``table/kernels.py`` against the code they stand in for.

The clamp loop must give exactly what the numpy clamp gives (flags and values) for every kind of
input, and the parallel loop exactly what the serial loop gives, also when two threads look up
large batches at once (numba's default thread pool must not be entered twice).
"""

import threading

import numpy as np
import pytest

from tire_shell_ros.table import build_table, GridSpec, kernels
from tire_shell_ros.table.grid import clamp_numpy
from tire_shell_ros.tire_file import load_tire

pytestmark = pytest.mark.skipif(not kernels.available(), reason='numba not installed')


@pytest.fixture(scope='module')
def table():
    return build_table(load_tire('bias_ply_7.50x14'), 'viscous', GridSpec())


def awkward_inputs(table, n, seed):
    """Random points over and past the grid, with NaN, ±Inf, -0.0, negatives and huge values."""
    rng = np.random.default_rng(seed)
    special = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, -1.0, 1e308, -1e308, 5e-324])
    columns = []
    for lo, hi in (table.omega_range, table.deflection_range, table.pressure_range):
        span = hi - lo
        x = rng.uniform(lo - 0.2 * span - 1.0, hi + 0.2 * span, n)
        pick = rng.random(n) < 0.05
        x[pick] = rng.choice(special, pick.sum())
        columns.append(x)
    return columns


def test_clamp_loop_is_the_numpy_clamp(table):
    from tire_shell_ros.table.lookup import _INVALID, _OUT, _REVERSED
    om, H, p = awkward_inputs(table, 50_000, seed=1)
    part = table.rolling
    expected = clamp_numpy(om, H, p, part.o_min, part.o_max, part.h_min, part.h_max,
                           part.p_min, part.p_max, _REVERSED, _OUT, _INVALID)
    got = table._clamp_arrays(om, H, p)        # the compiled loop (numba is installed)
    for g, want in zip(got[:5], expected):
        np.testing.assert_array_equal(g, want)
    flags, invalid = got[3], got[4]
    # Every kind of outcome occurred, so the comparison covered them.
    assert invalid.any() and (~invalid).any()
    assert np.any(flags & _OUT) and np.any(flags & _REVERSED)


def test_parallel_loop_is_the_serial_loop(table):
    n = 3 * kernels.PARALLEL_MIN_POINTS + 17      # chunks of uneven size, a short last one
    om, H, p = awkward_inputs(table, n, seed=2)
    oc, hc, pc, _flags, invalid, _shape, _raw = table._clamp_arrays(om, H, p)
    part, scaled = table.rolling, table._scaled
    serial = np.empty((n, part.n_fields))
    serial_flags = np.empty(n, dtype=np.int64)
    kernels.run(part, scaled, oc, hc, pc, serial, serial_flags, kernel=kernels.KERNEL)
    parallel = np.empty_like(serial)
    parallel_flags = np.empty_like(serial_flags)
    kernels.run(part, scaled, oc, hc, pc, parallel, parallel_flags,
                kernel=kernels.PARALLEL_KERNEL)
    np.testing.assert_array_equal(parallel, serial)
    np.testing.assert_array_equal(parallel_flags, serial_flags)


def test_a_large_batch_equals_the_same_points_one_small_batch_at_a_time(table):
    n = kernels.PARALLEL_MIN_POINTS + 1000
    om, H, p = awkward_inputs(table, n, seed=3)
    whole = table.lookup(om, H, p)
    step = kernels.PARALLEL_MIN_POINTS // 4
    parts = [table.lookup(om[k:k + step], H[k:k + step], p[k:k + step])
             for k in range(0, n, step)]
    for name, value in whole.items():
        np.testing.assert_array_equal(value, np.concatenate([q[name] for q in parts]))


def test_two_threads_looking_up_large_batches_at_once(table):
    n = 2 * kernels.PARALLEL_MIN_POINTS
    om, H, p = awkward_inputs(table, n, seed=4)
    expected = table.lookup(om, H, p)['load_N']
    results, errors = [], []

    def work():
        try:
            for _ in range(5):
                results.append(table.lookup(om, H, p)['load_N'])
        except Exception as exc:  # any failure is reported by the assertion below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors
    assert len(results) == 15
    for r in results:
        np.testing.assert_array_equal(r, expected)


def test_structural_scalar_path_equals_its_batch_path():
    """SidedTable's one-point path (two side parts, combined) against its batch path."""
    table = build_table(load_tire('belted_7.50x14'), 'structural', GridSpec())
    rng = np.random.default_rng(6)
    om = np.r_[0.0, rng.uniform(*table.omega_range, 300)]      # Ω = 0: the rest part
    H = rng.uniform(*table.deflection_range, om.size)
    p = rng.uniform(*table.pressure_range, om.size)
    batch = table.lookup(om, H, p)
    for k in range(om.size):
        one = table.lookup(float(om[k]), float(H[k]), float(p[k]))
        for name, value in one.items():
            np.testing.assert_allclose(value, batch[name][k], rtol=1e-14, atol=0.0,
                                       err_msg=name)
