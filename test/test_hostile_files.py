"""
Hostile tire and table files, and hostile CLI input: one line, exit 2, bounded memory (issue 17).

Each test crafts its input in ``tmp_path`` (alias bombs, sparse files, npz headers that lie,
deep nesting, wrong types) and runs the installed ``tire-shell`` or the loader itself. The CLI
promises one line on stderr and exit 2 for a refused input, never a traceback; where memory was
the problem (a 425-byte YAML that expands to gigabytes, a 565-byte npz declaring 10^13 floats,
2 GB sparse files) the child's peak RSS, from ``os.wait4`` in a small launcher, stays under
``PEAK_MB``.
"""

import io
import json
import math
import os
import pathlib
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import yaml

from table_files import members, write_small_table
from tire_shell_ros import paths
from tire_shell_ros.bounded_yaml import load_bounded_yaml, MAX_DEPTH, MAX_NODES, YamlRefused
from tire_shell_ros.table import build_table, GridSpec, table_file, TableError, TireTable
from tire_shell_ros.table.schema import HEADER_LIMIT_BYTES, TABLE_LIMIT_BYTES
from tire_shell_ros.tire_file import load_tire, save_tire, TIRE_FILE_LIMIT_BYTES, TireFileError

# A refused bomb costs the interpreter and the imports (about 50 MB), not what the file claims.
PEAK_MB = 300
# No message is longer than this, however long the value it refuses.
MESSAGE_LIMIT = 600
POINT = ('--omega', '20', '--deflection', '0.02')


class Result:
    """A finished child: exit code, stdout, stderr and peak RSS [MB]."""

    def __init__(self, returncode, stdout, stderr, peak_mb):
        self.returncode, self.stdout, self.stderr, self.peak_mb = (
            returncode, stdout, stderr, peak_mb)

    def __repr__(self):
        return (f'Result(rc={self.returncode}, peak={self.peak_mb:.0f} MB, '
                f'stderr={self.stderr[-2000:]!r})')


# Runs argv[3:] and writes "exit code, peak RSS [kB]" of that child to argv[1]; kills it after
# argv[2] seconds. The child is forked from this small process, not from pytest: Linux keeps a
# process's peak RSS across exec, so a child forked from a 500 MB pytest would report 500 MB.
LAUNCHER = """
import os, subprocess, sys, threading
proc = subprocess.Popen(sys.argv[3:], stdin=subprocess.DEVNULL)
timer = threading.Timer(float(sys.argv[2]), proc.kill)
timer.start()
_pid, status, usage = os.wait4(proc.pid, 0)
timer.cancel()
proc.returncode = os.waitstatus_to_exitcode(status)
with open(sys.argv[1], 'w') as out:
    out.write(f'{proc.returncode} {usage.ru_maxrss}')
"""


@pytest.fixture
def cli(venv_bin, env, tmp_path):
    """Run ``tire-shell ARGS``; return a Result with the child's own peak RSS."""
    calls = iter(range(1000))

    def run(*args, timeout=120):
        n = next(calls)
        report = tmp_path / f'cli{n}.rusage'
        done = subprocess.run([sys.executable, '-c', LAUNCHER, str(report), str(timeout),
                               str(venv_bin / 'tire-shell'), *map(str, args)], env=env,
                              capture_output=True, timeout=timeout + 30)
        assert done.returncode == 0, done.stderr
        code, peak_kb = report.read_text().split()
        return Result(int(code), done.stdout.decode(errors='replace'),
                      done.stderr.decode(errors='replace'), int(peak_kb) / 1024.0)

    return run


def refused(result, *words, peak_mb=None):
    """Exit 2 with one line on stderr holding ``words``, no traceback; return the line."""
    assert result.returncode == 2, result
    assert 'Traceback' not in result.stderr, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result
    line = lines[0]
    assert line.startswith('tire-shell ') and ': error: ' in line, result
    assert len(line) < MESSAGE_LIMIT, line[:MESSAGE_LIMIT]
    for word in words:
        assert str(word) in line, line
    if peak_mb is not None:
        assert result.peak_mb < peak_mb, result
    return line


def one_line(exc_info, *words):
    message = str(exc_info.value)
    assert '\n' not in message and len(message) < MESSAGE_LIMIT, message[:MESSAGE_LIMIT]
    for word in words:
        assert str(word) in message, message
    return message


# ---------------------------------------------------------------------------------- tire files

