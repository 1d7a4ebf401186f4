"""
The table file: a ``.npz`` (numpy's zip of ``.npy`` arrays, read with allow_pickle=False).

Members: ``header`` (uint8 bytes of a UTF-8 JSON document: axes, fields, units, tire constants,
loss law, model version, grid spec, each part's deflection segments, sha256) and, per part P
(viscous: ``rolling``; structural: ``fwd_inner``, ``aft_inner``, ``fwd_outer``, ``aft_outer``
and ``rest``), ``P.omega_nodes``, ``P.pressure_nodes``, ``P.boundaries``, ``P.values``,
``P.flags``.

The sha256 covers the header (without its ``sha256`` key, canonical JSON) and every array's
name, dtype, shape and bytes, so an edited header or array is caught. Every problem found while
loading is a ``TableError`` whose message names the file and what is wrong.

The checksum stops accidents, not forgers: anyone can re-sign a file. So every size is checked
before it is read (``npz_reader``: the file at most ``TABLE_LIMIT_BYTES``, stored ``.npy``
members whose bytes match their headers; the JSON header at most ``HEADER_LIMIT_BYTES``; each
array's shape the one the header's grid gives), and every header entry a table uses is checked
for its type and range, the tire record as a tire file is.

This module knows the file, not the table classes: ``read_table`` returns a file's header, tire
and parts, ``lookup.load_table`` makes the table of them, and ``save_table`` reads only a
table's header and parts.
"""

import hashlib
import json
import math
import os
import pathlib
import tempfile

import numpy as np

from tire_shell_ros.model import LossLawError
from tire_shell_ros.model.loss_registry import law_class
from tire_shell_ros.quoting import quote, quote_path
from tire_shell_ros.table.grid import GridPart, SEGMENT_MAPS
from tire_shell_ros.table.npz_reader import NpzReader, shape_text
from tire_shell_ros.table.schema import (
    FORMAT_NAME,
    FORMAT_VERSION,
    HEADER_LIMIT_BYTES,
    MAX_MEMBERS,
    MAX_SEGMENT_NODES,
    MAX_SEGMENTS,
    model_version,
    STORED_FIELDS,
    TABLE_LIMIT_BYTES,
    TableError,
)
from tire_shell_ros.tire_file import tire_from_record, TireFileError

ARRAYS = ('omega_nodes', 'pressure_nodes', 'boundaries', 'values', 'flags')
# The part sets a table may have: viscous, and structural (one per edge and branch, and rest);
# a plug-in law's table may also be rolling with rest, or sided without rest.
PART_SETS = (['rolling'], ['aft_inner', 'aft_outer', 'fwd_inner', 'fwd_outer', 'rest'],
             ['rest', 'rolling'], ['aft_inner', 'aft_outer', 'fwd_inner', 'fwd_outer'])
_DTYPES = {'omega_nodes': '<f8', 'pressure_nodes': '<f8', 'boundaries': '<f8', 'values': '<f8',
           'flags': '<i8'}


def checksum(header, arrays):
    """sha256 of the header (less its ``sha256``) and the arrays, in name order."""
    digest = hashlib.sha256()
    body = {k: v for k, v in header.items() if k != 'sha256'}
    digest.update(json.dumps(body, sort_keys=True, separators=(',', ':')).encode())
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(name.encode())
        digest.update(array.dtype.str.encode())
        digest.update(repr(array.shape).encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def table_arrays(table):
    """Return the arrays a table file stores, by member name."""
    arrays = {}
    parts = getattr(table, 'parts', None) or {'rolling': table.rolling, 'rest': table.rest}
    for part_name, part in parts.items():
        if part is None:
            continue
        for name in ARRAYS:
            arrays[f'{part_name}.{name}'] = np.ascontiguousarray(
                getattr(part, name), dtype=_DTYPES[name])
    return arrays


def save_table(table, path, *, overwrite=False):
    """
    Write ``table`` to ``path`` atomically (temporary file, then rename).

    Raises
    ------
    TableError
        The file exists and ``overwrite`` is false, or it cannot be written.

    """
    path = pathlib.Path(path)
    shown = quote_path(path)
    arrays = table_arrays(table)
    header = dict(table.header)
    header['sha256'] = checksum(header, arrays)
    members = dict(arrays)
    members['header'] = np.frombuffer(json.dumps(header, indent=1).encode(), dtype=np.uint8)
    directory = path.parent if str(path.parent) else pathlib.Path('.')
    try:
        if path.exists() and not overwrite:
            raise TableError(f'{shown} exists; refusing to overwrite it (use --force / '
                             'overwrite)')
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=directory)
        try:
            with os.fdopen(fd, 'wb') as handle:
                np.savez(handle, **members)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    except OSError as exc:
        raise TableError(f'{shown}: cannot write table: {exc.strerror or exc}') from None
    table.header = header
    table.path = path


