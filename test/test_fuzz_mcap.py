"""
Fuzz the MCAP reader (issue 17): byte flips, insertions, deletions and truncations of a bag.

A damaged bag may be refused, read in part or read whole, but ``BagReader``, ``tire-shell
info`` (``bag_summary``) and ``process_bag`` never raise anything but ``BagError`` (or the
``CliError`` that carries one), and their memory stays bounded by the chunk limit: one run of
many damaged bags in a child process, its peak RSS growth measured.

The bags are small and written here: zstd, lz4, and uncompressed chunks whose CRCs are
zeroed (the reader then checks nothing, so damage inside the records reaches the message
index and the record walk instead of stopping at the CRC), a Float64 wheel and a JointState
wheel, with ``metadata.yaml``; mutations aim at record heads and length fields as well as at
random bytes.
"""

import json
import os
import pathlib
import shutil
import struct
import subprocess
import sys
import tempfile
import textwrap

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

from tire_shell_ros.bag import BagError, BagReader, BagWriter, mcap_format as fmt
from tire_shell_ros.bag.cdr import encode_float64
from tire_shell_ros.bag.process import process_bag
from tire_shell_ros.bag.record_walk import _walk_python, record_offsets
from tire_shell_ros.cli.bag_info import bag_summary
from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.table import build_table, GridSpec
from tire_shell_ros.tire_file import load_tire

FLOAT64 = 'std_msgs/msg/Float64'
JOINT_STATE = 'sensor_msgs/msg/JointState'
T0 = 1_000_000_000
# Small, so that a length field flipped to "huge" is refused at once, and reading stays fast.
LIMIT = 4 * 1024 * 1024
LENGTHS = (0, 1, 7, 8, 9, 31, 255, 2 ** 16, 2 ** 31, 2 ** 32 - 1, 2 ** 32, LIMIT, LIMIT + 1,
           2 ** 40, 2 ** 63, 2 ** 64 - 1)


