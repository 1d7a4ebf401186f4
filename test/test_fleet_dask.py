"""
``tire-shell process --scheduler``: on a real ``dask scheduler`` and ``dask worker`` processes.

One scheduler and two workers, each started as its own process from the venv's ``dask`` on
127.0.0.1, serve every test of this module. Outputs made on the workers are byte for byte those
made in this process (a bad bag among them reported, the rest complete). A worker SIGKILLed
while it processes a bag (seen from the scheduler's events, not guessed by sleeping): the
scheduler runs that bag again on another worker, and every output exists exactly once, with
nothing partial or temporary left.
"""

import hashlib
import json
import os
import pathlib
import shutil
import signal
import socket
import subprocess
import sys
import time

from distributed import Client
import pytest

from tire_shell_ros import paths
from tire_shell_ros.bag.sample_drive import write_sample_drive
from tire_shell_ros.fleet.engine import EVENT_TOPIC

SAMPLE = paths.share_dir() / 'bags' / 'sample_drive'
DASK = pathlib.Path(sys.executable).parent / 'dask'
TIRE_SHELL = pathlib.Path(sys.executable).parent / 'tire-shell'
START_TIMEOUT_S = 120.0


def tree_digest(folder):
    """Return {relative path: sha256} of every file under ``folder``."""
    folder = pathlib.Path(folder)
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


def start(argv, log):
    """Start a process in its own session (so it and its children stop together)."""
    return subprocess.Popen([str(a) for a in argv], stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def stop(process):
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=20)


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    """Start ``dask scheduler`` and two ``dask worker`` processes; yield (address, Client)."""
    root = tmp_path_factory.mktemp('dask')
    scheduler_file = root / 'scheduler.json'
    log = open(root / 'cluster.log', 'wb')
    processes = [start([DASK, 'scheduler', '--host', '127.0.0.1', '--port', '0',
                        '--no-dashboard', '--dashboard-address', '127.0.0.1:0',
                        '--scheduler-file', scheduler_file], log)]
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not scheduler_file.exists() or not scheduler_file.read_text().strip():
            assert processes[0].poll() is None, (root / 'cluster.log').read_text()
            assert time.monotonic() < deadline, 'the scheduler did not start'
            time.sleep(0.1)
        time.sleep(0.2)                              # the file is written in one go; be sure
        address = json.loads(scheduler_file.read_text())['address']
        assert address.startswith('tcp://127.0.0.1:')
        for k in range(2):
            processes.append(start([DASK, 'worker', address, '--host', '127.0.0.1',
                                    '--nthreads', '1', '--nworkers', '1', '--no-dashboard',
                                    # its HTTP server (health, metrics) runs without the
                                    # dashboard too, on every interface unless told
                                    '--dashboard-address', '127.0.0.1:0',
                                    '--name', f'w{k}', '--death-timeout', '60',
                                    '--local-directory', root / f'w{k}'], log))
        client = Client(address, timeout=30, set_as_default=False)
        client.wait_for_workers(2, timeout=START_TIMEOUT_S)
        yield address, client
        client.close()
    finally:
        for process in reversed(processes):
            stop(process)
        log.close()


