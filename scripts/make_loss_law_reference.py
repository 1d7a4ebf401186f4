"""
Store the model's outputs under the viscous and structural laws, for the bit-identical test.

Issue 15 turns the two loss laws, branches inside the model until then, into two plug-ins
(``model.loss_laws``). This script was run once on the commit before that change (after the
Eq. 46 datum commit) and wrote ``test/data/loss_law_reference.npz`` (no pickle); the test
``test/test_loss_law_reference.py`` recomputes every array and compares exactly
(``np.array_equal`` with NaN equal to NaN). Rerunning it on a later commit overwrites the
reference only with ``--force``: the point is to keep what the code computed before.

    python scripts/make_loss_law_reference.py [-o test/data/loss_law_reference.npz] [--force]

What is stored, for both shipped tires and both laws: every ``Solution`` field (flags too) of
``solve`` on a spread of operating points (rest, slow, fast, past the critical speed, invalid
inputs; below, at and above the onset; three pressures), with and without ``include_shear``
and ``below_flat``, and on the structural law's two branches the table solves; the onsets
(``contact_onset_deflection``, the virtual onset, the kink); ``deflection_for_load``; the
profiles (contact pressure, radial deflection); ``loss_from_drag``; and every array of a small
table build with its part layouts.
"""

import argparse
import json
import pathlib
import sys

import numpy as np

DEFAULT_OUT = pathlib.Path(__file__).resolve().parent.parent / 'test' / 'data' / \
    'loss_law_reference.npz'
TIRES = ('bias_ply_7.50x14', 'belted_7.50x14')
LAWS = ('viscous', 'structural')
BRANCHES = ('structural_inner', 'structural_outer')
# Speeds [m/s] from rest to past both tires' critical speeds, deflections [m] from below the
# flat shell to far past any tire deflection, and three inflation pressures [Pa].
SPEEDS_MPS = (0.0, 1e-5, 0.5, 3.0, 9.0, 17.0, 26.0, 34.0, 41.0, 48.0, 56.0, 70.0, 95.0)
DEFLECTIONS_M = (-0.004, 0.0, 1e-6, 2e-4, 0.001, 0.003, 0.008, 0.015, 0.024, 0.035, 0.06,
                 0.09)
PRESSURES_PA = (100e3, 165474.18, 320e3)
INVALID = ((np.nan, 0.01, 2e5), (30.0, np.inf, 2e5), (-30.0, 0.01, 2e5), (30.0, 0.01, -1.0),
           (30.0, 2.0, 2e5), (1e4, 0.01, 2e5))


def points(tire):
    """Return (Ω [rad/s], H [m], p0 [Pa]) of the spread plus the invalid ones, 1-D."""
    o, h, p = np.meshgrid(np.array(SPEEDS_MPS) / tire.outer_radius_m, DEFLECTIONS_M,
                          PRESSURES_PA, indexing='ij')
    bad = np.array(INVALID)
    return (np.concatenate([o.ravel(), bad[:, 0] / tire.outer_radius_m]),
            np.concatenate([h.ravel(), bad[:, 1]]), np.concatenate([p.ravel(), bad[:, 2]]))


def compute():
    """Return {name: array} of everything the test compares."""
    from tire_shell_ros.model import (
        contact_onset_deflection,
        deflection_for_load,
        profiles,
        solve,
    )
    from tire_shell_ros.model.calibrate import loss_from_drag
    from tire_shell_ros.model.groups import dimensionless_groups
    from tire_shell_ros.model.solve import (
        structural_kink_cos_theta0,
        virtual_onset_cos_theta0,
    )
    from tire_shell_ros.table import build_table, GridSpec
    from tire_shell_ros.table.table_file import table_arrays
    from tire_shell_ros.tire_file import load_tire

    out = {}
    spec = GridSpec(n_omega=9, n_pressure=3, n_contact=12)
    for tire_name in TIRES:
        tire = load_tire(tire_name)
        omega, H, p = points(tire)
        out[f'{tire_name}.points'] = np.stack([omega, H, p])
        for law in LAWS + BRANCHES:
            options = [(False, False), (True, True)] if law in LAWS else [(False, True)]
            for shear, below in options:
                sol = solve(tire, omega, H, p, loss=law, include_shear=shear, below_flat=below)
                for field, values in sol.as_dict().items():
                    out[f'{tire_name}.{law}.solve.shear{int(shear)}.below{int(below)}.{field}'] = \
                        np.asarray(values)
        grid_o = np.array(SPEEDS_MPS) / tire.outer_radius_m
        go, gp = np.meshgrid(grid_o, PRESSURES_PA, indexing='ij')
        groups = dimensionless_groups(tire, go, gp)
        out[f'{tire_name}.virtual_onset_cos_theta0'] = virtual_onset_cos_theta0(
            tire, groups['WA'], groups['PA'], groups['CWA'])
        out[f'{tire_name}.structural_kink_cos_theta0'] = structural_kink_cos_theta0(
            groups['WA'], tire.KA, groups['PA'])
        loads = np.array([500.0, 2500.0, 4000.0, 6000.0])
        lo, lp = np.meshgrid(grid_o, loads, indexing='ij')
        for law in LAWS:
            out[f'{tire_name}.{law}.onset_deflection'] = np.asarray(
                contact_onset_deflection(tire, go, gp, law))
            out[f'{tire_name}.{law}.deflection_for_load'] = deflection_for_load(
                tire, lp, lo, tire.inflation_pressure_Pa, loss=law)
            theta = np.linspace(-0.6, 0.6, 241)
            for k, (o_k, h_k) in enumerate(((0.0, 0.02), (40.0, 0.025), (120.0, 0.03))):
                pressure, x_m = profiles.contact_pressure(tire, o_k, h_k, 2e5, theta, loss=law)
                out[f'{tire_name}.{law}.contact_pressure.{k}'] = pressure
                out[f'{tire_name}.{law}.contact_x.{k}'] = x_m
                out[f'{tire_name}.{law}.radial_deflection.{k}'] = profiles.radial_deflection(
                    tire, o_k, h_k, 2e5, np.linspace(-3.0, 3.0, 301), loss=law)
            out[f'{tire_name}.{law}.loss_from_drag'] = np.array(
                [loss_from_drag(tire, drag, 60.0, 0.02, 2e5, law) for drag in (20.0, 80.0)])
            table = build_table(tire, law, spec)
            for name, array in table_arrays(table).items():
                out[f'{tire_name}.{law}.table.{name}'] = array
            kept = {k: table.header[k] for k in ('parts', 'part_layouts', 'side_parts',
                                                 'rest_limit_omega_rad_s', 'node_count')}
            out[f'{tire_name}.{law}.table.header'] = np.frombuffer(
                json.dumps(kept, sort_keys=True).encode(), dtype=np.uint8)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('-o', '--output', type=pathlib.Path, default=DEFAULT_OUT)
    parser.add_argument('--force', action='store_true', help='replace an existing file')
    args = parser.parse_args(argv)
    if args.output.exists() and not args.force:
        print(f'{args.output} exists (the reference from before the change): not replacing it '
              'without --force', file=sys.stderr)
        return 2
    arrays = compute()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.output, **arrays)
    print(f'{args.output}: {len(arrays)} arrays')
    return 0


if __name__ == '__main__':
    sys.exit(main())
