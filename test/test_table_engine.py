"""The interpolation engine on synthetic smooth functions, and lookup semantics on a table."""

import math
import pathlib

import numpy as np
import pytest

from tire_shell_ros.model import Flag
from tire_shell_ros.table import build_table, GridSpec, TireTable
from tire_shell_ros.table.grid import (
    fill_empty_no_contact,
    GridPart,
    node_deflections,
    ROWS_BELOW,
)
from tire_shell_ros.table.schema import STORED_FIELDS
from tire_shell_ros.tire_file import load_tire

H_MAX = 0.04


def onset(omega, p):
    """Return a synthetic contact onset that crosses H = 0 inside the grid (as the model's)."""
    return 0.008 - 1.2e-6 * omega**2 * (p / 1e5)


def field(omega, H, p):
    """Zero below the onset, sqrt(H - H_c) growth above it (H < 0 too), smooth in Ω and p."""
    s = np.sqrt(np.maximum(H - onset(omega, p), 0.0))
    return np.where(H >= onset(omega, p), (1.0 + 0.002 * omega) * s * (1.0 + 0.1 * p / 1e5),
                    0.0)


def synthetic_part(n_o=41, n_p=6, n_c=40):
    omega = np.linspace(0.0, 100.0, n_o)
    pressure = np.linspace(1e5, 3.5e5, n_p)
    o, p = np.meshgrid(omega, pressure, indexing='ij')
    raw = onset(o, p)
    on = np.clip(raw, 0.0, H_MAX)
    first = np.maximum(raw, -ROWS_BELOW * H_MAX)     # rows start at an onset below H = 0
    boundaries = np.stack([0 * raw, raw, raw, np.full_like(raw, H_MAX)], axis=-1)
    lower = np.stack([0 * raw, first, first], axis=-1)
    upper = np.stack([np.maximum(on - 1e-12, 0.0), on, np.full_like(raw, H_MAX)], axis=-1)
    nodes, maps = (2, 2, n_c), ('linear', 'sqrt', 'sqrt')
    H = node_deflections(boundaries, lower, upper, nodes, maps)
    f = field(o[..., None], H, p[..., None])
    # A second field that does not depend on H, like the free-wave d and b of the model.
    flat = np.broadcast_to(1.0 + 0.01 * o[..., None] + p[..., None] / 1e6, f.shape)
    values = np.stack([f, flat], axis=-1)
    flags = np.where(H < on[..., None], int(Flag.NO_CONTACT), 0).astype(np.int64)
    fill_empty_no_contact(values, flags, nodes[0])
    return GridPart(omega, pressure, boundaries, nodes, maps, values, flags)


def test_synthetic_sqrt_onset_is_interpolated_accurately():
    part = synthetic_part()
    rng = np.random.default_rng(3)
    n = 20000
    o = rng.uniform(0, 100, n)
    p = rng.uniform(1e5, 3.5e5, n)
    H = rng.uniform(0, H_MAX, n)
    values, flags = part.interpolate(*part.locate(o, H, p))
    exact = field(o, H, p)
    contact = H >= np.maximum(onset(o, p), 0.0)
    # Zero (and flagged) exactly below the onset, never a value bled in from contact nodes.
    assert np.all(values[~contact, 0] == 0.0)
    assert np.all(flags[~contact] & int(Flag.NO_CONTACT))
    rel = np.abs(values[contact, 0] - exact[contact]) / exact[contact].max()
    assert rel.max() < 2e-3
    # A field linear in Ω and p and independent of H is reproduced exactly, no-contact too.
    np.testing.assert_allclose(values[:, 1], 1.0 + 0.01 * o + p / 1e6, rtol=1e-12)


def test_plain_grid_in_h_would_not_do():
    """The same node budget uniform in H misses the sqrt onset by far more: the reason."""
    omega, H = 50.0, np.linspace(0, H_MAX, 43)
    p = 2e5
    f = field(omega, H, p)
    query = onset(omega, p) + 1e-4
    plain = np.interp(query, H, f)
    part = synthetic_part()
    mapped, _ = part.interpolate(*part.locate(np.array([omega]), np.array([query]),
                                              np.array([p])))
    exact = field(omega, query, p)
    assert abs(mapped[0, 0] - exact) < 0.01 * exact < abs(plain - exact)


