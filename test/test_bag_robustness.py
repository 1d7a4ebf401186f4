"""
Bags survive their writer: SIGKILL, a full disk, torn files; repair finishes them.

The durability promise under test: a killed writer loses at most the open chunk, i.e. the
messages of the last ``max_chunk_duration_ns``; everything older is readable from the
unfinished file and kept by ``tire-shell bag repair``.
"""

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap

from mcap.reader import make_reader
import numpy as np
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_typestore, Stores

from tire_shell_ros.bag import BagError, BagReader, BagWriteError, BagWriter, metadata
from tire_shell_ros.bag.cdr import decode_float64, encode_float64
from tire_shell_ros.bag.repair import repair_bag

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
WINDOW_NS = 200_000_000

WRITER_SCRIPT = textwrap.dedent("""
    import struct, sys, time
    from tire_shell_ros.bag import BagWriter
    writer = BagWriter(sys.argv[1], max_chunk_duration_ns=int(sys.argv[2]))
    writer.add_topic('/fl/wheel_speed', 'std_msgs/msg/Float64')
    i = 0
    while True:
        now = time.time_ns()
        writer.write('/fl/wheel_speed', b'\\x00\\x01\\x00\\x00' + struct.pack('<d', i), now)
        if i % 20 == 0:
            print(i, now, flush=True)
        i += 1
        time.sleep(0.0005)
""")

ENOSPC_SCRIPT = textwrap.dedent("""
    import json, resource, signal, struct, sys
    from tire_shell_ros.bag import BagWriteError, BagWriter
    # A file-size limit stands in for a full disk: writes past it fail with EFBIG instead of
    # killing the process with SIGXFSZ.
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
    writer = BagWriter(sys.argv[1], compression='none', chunk_size=16 * 1024)
    writer.add_topic('/fl/deflection', 'std_msgs/msg/Float64')
    written = 0
    error = ''
    try:
        for i in range(1_000_000):
            writer.write('/fl/deflection', b'\\x00\\x01\\x00\\x00' + struct.pack('<d', i),
                         1_000_000_000 + i * 1000)
            written = i + 1
    except BagWriteError as exc:
        error = str(exc)
    on_disk = writer.counts()['/fl/deflection']
    try:
        writer.finish()
        finish_error = ''
    except BagWriteError as exc:
        finish_error = str(exc)
    print(json.dumps({'written': written, 'error': error, 'on_disk': on_disk,
                      'finish_error': finish_error}))
""")


def _child_env():
    env = dict(os.environ)
    env.pop('COVERAGE_PROCESS_START', None)
    return env


def _validate_with_mcap(path):
    count = 0
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        for _schema, _channel, _message in reader.iter_messages():
            count += 1
        assert reader.get_summary() is not None
    return count


def _descriptors_on(path):
    """Return this process's open file descriptors that point at ``path``."""
    target = os.path.realpath(path)
    found = []
    for fd in os.listdir('/proc/self/fd'):
        try:
            if os.readlink(f'/proc/self/fd/{fd}') == target:
                found.append(fd)
        except OSError:   # the descriptor listdir itself used, closed by now
            pass
    return found


def _half_written(bag):
    """Return a writer with fsync on: 50 messages in a finished chunk, 50 in the open one."""
    writer = BagWriter(bag, fsync=True, compression='none')
    writer.add_topic('/fl/deflection', 'std_msgs/msg/Float64')
    datas = encode_float64(np.arange(100.0))
    for i, data in enumerate(datas):
        writer.write('/fl/deflection', data, 1_000_000_000 + i * 1_000_000)
        if i == 49:
            writer.flush()
    return writer


@pytest.mark.parametrize('failing', ['last chunk', 'summary'])
def test_fsync_failure_in_finish_still_closes_the_file_and_writes_metadata(
        tmp_path, monkeypatch, failing):
    """finish()'s first fsync is the open chunk's, its second the summary's: either fails."""
    bag = tmp_path / 'sync'
    writer = _half_written(bag)
    mcap_file = bag / 'sync_0.mcap'
    assert _descriptors_on(mcap_file)
    real_fsync, calls = os.fsync, []
    target = os.path.realpath(mcap_file)

    def fsync(fd):
        # The .mcap file's fsyncs are counted (metadata.yaml and its folder are synced too).
        if os.readlink(f'/proc/self/fd/{fd}') == target:
            calls.append(fd)
            if len(calls) == (1 if failing == 'last chunk' else 2):
                raise OSError(errno.EIO, 'Input/output error')
        real_fsync(fd)
    monkeypatch.setattr(os, 'fsync', fsync)
    with pytest.raises(BagWriteError, match='sync_0.mcap: fsync failed'):
        writer.finish()
    assert len(calls) == (1 if failing == 'last chunk' else 2)
    assert _descriptors_on(mcap_file) == []            # closed all the same
    meta = (bag / 'metadata.yaml').read_text()         # and metadata.yaml written
    writer.finish()                                    # nothing is left to do: quiet
    assert writer.error and 'fsync failed' in writer.error
    with pytest.raises(BagWriteError, match='fsync failed'):
        writer.write('/fl/deflection', encode_float64([0.0])[0], 2_000_000_000)
    with BagReader(bag) as reader:
        t, datas = reader.read_topic('/fl/deflection')
        unfinished = reader.unfinished
    # Both chunks reached the file before their fsync; only the summary's fsync leaves a
    # finished file, the last chunk's stops the writer before its summary.
    np.testing.assert_array_equal(decode_float64(datas), np.arange(100.0))
    if failing == 'summary':
        assert unfinished == [] and 'message_count: 100' in meta
        assert _validate_with_mcap(mcap_file) == 100
    else:
        assert unfinished == [mcap_file] and 'message_count: 50' in meta
        assert repair_bag(bag)['files'][0]['messages'] == 100


