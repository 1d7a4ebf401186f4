"""
Bag writer and reader: every bag we write is read back by two independent readers.

The independent readers are ``rosbags`` (its own rosbag2 implementation and CDR deserializer)
and ``mcap``'s reader with CRC validation decoding with ``mcap_ros2``. Bags written by rosbags
and by rosbag2 itself (shared test bags) are read by :class:`BagReader`.
"""

import json
import pathlib

from hypothesis import given, settings, strategies as st
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader, StoragePlugin, Writer as RosbagsWriter
from rosbags.typesys import get_typestore, Stores
import yaml

from tire_shell_ros.bag import BagError, BagExistsError, BagReader, BagWriter, ros_schema_text
from tire_shell_ros.bag.cdr import (
    decode_float64,
    decode_joint_velocity,
    encode_float64,
    read_float64,
    read_joint_velocity,
)
from tire_shell_ros.bag.schemas import type_hash

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
T0_NS = 1_700_000_000_123_456_789
SHARED_BAGS = pathlib.Path(__file__).resolve().parents[2] / 'shared' / 'rosbag2_bags'
if not SHARED_BAGS.is_dir():
    SHARED_BAGS = pathlib.Path('/work/shared/rosbag2_bags')


def wrench_cdr(i):
    """CDR bytes of a geometry_msgs/WrenchStamped, serialized by rosbags (independent)."""
    Header = TYPESTORE.types['std_msgs/msg/Header']
    Time = TYPESTORE.types['builtin_interfaces/msg/Time']
    Wrench = TYPESTORE.types['geometry_msgs/msg/Wrench']
    Vector3 = TYPESTORE.types['geometry_msgs/msg/Vector3']
    WrenchStamped = TYPESTORE.types['geometry_msgs/msg/WrenchStamped']
    msg = WrenchStamped(
        header=Header(stamp=Time(sec=1_700_000_000 + i // 100, nanosec=(i % 100) * 10_000_000),
                      frame_id='fl_contact'),
        wrench=Wrench(force=Vector3(x=-float(i), y=0.0, z=4000.0 + i),
                      torque=Vector3(x=0.0, y=0.5 * i, z=0.0)))
    return TYPESTORE.serialize_cdr(msg, 'geometry_msgs/msg/WrenchStamped')


def write_sample(bag_dir, count=600, **options):
    """Write Float64 and WrenchStamped topics, interleaved, 1 ms apart; return expectations."""
    expected = []
    with BagWriter(bag_dir, **options) as writer:
        writer.add_topic('/fl/wheel_speed', 'std_msgs/msg/Float64')
        writer.add_topic('/fl/tire_wrench', 'geometry_msgs/msg/WrenchStamped')
        speeds = encode_float64(np.arange(count) * 0.25)
        for i in range(count):
            t = T0_NS + i * 1_000_000
            writer.write('/fl/wheel_speed', speeds[i], t)
            expected.append(('/fl/wheel_speed', t, i * 0.25))
            if i % 3 == 0:
                writer.write('/fl/tire_wrench', wrench_cdr(i), t + 1, publish_time_ns=t - 5)
                expected.append(('/fl/tire_wrench', t + 1, 4000.0 + i))
    return expected


def read_with_rosbags(bag_dir):
    """Decode every message with rosbags; return (topic, log time, value) and connections."""
    got = []
    with RosbagsReader(bag_dir) as reader:
        connections = list(reader.connections)
        for connection, timestamp, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, connection.msgtype)
            value = msg.data if connection.msgtype == 'std_msgs/msg/Float64' else \
                msg.wrench.force.z
            got.append((connection.topic, timestamp, value))
    return got, connections


