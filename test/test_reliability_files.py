"""
Bad files at the command line: corrupt, truncated and foreign tables and bags (issue 8).

Every verb that opens a file (``tire-shell lookup --table``, ``process`` with a bag and with
``--table``, ``info``, ``plot``, ``bag repair``, ``tire_shell_play``) must answer a file it
cannot use with one clear line naming the file and what is wrong, exit code 2 and no
traceback; a truncated bag is read as far as it goes and said to be unfinished. The verbs run
in this process (``cli.main.main``, ``ros.play.main``): an exception escaping them fails the
test, which is what "no traceback" means; one subprocess run per console script checks the
installed entry points behave the same.

test_table_file.py covers ``TireTable.load`` on each kind of bad table; test_bag_robustness.py
the reader on torn files. What is new here is what a user sees from each verb.
"""

import json
import pathlib
import shutil
import subprocess
import zipfile

from mcap.writer import Writer as McapWriter
import numpy as np
import pytest

from tire_shell_ros.bag import BagWriter
from tire_shell_ros.bag.cdr import encode_float64
from tire_shell_ros.cli.main import main as tire_shell
from tire_shell_ros.table import build_table, GridSpec
from tire_shell_ros.tire_file import load_tire

FLOAT64 = 'std_msgs/msg/Float64'
N_MESSAGES = 400


def write_drive(bag, *, compression='zstd', chunk_size=2048):
    """Write a small finished bag: one wheel, 400 speed and deflection messages at 100 Hz."""
    times = 1_000_000_000 + np.arange(N_MESSAGES, dtype=np.int64) * 10_000_000
    with BagWriter(bag, compression=compression, chunk_size=chunk_size) as writer:
        for topic, values in (('/fl/deflection', np.full(N_MESSAGES, 0.02)),
                              ('/fl/wheel_speed', np.linspace(10.0, 60.0, N_MESSAGES))):
            writer.add_topic(topic, FLOAT64)
            writer.write_batch(topic, times, encode_float64(values))
    return bag