def test_finish_writes_metadata_yaml_on_a_later_call_after_it_failed(tmp_path, monkeypatch):
    bag = tmp_path / 'meta'
    writer = _half_written(bag)
    real_write = metadata.write_metadata_yaml

    def no_room(*_args):
        raise OSError(errno.ENOSPC, 'No space left on device')
    monkeypatch.setattr(metadata, 'write_metadata_yaml', no_room)
    with pytest.raises(BagWriteError, match='metadata.yaml: cannot write: No space left'):
        writer.finish()
    assert not (bag / 'metadata.yaml').exists()
    assert _descriptors_on(bag / 'meta_0.mcap') == []
    monkeypatch.setattr(metadata, 'write_metadata_yaml', real_write)
    writer.finish()                                    # room again: this call completes
    assert writer.error is None
    assert 'message_count: 100' in (bag / 'metadata.yaml').read_text()
    with BagReader(bag) as reader:
        assert reader.unfinished == [] and reader.message_count == 100
    with pytest.raises(BagError, match='finished'):
        writer.write('/fl/deflection', encode_float64([0.0])[0], 2_000_000_000)


def test_sigkill_loses_at_most_the_open_chunk_and_repair_keeps_the_rest(tmp_path):
    bag = tmp_path / 'killed'
    child = subprocess.Popen([sys.executable, '-c', WRITER_SCRIPT, str(bag), str(WINDOW_NS)],
                             stdout=subprocess.PIPE, text=True, env=_child_env())
    progress = []
    try:
        for line in child.stdout:
            progress.append(tuple(int(x) for x in line.split()))
            if len(progress) >= 120:  # about 2400 messages, well over one chunk window
                break
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    last_index, last_time = progress[-1]
    assert not (bag / 'metadata.yaml').exists()

    with BagReader(bag) as reader:
        assert reader.unfinished == [bag / 'killed_0.mcap']
        t, datas = reader.read_topic('/fl/wheel_speed')
    values = decode_float64(datas)
    # Everything older than the open-chunk window before the last progress line survived.
    old_enough = [i for i, ts in progress if ts < last_time - WINDOW_NS]
    assert old_enough, 'the child did not run long enough'
    np.testing.assert_array_equal(values[:old_enough[-1] + 1], np.arange(old_enough[-1] + 1))
    assert len(values) >= old_enough[-1] + 1
    assert np.all(np.diff(t) > 0)

    report = repair_bag(bag)
    assert report['files'][0]['messages'] == len(values)
    assert report['files'][0]['topics'] == {'/fl/wheel_speed': len(values)}
    original = bag / 'killed_0.mcap.orig'
    assert report['files'][0]['original'] == str(original)
    assert original.exists()
    assert (bag / 'metadata.yaml').exists()
    assert _validate_with_mcap(bag / 'killed_0.mcap') == len(values)
    with RosbagsReader(bag) as ref:
        ref_values = [TYPESTORE.deserialize_cdr(raw, c.msgtype).data
                      for c, _t, raw in ref.messages()]
    assert ref_values == values.tolist()
    with BagReader(bag) as reader:
        assert reader.unfinished == []
        assert reader.message_count == len(values)
    # A second repair changes nothing and keeps the .orig safe.
    again = repair_bag(bag)
    assert again['files'] == [] and original.exists()


def test_disk_full_raises_clean_error_and_leaves_a_readable_bag(tmp_path):
    bag = tmp_path / 'full'
    result = subprocess.run([sys.executable, '-c', ENOSPC_SCRIPT, str(bag)],
                            capture_output=True, text=True, env=_child_env(), timeout=120)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert 'full_0.mcap: write failed' in report['error']
    assert 'bag repair' in report['error']
    assert report['written'] > 1000
    assert report['finish_error'] == ''  # finish() after the error is quiet
    with BagReader(bag) as reader:
        t, datas = reader.read_topic('/fl/deflection')
    # Every chunk that reached the disk is readable, and metadata.yaml says what is there.
    assert len(datas) >= report['on_disk'] > 0
    np.testing.assert_array_equal(decode_float64(datas), np.arange(len(datas)))
    meta = (bag / 'metadata.yaml').read_text()
    assert f"message_count: {report['on_disk']}" in meta
    repaired = repair_bag(bag)
    assert repaired['files'][0]['messages'] == len(datas)
    assert _validate_with_mcap(bag / 'full_0.mcap') == len(datas)


