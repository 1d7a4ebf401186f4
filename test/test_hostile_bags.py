"""
Bags crafted as an attacker would (issue 17): each test builds its hostile input itself.

- A bag folder never reaches outside itself: ``metadata.yaml`` naming ``../`` or absolute
  paths, links that leave the folder, links planted where repair and the writer write. The
  verbs refuse with one line and exit 2 before reading or writing anything, and a sibling
  folder hashed before and after is untouched.
- Bombs and sizes: zstd and lz4 chunks declaring huge sizes or expanding beyond what they
  declare are refused, with the peak memory of the CLI child measured and bounded.
- ``tire-shell process`` ends in one line and exit 2 (never a traceback) on bad bags, handles
  empty wheels, leaves no partial output, and skips malformed messages as the node does.
- A malformed ``metadata.yaml`` (wrong shapes, deep nesting, aliases, too large) is refused.
"""

import hashlib
import json
import os
import pathlib
import shutil
import struct
import subprocess
import sys
import textwrap

from mcap.writer import Writer as McapWriter
import numpy as np
import pytest
import zstandard

from tire_shell_ros.bag import BagError, BagReader, BagWriter, limits, mcap_format as fmt
from tire_shell_ros.bag.cdr import decode_float64, decode_joint_velocity, encode_float64
from tire_shell_ros.bag.errors import BagLimitError, BagPathError
from tire_shell_ros.bag.process import process_bag
from tire_shell_ros.bag.repair import repair_bag
from tire_shell_ros.chunk_limit_option import byte_count, DEFAULT_MAX_CHUNK
from tire_shell_ros.cli.main import main as tire_shell
from tire_shell_ros.table import build_table, GridSpec
from tire_shell_ros.tire_file import load_tire

FLOAT64 = 'std_msgs/msg/Float64'
N = 200
T0 = 1_000_000_000
MIB = 1024 * 1024


# -- helpers --------------------------------------------------------------------------------

def write_drive(bag, n=N, compression='zstd'):
    """Write a small finished bag: one wheel, ``n`` speed and deflection messages at 100 Hz."""
    times = T0 + np.arange(n, dtype=np.int64) * 10_000_000
    with BagWriter(bag, compression=compression, chunk_size=2048) as writer:
        for topic, values in (('/fl/deflection', np.full(n, 0.02)),
                              ('/fl/wheel_speed', np.linspace(10.0, 60.0, n))):
            writer.add_topic(topic, FLOAT64)
            writer.write_batch(topic, times, encode_float64(values))
    return bag


