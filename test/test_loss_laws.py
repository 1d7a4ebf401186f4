"""
Loss laws as plug-ins (issue 15): registry, tire files, combined law, failing laws, tables.

The registry and its refusals, tire files naming a law, the combined law, laws that fail at
some points, and the combined law's table. A plug-in installed as a package is tested in
``test_loss_law_plugin.py``; here laws are ``LossLaw`` subclasses passed to ``solve``
directly (the model takes a law object as it takes a name), so no entry point is involved.
"""

import json
import pathlib
import struct
import subprocess
import sys

import numpy as np
import pytest
import yaml

from tire_shell_ros.model import (
    COMBINED,
    Flag,
    law_for,
    LossLawError,
    registered_names,
    solve,
    STRUCTURAL,
    VISCOUS,
)
from tire_shell_ros.model.loss_laws import LossLaw, ViscousLaw
from tire_shell_ros.model.loss_registry import check_name, law_class
from tire_shell_ros.table import (
    bisection,
    build_table,
    cache_path,
    GridSpec,
    inverse_kernel,
    point_kernel,
)
from tire_shell_ros.tire_file import load_tire, tire_from_dict, tire_to_dict, TireFileError

BIAS = load_tire('bias_ply_7.50x14')
BELTED = load_tire('belted_7.50x14')
OMEGA = np.array([0.0, 1e-3, 20.0, 60.0, 110.0, 160.0])
H = np.array([0.0, 0.004, 0.012, 0.02, 0.03, 0.05])


def test_the_shipped_laws_are_registered_by_name():
    assert registered_names()[:3] == [VISCOUS, STRUCTURAL, COMBINED]
    assert law_class(COMBINED).kinked and law_class(COMBINED).jumps_at_rest
    assert not law_class(VISCOUS).kinked and law_class(VISCOUS).shape_proportional


@pytest.mark.parametrize('name, words', [
    ('os:system', 'looks like a module or file path'),
    ('pkg.module.Law', 'looks like a module or file path'),
    ('../evil', 'looks like a module or file path'),
    ('C:\\law', 'looks like a module or file path'),
    ('', 'is not a law name'),
    ('1law', 'is not a law name'),
    ('x' * 65, 'is not a law name'),
    ('sticky', "'sticky' is not registered: the laws installed are viscous, structural"),
])
def test_a_law_name_that_is_no_registered_name_is_refused(name, words):
    with pytest.raises(LossLawError, match=None) as caught:
        law_class(name)
    assert words in str(caught.value)


def test_check_name_accepts_plain_identifiers():
    for name in ('viscous', 'speed_viscous', 'my-law2'):
        assert check_name(name) == name


def document(**loss):
    doc = tire_to_dict(BIAS)
    doc['loss'].update(loss)
    return doc


def test_a_tire_file_naming_a_module_path_is_refused_naming_file_and_law():
    for name in ('tire_shell_ros.model.loss_laws:ViscousLaw', 'os.system', 'a/b'):
        with pytest.raises(TireFileError) as caught:
            tire_from_dict(document(law=name), source='/data/hostile.yaml')
        text = str(caught.value)
        assert 'hostile.yaml' in text and name in text and 'module or file path' in text


def test_a_tire_file_names_a_shipped_law_and_old_files_keep_working():
    assert BIAS.loss_law == '' and BIAS.loss_parameters == ()
    assert law_for(BIAS).name == VISCOUS
    tire = tire_from_dict(document(law='combined'), source='c.yaml')
    assert tire.loss_law == COMBINED and law_for(tire).name == COMBINED
    # Round trip: the law is written back; the defaults stay the old file's shape.
    assert tire_from_dict(tire_to_dict(tire)) == tire
    assert 'law' not in tire_to_dict(BIAS)['loss']
    # An explicit choice wins over the file's law.
    assert law_for(tire, VISCOUS).name == VISCOUS
    sol = solve(tire, 60.0, 0.02)
    assert float(sol.drag_N) == float(solve(BIAS, 60.0, 0.02, loss=COMBINED).drag_N)


def test_unknown_keys_in_the_loss_section_are_still_refused():
    with pytest.raises(TireFileError, match='unknown field'):
        tire_from_dict(document(speed_coefficient_s_m=0.1), source='x.yaml')
    with pytest.raises(TireFileError, match='unknown field'):
        tire_from_dict(document(law='viscous', speed_coefficient_s_m=0.1), source='x.yaml')


