"""
Fleet processing: many bags through ``tire-shell process``, one task per bag, on Dask.

Layer: above ``bag`` and ``plots``, below ``node``. A task runs the single-bag engine
(``bag.process``) and the table writer (``bag.tire_table``) on files, with a lookup table from
``table``; nothing here speaks DDS or imports rclpy, so a Dask worker needs no ROS graph.

- ``inputs``: the command line's BAG arguments (bags, folders holding bags, globs) as named
  inputs, two inputs with one name refused before any work;
- ``task``: one bag into its output bag (and table), staged under a temporary name and renamed
  when complete; the lookup table loaded once per process;
- ``engine``: where the tasks run: in this process, on a local cluster of worker processes, or
  on an existing Dask scheduler.
"""
