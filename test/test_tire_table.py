"""
A bag's tire_state outputs as a Parquet or CSV table (``bag.tire_table``, ``tire-shell export``).

The sample drive is processed once; its table is written in both formats and read back with
two independent readers (pyarrow and DuckDB), against what the bag reader decodes from the
bag itself: columns and types, row order, every value, the stamps (the sibling tire_wrench's),
flags_text. Two runs give byte-identical files. A small hand-built bag covers what the drive
does not (ties in log time, a state without its wrench, the root namespace, NaN and infinities
through CSV), a node's live recording (``record: true``, JointState stamps) covers the other
kind of bag, and the CLI refuses bad input with exit 2 and the file's name.
"""

import hashlib
import json
import math
import os
import pathlib
import shutil
import subprocess
import time

import duckdb
import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from tire_shell_ros import paths
from tire_shell_ros.bag import BagFormatError, BagReader, BagWriter
from tire_shell_ros.bag.errors import BagError, BagExistsError
from tire_shell_ros.bag.folder import _temporary  # how every new file is written
from tire_shell_ros.bag.process import process_bag
from tire_shell_ros.bag.tire_messages import (
    decode_multiarray,
    decode_wrench_stamped,
    encode_multiarray,
    encode_wrench_stamped,
)
from tire_shell_ros.bag.tire_table import (
    COLUMNS,
    default_table_path,
    pair_stamps,
    read_columns,
    TABLE_FORMATS,
    TableExistsError,
    temporary_pattern,
    write_table,
)
from tire_shell_ros.model.flags import flag_names
from tire_shell_ros.outputs import STATE_FIELDS
from tire_shell_ros.table import default_table

SAMPLE = paths.share_dir() / 'bags' / 'sample_drive'
TEXT, INT = ('wheel', 'flags_text'), ('stamp_ns', 'log_time_ns', 'flags')
FLOAT = tuple(c for c in COLUMNS if c not in TEXT + INT)
ARROW_TYPES = {c: pa.string() if c in TEXT else pa.int64() if c in INT else pa.float64()
               for c in COLUMNS}
DUCKDB_TYPES = {c: 'VARCHAR' if c in TEXT else 'BIGINT' if c in INT else 'DOUBLE'
                for c in COLUMNS}


def digest(path):
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


@pytest.fixture(scope='module')
def processed(tmp_path_factory):
    out = tmp_path_factory.mktemp('table') / 'drive'
    process_bag(SAMPLE, out, default_table('bias_ply_7.50x14'))
    return out


@pytest.fixture(scope='module')
def tables(processed):
    """{format: (path, rows)} of the processed drive's tables, written beside the bag."""
    return {fmt: (processed.parent / f'drive.{fmt}',
                  write_table(processed, processed.parent / f'drive.{fmt}', fmt))
            for fmt in TABLE_FORMATS}


def bag_rows(bag):
    """{wheel: (log times, stamps of the sibling wrench, state rows)} decoded from the bag."""
    found = {}
    with BagReader(bag) as reader:
        for topic in sorted(t for t in reader.topics if t.endswith('/tire_state')):
            ns = topic.rpartition('/')[0]
            times, datas = reader.read_topic(topic)
            labels, state = decode_multiarray(datas, where=topic)
            assert tuple(labels) == STATE_FIELDS
            wrench_times, wrench = reader.read_topic(f'{ns}/tire_wrench')
            stamps, _force, _torque = decode_wrench_stamped(wrench)
            assert np.array_equal(wrench_times, times)   # one log time for both outputs
            found[ns.strip('/')] = (times, stamps, state)
    return found


def read_back(path, fmt):
    """{column: list} of a table file, read by pyarrow."""
    if fmt == 'parquet':
        table = pq.read_table(path)
    else:
        # pyarrow takes 'nan' for a missing value by default; the table has none.
        options = pacsv.ConvertOptions(column_types=ARROW_TYPES, strings_can_be_null=False,
                                       null_values=[])
        table = pacsv.read_csv(path, convert_options=options)
    assert table.schema.names == list(COLUMNS)
    assert {f.name: f.type for f in table.schema} == ARROW_TYPES
    return table.to_pydict()


