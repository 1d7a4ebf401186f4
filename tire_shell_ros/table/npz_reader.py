"""
Read an ``.npz`` someone else wrote: every size is checked before any array is read.

``np.load`` trusts a file three ways: it reads what the zip directory lists (a directory of
millions of entries is gigabytes of Python objects), it allocates what each ``.npy`` header
declares (a 565-byte file declaring 10^13 floats gave numpy's MemoryError) and, given the whole
file, it holds it all (a 2 GB table file took 2.3 GB). :class:`NpzReader` checks, in order, the
file (a regular file of at most ``limit_bytes``), the zip's end record (at most
``max_members`` entries, no zip64), every member (a stored ``.npy``, as ``np.savez`` writes
it: a compressed one could unpack a thousand times its size) and every ``.npy`` header (shape,
dtype, and that the member holds exactly the bytes its shape needs), and lets the caller check
the shapes before it reads an array. So reading costs at most the file's size in memory.
Object arrays (pickles) are never read.
"""

import math
import os
import stat
import struct
import tokenize
import zipfile

import numpy as np

from tire_shell_ros.quoting import quote, quote_path
from tire_shell_ros.table.schema import TableError

# The end-of-central-directory record: signature, then counts, sizes, offset, comment length.
_END_SIGNATURE = b'PK\x05\x06'
_END_SIZE = 22
_ZIP64_LOCATOR = b'PK\x06\x07'
_ZIP64_LOCATOR_SIZE = 20
_MAX_COMMENT = 0xFFFF
# Bytes of central directory allowed per member (46 fixed, the name, extra fields).
_DIRECTORY_BYTES_PER_MEMBER = 512
# Largest .npy header read (numpy's own default for untrusted files).
_NPY_HEADER_LIMIT = 10_000
# What zipfile and numpy raise on damaged bytes: numpy parses a .npy header with ast (and, for
# old headers, tokenize), so garbage there is a SyntaxError or TokenError.
_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError, KeyError,
           NotImplementedError, struct.error, OverflowError, SyntaxError, tokenize.TokenError)


def shape_text(shape):
    """Show a shape in a message (a header may declare hundreds of dimensions)."""
    return str(tuple(shape)) if len(shape) <= 6 else f'<{len(shape)} dimensions>'


class NpyMember:
    """One ``.npy`` member as its header declares it: name (less ``.npy``), shape, dtype."""

    def __init__(self, name, shape, dtype):
        self.name, self.shape, self.dtype = name, shape, dtype
        self.nbytes = math.prod(shape) * dtype.itemsize


