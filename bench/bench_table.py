"""
Benchmark the lookup table against scipy's RegularGridInterpolator on the same arrays.

Prints: default table build time; one-point lookup latency; batch lookups per second (10^6
points), each next to RegularGridInterpolator (linear, all fields at once) built once on the
same node arrays and called in the same run, and the ratio. Goals (issue 4): build < 2 s,
one point < 10 µs, batch > 5e6 points/s. Then the inverse (``deflection_for_load``, the
compiled Newton) next to the 48-step numpy bisection it replaced, in the same run, on loads
the table reaches at random (Ω, p0); goals (issue 13): one point < 15 µs, batch > 1e6
points/s. Last, the same figures for the structural law's table (not the default; a lookup
there combines two of its four side parts).

    .venv/bin/python bench/bench_table.py [--tire NAME] [--points N]
"""

import argparse
import time
import timeit

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from tire_shell_ros.table import build_table, GridSpec, inverse_kernel, kernels
from tire_shell_ros.tire_file import load_tire


def best_of(fn, repeat, number):
    return min(timeit.repeat(fn, repeat=repeat, number=number)) / number


def main():
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--tire', default='bias_ply_7.50x14')
    parser.add_argument('--points', type=int, default=1_000_000)
    args = parser.parse_args()
    tire = load_tire(args.tire)

    builds = []
    for _ in range(3):
        start = time.perf_counter()
        table = build_table(tire, 'viscous', GridSpec())
        builds.append(time.perf_counter() - start)
    build_s = min(builds)
    part = table.rolling
    print(f'table: {table.describe()}')
    print(f'compiled loop (numba): {kernels.available()}')
    print(f'nodes: {table.header["node_count"]}, values {part.values.nbytes / 1e6:.1f} MB')

    # The baseline: RegularGridInterpolator over the same node array, axes (Ω, p0, row),
    # all fields in one call, built once (its constructor is not timed per call).
    rows = np.arange(part.rows, dtype=float)
    start = time.perf_counter()
    rgi = RegularGridInterpolator((part.omega_nodes, part.pressure_nodes, rows), part.values,
                                  method='linear', bounds_error=False, fill_value=None)
    rgi_build_s = time.perf_counter() - start
    print(f'build: table {build_s:.3f} s (goal < 2 s; best of 3: '
          f'{", ".join(f"{b:.3f}" for b in builds)}); RegularGridInterpolator constructor on '
          f'the finished arrays {rgi_build_s * 1e3:.2f} ms')

    rng = np.random.default_rng(0)
    n = args.points
    omega = rng.uniform(*table.omega_range, n)
    H = rng.uniform(*table.deflection_range, n)
    p = rng.uniform(*table.pressure_range, n)
    contact0 = part.offsets[2]
    row = rng.uniform(contact0, part.rows - 1, n)
    xi = np.stack([omega, p, row], axis=-1)

    o1, h1, p1 = 82.0, 0.0236, 165474.18
    one = best_of(lambda: table.lookup(o1, h1, p1), repeat=5, number=20000)
    xi1 = xi[:1]
    one_rgi = best_of(lambda: rgi(xi1), repeat=5, number=2000)
    print(f'one point: table {one * 1e6:.2f} µs (goal < 10 µs), RegularGridInterpolator '
          f'{one_rgi * 1e6:.2f} µs, ratio {one_rgi / one:.1f}x')

    batch = best_of(lambda: table.lookup(omega, H, p), repeat=3, number=1)
    batch_rgi = best_of(lambda: rgi(xi), repeat=3, number=1)
    print(f'batch of {n}: table {n / batch / 1e6:.2f} M points/s ({batch:.3f} s, goal > 5 M/s),'
          f' RegularGridInterpolator {n / batch_rgi / 1e6:.2f} M points/s ({batch_rgi:.3f} s),'
          f' ratio {batch_rgi / batch:.1f}x')
    # The same batch on the serial loop alone (what a busy machine with one free core gets).
    parallel_min = kernels.PARALLEL_MIN_POINTS
    kernels.PARALLEL_MIN_POINTS = n + 1
    try:
        serial = best_of(lambda: table.lookup(omega, H, p), repeat=3, number=1)
    finally:
        kernels.PARALLEL_MIN_POINTS = parallel_min
    print(f'  of which: serial loop only {n / serial / 1e6:.2f} M points/s; thread pool of '
          f'{kernels.threads()} gives {serial / batch:.2f}x')
    inverse = bench_inverse(table, omega, p, rng)
    print(f'inverse (deflection for load), one point: {inverse["one"] * 1e6:.2f} µs (goal < '
          f'15 µs), bisection {inverse["one_old"] * 1e6:.0f} µs, ratio '
          f'{inverse["one_old"] / inverse["one"]:.0f}x')
    print(f'inverse, batch of {n}: {inverse["batch"] / 1e6:.2f} M points/s (goal > 1 M/s), '
          f'bisection {inverse["batch_old"] / 1e6:.3f} M points/s (on {inverse["old_points"]} '
          f'of them), ratio {inverse["batch"] / inverse["batch_old"]:.0f}x')
    print(f'  of which: serial loop only {inverse["serial"] / 1e6:.2f} M points/s; thread pool '
          f'gives {inverse["batch"] / inverse["serial"]:.2f}x')

    # Not the default table: the structural law's (two of four side parts per point).
    start = time.perf_counter()
    structural = build_table(tire, 'structural', GridSpec())
    s_build = time.perf_counter() - start
    s_one = best_of(lambda: structural.lookup(o1, h1, p1), repeat=5, number=5000)
    s_batch = best_of(lambda: structural.lookup(omega, H, p), repeat=3, number=1)
    print(f'structural table (not the default): build {s_build:.2f} s, one point '
          f'{s_one * 1e6:.1f} µs, batch {n / s_batch / 1e6:.2f} M points/s '
          f'({s_batch / batch:.1f}x the viscous batch time)')
    s_inverse = bench_inverse(structural, omega, p, rng)
    print(f'  its inverse: one point {s_inverse["one"] * 1e6:.2f} µs (bisection '
          f'{s_inverse["one_old"] * 1e6:.0f} µs, {s_inverse["one_old"] / s_inverse["one"]:.0f}x),'
          f' batch {s_inverse["batch"] / 1e6:.2f} M points/s (bisection '
          f'{s_inverse["batch_old"] / 1e6:.3f} M/s, '
          f'{s_inverse["batch"] / s_inverse["batch_old"]:.0f}x)')


