"""
Section VII's stated trends (structural loss, Figs. 11-15), computed.

Part of ``tire_shell_ros.claims``. Each ``claim_*`` takes {constant set: (bias ply, belted)}
and returns a ``record.Claim``. The setting is the figures': θ0 = 0.375, 24 psi, one g (the
tire files' ``structural_g``) for both tires, 0-120 mph; the structural curves start at the
rolling limit and the state at rest is apart (the loss is rate independent, Eq. 56).
"""

import numpy as np
from scipy.optimize import brentq

from tire_shell_ros.claims import record as rec, section6, sweeps
from tire_shell_ros.claims.record import verdict as _verdict
from tire_shell_ros.model import STRUCTURAL, VISCOUS
from tire_shell_ros.model.units import INCH_m, LBF_N, PSI_Pa

P24 = 24.0
PROFILE_MPH = section6.PROFILE_MPH
# Section VII sets g so that the structural losses are "approximately the same magnitude as
# predicted by the viscous mechanism": the tire files' g matches the two laws' drag at this
# speed (bias ply, 24 psi); a drag more than this many times the viscous one is not "the same
# magnitude".
MATCH_MPH = 20.0
SAME_MAGNITUDE = 2.0
# The g searched for the belted drag to be below the bias ply's at every speed: a grid over
# the observation file's bounds of g, then bisection between the grid's last miss and first hit
# (the property holds on a band of g, not above a threshold: at large g the patches change
# shape, overdamped_wave, and the drags cross again).
G_SEARCH = (0.0, 2.0)
G_GRID_STEP = 0.1
G_XTOL = 1e-4
# Fig. 15's "exceeds considerably": the belted pressure above the bias ply's by this fraction
# on average over the common part of the two patches, at least (the report's own 120 mph
# maxima, 49 and 43 psi, differ by 14 %).
CONSIDERABLY = 0.10


def _length(sol, index):
    return float(sol.theta_fwd[index] + sol.theta_aft[index])


def _patch(bias, belted):
    numbers, texts = {}, []
    for label, tire in (('bias ply', bias), ('belted', belted)):
        _v, sol, rest = sweeps.sweep(tire, STRUCTURAL, P24)
        centre = 0.5 * float(sol.theta_fwd[0] - sol.theta_aft[0])
        rest_centre = 0.5 * float(rest.theta_fwd - rest.theta_aft)
        grow = _length(sol, -1) / _length(sol, 0) - 1.0
        numbers[label] = {'rest_centre_rad': rest_centre, 'rolling_centre_rad': centre,
                          'rest_length_rad': float(rest.theta_fwd + rest.theta_aft),
                                            'rolling_length_rad': _length(sol, 0),
                          'top_length_rad': _length(sol, -1), 'growth': grow}
        texts.append(f'{label}: centre {rest_centre:+.3f} → {centre:+.3f} rad on rolling, '
                     f'θF + θA {_length(sol, 0):.3f} → {_length(sol, -1):.3f} rad to 120 mph '
                     f'({rec.percent(grow)})')
    b, r = numbers['bias ply'], numbers['belted']
    forward = b['rolling_centre_rad'] > b['rest_centre_rad']
    spreads = b['growth'] > 0.0
    pronounced = r['growth'] > b['growth']
    return rec.Finding(text='; '.join(texts),
                       verdict=_verdict(forward and spreads and pronounced,
                                        forward or spreads or pronounced), numbers=numbers)


# Fig. 11: the bias ply's patch moves forward then spreads; the belted one grows more.
PATCH = rec.ClaimSpec(
    key='fig11_patch', source='section VII, Fig. 11',
    claim='"increasing velocity first causes the contact patch to move forward and finally '
          'to spread out in extent. For the lower value of dimensionless foundation '
          'modulus ... this effect is extremely pronounced"',
    report='bias ply: forward, then longer; belted: much longer',
    find=_patch,
    note='Centre (θF − θA)/2 at rest and at the rolling limit; growth of θF + θA from the '
         'rolling limit to 120 mph. The rate-independent loss shifts the patch at once on '
         'rolling, not gradually.')


def _load_rates(bias, belted):
    gains = {}
    for label, tire in (('bias ply', bias), ('belted', belted)):
        _v, sol, _rest = sweeps.sweep(tire, STRUCTURAL, P24)
        gains[label] = float(sol.load_N[-1] - sol.load_N[0])
    text = ', '.join(f'{k} {v / LBF_N:+.0f} lbf' for k, v in gains.items()) + \
        ' from the rolling limit to 120 mph'
    return rec.Finding(text=text, verdict=_verdict(gains['belted'] > gains['bias ply'] > 0.0),
                       numbers={k: {'load_gain_N': v} for k, v in gains.items()})


