"""
Many bags on Dask (``tire-shell process BAG... --workers N``): speed-up and overhead per bag.

Eight copies of the sample drive (``bags/sample_drive``: 4 wheels, 60 s at 200 Hz, 96 000
input messages; ``--seconds``/``--rate`` make a longer one with ``bag.sample_drive``) are
processed through ``fleet.engine`` on a local cluster of 1 worker and of 2 workers (one thread
each, on 127.0.0.1), each started and warmed (table loaded, compiled loops loaded) before it is
timed; the in-process engine (the default, ``--workers 1``) runs the same bags as a third
figure. Speed-up: the 1-worker time over the 2-worker time, same run. Goal (issue 16): >= 1.8x
on 2 cores.

Overhead per bag: ``--tiny`` bags of 1 s at 10 Hz (4 wheels; almost no work each) through the
warmed 1-worker cluster against the same tasks run in this process (``fleet.task.run``, table
in memory): (cluster - in-process) / bags. Goal: < 0.3 s. The scheduler's own share is bounded
too: no-op tasks through the 1- and 2-worker clusters, per task.

Beside it, the machine's own ceiling, same run: a CPU-bound loop (no I/O, no memory traffic) in
two processes against the same loop twice in one, through a pool started first. On a shared VM
two busy processes rarely get two whole cores; the fleet's speed-up is best read against it.

Last, an estimate for M workers (one per core, on any number of machines), from the measured
per-bag time T on one worker and overhead o: a run of B bags takes about ceil(B / M) x (T + o)
while the scheduler keeps up, and B x its per-task cost s once it does not (M > (T + o) / s);
reading and writing on a shared file system is not modelled.

    .venv/bin/python bench/bench_fleet.py [--copies 8] [--tiny 40] [--seconds S --rate HZ]
"""

import argparse
import math
import multiprocessing
import os
import pathlib
import shutil
import tempfile
import time


def make_bags(work, args):
    """Return the folder holding ``args.copies`` copies of the drive, and the tiny bags'."""
    from tire_shell_ros import paths
    from tire_shell_ros.bag.sample_drive import write_sample_drive

    drives = work / 'drives'
    drives.mkdir()
    if args.seconds:
        write_sample_drive(drives / 'drive_00', duration_s=args.seconds, rate_hz=args.rate)
    else:
        shutil.copytree(paths.share_dir() / 'bags' / 'sample_drive', drives / 'drive_00')
    for k in range(1, args.copies):
        shutil.copytree(drives / 'drive_00', drives / f'drive_{k:02d}')
    tiny = work / 'tiny'
    tiny.mkdir()
    write_sample_drive(tiny / 'tiny_00', duration_s=1.0, rate_hz=10.0)
    for k in range(1, args.tiny):
        shutil.copytree(tiny / 'tiny_00', tiny / f'tiny_{k:02d}')
    return drives, tiny


def tasks_for(folder, out):
    """One ``BagTask`` per bag of ``folder``, writing into ``out`` (made fresh)."""
    from tire_shell_ros.fleet.inputs import expand
    from tire_shell_ros.fleet.task import BagTask

    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    inputs, _several = expand([str(folder)])
    return [BagTask(name=i.name, source=i.path, output=str(out / i.name)) for i in inputs]


def timed(engine, tasks):
    """Run ``tasks`` on ``engine``; return (wall seconds, summaries), every bag checked ok."""
    start = time.perf_counter()
    summaries = list(engine.run(tasks))
    wall = time.perf_counter() - start
    bad = [s for s in summaries if s['status'] != 'ok']
    if bad or len(summaries) != len(tasks):
        raise RuntimeError(f'bags failed: {bad}')
    return wall, summaries


def warm(engine, tiny, drives, out):
    """Load the table and the compiled loops on every worker (tiny bags, then two drives)."""
    timed(engine, tasks_for(tiny, out)[:engine.workers * 4])
    # A drive's batches are large enough for the parallel lookup loop, which tiny bags never
    # reach: its compiled code is loaded here, not in the first timed run.
    timed(engine, tasks_for(drives, out)[:engine.workers * 2])


def noop(_k):
    return None


def scheduler_cost(client, count):
    """Seconds per no-op task through the scheduler (submitted at once, gathered)."""
    client.gather(client.map(noop, range(10), pure=False))
    start = time.perf_counter()
    client.gather(client.map(noop, range(count), pure=False))
    return (time.perf_counter() - start) / count


def spin(count):
    """Busy the CPU for ``count`` iterations: no allocation, no I/O (the machine's ceiling)."""
    total = 0
    for i in range(count):
        total += i * i
    return total