def test_scalar_path_equals_vector_path():
    part = synthetic_part()
    rng = np.random.default_rng(4)
    for _ in range(300):
        o, H, p = rng.uniform(0, 100), rng.uniform(0, H_MAX), rng.uniform(1e5, 3.5e5)
        row, fl = part.point(o, H, p)
        vec, vfl = part.interpolate(*part.locate(np.array([o]), np.array([H]), np.array([p])))
        np.testing.assert_allclose(row, vec[0], rtol=1e-12, atol=1e-15)
        assert fl == vfl[0]


@pytest.fixture(scope='module')
def small_table():
    tire = load_tire('bias_ply_7.50x14')
    return build_table(tire, 'viscous', GridSpec(n_omega=21, n_pressure=4, n_contact=16))


def test_nodes_are_reproduced_exactly(small_table):
    from tire_shell_ros.model import solve
    part = small_table.rolling
    i, j = 7, 2
    omega, p = part.omega_nodes[i], part.pressure_nodes[j]
    H = np.array([0.01, 0.02, 0.03])
    sol = solve(small_table.tire, omega, H, p).as_dict()
    res = small_table.lookup(np.full(3, omega), H, np.full(3, p))
    # Between rows of one node the lookup is an interpolation; at the node's own Ω and p it
    # is within the row spacing's error, and the exact fields are exact.
    np.testing.assert_allclose(res['load_N'], sol['load_N'], rtol=5e-3)
    np.testing.assert_array_equal(res['deflection_m'], H)
    np.testing.assert_allclose(res['theta0'], sol['theta0'], rtol=1e-14)
    np.testing.assert_allclose(res['speed_mps'], sol['speed_mps'], rtol=1e-14)


def test_out_of_grid_is_clamped_and_flagged(small_table):
    lo_o, hi_o = small_table.omega_range
    h_max = small_table.deflection_range[1]
    inside = small_table.lookup(hi_o, h_max, 350e3)
    outside = small_table.lookup(hi_o * 2, h_max * 3, 1e6)
    assert not inside['flags'] & int(Flag.OUT_OF_TABLE)
    assert outside['flags'] & int(Flag.OUT_OF_TABLE)
    assert outside['load_N'] == pytest.approx(inside['load_N'], rel=1e-12)
    assert outside['omega_rad_s'] == hi_o and outside['deflection_m'] == h_max
    low = small_table.lookup(10.0, 0.02, 50e3)
    assert low['flags'] & int(Flag.OUT_OF_TABLE) and low['pressure_Pa'] == 100e3


def test_nan_and_negative_inputs(small_table):
    res = small_table.lookup(np.array([np.nan, 10.0, 10.0, -10.0]),
                             np.array([0.02, -0.01, 0.02, 0.02]),
                             np.array([2e5, 2e5, np.inf, 2e5]))
    assert np.all(np.isnan(res['load_N'][:3]))
    assert np.all(res['flags'][:3] == int(Flag.INPUT_INVALID))
    assert res['flags'][3] & int(Flag.REVERSED_ROTATION)
    forward = small_table.lookup(10.0, 0.02, 2e5)
    assert res['load_N'][3] == pytest.approx(forward['load_N'], rel=1e-12)
    scalar = small_table.lookup(float('nan'), 0.02, 2e5)
    assert math.isnan(scalar['load_N']) and scalar['flags'] == int(Flag.INPUT_INVALID)


def test_broadcast_shapes_and_fields(small_table):
    omega = np.linspace(0, 150, 5)[:, None]
    H = np.linspace(0, 0.04, 3)[None, :]
    res = small_table.lookup(omega, H, 2e5)
    assert set(res) == set(STORED_FIELDS) | {'omega_rad_s', 'speed_mps', 'deflection_m',
                                             'pressure_Pa', 'theta0', 'flags'}
    assert all(np.shape(v) == (5, 3) for v in res.values())
    assert res['flags'].dtype == np.int64
    one = small_table.lookup(float(omega[2, 0]), float(H[0, 1]), 2e5)
    assert one['load_N'] == pytest.approx(res['load_N'][2, 1], rel=1e-12)


