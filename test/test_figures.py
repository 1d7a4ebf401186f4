"""
``tire-shell figures``: every image and a CSV whose numbers are the model's.

The verb runs once per session on a few speed samples into a temporary folder; the CSV is then
checked at spot points against ``solve()`` and ``profiles`` directly, in the report's units.
"""

import contextlib
import csv
import io
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from tire_shell_ros.cli.main import main
from tire_shell_ros.figures import series
from tire_shell_ros.model import profiles, solve
from tire_shell_ros.model.units import INCH_m, LBF_N, MPH_mps, PSI_Pa
from tire_shell_ros.tire_file import load_tire

POINTS = 4        # 0, 40, 80, 120 mph: enough to check every series, fast to draw
EXPECTED = (
    'fig05_patch_viscous', 'fig06_load_viscous', 'fig07_drag_viscous',
    'fig08_max_pressure_viscous', 'fig09_pressure_viscous', 'fig10_waves_viscous',
    'fig11_patch_structural', 'fig12_load_structural', 'fig13_drag_structural',
    'fig14_max_pressure_structural', 'fig15_pressure_structural', 'fig16_standing_wave',
    'fig17_drag_loss_laws',
)
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def run_once(tmp_path_factory):
    """Run the verb once; return the folder it wrote and what it printed."""
    out = tmp_path_factory.mktemp('figures')
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(['figures', '-o', str(out), '--points', str(POINTS), '--dpi', '40'])
    assert code == 0
    return out, printed.getvalue()


@pytest.fixture(scope='module')
def out_dir(run_once):
    return run_once[0]


@pytest.fixture(scope='module')
def rows(out_dir):
    """Return the CSV as {(figure, series): (x array, y array, x_unit, y_unit)}."""
    table = {}
    with open(out_dir / 'series.csv', newline='') as stream:
        reader = csv.reader(stream)
        assert tuple(next(reader)) == series.CSV_HEADER
        for fig, name, x, x_unit, y, y_unit in reader:
            xs, ys, _xu, _yu = table.setdefault((fig, name), ([], [], x_unit, y_unit))
            xs.append(float(x))
            ys.append(float(y))
    return {key: (np.array(xs), np.array(ys), xu, yu) for key, (xs, ys, xu, yu) in table.items()}


@pytest.fixture(scope='module')
def tires():
    return {name: load_tire(name) for name in ('bias_ply_7.50x14', 'belted_7.50x14')}


def _H(tire):
    return tire.outer_radius_m * (1.0 - np.cos(0.375))


def _omega(tire, mph):
    return np.asarray(mph, dtype=float) * MPH_mps / tire.outer_radius_m


def test_every_figure_is_a_png(out_dir):
    names = sorted(p.stem for p in out_dir.glob('*.png'))
    assert names == sorted(EXPECTED)
    for stem in EXPECTED:
        data = (out_dir / f'{stem}.png').read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 5000, stem


def test_progress_line_per_figure(run_once):
    lines = run_once[1].splitlines()
    for stem in EXPECTED:
        assert sum(f'{stem}.png' in line for line in lines) == 1, stem
    assert any('series.csv' in line for line in lines)


def test_default_out_dir_and_svg(tmp_path, monkeypatch):
    """``tire-shell figures --format svg`` writes into ./figures by default."""
    monkeypatch.chdir(tmp_path)
    assert main(['figures', '--format', 'svg', '--points', '3']) == 0
    written = tmp_path / 'figures'
    assert sorted(p.stem for p in written.glob('*.svg')) == sorted(EXPECTED)
    assert (written / 'fig06_load_viscous.svg').read_text().lstrip().startswith('<?xml')
    assert (written / 'series.csv').is_file()


def test_csv_has_every_figure_and_the_plotted_units(rows):
    figures = {fig for fig, _name in rows}
    assert figures == set(EXPECTED)
    units = {fig: (xu, yu) for (fig, _n), (_x, _y, xu, yu) in rows.items()}
    assert units['fig06_load_viscous'] == ('mph', 'lbf')
    assert units['fig08_max_pressure_viscous'] == ('mph', 'psi')
    assert units['fig09_pressure_viscous'] == ('in', 'psi')
    assert units['fig05_patch_viscous'] == ('mph', 'rad')
    # Viscous: 2 tires x 2 pressures x 2 edges; structural: 24 psi only, plus the rest points.
    assert sum(f == 'fig05_patch_viscous' for f, _n in rows) == 8
    assert sum(f == 'fig11_patch_structural' for f, _n in rows) == 8