def shipped_document():
    return yaml.safe_load(paths.tires_dir().joinpath('bias_ply_7.50x14.yaml').read_text())


def billion_laughs():
    """Return a ~425-byte tire YAML whose density expands to 9^9 strings (old: 4.4 GB)."""
    lines = ['description:', '  - &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for name, prev in zip('bcdefghi', 'abcdefgh'):
        lines.append(f'  - &{name} [' + ','.join([f'*{prev}'] * 9) + ']')
    lines.append('shell: {density_kg_m3: *i}')
    return '\n'.join(lines) + '\n'


def test_alias_bomb_is_refused_before_expansion(cli, tmp_path):
    bomb = tmp_path / 'laughs.yaml'
    bomb.write_text(billion_laughs())
    assert 380 < bomb.stat().st_size < 480
    line = refused(cli('solve', '--tire', bomb, *POINT), bomb, 'anchors and aliases',
                   peak_mb=PEAK_MB)
    assert 'line 2' in line
    with pytest.raises(TireFileError) as info:   # the node's path: load_tire in-process
        load_tire(str(bomb))
    one_line(info, str(bomb), "anchor 'a'")


def test_alias_alone_is_refused(tmp_path):
    path = tmp_path / 'alias.yaml'
    document = shipped_document()
    text = yaml.safe_dump(document).replace('KA: 350.0', 'KA: &ka 350.0')
    path.write_text(text + 'validity: {max_speed_mps: *ka}\n')
    with pytest.raises(TireFileError) as info:
        load_tire(str(path))
    one_line(info, str(path), 'anchors and aliases')


def test_sparse_2gb_tire_file_is_refused_unread(cli, tmp_path):
    sparse = tmp_path / 'huge.yaml'
    with open(sparse, 'wb') as handle:
        handle.write(b'name: huge\n')
        handle.truncate(2 * 2**30)
    refused(cli('solve', '--tire', sparse, *POINT), sparse, str(TIRE_FILE_LIMIT_BYTES),
            peak_mb=PEAK_MB)


def test_tire_file_just_over_the_limit_is_refused(tmp_path):
    path = tmp_path / 'long.yaml'
    text = yaml.safe_dump(shipped_document())
    path.write_text(text + '#' * (TIRE_FILE_LIMIT_BYTES - len(text)) + '\n')
    with pytest.raises(TireFileError) as info:
        load_tire(str(path))
    one_line(info, str(path), 'limit')


@pytest.mark.parametrize('style', ['flow', 'block'])
def test_deep_nesting_is_refused(cli, tmp_path, style):
    deep = tmp_path / f'deep_{style}.yaml'
    if style == 'flow':
        deep.write_text('description: ' + '[' * 5000 + ']' * 5000 + '\n')
    else:
        deep.write_text(''.join(f'{"  " * i}k{i}:\n' for i in range(200)) + '\n')
    refused(cli('solve', '--tire', deep, *POINT), deep, f'deeper than {MAX_DEPTH} levels')


def test_nesting_and_entry_limits_of_the_reader(tmp_path):
    # The mapping is level 1, 'a' and its list level 2: MAX_DEPTH - 1 brackets just fit.
    ok = tmp_path / 'ok.yaml'
    ok.write_text('a: ' + '[' * (MAX_DEPTH - 1) + ']' * (MAX_DEPTH - 1) + '\n')
    expected = []
    for _ in range(MAX_DEPTH - 2):
        expected = [expected]
    assert load_bounded_yaml(ok, limit_bytes=2**20) == {'a': expected}
    deep = tmp_path / 'deep.yaml'
    deep.write_text('a: ' + '[' * MAX_DEPTH + ']' * MAX_DEPTH + '\n')
    with pytest.raises(YamlRefused, match='deeper'):
        load_bounded_yaml(deep, limit_bytes=2**20)
    wide = tmp_path / 'wide.yaml'
    wide.write_text(''.join(f'k{i}: {i}\n' for i in range(MAX_NODES)))
    with pytest.raises(YamlRefused, match=f'more than {MAX_NODES} YAML entries'):
        load_bounded_yaml(wide, limit_bytes=2**20)


@pytest.mark.parametrize('text,words', [
    ('- a\n- b\n', 'a tire file is a mapping, got list'),
    ('42\n', 'a tire file is a mapping, got int'),
    ('', 'a tire file is a mapping, got nothing (an empty file)'),
    ('# only a comment\n', 'got nothing'),
    ('"just text"\n', 'a tire file is a mapping, got str'),
    ('a: [1, 2\n', 'not valid YAML'),
    ('a: 1\x00\n', 'not valid YAML'),
    ('x: !!python/object/apply:os.system ["echo owned"]\n', 'could not determine a constructor'),
    ('a: 1\n---\nb: 2\n', 'not valid YAML'),
])
def test_tire_yaml_that_is_not_a_tire(cli, tmp_path, text, words):
    path = tmp_path / 'odd.yaml'
    path.write_bytes(text.encode())
    refused(cli('solve', '--tire', path, *POINT), path, words)


def mutated(tmp_path, mutate, name='typed.yaml'):
    document = shipped_document()
    mutate(document)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.mark.parametrize('mutate,words', [
    (lambda d: d.update(shell=[1, 2]), 'shell must be a mapping'),
    (lambda d: d.update(validity=5), 'validity must be a mapping'),
    (lambda d: d.update(name={'a': 1}), 'name must be a text'),
    (lambda d: d.update(name='n' * 10_000), '10000 characters'),
    (lambda d: d['foundation'].update(KA='350'), 'field foundation.KA must be a number'),
    (lambda d: d['foundation'].update(KA=10**400), 'foundation.KA'),
    (lambda d: d['foundation'].update(KA=float('nan')), 'out of range'),
    (lambda d: d['shell'].update(thickness_m=[0.03] * 5000), '<list of 5000 items>'),
    (lambda d: d['shell'].update(width_m='w' * 100_000), '100000 characters'),
    (lambda d: d.update({1: 'one', 'two': 2}), 'unknown field(s) [1, '),
    (lambda d: d['loss'].update({f'x{i}': i for i in range(300)}), 'and 295 more'),
])
def test_wrong_types_name_the_field_in_one_short_line(cli, tmp_path, mutate, words):
    path = mutated(tmp_path, mutate)
    refused(cli('solve', '--tire', path, *POINT), path, words)


def test_a_directory_fifo_or_unreadable_file_as_the_tire(cli, tmp_path):
    folder = tmp_path / 'tires.yaml'
    folder.mkdir()
    refused(cli('solve', '--tire', folder, *POINT), folder, 'not a regular file')
    refused(cli('solve', '--tire', tmp_path, *POINT), tmp_path, 'not a regular file')
    fifo = tmp_path / 'pipe.yaml'
    os.mkfifo(fifo)
    refused(cli('solve', '--tire', fifo, *POINT), fifo, 'not a regular file')
    if pathlib.Path('/proc/self/mem').exists():  # a regular file every read of which fails
        refused(cli('solve', '--tire', '/proc/self/mem', *POINT), '/proc/self/mem',
                'cannot read')


@pytest.mark.skipif(os.geteuid() == 0, reason='root reads a mode-000 file')
def test_unreadable_tire_file(cli, tmp_path):
    path = mutated(tmp_path, lambda d: None, 'locked.yaml')
    path.chmod(0)
    refused(cli('solve', '--tire', path, *POINT), path, 'Permission denied')


def test_tire_names_too_long_or_with_control_characters(cli, tmp_path):
    line = refused(cli('solve', '--tire', 'x' * 5000, *POINT), 'neither a shipped name nor',
                   '5000 characters')
    assert 'x' * 100 not in line
    refused(cli('solve', '--tire', 'no\nsuch\ttire', *POINT), r"'no\nsuch\ttire'")
    with pytest.raises(TireFileError) as info:
        load_tire('a\0b.yaml')
    one_line(info)


def test_save_tire_never_writes_a_file_that_would_not_load(tmp_path):
    tire = load_tire('belted_7.50x14')
    with pytest.raises(TireFileError) as info:
        save_tire(tire.replace(inflation_pressure_Pa=-5.0), tmp_path / 'neg.yaml')
    one_line(info, 'inflation_pressure_Pa')
    assert not (tmp_path / 'neg.yaml').exists()
    with pytest.raises(TireFileError) as info:
        save_tire(tire, tmp_path, overwrite=True)
    one_line(info, 'cannot write the tire file')


def test_calibrate_refuses_bad_numbers_and_targets(cli, tmp_path):
    base = ('calibrate', '--deflection', '0.02', '--patch-length', '0.2')
    for option, value in (('--pressure', '-5'), ('--pressure', 'nan'),
                          ('--drag', 'inf'), ('--drag-deflection', 'nan')):
        out = tmp_path / 'cal.yaml'
        extra = ('--drag-omega', '10') if option.startswith('--drag') else ()
        refused(cli(*base, option, value, *extra, '-o', out), option)
        assert not out.exists()
    refused(cli(*base, '-o', tmp_path, '--force'), tmp_path, 'cannot write the tire file')
    missing = tmp_path / 'no' / 'dir' / 'x.yaml'
    refused(cli(*base, '-o', missing), missing, 'cannot write the tire file')
    refused(cli(*base, '--name', 'n' * 500, '-o', tmp_path / 'long.yaml'), 'name must be a text')


# --------------------------------------------------------------------------------- table files

@pytest.fixture(scope='module')
def good(tmp_path_factory):
    return write_small_table(tmp_path_factory.mktemp('tables') / 'good.npz')


def npy(array):
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def npy_header_only(shape, descr='<f8'):
    """Return the ``.npy`` header of an array of ``shape`` without its data: a lie."""
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buffer, {'descr': descr, 'fortran_order': False, 'shape': tuple(shape)})
    return buffer.getvalue()


