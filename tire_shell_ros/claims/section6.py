"""
Section VI's stated trends (viscous loss, Figs. 5-10), computed.

Part of ``tire_shell_ros.claims``. Each ``claim_*`` takes {constant set: (bias ply, belted)}
and returns a ``record.Claim``. The setting is the figures': θ0 = 0.375, c̄ = 0.13, 24 and
40 psi, 0-120 mph. The report's quoted numbers of this section are in ``quoted`` (from the
observation file); these are the trends its text states in words.
"""

import numpy as np

from tire_shell_ros.claims import record as rec, sweeps
from tire_shell_ros.claims.record import (
    tire_label as _label,
    verdict as _verdict,
)
from tire_shell_ros.figures import series
from tire_shell_ros.model import profiles, solve, VISCOUS
from tire_shell_ros.model.groups import deflection_from_theta0
from tire_shell_ros.model.units import INCH_m, LBF_N, MPH_mps, PSI_Pa

P24, P40 = series.VISCOUS_PRESSURES_PSI
PROFILE_MPH = series.PROFILE_SPEEDS_MPH[1]       # 100 mph, Figs. 9 and 15
# Fig. 8's "ordinary driving conditions": up to this speed [mph] (the 55-70 mph highway limits
# of the report's time, rounded down).
ORDINARY_DRIVING_MPH = 60.0
# Fig. 8's bound: "contact pressures would normally not exceed 40 psi" [psi].
PRESSURE_BOUND_PSI = 40.0
# Fig. 9's "close to being rectangles": the load of the distribution over the rectangle of
# its length and peak, ∫p dx / (p_max·L), at least this.
RECTANGLE_FILL = 0.85
# Fig. 10's d at 20 mph and 100 mph.
D_FROM_MPH, D_TO_MPH = 20.0, 100.0
# Section VI: "the deflection Θ0 will be caused to vary between 0.3 and 0.5".
THETA0_RANGE = (0.3, 0.5)
# Points along a pressure profile, per side.
PROFILE_POINTS = 401


def _omega_per_mph(bias, belted):
    values = {_label(t, bias): MPH_mps / t.outer_radius_m for t in (bias, belted)}
    same = len({round(v, 2) for v in values.values()}) == 1
    text = ', '.join(f'{k} {v:.4f}' for k, v in values.items()) + ' rad/s per mph'
    return rec.Finding(text=text, verdict=_verdict(same and all(
        round(v, 2) == 1.32 for v in values.values())), numbers=values)


# Eq. 54: Ω = 1.32 rad/s per mph.
OMEGA_PER_MPH = rec.ClaimSpec(key='omega_per_mph', source='section VI, Eq. 54',
                 claim='"Ω = 1.32 rad/sec/mph"', report='1.32 rad/s per mph',
                 find=_omega_per_mph,
                 note='1 mph / a0 (V = Ω·a0), rounded to two decimals as printed.')


def _bias_forward(bias, belted):
    parts, numbers, holds = [], {}, []
    for p in (P24, P40):
        _v, sol, _rest = sweeps.sweep(bias, VISCOUS, p)
        d_fwd = float(sol.theta_fwd[-1] - sol.theta_fwd[0])
        d_aft = float(sol.theta_aft[-1] - sol.theta_aft[0])
        ok = d_fwd > 0.0 and d_aft < 0.0
        holds.append(ok)
        parts.append(f'{p:g} psi: θF {d_fwd:+.3f} rad, θA {d_aft:+.3f} rad from 0 to 120 mph '
                     f'({"both edges forward" if ok else "the aft edge moves back"})')
        numbers[f'{p:g}_psi'] = {'theta_fwd_change': d_fwd, 'theta_aft_change': d_aft}
    return rec.Finding(text='; '.join(parts), verdict=_verdict(all(holds), any(holds)),
                       numbers=numbers)


