"""
Benchmark the table build of each shipped loss law, next to the viscous law's in the same run.

Prints the default table's build time (best of --repeat) for viscous, structural and combined
(issue 15's goal: the combined law's table in under 2 s), each as a ratio to the viscous
build made in the same run, alternating laws so that outside load falls on all alike; then
one solve of 10^4 points under each law, the same way.

    .venv/bin/python bench/bench_loss_laws.py [--tire NAME] [--repeat N]
"""

import argparse
import time

import numpy as np

from tire_shell_ros.model import COMBINED, solve, STRUCTURAL, VISCOUS
from tire_shell_ros.table import build_table, GridSpec
from tire_shell_ros.tire_file import load_tire

LAWS = (VISCOUS, STRUCTURAL, COMBINED)


def main():
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--tire', default='bias_ply_7.50x14')
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    tire = load_tire(args.tire)
    build_table(tire, VISCOUS, GridSpec(n_omega=5, n_pressure=2, n_contact=8))   # warm up
    builds = {law: [] for law in LAWS}
    for _ in range(args.repeat):
        for law in LAWS:
            start = time.perf_counter()
            table = build_table(tire, law, GridSpec())
            builds[law].append(time.perf_counter() - start)
            del table
    base = min(builds[VISCOUS])
    print(f'table build, default grid, {tire.name} (best of {args.repeat}, laws alternating):')
    for law in LAWS:
        best = min(builds[law])
        goal = ' (goal < 2 s)' if law == COMBINED else ''
        print(f'  {law:10s} {best:.3f} s{goal}  = {best / base:.2f}x viscous; runs '
              f'{", ".join(f"{b:.3f}" for b in builds[law])}')
    rng = np.random.default_rng(0)
    n = 10_000
    omega = rng.uniform(0.0, 160.0, n)
    H = rng.uniform(0.0, 0.04, n)
    solves = {law: [] for law in LAWS}
    for _ in range(args.repeat):
        for law in LAWS:
            start = time.perf_counter()
            solve(tire, omega, H, loss=law)
            solves[law].append(time.perf_counter() - start)
    base = min(solves[VISCOUS])
    print(f'solve of {n} points (best of {args.repeat}):')
    for law in LAWS:
        best = min(solves[law])
        print(f'  {law:10s} {best * 1e3:.1f} ms = {best / base:.2f}x viscous')


if __name__ == '__main__':
    main()
