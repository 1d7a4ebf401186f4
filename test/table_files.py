"""A small table file for the tests of table files, and its members read back (no pickle)."""

import numpy as np

from tire_shell_ros.table import build_table, GridSpec
from tire_shell_ros.tire_file import load_tire

# Small enough to build in a fraction of a second, with every part a viscous table has.
SMALL_GRID = GridSpec(n_omega=5, n_pressure=2, n_contact=4)


def write_small_table(path):
    """Build the bias ply's viscous table on ``SMALL_GRID``, save it to ``path``, return it."""
    build_table(load_tire('bias_ply_7.50x14'), 'viscous', SMALL_GRID).save(path)
    return path


def members(path):
    """Return {member name: array} of a table file."""
    with np.load(path, allow_pickle=False) as npz:
        return {k: npz[k].copy() for k in npz.files}