def write_zip(path, items, compression=zipfile.ZIP_STORED):
    """Write ``{name: bytes}`` members (names without ``.npy``) as an npz."""
    with zipfile.ZipFile(path, 'w', compression=compression) as archive:
        for name, data in items.items():
            archive.writestr(name + '.npy', data)
    return path


def signed(arrays, header):
    """Arrays with a re-signed header, as a careful forger would write them."""
    plain = {k: v for k, v in arrays.items() if k != 'header'}
    header = dict(header, sha256=table_file.checksum(header, plain))
    out = dict(arrays)
    out['header'] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    return out


def header_of(arrays):
    return json.loads(arrays['header'].tobytes().decode())


def expect_table_error(path, *words):
    with pytest.raises(TableError) as info:
        TireTable.load(path)
    return one_line(info, str(path), *words)


def test_npz_declaring_1e13_floats_is_refused_before_allocation(cli, tmp_path):
    bomb = write_zip(tmp_path / 'bomb.npz', {'x': npy_header_only((10**13,))})
    assert bomb.stat().st_size < 600
    refused(cli('lookup', '--table', bomb, *POINT), bomb, '80000000000000 bytes',
            peak_mb=PEAK_MB)


def test_absurd_array_shape_in_a_signed_table(cli, good, tmp_path):
    """Every array the header wants, the values' header declaring 10^14 bytes; re-signed."""
    arrays = members(good)
    items = {name: npy(array) for name, array in signed(arrays, header_of(arrays)).items()}
    items['rolling.values'] = npy_header_only((10**5, 10**4, 1000, 19))   # 1.5e14 bytes
    bomb = write_zip(tmp_path / 'shape.npz', items)
    line = refused(cli('lookup', '--table', bomb, *POINT), bomb, 'rolling.values',
                   'declares shape (100000, 10000, 1000, 19)', peak_mb=PEAK_MB)
    assert 'truncated or damaged' in line
    # Honest sizes, but a shape that is not the grid's: refused before the arrays are read.
    n_fields = arrays['rolling.values'].shape[-1]
    items['rolling.values'] = npy(np.zeros((5, 2, 3, n_fields)))
    wrong = write_zip(tmp_path / 'wrong.npz', items)
    refused(cli('lookup', '--table', wrong, *POINT), wrong,
            f'values have shape (5, 2, 3, {n_fields}), expected (5, 2, 8, {n_fields})')