def test_load_and_drag_match_solve(rows, tires):
    """Fig. 6 and 7 at every speed sample are solve()'s load_N and drag_N in lbf."""
    for tire in tires.values():
        for p_psi in (24.0, 40.0):
            sol = solve(tire, _omega(tire, [0.0, 40.0, 80.0, 120.0]), _H(tire), p_psi * PSI_Pa)
            x, load, _xu, _yu = rows[('fig06_load_viscous', f'{tire.name} {p_psi:g} psi')]
            np.testing.assert_allclose(x, [0.0, 40.0, 80.0, 120.0])
            np.testing.assert_allclose(load, sol.load_N / LBF_N, rtol=1e-9)
            _x, drag, _xu, _yu = rows[('fig07_drag_viscous', f'{tire.name} {p_psi:g} psi')]
            np.testing.assert_allclose(drag, sol.drag_N / LBF_N, rtol=1e-9, atol=1e-9)
            assert drag[0] == pytest.approx(0.0, abs=1e-9) and np.all(drag[1:] > 0.0)


def test_patch_edges_and_max_pressure_match_solve(rows, tires):
    tire = tires['belted_7.50x14']
    sol = solve(tire, _omega(tire, 80.0), _H(tire), 40.0 * PSI_Pa)
    _x, fwd, _xu, _yu = rows[('fig05_patch_viscous', 'belted_7.50x14 40 psi theta_F')]
    _x, aft, _xu, _yu = rows[('fig05_patch_viscous', 'belted_7.50x14 40 psi -theta_A')]
    assert fwd[2] == pytest.approx(float(sol.theta_fwd), rel=1e-9)
    assert aft[2] == pytest.approx(-float(sol.theta_aft), rel=1e-9)
    _x, p_max, _xu, _yu = rows[('fig08_max_pressure_viscous', 'belted_7.50x14 40 psi')]
    assert p_max[2] == pytest.approx(float(sol.max_pressure_Pa) / PSI_Pa, rel=1e-9)


def test_wave_parameters_match_solve_with_b_F_at_one_tenth(rows, tires):
    tire = tires['bias_ply_7.50x14']
    sol = solve(tire, _omega(tire, 40.0), _H(tire), 24.0 * PSI_Pa)
    assert rows[('fig10_waves_viscous', f'{tire.name} d')][1][1] == pytest.approx(
        float(sol.decay_d), rel=1e-9)
    assert rows[('fig10_waves_viscous', f'{tire.name} b_A')][1][1] == pytest.approx(
        float(sol.wavenumber_aft), rel=1e-9)
    assert rows[('fig10_waves_viscous', f'{tire.name} b_F/10')][1][1] == pytest.approx(
        float(sol.wavenumber_fwd) / 10.0, rel=1e-9)


def test_structural_curves_start_at_the_rolling_limit_and_rest_is_apart(rows, tires):
    """The structural loss is on at any speed > 0 and off at rest (Eq. 56): both are plotted."""
    tire = tires['bias_ply_7.50x14']
    H, p0 = _H(tire), 24.0 * PSI_Pa
    rest = solve(tire, 0.0, H, p0, loss='structural')
    rolling = solve(tire, _omega(tire, [40.0, 120.0]), H, p0, loss='structural')
    x, load, _xu, _yu = rows[('fig12_load_structural', f'{tire.name} 24 psi')]
    np.testing.assert_allclose(load[[1, 3]], rolling.load_N / LBF_N, rtol=1e-9)
    x_rest, load_rest, _xu, _yu = rows[('fig12_load_structural', f'{tire.name} 24 psi at rest')]
    assert list(x_rest) == [0.0]
    assert load_rest[0] == pytest.approx(float(rest.load_N) / LBF_N, rel=1e-9)
    _x, drag, _xu, _yu = rows[('fig13_drag_structural', f'{tire.name} 24 psi')]
    _x, drag_rest, _xu, _yu = rows[('fig13_drag_structural', f'{tire.name} 24 psi at rest')]
    assert drag_rest[0] == pytest.approx(0.0, abs=1e-9)
    assert drag[0] > 1.0   # rolling limit: the full hysteresis drag already at 0+ mph
    limit = solve(tire, series.ROLLING_LIMIT_RAD_S, H, p0, loss='structural')
    assert drag[0] == pytest.approx(float(limit.drag_N) / LBF_N, rel=1e-9)


def test_pressure_profiles_match_contact_pressure(rows, tires):
    """Figs. 9/15: p(x) from profiles.contact_pressure, closed by zeros at the patch edges."""
    for fig, loss in (('fig09_pressure_viscous', 'viscous'),
                      ('fig15_pressure_structural', 'structural')):
        for tire in tires.values():
            for mph in (0.0, 100.0):
                x_in, p_psi, xu, yu = rows[(fig, f'{tire.name} {mph:g} mph')]
                assert (xu, yu) == ('in', 'psi')
                assert p_psi[0] == 0.0 and p_psi[-1] == 0.0
                omega = float(_omega(tire, mph))
                sol = solve(tire, omega, _H(tire), 24.0 * PSI_Pa, loss=loss)
                assert x_in[0] == pytest.approx(float(sol.x_aft_m) / INCH_m, rel=1e-9)
                assert x_in[-1] == pytest.approx(float(sol.x_fwd_m) / INCH_m, rel=1e-9)
                theta = np.arctan(x_in[1:-1] * INCH_m
                                  / (tire.outer_radius_m * np.cos(float(sol.theta0))))
                expected, _x = profiles.contact_pressure(tire, omega, _H(tire), 24.0 * PSI_Pa,
                                                         theta[1:-1], loss=loss)
                np.testing.assert_allclose(p_psi[2:-2], expected / PSI_Pa, rtol=1e-8)
                # Edges of the patch carry the inflation pressure (Pθ = 0 there).
                assert p_psi[1] == pytest.approx(24.0, rel=1e-6)