def _read_header(path, npz):
    """Read the header member once its size is checked; check its format and version."""
    shown = quote_path(path)
    if 'header' not in npz.members:
        raise TableError(f'{shown}: not a tire_shell_ros lookup table (no header member)')
    member = npz.members['header']
    if member.dtype.str != '|u1' or len(member.shape) != 1:
        raise TableError(f'{shown}: not a tire_shell_ros lookup table (header is not bytes)')
    if member.nbytes > HEADER_LIMIT_BYTES:
        raise TableError(f'{shown}: table header of {member.nbytes} bytes, more than the '
                         f'{HEADER_LIMIT_BYTES}-byte limit')
    try:
        header = json.loads(npz.read('header').tobytes().decode('utf-8'))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        # ValueError: bad JSON, or an integer of more digits than Python converts.
        raise TableError(f'{shown}: table header is not valid JSON '
                         f'({quote(str(exc))})') from None
    if not isinstance(header, dict) or header.get('format') != FORMAT_NAME:
        got = header.get('format') if isinstance(header, dict) else type(header).__name__
        raise TableError(f'{shown}: not a tire_shell_ros lookup table (format {quote(got)}, '
                         f'expected {FORMAT_NAME!r})')
    version = header.get('format_version')
    if version != FORMAT_VERSION:
        raise TableError(f'{shown}: table format version {quote(version)}; this software reads '
                         f'version {FORMAT_VERSION}: rebuild it with tire-shell build-table')
    for key in ('model_version', 'tire', 'loss_law', 'fields', 'axes', 'parts', 'sha256'):
        if key not in header:
            raise TableError(f'{shown}: table header lacks {key!r}')
    return header


def _is_text_list(value):
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


def _check_header(path, header):
    """Check the header entries a table is made of: fields, loss law, parts, versions."""
    shown = quote_path(path)
    if header['fields'] != list(STORED_FIELDS):
        raise TableError(f'{shown}: table fields {quote(header["fields"])} differ from this '
                         "software's; rebuild it with tire-shell build-table")
    scaled = header.get('pressure_scaled_fields', [])
    if not _is_text_list(scaled) or not set(scaled) <= set(STORED_FIELDS):
        raise TableError(f'{shown}: table header has malformed pressure_scaled_fields '
                         f'{quote(scaled)}')
    version = header['model_version']
    if not (isinstance(version, str) and len(version) == 16
            and all(c in '0123456789abcdef' for c in version)):
        raise TableError(f'{shown}: table header has a malformed model version {quote(version)}')
    if not isinstance(header['sha256'], str):
        raise TableError(f'{shown}: table header has a malformed sha256 {quote(header["sha256"])}')
    law = header['loss_law']
    try:
        cls = law_class(law)
    except LossLawError as exc:
        raise TableError(f'{shown}: table header has an unknown loss law {quote(law)}: '
                         f'{exc}') from None
    # The law says its layout (a table of a plug-in law is read where the plug-in is
    # installed, as it was built).
    expected = [PART_SETS[{(False, False): 0, (True, True): 1, (False, True): 2,
                           (True, False): 3}[(bool(cls.kinked), bool(cls.jumps_at_rest))]]]
    if not _is_text_list(header['parts']) or sorted(header['parts']) not in expected:
        raise TableError(f'{shown}: unknown table parts {quote(header["parts"])} for the '
                         f'{law!r} loss law (expected {" or ".join(map(str, expected))})')
    rule = header.get('branch_rule', 'closed_form')
    if rule not in ('closed_form', 'edge'):
        raise TableError(f'{shown}: table header has an unknown branch_rule {quote(rule)}')