def test_process_with_an_absurd_table_exits_2_and_writes_nothing(cli, tmp_path):
    bomb = write_zip(tmp_path / 'bomb.npz', {'x': npy_header_only((10**13,))})
    bag = paths.share_dir() / 'bags' / 'sample_drive'
    out = tmp_path / 'out'
    refused(cli('process', bag, '-o', out, '--table', bomb), bomb, peak_mb=PEAK_MB)
    assert not out.exists()


def test_lying_zip_directory_is_refused(good, tmp_path):
    data = bytearray(good.read_bytes())
    # The values member's central directory entry (its name's last occurrence): declare 2 GiB
    # uncompressed (offset 24), then 2 GiB both ways (offset 20 too).
    entry = data.rfind(b'PK\x01\x02', 0, data.rfind(b'rolling.values.npy'))
    assert entry > 0
    data[entry + 24:entry + 28] = (2**31).to_bytes(4, 'little')
    bad = tmp_path / 'lying.npz'
    bad.write_bytes(bytes(data))
    expect_table_error(bad, 'truncated or damaged', 'members declare')
    data[entry + 20:entry + 24] = (2**31).to_bytes(4, 'little')
    bad.write_bytes(bytes(data))
    expect_table_error(bad, 'truncated or damaged', 'members declare')


