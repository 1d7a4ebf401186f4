"""
One bag of a fleet run: its output bag (and table) written whole or not at all; a summary.

A task carries paths and settings only, never data: on Dask its message is pickled to the
worker (transport), and the worker reads the input and writes the outputs on a file system
that the client and every worker see at the same paths.

Writing. The output bag and its table are made in a staging folder beside them,
``<parent>/.<name>.<random>.partial``, and given their names only when complete: the table
first, the bag last, each with one rename (a hard link for the table, so an existing file is
never replaced without ``overwrite``). A worker killed at any point leaves no partial output at
either name, only its staging folder, which ``remove_leftovers`` deletes when the run is over.
A task Dask runs again (its worker died, before or after it finished) therefore finds either
nothing or the complete outputs of its earlier attempt: with ``overwrite`` off the output
folder belongs to this run (the command refuses an existing one), so an existing output is that
attempt's; the task checks it is byte for byte what it computed again (processing is
deterministic) and keeps it, so every output is written once. With ``overwrite`` an existing
bag is replaced as ``process`` replaces one (``bag.process.process_bag``), then its table.

The lookup table is loaded once per process (``lookup_table``): the tasks a worker runs after
the first reuse it from memory.
"""

import dataclasses
import filecmp
import os
import pathlib
import re
import shutil
import socket
import tempfile
import threading
import time

from tire_shell_ros.bag import folder
from tire_shell_ros.bag.errors import BagError, BagExistsError, BagWriteError
from tire_shell_ros.bag.limits import MAX_CHUNK_BYTES
from tire_shell_ros.bag.process import process_bag, ProcessOptions
from tire_shell_ros.bag.tire_table import write_table
from tire_shell_ros.quoting import quote_path
from tire_shell_ros.table import cache_path, default_table, TableError, TireTable

# Tables kept in memory per process: a run uses one; a long-lived worker serving runs with
# other tires keeps a few (a default table is ~20 MB).
MAX_TABLES = 4
_TABLES = {}
_TABLES_LOCK = threading.RLock()


@dataclasses.dataclass(frozen=True)
class LookupSpec:
    """Which lookup table a task uses: a table file, or the tire's default (cached) table."""

    tire: str = 'bias_ply_7.50x14'
    loss: str | None = None        # a loss law's name; None the tire file's (loss.law)
    path: str = ''                 # a table file; '' the default table of ``tire``


@dataclasses.dataclass(frozen=True)
class BagTask:
    """One bag to process: input, output bag folder, optional table file, settings."""

    name: str
    source: str
    output: str
    lookup: LookupSpec = LookupSpec()
    options: ProcessOptions = dataclasses.field(default_factory=ProcessOptions)
    table_output: str = ''          # '' no table
    table_format: str = ''          # one of bag.tire_table.TABLE_FORMATS with table_output
    wheels: tuple | None = None
    overwrite: bool = False
    max_chunk_bytes: int = MAX_CHUNK_BYTES


def _table_key(spec):
    """Return what identifies a table: its file and version, or the default's cache name."""
    if spec.path:
        try:
            st = os.stat(spec.path)
        except OSError as exc:
            raise TableError(f'{quote_path(spec.path)}: cannot read the table: '
                             f'{exc.strerror or exc}') from None
        return ('file', os.path.realpath(spec.path), st.st_mtime_ns, st.st_size, spec.loss)
    try:     # the cache file's name hashes the tire constants, loss law, model and grid
        return ('default', str(cache_path(spec.tire, spec.loss)))
    except TableError:
        return ('default', spec.tire, spec.loss)


def lookup_table(spec):
    """
    Return ``(table, loaded)``: the table of ``spec``, loaded only if this process has not.

    ``loaded`` tells whether this call read (or built) it. A table file changed on disk is
    loaded again (its key holds the modification time and size).

    Raises
    ------
    TableError
        If the table cannot be loaded or built.

    """
    key = _table_key(spec)
    with _TABLES_LOCK:    # a worker with several threads loads it once, not once per thread
        table = _TABLES.get(key)
        if table is not None:
            return table, False
        if spec.path:
            table = TireTable.load(spec.path, loss_law=spec.loss)
        else:
            table = default_table(spec.tire, spec.loss)
        remember_table(spec, table, key=key)
        return table, True


def remember_table(spec, table, *, key=None):
    """Keep a table already loaded (the command's own, in-process) for the tasks of ``spec``."""
    key = key or _table_key(spec)
    with _TABLES_LOCK:
        while len(_TABLES) >= MAX_TABLES:
            _TABLES.pop(next(iter(_TABLES)))
        _TABLES[key] = table


def new_summary(task):
    """Return the summary of a task before it ran (``run`` fills it)."""
    return {
        'name': task.name, 'input': task.source, 'output': task.output,
        'table': task.table_output or None, 'status': 'ok', 'error': None,
        'wheels': [], 'messages_in': 0, 'messages_out': 0, 'flagged': 0,
        'skipped_inputs': 0, 'skipped': {}, 'table_rows': None, 'seconds': 0.0,
        'table_loaded': False, 'kept_earlier_output': False,
        'worker': f'{socket.gethostname()}:{os.getpid()}',
    }


def failed(task, reason, seconds=0.0):
    """Return the summary of a task that failed with ``reason`` (one line of text)."""
    summary = new_summary(task)
    summary.update(status='failed', error=str(reason), seconds=seconds)
    return summary