def unfinished_copy(good_mcap, target):
    """Write the first 60 % of a finished file: what a killed recorder leaves."""
    data = pathlib.Path(good_mcap).read_bytes()
    pathlib.Path(target).write_bytes(data[:len(data) * 6 // 10])
    return target


def tree_digest(root):
    """Hash every name, file content and link target under ``root`` (links not followed)."""
    digest = hashlib.sha256()
    for folder, dirs, files in os.walk(root, followlinks=False):
        dirs.sort()
        for name in sorted(dirs + files):
            path = os.path.join(folder, name)
            digest.update(os.path.relpath(path, root).encode())
            if os.path.islink(path):
                digest.update(b'link:' + os.readlink(path).encode())
            elif os.path.isfile(path):
                with open(path, 'rb') as stream:
                    digest.update(stream.read())
    return digest.hexdigest()


def run_cli(capsys, *argv):
    """Run ``tire-shell ARGV`` here; return (exit code, stdout, stderr)."""
    code = tire_shell([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def expect_refusal(code, err, *words):
    assert code == 2, err
    assert 'Traceback' not in err
    assert len(err.strip().splitlines()) == 1, err
    for word in words:
        assert word in err, err


def metadata_text(paths, extra=''):
    listed = ''.join(f'    - {json.dumps(p)}\n' for p in paths)
    return ('rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n'
            f'  relative_file_paths:\n{listed}{extra}')


@pytest.fixture(scope='module')
def table_file(tmp_path_factory):
    path = tmp_path_factory.mktemp('table') / 'table.npz'
    build_table(load_tire('bias_ply_7.50x14'), 'viscous',
                GridSpec(n_omega=4, n_pressure=2, n_contact=3)).save(path)
    return path


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory):
    return write_drive(tmp_path_factory.mktemp('good') / 'drive')


@pytest.fixture
def scene(tmp_path, good_bag):
    """Make a bag folder and, beside it, ``outside`` with a victim bag file and a text."""
    outside = tmp_path / 'outside'
    outside.mkdir()
    unfinished_copy(good_bag / 'drive_0.mcap', outside / 'victim.mcap')
    (outside / 'notes.txt').write_text('my notes\n')
    bag = tmp_path / 'bag'
    bag.mkdir()
    shutil.copy(good_bag / 'drive_0.mcap', bag / 'bag_0.mcap')
    return bag, outside


def every_verb(bag, tmp_path, table_file):
    """Return the command lines of the verbs that read a bag (repair last: it writes)."""
    return [
        ['info', bag],
        ['process', bag, '-o', tmp_path / 'processed', '--table', table_file],
        ['plot', bag, '-o', tmp_path / 'plot.png'],
        ['bag', 'repair', bag],
    ]


# -- a bag folder never reaches outside itself ------------------------------------------------

@pytest.mark.parametrize('name, words', [
    ('../outside/victim.mcap', ['leaves the bag folder']),
    ('{outside}/victim.mcap', ['absolute path']),
    ('/etc/passwd', ['absolute path']),
    ('sub/../../outside/victim.mcap', ['leaves the bag folder']),
])
def test_metadata_naming_files_outside_is_refused_by_every_verb(
        scene, tmp_path, capsys, table_file, name, words):
    bag, outside = scene
    listed = name.format(outside=outside)
    (bag / 'metadata.yaml').write_text(metadata_text(['bag_0.mcap', listed]))
    before, inside = tree_digest(outside), tree_digest(bag)
    for argv in every_verb(bag, tmp_path, table_file):
        code, _out, err = run_cli(capsys, *argv)
        expect_refusal(code, err, str(bag / 'metadata.yaml'), *words)
    assert tree_digest(outside) == before
    assert tree_digest(bag) == inside                  # repair wrote nothing either
    assert not (tmp_path / 'processed').exists() and not (tmp_path / 'plot.png').exists()
    with pytest.raises(BagPathError):
        BagReader(bag)


@pytest.mark.parametrize('listed', [True, False])
def test_a_link_leaving_the_folder_is_refused(scene, tmp_path, capsys, table_file, listed):
    """A ``.mcap`` in the folder that links outside, listed in metadata.yaml or just found."""
    bag, outside = scene
    (bag / 'bag_1.mcap').symlink_to(outside / 'victim.mcap')
    if listed:
        (bag / 'metadata.yaml').write_text(metadata_text(['bag_0.mcap', 'bag_1.mcap']))
    before = tree_digest(outside)
    for argv in every_verb(bag, tmp_path, table_file):
        code, _out, err = run_cli(capsys, *argv)
        expect_refusal(code, err, 'bag_1.mcap', 'outside the bag folder')
    assert tree_digest(outside) == before
    assert not list(outside.glob('*.orig'))


def test_a_linked_metadata_yaml_or_fifo_is_refused(scene, capsys):
    bag, outside = scene
    (outside / 'metadata.yaml').write_text(metadata_text(['bag_0.mcap']))
    (bag / 'metadata.yaml').symlink_to(outside / 'metadata.yaml')
    code, _out, err = run_cli(capsys, 'info', bag)
    expect_refusal(code, err, 'outside the bag folder')
    (bag / 'metadata.yaml').unlink()
    os.mkfifo(bag / 'bag_1.mcap')          # opening it would block the reader for ever
    code, _out, err = run_cli(capsys, 'info', bag)
    expect_refusal(code, err, 'bag_1.mcap', 'not a regular file')


def test_a_file_named_twice_is_refused(scene, capsys):
    """10 000 mentions of one file would hold its messages 10 000 times."""
    bag, _outside = scene
    (bag / 'metadata.yaml').write_text(metadata_text(['bag_0.mcap'] * 10_000))
    code, _out, err = run_cli(capsys, 'info', bag)
    expect_refusal(code, err, 'bag_0.mcap and bag_0.mcap are the same file')
    (bag / 'metadata.yaml').unlink()
    (bag / 'bag_1.mcap').symlink_to('bag_0.mcap')
    code, _out, err = run_cli(capsys, 'info', bag)
    expect_refusal(code, err, 'bag_0.mcap and bag_1.mcap are the same file')


def test_a_link_inside_the_folder_is_fine(scene, capsys):
    bag, _outside = scene
    (bag / 'sub').mkdir()
    (bag / 'bag_0.mcap').rename(bag / 'sub' / 'real.mcap')
    (bag / 'bag_0.mcap').symlink_to(pathlib.Path('sub') / 'real.mcap')
    code, out, err = run_cli(capsys, 'info', bag, '--json')
    assert code == 0, err
    assert json.loads(out)['message_count'] == 2 * N


def test_repair_writes_no_file_through_a_planted_link(scene, good_bag, capsys):
    """The old fixed names: metadata.yaml.tmp, a dangling .orig, a linked .repair folder."""
    bag, outside = scene
    unfinished_copy(good_bag / 'drive_0.mcap', bag / 'bag_0.mcap')
    (bag / 'metadata.yaml.tmp').symlink_to(outside / 'notes.txt')
    (bag / '.bag_0.repair').symlink_to(outside)
    before = tree_digest(outside)
    code, out, err = run_cli(capsys, 'bag', 'repair', bag, '--json')
    assert code == 0, err
    report = json.loads(out)
    assert report['files'][0]['messages'] > 0
    assert tree_digest(outside) == before
    meta = bag / 'metadata.yaml'
    assert meta.is_file() and not meta.is_symlink()
    assert sorted(p.name for p in bag.iterdir()) == [
        '.bag_0.repair', 'bag_0.mcap', 'bag_0.mcap.orig', 'metadata.yaml', 'metadata.yaml.tmp']
    with BagReader(bag) as reader:
        assert reader.unfinished == [] and reader.message_count == report['files'][0]['messages']

    # Again, with a dangling .orig link pointing outside: refused, nothing created there.
    unfinished_copy(good_bag / 'drive_0.mcap', bag / 'bag_0.mcap')
    (bag / 'bag_0.mcap.orig').unlink()
    (bag / 'bag_0.mcap.orig').symlink_to(outside / 'created_by_repair.mcap')
    code, _out, err = run_cli(capsys, 'bag', 'repair', bag)
    expect_refusal(code, err, 'bag_0.mcap.orig exists')
    assert tree_digest(outside) == before


def test_repair_keeps_the_original_without_following_links(tmp_path, good_bag, monkeypatch):
    """Where a hard link fails (e.g. another file system), the copy is a new file too."""
    bag = tmp_path / 'bag'
    bag.mkdir()
    unfinished_copy(good_bag / 'drive_0.mcap', bag / 'bag_0.mcap')
    original = (bag / 'bag_0.mcap').read_bytes()
    real_link = os.link

    def no_hard_links(src, dst, **kwargs):
        if str(dst).endswith('.orig'):
            raise PermissionError(1, 'Operation not permitted')
        return real_link(src, dst, **kwargs)
    monkeypatch.setattr(os, 'link', no_hard_links)
    report = repair_bag(bag)
    assert (bag / 'bag_0.mcap.orig').read_bytes() == original
    assert report['files'][0]['original'] == str(bag / 'bag_0.mcap.orig')
    assert not [p for p in bag.iterdir() if p.name.endswith('.tmp')]


def test_writer_overwrite_replaces_links_never_what_they_point_to(tmp_path):
    outside = tmp_path / 'outside'
    write_drive(outside / 'precious_bag')
    (outside / 'victim.txt').write_text('keep me\n')
    before = tree_digest(outside)
    # A folder whose bag files are links outside.
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag_0.mcap').symlink_to(outside / 'precious_bag' / 'precious_bag_0.mcap')
    (bag / 'metadata.yaml').symlink_to(outside / 'victim.txt')
    (bag / 'metadata.yaml.tmp').symlink_to(outside / 'victim.txt')
    (bag / 'mine.txt').write_text('not a bag file\n')
    write_drive_overwrite(bag)
    # A bag path that is itself a link to a folder.
    link = tmp_path / 'link_bag'
    link.symlink_to(outside / 'precious_bag')
    write_drive_overwrite(link)
    assert tree_digest(outside) == before
    assert not link.is_symlink() and link.is_dir()
    for folder in (bag, link):
        assert not (folder / 'metadata.yaml').is_symlink()
        with BagReader(folder) as reader:
            assert reader.message_count == 10
    assert (bag / 'mine.txt').read_text() == 'not a bag file\n'   # other files are kept


def write_drive_overwrite(bag):
    with BagWriter(bag, overwrite=True) as writer:
        writer.add_topic('/fl/deflection', FLOAT64)
        writer.write_batch('/fl/deflection', T0 + np.arange(10), encode_float64(np.zeros(10)))


def test_record_overwrite_gets_the_same_protection(tmp_path):
    """``tire_shell_record -o DIR --overwrite`` opens its bag with BagWriter's overwrite."""
    from tire_shell_ros.ros.record import build_parser, finish_bag, open_bag
    outside = tmp_path / 'outside'
    write_drive(outside / 'precious_bag')
    before = tree_digest(outside)
    link = tmp_path / 'rec'
    link.symlink_to(outside / 'precious_bag')
    writer = open_bag(build_parser().parse_args(['-o', str(link), '--overwrite', '/x']))
    writer.add_topic('/x', FLOAT64)
    writer.write('/x', encode_float64([1.0])[0], T0)
    assert finish_bag(writer)
    assert tree_digest(outside) == before
    with BagReader(link) as reader:
        assert reader.message_count == 1


def test_plot_replaces_a_linked_image_never_its_target(scene, tmp_path, capsys, good_bag):
    _bag, outside = scene
    png = tmp_path / 'drive.png'
    png.symlink_to(outside / 'notes.txt')
    before = tree_digest(outside)
    code, _out, err = run_cli(capsys, 'plot', good_bag, '-o', png)
    assert code == 2 and 'exists' in err
    code, _out, err = run_cli(capsys, 'plot', good_bag, '-o', png, '--overwrite')
    assert code == 0, err
    assert not png.is_symlink() and png.read_bytes().startswith(b'\x89PNG')
    assert tree_digest(outside) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag', 'drive.png', 'outside']


# -- malformed metadata.yaml ----------------------------------------------------------------

LAUGHS = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + ''.join(
    f'{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},'
    f'*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},*{chr(97 + i)},'
    f'*{chr(97 + i)}]\n' for i in range(8))


def block(text):
    """Indent ``text`` under rosbag2_bagfile_information."""
    return textwrap.indent(textwrap.dedent(text), '  ')


MALFORMED_METADATA = [
    ('paths not strings', metadata_text([]) + '    - [bag_0.mcap]\n', 'not a string'),
    ('paths a string', 'rosbag2_bagfile_information:\n  relative_file_paths: bag_0.mcap\n',
     'relative_file_paths must be a list'),
    ('files not mappings', 'rosbag2_bagfile_information:\n  files: [bag_0.mcap]\n',
     'files[0] must be a mapping'),
    ('topics not mappings',
     'rosbag2_bagfile_information:\n  topics_with_message_count: [x, y]\n',
     'topics_with_message_count[0] must be a mapping'),
    ('depth abc', metadata_text(['bag_0.mcap']) + block("""\
          topics_with_message_count:
            - topic_metadata:
                name: /fl/wheel_speed
                offered_qos_profiles: [{depth: abc}]
     """), "depth 'abc' is not an integer"),
    ('depth infinite', metadata_text(['bag_0.mcap']) + block("""\
          topics_with_message_count:
            - topic_metadata: {name: /fl/wheel_speed, offered_qos_profiles: [{depth: .inf}]}
     """), 'is not an integer'),
    ('name not a string', metadata_text(['bag_0.mcap'])
     + '  topics_with_message_count: [{topic_metadata: {name: [1]}}]\n', 'must be a string'),
    ('storage a list', 'rosbag2_bagfile_information:\n  storage_identifier: [mcap]\n',
     'storage_identifier must be a string'),
    ('deep nesting', 'rosbag2_bagfile_information:\n  custom_data: ' + '[' * 5000
     + ']' * 5000 + '\n', 'nested deeper than'),
    ('aliases', 'rosbag2_bagfile_information:\n  custom_data:\n'
     + textwrap.indent(LAUGHS, '    '), 'anchors and aliases are not allowed'),
    ('bad date', 'rosbag2_bagfile_information:\n  ros_distro: 2001-13-45\n',
     'not valid YAML'),
    ('not YAML', 'rosbag2_bagfile_information: [\n', 'not valid YAML'),
    ('too many entries', 'rosbag2_bagfile_information:\n  custom_data: [' + '0,' * 110_000
     + ']\n', f'more than {limits.MAX_METADATA_NODES} YAML entries'),
    ('not a mapping', 'rosbag2_bagfile_information: 3\n', 'rosbag2_bagfile_information'),
]


@pytest.mark.parametrize('case, text, words', MALFORMED_METADATA,
                         ids=[c[0] for c in MALFORMED_METADATA])
def test_malformed_metadata_yaml_is_refused_in_one_line(
        scene, tmp_path, capsys, table_file, case, text, words):
    bag, _outside = scene
    (bag / 'metadata.yaml').write_text(text)
    for argv in every_verb(bag, tmp_path, table_file)[:3]:
        code, _out, err = run_cli(capsys, *argv)
        expect_refusal(code, err, str(bag / 'metadata.yaml'), words)
        assert len(err) < 600, err                    # quoted values are short
    # repair's job is a new metadata.yaml for the folder's own files.
    code, _out, err = run_cli(capsys, 'bag', 'repair', bag)
    assert code == 0, err
    with BagReader(bag) as reader:
        assert reader.message_count == 2 * N


def test_oversized_metadata_yaml_is_refused_before_parsing(scene, capsys):
    bag, _outside = scene
    with open(bag / 'metadata.yaml', 'w') as stream:
        stream.write(metadata_text(['bag_0.mcap']))
        stream.truncate(limits.MAX_METADATA_BYTES + 10)   # sparse: costs no disk
    code, _out, err = run_cli(capsys, 'info', bag)
    expect_refusal(code, err, f'more than the {limits.MAX_METADATA_BYTES}-byte limit')


def test_qos_text_with_aliases_in_a_channel_is_refused(tmp_path, capsys):
    path = tmp_path / 'aliased.mcap'
    with open(path, 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros2', library='crafted')
        schema = writer.register_schema(name=FLOAT64, encoding='ros2msg', data=b'float64 data')
        channel = writer.register_channel(
            topic='/fl/wheel_speed', message_encoding='cdr', schema_id=schema,
            metadata={'offered_qos_profiles': '- &p {depth: 10}\n- *p\n'})
        writer.add_message(channel, log_time=T0, data=encode_float64([1.0])[0],
                           publish_time=T0)
        writer.finish()
    code, _out, err = run_cli(capsys, 'info', path)
    expect_refusal(code, err, str(path), '/fl/wheel_speed', 'anchors and aliases are not allowed')


# -- bombs ----------------------------------------------------------------------------------

def zstd_zeros(size, *, content_size):
    """Return a zstd frame of ``size`` zero bytes, compressed piece by piece."""
    ctx = zstandard.ZstdCompressor(level=1, write_content_size=content_size)
    obj = ctx.compressobj(size=size if content_size else -1)
    piece = bytes(MIB)
    parts = [obj.compress(piece[:min(MIB, size - done)]) for done in range(0, size, MIB)]
    return b''.join(parts) + obj.flush()


def lz4_zeros(size):
    import lz4.frame
    compressor = lz4.frame.LZ4FrameCompressor()   # no size in the frame header
    parts = [compressor.begin()]
    piece = bytes(MIB)
    parts += [compressor.compress(piece[:min(MIB, size - done)]) for done in range(0, size, MIB)]
    return b''.join(parts) + compressor.flush()


def bomb_bag(folder, compression, compressed, declared, *, finished=True):
    """
    Write a bag whose chunk holds ``compressed`` and declares ``declared`` bytes uncompressed.

    Schema and channel records come first (as BagWriter writes them), then the chunk; a
    finished file has its message index (one message at offset 0), DataEnd, summary and
    footer; an unfinished one ends after the chunk, so its records must be looked into.
    """
    folder.mkdir()
    schema = fmt.schema(1, FLOAT64, 'ros2msg', b'float64 data')
    channels = b''.join(fmt.channel(cid, 1, f'/fl/{leaf}', 'cdr', {})
                        for cid, leaf in ((1, 'wheel_speed'), (2, 'deflection')))
    head = fmt.MAGIC + fmt.header('ros2', 'crafted') + schema + channels
    chunk = fmt.record(fmt.OP_CHUNK, fmt.CHUNK_FIXED.pack(T0, T0, declared, 0)
                       + fmt.string(compression) + fmt.U64.pack(len(compressed)) + compressed)
    body = head + chunk
    if finished:
        body += fmt.message_index(1, struct.pack('<QQ', T0, 0))
        body += fmt.data_end(0) + fmt.summary_and_footer(len(body) + 13, [
            (fmt.OP_SCHEMA, [schema]), (fmt.OP_CHANNEL, [channels])])
    (folder / f'{folder.name}_0.mcap').write_bytes(body)
    return folder


MEASURE = textwrap.dedent("""
    import json, resource, subprocess, sys
    result = subprocess.run(sys.argv[1:], capture_output=True, text=True)
    print(json.dumps({'code': result.returncode, 'stderr': result.stderr,
                      'peak_kib': resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}))
""")


def measured(venv_bin, *argv):
    """Run ``tire-shell ARGV`` as a child of a fresh process: (code, stderr, peak RSS [MiB])."""
    run = subprocess.run([sys.executable, '-c', MEASURE, str(venv_bin / 'tire-shell'),
                          *map(str, argv)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    got = json.loads(run.stdout)
    return got['code'], got['stderr'], got['peak_kib'] / 1024


@pytest.fixture(scope='module')
def bombs(tmp_path_factory):
    root = tmp_path_factory.mktemp('bombs')
    expand = 1024 * MIB                       # what the lying chunks really hold
    made = {
        # A 1 MB chunk declaring far more than any limit (and a zstd frame that agrees).
        'declares_huge_zstd': bomb_bag(root / 'declares_huge_zstd', 'zstd',
                                       zstd_zeros(expand, content_size=True), expand),
        'declares_huge_lz4': bomb_bag(root / 'declares_huge_lz4', 'lz4', lz4_zeros(expand),
                                      expand),
        # Chunks declaring 1000 bytes that expand to 1 GiB.
        'lies_zstd_header': bomb_bag(root / 'lies_zstd_header', 'zstd',
                                     zstd_zeros(expand, content_size=True), 1000),
        'lies_zstd': bomb_bag(root / 'lies_zstd', 'zstd',
                              zstd_zeros(expand, content_size=False), 1000),
        'lies_lz4': bomb_bag(root / 'lies_lz4', 'lz4', lz4_zeros(expand), 1000),
        # Declaring 30 MiB (under a 32 MiB limit) and expanding to 1 GiB.
        'lies_under_limit_zstd': bomb_bag(root / 'lies_under_limit_zstd', 'zstd',
                                          zstd_zeros(expand, content_size=False), 30 * MIB),
        'lies_under_limit_lz4': bomb_bag(root / 'lies_under_limit_lz4', 'lz4',
                                         lz4_zeros(expand), 30 * MIB),
        'unfinished_zstd': bomb_bag(root / 'unfinished_zstd', 'zstd',
                                    zstd_zeros(expand, content_size=True), expand,
                                    finished=False),
    }
    for path in made.values():     # small files: at most the 4 MiB of an lz4 gigabyte
        assert next(path.glob('*.mcap')).stat().st_size < 5 * MIB
    made['root'] = root
    return made


def test_default_chunk_limit_is_the_cli_default():
    assert byte_count(DEFAULT_MAX_CHUNK) == limits.MAX_CHUNK_BYTES == 256 * MIB
    assert byte_count('1G') == 1024 * MIB and byte_count('4096') == 4096


@pytest.mark.parametrize('name, words', [
    ('declares_huge_zstd', 'over the limit'),
    ('declares_huge_lz4', 'over the limit'),
    ('lies_zstd_header', 'zstd frame declares'),
    ('lies_zstd', 'cannot decompress zstd chunk'),
    ('lies_lz4', 'expands beyond'),
])
def test_bombs_are_refused_by_the_reader(bombs, name, words):
    with BagReader(bombs[name]) as reader:
        with pytest.raises(BagError, match=words) as caught:
            reader.read_topics()
    assert 'chunk at byte' in str(caught.value)
    assert isinstance(caught.value, BagLimitError) == ('declares_huge' in name)


@pytest.fixture(scope='module')
def baseline_peaks(tmp_path_factory, venv_bin, table_file):
    """Peak RSS [MiB] of each verb on a good bag, to compare the bombs' against."""
    root = tmp_path_factory.mktemp('baseline')
    good = write_drive(root / 'good')
    peaks = {}
    for verb, argv in verb_lines(good, root, table_file).items():
        code, err, peak = measured(venv_bin, *argv)
        assert code == 0, err
        peaks[verb] = peak
    return peaks


def verb_lines(bag, root, table_file, *extra):
    return {
        'info': ['info', bag, *extra],
        'process': ['process', bag, '-o', root / f'{bag.name}_out', '--table', table_file,
                    *extra],
        'plot': ['plot', bag, '-o', root / f'{bag.name}.png', *extra],
        'repair': ['bag', 'repair', bag, *extra],
    }


@pytest.mark.parametrize('name, limit, bound_mib', [
    # Refused from the declared size or the frame header: nothing allocated for the chunk.
    ('declares_huge_zstd', None, 48),
    ('lies_zstd_header', None, 48),
    ('lies_lz4', None, 48),
    ('unfinished_zstd', None, 48),
    # Decompressed with the cap: at most about twice the 32 MiB the limit allows.
    ('lies_under_limit_zstd', '32M', 2 * 32 + 16),
    ('lies_under_limit_lz4', '32M', 2 * 32 + 16),
])
def test_bombs_cost_bounded_memory_in_every_verb(bombs, baseline_peaks, venv_bin, table_file,
                                                 tmp_path, name, limit, bound_mib):
    """Before issue 17 these took 0.3-1.9 GB; each chunk here expands to 1 GiB."""
    source = bombs[name]
    extra = ['--max-chunk-bytes', limit] if limit else []
    for verb, argv in verb_lines(source, tmp_path, table_file, *extra).items():
        if verb == 'repair':
            bag = tmp_path / source.name
            shutil.copytree(source, bag)
            argv = ['bag', 'repair', bag, *extra]
        if verb == 'info' and name != 'unfinished_zstd':
            continue              # info reads a finished file's summary, not its chunks
        code, err, peak = measured(venv_bin, *argv)
        if verb == 'repair' and 'lies' in name:
            # A chunk that lies is damage: repair drops it, keeps the original, reports it.
            assert code == 0, err
        else:
            assert code == 2 and 'Traceback' not in err, err
            assert 'chunk at byte' in err, err
        assert peak < baseline_peaks[verb] + bound_mib, (verb, peak, baseline_peaks[verb])
    assert not (tmp_path / f'{source.name}_out').exists()
    assert not (tmp_path / f'{source.name}.png').exists()


def test_a_crafted_index_cannot_copy_one_message_many_times(tmp_path):
    """An index listing one 1 MB message 60 000 times: the records are walked instead."""
    folder = tmp_path / 'index_bomb'
    folder.mkdir()
    payload = b'\x00\x01\x00\x00' + bytes(MIB)
    message = fmt.MESSAGE_HEAD.pack(fmt.OP_MESSAGE, fmt.MESSAGE_FIXED_BODY + len(payload), 1,
                                    0, T0, T0) + payload
    compressed = zstandard.ZstdCompressor().compress(message)
    schema = fmt.schema(1, FLOAT64, 'ros2msg', b'float64 data')
    channel = fmt.channel(1, 1, '/fl/wheel_speed', 'cdr', {})
    chunk = fmt.record(fmt.OP_CHUNK, fmt.CHUNK_FIXED.pack(T0, T0, len(message), 0)
                       + fmt.string('zstd') + fmt.U64.pack(len(compressed)) + compressed)
    index = fmt.message_index(1, struct.pack('<QQ', T0, 0) * 60_000)
    (folder / 'index_bomb_0.mcap').write_bytes(fmt.MAGIC + fmt.header('ros2', 'crafted')
                                               + schema + channel + chunk + index)
    with BagReader(folder) as reader:
        times, datas = reader.read_topic('/fl/wheel_speed')
    assert len(datas) == 1 and datas[0] == payload


# -- process: one line, exit 2, no partial output; empty and malformed inputs ------------------

def test_process_names_file_and_byte_of_a_lying_chunk(tmp_path, good_bag, capsys, table_file):
    bag = tmp_path / 'lying'
    shutil.copytree(good_bag, bag)
    path = bag / 'drive_0.mcap'
    data = bytearray(path.read_bytes())
    scan = fmt.FileScan(path)
    at = scan.sources[1].record_offset
    scan.close()
    size_at = at + 9 + 16                     # the chunk's uncompressed size field
    (declared,) = struct.unpack_from('<Q', data, size_at)
    struct.pack_into('<Q', data, size_at, declared + 1)
    path.write_bytes(bytes(data))
    code, _out, err = run_cli(capsys, 'process', bag, '-o', tmp_path / 'out', '--table',
                              table_file)
    expect_refusal(code, err, str(path), f'chunk at byte {at}')
    assert not (tmp_path / 'out').exists()
    assert [p.name for p in tmp_path.iterdir()] == ['lying']      # no staging folder left


def test_process_without_messages_or_deflections_writes_an_empty_estimate(
        tmp_path, capsys, table_file):
    times = T0 + np.arange(50, dtype=np.int64) * 10_000_000
    empty, no_deflection = tmp_path / 'empty', tmp_path / 'no_deflection'
    for bag in (empty, no_deflection):
        with BagWriter(bag) as writer:
            writer.add_topic('/fl/wheel_speed', FLOAT64)
            writer.add_topic('/fl/deflection', FLOAT64)
            if bag is no_deflection:
                writer.write_batch('/fl/wheel_speed', times, encode_float64(np.full(50, 20.0)))
    for bag, waiting in ((empty, 0), (no_deflection, 50)):
        out = tmp_path / f'{bag.name}_out'
        code, stdout, err = run_cli(capsys, 'process', bag, '-o', out, '--table', table_file)
        assert code == 0, err
        assert f"'no_deflection_yet': {waiting}" in stdout
        with BagReader(out) as reader:
            assert reader.topics['/fl/tire_wrench'].message_count == 0
            assert reader.topics['/diagnostics'].message_count == (1 if waiting else 0)


def test_process_leaves_no_partial_output_and_overwrite_waits_for_success(
        tmp_path, good_bag, table_file, monkeypatch):
    from tire_shell_ros.bag import process as process_module
    from tire_shell_ros.table import TireTable
    table = TireTable.load(table_file)
    out = tmp_path / 'out'
    process_bag(good_bag, out, table)
    before = tree_digest(out)

    def fail(*_args, **_kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(process_module, 'encode_multiarray', fail)
    for target, overwrite in ((tmp_path / 'new', False), (out, True)):
        with pytest.raises(KeyboardInterrupt):
            process_bag(good_bag, target, table, overwrite=overwrite)
    assert not (tmp_path / 'new').exists()
    assert tree_digest(out) == before                   # the old output, untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out']
    monkeypatch.undo()
    (out / 'notes.txt').write_text('mine\n')
    process_bag(good_bag, out, table, overwrite=True, options=process_module.ProcessOptions(
        diagnostics=False))
    with BagReader(out) as reader:
        assert '/diagnostics' not in reader.topics        # the new bag replaced the old one
    assert (out / 'notes.txt').read_text() == 'mine\n'   # other files are kept


def test_malformed_messages_give_no_output_as_in_the_node(tmp_path, capsys, table_file):
    """Truncated and wrong-header Float64 and JointState messages are the sender's fault."""
    times = T0 + np.arange(100, dtype=np.int64) * 10_000_000
    speeds = encode_float64(np.full(100, 20.0))
    speeds[10] = speeds[10][:7]                                   # truncated
    speeds[20] = b'\x07\x01\x00\x00' + speeds[20][4:]             # wrong encapsulation
    deflections = encode_float64(np.full(100, 0.02))
    deflections[50] = b'\x00\x01'
    bag = tmp_path / 'malformed'
    with BagWriter(bag) as writer:
        writer.add_topic('/fl/wheel_speed', FLOAT64)
        writer.add_topic('/fl/deflection', FLOAT64)
        writer.write_batch('/fl/wheel_speed', times, speeds)
        writer.write_batch('/fl/deflection', times - 1000, deflections)
    out = tmp_path / 'out'
    code, stdout, err = run_cli(capsys, 'process', bag, '-o', out, '--table', table_file)
    assert code == 0, err
    assert "'malformed_input': 3" in stdout
    with BagReader(out) as reader:
        wrench_times, _ = reader.read_topic('/fl/tire_wrench')
        _, diagnostics = reader.read_topic('/diagnostics')
    skipped = sorted(set(times.tolist()) - set(wrench_times.tolist()))
    assert skipped == [int(times[i]) for i in (10, 20, 50)]      # the next good one outputs
    assert b'malformed_input: 3 input(s), no output' in b''.join(diagnostics)
    values, valid = decode_float64(speeds, strict=False)
    assert valid.tolist() == [i not in (10, 20) for i in range(100)]
    assert np.isnan(values[[10, 20]]).all() and (values[~np.isnan(values)] == 20.0).all()
    with pytest.raises(BagError, match='message 10 is not a std_msgs/Float64'):
        decode_float64(speeds)
    png = tmp_path / 'malformed.png'                  # plot leaves them out
    code, stdout, err = run_cli(capsys, 'plot', bag, '-o', png)
    assert code == 0 and png.read_bytes().startswith(b'\x89PNG'), err


def test_malformed_joint_states_are_marked_not_raised():
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    msg = JointState(name=['fl_wheel_joint'], velocity=[3.0])
    good = serialize_message(msg)
    huge = bytearray(good)
    huge[20:24] = struct.pack('<I', 0xFFFFFFF0)           # a name count that cannot fit
    big_endian_bad = b'\x00\x00\x00\x00' + b'\xff' * 8
    # rclpy leaves 12 bytes after the last field; 50 bytes cut the velocity's double.
    datas = [good, good[:50], bytes(huge), b'\x01\x02\x03\x04', big_endian_bad, good]
    stamps, velocity, found, valid = decode_joint_velocity(datas, 'fl_wheel_joint',
                                                           strict=False)
    assert valid.tolist() == [True, False, False, False, False, True]
    assert velocity[0] == velocity[5] == 3.0 and found[[0, 5]].all()
    with pytest.raises(BagError, match='message 1 is not a sensor_msgs/JointState'):
        decode_joint_velocity(datas, 'fl_wheel_joint')


def test_play_takes_the_chunk_limit_too(bombs, good_bag, venv_bin, ros_env):
    """
    tire_shell_play reads chunks within the same limit: a bomb is one line, no traceback.

    It stops at the chunk after publishing what came before it: exit 1, a failure while
    playing (2 is for what is refused before anything is published).
    """
    # A bomb under the default limit, a good bag's 1 MiB chunks under a limit of 1 KiB.
    for bag, limit in ((bombs['declares_huge_zstd'], []),
                       (good_bag, ['--max-chunk-bytes', '1K'])):
        done = subprocess.run([str(venv_bin / 'tire_shell_play'), str(bag), *limit],
                              capture_output=True, text=True, env=ros_env, timeout=120)
        assert done.returncode == 1 and 'Traceback' not in done.stderr, done.stderr
        assert 'chunk at byte' in done.stderr, done.stderr