def _segments(path, name, header):
    """Return a part's deflection segments from the header, (nodes, maps), each checked."""
    layout = header.get('part_layouts')
    entry = layout.get(name) if isinstance(layout, dict) else None
    segments = entry.get('segments') if isinstance(entry, dict) else None
    if not isinstance(segments, list):
        segments = []
    nodes, maps = [], []
    for segment in segments:
        count = segment.get('nodes') if isinstance(segment, dict) else None
        if isinstance(count, bool) or not isinstance(count, int):
            break
        nodes.append(count)
        maps.append(segment.get('map'))
    if not segments or len(nodes) != len(segments):
        raise TableError(f'{quote_path(path)}: table header has no valid deflection segments '
                         f'for part {name!r}')
    if (len(nodes) > MAX_SEGMENTS or any(not 2 <= n <= MAX_SEGMENT_NODES for n in nodes)
            or any(not isinstance(m, str) or m not in SEGMENT_MAPS for m in maps)):
        raise TableError(f'{quote_path(path)}: inconsistent table ({name}): bad deflection '
                         f'segments {quote(json.dumps(segments))} (at most {MAX_SEGMENTS} '
                         f'segments of 2 to {MAX_SEGMENT_NODES} nodes, maps '
                         f'{", ".join(SEGMENT_MAPS)})')
    return nodes, maps


def _check_shapes(path, name, members, nodes, n_fields):
    """Check a part's arrays as their ``.npy`` headers declare them, before any is read."""
    shown = quote_path(path)
    shapes = {}
    for key in ARRAYS:
        member = f'{name}.{key}'
        if member not in members:
            raise TableError(f'{shown}: table lacks array {member!r}')
        if members[member].dtype.str != _DTYPES[key]:
            raise TableError(f'{shown}: array {member!r} has dtype {members[member].dtype}, '
                             f'expected {_DTYPES[key]}')
        shapes[key] = members[member].shape
    o, p = shapes['omega_nodes'], shapes['pressure_nodes']
    problems = []
    if len(o) != 1 or o[0] < 2 or len(p) != 1 or p[0] < 2:
        problems.append('axes need at least 2 nodes each')
    else:
        n_o, n_p, rows = o[0], p[0], sum(nodes)
        expected = {'values': (n_o, n_p, rows, n_fields), 'flags': (n_o, n_p, rows),
                    'boundaries': (n_o, n_p, len(nodes) + 1)}
        for key, shape in expected.items():
            if shapes[key] != shape:
                problems.append(f'{key} have shape {shape_text(shapes[key])}, expected {shape}')
    if problems:
        raise TableError(f'{shown}: inconsistent table ({name}): ' + '; '.join(problems))


def _check_members(path, npz, header, layouts):
    """Every member is one the header's parts need, of the shape their grid gives."""
    wanted = {'header'} | {f'{part}.{key}' for part in header['parts'] for key in ARRAYS}
    extra = sorted(set(npz.members) - wanted)
    if extra:
        raise TableError(f'{quote_path(path)}: unexpected array {quote(extra[0])} in the table '
                         f'(parts {", ".join(header["parts"])})')
    for part, (nodes, _maps) in layouts.items():
        _check_shapes(path, part, npz.members, nodes, len(header['fields']))


def _tire_from_header(path, header):
    """Return the table's tire, checked as a tire file is (ranges too: lookups divide by a0)."""
    record = header['tire']
    try:
        if isinstance(record, dict) and not isinstance(record.get('name'), str):
            raise TireFileError(f'tire record: name must be a text, got '
                                f'{quote(record.get("name"))}')
        return tire_from_record(record, source='tire record')
    except TireFileError as exc:
        raise TableError(f'{quote_path(path)}: table header has a malformed tire record '
                         f'({exc})') from None


def _check_values(path, name, arrays, nodes, maps):
    """Check a part's node values (axes, deflection range) and return its GridPart."""
    o, p = arrays[f'{name}.omega_nodes'], arrays[f'{name}.pressure_nodes']
    b, v, f = (arrays[f'{name}.{k}'] for k in ('boundaries', 'values', 'flags'))
    problems = []
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(p))):
        problems.append('axes are not finite')
    elif np.any(np.diff(o) < 0) or np.any(np.diff(p) <= 0):
        problems.append('axes are not increasing')
    elif (not np.allclose(np.diff(o), (o[-1] - o[0]) / (o.size - 1), rtol=1e-9, atol=1e-12)
          or not np.allclose(np.diff(p), (p[-1] - p[0]) / (p.size - 1), rtol=1e-9)):
        problems.append('axes are not uniform')
    if not np.all(np.isfinite(b)):
        problems.append('boundaries are not finite')
    elif not (np.all(b[..., 0] == b[0, 0, 0]) and np.all(b[..., -1] == b[0, 0, -1])
              and b[0, 0, 0] < b[0, 0, -1]):
        problems.append('deflection range differs between nodes')
    if problems:
        raise TableError(f'{quote_path(path)}: inconsistent table ({name}): '
                         + '; '.join(problems))
    return GridPart(o, p, b, nodes, maps, v, f)


