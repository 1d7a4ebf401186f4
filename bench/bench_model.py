"""
Model core speed: vectorized solutions per second against scalar baselines.

Full solutions for 10^5 random points, against two scalar baselines measured in the same run
(this machine is shared: read the ratios).

- scalar reference: the tests' plain brentq implementation (edges, load, drag only), per point;
- scalar path: ``solve`` called with one point at a time.

Goal (issue 3): >= 100x the scalar path and >= 2e5 points/s on one core.

    python bench/bench_model.py [--points 100000] [--scalar-points 300]
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'test'))

from scalar_reference import load_and_drag
from tire_shell_ros.model import solve
from tire_shell_ros.tire_file import load_tire


def random_points(tire, n, seed=1):
    """Operating points over the table's range: 0-200 km/h, θ0 up to 0.5, 100-350 kPa."""
    rng = np.random.default_rng(seed)
    omega = rng.uniform(0.0, 200 / 3.6 / tire.outer_radius_m, n)
    deflection = rng.uniform(0.0, tire.outer_radius_m * (1 - np.cos(0.5)), n)
    pressure = rng.uniform(1.0e5, 3.5e5, n)
    return omega, deflection, pressure


def best_rate(fn, count, repeats):
    """Points per second of the best of ``repeats`` runs."""
    best = float('inf')
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return count / best


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--points', type=int, default=100_000)
    parser.add_argument('--scalar-points', type=int, default=300)
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    tire = load_tire('bias_ply_7.50x14')
    omega, deflection, pressure = random_points(tire, args.points)
    k = args.scalar_points
    print(f'model core, {args.points} random points, bias_ply_7.50x14', flush=True)
    rows = []
    for loss in ('viscous', 'structural'):
        vector = best_rate(lambda: solve(tire, omega, deflection, pressure, loss=loss),
                           args.points, args.repeats)
        path = best_rate(lambda: [solve(tire, omega[i], deflection[i], pressure[i], loss=loss)
                                  for i in range(k)], k, 1)
        reference = best_rate(lambda: [load_and_drag(tire, omega[i], deflection[i], pressure[i],
                                                     loss) for i in range(k)], k, 1)
        rows.append((loss, vector, path, reference))
    print(f'{"loss law":<11}{"vectorized pts/s":>18}{"scalar path pts/s":>19}'
          f'{"ratio":>8}{"brentq ref pts/s":>18}{"ratio":>8}')
    for loss, vector, path, reference in rows:
        print(f'{loss:<11}{vector:>18.3g}{path:>19.3g}{vector / path:>7.0f}x'
              f'{reference:>18.3g}{vector / reference:>7.0f}x')
    print('goal: >= 100x the scalar path and >= 2e5 points/s')


if __name__ == '__main__':
    main()