# Fig. 5: the bias ply's edges both move forward with speed.
BIAS_FORWARD = rec.ClaimSpec(
    key='fig05_bias_forward_shift', source='section VI, Fig. 5',
    claim='"the bias ply tire exhibits a forward shift of the contact patch with speed, in '
          'that the forward and aft edges both move forward with velocity"',
    report='θF grows, θA shrinks (bias ply)', find=_bias_forward,
    note="Edges at 0 and 120 mph of the sweep, both pressures (θA is the aft edge's "
         'magnitude: it moves forward when it shrinks).')


def _belted_growth(bias, belted):
    parts, numbers, holds = [], {}, []
    for p in (P24, P40):
        _v, sol, _rest = sweeps.sweep(belted, VISCOUS, p)
        d_fwd = float(sol.theta_fwd[-1] - sol.theta_fwd[0])
        d_aft = float(sol.theta_aft[-1] - sol.theta_aft[0])
        holds.append(d_fwd > d_aft > 0.0)
        parts.append(f'{p:g} psi: θF {d_fwd:+.3f} rad, θA {d_aft:+.3f} rad')
        numbers[f'{p:g}_psi'] = {'theta_fwd_change': d_fwd, 'theta_aft_change': d_aft}
    return rec.Finding(text='; '.join(parts) + ' from 0 to 120 mph',
                       verdict=_verdict(all(holds), any(holds)), numbers=numbers)


# Fig. 5: the belted patch grows both ways, more forward.
BELTED_GROWTH = rec.ClaimSpec(
    key='fig05_belted_growth', source='section VI, Fig. 5',
    claim='"the growth of the contact patch occurs in both fore and aft directions, but it '
          'is greater in the forward direction than in the aft direction" (belted)',
    report='θF and θA grow, θF more', find=_belted_growth)


def _pressure_longer(bias, belted):
    parts, numbers, holds = [], {}, []
    for tire in (bias, belted):
        v, low, _r = sweeps.sweep(tire, VISCOUS, P24)
        _v, high, _r = sweeps.sweep(tire, VISCOUS, P40)
        gap = (high.theta_fwd + high.theta_aft) - (low.theta_fwd + low.theta_aft)
        rolling = bool(np.all(gap[1:] > 0.0))
        holds.append(rolling)
        parts.append(f'{_label(tire, bias)}: {"longer" if rolling else "not longer"} at every '
                     f'speed above rest ({float(gap[-1]):+.3f} rad at 120 mph), '
                     + ('equal at rest' if gap[0] == 0.0 else f'{float(gap[0]):+.1e} at rest'))
        numbers[_label(tire, bias)] = {'rest_gap_rad': float(gap[0]),
                                       'min_rolling_gap_rad': float(gap[1:].min())}
    return rec.Finding(text='; '.join(parts), verdict=_verdict(all(holds)), numbers=numbers)


# Fig. 5: more inflation, longer patch.
PRESSURE_LONGER = rec.ClaimSpec(
    key='fig05_pressure_longer', source='section VI, Fig. 5',
    claim='"the influence of inflation pressure is to cause the contact patch lengths to be '
          'longer as the inflation pressure is increased"',
    report='40 psi patch longer than 24 psi', find=_pressure_longer,
    note='θF + θA at 40 psi minus at 24 psi. At rest inflation does not enter the patch '
         '(Eq. 23 has no PA), so the patches are equal there; rolling, the centrifugal '
         'load WA·PA/(1+KA) of Eq. 22 lengthens the 40 psi one.')


def _drag_rises(bias, belted):
    peaks, numbers = [], {}
    for tire in (bias, belted):
        for p in (P24, P40):
            v, sol, _r = sweeps.sweep(tire, VISCOUS, p)
            peak = float(v[int(np.argmax(sol.drag_N))])
            peaks.append(peak)
            numbers[f'{_label(tire, bias)} {p:g} psi'] = {'peak_mph': peak}
    rising = all(peak == series.SPEED_MAX_MPH for peak in peaks)
    text = ('rises over the whole range' if rising else
            f'rises to a peak at {min(peaks):.0f}-{max(peaks):.0f} mph, then falls')
    return rec.Finding(text=text, verdict=_verdict(rising, True), numbers=numbers)


