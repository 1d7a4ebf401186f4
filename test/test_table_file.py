"""Table files: every bad file is a TableError naming the file and the problem."""

import io
import json
import zipfile

import numpy as np
import pytest

from table_files import members, write_small_table
from tire_shell_ros.table import build_table, GridSpec, table_file, TableError, TireTable
from tire_shell_ros.tire_file import load_tire


@pytest.fixture(scope='module')
def good(tmp_path_factory):
    return write_small_table(tmp_path_factory.mktemp('tables') / 'good.npz')


def write(path, arrays):
    with open(path, 'wb') as handle:
        np.savez(handle, **arrays)


def header_of(arrays):
    return json.loads(arrays['header'].tobytes().decode())


def with_header(arrays, header):
    out = dict(arrays)
    out['header'] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    return out


def expect_error(path, match, **kwargs):
    with pytest.raises(TableError) as info:
        TireTable.load(path, **kwargs)
    message = str(info.value)
    assert str(path) in message
    assert match in message, message
    return message


def test_good_file_loads_and_describes_itself(good):
    table = TireTable.load(good, tire=load_tire('bias_ply_7.50x14'), loss_law='viscous')
    header = table.header
    assert header['format'] == 'tire_shell_ros.lookup_table'
    assert header['units']['load_N'] == 'N' and header['loss_law'] == 'viscous'
    assert header['tire']['KA'] == 350.0 and len(header['sha256']) == 64
    assert header['axes']['omega']['count'] == 5
    with zipfile.ZipFile(good) as archive:     # plain .npy members: no pickle anywhere
        assert all(name.endswith('.npy') for name in archive.namelist())


def test_missing_file(tmp_path):
    expect_error(tmp_path / 'nope.npz', 'no such table file')