def duckdb_read(path, fmt, typed=False):
    """
    (types {column: DuckDB type}, rows as tuples) of a table file, read by DuckDB.

    CSV types are DuckDB's guess from the text, or (``typed``) the table's own: the guess
    from a few rows of ``inf`` and ``nan`` may be VARCHAR.
    """
    source = 'read_parquet(?)' if fmt == 'parquet' else 'read_csv(?, header = true)'
    if fmt == 'csv' and typed:
        listed = ', '.join(f"'{name}': '{kind}'" for name, kind in DUCKDB_TYPES.items())
        source = f'read_csv(?, header = true, columns = {{{listed}}})'
    with duckdb.connect() as con:
        described = con.execute(f'DESCRIBE SELECT * FROM {source}', [str(path)]).fetchall()
        rows = con.execute(f'SELECT * FROM {source}', [str(path)]).fetchall()
    return {name: kind for name, kind, *_rest in described}, rows


def same(a, b):
    """Equal values, NaN equal to NaN, the sign of zero counted (a round trip keeps both)."""
    if isinstance(a, float) or isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a)
                                                      == math.copysign(1, b))
    return a == b


# ------------------------------------------------------------------------------ the drive
@pytest.mark.parametrize('fmt', TABLE_FORMATS)
def test_table_holds_every_output_as_the_bag_reader_decodes_it(processed, tables, fmt):
    path, rows = tables[fmt]
    expected = bag_rows(processed)
    assert rows == sum(len(t) for t, _s, _v in expected.values()) > 40_000
    got = read_back(path, fmt)
    wheels = np.array(got['wheel'])
    assert list(dict.fromkeys(got['wheel'])) == ['fl', 'fr', 'rl', 'rr'] == sorted(expected)
    for wheel, (times, stamps, state) in expected.items():
        mine = wheels == wheel
        # The drive's log times rise, so the bag's order is the table's (by stamp, log time).
        assert np.array_equal(np.array(got['log_time_ns'])[mine], times)
        assert np.array_equal(np.array(got['stamp_ns'])[mine], stamps)
        for k, name in enumerate(STATE_FIELDS):
            column = np.array(got[name])[mine]
            assert column.dtype == (np.int64 if name == 'flags' else np.float64)
            # Bit for bit: CSV's repr text reads back as the same float64.
            assert np.array_equal(column, state[:, k].astype(column.dtype), equal_nan=True), \
                name
    flags = np.array(got['flags'])
    assert len(set(got['flags'])) > 2 and flags.max() > 0     # the drive sets flags
    assert got['flags_text'] == ['|'.join(flag_names(m)) for m in got['flags']]
    assert {'', 'near_critical_speed'} <= set(got['flags_text'])


@pytest.mark.parametrize('fmt', TABLE_FORMATS)
def test_duckdb_reads_the_same_table(tables, fmt):
    path, rows = tables[fmt]
    types, duck = duckdb_read(path, fmt)
    assert types == DUCKDB_TYPES
    assert len(duck) == rows
    mine = read_back(path, fmt)
    # CSV has no empty string apart from a missing value: DuckDB reads '' as NULL there.
    text = mine['flags_text'] if fmt == 'parquet' else [t or None for t in mine['flags_text']]
    columns = {**mine, 'flags_text': text}
    for k, name in enumerate(COLUMNS):
        assert all(same(row[k], value) for row, value in zip(duck, columns[name])), name


def test_rows_are_ordered_by_wheel_then_stamp_then_log_time(tables):
    got = read_back(tables['parquet'][0], 'parquet')
    keys = list(zip(got['wheel'], got['stamp_ns'], got['log_time_ns']))
    assert keys == sorted(keys)
    with duckdb.connect() as con:
        ordered = con.execute('SELECT wheel, stamp_ns, log_time_ns FROM read_parquet(?) '
                              'ORDER BY ALL', [str(tables['parquet'][0])]).fetchall()
    assert ordered == keys


def test_the_query_docs_bags_shows_runs(tables, processed):
    # docs/bags.md: duckdb.sql("SELECT wheel, max(load_N) FROM 'drive.parquet' WHERE ...")
    query = "SELECT wheel, max(load_N) FROM 'drive.parquet' WHERE flags = 0 GROUP BY wheel"
    with duckdb.connect() as con:
        con.execute(f"SET file_search_path = '{processed.parent}'")
        got = dict(con.execute(query + ' ORDER BY wheel').fetchall())
    table = read_columns(processed)
    want = {w: table['load_N'][(table['wheel'] == w) & (table['flags'] == 0)].max()
            for w in ('fl', 'fr', 'rl', 'rr')}
    assert got == want and all(v > 1000.0 for v in got.values())


