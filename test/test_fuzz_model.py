"""Fuzzing the model API with any floats (issue 8): never an exception, never an unflagged NaN."""

from hypothesis import given, settings, strategies as st
import numpy as np

from tire_shell_ros.model import deflection_for_load, Flag, solve
from tire_shell_ros.tire_file import load_tire

TIRES = [load_tire('bias_ply_7.50x14'), load_tire('belted_7.50x14')]
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
# Flags under which a NaN output is expected and announced.
EXPLAINS_NAN = Flag.INPUT_INVALID | Flag.EDGE_NOT_FOUND | Flag.SHELL_UNSTABLE


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(TIRES), st.sampled_from(['viscous', 'structural']),
       st.lists(st.tuples(any_float, any_float, any_float), min_size=1, max_size=8),
       st.booleans())
def test_solve_never_raises_and_flags_every_nan(tire, loss, points, include_shear):
    omega, deflection, pressure = (np.array(column) for column in zip(*points))
    with np.errstate(all='ignore'):     # the inputs themselves may overflow (1e308**2)
        sol = solve(tire, omega, deflection, pressure, loss=loss, include_shear=include_shear)
    flags = sol.flags
    for name in ('load_N', 'drag_N', 'theta_fwd', 'theta_aft', 'max_pressure_Pa'):
        values = getattr(sol, name)
        unexplained = np.isnan(values) & ((flags & int(EXPLAINS_NAN)) == 0)
        assert not np.any(unexplained), (name, omega, deflection, pressure)
        assert not np.any(np.isinf(values)), name
    finite_inputs = np.isfinite(omega) & np.isfinite(deflection) & np.isfinite(pressure)
    assert np.all((flags[~finite_inputs] & int(Flag.INPUT_INVALID)) != 0)
    good = (flags & int(EXPLAINS_NAN)) == 0
    if not include_shear:
        assert np.all(sol.load_N[good] >= 0.0)
        return
    # With the edge shear terms Q_F, Q_A (Eqs. 49-52) the load is the patch's (>= 0) plus
    # them, and they can outweigh it (README, "Shear mismatch": thousands of newtons); e.g.
    # H = 0.125 m at p0 = 0 gives -1830 N. So: the patch part is >= 0 and the sum adds up.
    with np.errstate(all='ignore'):
        patch = solve(tire, omega, deflection, pressure, loss=loss, include_shear=False)
    assert np.all(patch.load_N[good] >= 0.0)
    with np.errstate(all='ignore'):
        total = patch.load_N + sol.shear_fwd_N + sol.shear_aft_N
    np.testing.assert_allclose(sol.load_N[good], total[good], rtol=1e-12, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(TIRES), any_float, any_float, any_float)
def test_inverse_never_raises(tire, load, omega, pressure):
    with np.errstate(all='ignore'):
        result = deflection_for_load(tire, load, omega, pressure)
    assert result.shape == ()
    assert np.isnan(result) or 0.0 <= float(result) < tire.outer_radius_m