def test_reader_reads_any_truncation_as_far_as_it_goes(tmp_path):
    bag = tmp_path / 'whole'
    with BagWriter(bag, chunk_size=2048, compression='zstd') as writer:
        writer.add_topic('/rr/deflection', 'std_msgs/msg/Float64')
        writer.write_batch('/rr/deflection', 10_000 + np.arange(3000) * 1000,
                           encode_float64(np.arange(3000.0)))
    data = (bag / 'whole_0.mcap').read_bytes()
    previous = 0
    for cut in np.linspace(200, len(data) - 1, 40).astype(int).tolist():
        torn = tmp_path / f'torn_{cut}.mcap'
        torn.write_bytes(data[:cut])
        with BagReader(torn) as reader:
            assert reader.unfinished == [torn]
            # Cut before its Channel record, the topic is simply not there yet.
            datas = reader.read_topics().get('/rr/deflection', (None, []))[1]
        values = decode_float64(datas)
        np.testing.assert_array_equal(values, np.arange(len(values)))  # a clean prefix
        assert len(values) >= previous
        previous = len(values)
    assert previous > 2500


def test_corrupt_chunk_is_dropped_by_repair_with_a_report(tmp_path):
    bag = tmp_path / 'corrupt'
    with BagWriter(bag, chunk_size=1024, compression='none') as writer:
        writer.add_topic('/fl/deflection', 'std_msgs/msg/Float64')
        writer.write_batch('/fl/deflection', np.arange(1000) * 1000,
                           encode_float64(np.arange(1000.0)))
    path = bag / 'corrupt_0.mcap'
    raw = bytearray(path.read_bytes())
    cut = len(raw) // 2
    raw[cut:cut + 4] = b'\xff\xff\xff\xff'  # flip bytes inside a middle chunk
    path.write_bytes(bytes(raw[:len(raw) - 200]))  # and lose the summary
    (bag / 'metadata.yaml').unlink()
    report = repair_bag(bag, keep_original=False)
    item = report['files'][0]
    assert item['lost_chunks'] >= 1
    assert 0 < item['messages'] < 1000
    assert 'original' not in item and not (bag / 'corrupt_0.mcap.orig').exists()
    assert _validate_with_mcap(path) == item['messages']


def test_repair_cli_reports_what_it_recovered(tmp_path, capsys):
    from tire_shell_ros.cli.main import main
    bag = tmp_path / 'cli'
    writer = BagWriter(bag, max_chunk_duration_ns=0, chunk_size=512)
    writer.add_topic('/fl/wheel_speed', 'std_msgs/msg/Float64')
    for i, data in enumerate(encode_float64(np.arange(500.0))):
        writer.write('/fl/wheel_speed', data, i * 1_000_000)
    writer._fd.close()  # the process "dies": no finish()
    writer._fd = None
    writer._finished = True
    assert main(['bag', 'repair', str(bag)]) == 0
    out = capsys.readouterr().out
    assert 'recovered' in out and '/fl/wheel_speed' in out and '.orig' in out
    assert main(['bag', 'repair', str(bag), '--json']) == 0
    assert json.loads(capsys.readouterr().out)['files'] == []
    assert main(['bag', 'repair', str(tmp_path / 'nothing_here')]) == 2


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_repair_keeps_topics_qos_and_compression(tmp_path, compression):
    bag = tmp_path / 'qos'
    qos = {'history': 'keep_last', 'depth': 5, 'reliability': 'best_effort',
           'durability': 'transient_local'}
    writer = BagWriter(bag, compression=compression, chunk_size=256)
    from tire_shell_ros.bag.metadata import qos_profile
    writer.add_topic('/diagnostics', 'std_msgs/msg/Float64', qos=qos_profile(**qos))
    for i, data in enumerate(encode_float64(np.arange(100.0))):
        writer.write('/diagnostics', data, 5 + i)
    writer.flush()  # every message on disk, no summary yet: what a killed recorder leaves
    truncated = (bag / 'qos_0.mcap').read_bytes()
    writer.finish()
    (bag / 'qos_0.mcap').write_bytes(truncated)
    (bag / 'metadata.yaml').unlink()
    repair_bag(bag, compression=compression)
    with BagReader(bag) as reader:
        info = reader.topics['/diagnostics']
        assert info.message_count == 100
        assert info.offered_qos_profiles[0]['reliability'] == 'best_effort'
        assert info.offered_qos_profiles[0]['durability'] == 'transient_local'
        assert info.type_description_hash.startswith('RIHS01_')
        assert reader.compression == [compression]