def joint_states(n):
    """Serialize ``n`` JointStates naming the rl wheel joint."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    return [serialize_message(JointState(name=['rl_wheel_joint', 'other'],
                                         velocity=[float(i), 0.0])) for i in range(n)]


def write_source(bag, compression):
    """Write the bag the mutations start from (several chunks, two wheels, metadata.yaml)."""
    n = 60
    times = T0 + np.arange(n, dtype=np.int64) * 10_000_000
    with BagWriter(bag, compression=compression, chunk_size=700) as writer:
        for topic, msg_type, datas in (
                ('/fl/wheel_speed', FLOAT64, encode_float64(np.linspace(10, 50, n))),
                ('/fl/deflection', FLOAT64, encode_float64(np.full(n, 0.02))),
                ('/rl/joint_states', JOINT_STATE, joint_states(n)),
                ('/rl/deflection', FLOAT64, encode_float64(np.full(n, 0.02)))):
            writer.add_topic(topic, msg_type)
            writer.write_batch(topic, times, datas)
    path = next(bag.glob('*.mcap'))
    if compression == 'none':
        # Zero every chunk's CRC: damage inside the records is then not caught by it.
        data = bytearray(path.read_bytes())
        scan = fmt.FileScan(path)
        offsets = [s.record_offset for s in scan.sources if s.plain is None]
        scan.close()
        for at in offsets:
            struct.pack_into('<I', data, at + 9 + 24, 0)
        path.write_bytes(bytes(data))
    return bag


def interesting_offsets(path):
    """Byte offsets worth hitting: record heads, chunk fields, index entries, the footer."""
    scan = fmt.FileScan(path)
    found = set()
    for source in scan.sources:
        found.add(source.record_offset)
        if source.plain is None:
            head = source.record_offset + 9
            found.update({head, head + 16, head + 24, head + 28, source.data_offset - 8,
                          source.data_offset})
            found.update(pos for pos, _length in source.index.values())
    size = scan.size
    scan.close()
    found.update({0, 8, size - 8, size - 28, size - 36})
    return sorted(p for p in found if 0 <= p < size)


class Sources(dict):
    """The source bags by compression, with a short repr (hypothesis prints its arguments)."""

    def __repr__(self):
        return f'Sources({sorted(self)})'


@pytest.fixture(scope='module')
def sources(tmp_path_factory):
    root = tmp_path_factory.mktemp('fuzz_sources')
    made = Sources()
    for compression in ('zstd', 'lz4', 'none'):
        bag = write_source(root / compression, compression)
        mcap = next(bag.glob('*.mcap'))
        made[compression] = (bag, mcap.name, mcap.read_bytes(),
                             (bag / 'metadata.yaml').read_bytes(), interesting_offsets(mcap))
    return made


@pytest.fixture(scope='module')
def table():
    return build_table(load_tire('bias_ply_7.50x14'), 'viscous',
                       GridSpec(n_omega=4, n_pressure=2, n_contact=3))


MUTATION = st.one_of(
    st.tuples(st.just('flip'), st.integers(0, 2 ** 24), st.integers(1, 255)),
    st.tuples(st.just('length'), st.integers(0, 2 ** 24), st.sampled_from(LENGTHS),
              st.sampled_from([4, 8])),
    st.tuples(st.just('insert'), st.integers(0, 2 ** 24), st.binary(min_size=1, max_size=24)),
    st.tuples(st.just('delete'), st.integers(0, 2 ** 24), st.integers(1, 64)),
    st.tuples(st.just('truncate'), st.integers(0, 2 ** 24)),
)
EXAMPLE = st.tuples(st.sampled_from(['zstd', 'lz4', 'none']),
                    st.sampled_from(['mcap'] * 5 + ['metadata']),
                    st.booleans(),                        # aim at an interesting offset
                    st.lists(MUTATION, min_size=1, max_size=4))


def mutate(data, mutations, offsets=None):
    """Apply ``mutations`` to ``data``; positions wrap (or pick from ``offsets``)."""
    data = bytearray(data)
    for kind, position, *args in mutations:
        if not data:
            break
        size = len(data)
        at = offsets[position % len(offsets)] % size if offsets else position % size
        if kind == 'flip':
            data[at] ^= args[0]
        elif kind == 'length':
            value, width = args
            raw = (value % 2 ** (8 * width)).to_bytes(width, 'little')
            data[at:at + width] = raw[:max(0, size - at)]
        elif kind == 'insert':
            data[at:at] = args[0]
        elif kind == 'delete':
            del data[at:at + args[0]]
        else:
            del data[at:]
    return bytes(data)


def damaged_bag(folder, source, target, aim, mutations):
    """Copy ``source`` into ``folder`` with its .mcap (or metadata.yaml) mutated."""
    bag, mcap_name, mcap, meta, offsets = source
    shutil.copytree(bag, folder)
    if target == 'mcap':
        (folder / mcap_name).write_bytes(mutate(mcap, mutations, offsets if aim else None))
    else:
        (folder / 'metadata.yaml').write_bytes(mutate(meta, mutations))
    return folder


def read_everything(folder, out, table):
    """Every reading entry point; return what was read (a BagError may end any of them)."""
    got = {}
    try:
        got['info'] = bag_summary(folder, max_chunk_bytes=LIMIT)['message_count']
    except CliError:
        pass
    try:
        with BagReader(folder, max_chunk_bytes=LIMIT) as reader:
            got['topics'] = {t: len(d) for t, (_times, d) in reader.read_topics().items()}
            got['messages'] = sum(1 for _ in reader.messages())
    except BagError:
        pass
    try:
        got['process'] = process_bag(folder, out, table, overwrite=True,
                                     max_chunk_bytes=LIMIT)['messages_out']
    except BagError:
        pass
    return got


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(example=EXAMPLE)
def test_a_damaged_bag_raises_only_bag_errors(sources, table, example):
    compression, target, aim, mutations = example
    with tempfile.TemporaryDirectory() as tmp:
        folder = damaged_bag(pathlib.Path(tmp) / 'bag', sources[compression], target, aim,
                             mutations)
        read_everything(folder, pathlib.Path(tmp) / 'out', table)
        assert sorted(os.listdir(tmp)) in (['bag'], ['bag', 'out'])   # nothing partial left


RECORD = st.tuples(st.sampled_from([0, 3, 4, 5, 5, 5, 0x80]), st.integers(0, 40))


@settings(max_examples=300, deadline=None)
@given(records=st.lists(RECORD, max_size=40), tail=st.binary(max_size=12),
       wanted=st.sampled_from([(5, -1, 22), (3, 4, 0), (5, -1, 0)]))
def test_the_compiled_record_walk_is_the_struct_loop(records, tail, wanted):
    """record_walk's numba walk (what reads a chunk without index) finds what a loop finds."""
    data = b''.join(fmt.record(opcode, bytes(length)) for opcode, length in records) + tail
    compiled, short_at = record_offsets(data, *wanted)
    looped, looped_short_at = _walk_python(data, *wanted)
    assert compiled.tolist() == looped.tolist() and short_at == looped_short_at