# Fig. 12: the bias ply's load grows more slowly with speed than the belted one's.
LOAD_RATES = rec.ClaimSpec(
    key='fig12_load_rates', source='section VII, Fig. 12',
    claim='"the bias ply tire generally increases its load carrying capacity at fixed '
          'deflection at a slower rate than does the belted tire"',
    report='belted load rises faster', find=_load_rates)


def _bias_dip(bias, belted):
    sampled = sweeps.at_speeds(bias, STRUCTURAL, P24, sweeps.report_speeds_mph()[:3])
    rest, at20, at40 = (float(x) for x in sampled.load_N)
    v, sol, _rest = sweeps.sweep(bias, STRUCTURAL, P24)
    low = float(v[int(np.argmin(sol.load_N))])
    holds = at20 < rest and at40 > at20
    text = (f"at the report's points {rest / LBF_N:.0f} (rest), {at20 / LBF_N:.0f} (20 mph), "
            f'{at40 / LBF_N:.0f} lbf (40 mph); on the 0.1 mph sweep the least load is at '
            f'{"the rolling limit" if low == 0.0 else f"{low:.1f} mph"}')
    return rec.Finding(text=text, verdict=_verdict(holds),
                       numbers={'rest_N': rest, 'at_20_mph_N': at20, 'at_40_mph_N': at40,
                                'least_load_mph': low})


# Fig. 12: the bias ply's load falls up to about 20 mph, then rises.
BIAS_DIP = rec.ClaimSpec(
    key='fig12_bias_dip', source='section VII, Fig. 12',
    claim='"the bias ply tire exhibits the rather interesting phenomena of decreasing in its '
          'load carrying capabilities up to about 20 miles an hour, at which point its load '
          'starts to increase"',
    report='least load near 20 mph', find=_bias_dip,
    note='The report computed at rest and every 20 mph ("the 20 mile per hour calculated '
         'point", Fig. 13). The loss is fully on at any speed above rest, so the model\'s '
         'load drops on rolling and rises from there: sampled every 20 mph, that is a dip '
         'to 20 mph.')


def _drag_peak(bias, belted):
    texts, numbers, holds = [], {}, []
    speeds = sweeps.report_speeds_mph()
    for label, tire in (('bias ply', bias), ('belted', belted)):
        sampled = sweeps.at_speeds(tire, STRUCTURAL, P24, speeds)
        top = float(speeds[int(np.argmax(sampled.drag_N))])
        v, sol, _rest = sweeps.sweep(tire, STRUCTURAL, P24)
        falling = bool(np.all(np.diff(sol.drag_N) < 0.0))
        peak = float(v[int(np.argmax(sol.drag_N))])
        holds.append(top == sweeps.REPORT_STEP_MPH)
        texts.append(f"{label}: largest at {top:g} mph of the report's points; on the sweep "
                     'largest at ' + ('the rolling limit' if peak == 0.0 else f'{peak:.1f} mph')
                     + (', then falling' if falling else ', not falling throughout'))
        numbers[label] = {'sampled_peak_mph': top, 'sweep_peak_mph': peak, 'falling': falling}
    return rec.Finding(text='; '.join(texts), verdict=_verdict(all(holds)), numbers=numbers)


# Fig. 13: structural drag peaks at low speed (the 20 mph point) and falls.
DRAG_PEAK = rec.ClaimSpec(
    key='fig13_drag_peak', source='section VII, Fig. 13',
    claim='"The hysteresis loss law seems to predict the drag forces which peak at lower '
          'velocities, such as represented here by the 20 mile per hour calculated point, '
          'and then decrease as speed becomes greater"',
    report='peak at the 20 mph point, then falling', find=_drag_peak,
    note="At rest there is no loss and no drag (Eq. 56), so at the report's 20 mph "
         'sampling the peak shows at its first rolling point.')


def drag_crossings(bias, belted, g=None):
    """Speeds [mph] where the belted structural drag crosses the bias ply's, one g for both."""
    if g is not None:
        bias, belted = bias.replace(structural_g=g), belted.replace(structural_g=g)
    v, b_sol, _r = sweeps.sweep(bias, STRUCTURAL, P24)
    _v, r_sol, _r = sweeps.sweep(belted, STRUCTURAL, P24)
    return sweeps.crossings(v, b_sol.drag_N, r_sol.drag_N), b_sol, r_sol


