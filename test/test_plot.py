"""``tire-shell plot``: a bag's series are read right and drawn to a PNG."""

import subprocess

import numpy as np
import pytest

from tire_shell_ros import paths
from tire_shell_ros.bag.process import process_bag
from tire_shell_ros.plots.bag_series import read_bag_series
from tire_shell_ros.table import default_table

SAMPLE = paths.share_dir() / 'bags' / 'sample_drive'
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def processed(tmp_path_factory):
    out = tmp_path_factory.mktemp('plot') / 'processed'
    process_bag(SAMPLE, out, default_table('bias_ply_7.50x14'), wheels=['/fl', '/rr'])
    return out


def test_series_hold_inputs_and_outputs(processed):
    wheels = read_bag_series(processed)
    assert [w.namespace for w in wheels] == ['/fl', '/rr']   # the processed wheels only
    fl = wheels[0]
    t, load = fl.state['load_N']
    assert np.all(np.diff(t) >= 0) and t[0] >= 0 and t[-1] < 61
    assert 2000 < np.median(load) < 6000
    assert 'x_fwd_m' in fl.state and 'wheel_speed' in fl.inputs
    raw = read_bag_series(SAMPLE)                       # an input bag: no outputs yet
    assert len(raw) == 4 and all(w.state == {} and 'deflection' in w.inputs for w in raw)


def test_cli_writes_png_and_refuses_to_overwrite(processed, tmp_path, venv_bin, ros_env):
    png = tmp_path / 'drive.png'
    cmd = [str(venv_bin / 'tire-shell'), 'plot', str(processed), '-o', str(png)]
    done = subprocess.run(cmd, capture_output=True, text=True, env=ros_env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 20_000
    again = subprocess.run(cmd, capture_output=True, text=True, env=ros_env, timeout=300)
    assert again.returncode == 2 and '--overwrite' in again.stderr


def test_cli_names_a_missing_bag(tmp_path, venv_bin, ros_env):
    done = subprocess.run([str(venv_bin / 'tire-shell'), 'plot', str(tmp_path / 'nope'), '-o',
                           str(tmp_path / 'x.png')], capture_output=True, text=True,
                          env=ros_env, timeout=300)
    assert done.returncode == 2 and 'nope' in done.stderr and 'Traceback' not in done.stderr