def machine_ceiling(pool, count):
    """Return (two loops one after the other in one process) / (the two in two processes)."""
    start = time.perf_counter()
    pool.apply(spin, (2 * count,))
    one = time.perf_counter() - start
    start = time.perf_counter()
    pool.map(spin, [count, count], chunksize=1)
    return one / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--copies', type=int, default=8, help='copies of the drive')
    parser.add_argument('--tiny', type=int, default=40, help='tiny bags for the overhead')
    parser.add_argument('--seconds', type=float, default=0.0,
                        help='write a drive this long instead of copying the sample drive')
    parser.add_argument('--rate', type=float, default=1000.0, help='its rate [Hz]')
    parser.add_argument('--repeat', type=int, default=3, help='timed runs per engine (best)')
    args = parser.parse_args()

    from tire_shell_ros.fleet.engine import InProcess, local_cluster
    from tire_shell_ros.fleet.task import lookup_table, LookupSpec

    load_start = os.getloadavg()[0]
    lookup_table(LookupSpec())              # build or load the cached table once, here
    work = pathlib.Path(tempfile.mkdtemp(prefix='bench_fleet_'))
    engines = {'in-process': InProcess()}
    results, runs = {}, {}
    pool = multiprocessing.get_context('spawn').Pool(2)
    pool.map(spin, [1, 1], chunksize=1)         # both started before anything is timed
    ceilings = []
    try:
        drives, tiny = make_bags(work, args)
        for workers in (1, 2):
            start = time.perf_counter()
            engines[f'{workers} worker'] = local_cluster(workers)
            results[f'{workers} worker start-up'] = time.perf_counter() - start
        for engine in engines.values():
            warm(engine, tiny, drives, work / 'warm')
        # The engines take turns, so that load from elsewhere falls on all of them alike.
        for _attempt in range(args.repeat):
            for key, engine in engines.items():
                runs.setdefault(key, []).append(timed(engine, tasks_for(drives, work / 'out')))
            ceilings.append(machine_ceiling(pool, 10_000_000))
            for key in ('in-process', '1 worker'):
                wall, _summaries = timed(engines[key], tasks_for(tiny, work / 'out'))
                results[f'tiny {key}'] = min(results.get(f'tiny {key}', wall), wall)
        for key in ('1 worker', '2 worker'):
            results[f'{key} no-op'] = scheduler_cost(engines[key].client, 400)
    finally:
        pool.terminate()
        for engine in reversed(engines.values()):    # last started, first stopped
            engine.close()
        shutil.rmtree(work, ignore_errors=True)
    for key, made in runs.items():
        results[key] = min(wall for wall, _summaries in made)
    pairs = [one[0] / two[0] for one, two in zip(runs['1 worker'], runs['2 worker'])]
    per_bag_worker = min(s['seconds'] for _wall, made in runs['1 worker'] for s in made)
    summary = runs['1 worker'][0][1][0]
    messages = summary['messages_in'] + summary['messages_out']

    n = args.copies
    print(f'{n} bags of {summary["messages_in"]} input messages ({messages} read + written '
          f'each), 2 cores; best of {args.repeat} runs, clusters started and warmed first')
    print(f'{"":<40}{"wall s":>10}{"s / bag":>10}{"bags / s":>10}')
    for label, key in (('in-process (the default, --workers 1)', 'in-process'),
                       ('local cluster, 1 worker (baseline)', '1 worker'),
                       ('local cluster, 2 workers', '2 worker')):
        print(f'{label:<40}{results[key]:>10.2f}{results[key] / n:>10.3f}'
              f'{n / results[key]:>10.2f}')
    speedup = results['1 worker'] / results['2 worker']
    print(f'speed-up, 2 workers over 1: {speedup:.2f}x (goal >= 1.8x; run by run '
          f'{", ".join(f"{p:.2f}" for p in pairs)}); over in-process '
          f'{results["in-process"] / results["2 worker"]:.2f}x')
    ceiling = max(ceilings)
    print(f"the machine's ceiling, same run: a CPU-bound loop in 2 processes against 1: "
          f'{ceiling:.2f}x (best of {len(ceilings)}: '
          f'{", ".join(f"{c:.2f}" for c in ceilings)}); 2 workers reach '
          f'{speedup / ceiling * 100:.0f} % of it')
    print(f'cluster start-up (not in the times above): 1 worker '
          f'{results["1 worker start-up"]:.2f} s, 2 workers {results["2 worker start-up"]:.2f} s')
    tiny_n = args.tiny
    tiny_cluster, tiny_here = results['tiny 1 worker'], results['tiny in-process']
    overhead = (tiny_cluster - tiny_here) / tiny_n
    print(f'overhead per bag, {tiny_n} tiny bags (80 input messages each): 1-worker cluster '
          f'{tiny_cluster / tiny_n * 1e3:.1f} ms a bag, the same tasks in this process '
          f'(baseline) {tiny_here / tiny_n * 1e3:.1f} ms: {overhead * 1e3:.1f} ms a bag '
          f'(goal < 300 ms)')
    # A no-op task's round trip through scheduler and worker; with 2 workers sharing the
    # tasks, what remains bounds the scheduler's serial share from above.
    sched = results['2 worker no-op']
    print(f'no-op tasks, 400 at once: {results["1 worker no-op"] * 1e3:.2f} ms a task on 1 '
          f"worker, {sched * 1e3:.2f} ms on 2 (the scheduler's share is at most this)")
    bag_s = results['1 worker'] / n          # one worker, per bag, overhead included
    print(f'estimate (not measured): one worker {bag_s:.3f} s a bag (T + o; a task alone '
          f'{per_bag_worker:.3f} s); B bags on M workers ~ ceil(B/M) x {bag_s:.3f} s while '
          f'M < {bag_s / sched:.0f} (the scheduler keeps up)')
    print(f'{"workers M":>10}{"500 bags s":>12}{"bags / s":>10}')
    for m in (1, 2, 8, 32, 128, 512):
        # Past M ~ T / s the scheduler, one task at a time, sets the pace.
        wall = max(math.ceil(500 / m) * bag_s, 500 * sched)
        bound = '  (scheduler-bound)' if 500 * sched >= math.ceil(500 / m) * bag_s else ''
        print(f'{m:>10}{wall:>12.1f}{500 / wall:>10.1f}{bound}')
    print(f'load average (1 min) at the start {load_start:.2f}, at the end '
          f'{os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