# Fig. 7: drag increases with speed.
DRAG_RISES = rec.ClaimSpec(
    key='fig07_drag_rises', source='section VI, Fig. 7',
    claim='"generally drag forces, expressed as pounds of force at the axle, increase with '
          'velocity"', report='drag rises with speed', find=_drag_rises,
    note='The speed of the largest drag on the 0.1 mph sweep, both tires and pressures.')


def _pressure_drag(bias, belted):
    parts, numbers, holds = [], {}, []
    for tire in (bias, belted):
        _v, low, _r = sweeps.sweep(tire, VISCOUS, P24)
        _v, high, _r = sweeps.sweep(tire, VISCOUS, P40)
        ratio = high.drag_N[1:] / low.drag_N[1:]
        holds.append(bool(np.all(ratio > 1.0)))
        parts.append(f'{_label(tire, bias)}: 40 psi drag {ratio.min():.2f}-{ratio.max():.2f}× '
                     f'the 24 psi drag')
        numbers[_label(tire, bias)] = {'min_ratio': float(ratio.min()),
                                       'max_ratio': float(ratio.max())}
    return rec.Finding(text='; '.join(parts) + ' above rest', verdict=_verdict(all(holds)),
                       numbers=numbers)


# Section VI and Fig. 7: more inflation, more drag.
PRESSURE_DRAG = rec.ClaimSpec(
    key='fig07_pressure_more_drag', source='section VI, Fig. 7',
    claim='"The drag forces at higher inflation pressures are greater for constant '
          'deflection than the drag forces for lower inflation pressures"',
    report='40 psi drag above 24 psi', find=_pressure_drag)


def _belted_more_drag(bias, belted):
    parts, numbers, holds = [], {}, []
    for p in (P24, P40):
        _v, b_sol, _r = sweeps.sweep(bias, VISCOUS, p)
        _v, r_sol, _r = sweeps.sweep(belted, VISCOUS, p)
        ratio = r_sol.drag_N[1:] / b_sol.drag_N[1:]
        holds.append(bool(np.all(ratio > 1.0)))
        parts.append(f'{p:g} psi: belted {ratio.min():.2f}-{ratio.max():.2f}× bias ply')
        numbers[f'{p:g}_psi'] = {'min_ratio': float(ratio.min()),
                                 'max_ratio': float(ratio.max())}
    return rec.Finding(text='; '.join(parts) + ' above rest', verdict=_verdict(all(holds)),
                       numbers=numbers)


# Fig. 7: the belted tire's viscous drag is the larger one.
BELTED_MORE_DRAG = rec.ClaimSpec(
    key='fig07_belted_more_drag', source='section VI, Fig. 7',
    claim='"in all cases the drag forces associated with the belted tire appear to be '
          'greater than the drag forces associated with a bias ply tire"',
    report='belted drag above bias ply', find=_belted_more_drag)


def _under_40_psi(bias, belted):
    parts, numbers, holds = [], {}, []
    for tire in (bias, belted):
        v, sol, _r = sweeps.sweep(tire, VISCOUS, P24)
        first = sweeps.first_reaching(v, sol.max_pressure_Pa, PRESSURE_BOUND_PSI * PSI_Pa)
        holds.append(first is None or first > ORDINARY_DRIVING_MPH)
        parts.append(f'{_label(tire, bias)}: ' + (f'{PRESSURE_BOUND_PSI:g} psi first at '
                                                  f'{first:.1f} mph' if first is not None else
                                                  f'under {PRESSURE_BOUND_PSI:g} psi to 120 mph'))
        numbers[_label(tire, bias)] = {'first_mph': first}
    return rec.Finding(text='; '.join(parts), verdict=_verdict(all(holds)), numbers=numbers)


# Fig. 8: at 24 psi the contact pressure stays under 40 psi in ordinary driving.
UNDER_40_PSI = rec.ClaimSpec(
    key='fig08_under_40_psi', source='section VI, Fig. 8',
    claim='"at the usual inflation of 24 psi, contact pressures would normally not exceed '
          '40 psi under ordinary driving conditions"',
    report=f'under {PRESSURE_BOUND_PSI:g} psi in ordinary driving (taken as up to '
           f'{ORDINARY_DRIVING_MPH:g} mph)',
    find=_under_40_psi)