def test_the_undamaged_sources_read_whole(sources, table, tmp_path):
    for compression, (bag, *_rest) in sources.items():
        got = read_everything(bag, tmp_path / compression, table)
        assert got['info'] == got['messages'] == 240, compression
        assert got['process'] > 0


CHILD = textwrap.dedent("""
    import json, pathlib, random, resource, sys, tempfile
    sys.path.insert(0, sys.argv[1])
    import test_fuzz_mcap as fuzz
    sources = json.loads(sys.argv[2])
    table = fuzz.build_table(fuzz.load_tire('bias_ply_7.50x14'), 'viscous',
                             fuzz.GridSpec(n_omega=4, n_pressure=2, n_contact=3))
    loaded = {}
    for name, (bag, mcap_name) in sources.items():
        bag = pathlib.Path(bag)
        mcap = (bag / mcap_name).read_bytes()
        loaded[name] = (bag, mcap_name, mcap, (bag / 'metadata.yaml').read_bytes(),
                        fuzz.interesting_offsets(bag / mcap_name))
    rng = random.Random(17)

    def one(tmp, i):
        name = rng.choice(sorted(loaded))
        mutations = []
        for _ in range(rng.randint(1, 4)):
            kind = rng.choice(['flip', 'length', 'length', 'insert', 'delete', 'truncate'])
            position = rng.randrange(2 ** 24)
            if kind == 'flip':
                mutations.append((kind, position, rng.randint(1, 255)))
            elif kind == 'length':
                mutations.append((kind, position, rng.choice(fuzz.LENGTHS),
                                  rng.choice([4, 8])))
            elif kind == 'insert':
                mutations.append((kind, position, rng.randbytes(rng.randint(1, 24))))
            elif kind == 'delete':
                mutations.append((kind, position, rng.randint(1, 64)))
            else:
                mutations.append((kind, position))
        folder = fuzz.damaged_bag(pathlib.Path(tmp) / f'bag{i}', loaded[name], 'mcap',
                                  rng.random() < 0.7, mutations)
        fuzz.read_everything(folder, pathlib.Path(tmp) / f'out{i}', table)

    with tempfile.TemporaryDirectory() as tmp:
        for i in range(5):                       # warm: every import and cache in place
            one(tmp, i)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        for i in range(5, int(sys.argv[3])):
            one(tmp, i)
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({'before_kib': before, 'after_kib': after}))
""")


def test_damaged_bags_stay_within_the_memory_the_limits_allow(sources):
    """300 damaged bags in one child: its peak RSS grows by at most about twice the limit."""
    here = pathlib.Path(__file__).resolve().parent
    listing = {name: [str(bag), mcap_name] for name, (bag, mcap_name, *_r) in sources.items()}
    run = subprocess.run([sys.executable, '-c', CHILD, str(here), json.dumps(listing), '300'],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    peaks = json.loads(run.stdout.strip().splitlines()[-1])
    growth_mib = (peaks['after_kib'] - peaks['before_kib']) / 1024
    assert growth_mib < 2 * LIMIT / 2 ** 20 + 16, peaks
