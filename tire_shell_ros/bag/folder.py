"""
A bag folder never reaches outside itself: the names it may use, and how files are written.

Reading: every file a bag names (``relative_file_paths`` and ``files`` of ``metadata.yaml``,
the ``*.mcap`` found in the folder, ``metadata.yaml`` itself) must be a regular file that
resolves inside the folder: a relative path without ``..``, and no link that leaves. Anything
else refuses the bag (:class:`~tire_shell_ros.bag.errors.BagPathError`) before a byte of it
is read, so a crafted ``metadata.yaml`` cannot make a tool open ``/etc/passwd`` or rewrite
``../elsewhere/victim.mcap``.

Writing: every file is created new, never written through whatever is at its name. A file
that replaces another (``metadata.yaml``, a repaired ``.mcap``, an image) is written under a
temporary name in the same folder, opened with ``O_CREAT | O_EXCL | O_NOFOLLOW`` (so a link
planted at that name makes the open fail instead of being followed), synced, and renamed over
the old name (a rename replaces a link; it never writes into what the link points to). A
bag's ``.mcap`` files are created the same way under their own names (a recorder killed
half way must leave them where ``bag repair`` finds them). Replacing a bag folder removes
the folder's own bag files, or a link standing at its name, never what a link points to.
"""

from collections.abc import Callable, Iterator
import contextlib
import errno
import io
import os
import pathlib
import re
import secrets
import shutil
import stat
import tempfile
from typing import Any, BinaryIO

from tire_shell_ros.bag.errors import BagExistsError, BagFormatError, BagPathError, BagWriteError
from tire_shell_ros.quoting import quote

METADATA_FILE = 'metadata.yaml'
# os.open flags of a file that must be new: fails on anything at its name, a link included.
NEW_FILE_FLAGS = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW
                  | getattr(os, 'O_CLOEXEC', 0))
FILE_MODE = 0o644

Path = str | os.PathLike[str]


# -- reading: names inside the folder ----------------------------------------------------------

def _inside(root: str, real: str) -> bool:
    return real == root or real.startswith(root.rstrip(os.sep) + os.sep)


def member(folder: Path, name: Any, where: Path) -> pathlib.Path:
    """
    Return ``folder / name`` after checking it is a regular file that stays inside ``folder``.

    Parameters
    ----------
    folder : path-like
        The bag folder.
    name : any
        A file name as the bag gives it (from ``metadata.yaml``: any YAML value).
    where : path-like
        What names it (``metadata.yaml``, or the folder), for the error text.

    Raises
    ------
    BagFormatError
        If ``name`` is not a string (a malformed ``metadata.yaml``).
    BagPathError
        If ``name`` is absolute, has a ``..`` part or a NUL, or resolves (through links)
        outside ``folder``.
    FileNotFoundError
        If it stays inside but is not there (the caller words that).

    """
    if not isinstance(name, str) or not name:
        raise BagFormatError(f'{where}: lists a file name that is not a string: {quote(name)}')
    pure = pathlib.PurePosixPath(name)
    if '\x00' in name or pure.is_absolute() or pathlib.PurePath(name).is_absolute():
        raise BagPathError(f'{where}: lists {quote(name)}, an absolute path: a bag names only '
                           'files inside its folder')
    if '..' in pure.parts:
        raise BagPathError(f'{where}: lists {quote(name)}, which leaves the bag folder (..)')
    return check_inside(folder, pathlib.Path(folder) / name, where)


def check_inside(folder: Path, path: pathlib.Path, where: Path) -> pathlib.Path:
    """
    Return ``path`` after checking that it resolves inside ``folder`` and is a regular file.

    Raises
    ------
    BagPathError
        If a link takes it outside ``folder``, or it is not a regular file (a folder, a FIFO
        that would block the reader, a device).
    FileNotFoundError
        If there is nothing at ``path`` (or only a link to nothing inside the folder).

    """
    root = os.path.realpath(folder)
    real = os.path.realpath(path)
    if not _inside(root, real):
        raise BagPathError(f'{where}: {_shown(path)} resolves to {_shown(real)}, outside the '
                           'bag folder (a link that leaves it): refused')
    mode = os.stat(real).st_mode   # FileNotFoundError for a dangling link
    if not stat.S_ISREG(mode):
        raise BagPathError(f'{where}: {_shown(path)} is not a regular file')
    return path


