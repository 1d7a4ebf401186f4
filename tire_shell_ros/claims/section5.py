"""
Section V's claims about the free shell and the patch edges, computed.

Part of ``tire_shell_ros.claims``. Each ``claim_*`` takes {constant set: (bias ply, belted)}
and returns a ``record.Claim``: Eq. 38's roots, the bending-moment mismatch left by Eq. 46,
the static edge shear against "no concentrated forces", and the dropped growing exponentials.
"""

import numpy as np

from tire_shell_ros.claims import record as rec, sweeps
from tire_shell_ros.figures import series
from tire_shell_ros.model import free_wave, solve, VISCOUS
from tire_shell_ros.model.contact_patch import plane_shape
from tire_shell_ros.model.groups import dimensionless_groups
from tire_shell_ros.model.units import MPH_mps, PSI_Pa

# Section V judges the bending moment mismatch "small"; more than this fraction of the patch's
# own bending moment at the edge is not.
SMALL_FRACTION = 0.1
PRESSURE_PSI = series.VISCOUS_PRESSURES_PSI[0]     # 24 psi; Eq. 38 holds no pressure anyway


def eq38_roots(tire, speeds_mph):
    """
    Roots of Eq. 38 as a cubic in y = d² at each speed: (roots, discriminant).

    -4y³ - 2(2+WA)y² + [1 + KA - WA - (2+WA)²/4]·y + (CWA/4)² = 0 with the viscous law's WA,
    CWA at 24 psi (Eq. 38 holds neither pressure nor deflection). The discriminant of
    a·y³ + b·y² + c·y + d is 18abcd - 4b³d + b²c² - 4ac³ - 27a²d²: > 0 means three distinct
    real roots, < 0 one real root and a complex pair.
    """
    omega = series.omega_rad_s(tire, speeds_mph)
    groups = dimensionless_groups(tire, omega, PRESSURE_PSI * PSI_Pa)
    WA, CWA, KA = groups['WA'], groups['CWA'], float(tire.KA)
    a = np.full(WA.shape, -4.0)
    b = -2.0 * (2.0 + WA)
    c = 1.0 + KA - WA - 0.25 * (2.0 + WA) ** 2
    d = (0.25 * CWA) ** 2
    discriminant = 18 * a * b * c * d - 4 * b**3 * d + b**2 * c**2 - 4 * a * c**3 \
        - 27 * a**2 * d**2
    roots = np.array([np.roots([a[i], b[i], c[i], d[i]]) for i in range(WA.size)])
    return roots, discriminant


def _eq38(bias, belted):
    # Rolling speeds: at rest CWA = 0 and y = 0 is a root (d = 0, no decay).
    speeds = sweeps.sweep(bias, VISCOUS, PRESSURE_PSI)[0][1:]
    texts, numbers, all_real = [], {}, True
    for label, tire in (('bias ply', bias), ('belted', belted)):
        roots, disc = eq38_roots(tire, speeds)
        real = np.abs(roots.imag) <= 1e-9 * np.abs(roots).max(axis=1, keepdims=True)
        positive = np.sum(real & (roots.real > 0.0), axis=1)
        negative = np.sum(real & (roots.real < 0.0), axis=1)
        three = bool(np.all(real.all(axis=1)))
        all_real &= three and bool(np.all(positive == 1)) and bool(np.all(negative == 2))
        texts.append(f'{label}: {"3 real (1 positive, 2 negative)" if three else "complex"} '
                     f'at every speed, discriminant ≥ {disc.min():.3g}')
        numbers[label] = {'min_discriminant': float(disc.min()), 'all_real': three,
                          'positive_roots': sorted(set(positive.tolist())),
                          'negative_roots': sorted(set(negative.tolist()))}
    numbers['speed_mph'] = [float(speeds[0]), float(speeds[-1])]
    text = f'{speeds[0]:g}-{speeds[-1]:g} mph: ' + '; '.join(texts)
    return rec.Finding(text=text, verdict=rec.INCONSISTENT if all_real else rec.REPRODUCED,
                       numbers=numbers)


# Eq. 38: 'one will be negative, one positive and one complex'.
EQ38 = rec.ClaimSpec(
    key='eq38_roots', source='section V, Eq. 38',
    claim='"it will yield three distinct values for d². Of these, one will be negative, '
          'one positive and one complex"',
    report='one negative, one positive, one complex root',
    find=_eq38,
    note='A cubic with real coefficients has its complex roots in conjugate pairs, so '
         '"one complex" cannot be; and the discriminant of Eq. 38 is positive at every '
         'rolling speed of the sweep: three real roots, the positive one that the text '
         'keeps and two negative ones (claims.section5.eq38_roots, numpy.roots).')