def test_truncated_file(good, tmp_path):
    data = good.read_bytes()
    for cut in (len(data) // 2, len(data) - 30, 100):
        bad = tmp_path / f'cut{cut}.npz'
        bad.write_bytes(data[:cut])
        expect_error(bad, 'truncated or damaged')


def test_not_an_npz(tmp_path):
    bad = tmp_path / 'text.npz'
    bad.write_text('hello, I am not a table\n')
    expect_error(bad, 'not an .npz archive')
    pickled = tmp_path / 'pickle.npz'
    pickled.write_bytes(b'\x80\x04\x95' + b'\x00' * 40)
    expect_error(pickled, 'not an .npz archive')


def test_foreign_npz(tmp_path):
    bad = tmp_path / 'foreign.npz'
    write(bad, {'x': np.arange(3.0)})
    expect_error(bad, 'no header member')
    other = tmp_path / 'other_format.npz'
    write(other, {'header': np.frombuffer(b'{"format": "something.else"}', dtype=np.uint8)})
    expect_error(other, "format 'something.else'")
    garbage = tmp_path / 'garbage_header.npz'
    write(garbage, {'header': np.frombuffer(b'{not json', dtype=np.uint8)})
    expect_error(garbage, 'not valid JSON')


def test_object_array_is_refused_without_unpickling(good, tmp_path):
    arrays = members(good)
    buffer = io.BytesIO()
    np.save(buffer, np.array([{'evil': 1}], dtype=object), allow_pickle=True)
    bad = tmp_path / 'object.npz'
    with zipfile.ZipFile(bad, 'w') as archive:
        for name, array in arrays.items():
            if name == 'rolling.values':
                continue
            item = io.BytesIO()
            np.save(item, array)
            archive.writestr(name + '.npy', item.getvalue())
        archive.writestr('rolling.values.npy', buffer.getvalue())
    expect_error(bad, 'pickled object array')


def test_edited_array_fails_the_checksum(good, tmp_path):
    arrays = members(good)
    arrays['rolling.values'][2, 1, 5, 3] *= 1.01
    bad = tmp_path / 'edited.npz'
    write(bad, arrays)
    expect_error(bad, 'checksum mismatch')


def test_edited_header_fails_the_checksum(good, tmp_path):
    arrays = members(good)
    header = header_of(arrays)
    header['tire']['KA'] = 190.0
    bad = tmp_path / 'edited_header.npz'
    write(bad, with_header(arrays, header))
    expect_error(bad, 'checksum mismatch')


def resign(arrays, header):
    """Re-sign an edited header, as a careful forger would: the checks behind the checksum."""
    plain = {k: v for k, v in arrays.items() if k != 'header'}
    header['sha256'] = table_file.checksum(header, plain)
    return with_header(arrays, header)


def test_wrong_format_version(good, tmp_path):
    arrays = members(good)
    header = header_of(arrays)
    header['format_version'] = 99
    bad = tmp_path / 'version.npz'
    write(bad, resign(arrays, header))
    expect_error(bad, 'format version 99')


def test_wrong_model_version(good, tmp_path):
    arrays = members(good)
    header = header_of(arrays)
    header['model_version'] = '0000000000000000'
    bad = tmp_path / 'model.npz'
    write(bad, resign(arrays, header))
    expect_error(bad, 'model version 0000000000000000')
    assert TireTable.load(bad, check_model=False).header['model_version'] == '0' * 16


def test_missing_array_and_bad_shape(good, tmp_path):
    arrays = members(good)
    del arrays['rolling.flags']
    header = header_of(arrays)
    bad = tmp_path / 'missing.npz'
    write(bad, resign(arrays, header))
    expect_error(bad, "lacks array 'rolling.flags'")
    arrays = members(good)
    arrays['rolling.values'] = arrays['rolling.values'][:, :, :-1]
    bad = tmp_path / 'shape.npz'
    write(bad, resign(arrays, header_of(arrays)))
    expect_error(bad, 'values have shape')


def test_mismatched_tire_and_loss(good):
    belted = load_tire('belted_7.50x14')
    message = expect_error(good, 'built for tire', tire=belted)
    assert 'KA' in message or 'name' in message
    expect_error(good, "built for the 'viscous' loss law", loss_law='structural')


def test_save_refuses_to_overwrite(good):
    table = TireTable.load(good)
    with pytest.raises(TableError, match='refusing to overwrite'):
        table.save(good)
    table.save(good, overwrite=True)
    assert TireTable.load(good).header['sha256'] == table.header['sha256']


@pytest.fixture(scope='module')
def structural(tmp_path_factory):
    tire = load_tire('bias_ply_7.50x14')
    table = build_table(tire, 'structural', GridSpec(n_omega=5, n_pressure=2, n_contact=6))
    path = tmp_path_factory.mktemp('tables') / 'structural.npz'
    table.save(path)
    return table, path


def test_structural_file_round_trip_gives_the_same_lookups(structural):
    from tire_shell_ros.table.lookup import SidedTable
    table, path = structural
    loaded = TireTable.load(path, tire=load_tire('bias_ply_7.50x14'), loss_law='structural')
    assert isinstance(loaded, SidedTable)
    assert sorted(loaded.header['parts']) == ['aft_inner', 'aft_outer', 'fwd_inner',
                                              'fwd_outer', 'rest']
    assert loaded.header['part_layouts']['fwd_inner']['boundaries'] == ['zero', 'side_onset',
                                                                      'max']
    rng = np.random.default_rng(3)
    args = (rng.uniform(0, 160, 50), rng.uniform(0, 0.04, 50), rng.uniform(1e5, 3.5e5, 50))
    a, b = table.lookup(*args), loaded.lookup(*args)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    one = loaded.lookup(80.0, 0.02, 2e5)
    assert isinstance(one['load_N'], np.float64) and isinstance(one['flags'], np.int64)
    assert one['load_N'] == table.lookup(80.0, 0.02, 2e5)['load_N']


def test_structural_file_with_a_part_missing_or_no_layout(structural, tmp_path):
    _table, path = structural
    arrays = members(path)
    for key in [k for k in arrays if k.startswith('aft_outer.')]:
        del arrays[key]
    header = header_of(arrays)
    header['parts'].remove('aft_outer')
    bad = tmp_path / 'part.npz'
    write(bad, resign(arrays, header))
    expect_error(bad, 'unknown table parts')
    arrays = members(path)
    header = header_of(arrays)
    del header['part_layouts']
    bad = tmp_path / 'layout.npz'
    write(bad, resign(arrays, header))
    expect_error(bad, 'no valid deflection segments for part')