def bench_inverse(table, omega, p, rng, old_points=20_000):
    """
    Time ``deflection_for_load`` and the bisection it replaced, same run, same loads.

    Loads are uniform over what the table reaches at each (Ω, p0): from the smallest load with
    contact to the load at the largest deflection. The bisection (~50x slower per point in a
    batch) gets the first ``old_points`` of the batch; both report points per second.
    """
    onset = np.minimum(table.onset_deflection(omega, p), table.deflection_range[1])
    smallest = table.lookup(omega, onset, p)['load_N']
    largest = table.lookup(omega, table.deflection_range[1], p)['load_N']
    load = smallest + (largest - smallest) * rng.uniform(1e-6, 1.0, omega.size)
    n, m = omega.size, min(old_points, omega.size)
    point = (2000.0, 82.0, 165474.18)
    out = {'old_points': m}
    out['one'] = best_of(lambda: table.deflection_for_load(*point), repeat=5, number=20000)
    out['one_old'] = best_of(lambda: table._deflection_for_load_bisection(*point), repeat=3,
                             number=20)
    out['batch'] = n / best_of(lambda: table.deflection_for_load(load, omega, p), repeat=3,
                               number=1)
    out['batch_old'] = m / best_of(
        lambda: table._deflection_for_load_bisection(load[:m], omega[:m], p[:m]), repeat=2,
        number=1)
    parallel_min = inverse_kernel.PARALLEL_MIN_POINTS
    inverse_kernel.PARALLEL_MIN_POINTS = n + 1
    try:
        out['serial'] = n / best_of(lambda: table.deflection_for_load(load, omega, p),
                                    repeat=3, number=1)
    finally:
        inverse_kernel.PARALLEL_MIN_POINTS = parallel_min
    return out


if __name__ == '__main__':
    main()