def _same_tire(a, b):
    da, db = a.as_dict(), b.as_dict()
    for key in da:
        x, y = da[key], db[key]
        if isinstance(x, float) or isinstance(y, float):
            if not math.isclose(float(x), float(y), rel_tol=1e-12, abs_tol=0.0):
                return False, key
        elif x != y:
            return False, key
    return True, None


def read_table(path, *, tire=None, loss_law=None, check_model=True):
    """
    Read and validate a table file: the pieces a table is made of.

    ``lookup.load_table`` (and ``TireTable.load``) turn them into the table; this module stays
    below the table classes, so that they can read and write files without a circle. Every
    size is checked before the bytes are read: the file's (``TABLE_LIMIT_BYTES``), the
    header's (``HEADER_LIMIT_BYTES``), and each array's shape against the grid the header
    describes, so a file costs the memory of the table it honestly holds, never more.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.npz`` table.
    tire : tire_shell_ros.model.Tire, optional
        When given, the table must have been built for exactly these constants.
    loss_law : str, optional
        When given, the table's loss law must be this one.
    check_model : bool
        Refuse a table built by another version of the model code (default).

    Returns
    -------
    header : dict
        The table's JSON header.
    tire : tire_shell_ros.model.Tire
        The tire the table was built for (from its header).
    parts : dict
        Part name -> ``GridPart``.

    Raises
    ------
    TableError
        Missing, too large, truncated, foreign, wrong-version, edited (checksum), inconsistent
        or mismatched file.

    """
    path = pathlib.Path(path)
    shown = quote_path(path)
    with NpzReader(path, limit_bytes=TABLE_LIMIT_BYTES, max_members=MAX_MEMBERS) as npz:
        header = _read_header(path, npz)
        _check_header(path, header)
        layouts = {name: _segments(path, name, header) for name in header['parts']}
        _check_members(path, npz, header, layouts)
        arrays = {name: npz.read(name) for name in npz.members if name != 'header'}
    if checksum(header, arrays) != header['sha256']:
        raise TableError(f'{shown}: checksum mismatch: the table was modified or damaged '
                         'after it was written')
    if check_model and header['model_version'] != model_version():
        raise TableError(f'{shown}: built by model version {header["model_version"]}, this is '
                         f'{model_version()}: rebuild it with tire-shell build-table')
    table_tire = _tire_from_header(path, header)
    if tire is not None:
        same, key = _same_tire(tire, table_tire)
        if not same:
            raise TableError(f'{shown}: built for tire {quote(table_tire.name)} with {key} = '
                             f'{quote(getattr(table_tire, key))}, but {quote(tire.name)} has '
                             f'{quote(getattr(tire, key))}')
    if loss_law is not None and header['loss_law'] != loss_law:
        raise TableError(f'{shown}: built for the {header["loss_law"]!r} loss law, not '
                         f'{quote(loss_law)}')
    parts = {name: _check_values(path, name, arrays, *layouts[name]) for name in header['parts']}
    _check_shared_axes(path, parts)
    return header, table_tire, parts


def _check_shared_axes(path, parts):
    """
    Check that every part has the same Ω and p0 nodes (``rest``: the p0 nodes, Ω = 0).

    A lookup clamps a query to the first part's axes and then indexes every part with them; the
    compiled kernel does not check bounds, so a forged part on other axes would be read outside
    its arrays.
    """
    names = sorted(parts)
    first = parts['rolling' if 'rolling' in parts else 'fwd_inner']
    for name in names:
        part = parts[name]
        same_p = np.array_equal(part.pressure_nodes, first.pressure_nodes)
        same_o = (np.all(part.omega_nodes == 0.0) if name == 'rest'
                  else np.array_equal(part.omega_nodes, first.omega_nodes))
        if not (same_p and same_o):
            raise TableError(f'{quote_path(path)}: inconsistent table ({name}): its axes differ '
                             "from the other parts'")
