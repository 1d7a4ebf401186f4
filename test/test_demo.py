"""``tire-shell demo`` end to end on a short drive: nodes, recorder, player, process, plot."""

import pathlib
import re
import subprocess

import numpy as np

from tire_shell_ros.bag import BagReader, BagWriter
from tire_shell_ros.bag.cdr import encode_float64
from tire_shell_ros.bag.tire_messages import decode_multiarray
from tire_shell_ros.table import default_table


def short_drive(path, seconds=4.0, rate_hz=100.0):
    """Write a 4-wheel input bag: speed ramping up, deflection with a little load transfer."""
    n = int(seconds * rate_hz)
    times = 1_700_000_000_000_000_000 + (np.arange(n) * 1e9 / rate_hz).astype(np.int64)
    with BagWriter(path) as writer:
        for i, wheel in enumerate(('fl', 'fr', 'rl', 'rr')):
            omega = np.linspace(5.0, 60.0, n)
            deflection = 0.022 + 0.002 * np.sin(np.linspace(0, 6, n) + i)
            writer.add_topic(f'/{wheel}/deflection', 'std_msgs/msg/Float64')
            writer.add_topic(f'/{wheel}/wheel_speed', 'std_msgs/msg/Float64')
            writer.write_batch(f'/{wheel}/deflection', times, encode_float64(deflection))
            # half a period after its deflection: a replay delivers the pair in bag order
            writer.write_batch(f'/{wheel}/wheel_speed', times + int(0.5e9 / rate_hz),
                               encode_float64(omega))
    return n


def test_demo_runs_records_compares_and_plots(tmp_path, venv_bin, ros_env):
    n = short_drive(tmp_path / 'drive')
    out = tmp_path / 'demo'
    done = subprocess.run([str(venv_bin / 'tire-shell'), 'demo', '--output-dir', str(out),
                           '--bag', str(tmp_path / 'drive'), '--rate', '1'],
                          capture_output=True, text=True, env=ros_env, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    for step in range(1, 7):
        assert f'{step}/6' in done.stdout
    run_dir = next(out.glob('run_*'))
    png = run_dir / 'drive.png'
    assert png.read_bytes()[:4] == b'\x89PNG'
    with BagReader(run_dir / 'replay') as reader:
        counts = {t: i.message_count for t, i in reader.topics.items()}
    for wheel in ('fl', 'fr', 'rl', 'rr'):
        assert counts[f'/{wheel}/wheel_speed'] == n           # the player waited: none lost
        assert counts[f'/{wheel}/tire_wrench'] == counts[f'/{wheel}/tire_state']
    rows = [line.split() for line in done.stdout.splitlines()
            if re.match(r'^(fl|fr|rl|rr)\s', line)]
    assert len(rows) == 4
    for row in rows:
        node_in, node_out, outputs = int(row[2]), int(row[3]), int(row[4])
        matched, identical = int(row[-2]), int(row[-1])
        # What a node published reached the recorder; what it missed, it missed at its input
        # queue on a loaded machine, and that must stay the exception.
        assert outputs == node_out and node_out >= node_in - 2 and node_in > 0.5 * n
        assert matched > 0.25 * n and identical == matched     # node == offline, bit for bit
    assert pathlib.Path(run_dir / 'offline' / 'metadata.yaml').is_file()
    # Every live output, matched or not, is the table at the inputs it reports it used.
    table = default_table('bias_ply_7.50x14')
    with BagReader(run_dir / 'replay') as reader:
        _t, datas = reader.read_topic('/fl/tire_state')
    labels, state = decode_multiarray(datas)
    column = {name: state[:, i] for i, name in enumerate(labels)}
    expected = table.lookup(column['omega_rad_s'], column['deflection_m'],
                            column['pressure_Pa'])
    for name in ('load_N', 'drag_N', 'moment_Nm', 'theta_fwd', 'theta_aft', 'max_pressure_Pa'):
        np.testing.assert_array_equal(column[name], expected[name])