def run(task, progress=None):
    """
    Process one bag into its outputs (module docstring) and return its summary.

    Never raises for a bad bag, table or file: the summary says ``status: failed`` and the
    ``error`` (naming the file), so one bad bag among many does not stop the others.

    Parameters
    ----------
    task : BagTask
        The bag, its outputs and settings.
    progress : callable, optional
        Called with one line of text per step (``process_bag``'s notes).

    Returns
    -------
    dict
        ``name, input, output, table, status ('ok' | 'failed'), error, wheels, messages_in,
        messages_out, flagged, skipped_inputs, skipped, table_rows, seconds, table_loaded,
        kept_earlier_output, worker``.

    """
    started = time.perf_counter()
    summary = new_summary(task)
    try:
        table, summary['table_loaded'] = lookup_table(task.lookup)
        result, rows, kept = _produce(task, table, progress)
    except (BagError, TableError, OSError) as exc:
        if isinstance(exc, OSError):   # a file the bag layer does not word (a full disk)
            where = quote_path(exc.filename) + ': ' if exc.filename else ''
            exc = f'{where}{exc.strerror or exc}'
        summary.update(status='failed', error=str(exc), seconds=time.perf_counter() - started)
        return summary
    summary.update(wheels=list(result['wheels']), messages_in=result['messages_in'],
                   messages_out=result['messages_out'], flagged=result['flagged'],
                   skipped=result['skipped'], table_rows=rows, kept_earlier_output=kept,
                   skipped_inputs=sum(sum(c.values()) for c in result['skipped'].values()))
    summary['seconds'] = time.perf_counter() - started
    return summary


def _produce(task, table, progress):
    """Write the task's outputs; return (process_bag's summary, table rows or None, kept)."""
    out = pathlib.Path(task.output)
    common = {'wheels': task.wheels, 'max_chunk_bytes': task.max_chunk_bytes,
              'progress': progress}
    if task.overwrite and os.path.lexists(out):
        # Replaced as process replaces a bag: once the new one is whole, other files kept.
        result = process_bag(task.source, out, table, task.options, overwrite=True, **common)
        rows = None
        if task.table_format:
            rows = write_table(out, task.table_output, task.table_format, overwrite=True)
        return result, rows, False
    stage = _staging_folder(out)
    try:
        new_bag = stage / out.name
        result = process_bag(task.source, new_bag, table, task.options, **common)
        rows, kept_table = None, False
        if task.table_format:
            new_table = stage / pathlib.Path(task.table_output).name
            rows = write_table(new_bag, new_table, task.table_format)
            kept_table = _install_file(new_table, pathlib.Path(task.table_output),
                                       task.overwrite)
        kept_bag = _install_bag(new_bag, out)
        return result, rows, kept_bag or kept_table
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _staging_folder(out):
    """Create ``<parent>/.<name>.<random>.partial`` beside ``out`` (``STAGING`` names)."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        return pathlib.Path(tempfile.mkdtemp(prefix=f'.{out.name}.', suffix='.partial',
                                             dir=out.parent))
    except OSError as exc:
        raise BagWriteError(f'{quote_path(out)}: cannot create the output folder: '
                            f'{exc.strerror or exc}') from None


def _install_file(new, target, replace):
    """Give a finished file its name; return True if an identical earlier one was kept."""
    try:
        try:
            folder.install_file(new, target, overwrite=replace)
            return False
        except FileExistsError:
            return _keep_identical(new, target)
    except OSError as exc:
        raise BagWriteError(f'{quote_path(target)}: cannot write it: '
                            f'{exc.strerror or exc}') from None
    finally:
        folder.sync_folder(target.parent)


def _install_bag(new, target):
    """Rename a finished bag folder to ``target``; return True if an identical one was kept."""
    try:
        os.rename(new, target)            # a folder in one step: whole or absent
    except OSError as exc:
        if not os.path.lexists(target):
            raise BagWriteError(f'{quote_path(target)}: cannot move the new bag into place: '
                                f'{exc.strerror or exc}') from None
        return _keep_identical(new, target)
    folder.sync_folder(target.parent)
    return False


def _keep_identical(new, target):
    """Keep an output already at ``target`` (an earlier attempt's) if identical, else fail."""
    if new.is_dir():
        names = sorted(os.listdir(new))
        same = (target.is_dir() and not target.is_symlink()
                and sorted(n for n in os.listdir(target) if folder.is_bag_file(n)) == names
                and all(filecmp.cmp(new / n, target / n, shallow=False) for n in names))
    else:
        same = target.is_file() and not target.is_symlink() and filecmp.cmp(
            new, target, shallow=False)
    if not same:
        raise BagExistsError(f'{quote_path(target)}: appeared while this bag was processed '
                             'and differs from its output; not replaced')
    return True


# Staging folders (tempfile.mkdtemp: 8 characters of [a-z0-9_]) and the table writer's
# temporary files (bag.folder.temporary_pattern), per output name.
def _leftover_patterns(name):
    escaped = re.escape(name)
    return (re.compile(rf'\.{escaped}\.[a-z0-9_]{{8}}\.partial'),
            folder.temporary_pattern(name))


def remove_leftovers(tasks):
    """
    Delete what killed attempts of ``tasks`` left: staging folders and temporary tables.

    Call it only when no task of the run is running any more (the run is over). Returns the
    paths removed.
    """
    removed = []
    for task in tasks:
        for target in (pathlib.Path(task.output),
                       pathlib.Path(task.table_output) if task.table_output else None):
            if target is None or not target.parent.is_dir():
                continue
            patterns = _leftover_patterns(target.name)
            with os.scandir(target.parent) as entries:
                found = [e for e in entries if any(p.fullmatch(e.name) for p in patterns)]
            for entry in found:
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path, ignore_errors=True)
                else:
                    try:
                        os.unlink(entry.path)
                    except OSError:
                        continue
                removed.append(entry.path)
    return removed
