"""
What a table is, below every module that builds, reads or looks one up.

The file format's name and version, the fields a table stores, the version of the model code
that built it and the one error every table problem raises. ``build``, ``table_file``,
``lookup`` and ``cache`` all import these from here, so none of them imports another to reach
them.
"""

import functools
import hashlib
import pathlib

from tire_shell_ros import model
from tire_shell_ros.model import SOLUTION_FIELDS

FORMAT_NAME = 'tire_shell_ros.lookup_table'
FORMAT_VERSION = 3
# Fields computed exactly from the (clamped) inputs instead of interpolated.
EXACT_FIELDS = ('omega_rad_s', 'speed_mps', 'deflection_m', 'pressure_Pa', 'theta0')
STORED_FIELDS = tuple(f for f in SOLUTION_FIELDS if f not in EXACT_FIELDS and f != 'flags')
# Stored divided by the node's p0 and multiplied back by the query's: Eq. 53 makes load and
# moment p0 times a function of the patch, so the quotient is much smoother across p0.
PRESSURE_SCALED = ('load_N', 'drag_N', 'moment_Nm')


# Limits of a table file, checked before any of it is read (``npz_reader``). The default tables
# are 18 MB (viscous) and 71 MB (structural); a grid 14 times the structural default still fits.
# GridSpec.validate refuses to build a table that would not.
TABLE_LIMIT_BYTES = 1 << 30
# The JSON header is 3-7 kB.
HEADER_LIMIT_BYTES = 1 << 20
# Archive members: 6 in a viscous table, 26 in a structural one.
MAX_MEMBERS = 64
# Deflection segments of one part (3 or 2 today) and nodes of one segment.
MAX_SEGMENTS = 8
MAX_SEGMENT_NODES = 1_000_000


class TableError(Exception):
    """A table file that cannot be used (names the file and what is wrong), or a bad request."""


# The table package's modules that decide what a built table holds (its nodes and values), not
# how it is read: a change to one makes cached tables stale, as a change to the model does.
BUILDER_MODULES = ('build.py', 'grid.py', 'side_roots.py')


@functools.lru_cache(maxsize=1)
def builder_version() -> str:
    """Version of the table builder: a hash of ``BUILDER_MODULES`` (16 hex digits)."""
    digest = hashlib.sha256()
    root = pathlib.Path(__file__).resolve().parent
    for name in BUILDER_MODULES:
        digest.update(name.encode())
        digest.update((root / name).read_bytes())
    return digest.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def model_version() -> str:
    """
    Version of the model code: a hash of ``tire_shell_ros/model/*.py`` (16 hex digits).

    Any change to the model's source makes older tables (and cache entries) stale.
    """
    digest = hashlib.sha256()
    root = pathlib.Path(model.__file__).resolve().parent
    for path in sorted(root.glob('*.py')):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]
