"""
The default table of a tire: built on first use, cached, loaded from the cache afterwards.

Cache files live in ``paths.cache_dir()`` (``$TIRE_SHELL_CACHE``, else
``$XDG_CACHE_HOME/tire_shell_ros``, else ``~/.cache/tire_shell_ros``), named
``<tire>-<loss>-<key>.npz`` where the key hashes the tire constants (with its tire file's loss
law and that law's parameters), the loss law and its parameters, the model version, the
builder's version (``schema.builder_version``), the grid spec and the file format version: a
changed tire, law, model, builder or grid never reuses a stale entry. A cache entry that fails
validation is rebuilt with a warning.
"""

import hashlib
import json
import pathlib
import re
import warnings

from tire_shell_ros import paths
from tire_shell_ros.model import law_for, LossLawError, Tire
from tire_shell_ros.quoting import quote, quote_path
from tire_shell_ros.table.build import build_table, GridSpec
from tire_shell_ros.table.lookup import load_table
from tire_shell_ros.table.schema import (
    builder_version,
    FORMAT_VERSION,
    model_version,
    TableError,
)
from tire_shell_ros.table.table_file import save_table
from tire_shell_ros.tire_file import load_tire, resolve_tire_path, TireFileError


def _resolve_tire(tire_name_or_path):
    if isinstance(tire_name_or_path, Tire):
        return tire_name_or_path
    try:
        return load_tire(tire_name_or_path)
    except TireFileError as exc:
        raise TableError(str(exc)) from None


def _law_name(tire, loss_law, source=None):
    """Return the law that runs (``loss_law``, else the tire file's), validated."""
    try:
        return law_for(tire, loss_law)
    except LossLawError as exc:
        where = f'tire {quote(tire.name)}'
        if source is not None and not isinstance(source, Tire):
            try:
                where = f'tire file {quote_path(resolve_tire_path(source))}'
            except TireFileError:
                pass
        raise TableError(f'loss law {quote(loss_law or tire.loss_law)} for {where}: '
                         f'{exc}') from None


def cache_key(tire, loss_law, spec):
    """Hash of everything a cached table depends on (16 hex digits)."""
    law = _law_name(tire, loss_law)
    document = {'tire': tire.as_dict(), 'loss_law': law.name, 'model': model_version(),
                'builder': builder_version(), 'grid': spec.as_dict(), 'format': FORMAT_VERSION}
    if law.parameters:
        document['loss_parameters'] = law.describe()['parameters']
    text = json.dumps(document, sort_keys=True, separators=(',', ':'))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def cache_path(tire_name_or_path, loss_law=None, spec=None):
    """Where the default table of this tire and loss law (default the tire's) is cached."""
    tire = _resolve_tire(tire_name_or_path)
    spec = spec or GridSpec()
    safe = re.sub(r'[^A-Za-z0-9._-]+', '_', tire.name) or 'tire'
    loss_law = _law_name(tire, loss_law, tire_name_or_path).name
    key = cache_key(tire, loss_law, spec)
    try:
        directory = paths.cache_dir()
    except OSError as exc:  # $TIRE_SHELL_CACHE names a file, or a folder that cannot be made
        raise TableError(f'table cache {quote_path(exc.filename or "")}: cannot use it: '
                         f'{exc.strerror or exc}') from None
    return pathlib.Path(directory) / f'{safe}-{loss_law}-{key}.npz'


def default_table(tire_name_or_path, loss_law=None, *, spec=None, progress=None):
    """
    Return the default table of a tire, building and caching it on first use.

    Parameters
    ----------
    tire_name_or_path : str, pathlib.Path or Tire
        Shipped tire name (``bias_ply_7.50x14``), YAML path or a ``Tire``.
    loss_law : str, optional
        Loss law: a shipped or registered name; default the tire file's (viscous if none).
    spec : GridSpec, optional
        Grid; default ``GridSpec()``.
    progress : callable, optional
        Called with progress messages while building.

    """
    tire = _resolve_tire(tire_name_or_path)
    spec = spec or GridSpec()
    loss_law = _law_name(tire, loss_law, tire_name_or_path).name
    try:
        path = cache_path(tire, loss_law, spec)
    except TableError as exc:  # no usable cache: still a working (uncached) table
        warnings.warn(f'not caching the table: {exc}', RuntimeWarning, stacklevel=2)
        return build_table(tire, loss_law, spec, progress=progress)
    if path.exists():
        try:
            return load_table(path, tire=tire, loss_law=loss_law)
        except TableError as exc:
            warnings.warn(f'rebuilding the cached table: {exc}', RuntimeWarning, stacklevel=2)
    table = build_table(tire, loss_law, spec, progress=progress)
    try:
        save_table(table, path, overwrite=True)
    except TableError as exc:  # a read-only cache still gives a working (uncached) table
        warnings.warn(f'could not cache the table: {exc}', RuntimeWarning, stacklevel=2)
    return table