def belted_lower_everywhere(bias, belted, g):
    """Tell whether, with one g for both, the belted drag is below the bias ply's above rest."""
    _cross, b_sol, r_sol = drag_crossings(bias, belted, g)
    return bool(np.all(r_sol.drag_N[1:] < b_sol.drag_N[1:]))


def smallest_g_for_lower_belted_drag(bias, belted):
    """
    Return the least g (one for both tires) with the belted drag below the bias ply's everywhere.

    The first hit of a ``G_GRID_STEP`` grid over ``G_SEARCH``, refined by bisection to
    ``G_XTOL`` (the sweep's 0.1 mph grid decides "everywhere"); None when no g of the grid does.
    """
    grid = np.arange(G_SEARCH[0], G_SEARCH[1] + G_GRID_STEP / 2, G_GRID_STEP)
    hits = [g for g in grid if belted_lower_everywhere(bias, belted, float(g))]
    if not hits:
        return None
    high = float(hits[0])
    low = max(high - G_GRID_STEP, G_SEARCH[0])
    while high - low > G_XTOL:
        middle = 0.5 * (low + high)
        if belted_lower_everywhere(bias, belted, middle):
            high = middle
        else:
            low = middle
    return high


def viscous_ratio(tire, g):
    """Structural over viscous drag at ``MATCH_MPH`` (24 psi) with a given g."""
    structural = sweeps.at_speeds(tire.replace(structural_g=g), STRUCTURAL, P24, [MATCH_MPH])
    viscous = sweeps.at_speeds(tire, VISCOUS, P24, [MATCH_MPH])
    return float(structural.drag_N[0] / viscous.drag_N[0])


def matched_g(tire):
    """Return the g that makes a tire's structural drag its viscous drag at ``MATCH_MPH``."""
    return float(brentq(lambda g: viscous_ratio(tire, g) - 1.0, 1e-3, G_SEARCH[1], xtol=1e-10))


def _belted_lower(bias, belted):
    cross, _b, _r = drag_crossings(bias, belted)
    g_star = smallest_g_for_lower_belted_drag(bias, belted)
    ratio_star = None if g_star is None else viscous_ratio(bias, g_star)
    own = {label: matched_g(tire) for label, tire in (('bias ply', bias), ('belted', belted))}
    own_cross, _b, _r = drag_crossings(bias.replace(structural_g=own['bias ply']),
                                       belted.replace(structural_g=own['belted']))
    lower_above = max(cross) if cross else None
    text = (f'g = {bias.structural_g:.3g} for both: belted lower only above '
            f'{lower_above:.1f} mph' if lower_above is not None else
            f'g = {bias.structural_g:.3g} for both: belted lower at every speed')
    if g_star is not None:
        text += (f"; lower everywhere from g = {g_star:.3f}, where the bias ply's structural "
                 f'drag is {ratio_star:.1f}× its viscous drag at {MATCH_MPH:g} mph')
    text += (f"; each tire's own g matched to its viscous drag at {MATCH_MPH:g} mph "
             f'({own["bias ply"]:.3f}, {own["belted"]:.3f}): belted lower only above '
             f'{max(own_cross):.1f} mph' if own_cross else "; each tire's own g: lower everywhere")
    holds = lower_above is None
    inconsistent = not holds and (g_star is None or ratio_star > SAME_MAGNITUDE)
    verdict = rec.REPRODUCED if holds else (rec.INCONSISTENT if inconsistent
                                            else rec.NOT_REPRODUCED)
    return rec.Finding(text=text, verdict=verdict,
                       numbers={'g': bias.structural_g, 'lower_above_mph': lower_above,
                                'g_lower_everywhere': g_star, 'viscous_ratio_there': ratio_star,
                                'own_g': own, 'own_g_lower_above_mph':
                                    max(own_cross) if own_cross else None})


# Fig. 13: the belted tire's structural drag is below the bias ply's at all speeds.
BELTED_LOWER = rec.ClaimSpec(
    key='fig13_belted_lower_drag', source='section VII, Fig. 13',
    claim='"the drag forces exhibited by the particular model representing a belted tire are '
          'considerably less for all speeds than the corresponding drag forces for a bias ply '
          'tire"',
    report='belted drag below bias ply at all speeds',
    find=_belted_lower,
    note='Section VII sets g so that the structural losses are "approximately the same '
         'magnitude as predicted by the viscous mechanism". With one g for both tires the '
         "belted drag is the larger at low speed; it is below the bias ply's everywhere "
         f'only for a g that makes the structural drag more than {SAME_MAGNITUDE:g}× the '
         "viscous one; with each tire's g matched to its own viscous drag (the belted's "
         'viscous drag is the larger, Fig. 7) the belted drag is the larger at low speed '
         'too. Crossings on the 0.1 mph sweep; g found by bisection (G_XTOL) and brentq.')