class NpzReader:
    """
    An open ``.npz`` whose directory and ``.npy`` headers are checked, arrays not yet read.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    limit_bytes : int
        Largest file [bytes]; the arrays' declared sizes add up to less.
    max_members : int
        Most members.

    Attributes
    ----------
    members : dict
        Member name (without ``.npy``) -> ``NpyMember``.

    Raises
    ------
    TableError
        Missing, not a file, too large, not an .npz, truncated or damaged, a pickled object
        array, or a member whose size differs from its header's shape.

    """

    def __init__(self, path, *, limit_bytes, max_members):
        self.path = path
        self.shown = quote_path(path)
        self._handle = self._open(limit_bytes)
        try:
            self._check_end_record(max_members)
            self._zip = zipfile.ZipFile(self._handle)
            self._infos = self._directory(max_members)
            self.members = {name: self._member(name) for name in self._infos}
        except _ERRORS as exc:
            self.close()
            raise self._damaged(exc) from None
        except BaseException:
            self.close()
            raise

    def _open(self, limit_bytes):
        try:
            fd = os.open(self.path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, 'O_CLOEXEC', 0))
        except FileNotFoundError:
            raise TableError(f'{self.shown}: no such table file') from None
        except (OSError, ValueError) as exc:   # ValueError: a NUL in the path
            raise self._unreadable(exc) from None
        try:
            info = os.fstat(fd)
        except OSError as exc:
            os.close(fd)
            raise self._unreadable(exc) from None
        if not stat.S_ISREG(info.st_mode):   # on the descriptor: fdopen refuses a folder
            os.close(fd)
            raise TableError(f'{self.shown}: not a file')
        handle = os.fdopen(fd, 'rb')
        try:
            if info.st_size > limit_bytes:
                raise TableError(f'{self.shown}: {info.st_size} bytes, larger than any table '
                                 f'file may be ({limit_bytes} bytes)')
            self._size = info.st_size
            if handle.read(2) != b'PK':
                raise TableError(f'{self.shown}: not a tire_shell_ros lookup table (not an '
                                 '.npz archive)')
        except OSError as exc:
            handle.close()
            raise self._unreadable(exc) from None
        except BaseException:
            handle.close()
            raise
        return handle

    def _unreadable(self, exc):
        """Return the error for an ``OSError`` or ``ValueError`` opening or reading the file."""
        return TableError(f'{self.shown}: cannot read table file: '
                          f'{getattr(exc, "strerror", None) or exc}')

    def _damaged(self, exc):
        """Return the error for what ``zipfile`` or numpy raised on the bytes (``_ERRORS``)."""
        return TableError(f'{self.shown}: truncated or damaged table file ({quote(str(exc))})')

    def _check_end_record(self, max_members):
        """Bound the zip directory before ``zipfile`` reads it (it makes an object per entry)."""
        tail_size = min(self._size, _END_SIZE + _MAX_COMMENT + _ZIP64_LOCATOR_SIZE)
        self._handle.seek(self._size - tail_size)
        tail = self._handle.read(tail_size)
        # zipfile's own order: a record without comment at the very end, else the last one.
        at = len(tail) - _END_SIZE
        if at < 0 or tail[at:at + 4] != _END_SIGNATURE:
            at = tail.rfind(_END_SIGNATURE, 0, max(0, len(tail) - _END_SIZE))
        if at < 0:
            raise zipfile.BadZipFile('no end of central directory record')
        entries, directory_bytes = struct.unpack('<HI', tail[at + 10:at + 16])
        if tail[max(0, at - _ZIP64_LOCATOR_SIZE):at].startswith(_ZIP64_LOCATOR):
            raise TableError(f'{self.shown}: a zip64 archive; a table file never is one')
        if entries > max_members or directory_bytes > max_members * _DIRECTORY_BYTES_PER_MEMBER:
            raise TableError(f'{self.shown}: {entries} archive members ({directory_bytes} bytes '
                             f'of directory); a table file has at most {max_members}')

    def _directory(self, max_members):
        infos, total = {}, 0
        listed = self._zip.infolist()
        if len(listed) > max_members:
            raise TableError(f'{self.shown}: {len(listed)} archive members; a table file has '
                             f'at most {max_members}')
        for info in listed:
            name = info.filename
            if not name.endswith('.npy') or name[:-4] in infos:
                raise TableError(f'{self.shown}: unexpected archive member {quote(name)} (a '
                                 'table file holds .npy arrays, each once)')
            if info.compress_type != zipfile.ZIP_STORED:
                raise TableError(f'{self.shown}: member {quote(name)} is compressed (method '
                                 f'{info.compress_type}); a table file stores its arrays as '
                                 'they are')
            total += info.file_size
            if info.compress_size != info.file_size or total > self._size:
                raise TableError(f'{self.shown}: truncated or damaged table file (members '
                                 f'declare {total} bytes in a file of {self._size})')
            infos[name[:-4]] = info
        return infos

    def _member(self, name):
        """Read one member's ``.npy`` header; check its size against the member's."""
        info = self._infos[name]
        with self._zip.open(info) as member:
            version = np.lib.format.read_magic(member)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(
                    member, max_header_size=_NPY_HEADER_LIMIT)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(
                    member, max_header_size=_NPY_HEADER_LIMIT)
            else:
                raise ValueError(f'member {name!r}: .npy version {version} is not read')
            offset = member.tell()
        if dtype.hasobject:
            raise TableError(f'{self.shown}: holds a pickled object array ({quote(name)}); '
                             'refused (a table never contains pickles)')
        if fortran and len(shape) > 1:
            raise TableError(f'{self.shown}: array {quote(name)} is in Fortran order; a table '
                             'file stores C order')
        item = NpyMember(name, tuple(int(n) for n in shape), dtype)
        if any(n < 0 for n in item.shape) or offset + item.nbytes != info.file_size:
            raise TableError(f'{self.shown}: truncated or damaged table file (array '
                             f'{quote(name)} declares shape {shape_text(item.shape)}, '
                             f'{item.nbytes} bytes, but its member holds '
                             f'{info.file_size - offset})')
        return item

    def read(self, name):
        """Return the array ``name``: its header was checked, so it allocates what it holds."""
        try:
            with self._zip.open(self._infos[name]) as member:
                return np.lib.format.read_array(member, allow_pickle=False,
                                                max_header_size=_NPY_HEADER_LIMIT)
        except _ERRORS as exc:
            raise self._damaged(exc) from None

    def close(self):
        """Close the file."""
        zip_file = getattr(self, '_zip', None)
        if zip_file is not None:
            zip_file.close()
        self._handle.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()