def test_the_cache_key_follows_the_law():
    combined = tire_from_dict(document(law='combined'), source='c.yaml')
    assert cache_path(BIAS) != cache_path(combined)
    assert cache_path(combined) == cache_path(BIAS, COMBINED).with_name(
        cache_path(combined).name)
    assert '-combined-' in cache_path(combined).name


def test_combined_law_is_viscous_without_g_and_structural_without_c_bar():
    o, h = np.meshgrid(OMEGA, H)
    fields = ('theta_fwd', 'theta_aft', 'load_N', 'drag_N', 'max_pressure_Pa', 'decay_d',
              'decay_d_aft', 'wavenumber_fwd', 'wavenumber_aft', 'CWA', 'flags')
    for tire in (BIAS, BELTED):
        pairs = ((tire.replace(structural_g=0.0), VISCOUS),
                 (tire.replace(viscous_c_bar=0.0), STRUCTURAL))
        for reduced, other in pairs:
            got = solve(reduced, o, h, loss=COMBINED).as_dict()
            ref = solve(reduced, o, h, loss=other).as_dict()
            for field in fields:
                np.testing.assert_allclose(got[field], ref[field], rtol=1e-12, atol=1e-15,
                                           err_msg=f'{tire.name} {other} {field}')


def test_combined_law_drags_more_than_either_alone_when_rolling():
    for tire in (BIAS, BELTED):
        omega = np.linspace(5.0, 150.0, 30)
        combined = solve(tire, omega, 0.025, loss=COMBINED).drag_N
        for other in (VISCOUS, STRUCTURAL):
            assert np.all(combined > solve(tire, omega, 0.025, loss=other).drag_N)
        # At rest both losses vanish: the shell is symmetric, no drag.
        assert float(solve(tire, 0.0, 0.025, loss=COMBINED).drag_N) == 0.0


class RaisingLaw(ViscousLaw):
    """Viscous, but raises for any point faster than 100 rad/s (a user's bug)."""

    name = 'raising'

    def coefficients(self, omega_rad_s, groups):
        if np.any(np.asarray(omega_rad_s) > 100.0):
            raise RuntimeError('no data above 100 rad/s')
        return super().coefficients(omega_rad_s, groups)


class NanLaw(ViscousLaw):
    """Viscous, but its damping term is NaN wherever the shell is deflected past θ0 = 0.3."""

    name = 'nan_law'

    def patch_term(self, coeffs, z0, z1, side, z2=None):
        out = super().patch_term(coeffs, z0, z1, side, z2)
        bad = z0 < np.cos(0.3) - 1.0
        if z2 is None:
            return np.where(bad, np.nan, out)
        return np.where(bad, np.nan, out[0]), out[1]


class InfCoefficientLaw(ViscousLaw):
    """Viscous, with an infinite coefficient at one pressure (a user's division by zero)."""

    name = 'inf_law'

    def coefficients(self, omega_rad_s, groups):
        (cwa,) = super().coefficients(omega_rad_s, groups)
        return (np.where(groups['PA'] > 2.1 * groups['PA'].min(), np.inf, cwa),)


@pytest.mark.parametrize('law_type, failing', [
    (RaisingLaw, lambda o, h, p: o > 100.0),
    (NanLaw, lambda o, h, p: h > BIAS.outer_radius_m * (1.0 - np.cos(0.3))),
    (InfCoefficientLaw, lambda o, h, p: p > 2.1 * 1.0e5),
])
def test_a_law_failing_at_some_points_flags_those_points_only(law_type, failing):
    law = law_type(BIAS)
    o, h, p = (x.ravel() for x in np.meshgrid(OMEGA * 1.2, H, [1.0e5, 2.5e5]))
    sol = solve(BIAS, o, h, p, loss=law)
    bad = failing(o, h, p)
    assert bad.any() and (~bad).any()
    flagged = (sol.flags & int(Flag.LOSS_LAW_FAILED)) != 0
    np.testing.assert_array_equal(flagged, bad)
    assert np.all(sol.flags[bad] == int(Flag.LOSS_LAW_FAILED))
    assert np.all(np.isnan(sol.load_N[bad])) and np.all(np.isnan(sol.drag_N[bad]))
    # Every other point is the viscous law's own answer, exactly.
    ref = solve(BIAS, o[~bad], h[~bad], p[~bad], loss=VISCOUS)
    np.testing.assert_array_equal(sol.drag_N[~bad], ref.drag_N)
    np.testing.assert_array_equal(sol.flags[~bad], ref.flags)