def test_flags_are_or_of_cell_corners_not_interpolated(small_table):
    part = small_table.rolling
    res = small_table.lookup(np.array([0.0, 5.0]), np.array([0.0, 0.0]), np.array([2e5, 2e5]))
    # Below the onset: no contact, load exactly 0.
    assert np.all(res['flags'] & int(Flag.NO_CONTACT))
    assert np.all(res['load_N'] == 0.0)
    # A cell spanning a speed where a flag switches carries it over the whole cell.
    crit = (part.flags & int(Flag.PAST_CRITICAL_SPEED)).any(axis=(1, 2))
    first = int(np.argmax(crit))
    omega = 0.5 * (part.omega_nodes[first - 1] + part.omega_nodes[first])
    assert small_table.lookup(omega, 0.02, 2e5)['flags'] & int(Flag.PAST_CRITICAL_SPEED)


def test_inverse_lookup_round_trip(small_table):
    omega = np.array([0.0, 30.0, 82.0, 150.0])
    p = np.array([1e5, 165474.0, 2.5e5, 3.5e5])
    H = np.array([0.012, 0.02, 0.03, 0.025])
    load = small_table.lookup(omega, H, p)['load_N']
    back, flags = small_table.deflection_for_load(load, omega, p, return_flags=True)
    np.testing.assert_allclose(back, H, rtol=0, atol=1e-9)
    assert np.all(flags == 0)
    # Monotone: more load, more deflection.
    loads = np.linspace(500, 5000, 10)
    deflections = small_table.deflection_for_load(loads, 50.0, 2e5)
    assert np.all(np.diff(deflections) > 0)
    none, fl = small_table.deflection_for_load(np.array([0.0, 1e9]), 50.0, 2e5,
                                               return_flags=True)
    assert fl[0] & int(Flag.NO_CONTACT)
    assert fl[1] & int(Flag.OUT_OF_TABLE) and none[1] == small_table.deflection_range[1]


def test_table_object_round_trips_through_a_file(small_table, tmp_path):
    path = tmp_path / 't.npz'
    small_table.save(path)
    again = TireTable.load(path, tire=small_table.tire, loss_law='viscous')
    a = small_table.lookup(np.array([12.0, 99.0]), np.array([0.01, 0.03]), 2e5)
    b = again.lookup(np.array([12.0, 99.0]), np.array([0.01, 0.03]), 2e5)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_compiled_loop_numpy_path_and_python_loop_agree(small_table):
    from tire_shell_ros.table import kernels
    part = small_table.rolling
    rng = np.random.default_rng(5)
    n = 400
    o = rng.uniform(*small_table.omega_range, n)
    H = rng.uniform(*small_table.deflection_range, n)
    p = rng.uniform(*small_table.pressure_range, n)
    scaled = small_table._scaled
    plain = np.empty((n, part.n_fields))
    plain_flags = np.empty(n, dtype=np.int64)
    kernels.run(part, scaled, o, H, p, plain, plain_flags, kernel=kernels._lookup_loop)
    numpy_values, numpy_flags = part.interpolate(*part.locate(o, H, p))
    numpy_values[:, scaled] *= p[:, None]
    np.testing.assert_allclose(plain, numpy_values, rtol=1e-11, atol=1e-12)
    np.testing.assert_array_equal(plain_flags, numpy_flags)
    if kernels.available():
        compiled = np.empty_like(plain)
        compiled_flags = np.empty_like(plain_flags)
        kernels.run(part, scaled, o, H, p, compiled, compiled_flags)
        np.testing.assert_allclose(compiled, plain, rtol=1e-12, atol=1e-13)
        np.testing.assert_array_equal(compiled_flags, plain_flags)


def test_the_cache_key_follows_the_builder(monkeypatch):
    """A changed builder (build.py, grid.py, side_roots.py) never reuses a cached table."""
    from tire_shell_ros.table import cache, schema

    tire = load_tire('bias_ply_7.50x14')
    before = cache.cache_key(tire, 'viscous', GridSpec())
    assert len(schema.builder_version()) == 16
    for name in schema.BUILDER_MODULES:     # each is a module of the table package
        assert (pathlib.Path(schema.__file__).parent / name).is_file(), name
    monkeypatch.setattr(cache, 'builder_version', lambda: '0' * 16)
    assert cache.cache_key(tire, 'viscous', GridSpec()) != before