def test_sparse_table_files(cli, tmp_path, good):
    huge = tmp_path / 'huge.npz'
    with open(huge, 'wb') as handle:
        handle.write(good.read_bytes())
        handle.truncate(2 * 2**30)
    refused(cli('lookup', '--table', huge, *POINT), huge, 'larger than any table file',
            str(TABLE_LIMIT_BYTES), peak_mb=PEAK_MB)
    # Under the limit: only the end of the file is read, to find the zip directory.
    under = tmp_path / 'under.npz'
    with open(under, 'wb') as handle:
        handle.write(good.read_bytes())
        handle.truncate(TABLE_LIMIT_BYTES - 1)
    refused(cli('lookup', '--table', under, *POINT), under, 'truncated or damaged',
            peak_mb=PEAK_MB)


def test_zip_of_many_members_is_refused_before_zipfile_lists_them(tmp_path):
    bad = write_zip(tmp_path / 'many.npz', {f'm{i}': b'' for i in range(3000)})
    expect_table_error(bad, '3000 archive members')


def test_compressed_or_extra_members_are_refused(good, tmp_path):
    arrays = members(good)
    deflated = write_zip(tmp_path / 'deflated.npz', {k: npy(v) for k, v in arrays.items()},
                         compression=zipfile.ZIP_DEFLATED)
    expect_table_error(deflated, 'is compressed')
    extra = dict(arrays, smuggled=np.arange(3.0))
    added = write_zip(tmp_path / 'extra.npz',
                      {k: npy(v) for k, v in signed(extra, header_of(arrays)).items()})
    expect_table_error(added, "unexpected array 'smuggled'")
    odd = tmp_path / 'odd_name.npz'
    with zipfile.ZipFile(odd, 'w') as archive:
        archive.writestr('../../etc/passwd', b'root')
    expect_table_error(odd, "unexpected archive member '../../etc/passwd'")


def test_table_header_bombs(cli, good, tmp_path):
    arrays = members(good)
    deep = dict(arrays, header=np.frombuffer(b'[' * 200_000 + b']' * 200_000, np.uint8))
    path = write_zip(tmp_path / 'deep.npz', {k: npy(v) for k, v in deep.items()})
    refused(cli('lookup', '--table', path, *POINT), path, 'not valid JSON', peak_mb=PEAK_MB)
    big = dict(arrays, header=np.zeros(HEADER_LIMIT_BYTES + 1, np.uint8))
    path = write_zip(tmp_path / 'big.npz', {k: npy(v) for k, v in big.items()})
    expect_table_error(path, 'table header of')
    digits = dict(arrays, header=np.frombuffer(b'{"format": ' + b'9' * 5000 + b'}', np.uint8))
    path = write_zip(tmp_path / 'digits.npz', {k: npy(v) for k, v in digits.items()})
    expect_table_error(path, 'not valid JSON')
    header = dict(header_of(arrays), sha256=None)
    unsigned = dict(arrays, header=np.frombuffer(json.dumps(header).encode(), np.uint8))
    path = write_zip(tmp_path / 'sha.npz', {k: npy(v) for k, v in unsigned.items()})
    expect_table_error(path, 'malformed sha256')


def _layout(header, value):
    header['part_layouts']['rolling'] = value


def _segment(key, value):
    def mutate(header):
        header['part_layouts']['rolling']['segments'][-1][key] = value
    return mutate