def _shown(path: Path) -> str:
    """Show a path in an error text: whole (at most PATH_MAX), escaped to one line."""
    return quote(os.fspath(path), limit=4096)


# -- writing: every file new -------------------------------------------------------------------

def create_new(path: Path) -> int:
    """Create ``path``, which must not exist (not even as a link); return the descriptor."""
    return os.open(path, NEW_FILE_FLAGS, FILE_MODE)


def open_new(path: Path) -> io.FileIO:
    """Return ``open(path, 'xb', buffering=0)`` that also refuses a link at ``path``."""
    return io.FileIO(create_new(path), 'wb', closefd=True)


# A file being written goes under ``.<name>.<2 x TEMPORARY_TOKEN_BYTES hex digits>.tmp``
# beside its final name (``temporary_pattern``).
TEMPORARY_TOKEN_BYTES = 6


def temporary_pattern(name: str) -> re.Pattern:
    """Return the regex of the temporary names a file ``name`` is written under."""
    return re.compile(rf'\.{re.escape(name)}\.[0-9a-f]{{{2 * TEMPORARY_TOKEN_BYTES}}}\.tmp')


def _temporary(path: pathlib.Path) -> tuple[pathlib.Path, int]:
    """Create a new temporary file beside ``path``: (its path, descriptor)."""
    while True:
        tmp = path.with_name(f'.{path.name}.{secrets.token_hex(TEMPORARY_TOKEN_BYTES)}.tmp')
        try:
            return tmp, create_new(tmp)
        except FileExistsError:
            continue


def install_file(new: Path, path: Path, *, overwrite: bool) -> None:
    """
    Give the finished file ``new`` the name ``path`` in one step; ``new`` is gone after.

    With ``overwrite`` whatever is at ``path`` (a file, a link) is replaced, never written
    through. Without, nothing at ``path`` is ever replaced: ``new`` is hard-linked there, so a
    file that appeared meanwhile is found too (renamed where the file system has no hard
    links, after a check).

    Raises
    ------
    FileExistsError
        Without ``overwrite``, if anything is at ``path`` (``new`` is left as it was).

    """
    if overwrite:
        os.replace(new, path)
        return
    try:
        os.link(new, path, follow_symlinks=False)
    except FileExistsError:
        raise
    except OSError:
        if os.path.lexists(path):
            raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(path)) from None
        os.rename(new, path)            # no hard links on this file system
        return
    os.unlink(new)


def replace_file(path: Path, write: Callable[[BinaryIO], Any], *,
                 overwrite: bool = True) -> pathlib.Path:
    """
    Write a file as a new one: ``write(stream)`` into a temporary, fsync, rename onto ``path``.

    Whatever is at ``path`` (a file, a link) is replaced, never written into; readers see the
    old file or the whole new one. With ``overwrite=False`` an existing ``path`` is kept
    instead (``install_file``). On any failure the temporary is removed and ``path`` is
    untouched.

    Raises
    ------
    FileExistsError
        With ``overwrite=False``, if anything is at ``path``.
    OSError
        From creating, writing, syncing or renaming (the caller names the file).

    """
    path = pathlib.Path(path)
    tmp, fd = _temporary(path)
    try:
        with open(fd, 'wb', closefd=True) as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        install_file(tmp, path, overwrite=overwrite)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    sync_folder(path.parent)
    return path


