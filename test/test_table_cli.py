"""``tire-shell build-table`` / ``lookup`` through the installed script, and the default cache."""

import json
import subprocess
import warnings

import numpy as np
import pytest

from tire_shell_ros.model import solve
from tire_shell_ros.table import cache_path, default_table, GridSpec, TireTable
from tire_shell_ros.tire_file import load_tire

CONTRACT = ('theta0', 'theta_fwd', 'theta_aft', 'x_fwd_m', 'x_aft_m', 'load_N', 'drag_N',
            'moment_Nm', 'max_pressure_Pa', 'decay_d', 'wavenumber_fwd', 'wavenumber_aft',
            'critical_speed_mps', 'Omega', 'WA', 'CWA', 'KA', 'PA', 'flags')


def run(venv_bin, env, *args):
    return subprocess.run([str(venv_bin / 'tire-shell'), *args], env=env, capture_output=True,
                          text=True, timeout=120)


def test_build_table_then_lookup_json(venv_bin, env, tmp_path):
    out = tmp_path / 'bias.npz'
    done = run(venv_bin, env, 'build-table', '--tire', 'bias_ply_7.50x14', '--out', str(out),
               '--n-omega', '21', '--n-pressure', '4', '--n-contact', '24')
    assert done.returncode == 0, done.stderr
    assert 'wrote' in done.stdout and ' s' in done.stdout and out.is_file()
    again = run(venv_bin, env, 'build-table', '--tire', 'bias_ply_7.50x14', '--out', str(out))
    assert again.returncode == 2 and 'exists' in again.stderr and 'Traceback' not in again.stderr
    forced = run(venv_bin, env, 'build-table', '--tire', 'bias_ply_7.50x14', '--out', str(out),
                 '--n-omega', '21', '--n-pressure', '4', '--n-contact', '24', '--force')
    assert forced.returncode == 0, forced.stderr

    one = run(venv_bin, env, 'lookup', '--table', str(out), '--omega', '82',
              '--deflection', '0.0236', '--json')
    assert one.returncode == 0, one.stderr
    record = json.loads(one.stdout)
    assert all(key in record for key in CONTRACT)
    assert isinstance(record['flags'], list)
    ref = solve(load_tire('bias_ply_7.50x14'), 82.0, 0.0236)
    assert record['load_N'] == pytest.approx(float(ref.load_N), rel=5e-3)

    many = run(venv_bin, env, 'lookup', '--table', str(out), '--omega', '0,40,82',
               '--deflection', '0.02', '--pressure', '2e5', '--json')
    records = json.loads(many.stdout)
    assert isinstance(records, list) and len(records) == 3
    table = TireTable.load(out)
    direct = table.lookup(np.array([0.0, 40.0, 82.0]), 0.02, 2e5)
    assert [r['load_N'] for r in records] == pytest.approx(list(direct['load_N']), rel=1e-12)


def test_lookup_errors_are_clean(venv_bin, env, tmp_path):
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'PK\x03\x04 truncated')
    done = run(venv_bin, env, 'lookup', '--table', str(bad), '--omega', '1',
               '--deflection', '0.01', '--json')
    assert done.returncode == 2 and str(bad) in done.stderr and 'Traceback' not in done.stderr
    missing = run(venv_bin, env, 'lookup', '--table', str(tmp_path / 'none.npz'), '--omega', '1',
                  '--deflection', '0.01')
    assert missing.returncode == 2 and 'no such table file' in missing.stderr


def test_lookup_without_table_builds_and_caches_the_default(venv_bin, env, tmp_path):
    done = run(venv_bin, env, 'lookup', '--tire', 'belted_7.50x14', '--omega', '30',
               '--deflection', '0.015', '--json')
    assert done.returncode == 0, done.stderr
    cached = list((tmp_path / 'cache').glob('belted_7.50x14-viscous-*.npz'))
    assert len(cached) == 1
    ref = solve(load_tire('belted_7.50x14'), 30.0, 0.015)
    assert json.loads(done.stdout)['load_N'] == pytest.approx(float(ref.load_N), rel=5e-3)


def test_default_table_cache_hit_and_corrupt_rebuild(tmp_path, monkeypatch):
    monkeypatch.setenv('TIRE_SHELL_CACHE', str(tmp_path / 'c'))
    spec = GridSpec(n_omega=9, n_pressure=3, n_contact=8)
    first = default_table('bias_ply_7.50x14', spec=spec)
    path = cache_path('bias_ply_7.50x14', 'viscous', spec)
    assert path.is_file() and path.parent == tmp_path / 'c'
    stamp = path.stat().st_mtime_ns
    second = default_table('bias_ply_7.50x14', spec=spec)
    assert path.stat().st_mtime_ns == stamp               # loaded, not rebuilt
    assert second.header['sha256'] == TireTable.load(path).header['sha256']
    assert first.lookup(50.0, 0.02)['load_N'] == second.lookup(50.0, 0.02)['load_N']
    path.write_bytes(path.read_bytes()[:1000])            # corrupt the cache entry
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        third = default_table('bias_ply_7.50x14', spec=spec)
    assert any('rebuilding' in str(w.message) for w in caught)
    assert third.lookup(50.0, 0.02)['load_N'] == first.lookup(50.0, 0.02)['load_N']
    assert TireTable.load(path).header['sha256']          # the rebuilt entry is valid again
    # Another loss law or tire is another cache entry.
    assert cache_path('bias_ply_7.50x14', 'structural', spec) != path
    assert cache_path('belted_7.50x14', 'viscous', spec) != path