@pytest.mark.parametrize('mutate,words', [
    (lambda h: _layout(h, 5), 'no valid deflection segments'),
    (_segment('nodes', math.inf), 'no valid deflection segments'),
    (_segment('nodes', '96'), 'no valid deflection segments'),
    (_segment('nodes', 10**9), 'bad deflection segments'),
    (_segment('map', ['sqrt']), 'bad deflection segments'),
    (lambda h: h.update(parts=[1, 'rolling']), 'unknown table parts'),
    (lambda h: h.update(loss_law='magic'), "unknown loss law 'magic'"),
    (lambda h: h.update(loss_law=['viscous']), 'unknown loss law'),
    (lambda h: h.update(pressure_scaled_fields=5), 'malformed pressure_scaled_fields'),
    (lambda h: h['tire'].update(KA='350'), "foundation.KA must be a number in SI units, got '35"),
    (lambda h: h['tire'].update(KA=math.nan), 'foundation.KA = nan is out of range'),
    (lambda h: h['tire'].update(outer_radius_m=0), 'shell.outer_radius_m = 0 is out of range'),
    (lambda h: h['tire'].update(name={'a': 1}), 'name must be a text, got <dict of 1 items>'),
    (lambda h: h['tire'].pop('KA'), 'malformed tire record'),
    (lambda h: h.update(tire=[1, 2]), 'malformed tire record'),
    (lambda h: h.update(fields='f' * 100_000), '100000 characters'),
    (lambda h: h.update(model_version='m' * 100_000), 'malformed model version'),
    (lambda h: h.update(format_version='v' * 100_000), '100000 characters'),
    (lambda h: h.update(format={'a': 1}), 'not a tire_shell_ros lookup table'),
])
def test_signed_tables_with_malformed_headers(good, tmp_path, mutate, words):
    arrays = members(good)
    header = header_of(arrays)
    mutate(header)
    path = write_zip(tmp_path / 'malformed.npz',
                     {k: npy(v) for k, v in signed(arrays, header).items()})
    expect_table_error(path, words)


def test_malformed_header_through_the_cli(cli, good, tmp_path):
    arrays = members(good)
    header = header_of(arrays)
    header['part_layouts']['rolling'] = 5
    path = write_zip(tmp_path / 'layout.npz',
                     {k: npy(v) for k, v in signed(arrays, header).items()})
    refused(cli('lookup', '--table', path, *POINT), path, 'no valid deflection segments')


@pytest.fixture(scope='module')
def structural(tmp_path_factory):
    table = build_table(load_tire('bias_ply_7.50x14'), 'structural',
                        GridSpec(n_omega=5, n_pressure=2, n_contact=6))
    path = tmp_path_factory.mktemp('tables') / 'structural.npz'
    table.save(path)
    return path


@pytest.mark.parametrize('member,change', [
    ('fwd_outer.omega_nodes', lambda a: a + 50.0),     # a query at Ω = 0 would index below it
    ('rest.pressure_nodes', lambda a: a * 2.0),
    ('rest.omega_nodes', lambda a: a + 1.0),
])
def test_parts_on_other_axes_are_refused(structural, tmp_path, member, change):
    """The compiled lookup indexes every part with the first part's axes, unchecked."""
    arrays = members(structural)
    arrays[member] = change(arrays[member])
    path = write_zip(tmp_path / 'axes.npz',
                     {k: npy(v) for k, v in signed(arrays, header_of(arrays)).items()})
    expect_table_error(path, f'inconsistent table ({member.split(".")[0]})', 'axes differ')


def test_table_arrays_of_other_types_or_order(good, tmp_path):
    arrays = members(good)
    items = {k: npy(v) for k, v in arrays.items()}
    items['rolling.values'] = npy(np.asfortranarray(arrays['rolling.values']))
    path = write_zip(tmp_path / 'fortran.npz', items)
    expect_table_error(path, 'Fortran order')
    items = {k: npy(v) for k, v in arrays.items()}
    items['rolling.flags'] = npy(arrays['rolling.flags'].astype('>i8'))
    path = write_zip(tmp_path / 'endian.npz', items)
    expect_table_error(path, "array 'rolling.flags' has dtype")


def test_a_directory_fifo_or_unreadable_table(cli, tmp_path):
    folder = tmp_path / 'dir.npz'
    folder.mkdir()
    refused(cli('lookup', '--table', folder, *POINT), folder, 'not a file')
    fifo = tmp_path / 'pipe.npz'
    os.mkfifo(fifo)
    refused(cli('lookup', '--table', fifo, *POINT), fifo, 'not a file')
    if pathlib.Path('/proc/self/mem').exists():
        refused(cli('lookup', '--table', '/proc/self/mem', *POINT), '/proc/self/mem')
    if os.geteuid() != 0:
        locked = tmp_path / 'locked.npz'
        locked.write_bytes(b'PK')
        locked.chmod(0)
        refused(cli('lookup', '--table', locked, *POINT), locked, 'Permission denied')