@pytest.mark.parametrize('fmt', TABLE_FORMATS)
def test_two_runs_write_byte_identical_files(processed, tables, tmp_path, fmt):
    path, _rows = tables[fmt]
    elsewhere = tmp_path / 'copy_of_the_bag'
    shutil.copytree(processed, elsewhere)              # no path or time goes into the file
    again = tmp_path / f'again.{fmt}'
    write_table(elsewhere, again, fmt)
    assert digest(again) == digest(path)
    write_table(processed, again, fmt, overwrite=True)
    assert digest(again) == digest(path)


def test_an_existing_table_is_refused_unless_overwrite(processed, tmp_path):
    target = tmp_path / 'mine.parquet'
    target.write_text('user data')
    with pytest.raises(TableExistsError, match='mine.parquet exists'):
        write_table(processed, target, 'parquet')
    assert target.read_text() == 'user data'
    link = tmp_path / 'link.csv'
    link.symlink_to(target)
    with pytest.raises(BagExistsError):                   # a link counts as existing
        write_table(processed, link, 'csv')
    assert write_table(processed, link, 'csv', overwrite=True) > 0
    assert target.read_text() == 'user data'              # the link replaced, not followed
    assert not link.is_symlink() and link.read_text().startswith('wheel,stamp_ns,')
    assert write_table(processed, target, 'parquet', overwrite=True) > 0
    assert pq.read_table(target).num_rows > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ['link.csv', 'mine.parquet']
    with pytest.raises(ValueError, match="'json' is not one of parquet, csv"):
        write_table(processed, tmp_path / 'x.json', 'json')
    with pytest.raises(BagError, match='inside'):        # never into the bag it reads
        write_table(processed, processed / 'metadata.yaml', 'csv', overwrite=True)
    assert (processed / 'metadata.yaml').read_text().startswith('rosbag2_bagfile_information')


def test_temporary_names_match_the_pattern_a_cleaner_looks_for(tmp_path):
    path, fd = _temporary(tmp_path / 'drive.csv')
    os.close(fd)
    assert temporary_pattern('drive.csv').fullmatch(path.name)
    assert path.parent == tmp_path and path.name.startswith('.drive.csv.')
    assert not temporary_pattern('drive.csv').fullmatch('.drive.csv.tmp')
    assert not temporary_pattern('drive.csv').fullmatch(path.name.replace('drive', 'drivex'))


def test_default_table_path_is_the_bag_name_here(processed):
    assert default_table_path(processed, 'csv') == pathlib.Path('drive.csv')
    assert default_table_path(f'{processed}/', 'parquet', 'out') == pathlib.Path(
        'out/drive.parquet')
    assert default_table_path('/data/run_7.mcap', 'csv') == pathlib.Path('run_7.csv')


# ------------------------------------------------------------------ a bag built by hand
def write_hand_bag(path):
    """
    Write a bag with what the drive lacks: ties in log time, a state without its wrench.

    ``/b``: states at log times 10, 20, 20, 30, 40 ms; wrenches at 10, 20, 20, 40 ms stamped
    5, 19, 18, 35 ms (the state at 30 ms has none). ``/a``: no wrench at all. Root: one state.
    """
    ms = 1_000_000
    values = np.array([0.0, -0.0, math.nan, math.inf, -math.inf, 5e-324, 1.0 / 3.0,
                       1e300, -2.5, 123456.789, 0.1, 0.2, 0.30000000000000004])
    flags = [0.0, 3.0, 1024.0, 2047.0, 16.0]
    rows = np.array([np.concatenate([np.roll(values, k), [f]]) for k, f in enumerate(flags)])
    with BagWriter(path) as writer:
        for topic, kind in (('/b/tire_state', 'std_msgs/msg/Float64MultiArray'),
                            ('/b/tire_wrench', 'geometry_msgs/msg/WrenchStamped'),
                            ('/a/tire_state', 'std_msgs/msg/Float64MultiArray'),
                            ('/tire_state', 'std_msgs/msg/Float64MultiArray')):
            writer.add_topic(topic, kind)
        writer.write_batch('/b/tire_state', np.array([10, 20, 20, 30, 40]) * ms,
                           encode_multiarray(STATE_FIELDS, rows, as_rows=True))
        writer.write_batch('/b/tire_wrench', np.array([10, 20, 20, 40]) * ms,
                           encode_wrench_stamped(np.array([5, 19, 18, 35]) * ms, 'b_wheel',
                                                 np.zeros((4, 3)), np.zeros((4, 3)),
                                                 as_rows=True))
        writer.write_batch('/a/tire_state', np.array([7, 3]) * ms,
                           encode_multiarray(STATE_FIELDS, rows[:2], as_rows=True))
        writer.write_batch('/tire_state', np.array([1]) * ms,
                           encode_multiarray(STATE_FIELDS, rows[4:], as_rows=True))
    return rows