def copy_new(source: Path, target: Path) -> None:
    """
    Copy ``source`` to ``target``, which must not exist; never through a link at ``target``.

    The copy is written under a temporary name, synced, then given its name with a hard link
    (which fails if anything appeared at ``target``) or, where the file system has none, a
    rename.

    Raises
    ------
    FileExistsError
        If anything (a link included) is at ``target``.
    OSError
        From reading or writing.

    """
    target = pathlib.Path(target)
    if os.path.lexists(target):
        raise FileExistsError(f'{target} exists')
    tmp, fd = _temporary(target)
    try:
        with open(source, 'rb') as src, open(fd, 'wb', closefd=True) as dst:
            shutil.copyfileobj(src, dst, 1024 * 1024)
            dst.flush()
            os.fsync(dst.fileno())
        shutil.copystat(source, tmp)
        try:
            os.link(tmp, target, follow_symlinks=False)
        except OSError as exc:
            if isinstance(exc, FileExistsError) or os.path.lexists(target):
                raise FileExistsError(f'{target} exists') from None
            os.rename(tmp, target)   # no hard links on this file system
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def fsync_file(path: Path) -> None:
    """Flush a finished file to the disk (before a rename makes it the bag's)."""
    fd = os.open(path, os.O_RDONLY | getattr(os, 'O_CLOEXEC', 0) | os.O_NOFOLLOW)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def sync_folder(folder: Path) -> None:
    """Flush a folder's entries (a rename is durable once its folder is synced); best effort."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, 'O_DIRECTORY', 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def is_bag_file(name: str) -> bool:
    """Tell whether a folder entry is one a bag writer owns (``*.mcap``, ``metadata.yaml``)."""
    return name.endswith('.mcap') or name == METADATA_FILE


def clear_bag_folder(path: Path) -> None:
    """
    Make ``path`` ready for a new bag: its own ``*.mcap`` and ``metadata.yaml`` removed.

    Other files stay. A link standing at ``path`` itself is removed (the linked folder is not
    emptied); links in the folder are removed as links (what they point to stays).

    Raises
    ------
    BagExistsError
        If ``path`` is a file, or holds a folder named like a bag file.
    BagWriteError
        If an entry cannot be removed.

    """
    path = pathlib.Path(path)
    try:
        if path.is_symlink():
            path.unlink()
            return
        if not path.is_dir():
            raise BagExistsError(f'{path}: exists and is not a folder')
        with os.scandir(path) as entries:
            old = [e for e in entries if is_bag_file(e.name)]
        for entry in old:
            if entry.is_dir(follow_symlinks=False):
                raise BagExistsError(f'{entry.path}: a folder where a bag file goes; move it '
                                     'away')
            os.unlink(entry.path)
    except OSError as exc:
        raise BagWriteError(f'{path}: cannot replace the bag: {exc.strerror or exc}') from None


@contextlib.contextmanager
def staged_bag(target: Path, *, overwrite: bool) -> Iterator[pathlib.Path]:
    """
    Yield a folder to write a whole bag into; it becomes ``target`` only if the block succeeds.

    The bag is written into ``<parent>/.<name>.<random>.partial/<name>`` (same file names as at
    ``target``, same file system), then moved into place: renamed to ``target`` if nothing is
    there, else (``overwrite``) its files replace ``target``'s own bag files (or a link at
    ``target`` is replaced by the folder). A failure, ``KeyboardInterrupt`` included, removes
    the staging folder and leaves ``target`` as it was.

    Raises
    ------
    BagExistsError
        If ``target`` exists and not ``overwrite``, or is a file.
    BagWriteError
        If the staging folder cannot be made or the bag cannot be moved into place.

    """
    target = pathlib.Path(target)
    exists = os.path.lexists(target)
    if exists and not overwrite:
        raise BagExistsError(f'{target}: output bag exists; choose another name or allow '
                             'overwrite')
    if exists and not target.is_symlink() and not target.is_dir():
        raise BagExistsError(f'{target}: exists and is not a folder')
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        stage = pathlib.Path(tempfile.mkdtemp(prefix=f'.{target.name}.', suffix='.partial',
                                              dir=target.parent))
    except OSError as exc:
        raise BagWriteError(f'{target}: cannot create the output folder: '
                            f'{exc.strerror or exc}') from None
    try:
        yield stage / target.name
        _install(stage / target.name, target)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _install(new: pathlib.Path, target: pathlib.Path) -> None:
    try:
        if not os.path.lexists(target):
            os.rename(new, target)
            return
        clear_bag_folder(target)
        if not os.path.lexists(target):      # it was a link: the new folder takes its place
            os.rename(new, target)
            return
        for name in sorted(os.listdir(new)):
            os.replace(new / name, target / name)
        sync_folder(target)
    except OSError as exc:
        raise BagWriteError(f'{target}: cannot move the new bag into place: '
                            f'{exc.strerror or exc}') from None