def read_with_mcap(path):
    """Decode every message with mcap + mcap_ros2, CRCs validated; return triples and reader."""
    got = []
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        header = reader.get_header()
        metadata = list(reader.iter_metadata())
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=True):
            value = decoded.data if schema.name == 'std_msgs/msg/Float64' else \
                decoded.wrench.force.z
            got.append((channel.topic, message.log_time, value))
    return got, summary, header, metadata


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_round_trip_three_readers(tmp_path, compression):
    bag = tmp_path / 'drive'
    expected = write_sample(bag, compression=compression, chunk_size=4096)
    assert sorted((bag).iterdir()) == [bag / 'drive_0.mcap', bag / 'metadata.yaml']

    got, connections = read_with_rosbags(bag)
    assert got == expected
    assert {c.topic: c.msgtype for c in connections} == {
        '/fl/wheel_speed': 'std_msgs/msg/Float64',
        '/fl/tire_wrench': 'geometry_msgs/msg/WrenchStamped'}

    got, summary, header, metadata = read_with_mcap(bag / 'drive_0.mcap')
    assert got == expected
    assert header.profile == 'ros2'
    assert header.library.startswith('tire_shell_ros')
    assert summary.statistics.message_count == len(expected)
    assert summary.statistics.chunk_count > 1  # 4 KiB chunks
    assert {c.compression for c in summary.chunk_indexes} == {
        '' if compression == 'none' else compression}
    assert [m.name for m in metadata] == ['rosbag2']
    embedded = yaml.safe_load(metadata[0].metadata['serialized_metadata'])
    assert embedded['version'] == 9
    assert embedded['message_count'] == len(expected)

    with BagReader(bag) as reader:
        messages = list(reader.messages())
        assert reader.unfinished == []
        assert reader.message_count == len(expected)
        assert reader.start_time_ns == T0_NS
        assert reader.compression == [compression]
    assert [(m.topic, m.log_time_ns) for m in messages] == [(t, ts) for t, ts, _v in expected]
    wrench = [m for m in messages if m.topic == '/fl/tire_wrench']
    assert wrench[0].msg_type == 'geometry_msgs/msg/WrenchStamped'
    assert wrench[0].data == wrench_cdr(0)
    assert wrench[1].publish_time_ns == wrench[1].log_time_ns - 6


def test_schema_channel_and_metadata_follow_rosbag2(tmp_path):
    bag = tmp_path / 'meta'
    write_sample(bag, count=30)
    with open(bag / 'meta_0.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    schemas = {s.name: s for s in summary.schemas.values()}
    wrench = schemas['geometry_msgs/msg/WrenchStamped']
    assert wrench.encoding == 'ros2msg'
    text = wrench.data.decode()
    assert text == ros_schema_text('geometry_msgs/msg/WrenchStamped')
    for dep in ('geometry_msgs/Wrench', 'geometry_msgs/Vector3', 'std_msgs/Header',
                'builtin_interfaces/Time'):
        assert text.count('=' * 80 + '\nMSG: ' + dep + '\n') == 1
    channels = {c.topic: c for c in summary.channels.values()}
    channel = channels['/fl/tire_wrench']
    assert channel.message_encoding == 'cdr'
    assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
    assert channel.metadata['topic_type_hash'] == type_hash('geometry_msgs/msg/WrenchStamped')
    qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
    assert qos[0]['reliability'] == 'reliable' and qos[0]['history'] == 'keep_last'

    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['meta_0.mcap']
    assert info['message_count'] == 40
    assert info['duration']['nanoseconds'] == 29 * 1_000_000
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert topics['/fl/wheel_speed']['message_count'] == 30
    assert topics['/fl/tire_wrench']['topic_metadata']['offered_qos_profiles'][0][
        'durability'] == 'volatile'
    assert topics['/fl/wheel_speed']['topic_metadata']['type_description_hash'] == \
        type_hash('std_msgs/msg/Float64')


def test_refuses_existing_bag_unless_overwrite(tmp_path):
    bag = tmp_path / 'twice'
    write_sample(bag, count=10)
    with pytest.raises(BagExistsError, match='twice'):
        BagWriter(bag)
    keep = bag / 'notes.txt'
    keep.write_text('mine')
    write_sample(bag, count=20, overwrite=True)
    assert keep.read_text() == 'mine'
    with BagReader(bag) as reader:
        assert reader.topics['/fl/wheel_speed'].message_count == 20


def test_errors_name_the_bag(tmp_path):
    with BagWriter(tmp_path / 'e') as writer:
        with pytest.raises(BagError, match=r'e: topic /nope was not added'):
            writer.write('/nope', b'', 0)
        with pytest.raises(BagError, match='no_such_pkg'):
            writer.add_topic('/x', 'no_such_pkg/msg/Thing')
    with pytest.raises(BagError, match='missing_bag'):
        BagReader(tmp_path / 'missing_bag')
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='junk.mcap: not an MCAP file'):
        BagReader(junk)


