"""
Lookup tables of the shell model: build once, load safely, look up in microseconds.

``build_table`` solves the model on a grid over wheel speed, deflection and inflation pressure;
``TireTable.load`` reads and validates a table file; ``default_table`` builds, caches and loads
the default table of a tire; ``TireTable.lookup`` interpolates every solution field.
"""

from tire_shell_ros.table.build import build_table, GridSpec
from tire_shell_ros.table.cache import cache_path, default_table
from tire_shell_ros.table.lookup import load_table, TireTable
from tire_shell_ros.table.schema import model_version, TableError
from tire_shell_ros.table.table_file import save_table

__all__ = [
    'build_table', 'cache_path', 'default_table', 'GridSpec', 'load_table', 'model_version',
    'save_table', 'TableError', 'TireTable',
]
