"""
Many bags through ``tire-shell process`` (``fleet``): in this process and on ``--workers 2``.

Every output of a run of several bags is byte for byte the output of ``process`` on that bag
alone, and every table the one ``export`` writes from it. A bad bag among good ones is reported
with its reason while the others complete (exit 1); names that would collide, an existing OUT,
an unreachable scheduler are refused before any work (exit 2). A retried task (its worker died
after or before it finished) writes each output once and leaves nothing behind. The Dask runs
on separately started ``dask scheduler`` and ``dask worker`` processes, a worker killed among
them, are in test_fleet_dask.py.
"""

import hashlib
import json
import os
import pathlib
import shutil
import socket
import subprocess
import sys

import duckdb
import numpy as np
import pyarrow.parquet as pq
import pytest

from tire_shell_ros import paths
from tire_shell_ros.bag import BagReader, BagWriter
from tire_shell_ros.bag.cdr import encode_float64
from tire_shell_ros.bag.tire_table import COLUMNS, write_table
from tire_shell_ros.cli.main import main as tire_shell
from tire_shell_ros.fleet import task as fleet_task
from tire_shell_ros.fleet.inputs import expand, InputError
from tire_shell_ros.fleet.task import BagTask, lookup_table, LookupSpec

SAMPLE = paths.share_dir() / 'bags' / 'sample_drive'
FLOAT64 = 'std_msgs/msg/Float64'
T0 = 1_700_000_000_000_000_000
SUMMARY_KEYS = {'name', 'input', 'output', 'table', 'status', 'error', 'wheels',
                'messages_in', 'messages_out', 'flagged', 'skipped_inputs', 'skipped',
                'table_rows', 'seconds', 'table_loaded', 'kept_earlier_output', 'worker'}