def profile(tire, speed_mph, loss, pressure_psi=P24):
    """
    Return (x_m, pressure_Pa) of the contact pressure along the patch, aft edge to forward.

    ``profiles.contact_pressure`` on a grid of θ over [-θA, θF], each side ending at its own
    limit at θ = 0 (the structural law's loss term jumps there).
    """
    omega = float(series.omega_rad_s(tire, speed_mph))
    H = series.deflection_m(tire)
    sol = solve(tire, omega, H, pressure_psi * PSI_Pa, loss=loss)
    theta = np.concatenate([np.linspace(-float(sol.theta_aft), -series.AFT_OF_CENTER_RAD,
                                        PROFILE_POINTS),
                            np.linspace(0.0, float(sol.theta_fwd), PROFILE_POINTS)])
    pressure, x = profiles.contact_pressure(tire, omega, H, pressure_psi * PSI_Pa, theta,
                                            loss=loss)
    return x, pressure


def profile_numbers(tire, speed_mph, loss, pressure_psi=P24):
    """Length [m], peak [Pa], load [N], centre [m] and rectangle fill of a pressure profile."""
    x, p = profile(tire, speed_mph, loss, pressure_psi)
    sol = sweeps.at_speeds(tire, loss, pressure_psi, [speed_mph])
    length = float(x[-1] - x[0])
    area = float(np.trapezoid(p, x))
    return {'length_m': length, 'peak_Pa': float(np.max(p)), 'load_N': float(sol.load_N[0]),
            'centre_m': float(np.trapezoid(x * p, x)) / area,
            'fill': area / (float(np.max(p)) * length)}


def _comparison(bias, belted, speed_mph, loss):
    b, r = (profile_numbers(t, speed_mph, loss) for t in (bias, belted))
    text = (f'patch {b["length_m"] / INCH_m:.2f} in (bias ply) vs {r["length_m"] / INCH_m:.2f} '
            f'in (belted), peak {b["peak_Pa"] / PSI_Pa:.1f} vs {r["peak_Pa"] / PSI_Pa:.1f} psi, '
            f'load {b["load_N"] / LBF_N:.0f} vs {r["load_N"] / LBF_N:.0f} lbf')
    return b, r, text


def _static(bias, belted):
    b, r, text = _comparison(bias, belted, 0.0, VISCOUS)
    holds = (b['length_m'] > r['length_m'] and b['peak_Pa'] > r['peak_Pa']
             and b['load_N'] > r['load_N'])
    return rec.Finding(text=text, verdict=_verdict(holds), numbers={'bias': b, 'belted': r})


# Figs. 9 and 15: at rest the bias ply's patch is longer and higher, its load larger.
STATIC = rec.ClaimSpec(
    key='fig09_static_bias_longer_higher', source='section VI, Fig. 9; section VII, Fig. 15',
    claim='"under static conditions the bias ply tire exhibits a longer contact patch with '
          'higher pressures than does the belted tire. Hence ... the bias ply tire will '
          'carry considerably more load"',
    report='bias ply longer, higher, more load at rest', find=_static,
    note='At rest the loss is off, so Figs. 9 and 15 share their static profiles.')


def _reversal(bias, belted):
    b, r, text = _comparison(bias, belted, PROFILE_MPH, VISCOUS)
    holds = (b['length_m'] < r['length_m'] and b['peak_Pa'] < r['peak_Pa']
             and b['load_N'] < r['load_N'])
    return rec.Finding(text=text, verdict=_verdict(holds), numbers={'bias': b, 'belted': r})