def test_finish_is_idempotent_and_context_manager_finishes(tmp_path):
    writer = BagWriter(tmp_path / 'idem')
    writer.add_topic('/a', 'std_msgs/msg/Float64')
    writer.write('/a', encode_float64([1.0])[0], T0_NS)
    writer.finish()
    writer.finish()
    with BagReader(tmp_path / 'idem') as reader:
        assert reader.message_count == 1 and reader.unfinished == []


def test_split_by_size_all_readers_see_every_message(tmp_path):
    bag = tmp_path / 'split'
    expected = write_sample(bag, count=3000, chunk_size=8 * 1024, max_bagfile_size=40 * 1024)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    files = info['relative_file_paths']
    assert len(files) >= 3
    assert files == [f'split_{i}.mcap' for i in range(len(files))]
    assert sum(f['message_count'] for f in info['files']) == len(expected)
    for name in files[:-1]:  # each file closes once it passed the limit, by at most a chunk
        assert 40 * 1024 <= (bag / name).stat().st_size < 40 * 1024 + 16 * 1024
    got, _connections = read_with_rosbags(bag)
    assert got == expected
    mcap_got = []
    for name in files:
        mcap_got += read_with_mcap(bag / name)[0]
    assert mcap_got == expected
    with BagReader(bag) as reader:
        assert [(m.topic, m.log_time_ns) for m in reader.messages()] == [
            (t, ts) for t, ts, _v in expected]


def test_split_by_duration(tmp_path):
    bag = tmp_path / 'dur'
    expected = write_sample(bag, count=2500, max_chunk_duration_ns=100_000_000,
                            max_bagfile_duration_ns=1_000_000_000)
    with BagReader(bag) as reader:
        assert len(reader.files) == 3  # 2.5 s of messages, 1 s per file
        assert reader.message_count == len(expected)
    got, _connections = read_with_rosbags(bag)
    assert got == expected


def test_chunks_close_by_log_time(tmp_path):
    bag = tmp_path / 'timed'
    write_sample(bag, count=2000, max_chunk_duration_ns=250_000_000)
    with open(bag / 'timed_0.mcap', 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    spans = [c.message_end_time - c.message_start_time for c in chunks]
    assert len(chunks) == 8  # 2 s of messages in 250 ms chunks
    # A chunk closes with the first message that makes it span the limit, so it holds at most
    # one message interval (1 ms here) more; the open chunk always spans less than the limit.
    assert max(spans) <= 250_000_000 + 1_000_000


def test_batch_write_and_batch_read(tmp_path):
    bag = tmp_path / 'batch'
    times = T0_NS + np.arange(20_000, dtype=np.int64) * 1_000_000
    values = np.sin(np.arange(20_000) * 0.01)
    with BagWriter(bag, chunk_size=64 * 1024) as writer:
        writer.add_topic('/rl/deflection', 'std_msgs/msg/Float64')
        writer.add_topic('/rl/tire_wrench', 'geometry_msgs/msg/WrenchStamped')
        writer.write_batch('/rl/deflection', times, encode_float64(values))
        writer.write_batch('/rl/tire_wrench', times[:50] + 7, [wrench_cdr(i) for i in range(50)])
    with BagReader(bag) as reader:
        t, datas = reader.read_topic('/rl/deflection')
        np.testing.assert_array_equal(t, times)
        np.testing.assert_array_equal(decode_float64(datas), values)
        batches = reader.read_topics()
        assert len(batches['/rl/tire_wrench'][1]) == 50
        merged = list(reader.messages())
    assert [m.log_time_ns for m in merged] == sorted(m.log_time_ns for m in merged)
    got, _connections = read_with_rosbags(bag)
    assert len(got) == 20_050
    assert read_with_mcap(bag / 'batch_0.mcap')[0] == sorted(got, key=lambda g: g[1])


def test_float64_cdr_helpers_match_rosbags():
    values = [0.0, -1.5, 1e300, float('inf')]
    datas = encode_float64(values)
    for value, data in zip(values, datas):
        ref = TYPESTORE.serialize_cdr(TYPESTORE.types['std_msgs/msg/Float64'](data=value),
                                      'std_msgs/msg/Float64')
        assert data == ref
    np.testing.assert_array_equal(decode_float64(datas), values)
    big_endian = TYPESTORE.serialize_cdr(TYPESTORE.types['std_msgs/msg/Float64'](data=2.5),
                                         'std_msgs/msg/Float64', little_endian=False)
    assert decode_float64([big_endian]).tolist() == [2.5]


def test_float64_fast_reader_agrees_with_the_decoder():
    datas = encode_float64([0.0, -1.5, 1e300, float('inf')])
    assert [read_float64(d) for d in datas] == decode_float64(datas).tolist()


_JOINT_NAMES = st.text(st.sampled_from('abz_0é'), max_size=6)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999), st.text('fxy', max_size=7),
       st.lists(_JOINT_NAMES, max_size=4), st.lists(st.floats(width=64), max_size=4),
       st.lists(st.floats(width=64), max_size=4), _JOINT_NAMES)