def edge_mismatch(tire, omega_rad_s, pressure_psi=PRESSURE_PSI, datum='inflated'):
    """
    Return what Eq. 46's constants leave unmatched at both edges (viscous law, θ0 = 0.375).

    Parameters
    ----------
    tire : Tire
        Shell constants.
    omega_rad_s : array_like
        Wheel speeds Ω [rad/s].
    pressure_psi : float
        Inflation pressure [psi].
    datum : {'inflated', 'printed'}
        The free shell's level: measured from the inflated shell as z̄ is (the model's,
        ``free_wave.inflated_particular_solution``), or Eq. 46 as printed (z_p of Eq. 30).

    Returns
    -------
    dict
        Per edge ('fwd', 'aft'): ``free_z2`` and ``patch_z2`` (z'' of the free shell and of
        the patch at the edge), ``moment_ratio`` (the jump of the bending moment, Eq. 47,
        over the patch's own moment there: Δz''/(z̄ + z̄'') since z is matched) and
        ``moment_jump_Nm`` (E·h³·b_w/(12·a)·Δz''), ``shear_N`` (Eq. 52); and ``load_N``.

    """
    H = series.deflection_m(tire)
    sol = solve(tire, omega_rad_s, H, pressure_psi * PSI_Pa, loss=VISCOUS)
    groups = dimensionless_groups(tire, np.asarray(omega_rad_s, dtype=float),
                                  pressure_psi * PSI_Pa)
    level = (free_wave.inflated_particular_solution if datum == 'inflated'
             else free_wave.particular_solution)
    z_p = level(groups['WA'], tire.KA, groups['PA'])
    cos0 = np.cos(series.THETA0)
    out = {'load_N': sol.load_N}
    for side, edge, d, b in (('fwd', sol.theta_fwd, sol.decay_d, sol.wavenumber_fwd),
                             ('aft', sol.theta_aft, sol.decay_d_aft, sol.wavenumber_aft)):
        S, K = free_wave.edge_constants(edge, cos0, d, b, z_p)        # Eq. 46
        free2 = K * (d * d - b * b) - 2.0 * d * b * S                  # z'' of Eq. 41b/44 at 0
        free3 = free_wave.free_third_derivative_at_edge(d, b, S, K)
        z0, _z1, z2, z3, _z4, _z5 = plane_shape(edge, cos0)            # Eqs. 24, 26
        out[side] = {
            'free_z2': free2, 'patch_z2': z2, 'moment_ratio': (free2 - z2) / (z0 + z2),
            'moment_jump_Nm': tire.shear_scale_N * tire.structural_radius_m * (free2 - z2),
            'shear_N': tire.shear_scale_N * (free3 - z3)}              # Eq. 52
    return out


def _moment(bias, belted):
    texts, numbers, small = [], {}, True
    for label, tire in (('bias ply', bias), ('belted', belted)):
        rest = edge_mismatch(tire, 0.0)['fwd']
        v, _sol, _rest = sweeps.sweep(tire, VISCOUS, PRESSURE_PSI)
        rolling = edge_mismatch(tire, series.omega_rad_s(tire, v))
        worst = max(float(np.nanmax(np.abs(rolling[s]['moment_ratio']))) for s in ('fwd', 'aft'))
        ratio = float(rest['moment_ratio'])
        small &= abs(ratio) <= SMALL_FRACTION and worst <= SMALL_FRACTION
        texts.append(f'{label}: at rest z\'\' {float(rest["free_z2"]):+.2f} free vs '
                     f'{float(rest["patch_z2"]):+.2f} on the plane: the moment jumps by '
                     f"{abs(ratio):.1f}× the patch's own at the edge, by up to {worst:.0f}× "
                     f'over 0-120 mph')
        numbers[label] = {'rest_moment_ratio': ratio, 'max_abs_moment_ratio': worst,
                          'rest_free_z2': float(rest['free_z2']),
                          'rest_patch_z2': float(rest['patch_z2']),
                          'rest_moment_jump_Nm': float(rest['moment_jump_Nm'])}
    return rec.Finding(text='; '.join(texts),
                       verdict=rec.REPRODUCED if small else rec.INCONSISTENT, numbers=numbers)