# Fig. 9: at 100 mph the bias ply's patch is the shorter and lower one.
REVERSAL = rec.ClaimSpec(
    key='fig09_100mph_reversal', source='section VI, Fig. 9',
    claim='"at a rolling velocity of 100 miles per hour the situation has reversed and the '
          'bias ply tire now exhibits a smaller contact length along with lower contact '
          'pressures, thus allowing the belted tire to carry considerably greater load"',
    report='belted longer, higher, more load at 100 mph', find=_reversal,
    note='Viscous law, 24 psi.')


def _rectangles(bias, belted):
    parts, numbers, holds = [], {}, []
    for tire in (bias, belted):
        sol = sweeps.at_speeds(tire, VISCOUS, P24, [0.0])
        symmetric = float(abs(sol.theta_fwd[0] - sol.theta_aft[0]))
        fill = profile_numbers(tire, 0.0, VISCOUS)['fill']
        holds.append(symmetric < 1e-12 and fill >= RECTANGLE_FILL)
        parts.append(f'{_label(tire, bias)}: '
                     + ('θF = θA' if symmetric == 0.0 else f'θF − θA = {symmetric:.1e} rad')
                     + ', fills '
                     f'{rec.percent(fill, signed=False)} of its rectangle')
        numbers[_label(tire, bias)] = {'asymmetry_rad': symmetric, 'fill': fill}
    return rec.Finding(text='; '.join(parts), verdict=_verdict(all(holds)), numbers=numbers)


# Fig. 9: the static distributions are symmetric near-rectangles.
RECTANGLES = rec.ClaimSpec(
    key='fig09_static_rectangles', source='section VI, Fig. 9',
    claim='"The static pressure distributions are symmetric and come close to being '
          'rectangles"',
    report='symmetric, nearly rectangular', find=_rectangles,
    note="Fill: ∫p dx over the rectangle of the patch's length and peak pressure; "
         '"close to a rectangle" taken as at least '
         f'{rec.percent(RECTANGLE_FILL, signed=False)}.')


def _shifted(bias, belted):
    parts, numbers, holds = [], {}, []
    for tire in (bias, belted):
        moving = profile_numbers(tire, PROFILE_MPH, VISCOUS)
        rest = profile_numbers(tire, 0.0, VISCOUS)
        rise, rise_rest = moving['peak_Pa'] - P24 * PSI_Pa, rest['peak_Pa'] - P24 * PSI_Pa
        holds.append(moving['centre_m'] > 0.0 and rise > rise_rest)
        parts.append(f'{_label(tire, bias)}: centre {moving["centre_m"] / INCH_m:+.2f} in, peak '
                     f'{rise / PSI_Pa:.1f} psi above inflation (at rest '
                     f'{rise_rest / PSI_Pa:.1f})')
        numbers[_label(tire, bias)] = {'centre_m': moving['centre_m'], 'peak_rise_Pa': rise,
                                       'rest_peak_rise_Pa': rise_rest}
    return rec.Finding(text='; '.join(parts), verdict=_verdict(all(holds)), numbers=numbers)


# Fig. 9: at 100 mph the distribution peaks higher and shifts forward.
SHIFTED = rec.ClaimSpec(
    key='fig09_100mph_forward', source='section VI, Fig. 9',
    claim='"the dynamic pressure distributions evaluated at 100 miles per hour show rather '
          'large differences between the peak pressure ... and the inflation pressure. In '
          'addition, the entire pressure distribution has shifted forward"',
    report='higher peak, centre of pressure ahead of the axle',
    find=_shifted, note='Viscous law, 24 psi; centre ∫x·p dx / ∫p dx.')


def _d_drops(bias, belted):
    parts, numbers, holds = [], {}, []
    for tire in (bias, belted):
        sol = sweeps.at_speeds(tire, VISCOUS, P24, [D_FROM_MPH, D_TO_MPH])
        d_from, d_to = (float(x) for x in sol.decay_d)
        small = -np.log(tire.weak_decay_threshold) / np.pi
        holds.append(d_from > small > d_to)
        parts.append(f'{_label(tire, bias)}: d {d_from:.2f} at {D_FROM_MPH:g} mph, '
                     f'{d_to:.2f} at {D_TO_MPH:g} mph')
        numbers[_label(tire, bias)] = {'d_from': d_from, 'd_to': d_to, 'small_d': small}
    small = -np.log(bias.weak_decay_threshold) / np.pi
    return rec.Finding(text='; '.join(parts) + f' (small: d < {small:.2f})',
                       verdict=_verdict(all(holds)), numbers=numbers)