def test_joint_state_fast_reader_agrees_with_the_validating_decoder(
        sec, nanosec, frame_id, names, position, velocity, joint):
    """The node's reader and the bags' decoder, on bytes from an independent serializer."""
    types = TYPESTORE.types
    msg = types['sensor_msgs/msg/JointState'](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
            frame_id=frame_id),
        name=names, position=np.array(position), velocity=np.array(velocity),
        effort=np.array([], dtype=np.float64))
    has = joint in names and names.index(joint) < len(velocity)
    for little_endian in (True, False):
        data = bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState',
                                             little_endian=little_endian))
        stamps, values, found = decode_joint_velocity([data], joint)
        assert found.tolist() == [has] and stamps.tolist() == [sec * 1_000_000_000 + nanosec]
        fast = read_joint_velocity(data, joint.encode())
        # The fast reader takes little endian only and otherwise leaves the message alone.
        assert (fast is not None) == (has and little_endian)
        if has:
            expected = velocity[names.index(joint)]
            np.testing.assert_array_equal(values, [expected])
            if fast is not None:
                assert fast[:2] == (sec, nanosec)
                np.testing.assert_array_equal([fast[2]], [expected])


def test_reads_bags_written_by_rosbags(tmp_path):
    bag = tmp_path / 'by_rosbags'
    Float64 = TYPESTORE.types['std_msgs/msg/Float64']
    with RosbagsWriter(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        a = writer.add_connection('/fr/wheel_speed', 'std_msgs/msg/Float64', typestore=TYPESTORE)
        b = writer.add_connection('/fr/deflection', 'std_msgs/msg/Float64', typestore=TYPESTORE)
        for i in range(500):
            writer.write(a, T0_NS + i * 5_000_000,
                         TYPESTORE.serialize_cdr(Float64(data=float(i)), 'std_msgs/msg/Float64'))
            writer.write(b, T0_NS + i * 5_000_000 + 10, TYPESTORE.serialize_cdr(
                Float64(data=0.02 + i * 1e-6), 'std_msgs/msg/Float64'))
    with BagReader(bag) as reader:
        assert reader.unfinished == []
        assert {t: i.message_count for t, i in reader.topics.items()} == {
            '/fr/wheel_speed': 500, '/fr/deflection': 500}
        assert reader.topics['/fr/deflection'].msg_type == 'std_msgs/msg/Float64'
        messages = list(reader.messages())
        t, datas = reader.read_topic('/fr/wheel_speed')
    assert [m.log_time_ns for m in messages] == sorted(m.log_time_ns for m in messages)
    assert messages[1].topic == '/fr/deflection'
    np.testing.assert_array_equal(decode_float64(datas), np.arange(500.0))
    np.testing.assert_array_equal(t, T0_NS + np.arange(500) * 5_000_000)


def test_sample_drive_bag_is_plausible(source_root):
    bag = source_root / 'bags' / 'sample_drive'
    assert sum(p.stat().st_size for p in bag.iterdir()) < 4 * 1024 * 1024
    with BagReader(bag) as reader:
        assert reader.unfinished == []
        assert 55e9 <= reader.duration_ns <= 65e9
        batches = reader.read_topics()
    for wheel in ('fl', 'fr', 'rl', 'rr'):
        t, speed = batches[f'/{wheel}/wheel_speed']
        assert len(t) / (reader.duration_ns / 1e9) >= 199.0  # at least 200 Hz
        omega = decode_float64(speed)
        deflection = decode_float64(batches[f'/{wheel}/deflection'][1])
        v_kmh = omega * 0.339 * 3.6
        assert v_kmh[0] < 1.0 and v_kmh[-1] < 1.0  # starts and ends at rest
        assert 115.0 < v_kmh.max() < 130.0  # reaches 120 km/h
        at_rest = deflection[:200]
        theta0 = np.arccos(1.0 - at_rest.mean() / 0.339)
        assert 0.020 <= at_rest.mean() <= 0.026 and 0.33 <= theta0 <= 0.40
        assert deflection.std() > 5e-4  # load transfer and road roughness show
    front = decode_float64(batches['/fl/deflection'][1])
    rear = decode_float64(batches['/rl/deflection'][1])
    t_s = (batches['/fl/deflection'][0] - batches['/fl/deflection'][0][0]) / 1e9
    braking = (t_s > 40) & (t_s < 48)
    # Braking pitches the car nose down: the front tires deflect more than at cruise.
    cruise = (t_s > 31) & (t_s < 35)
    assert front[braking].mean() > front[cruise].mean() + 1e-3
    assert rear[braking].mean() < rear[cruise].mean() - 1e-3


def test_sample_drive_is_deterministic(tmp_path, source_root):
    from tire_shell_ros.bag.sample_drive import generate
    a = generate(duration_s=2.0)
    b = generate(duration_s=2.0)
    np.testing.assert_array_equal(a['fl']['deflection_m'], b['fl']['deflection_m'])
    with BagReader(source_root / 'bags' / 'sample_drive') as reader:
        t, datas = reader.read_topic('/rr/deflection')
    full = generate()
    np.testing.assert_array_equal(decode_float64(datas), full['rr']['deflection_m'])


shared = pytest.mark.skipif(not SHARED_BAGS.is_dir(), reason='shared rosbag2 bags absent')


@shared
@pytest.mark.parametrize('name', ['talker', 'wbag', 'cdr_test', 'rewriter_a'])
def test_reads_rosbag2_written_bags(name):
    bag = SHARED_BAGS / name
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    with BagReader(bag) as reader:
        assert reader.unfinished == []
        assert reader.message_count == info['message_count']
        counts = {t['topic_metadata']['name']: t['message_count']
                  for t in info['topics_with_message_count']}
        assert {t: i.message_count for t, i in reader.topics.items()} == counts
        messages = list(reader.messages())
        assert len(messages) == info['message_count']
        times = [m.log_time_ns for m in messages]
        assert times == sorted(times)
        # rosbags skips some of these older files, so the reference here is mcap's reader.
        ref = []
        for path in reader.files:
            with open(path, 'rb') as stream:
                ref += [(c.topic, m.log_time, m.data) for _s, c, m in make_reader(
                    stream, validate_crcs=True).iter_messages(log_time_order=True)]
        assert sorted(ref, key=lambda r: r[1]) == [(m.topic, m.log_time_ns, m.data)
                                                   for m in messages]


@shared
def test_info_cli_on_rosbag2_bag(capsys):
    from tire_shell_ros.cli.main import main
    assert main(['info', str(SHARED_BAGS / 'talker'), '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    topics = {t['name']: t for t in info['topics']}
    assert topics['/topic']['type'] == 'std_msgs/msg/String'
    assert topics['/topic']['message_count'] == 10
    assert info['message_count'] == 20
    assert info['compression'] == ['zstd']
    assert info['duration_ns'] == 4531096768


def test_info_cli_text_and_errors(capsys, source_root):
    from tire_shell_ros.cli.main import main
    assert main(['info', str(source_root / 'bags' / 'sample_drive')]) == 0
    out = capsys.readouterr().out
    assert '/fl/wheel_speed' in out and 'std_msgs/msg/Float64' in out and '96000' in out
    assert main(['info', '/no/such/bag']) == 2
    assert '/no/such/bag' in capsys.readouterr().err