def test_stamps_pair_ties_in_order_and_fall_back_to_log_time(tmp_path):
    rows = write_hand_bag(tmp_path / 'hand')
    got = read_columns(tmp_path / 'hand')
    ms = 1_000_000
    assert got['wheel'].tolist() == ['/', 'a', 'a', 'b', 'b', 'b', 'b', 'b']
    assert got['stamp_ns'].tolist() == [x * ms for x in (1, 3, 7, 5, 18, 19, 30, 35)]
    assert got['log_time_ns'].tolist() == [x * ms for x in (1, 3, 7, 10, 20, 20, 30, 40)]
    # /b in stamp order: messages 0, 2 (the second at 20 ms), 1, 3 (no wrench), 4.
    b = got['wheel'] == 'b'
    assert got['flags'][b].tolist() == [0, 1024, 3, 2047, 16]
    assert np.array_equal(got['load_N'][b], rows[[0, 2, 1, 3, 4], 3], equal_nan=True)
    assert got['flags_text'][b].tolist()[:3] == ['', 'overdamped_wave',
                                                 'no_contact|past_critical_speed']
    assert pair_stamps([5, 6], [], []).tolist() == [5, 6]


@pytest.mark.parametrize('fmt', TABLE_FORMATS)
def test_nan_infinities_and_signed_zero_survive_both_formats(tmp_path, fmt):
    write_hand_bag(tmp_path / 'hand')
    path = tmp_path / f'hand.{fmt}'
    assert write_table(tmp_path / 'hand', path, fmt) == 8
    expected = read_columns(tmp_path / 'hand')
    got = read_back(path, fmt)
    types, duck = duckdb_read(path, fmt, typed=True)
    assert types == DUCKDB_TYPES
    for k, name in enumerate(COLUMNS):
        want = expected[name].tolist()
        assert all(same(a, b) for a, b in zip(got[name], want)), name
        if name != 'flags_text':
            assert all(same(row[k], b) for row, b in zip(duck, want)), name


def test_a_bag_that_is_not_a_tire_state_bag_is_refused(tmp_path):
    with pytest.raises(BagError, match=r'sample_drive: no <ns>/tire_state topic .*'
                                       r'topics: /fl/deflection'):
        read_columns(SAMPLE)
    bad = tmp_path / 'bad'
    with BagWriter(bad) as writer:
        writer.add_topic('/x/tire_state', 'std_msgs/msg/Float64MultiArray')
        row = np.zeros((1, len(STATE_FIELDS)))
        row[0, -1] = 0.5
        writer.write_batch('/x/tire_state', [1], encode_multiarray(STATE_FIELDS, row,
                                                                   as_rows=True))
    with pytest.raises(BagFormatError, match=r'bad: /x/tire_state: flags 0.5 is not a flag'):
        read_columns(bad)
    foreign = tmp_path / 'foreign'
    with BagWriter(foreign) as writer:
        writer.add_topic('/y/tire_state', 'std_msgs/msg/Float64MultiArray')
        writer.write_batch('/y/tire_state', [1], encode_multiarray(['a', 'b'], [[1.0, 2.0]],
                                                                   as_rows=True))
    with pytest.raises(BagFormatError, match=r"foreign: /y/tire_state: fields 'a,b' are not "
                                             r'the tire_state layout \(omega_rad_s,'):
        read_columns(foreign)
    target = tmp_path / 'bad.csv'
    with pytest.raises(BagError):
        write_table(bad, target, 'csv')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bad', 'foreign']   # no half table