# Fig. 10: d drops abruptly from 20 to 100 mph.
D_DROPS = rec.ClaimSpec(
    key='fig10_d_drops', source='section VI, Fig. 10',
    claim='"it drops very abruptly from a relatively high value of 20 miles per hour to a '
          'small value at 100 miles per hour"',
    report='d large at 20 mph, small at 100 mph', find=_d_drops,
    note='"Small": below the d at which a wave keeps more than the tire file\'s '
         'weak_decay_threshold of its size at the top of the wheel, exp(−πd).')


def _b_fwd_rises(bias, belted):
    parts, numbers, holds = [], {}, []
    for tire in (bias, belted):
        v, sol, _r = sweeps.sweep(tire, VISCOUS, P24)
        rising = bool(np.all(np.diff(sol.wavenumber_fwd) > 0.0))
        holds.append(rising)
        parts.append(f'{_label(tire, bias)}: b_F {float(sol.wavenumber_fwd[0]):.1f} → '
                     f'{float(sol.wavenumber_fwd[-1]):.1f} /rad over 0-120 mph'
                     + ('' if rising else ', not rising throughout'))
        numbers[_label(tire, bias)] = {'rest': float(sol.wavenumber_fwd[0]),
                                       'top': float(sol.wavenumber_fwd[-1]), 'rising': rising}
    return rec.Finding(text='; '.join(parts), verdict=_verdict(all(holds)), numbers=numbers)


# Fig. 10: b_F rises fast with speed.
B_FWD_RISES = rec.ClaimSpec(
    key='fig10_b_fwd_rises', source='section VI, Fig. 10',
    claim='"The forward wave number ... increases rapidly with velocity"',
    report='b_F rising (plotted at one tenth scale)', find=_b_fwd_rises)


def _deflection_free(bias, belted):
    worst = 0.0
    for tire in (bias, belted):
        v, _sol, _r = sweeps.sweep(tire, VISCOUS, P24)
        omega = series.omega_rad_s(tire, v)
        runs = [solve(tire, omega, float(deflection_from_theta0(tire, theta0)),
                      p * PSI_Pa) for theta0 in THETA0_RANGE for p in (P24, P40)]
        for field in ('decay_d', 'wavenumber_fwd', 'wavenumber_aft', 'critical_speed_mps'):
            values = np.array([getattr(run, field) for run in runs])
            worst = max(worst, float(np.max(np.abs(values - values[0]))))
    text = (f'd, b_F, b_A and the critical speed at θ0 = {THETA0_RANGE[0]:g} and '
            f'{THETA0_RANGE[1]:g}, 24 and 40 psi: '
            + ('identical' if worst == 0.0 else f'largest difference {worst:.1e}'))
    return rec.Finding(text=text, verdict=_verdict(worst == 0.0),
                       numbers={'max_difference': worst})


# End of section VI: wave numbers, d and the critical speed do not depend on deflection.
DEFLECTION_FREE = rec.ClaimSpec(
    key='waves_independent_of_deflection', source='section VI, end',
    claim='"the forward and aft wave numbers and the damping constant d ... are independent '
          'of the deflection imposed on a tire ... the critical speed ... is quite '
          'independent of the load"',
    report='independent of deflection', find=_deflection_free,
    note='Eqs. 38-40 hold WA, KA and CWA only; inflation does not enter them either.')


CLAIMS = (OMEGA_PER_MPH, BIAS_FORWARD, BELTED_GROWTH, PRESSURE_LONGER,
          DRAG_RISES, PRESSURE_DRAG, BELTED_MORE_DRAG, UNDER_40_PSI,
          STATIC, REVERSAL, RECTANGLES, SHIFTED, D_DROPS,
          B_FWD_RISES, DEFLECTION_FREE)