def test_tables_built_today_still_load_bit_for_bit(good):
    table = TireTable.load(good)
    again = build_table(load_tire('bias_ply_7.50x14'), 'viscous',
                        GridSpec(n_omega=5, n_pressure=2, n_contact=4))
    for name in ('omega_nodes', 'pressure_nodes', 'boundaries', 'values', 'flags'):
        np.testing.assert_array_equal(getattr(table.rolling, name),
                                      getattr(again.rolling, name))
    args = (np.linspace(0, 160, 23), np.linspace(0, 0.04, 23), np.linspace(1e5, 3.5e5, 23))
    a, b = table.lookup(*args), again.lookup(*args)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_an_unusable_cache_still_gives_a_table(cli, env, tmp_path):
    """$TIRE_SHELL_CACHE naming a file: a warning and an uncached table, not a traceback."""
    blocker = tmp_path / 'not_a_folder'
    blocker.write_text('x')
    env['TIRE_SHELL_CACHE'] = str(blocker)
    done = cli('lookup', *POINT, '--json')
    assert done.returncode == 0, done
    assert 'not caching the table' in done.stderr and str(blocker) in done.stderr
    assert json.loads(done.stdout)['load_N'] > 0


# ------------------------------------------------------------------------------ CLI numbers

def test_build_table_refuses_absurd_or_non_finite_grids(cli, tmp_path):
    out = tmp_path / 't.npz'
    refused(cli('build-table', '--tire', 'bias_ply_7.50x14', '--out', out,
                '--n-omega', '100000000'), 'bad grid', 'MiB', peak_mb=PEAK_MB)
    refused(cli('build-table', '--tire', 'bias_ply_7.50x14', '--loss', 'structural', '--out',
                out, '--n-omega', '1000', '--n-contact', '1000'), 'bad grid', peak_mb=PEAK_MB)
    for option in ('--speed-max', '--pressure-max', '--theta0-max'):
        refused(cli('build-table', '--tire', 'bias_ply_7.50x14', '--out', out, option, 'inf'),
                'bad grid', 'finite')
    assert not out.exists()
    refused(cli('build-table', '--tire', 'bias_ply_7.50x14', '--out', tmp_path / ('t' * 300)),
            'File name too long')


def test_grid_limit_matches_the_loader():
    spec = GridSpec()
    assert spec.table_bytes('structural') < TABLE_LIMIT_BYTES / 10
    with pytest.raises(TableError, match='MiB'):
        GridSpec(n_omega=8001).validate('viscous')
    GridSpec(n_omega=8001).validate()   # the size needs the loss law


def test_figures_refuses_too_many_points(cli, tmp_path):
    refused(cli('figures', '-o', tmp_path / 'figs', '--points', '100000000'), 'at most',
            peak_mb=PEAK_MB)
    assert not (tmp_path / 'figs').exists()


def test_non_finite_points_are_flagged_not_crashed(cli):
    """NaN and Inf are the model's invalid input: JSON null plus input_invalid, exit 0."""
    for verb in ('solve', 'lookup'):
        done = cli(verb, '--tire', 'bias_ply_7.50x14', '--omega', 'nan,inf,1e400,20',
                   '--deflection', '0.02', '--json')
        assert done.returncode == 0, done
        records = json.loads(done.stdout, parse_constant=pytest.fail)
        assert [('input_invalid' in r['flags']) for r in records] == [True, True, True, False]
        assert records[0]['load_N'] is None and records[3]['load_N'] > 0
    refused(cli('solve', '--tire', 'bias_ply_7.50x14', '--omega', '0x10',
                '--deflection', '0.02'), '--omega takes numbers', "'0x10'")


def test_garbage_number_is_quoted_short(cli):
    line = refused(cli('lookup', '--omega', '2' * 3000 + 'x', '--deflection', '0.02'),
                   '--omega takes numbers', '3001 characters')
    assert '2' * 200 not in line


def test_huge_vector_input_gives_every_point(cli):
    """15 000 points, near the 128 KiB a single argument may hold (each point was O(n))."""
    texts = [f'{w:.2f}' for w in np.linspace(0.0, 150.0, 15_000)]
    done = cli('lookup', '--omega', ','.join(texts), '--deflection', '0.02', '--json')
    assert done.returncode == 0, done
    records = json.loads(done.stdout)
    assert [r['omega_rad_s'] for r in records] == [float(t) for t in texts]