def _pressure_grows(bias, belted):
    gains, numbers, rising = {}, {}, []
    for label, tire in (('bias ply', bias), ('belted', belted)):
        _v, sol, _rest = sweeps.sweep(tire, STRUCTURAL, P24)
        gains[label] = float(sol.max_pressure_Pa[-1] - sol.max_pressure_Pa[0])
        rising.append(bool(np.all(np.diff(sol.max_pressure_Pa) > 0.0)))
        numbers[label] = {'gain_Pa': gains[label], 'rising': rising[-1]}
    text = ', '.join(f'{k} {v / PSI_Pa:+.1f} psi' for k, v in gains.items()) + \
        ' from the rolling limit to 120 mph' + ('' if all(rising) else ', not rising throughout')
    holds = all(rising) and gains['belted'] > gains['bias ply']
    return rec.Finding(text=text, verdict=_verdict(holds, all(rising)), numbers=numbers)


# Fig. 14: the maximum pressure builds up with speed, the belted one's faster.
PRESSURE_GROWS = rec.ClaimSpec(
    key='fig14_pressure_grows', source='section VII, Fig. 14',
    claim='"the maximum contact pressure for the belted tire grows more rapidly ... the '
          'general trend is for the contact pressure to build up as the tire increases in '
          'its rolling speed"',
    report='rising, belted faster', find=_pressure_grows)


def _exceeds(bias, belted):
    xb, pb = section6.profile(bias, PROFILE_MPH, STRUCTURAL)
    xr, pr = section6.profile(belted, PROFILE_MPH, STRUCTURAL)
    b = section6.profile_numbers(bias, PROFILE_MPH, STRUCTURAL)
    r = section6.profile_numbers(belted, PROFILE_MPH, STRUCTURAL)
    lo, hi = max(xb[0], xr[0]), min(xb[-1], xr[-1])
    common = np.linspace(lo, hi, section6.PROFILE_POINTS)
    excess = np.interp(common, xr, pr) / np.interp(common, xb, pb) - 1.0
    peak_ratio = r['peak_Pa'] / b['peak_Pa'] - 1.0
    mean_excess = float(np.mean(excess))
    exceeds = mean_excess >= CONSIDERABLY
    longer = r['length_m'] > b['length_m'] and r['load_N'] > b['load_N']
    text = (f'peaks {b["peak_Pa"] / PSI_Pa:.1f} (bias ply) and {r["peak_Pa"] / PSI_Pa:.1f} psi '
            f'(belted, {rec.percent(peak_ratio, 1)}); over the common patch the belted '
            f'pressure is {rec.percent(mean_excess, 1)} on average; patch '
            f'{b["length_m"] / INCH_m:.2f} vs {r["length_m"] / INCH_m:.2f} in, load '
            f'{b["load_N"] / LBF_N:.0f} vs {r["load_N"] / LBF_N:.0f} lbf')
    return rec.Finding(text=text, verdict=_verdict(exceeds and longer, longer),
                       numbers={'peak_excess': peak_ratio, 'mean_excess': mean_excess,
                                'bias': b, 'belted': r})


# Fig. 15: at 100 mph the belted pressure considerably exceeds the bias ply's.
EXCEEDS = rec.ClaimSpec(
    key='fig15_belted_exceeds', source='section VII, Fig. 15',
    claim='"at 100 miles per hour the pressure distribution for the belted tire now exceeds '
          'considerably the pressure distribution for the bias ply tire. Further, the '
          'contact patch for the belted tire is now longer with the result that at speed it '
          'carries much greater load"',
    report='belted pressure considerably higher, patch longer, load much greater',
    find=_exceeds,
    note=f'"Considerably" taken as at least {rec.percent(CONSIDERABLY, signed=False)} on '
         "average over the part of the road both patches cover; the report's own 120 mph "
         'maxima (49 and 43 psi) differ by 14 %.')


CLAIMS = (PATCH, LOAD_RATES, BIAS_DIP, DRAG_PEAK, BELTED_LOWER,
          PRESSURE_GROWS, EXCEEDS)