# After Eq. 46: 'The bending moment mismatch ... generally is small'.
MOMENT = rec.ClaimSpec(
    key='bending_moment_mismatch', source='section V, Eqs. 46-47',
    claim='"The bending moment mismatch has been investigated numerically and generally '
          'is small"',
    report='small',
    find=_moment,
    note="Eq. 46 matches deflection and slope only, so z'' jumps at each edge and with "
         "it the bending moment of Eq. 47, M ∝ z + z''. The free shell (Eq. 41b/44 on "
         'the inflated datum) bends the other way from the patch at rest: the jump is '
         'larger than the moment itself, far above '
         f'{rec.percent(SMALL_FRACTION, signed=False)} (claims.section5.edge_mismatch).')


def _shear(bias, belted):
    texts, numbers = [], {}
    for label, tire in (('bias ply', bias), ('belted', belted)):
        printed = edge_mismatch(tire, 0.0, datum='printed')
        consistent = solve(tire, 0.0, series.deflection_m(tire))
        load = float(consistent.load_N)
        q_printed, q_model = float(printed['fwd']['shear_N']), float(consistent.shear_fwd_N)
        texts.append(f'{label}: Eq. 46 as printed {rec.lbf(q_printed)} '
                     f'({rec.percent(abs(q_printed) / load, signed=False)} of the load), '
                     f'consistent datum {rec.lbf(q_model, 1)} '
                     f'({rec.percent(abs(q_model) / load, 1, signed=False)})')
        numbers[label] = {'printed_shear_N': q_printed, 'shear_N': q_model, 'load_N': load}
    return rec.Finding(text='; '.join(texts), verdict=rec.INCONSISTENT, numbers=numbers)


# End of section V: static tests show no concentrated forces at the patch edges.
SHEAR = rec.ClaimSpec(
    key='static_edge_shear', source='section V, Eqs. 46, 49-53',
    claim='"these concentrated forces clearly do not appear during static measurements"',
    report='no concentrated edge forces at rest',
    find=_shear,
    note='Eq. 46 as printed, D = z̄(θF) − (PA+WA)/(1+KA−WA), matches a particular '
         'solution measured from the undeformed shell (Eq. 30) to a patch deflection '
         'measured from the inflated shell (Eq. 24): the static shear at each edge '
         '(Eq. 52) is then a large part of the load. Measured from the inflated shell, '
         'D = z̄(θF) − WA(1 + PA/(1+KA))/(1+KA−WA) (docs/model.md), it is small, as the '
         'static tests say. Load, edges, drag and pressure do not depend on it.')


def _truncation(bias, belted):
    texts, numbers, holds = [], {}, True
    for label, tire in (('bias ply', bias), ('belted', belted)):
        v, sol, _rest = sweeps.sweep(tire, VISCOUS, PRESSURE_PSI)
        left = np.exp(-np.pi * sol.decay_d)        # a wave's size at the top of the wheel
        weak = left > tire.weak_decay_threshold
        first = float(v[np.flatnonzero(weak)[0]]) if weak.any() else None
        holds &= first is None
        critical = float(sol.critical_speed_mps[0]) / MPH_mps
        texts.append(f'{label}: exp(−πd) ≤ {tire.weak_decay_threshold:g} below '
                     + (f'{first:.1f} mph' if first is not None else '120 mph')
                     + f' (critical speed {critical:.1f} mph), '
                     f'{float(left[-1]):.2f} at {v[-1]:g} mph')
        numbers[label] = {'weak_from_mph': first, 'critical_mph': critical,
                          'left_at_120_mph': float(left[-1])}
    return rec.Finding(text='; '.join(texts), verdict=rec.REPRODUCED if holds else rec.PARTLY,
                       numbers=numbers)


# Eqs. 41b, 44: dropping the growing exponentials 'turns out to be reasonably justified'.
TRUNCATION = rec.ClaimSpec(
    key='growing_exponentials_dropped', source='section V, Eqs. 41b and 44',
    claim='"It is an approximation which turns out to be reasonably well justified by '
          'subsequent calculations"',
    report='the free waves die out before the top of the wheel',
    find=_truncation,
    note='A free wave shrinks by exp(−πd) from the patch to the top of the wheel; the tire '
         "file's weak_decay_threshold is where the model flags weak_wave_decay. Near and "
         'past the critical speed d is small and the waves reach the top.')


CLAIMS = (EQ38, MOMENT, SHEAR, TRUNCATION)