@pytest.fixture(scope='module')
def reference(tmp_path_factory):
    """Three bags, one of them no bag at all, and their outputs made in this process."""
    root = tmp_path_factory.mktemp('reference')
    bags = root / 'bags'
    bags.mkdir()
    shutil.copytree(SAMPLE, bags / 'north')
    shutil.copytree(SAMPLE, bags / 'south')
    shutil.copy(SAMPLE / 'sample_drive_0.mcap', bags / 'east.mcap')
    (bags / 'west.mcap').write_text('a text file, not a bag\n')
    out = root / 'in_process'
    done = subprocess.run([str(TIRE_SHELL), 'process', str(bags), '-o', str(out), '--table',
                           'parquet', '--json'], capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr                     # west is no bag
    return bags, out, json.loads(done.stdout)


def process(bags, out, *extra, timeout=600):
    done = subprocess.run([str(TIRE_SHELL), 'process', *map(str, bags), '-o', str(out),
                           '--json', *map(str, extra)],
                          capture_output=True, text=True, timeout=timeout)
    return done.returncode, (json.loads(done.stdout) if done.stdout.strip() else None), \
        done.stderr


def test_outputs_made_on_the_workers_equal_those_made_here(cluster, reference, tmp_path):
    address, _client = cluster
    bags, expected, expected_summary = reference
    out = tmp_path / 'out'
    code, summary, err = process([bags], out, '--table', 'parquet', '--scheduler', address)
    assert code == 1, err
    assert summary['engine'] == 'scheduler' and summary['scheduler'] == address
    assert summary['workers'] == 2
    by_name = {b['name']: b for b in summary['bags']}
    assert by_name['west']['status'] == 'failed'
    assert 'not an MCAP file' in by_name['west']['error']
    assert summary['ok'] == 3 and summary['failed'] == 1
    assert tree_digest(out) == tree_digest(expected)
    assert sorted(os.listdir(out)) == ['east', 'east.parquet', 'north', 'north.parquet',
                                       'south', 'south.parquet']
    keys = ('messages_in', 'messages_out', 'flagged', 'skipped', 'table_rows', 'status')
    for bag in expected_summary['bags']:
        assert {k: by_name[bag['name']][k] for k in keys} == {k: bag[k] for k in keys}
        assert by_name[bag['name']]['worker'].startswith('tcp://127.0.0.1:')
    # The workers are fresh: each loaded the table for its first bag (west's too), not after.
    loads = {}
    for bag in summary['bags']:
        loads.setdefault(bag['worker'], []).append(bag['table_loaded'])
    assert len(loads) == 2 and all(v.count(True) == 1 for v in loads.values()), loads


def events(client, name):
    """Return (event, worker, pid) of bag ``name``, in the order the scheduler got them."""
    return [(msg['event'], msg['worker'], msg['pid'])
            for _stamp, msg in client.get_events(EVENT_TOPIC)
            if isinstance(msg, dict) and msg.get('name') == name]


def test_a_killed_worker_s_bag_runs_again_elsewhere_and_is_written_once(cluster, tmp_path):
    address, client = cluster
    bags = tmp_path / 'long_drives'
    bags.mkdir()
    # Long enough (~1 s a bag on a worker, 720k messages) that the kill, ~0.05 s after the
    # bag's start event, lands while the bag is processed.
    write_sample_drive(bags / 'lap_a', duration_s=30.0, rate_hz=1000.0)
    for name in ('lap_b', 'lap_c'):
        shutil.copytree(bags / 'lap_a', bags / name)
    expected = tmp_path / 'expected'
    code, _summary, err = process([bags], expected)
    assert code == 0, err
    out = tmp_path / 'out'
    run = subprocess.Popen([str(TIRE_SHELL), 'process', str(bags), '-o', str(out), '--json',
                            '--scheduler', address], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        victim = None
        while victim is None:
            assert run.poll() is None, run.communicate()
            assert time.monotonic() < deadline, 'no bag started'
            started = [e for e in events(client, 'lap_b') if e[0] == 'started']
            victim = started[0] if started else None
            time.sleep(0.02)
        _event, killed_worker, pid = victim
        os.kill(pid, signal.SIGKILL)
        assert not (out / 'lap_b').exists()          # killed mid-run: nothing written yet
        stdout, stderr = run.communicate(timeout=600)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary['ok'] == 3
    attempts = events(client, 'lap_b')
    started = [worker for event, worker, _pid in attempts if event == 'started']
    finished = [worker for event, worker, _pid in attempts if event == 'finished']
    assert len(started) == 2 and started[0] == killed_worker
    assert finished == [started[1]] and started[1] != killed_worker     # run again elsewhere
    lap_b = next(b for b in summary['bags'] if b['name'] == 'lap_b')
    assert lap_b['worker'] == started[1]
    # Every output once, whole, identical to one made here; no staging folder left.
    assert sorted(os.listdir(out)) == ['lap_a', 'lap_b', 'lap_c']
    assert tree_digest(out) == tree_digest(expected)
    client.wait_for_workers(2, timeout=START_TIMEOUT_S)   # the nanny restarted the worker


def test_a_scheduler_without_workers_is_named_within_the_timeout(tmp_path, reference):
    bags, _expected, _summary = reference
    scheduler_file = tmp_path / 'scheduler.json'
    with open(tmp_path / 'scheduler.log', 'wb') as log:
        scheduler = start([DASK, 'scheduler', '--host', '127.0.0.1', '--port', '0',
                           '--no-dashboard', '--dashboard-address', '127.0.0.1:0',
                           '--scheduler-file', scheduler_file], log)
        try:
            deadline = time.monotonic() + START_TIMEOUT_S
            while not scheduler_file.exists() or not scheduler_file.read_text().strip():
                assert scheduler.poll() is None and time.monotonic() < deadline
                time.sleep(0.1)
            time.sleep(0.2)
            address = json.loads(scheduler_file.read_text())['address']
            out = tmp_path / 'out'
            code, summary, err = process([bags], out, '--scheduler', address,
                                         '--connect-timeout', '1')
        finally:
            stop(scheduler)
    assert code == 2 and summary is None
    assert f"the Dask scheduler at '{address}' has no worker after 1 s" in err
    assert f'dask worker {address}' in err and 'Traceback' not in err
    assert not out.exists()


def readme_cluster_commands(source_root):
    """Return the three lines of the README's cluster example (scheduler, worker, process)."""
    text = (source_root / 'README.md').read_text()
    block = text.split('### Many bags, and tables for analysis', 1)[1]
    block = block.split('```bash\n', 1)[1].split('```', 1)[0]
    lines = [line.split('#', 1)[0].split() for line in block.splitlines() if line.strip()]
    assert [line[:2] for line in lines] == [['dask', 'scheduler'], ['dask', 'worker'],
                                            ['tire-shell', 'process']], lines
    return lines


def test_the_readme_cluster_commands_run_as_printed(source_root, tmp_path):
    """
    The README's three lines, on 127.0.0.1 and a free port, with the sample drive as /fleet.

    They are for a network; here every server must be on 127.0.0.1, so the worker also gets
    ``--host`` and both get ``--dashboard-address`` (their HTTP servers run without the
    dashboard too, on every interface unless told).
    """
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    drives = tmp_path / 'drives'
    drives.mkdir()
    shutil.copytree(SAMPLE, drives / 'monday')
    shutil.copytree(SAMPLE, drives / 'tuesday')
    out = tmp_path / 'out'
    swap = {'HOST': '127.0.0.1', '8786': str(port), '/fleet/drives': str(drives),
            '/fleet/out': str(out)}

    loopback = {'scheduler': ['--dashboard-address', '127.0.0.1:0'],
                'worker': ['--host', '127.0.0.1', '--dashboard-address', '127.0.0.1:0']}

    def as_run(words):
        text = ' '.join(words)
        for printed, here in swap.items():
            text = text.replace(printed, here)
        words = text.split()
        return words + loopback.get(words[1], []) if words[0] == 'dask' else words

    scheduler_line, worker_line, process_line = readme_cluster_commands(source_root)
    executables = {'dask': DASK, 'tire-shell': TIRE_SHELL}
    log = open(tmp_path / 'cluster.log', 'wb')
    processes = []
    try:
        for words in (scheduler_line, worker_line):
            words = as_run(words)
            processes.append(start([executables[words[0]], *words[1:]], log))
            if words[1] == 'scheduler':
                client = Client(f'tcp://127.0.0.1:{port}', timeout=START_TIMEOUT_S,
                                set_as_default=False)
        client.wait_for_workers(4, timeout=START_TIMEOUT_S)   # --nworkers 4, as printed
        client.close()
        words = as_run(process_line)
        done = subprocess.run([str(executables[words[0]]), *words[1:]], capture_output=True,
                              text=True, timeout=600)
    finally:
        for process in reversed(processes):
            stop(process)
        log.close()
    assert done.returncode == 0, done.stderr
    for name in ('monday', 'tuesday'):
        assert (out / name / f'{name}_0.mcap').is_file()
        assert (out / f'{name}.parquet').is_file()