def test_a_law_with_wrong_parameters_is_refused_by_the_law():
    class NeedsK(ViscousLaw):
        name = 'needs_k'
        PARAMETERS = {'k_s_m': (0.0, 1.0)}

    with pytest.raises(LossLawError, match='needs loss.k_s_m'):
        NeedsK(BIAS)
    tire = BIAS.replace(loss_law='needs_k', loss_parameters=(('k_s_m', 3.0),))
    with pytest.raises(LossLawError, match='out of range'):
        NeedsK(tire)
    assert NeedsK(BIAS.replace(loss_law='needs_k',
                               loss_parameters=(('k_s_m', 0.5),))).parameters == {'k_s_m': 0.5}


def test_the_base_class_says_what_a_law_must_implement():
    with pytest.raises(NotImplementedError):
        LossLaw(BIAS).coefficients(np.zeros(1), {})


def tire_shell(*args):
    exe = str(pathlib.Path(sys.executable).parent / 'tire-shell')
    return subprocess.run([exe, *map(str, args)], capture_output=True, text=True, check=False,
                          timeout=300)


def test_cli_loss_combined_and_a_refused_law(tmp_path):
    done = tire_shell('solve', '--tire', 'belted_7.50x14', '--omega', '40', '--deflection',
                      '0.02', '--loss', 'combined', '--json')
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)['drag_N'] == pytest.approx(
        float(solve(BELTED, 40.0, 0.02, loss=COMBINED).drag_N), rel=1e-12)
    for name in ('os:system', 'sticky'):
        done = tire_shell('solve', '--tire', 'belted_7.50x14', '--omega', '40', '--deflection',
                          '0.02', '--loss', name)
        assert done.returncode == 2 and name in done.stderr and 'belted_7.50x14.yaml' in (
            done.stderr), done.stderr
        assert 'Traceback' not in done.stderr
    path = tmp_path / 'combined.yaml'
    path.write_text(yaml.safe_dump(document(law='combined')))
    done = tire_shell('solve', '--tire', path, '--omega', '40', '--deflection', '0.02', '--json')
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)['drag_N'] == pytest.approx(
        float(solve(BIAS, 40.0, 0.02, loss=COMBINED).drag_N), rel=1e-12)


@pytest.fixture(scope='module', params=[BIAS, BELTED], ids=lambda t: t.name)
def combined_table(request):
    """Return the combined law's default table (its accuracy is test_table_accuracy.py's)."""
    return build_table(request.param, COMBINED)


def _bits(values):
    return [struct.pack('<d', float(v)) for v in values]


@pytest.mark.skipif(not (point_kernel.available() and inverse_kernel.available()),
                    reason='numba not installed')
