"""
``tire-shell figures --constants report_fit``: the figures of the report-fit tires.

The verb draws the same figures for the tires fitted to the report's printed results
(config/tires/*_report_fit.yaml); its CSV is the fitted model's, each figure's note names the
constants that differ from the printed ones, and the committed docs/figures/report_fit/ is the
current fitted model's (spot points), with the same figures as docs/figures/.
"""

import contextlib
import csv
import io
import pathlib

import numpy as np
import pytest

from tire_shell_ros.cli.main import main
from tire_shell_ros.figures import build
from tire_shell_ros.model import solve
from tire_shell_ros.model.units import LBF_N, MPH_mps, PSI_Pa
from tire_shell_ros.tire_file import load_tire

BASES = ('bias_ply_7.50x14', 'belted_7.50x14')
POINTS = 4                     # 0, 40, 80, 120 mph


def _H(tire):
    return tire.outer_radius_m * (1.0 - np.cos(0.375))


def _read(path):
    with open(path, newline='') as stream:
        return {(row['figure'], row['series'], float(row['x'])): float(row['y'])
                for row in csv.DictReader(stream)}


@pytest.fixture(scope='module')
def fitted():
    return {base: load_tire(f'{base}_report_fit') for base in BASES}


@pytest.fixture(scope='module')
def run_once(tmp_path_factory):
    out = tmp_path_factory.mktemp('report_fit')
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(['figures', '--constants', 'report_fit', '-o', str(out), '--points',
                     str(POINTS), '--dpi', '40'])
    assert code == 0
    return out, printed.getvalue()


def test_the_csv_is_the_fitted_model(run_once, fitted):
    out, printed = run_once
    rows = _read(out / 'series.csv')
    for base, tire in fitted.items():
        for mph in (0.0, 40.0, 120.0):
            omega = mph * MPH_mps / tire.outer_radius_m
            sol = solve(tire, omega, _H(tire), 24.0 * PSI_Pa)
            assert rows[('fig06_load_viscous', f'{tire.name} 24 psi', mph)] == pytest.approx(
                float(sol.load_N) / LBF_N, rel=1e-8)
    assert printed.count('wrote ') == len(list(out.glob('*.png'))) + 1   # and the CSV


def test_the_note_names_the_fitted_shell_constant(fitted):
    printed = [load_tire(base) for base in BASES]
    note = build.constants_note('report fit', list(fitted.values()), printed)
    E_psi = fitted[BASES[0]].youngs_modulus_Pa / PSI_Pa
    assert note == f'report fit: E = {E_psi:.0f} psi'
    assert build.constants_note('printed', printed, printed) == 'printed'


def test_quiet_prints_nothing(tmp_path, capsys):
    assert main(['figures', '--constants', 'report_fit', '-o', str(tmp_path), '--points', '3',
                 '--dpi', '20', '--quiet']) == 0
    assert capsys.readouterr().out == ''
    assert (tmp_path / 'series.csv').is_file()


def test_committed_report_fit_figures_are_current(source_root, fitted):
    docs = pathlib.Path(source_root) / 'docs' / 'figures'
    if not (docs / 'report_fit' / 'series.csv').exists():
        pytest.skip('docs/figures/report_fit not generated in this tree')
    assert ({p.name for p in (docs / 'report_fit').glob('*.png')}
            == {p.name for p in docs.glob('*.png')})
    committed = _read(docs / 'report_fit' / 'series.csv')
    hint = ('docs/figures/report_fit is stale: run tire-shell figures --constants report_fit '
            '-o docs/figures/report_fit')
    for tire in fitted.values():
        for mph in (0.0, 60.0, 120.0):
            omega = mph * MPH_mps / tire.outer_radius_m
            sol = solve(tire, omega, _H(tire), 40.0 * PSI_Pa)
            assert committed[('fig06_load_viscous', f'{tire.name} 40 psi', mph)] == \
                pytest.approx(float(sol.load_N) / LBF_N, rel=1e-8), hint
            assert committed[('fig10_waves_viscous', f'{tire.name} b_A', mph)] == \
                pytest.approx(float(sol.wavenumber_aft), rel=1e-8), hint
