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

This module knows the file, not the table classes: ``read_table`` returns a file's header, tire
and parts, ``lookup.load_table`` makes the table of them, and ``save_table`` reads only a
table's header and parts.
"""

import hashlib
import io
import json
import math
import os
import pathlib
import tempfile
import zipfile

import numpy as np

from tire_shell_ros.model import Tire
from tire_shell_ros.table.grid import GridPart, SEGMENT_MAPS
from tire_shell_ros.table.schema import (
    FORMAT_NAME,
    FORMAT_VERSION,
    model_version,
    STORED_FIELDS,
    TableError,
)

ARRAYS = ('omega_nodes', 'pressure_nodes', 'boundaries', 'values', 'flags')
# The part sets a table may have: viscous, and structural (one per edge and branch, and rest).
PART_SETS = (['rolling'], ['aft_inner', 'aft_outer', 'fwd_inner', 'fwd_outer', 'rest'])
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
    if path.exists() and not overwrite:
        raise TableError(f'{path} exists; refusing to overwrite it (use --force / overwrite)')
    arrays = table_arrays(table)
    header = dict(table.header)
    header['sha256'] = checksum(header, arrays)
    members = dict(arrays)
    members['header'] = np.frombuffer(json.dumps(header, indent=1).encode(), dtype=np.uint8)
    directory = path.parent if str(path.parent) else pathlib.Path('.')
    try:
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
        raise TableError(f'{path}: cannot write table: {exc.strerror or exc}') from None
    table.header = header
    table.path = path


def _read_members(path):
    """Every member of the npz as an array, or TableError for an unreadable file."""
    if not path.exists():
        raise TableError(f'{path}: no such table file')
    if not path.is_file():
        raise TableError(f'{path}: not a file')
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise TableError(f'{path}: cannot read table file: {exc.strerror or exc}') from None
    if not data.startswith(b'PK'):
        raise TableError(f'{path}: not a tire_shell_ros lookup table (not an .npz archive)')
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            return {name: npz[name] for name in npz.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        if 'allow_pickle' in str(exc):
            raise TableError(f'{path}: holds a pickled object array; refused (a table never '
                             'contains pickles)') from None
        raise TableError(f'{path}: truncated or damaged table file ({exc})') from None


def _parse_header(path, members):
    if 'header' not in members:
        raise TableError(f'{path}: not a tire_shell_ros lookup table (no header member)')
    raw = members['header']
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise TableError(f'{path}: not a tire_shell_ros lookup table (header is not bytes)')
    try:
        header = json.loads(raw.tobytes().decode('utf-8'))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TableError(f'{path}: table header is not valid JSON ({exc})') from None
    if not isinstance(header, dict) or header.get('format') != FORMAT_NAME:
        got = header.get('format') if isinstance(header, dict) else type(header).__name__
        raise TableError(f'{path}: not a tire_shell_ros lookup table (format {got!r}, '
                         f'expected {FORMAT_NAME!r})')
    version = header.get('format_version')
    if version != FORMAT_VERSION:
        raise TableError(f'{path}: table format version {version!r}; this software reads '
                         f'version {FORMAT_VERSION}: rebuild it with tire-shell build-table')
    for key in ('model_version', 'tire', 'loss_law', 'fields', 'axes', 'parts', 'sha256'):
        if key not in header:
            raise TableError(f'{path}: table header lacks {key!r}')
    return header


def _tire_from_header(path, header):
    fields = {f.name for f in Tire.__dataclass_fields__.values()}
    tire_dict = header['tire']
    if not isinstance(tire_dict, dict) or set(tire_dict) != fields:
        raise TableError(f'{path}: table header has a malformed tire record')
    try:
        return Tire(**tire_dict)
    except TypeError as exc:
        raise TableError(f'{path}: table header has a malformed tire record ({exc})') from None


def _check_part(path, name, arrays, header):
    """Shapes, dtypes and values of one part; return a GridPart."""
    for key in ARRAYS:
        member = f'{name}.{key}'
        if member not in arrays:
            raise TableError(f'{path}: table lacks array {member!r}')
        if arrays[member].dtype.str != _DTYPES[key]:
            raise TableError(f'{path}: array {member!r} has dtype {arrays[member].dtype}, '
                             f'expected {_DTYPES[key]}')
    o, p = arrays[f'{name}.omega_nodes'], arrays[f'{name}.pressure_nodes']
    b, v, f = (arrays[f'{name}.{k}'] for k in ('boundaries', 'values', 'flags'))
    layout = header.get('part_layouts')
    segments = layout.get(name, {}).get('segments') if isinstance(layout, dict) else None
    try:
        nodes = [int(s['nodes']) for s in segments]
        maps = [s['map'] for s in segments]
    except (TypeError, KeyError, ValueError):
        raise TableError(f'{path}: table header has no valid deflection segments for part '
                         f'{name!r}') from None
    problems = []
    if o.ndim != 1 or o.size < 2 or p.ndim != 1 or p.size < 2:
        problems.append('axes need at least 2 nodes each')
    elif not (np.all(np.isfinite(o)) and np.all(np.isfinite(p))):
        problems.append('axes are not finite')
    elif np.any(np.diff(o) < 0) or np.any(np.diff(p) <= 0):
        problems.append('axes are not increasing')
    elif (not np.allclose(np.diff(o), (o[-1] - o[0]) / (o.size - 1), rtol=1e-9, atol=1e-12)
          or not np.allclose(np.diff(p), (p[-1] - p[0]) / (p.size - 1), rtol=1e-9)):
        problems.append('axes are not uniform')
    if any(m not in SEGMENT_MAPS for m in maps) or any(n < 2 for n in nodes):
        problems.append(f'bad deflection segments {segments}')
    rows = sum(nodes)
    n_fields = len(header['fields'])
    if v.shape != (o.size, p.size, rows, n_fields):
        problems.append(f'values have shape {v.shape}, expected '
                        f'{(o.size, p.size, rows, n_fields)}')
    if f.shape != (o.size, p.size, rows):
        problems.append(f'flags have shape {f.shape}, expected {(o.size, p.size, rows)}')
    if b.shape != (o.size, p.size, len(nodes) + 1):
        problems.append(f'boundaries have shape {b.shape}')
    elif not np.all(np.isfinite(b)):
        problems.append('boundaries are not finite')
    elif not (np.all(b[..., 0] == b[0, 0, 0]) and np.all(b[..., -1] == b[0, 0, -1])
              and b[0, 0, 0] < b[0, 0, -1]):
        problems.append('deflection range differs between nodes')
    if problems:
        raise TableError(f'{path}: inconsistent table ({name}): ' + '; '.join(problems))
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
    below the table classes, so that they can read and write files without a circle.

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
        Missing, truncated, foreign, wrong-version, edited (checksum) or mismatched file.

    """
    path = pathlib.Path(path)
    members = _read_members(path)
    header = _parse_header(path, members)
    arrays = {k: v for k, v in members.items() if k != 'header'}
    if checksum(header, arrays) != header['sha256']:
        raise TableError(f'{path}: checksum mismatch: the table was modified or damaged '
                         'after it was written')
    if header['fields'] != list(STORED_FIELDS):
        raise TableError(f'{path}: table fields {header["fields"]} differ from this '
                         "software's; rebuild it with tire-shell build-table")
    if check_model and header['model_version'] != model_version():
        raise TableError(f'{path}: built by model version {header["model_version"]}, this is '
                         f'{model_version()}: rebuild it with tire-shell build-table')
    table_tire = _tire_from_header(path, header)
    if tire is not None:
        same, key = _same_tire(tire, table_tire)
        if not same:
            raise TableError(f'{path}: built for tire {table_tire.name!r} with {key} = '
                             f'{getattr(table_tire, key)!r}, but {tire.name!r} has '
                             f'{getattr(tire, key)!r}')
    if loss_law is not None and header['loss_law'] != loss_law:
        raise TableError(f'{path}: built for the {header["loss_law"]!r} loss law, not '
                         f'{loss_law!r}')
    expected = PART_SETS[0] if header['loss_law'] == 'viscous' else PART_SETS[1]
    if not isinstance(header['parts'], list) or sorted(header['parts']) != expected:
        raise TableError(f'{path}: unknown table parts {header["parts"]} for the '
                         f'{header["loss_law"]!r} loss law (expected {expected})')
    parts = {name: _check_part(path, name, arrays, header) for name in header['parts']}
    return header, table_tire, parts
