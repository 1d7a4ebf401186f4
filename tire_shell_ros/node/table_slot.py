"""
Which lookup table a tire node serves from, and the reloads that replace it.

Node layer, but no rclpy: ``TireShellNode`` owns one ``TableSlot``, and the tests drive one
directly. A reload loads on a worker thread while the old table serves; with several reloads in
flight the last one asked for is put in service (not the last to finish), and only its failure
is reported. Any failure of a load (an exception of any kind, or no result within
``table_load_timeout``) keeps the old table serving and ends as an ERROR naming the file; the
texts are bounded (``quoting``), whatever the file held.

The fallback inflation pressure (``output_policy.fallback_pressure_Pa``) depends on
the serving table's tire, so it lives here too.
"""

import threading
from typing import Callable, Optional

from tire_shell_ros import output_policy as policy
from tire_shell_ros.node.parameters import Config
from tire_shell_ros.quoting import quote, shorten
from tire_shell_ros.table import default_table, TableError, TireTable


class TableLoadError(Exception):
    """The table ``config`` asks for cannot be loaded (the message names the file)."""


def load_table(config: Config) -> TireTable:
    """
    Load the lookup table ``config`` asks for, and warm its compiled lookup up.

    Parameters
    ----------
    config : parameters.Config
        ``table_path`` (a file, whose own tire is used) or ``tire`` + ``loss_law`` (default
        table, built and cached on first use).

    Raises
    ------
    TableLoadError
        With the table/tire error's message (names the file).

    """
    try:
        if config.table_path:
            table = TireTable.load(config.table_path, loss_law=config.loss_law or None)
        else:
            table = default_table(config.tire, loss_law=config.loss_law or None)
    except (TableError, OSError, ValueError) as exc:
        raise TableLoadError(f'cannot load the lookup table: {shorten(str(exc))}') from None
    except Exception as exc:  # e.g. RecursionError, MemoryError from a hostile file
        raise TableLoadError(f'cannot load the lookup table for {_source(config)}: '
                             f'{type(exc).__name__}: {shorten(str(exc))}') from None
    # Warm up: the first lookup loads the compiled kernel (~0.3 s). Inside the first
    # wheel-speed callback it made a 1 kHz stream overflow qos_depth. The node's own entry
    # (lookup_values) too, and in load mode the inverse's kernel (~7 ms from numba's cache,
    # ~2-3 s compiled after an install).
    pressure = policy.fallback_pressure_Pa(config.inflation_pressure, table.tire)
    table.lookup(1.0, 0.02, pressure)
    table.lookup_values(1.0, 0.02, pressure)
    if config.vertical_input == 'load':
        table.deflection_for_load(1000.0, 1.0, pressure)
    return table


def _source(config: Config) -> str:
    return (f'table_path {quote(config.table_path)}' if config.table_path
            else f"tire {quote(config.tire)} ({config.loss_law or 'its loss.law'})")


# report(condition or None, text): the slot's status for the node's 'table' health key.
Report = Callable[[Optional[str], str], None]


class TableSlot:
    """
    The serving table, swapped atomically by reloads.

    Parameters
    ----------
    config : parameters.Config
        The start-up configuration; its table is loaded here, on the calling thread.
    report : callable
        ``report(condition, text)`` with an ``output_policy.CONDITIONS`` name, or
        ``report(None, '')`` to clear; called from the reload threads.
    log : callable
        ``log(text)`` for informational lines.

    Raises
    ------
    TableLoadError
        If the start-up table cannot be loaded (any failure of ``load_table``).

    """

    def __init__(self, config: Config, report: Report, log: Callable[[str], None]) -> None:
        self._lock = threading.Lock()
        self._report = report
        self._log = log
        self._generation = 0
        self._pressure_setting_Pa = config.inflation_pressure
        self._table = load_table(config)
        self._fallback_Pa = policy.fallback_pressure_Pa(config.inflation_pressure,
                                                        self._table.tire)

    @property
    def table(self) -> TireTable:
        """The table in service."""
        return self._table

    @property
    def fallback_pressure_Pa(self) -> float:
        """The pressure used while no pressure message is fresh [Pa]."""
        return self._fallback_Pa

    def set_pressure_setting(self, setting_Pa: float) -> None:
        """Take a new ``inflation_pressure`` parameter (0: the serving tire's own)."""
        with self._lock:
            self._pressure_setting_Pa = setting_Pa
            self._fallback_Pa = policy.fallback_pressure_Pa(setting_Pa, self._table.tire)

    def reload(self, config: Config,
               loader: Callable[[Config], TireTable] = load_table) -> threading.Thread:
        """Start loading the table of ``config``; return the thread that does it."""
        with self._lock:
            self._generation += 1
            generation = self._generation
        self._report('table_loading', f'loading the table for {_source(config)}; outputs use '
                     'the previous table until then')
        thread = threading.Thread(target=self._load, args=(config, generation, loader),
                                  name='table-reload', daemon=True)
        thread.start()
        watchdog = threading.Timer(config.table_load_timeout, self._give_up,
                                   args=(config, generation))
        watchdog.daemon = True
        watchdog.start()
        return thread

    def _give_up(self, config: Config, generation: int) -> None:
        """Give the load of ``generation`` up (too long): the previous table keeps serving."""
        with self._lock:
            if generation != self._generation:
                return          # it finished, or a later request decides
            self._generation += 1      # its result, if it ever comes, is not used
            serving = self._table
        self._report('table_reload_failed', f'loading the table for {_source(config)} took '
                     f'longer than table_load_timeout {config.table_load_timeout:g} s; still '
                     f'using the previous table ({serving.tire.name}, {serving.loss_law})')

    def _load(self, config: Config, generation: int,
              loader: Callable[[Config], TireTable]) -> None:
        try:
            table = loader(config)
        except Exception as exc:  # whatever a load raises, the old table serves
            if not isinstance(exc, TableLoadError):
                exc = TableLoadError(f'cannot load the lookup table for {_source(config)}: '
                                     f'{type(exc).__name__}: {shorten(str(exc))}')
            with self._lock:
                if generation != self._generation:
                    return      # a later request decides what serves
                serving = self._table
            self._report('table_reload_failed', f'{exc}; still using the previous table '
                         f'({serving.tire.name}, {serving.loss_law}): fix tire, loss_law or '
                         'table_path')
            return
        with self._lock:
            if generation != self._generation:
                self._log(f'table for {_source(config)} loaded after a later request or after '
                          'table_load_timeout: not used')
                return
            self._generation += 1      # done: the watchdog finds nothing to give up
            self._table = table
            self._fallback_Pa = policy.fallback_pressure_Pa(self._pressure_setting_Pa,
                                                            table.tire)
        self._report(None, '')
        self._log(f'table reloaded: {table.tire.name}, {table.loss_law}')