# --------------------------------------------------------------------------------- the CLI
def export(venv_bin, env, cwd, *args):
    return subprocess.run([str(venv_bin / 'tire-shell'), 'export', *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=300)


def test_cli_exports_and_refuses_bad_input(processed, tables, tmp_path, venv_bin, ros_env):
    done = export(venv_bin, ros_env, tmp_path, processed, '--table', 'csv', '--json')
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary['table'] == 'drive.csv' and summary['format'] == 'csv'
    assert summary['rows'] == tables['csv'][1] == sum(summary['wheels'].values())
    assert digest(tmp_path / 'drive.csv') == digest(tables['csv'][0])
    by_suffix = export(venv_bin, ros_env, tmp_path, processed, '-o', 'mine.csv')
    assert by_suffix.returncode == 0 and 'wrote' in by_suffix.stdout
    assert digest(tmp_path / 'mine.csv') == digest(tables['csv'][0])
    not_a_bag = tmp_path / 'notes.txt'
    not_a_bag.write_text('not a bag')
    refusals = [
        (export(venv_bin, ros_env, tmp_path, processed, '--table', 'csv'),
         'drive.csv exists; use --overwrite'),
        (export(venv_bin, ros_env, tmp_path, not_a_bag), 'notes.txt: not an MCAP file'),
        (export(venv_bin, ros_env, tmp_path, SAMPLE), 'sample_drive: no <ns>/tire_state'),
        (export(venv_bin, ros_env, tmp_path, tmp_path / 'missing'), 'missing: no such bag'),
        (export(venv_bin, ros_env, tmp_path, processed, '-o', tmp_path / 'nope' / 't.csv'),
         't.csv: cannot write the table'),
    ]
    for result, text in refusals:
        assert result.returncode == 2 and text in result.stderr, result.stderr
        assert 'Traceback' not in result.stderr
    assert not (tmp_path / 'notes.parquet').exists()
    again = export(venv_bin, ros_env, tmp_path, processed, '--table', 'csv', '--overwrite')
    assert again.returncode == 0, again.stderr


# ------------------------------------------------------------------ a node's live recording
def test_a_live_recording_exports_with_the_joint_state_stamps(tmp_path):
    """A node with ``record: true`` in joint_state mode: stamps are the JointState's."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    from node_harness import Peer, start_node
    bag = tmp_path / 'live'
    node = start_node(tmp_path, '/lv', {'record': True, 'record_path': str(bag),
                                        'wheel_speed_source': 'joint_state',
                                        'wheel_joint': 'lv_wheel_joint'})
    peer = Peer('tire_table_peer')
    sent = []
    try:
        deflection = peer.publisher(Float64, '/lv/deflection', 100)
        joints = peer.publisher(JointState, '/lv/joint_states', 100)
        states = peer.collect(Float64MultiArray, '/lv/tire_state', 100)
        assert peer.wait_for_graph([deflection, joints], ['/lv/tire_state'], timeout=60.0), \
            node.output()

        # Each wheel speed is a JointState with a stamp of its own (1000 s + k) and speed
        # 30 + k rad/s; the deflection goes first each time (topics keep no order between
        # them), until the node has published 20 states.
        deadline = time.monotonic() + 60.0
        while len(states) < 20 and time.monotonic() < deadline:
            deflection.publish(Float64(data=0.02))
            peer.spin_for(0.02)
            msg = JointState(name=['lv_wheel_joint'], velocity=[30.0 + len(sent)])
            msg.header.stamp.sec, msg.header.stamp.nanosec = 1_000 + len(sent), 250
            sent.append((1_000 + len(sent)) * 1_000_000_000 + 250)
            joints.publish(msg)
            peer.spin_for(0.02)
        assert len(states) >= 20, node.output()
    finally:
        code = node.stop()
        peer.close()
    assert code == 0, node.output()
    got = read_columns(bag)
    with BagReader(bag) as reader:
        times, datas = reader.read_topic('/lv/tire_state')
        assert '/lv/joint_states' in reader.topics      # the node's recording, inputs too
    _labels, state = decode_multiarray(datas)
    assert len(got['stamp_ns']) == len(times) >= 20
    assert set(got['wheel'].tolist()) == {'lv'}
    assert set(got['stamp_ns'].tolist()) <= set(sent)
    assert np.all(got['stamp_ns'] != got['log_time_ns'])   # the input's stamp, not log time
    order = np.argsort(got['stamp_ns'])
    assert np.array_equal(got['stamp_ns'], got['stamp_ns'][order])
    assert sorted(got['log_time_ns'].tolist()) == times.tolist()
    assert np.array_equal(np.sort(got['omega_rad_s']), np.sort(state[:, 0]))
    for stamp, omega in zip(got['stamp_ns'].tolist(), got['omega_rad_s'].tolist()):
        assert omega == 30.0 + sent.index(stamp)               # each row its own input
    assert os.listdir(tmp_path).count('live') == 1