def test_standing_wave_matches_radial_deflection(rows, tires):
    tire = tires['belted_7.50x14']
    theta, w_in, xu, yu = rows[('fig16_standing_wave', f'{tire.name} 100 mph')]
    assert (xu, yu) == ('rad', 'in')
    assert theta[0] == pytest.approx(-np.pi) and theta[-1] == pytest.approx(np.pi)
    z = profiles.radial_deflection(tire, float(_omega(tire, 100.0)), _H(tire), 24.0 * PSI_Pa,
                                   theta)
    np.testing.assert_allclose(w_in, z * tire.structural_radius_m / INCH_m, rtol=1e-8)


def test_past_critical_spans_follow_the_flags(tires):
    """The shaded span starts at each tire's critical speed and covers its flagged samples."""
    figs = {f.key: f for f in series.viscous_figures(list(tires.values()), points=7)}
    load = figs['fig06_load_viscous']
    for name, tire in tires.items():
        critical_mph = float(solve(tire, 0.0, _H(tire)).critical_speed_mps) / MPH_mps
        assert load.critical_mph[name] == pytest.approx(critical_mph)
        start, end = load.past_critical_mph[name]
        assert start == pytest.approx(critical_mph) and end == 120.0
        for s in load.series:
            if s.color_key == name:
                assert np.all(s.past_critical == (s.x > critical_mph))


def test_series_module_does_not_import_matplotlib():
    """Computing every series (and the build module) never loads matplotlib."""
    code = '\n'.join([
        'import sys',
        'from tire_shell_ros.figures import build, series',
        'from tire_shell_ros.tire_file import load_tire',
        "figures = series.all_figures([load_tire('belted_7.50x14')], points=3)",
        'assert len(figures) == 13',
        "loaded = sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib')",
        'print(loaded)',
        'sys.exit(1 if loaded else 0)',
    ])
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stdout + done.stderr


def test_too_few_points_is_a_clean_error(tmp_path, capsys):
    assert main(['figures', '-o', str(tmp_path / 'x'), '--points', '2']) == 2
    err = capsys.readouterr().err
    assert '--points must be at least 3' in err and 'Traceback' not in err
    assert not (tmp_path / 'x').exists()


def test_unwritable_out_dir_is_a_clean_error(tmp_path, capsys):
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    assert main(['figures', '-o', str(blocker / 'sub'), '--points', '3']) == 2
    assert 'cannot write figures to' in capsys.readouterr().err


def test_committed_figures_cover_every_figure(source_root):
    """docs/figures holds every PNG and a CSV of every figure (``-o docs/figures``)."""
    docs = pathlib.Path(source_root) / 'docs' / 'figures'
    if not (docs / 'series.csv').exists():
        pytest.skip('docs/figures not generated in this tree')
    assert {p.stem for p in docs.glob('*.png')} >= set(EXPECTED)
    with open(docs / 'series.csv', newline='') as stream:
        figures = {row[0] for row in csv.reader(stream)} - {'figure'}
    assert figures == set(EXPECTED)


def test_committed_figures_match_the_model(source_root, tires):
    """
    The committed CSV is the current model's: spot loads, drags and wave numbers.

    A model or tire-file change that moves these fails here: regenerate with
    ``tire-shell figures -o docs/figures`` and commit the result.
    """
    path = pathlib.Path(source_root) / 'docs' / 'figures' / 'series.csv'
    if not path.exists():
        pytest.skip('docs/figures not generated in this tree')
    committed = {}
    with open(path, newline='') as stream:
        for row in csv.DictReader(stream):
            committed[(row['figure'], row['series'], float(row['x']))] = float(row['y'])
    hint = 'docs/figures is stale: run tire-shell figures -o docs/figures'
    for name, tire in tires.items():
        for mph in (0.0, 60.0, 120.0):
            omega = _omega(tire, mph)
            visc = solve(tire, omega, _H(tire), 40.0 * PSI_Pa)
            assert committed[('fig06_load_viscous', f'{name} 40 psi', mph)] == pytest.approx(
                float(visc.load_N) / LBF_N, rel=1e-8), hint
            assert committed[('fig10_waves_viscous', f'{name} b_A', mph)] == pytest.approx(
                float(visc.wavenumber_aft), rel=1e-8), hint
            if mph > 0.0:
                struct = solve(tire, omega, _H(tire), 24.0 * PSI_Pa, loss='structural')
                assert committed[('fig13_drag_structural', f'{name} 24 psi', mph)] == (
                    pytest.approx(float(struct.drag_N) / LBF_N, rel=1e-8)), hint