def run_cli(capsys, *argv):
    """Run ``tire-shell ARGV`` here; return (exit code, stdout, stderr)."""
    code = tire_shell([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def tree_digest(folder):
    """Return {relative path: sha256} of every file under ``folder``."""
    folder = pathlib.Path(folder)
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


def foreign_bag(path):
    """Write a good MCAP bag that holds no wheel (an IMU's temperature)."""
    with BagWriter(path) as writer:
        writer.add_topic('/imu/temperature', FLOAT64)
        writer.write_batch('/imu/temperature', T0 + 10 ** 7 * np.arange(20, dtype=np.int64),
                           encode_float64(np.full(20, 21.5)))
    return path


@pytest.fixture(scope='module')
def drives(tmp_path_factory):
    """Make a folder holding three bags: two folder bags and one single .mcap file."""
    root = tmp_path_factory.mktemp('fleet') / 'drives'
    root.mkdir()
    shutil.copytree(SAMPLE, root / 'monday')
    shutil.copytree(SAMPLE, root / 'tuesday')
    shutil.copy(SAMPLE / 'sample_drive_0.mcap', root / 'wednesday.mcap')
    (root / 'README.txt').write_text('three drives\n')       # no bag: skipped
    return root


@pytest.fixture(scope='module')
def alone(drives, tmp_path_factory):
    """Each drive processed alone, as ``process BAG -o OUT/<name>`` always did, and its table."""
    out = tmp_path_factory.mktemp('alone')
    for bag, name in ((drives / 'monday', 'monday'), (drives / 'tuesday', 'tuesday'),
                      (drives / 'wednesday.mcap', 'wednesday')):
        code = tire_shell(['process', str(bag), '-o', str(out / name), '--quiet'])
        assert code == 0
        write_table(out / name, out / f'{name}.parquet', 'parquet')
    return out


@pytest.fixture(scope='module')
def fleet_run(drives, tmp_path_factory):
    """``process drives -o OUT --table parquet --json`` in this process (the embedded engine)."""
    out = tmp_path_factory.mktemp('run') / 'out'
    result = subprocess.run(
        [str(pathlib.Path(sys.executable).parent / 'tire-shell'), 'process', str(drives),
         '-o', str(out), '--table', 'parquet', '--json'],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return out, json.loads(result.stdout), result.stderr


def test_a_folder_of_bags_gives_each_bag_its_output_as_process_alone(fleet_run, alone):
    out, summary, _err = fleet_run
    names = ['monday', 'tuesday', 'wednesday']
    assert [b['name'] for b in summary['bags']] == names           # argument order
    assert sorted(os.listdir(out)) == sorted(names + [f'{n}.parquet' for n in names])
    for name in names:
        assert tree_digest(out / name) == tree_digest(alone / name), name
        assert ((out / f'{name}.parquet').read_bytes()
                == (alone / f'{name}.parquet').read_bytes()), name
    assert summary['engine'] == 'in-process' and summary['workers'] == 1
    assert summary['ok'] == 3 and summary['failed'] == 0


def test_the_summary_counts_what_each_bag_holds(fleet_run):
    out, summary, err = fleet_run
    for bag in summary['bags']:
        assert set(bag) == SUMMARY_KEYS
        assert bag['status'] == 'ok' and bag['error'] is None
        assert bag['messages_in'] == 96000                        # the sample drive's inputs
        rows = pq.read_table(out / f'{bag["name"]}.parquet')
        assert rows.column_names == list(COLUMNS)
        assert bag['table_rows'] == rows.num_rows
        with BagReader(out / bag['name']) as reader:
            diagnostics = reader.topics['/diagnostics'].message_count
        assert bag['messages_out'] == 3 * rows.num_rows + diagnostics   # wrench, edges, state
        with duckdb.connect() as con:
            (flagged,), = con.execute('SELECT count(*) FROM read_parquet(?) WHERE flags <> 0',
                                      [str(out / f'{bag["name"]}.parquet')]).fetchall()
        assert bag['flagged'] == flagged > 0
        assert bag['skipped_inputs'] == sum(sum(c.values()) for c in bag['skipped'].values())
        assert bag['seconds'] > 0
    # Lines and progress go to stderr with --json: stdout held only the JSON (parsed above).
    assert 'monday: 96000 in' in err
    in_process = [b['table_loaded'] for b in summary['bags']]
    assert in_process == [False, False, False]    # the command's own table, loaded once


def test_a_bad_bag_among_many_is_reported_and_the_others_complete(drives, tmp_path, capsys):
    bags = tmp_path / 'bags'
    shutil.copytree(drives / 'monday', bags / 'good')
    shutil.copytree(drives / 'monday', bags / 'garbled')
    (bags / 'garbled' / 'metadata.yaml').write_text('rosbag2_bagfile_information: [1, 2\n')
    (bags / 'notes.mcap').write_text('my notes, not a bag\n')
    foreign_bag(bags / 'imu')
    out = tmp_path / 'out'
    code, stdout, err = run_cli(capsys, 'process', bags, '-o', out, '--table', 'csv')
    assert code == 1, err
    lines = {line.split()[0]: line for line in stdout.splitlines() if line.split()}
    assert 'failed' in lines['garbled'] and str(bags / 'garbled' / 'metadata.yaml') in stdout
    assert 'not an MCAP file' in lines['notes'] and 'failed' in lines['notes']
    assert 'no wheel found' in lines['imu'] and 'failed' in lines['imu']
    assert lines['good'].endswith('ok')
    assert '1 of 4 bags written' in stdout
    assert '3 failed: garbled, imu, notes' in stdout
    assert sorted(os.listdir(out)) == ['good', 'good.csv']        # nothing partial
    assert 'Traceback' not in err


def test_two_inputs_with_one_name_are_refused_before_any_work(drives, tmp_path, capsys):
    other = tmp_path / 'elsewhere' / 'monday.mcap'
    other.parent.mkdir()
    shutil.copy(drives / 'wednesday.mcap', other)
    out = tmp_path / 'out'
    code, _stdout, err = run_cli(capsys, 'process', drives / 'monday', other, '-o', out)
    assert code == 2 and 'Traceback' not in err
    assert str(drives / 'monday') in err and str(other) in err and "'monday'" in err
    assert not out.exists()
    code, _stdout, err = run_cli(capsys, 'process', drives / 'monday', drives / 'monday',
                                 '-o', out)
    assert code == 2 and 'given twice' in err and not out.exists()


def test_inputs_expand_folders_globs_and_files(drives, tmp_path):
    inputs, several = expand([str(drives)])
    assert several and [i.name for i in inputs] == ['monday', 'tuesday', 'wednesday']
    inputs, several = expand([str(drives / '*day')])
    assert several and [i.name for i in inputs] == ['monday', 'tuesday']
    inputs, several = expand([str(drives / 'w*.mcap')])           # a glob: a folder of one
    assert several and [(i.name, i.path) for i in inputs] == [
        ('wednesday', str(drives / 'wednesday.mcap'))]
    inputs, several = expand([str(drives / 'monday')])            # one bag: OUT is its bag
    assert not several and inputs[0].name == 'monday'
    loose = tmp_path / 'loose'                  # loose .mcap files alone: one split bag
    loose.mkdir()
    shutil.copy(drives / 'wednesday.mcap', loose / 'a.mcap')
    shutil.copy(drives / 'wednesday.mcap', loose / 'b.mcap')
    inputs, several = expand([str(loose)])
    assert not several and inputs[0].name == 'loose'
    inputs, several = expand([str(loose / '*.mcap')])            # ... or each one, by glob
    assert several and [i.name for i in inputs] == ['a', 'b']
    with pytest.raises(InputError, match='matches no bag'):
        expand([str(drives / '*.npz')])
    with pytest.raises(InputError, match='no such bag'):
        expand([str(drives / 'friday')])


def test_an_existing_out_is_refused_and_replaced_with_overwrite(drives, tmp_path, capsys,
                                                                 alone):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'notes.txt').write_text('mine\n')
    args = ['process', drives / 'monday', drives / 'wednesday.mcap', '-o', out]
    code, _stdout, err = run_cli(capsys, *args)
    assert code == 2 and '--overwrite' in err and os.listdir(out) == ['notes.txt']
    code, _stdout, err = run_cli(capsys, *args, '--overwrite')
    assert code == 0, err
    code, _stdout, err = run_cli(capsys, *args, '--overwrite', '--no-diagnostics')
    assert code == 0, err                              # over the outputs of the run before
    assert sorted(os.listdir(out)) == ['monday', 'notes.txt', 'wednesday']
    assert tree_digest(out / 'monday') != tree_digest(alone / 'monday')   # replaced
    assert (out / 'notes.txt').read_text() == 'mine\n'


def test_one_bag_with_a_table_writes_it_beside_out(drives, tmp_path, capsys, alone):
    out = tmp_path / 'monday_out'
    code, stdout, err = run_cli(capsys, 'process', drives / 'monday', '-o', out, '--table',
                                'parquet')
    assert code == 0, err
    assert 'messages/s' in stdout and 'rows in' in stdout
    assert sorted(os.listdir(tmp_path)) == ['monday_out', 'monday_out.parquet']
    assert ((tmp_path / 'monday_out.parquet').read_bytes()
            == (alone / 'monday.parquet').read_bytes())
    code, _stdout, err = run_cli(capsys, 'process', drives / 'monday', '-o', tmp_path / 'x',
                                 '--table', 'parquet', '--table', 'csv')
    assert code == 2 and 'one table format' in err


def test_a_retried_task_writes_each_output_once(drives, tmp_path):
    """An attempt that finds an earlier attempt's outputs keeps them; a dead one's stage goes."""
    out = tmp_path / 'out'
    out.mkdir()
    task = BagTask(name='monday', source=str(drives / 'monday'), output=str(out / 'monday'),
                   table_output=str(out / 'monday.csv'), table_format='csv')
    first = fleet_task.run(task)
    assert first['status'] == 'ok' and not first['kept_earlier_output']
    inodes = {p.name: p.stat().st_ino for p in (out / 'monday').iterdir()}
    before = tree_digest(out)
    # A killed attempt's staging folder, as a worker SIGKILLed while writing leaves it.
    dead = out / '.monday.k1ll3d_x.partial' / 'monday'
    dead.mkdir(parents=True)
    (dead / 'monday_0.mcap').write_bytes(b'half a bag')
    (out / '.monday.csv.0123456789ab.tmp').write_bytes(b'half a table')
    again = fleet_task.run(task)
    assert again['status'] == 'ok' and again['kept_earlier_output']
    assert again['messages_out'] == first['messages_out']
    assert {p.name: p.stat().st_ino for p in (out / 'monday').iterdir()} == inodes
    removed = fleet_task.remove_leftovers([task])
    assert sorted(pathlib.Path(p).name for p in removed) == [
        '.monday.csv.0123456789ab.tmp', '.monday.k1ll3d_x.partial']
    assert tree_digest(out) == before and sorted(os.listdir(out)) == ['monday', 'monday.csv']


def test_an_output_that_differs_is_not_replaced_by_a_retry(drives, tmp_path):
    out = tmp_path / 'out'
    out.mkdir()
    task = BagTask(name='monday', source=str(drives / 'monday'), output=str(out / 'monday'))
    assert fleet_task.run(task)['status'] == 'ok'
    other = BagTask(name='monday', source=str(drives / 'wednesday.mcap'),
                    output=str(out / 'monday'), options=fleet_task.ProcessOptions(
                        diagnostics=False))
    before = tree_digest(out)
    result = fleet_task.run(other)
    assert result['status'] == 'failed' and 'differs' in result['error']
    assert tree_digest(out) == before and os.listdir(out) == ['monday']


def test_a_process_loads_its_table_once():
    spec = LookupSpec()
    first, _loaded = lookup_table(spec)
    again, loaded = lookup_table(spec)
    assert again is first and not loaded


def free_port():
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def test_an_unreachable_scheduler_is_named_within_the_timeout(drives, tmp_path, capsys):
    address = f'tcp://127.0.0.1:{free_port()}'          # nothing listens there
    out = tmp_path / 'out'
    code, _stdout, err = run_cli(capsys, 'process', drives, '-o', out, '--scheduler', address,
                                 '--connect-timeout', '1')
    assert code == 2, err
    assert f"cannot reach the Dask scheduler at '{address}' within 1 s" in err
    assert 'Traceback' not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_local_cluster_of_two_workers_gives_the_same_outputs(drives, alone, tmp_path):
    out = tmp_path / 'out'
    result = subprocess.run(
        [str(pathlib.Path(sys.executable).parent / 'tire-shell'), 'process', str(drives),
         '-o', str(out), '--table', 'parquet', '--workers', '2', '--json'],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary['engine'] == 'local cluster' and summary['workers'] == 2
    assert summary['scheduler'].startswith('tcp://127.0.0.1:')
    for bag in summary['bags']:
        assert tree_digest(out / bag['name']) == tree_digest(alone / bag['name'])
        assert ((out / f'{bag["name"]}.parquet').read_bytes()
                == (alone / f'{bag["name"]}.parquet').read_bytes())
    # Each worker process loaded the table for its first bag only.
    workers = {}
    for bag in summary['bags']:
        workers.setdefault(bag['worker'], []).append(bag['table_loaded'])
    assert all(loads.count(True) == 1 for loads in workers.values()), workers
    assert sorted(os.listdir(out)) == sorted(
        n for b in summary['bags'] for n in (b['name'], f'{b["name"]}.parquet'))