def foreign_mcap(path, encoding='json'):
    """Write the MCAP another tool would: the right topic and type names, JSON messages."""
    with open(path, 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='', library='someone else')
        schema = writer.register_schema(name=FLOAT64, encoding='jsonschema',
                                        data=b'{"type": "object"}')
        channels = [writer.register_channel(topic=topic, message_encoding=encoding,
                                            schema_id=schema)
                    for topic in ('/fl/wheel_speed', '/fl/deflection')]
        for i in range(50):
            for channel in channels:
                writer.add_message(channel, log_time=1_000_000_000 + i * 10_000_000,
                                   data=json.dumps({'data': 20.0 + i}).encode(),
                                   publish_time=1_000_000_000 + i * 10_000_000)
        writer.finish()
    return path


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """Good and bad files, made once."""
    root = tmp_path_factory.mktemp('bad_files')
    good_bag = write_drive(root / 'good_bag')
    good_mcap = good_bag / 'good_bag_0.mcap'
    data = good_mcap.read_bytes()
    made = {'root': root, 'good_bag': good_bag}

    # A finished bag with one flipped bit in a message inside a chunk: the CRC catches it.
    corrupt = write_drive(root / 'corrupt_bag', compression='none')
    raw = bytearray((corrupt / 'corrupt_bag_0.mcap').read_bytes())
    victim = encode_float64([np.linspace(10.0, 60.0, N_MESSAGES)[200]])[0]
    at = raw.find(victim)
    assert at > 0 and raw.count(victim) == 1
    raw[at + 11] ^= 0x01
    (corrupt / 'corrupt_bag_0.mcap').write_bytes(bytes(raw))
    made['corrupt_bag'] = corrupt

    # The writer died: half the file, no summary, no metadata.yaml.
    truncated = root / 'truncated_bag'
    truncated.mkdir()
    (truncated / 'truncated_bag_0.mcap').write_bytes(data[:len(data) // 2])
    made['truncated_bag'] = truncated

    made['empty_mcap'] = root / 'empty.mcap'
    made['empty_mcap'].write_bytes(b'')
    made['text_mcap'] = root / 'notes.mcap'
    made['text_mcap'].write_text('these are my notes, not a bag\n')
    made['zip_mcap'] = root / 'archive.mcap'
    with zipfile.ZipFile(made['zip_mcap'], 'w') as archive:
        archive.writestr('x.txt', 'hello')
    made['empty_dir'] = root / 'empty_dir'
    made['empty_dir'].mkdir()

    # rosbag2's other storage: metadata.yaml says sqlite3.
    sqlite = root / 'sqlite_bag'
    sqlite.mkdir()
    (sqlite / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n'
        '  relative_file_paths: [sqlite_bag_0.db3]\n')
    (sqlite / 'sqlite_bag_0.db3').write_bytes(b'SQLite format 3\x00' + b'\x00' * 100)
    made['sqlite_bag'] = sqlite

    # metadata.yaml that is not rosbag2's, or lists a file that is not there.
    garbage_meta = root / 'garbage_meta_bag'
    garbage_meta.mkdir()
    (garbage_meta / 'metadata.yaml').write_text('- just\n- a list\n')
    (garbage_meta / 'garbage_meta_bag_0.mcap').write_bytes(data)
    made['garbage_meta_bag'] = garbage_meta
    missing = root / 'missing_file_bag'
    missing.mkdir()
    (missing / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n'
        '  relative_file_paths: [missing_file_bag_0.mcap]\n')
    made['missing_file_bag'] = missing

    made['json_mcap'] = foreign_mcap(root / 'json.mcap')

    # Tables: a good tiny one, then truncated, foreign (a bag), text, a folder.
    table = build_table(load_tire('bias_ply_7.50x14'), 'viscous',
                        GridSpec(n_omega=4, n_pressure=2, n_contact=3))
    good_table = root / 'good_table.npz'
    table.save(good_table)
    made['good_table'] = good_table
    table_bytes = good_table.read_bytes()
    made['truncated_table'] = root / 'truncated_table.npz'
    made['truncated_table'].write_bytes(table_bytes[:len(table_bytes) // 2])
    made['bag_as_table'] = root / 'bag_as_table.npz'
    made['bag_as_table'].write_bytes(data)
    made['text_table'] = root / 'text_table.npz'
    made['text_table'].write_text('omega,load\n1,2\n')
    made['dir_table'] = root / 'dir_table.npz'
    made['dir_table'].mkdir()
    return made


def run_cli(capsys, *argv):
    """Run ``tire-shell ARGV`` here; return (exit code, stdout, stderr)."""
    code = tire_shell([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def expect_clean_error(code, err, path, *words):
    assert code == 2, err
    assert 'Traceback' not in err
    assert str(path) in err, err
    for word in words:
        assert word in err, err
    assert len(err.strip().splitlines()) == 1, err


BAD_BAGS = [
    ('corrupt_bag', 'CRC mismatch'),
    ('empty_mcap', 'not an MCAP file'),
    ('text_mcap', 'not an MCAP file'),
    ('zip_mcap', 'not an MCAP file'),
    ('empty_dir', 'no metadata.yaml and no .mcap files'),
    ('sqlite_bag', "storage 'sqlite3'"),
    ('garbage_meta_bag', 'rosbag2_bagfile_information'),
    ('missing_file_bag', 'missing'),
    ('json_mcap', 'json'),
]


# A foreign MCAP with the right topic and type names but JSON messages: process and plot must
# refuse it (they used to decode any 12-byte message as CDR: 3.9e252 rad/s estimates).
def bad_bags(*leave_out):
    """Return BAD_BAGS without ``leave_out``."""
    return [pytest.param(name, words) for name, words in BAD_BAGS if name not in leave_out]


@pytest.mark.parametrize('name, words', bad_bags())
def test_process_names_the_bad_bag(files, capsys, name, words):
    path = files[name]
    out_bag = files['root'] / f'processed_{name}'
    code, _out, err = run_cli(capsys, 'process', path, '-o', out_bag, '--table',
                              files['good_table'])
    expect_clean_error(code, err, path, words)


@pytest.mark.parametrize('name, words', bad_bags())
def test_plot_names_the_bad_bag(files, capsys, name, words):
    path = files[name]
    png = files['root'] / f'plot_{name}.png'
    code, _out, err = run_cli(capsys, 'plot', path, '-o', png)
    expect_clean_error(code, err, path, words)
    assert not png.exists()


# info reads the summary, not the chunks, so a corrupt chunk of a finished file is not its
# business (process, plot and play read the chunks and say so); a JSON MCAP is a fine MCAP
# to describe.
@pytest.mark.parametrize('name, words', bad_bags('corrupt_bag', 'json_mcap'))
def test_info_names_the_bad_bag(files, capsys, name, words):
    path = files[name]
    code, _out, err = run_cli(capsys, 'info', path)
    expect_clean_error(code, err, path, words)


# repair rewrites metadata.yaml, so it works on a copy (and a bag whose metadata.yaml is not
# rosbag2's gets a good one: that is repair's job).
@pytest.mark.parametrize('name, words', bad_bags('corrupt_bag', 'json_mcap',
                                                 'garbage_meta_bag'))
def test_repair_names_the_bad_bag(files, capsys, tmp_path, name, words):
    source = files[name]
    path = tmp_path / source.name
    (shutil.copytree if source.is_dir() else shutil.copy)(source, path)
    code, _out, err = run_cli(capsys, 'bag', 'repair', path)
    expect_clean_error(code, err, path)


@pytest.mark.parametrize('name, words', bad_bags('corrupt_bag'))
def test_play_names_the_bad_bag(files, capsys, name, words):
    from tire_shell_ros.ros.play import main as play
    path = files[name]
    code = play(['tire_shell_play', str(path), '--rate', '1000'])
    _out, err = capsys.readouterr()
    if name == 'json_mcap':
        # Every topic is skipped with its reason, and the verdict is clean; the test
        # below wants the verdict to name the bag too.
        assert code == 2 and 'serialization json is not cdr' in err and 'Traceback' not in err
        assert err.strip().splitlines()[-1] == (
            f'tire_shell_play: error: nothing to play in {path}')
        return
    expect_clean_error(code, err, path, words)


def test_play_nothing_to_play_names_the_bag(files, capsys):
    from tire_shell_ros.ros.play import main as play
    code = play(['tire_shell_play', str(files['json_mcap'])])
    _out, err = capsys.readouterr()
    assert code == 2
    assert str(files['json_mcap']) in err.strip().splitlines()[-1]


def test_play_stops_cleanly_at_a_corrupt_chunk(files, capsys):
    """Play finds the damage when it reaches it (exit 1: a run-time failure, not a usage one)."""
    from tire_shell_ros.ros.play import main as play
    path = files['corrupt_bag']
    code = play(['tire_shell_play', str(path), '--rate', '1000'])
    out, err = capsys.readouterr()
    assert code == 1, err
    assert 'Traceback' not in err
    (line,) = err.strip().splitlines()
    assert str(path) in line and 'CRC mismatch' in line
    assert 'Published ' in out


def test_repair_recovers_a_finished_bag_with_a_corrupt_chunk(files, capsys, tmp_path):
    path = tmp_path / 'corrupt_bag'
    shutil.copytree(files['corrupt_bag'], path)
    code, out, err = run_cli(capsys, 'bag', 'repair', path, '--json')
    assert code == 0, err
    report = json.loads(out)
    assert report['files'] and report['files'][0]['lost_chunks'] == 1
    code, out, err = run_cli(capsys, 'process', path, '-o', tmp_path / 'out', '--table',
                             files['good_table'])
    assert code == 0, err


def test_truncated_bag_is_read_as_far_as_it_goes(files, capsys):
    path = files['truncated_bag']
    code, out, _err = run_cli(capsys, 'info', path, '--json')
    assert code == 0
    info = json.loads(out)
    mcap = str(path / 'truncated_bag_0.mcap')
    assert info['unfinished_files'] == [mcap] and mcap in info['problems']
    assert 0 < info['message_count'] < 2 * N_MESSAGES
    code, out, _err = run_cli(capsys, 'info', path)
    assert code == 0 and f'UNFINISHED: {mcap}' in out and 'bag repair' in out
    out_bag = files['root'] / 'processed_truncated'
    code, out, err = run_cli(capsys, 'process', path, '-o', out_bag, '--table',
                             files['good_table'])
    assert code == 0, err
    assert (out_bag / 'metadata.yaml').is_file()


@pytest.mark.parametrize('name, words', [
    ('truncated_table', 'truncated or damaged'),
    ('bag_as_table', 'not an .npz archive'),
    ('text_table', 'not an .npz archive'),
    ('dir_table', 'not a file'),
])
def test_lookup_and_process_name_the_bad_table(files, capsys, name, words):
    path = files[name]
    code, _out, err = run_cli(capsys, 'lookup', '--table', path, '--omega', '30',
                              '--deflection', '0.02', '--json')
    expect_clean_error(code, err, path, words)
    out_bag = files['root'] / f'processed_with_{name}'
    code, _out, err = run_cli(capsys, 'process', files['good_bag'], '-o', out_bag,
                              '--table', path)
    expect_clean_error(code, err, path, words)
    assert not out_bag.exists()


def test_good_files_work(files, capsys):
    """The fixtures' good files are good: the errors above are about the damage only."""
    code, out, err = run_cli(capsys, 'lookup', '--table', files['good_table'], '--omega', '30',
                             '--deflection', '0.02', '--json')
    assert code == 0, err
    assert json.loads(out)['load_N'] > 0.0
    out_bag = files['root'] / 'processed_good'
    code, out, err = run_cli(capsys, 'process', files['good_bag'], '-o', out_bag, '--table',
                             files['good_table'])
    assert code == 0, err
    code, out, err = run_cli(capsys, 'plot', out_bag, '-o', files['root'] / 'good.png')
    assert code == 0, err


@pytest.mark.parametrize('command', [
    ['tire-shell', 'info', '{text_mcap}'],
    ['tire-shell', 'lookup', '--table', '{truncated_table}', '--omega', '30', '--deflection',
     '0.02'],
    ['tire_shell_play', '{text_mcap}'],
])
def test_console_scripts_exit_2_without_traceback(files, venv_bin, ros_env, command):
    args = [str(venv_bin / command[0])] + [
        a.format(**{k: v for k, v in files.items() if isinstance(v, pathlib.Path)})
        for a in command[1:]]
    result = subprocess.run(args, capture_output=True, text=True, env=ros_env, timeout=120)
    assert result.returncode == 2, result.stderr
    assert 'Traceback' not in result.stderr
    assert str(files['text_mcap'] if 'mcap' in command[-1] or 'info' in command
               else files['truncated_table']) in result.stderr


def test_process_never_overwrites_the_bag_it_reads(files, capsys, tmp_path):
    bag = tmp_path / 'drive'
    with BagWriter(bag) as writer:
        for topic in ('/fl/deflection', '/fl/wheel_speed', '/fl/notes'):
            writer.add_topic(topic, FLOAT64)
            writer.write_batch(topic, 1_000_000_000 + np.arange(50) * 10_000_000,
                               encode_float64(np.full(50, 0.02)))
    original = (bag / 'drive_0.mcap').read_bytes()
    code, _out, err = run_cli(capsys, 'process', bag / 'drive_0.mcap', '-o', bag, '--table',
                              files['good_table'], '--overwrite')
    assert code == 2, err
    assert 'input' in err
    assert (bag / 'drive_0.mcap').read_bytes() == original
