"""
Where a fleet run's tasks run: in this process, on a local cluster, or on a Dask scheduler.

- ``workers=1`` (the default): in this process, one bag after the other; Dask is not even
  imported, so one bag costs what ``process`` always cost.
- ``workers=N``: a ``distributed.LocalCluster`` of N worker processes (one thread each) with its
  scheduler, all bound to 127.0.0.1, started for the run and stopped after it.
- ``scheduler=ADDRESS``: the workers of an existing cluster (``dask scheduler`` and
  ``dask worker ADDRESS``). Reaching it is given ``connect_timeout_s``, and as long again for a
  first worker; past that the run stops before any work (``EngineError``) naming the address.

One task per bag (``fleet.task``), submitted with its paths, collected as it completes. Dask
reschedules the tasks of a worker that dies (up to ``distributed.scheduler.allowed-failures``
deaths per task, 3 by default, then the bag is reported failed with Dask's ``KilledWorker``
reason); ``fleet.task`` makes the second attempt write each output once. Each attempt logs
``started`` and ``finished`` events on the scheduler (topic ``EVENT_TOPIC``), so a client can
see which worker holds which bag (``Client.get_events``).

On a worker, a task's lookups run on one numba thread: the cluster's parallelism is across
bags, one worker thread per core, and numba's pool beside it would ask for the same cores
twice. In this process the pool stays: one bag at a time has both cores for its lookups.
"""

import logging
import os
import uuid

from tire_shell_ros.fleet import task as fleet_task
from tire_shell_ros.quoting import quote, shorten

EVENT_TOPIC = 'tire-shell-process'
CONNECT_TIMEOUT_S = 10.0


class EngineError(Exception):
    """The scheduler cannot be reached, has no worker, or the local cluster cannot start."""


class InProcess:
    """Run the tasks here, one after the other (``note`` gets each step's line of text)."""

    kind = 'in-process'
    address = None
    workers = 1

    def __init__(self, note=None):
        self._note = note

    def run(self, tasks):
        """Yield each task's summary as it completes (here: in order)."""
        for task in tasks:
            yield fleet_task.run(task, progress=self._note)

    def close(self):
        """Nothing to stop."""

    def __enter__(self):
        """Return the engine."""
        return self

    def __exit__(self, *_exc):
        """Close the engine."""
        self.close()


class DaskEngine:
    """
    Run the tasks on Dask workers through a ``distributed.Client``.

    Parameters
    ----------
    client : distributed.Client
    kind : str
        ``local cluster`` or ``scheduler``, for the summary.
    cluster : distributed.LocalCluster, optional
        Closed with the engine (a cluster this run started).

    """

    def __init__(self, client, kind, cluster=None):
        self.client = client
        self.kind = kind
        self.cluster = cluster
        self.address = client.scheduler.address
        self.workers = len(client.nthreads())

    def run(self, tasks):
        """Yield each task's summary as it completes; a task Dask gave up on is ``failed``."""
        from distributed import as_completed

        token = uuid.uuid4().hex[:8]
        pending = {}
        for task in tasks:
            future = self.client.submit(run_on_worker, task, pure=False,
                                        key=f'tire-shell-process-{task.name}-{token}')
            pending[future] = task
        try:
            for future in as_completed(list(pending), loop=self.client.loop):
                task = pending.pop(future)
                try:
                    summary = future.result()
                except Exception as exc:    # KilledWorker, or a bug in the task: its bag fails
                    summary = fleet_task.failed(task, shorten(f'{type(exc).__name__}: {exc}'))
                future.release()            # a worker lost later must not recompute it
                yield summary
        finally:
            for future in pending:
                future.cancel()

    def close(self):
        """Disconnect; stop the local cluster if this run started it."""
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()

    def __enter__(self):
        """Return the engine."""
        return self

    def __exit__(self, *_exc):
        """Close the engine."""
        self.close()


def run_on_worker(task):
    """Run one task on the Dask worker this is called in (module docstring); its summary."""
    from distributed import get_worker

    worker = get_worker()

    def log(event, **fields):
        worker.log_event(EVENT_TOPIC, {'event': event, 'name': task.name,
                                       'worker': worker.address, 'pid': os.getpid(), **fields})

    log('started')
    _one_lookup_thread()
    summary = fleet_task.run(task)
    summary['worker'] = worker.address
    log('finished', status=summary['status'])
    return summary


def _one_lookup_thread():
    """Run this thread's numba kernels on one thread (numba's setting is per thread)."""
    from tire_shell_ros.table import kernels

    if kernels.numba is not None:
        kernels.numba.set_num_threads(1)


def open_engine(workers=1, scheduler=None, *, connect_timeout_s=CONNECT_TIMEOUT_S, note=None):
    """
    Return the engine for ``--workers`` / ``--scheduler`` (module docstring); close it after.

    Raises
    ------
    EngineError
        If the scheduler cannot be reached or has no worker within ``connect_timeout_s``, or
        the local cluster does not start.

    """
    if scheduler:
        return _connect(scheduler, connect_timeout_s)
    if workers <= 1:
        return InProcess(note)
    return local_cluster(workers)


def _connect(address, timeout_s):
    from distributed import Client

    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise EngineError(f'cannot reach the Dask scheduler at {quote(address)} within '
                          f'{timeout_s:g} s: {shorten(str(exc))}') from None
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except (OSError, TimeoutError) as exc:
        client.close()
        raise EngineError(f'the Dask scheduler at {quote(address)} has no worker after '
                          f'{timeout_s:g} s (start one: dask worker {address}): '
                          f'{shorten(str(exc))}') from None
    return DaskEngine(client, 'scheduler')


def local_cluster(workers):
    """
    Start a local cluster of ``workers`` processes (one thread each) on 127.0.0.1.

    Raises
    ------
    EngineError
        If it does not start.

    """
    from distributed import Client, LocalCluster

    try:
        # No dashboard; the scheduler's HTTP server (health and metrics routes, always on)
        # on a free port of 127.0.0.1, not on 8787 where another cluster may be.
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host='127.0.0.1', scheduler_port=0, dashboard_address=None,
                               scheduler_kwargs={'dashboard': False,
                                                 'dashboard_address': '127.0.0.1:0'},
                               silence_logs=logging.ERROR)
    except Exception as exc:    # whatever stopped it, the run cannot start
        raise EngineError(f'cannot start a local Dask cluster of {workers} workers: '
                          f'{shorten(str(exc))}') from None
    try:
        client = Client(cluster, set_as_default=False)
    except BaseException:
        cluster.close()
        raise
    return DaskEngine(client, 'local cluster', cluster)