def test_combined_table_compiled_point_and_inverse(combined_table, monkeypatch):
    """
    The compiled one-point lookup and inverse serve the combined table, with lookup's numbers.

    Its edges pass θ0 apart (``branch_rule: edge``): each side takes the larger (forward) or
    the smaller (aft) of its two parts' edges. The one-point lookup is the scalar and the
    vector lookup's, bit for bit; the inverse is the bisection's to four bisection widths
    and gives the load back; neither falls back to its stepwise or bisection path.
    """
    table = combined_table
    assert table.header['branch_rule'] == 'edge' and table.header['loss']['name'] == COMBINED
    rng = np.random.default_rng(11)
    n = 3000
    o = rng.uniform(*table.omega_range, n)
    h = rng.uniform(*table.deflection_range, n)
    p = rng.uniform(*table.pressure_range, n)
    got = table.lookup(o, h, p)
    # Both parts of each side answer somewhere: edges beyond θ0 (outer) and inside (inner).
    for edge in ('theta_fwd', 'theta_aft'):
        beyond = got[edge] > got['theta0']
        assert beyond.mean() > 0.05 and (~beyond & (got[edge] > 0.0)).mean() > 0.05, edge

    def refused(*_args, **_kwargs):
        raise AssertionError('the compiled path must answer')

    monkeypatch.setattr(point_kernel, 'lookup_values_stepwise', refused)
    monkeypatch.setattr(bisection, 'deflection_for_load', refused)
    for k in range(n):
        point = (float(o[k]), float(h[k]), float(p[k]))
        values, flags = table.lookup_values(*point)
        one = table.lookup(*point)
        assert flags == int(one['flags']) == int(got['flags'][k]), point
        assert _bits(values) == _bits(one[f] for f in table.value_fields), point
        assert _bits(values) == _bits(got[f][k] for f in table.value_fields), point
    onset = np.minimum(table.onset_deflection(o, p), table.deflection_range[1])
    smallest = table.lookup(o, onset, p)['load_N']
    largest = table.lookup(o, table.deflection_range[1], p)['load_N']
    target = smallest + (largest - smallest) * rng.uniform(1e-9, 1.0, n)
    answer, answer_flags = table.deflection_for_load(target, o, p, return_flags=True)
    monkeypatch.undo()
    bisected, bisected_flags = table._deflection_for_load_bisection(target, o, p,
                                                                    return_flags=True)
    np.testing.assert_array_equal(answer_flags, bisected_flags)
    width = (table.deflection_range[1] - table.deflection_range[0]) * 2.0**-46
    np.testing.assert_allclose(answer, bisected, rtol=0.0, atol=width)
    inside = (target > smallest) & (target > 0.0)
    back = table.lookup(o, answer, p)['load_N'][inside]
    np.testing.assert_allclose(back, target[inside], rtol=1e-9)


def test_combined_table_layout():
    """
    The structural law's five parts, each side part laid out as the viscous law's part.

    Each side on each branch of |z̄| has its own contact onset and, below it where the viscous
    term tilts Pθ, the virtual onset its sqrt coordinate starts from (bench_loss_laws times
    the build).
    """
    table = build_table(BIAS, COMBINED, GridSpec(n_omega=5, n_pressure=2, n_contact=8))
    assert sorted(table.parts) == ['aft_inner', 'aft_outer', 'fwd_inner', 'fwd_outer', 'rest']
    for name in ('fwd', 'aft'):
        for branch in ('inner', 'outer'):
            assert table.header['side_parts'][f'{name}_{branch}']['branch'] == (
                f'combined_{branch}')
            layout = table.header['part_layouts'][f'{name}_{branch}']
            assert [s['name'] for s in layout['segments']] == ['no_contact', 'origin',
                                                               'contact']
            assert layout['boundaries'] == ['zero', 'contact_onset', 'virtual_onset', 'max']
    # Rolling, the forward side's sqrt origin lies below its onset (the viscous tilt).
    bounds = table.parts['fwd_inner'].boundaries[1:]
    assert np.all(bounds[..., 2] < bounds[..., 1])


def test_combined_table_where_only_the_whole_law_has_a_forward_edge(combined_table):
    """
    Where the forward edge lies beyond θ0 but the outer branch has no contact at the axle.

    Beyond θ0 the law's Pθ is the outer branch's, whose Pθ(0+) may be <= 0 there (the branch
    alone, from θ = 0, has no edge): the ``fwd_outer`` part holds the branch's root beyond its
    peak all the same (``table.side_roots``), so the lookup matches the solver there too.
    """
    tire = combined_table.tire
    law = law_for(tire, COMBINED)
    o, h, p = np.meshgrid(np.linspace(30.0, 120.0, 150), np.linspace(0.0, 0.003, 150),
                          np.linspace(1e5, 3.5e5, 3), indexing='ij')
    whole = solve(tire, o, h, p, loss=law)
    outer = solve(tire, o, h, p, loss=law.branch('outer'))
    theta0 = np.arccos(1.0 - h / tire.outer_radius_m)
    only = (whole.theta_fwd > theta0) & (outer.theta_fwd == 0.0)
    assert only.sum() > 20
    got = combined_table.lookup(o[only], h[only], p[only])
    np.testing.assert_allclose(got['theta_fwd'], whole.theta_fwd[only], rtol=0, atol=1e-4)
    np.testing.assert_allclose(got['load_N'], whole.load_N[only], rtol=1e-3)
