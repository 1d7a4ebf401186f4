"""
Solve the rolling shell at arrays of operating points: every quantity the report defines.

Inputs broadcast against each other; each output is an array of the broadcast shape. Invalid
inputs give NaN outputs and ``Flag.INPUT_INVALID``; nothing raises in the middle of a vector.
"""

import dataclasses

import numpy as np
from numpy.typing import ArrayLike

from tire_shell_ros.model import contact_patch, free_wave, loss_registry
from tire_shell_ros.model.flags import Flag
from tire_shell_ros.model.groups import dimensionless_groups, omega_from_WA
from tire_shell_ros.model.loss_laws import LossLaw, SHIPPED, VISCOUS
from tire_shell_ros.model.tire import Tire

# Above this θ0 the flattened arc is no tire deflection any more (and sec θ grows fast).
MAX_THETA0 = 1.2

SOLUTION_FIELDS = (
    'omega_rad_s', 'speed_mps', 'deflection_m', 'pressure_Pa', 'theta0',
    'theta_fwd', 'theta_aft', 'x_fwd_m', 'x_aft_m',
    'load_N', 'drag_N', 'moment_Nm', 'max_pressure_Pa',
    'shear_fwd_N', 'shear_aft_N',
    'decay_d', 'decay_d_aft', 'wavenumber_fwd', 'wavenumber_aft', 'critical_speed_mps',
    'Omega', 'WA', 'CWA', 'KA', 'PA', 'alpha2', 'c_bar', 'flags',
)

FIELD_UNITS = {
    'omega_rad_s': 'rad/s', 'speed_mps': 'm/s', 'deflection_m': 'm', 'pressure_Pa': 'Pa',
    'theta0': 'rad', 'theta_fwd': 'rad', 'theta_aft': 'rad', 'x_fwd_m': 'm', 'x_aft_m': 'm',
    'load_N': 'N', 'drag_N': 'N', 'moment_Nm': 'N*m', 'max_pressure_Pa': 'Pa',
    'shear_fwd_N': 'N', 'shear_aft_N': 'N', 'decay_d': '1/rad', 'decay_d_aft': '1/rad',
    'wavenumber_fwd': '1/rad', 'wavenumber_aft': '1/rad', 'critical_speed_mps': 'm/s',
    'Omega': '1', 'WA': '1', 'CWA': '1', 'KA': '1', 'PA': '1', 'alpha2': '1', 'c_bar': '1',
    'flags': 'bitmask',
}


@dataclasses.dataclass
class Solution:
    """
    Every output at every operating point (arrays of one shape). Units in ``FIELD_UNITS``.

    ``theta_fwd``/``theta_aft`` are magnitudes [rad]; ``x_fwd_m`` > 0 is ahead of the axle and
    ``x_aft_m`` < 0 behind it (REP 103: x forward). ``drag_N`` > 0 resists forward rolling.
    For the structural law ``CWA`` is the forward free region's viscous equivalent (Eq. 64) and
    ``decay_d_aft`` the aft side's own decay; for the viscous law both sides share ``decay_d``.
    """

    omega_rad_s: np.ndarray
    speed_mps: np.ndarray
    deflection_m: np.ndarray
    pressure_Pa: np.ndarray
    theta0: np.ndarray
    theta_fwd: np.ndarray
    theta_aft: np.ndarray
    x_fwd_m: np.ndarray
    x_aft_m: np.ndarray
    load_N: np.ndarray
    drag_N: np.ndarray
    moment_Nm: np.ndarray
    max_pressure_Pa: np.ndarray
    shear_fwd_N: np.ndarray
    shear_aft_N: np.ndarray
    decay_d: np.ndarray
    decay_d_aft: np.ndarray
    wavenumber_fwd: np.ndarray
    wavenumber_aft: np.ndarray
    critical_speed_mps: np.ndarray
    Omega: np.ndarray
    WA: np.ndarray
    CWA: np.ndarray
    KA: np.ndarray
    PA: np.ndarray
    alpha2: np.ndarray
    c_bar: np.ndarray
    flags: np.ndarray

    def as_dict(self):
        """Return {field: array} in ``SOLUTION_FIELDS`` order."""
        return {name: getattr(self, name) for name in SOLUTION_FIELDS}


def loss_coefficient(tire, loss, omega_rad_s, CWA):
    """
    Return a shipped law's one loss coefficient: Eq. 22's viscous CWA or Eq. 63's g·KA.

    The model itself asks the law (``LossLaw.coefficients``); this stays for callers of the
    two one-coefficient laws.
    """
    law = loss_registry.law_for(tire, loss)
    return law.coefficients(np.asarray(omega_rad_s), {'CWA': CWA})[0]


def contact_onset_cos_theta0(tire, WA, PA, loss_coeff, loss, side=1):
    """
    Cos θ0 at which the patch appears on the forward side: Pθ(0+) = 0 (Eq. 22, Eq. 24).

    At θ = 0, z̄ = cos θ0 - 1, z̄'' = cos θ0, z̄'''' = 5 cos θ0 and z̄' = 0, so Pθ(0+) is linear
    in cos θ0. The loss law adds L·(1 - cos θ0) there (``LossLaw.axle_coefficient``: g·KA for
    the structural law, 0 for the viscous one). Contact needs cos θ0 below the returned value
    (>= 1: contact at any deflection). ``loss_coeff``: the law's coefficients (one array for
    a one-coefficient law). ``side`` -1: the aft side's onset, where the law's term subtracts.
    """
    KA = tire.KA
    law = contact_patch.patch_law(loss)
    coeffs = loss_coeff if isinstance(loss_coeff, tuple) else (loss_coeff,)
    extra = law.axle_coefficient(coeffs)
    if side != 1:
        extra = side * extra
    return (1.0 + KA + WA * PA / (1.0 + KA) + extra) / (8.0 + KA + extra)


def virtual_onset_cos_theta0(tire, WA, PA, CWA, loss=VISCOUS):
    """
    Cos θ0 at which Pθ first gets a positive value ahead of θ = 0 (viscous law).

    With Eqs. 24-27 every z̄ term of Eq. 22 is cos θ0 times a function of θ, except the -1 of
    Eq. 24, so Pθ(θ) = N - cos θ0·G(θ) with N = 1 + KA + WA·PA/(1 + KA) and G(θ) = N - Pθ(θ)
    at cos θ0 = 1. G(0) = 8 + KA gives the onset (``contact_onset_cos_theta0``); the damping
    term -CWA·z̄' tilts G so that its minimum G_min lies ahead of θ = 0, below G(0). Above the
    onset the edges are the two roots of G(θ) = N/cos θ0 either side of that minimum, so they
    grow like c1·sqrt(H - H_v) ± c2 with H_v where N/cos θ0 = G_min: returned as N/G_min
    (<= the onset's cos θ0; > 1 means H_v < 0). The lookup table's sqrt coordinate starts at
    H_v, which makes the edges near-linear in it right from the onset. Any law whose damping
    term is proportional to cos θ0 (``LossLaw.shape_proportional``) has the same form: pass
    it as ``loss`` and its coefficients as ``CWA`` (one array for one coefficient).
    """
    KA = np.broadcast_to(np.asarray(tire.KA, dtype=float), np.shape(WA))
    N = 1.0 + KA + WA * PA / (1.0 + KA)
    coeffs = CWA if isinstance(CWA, tuple) else (CWA,)
    one = np.ones(np.broadcast(WA, PA, *coeffs).shape)
    # max over θ of Pθ at cos θ0 = 1; G is unimodal over [0, 0.8] (its sec θ terms dominate).
    peak = contact_patch.max_side_pressure(0.8 * one, 1.0, one, WA, KA,
                                           contact_patch.static_offset(WA, KA, PA), CWA, loss)
    return N / (N - peak)


def structural_kink_cos_theta0(WA, KA, PA):
    """
    Cos θ0 at which the structural law's patch edges pass θ = θ0 (both sides at once).

    The loss pressure g·KA·|z̄| (Eq. 63) has a kink where z̄ = 0, at θ = θ0 (Eq. 24), so the
    edges, and load and drag with them, bend where an edge crosses θ0. There z̄ = 0 and
    cos θ0/cos θ = 1, so Eq. 63 (Eq. 22 with the structural loss term, which vanishes with z̄)
    with Eqs. 26-27 leaves, with S = sec² θ0,
    Pθ(θ0) = WA·(1 + PA/(1 + KA)) - (24S² - 20S + 1) - (2 + WA)·(2S - 1), the same on both
    sides: the edges sit at θ0 where 24S² + (2WA - 16)·S - (1 + WA + WA·(1 + PA/(1 + KA))) = 0.
    Returns 1/sqrt(S) of its positive root; > 1 (no crossing at any H >= 0) exactly where the
    forward onset is at H > 0 (N < 8 + KA, see ``virtual_onset_cos_theta0``).
    """
    offset = contact_patch.static_offset(WA, KA, PA)
    b = 2.0 * WA - 16.0
    S = (-b + np.sqrt(b * b + 96.0 * (1.0 + WA + offset))) / 48.0
    return 1.0 / np.sqrt(S)


def contact_onset_deflection(tire, omega_rad_s, pressure_Pa, loss=None):
    """Return the smallest deflection H [m] with a patch at (Ω, p0); 0: any deflection has one."""
    law = loss_registry.law_for(tire, loss)
    omega = np.abs(omega_rad_s)
    groups = dimensionless_groups(tire, omega, pressure_Pa)
    coeffs = law.coefficients(omega, groups)
    c_on = contact_onset_cos_theta0(tire, groups['WA'], groups['PA'], coeffs, law)
    return tire.outer_radius_m * (1.0 - np.minimum(c_on, 1.0))


def solve(tire: Tire, omega_rad_s: ArrayLike, deflection_m: ArrayLike,
          pressure_Pa: ArrayLike | None = None, *, loss: str | LossLaw | None = None,
          include_shear: bool = False, below_flat: bool = False) -> Solution:
    """
    Solve the report's model at operating points.

    Parameters
    ----------
    tire : Tire
        Shell constants.
    omega_rad_s : array_like
        Wheel angular speed Ω [rad/s]; V = Ω·a0. Negative values are solved as |Ω| and flagged.
    deflection_m : array_like
        Tire deflection H [m] against the plane, H = a0·(1 - cos θ0).
    pressure_Pa : array_like, optional
        Inflation pressure p0 [Pa]; default the tire's.
    loss : str or LossLaw, optional
        Loss law (``model.loss_laws``): ``'viscous'`` (sections III-VI), ``'structural'``
        (hysteresis, section VII), ``'combined'`` (both), a plug-in's registered name
        (``model.loss_registry``) or a ``LossLaw``; default the tire file's ``loss.law``
        (viscous when it names none). The lookup table also solves a kinked law's branches
        (``law.branch('inner')``, or ``'structural_inner'`` / ``'structural_outer'``): |z̄|
        replaced by -z̄ / +z̄ at every θ, whose edges are the law's inside and outside the θ0
        crossing. A law that raises or returns NaN/Inf at a point flags it LOSS_LAW_FAILED
        (NaN outputs); an unknown law or wrong parameters raise ``LossLawError``.
    include_shear : bool
        Add the edge shear mismatch Q_F, Q_A (Eqs. 49-52) to load and moment (Eq. 53). The
        report leaves them out (end of section V); they are reported either way.
    below_flat : bool
        Also solve H < 0 (otherwise INPUT_INVALID) as cos θ0 = 1 - H/a0 > 1: Eq. 24 with the
        shell pressed less than flat, where the spinning, inflated shell has grown past a0 and
        the patch exists at some H < 0 (θ0 is then reported NaN). cos θ0 enters every equation
        only through Eqs. 24-27, so the lookup table starts its rows at such a negative onset.

    Returns
    -------
    Solution

    """
    law = loss_registry.law_for(tire, loss)
    if pressure_Pa is None:
        pressure_Pa = tire.inflation_pressure_Pa
    omega_in, H_in, p_in = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (omega_rad_s, deflection_m, pressure_Pa)))
    if type(law) in SHIPPED.values():
        return _solve(tire, law, omega_in, H_in, p_in, include_shear, below_flat)
    # A plug-in: an exception of its own fails the points it was raised for, not the vector.
    guarded = _Guarded(law)
    try:
        return _solve(tire, guarded, omega_in, H_in, p_in, include_shear, below_flat)
    except _LawRaised:
        pass
    points = [np.ravel(x) for x in (omega_in, H_in, p_in)]
    each = []
    for k in range(points[0].size):
        o_k, h_k, p_k = (x[k:k + 1] for x in points)
        try:
            each.append(_solve(tire, guarded, o_k, h_k, p_k, include_shear, below_flat))
        except _LawRaised:
            each.append(_failed_point(tire, o_k, h_k, p_k))
    return Solution(**{name: np.concatenate([getattr(one, name) for one in each])
                       .reshape(omega_in.shape) for name in SOLUTION_FIELDS})


class _LawRaised(Exception):
    """A plug-in law raised inside ``_solve`` (the points are then solved one by one)."""


class _Guarded(LossLaw):
    """A plug-in law whose exceptions become ``_LawRaised`` (its attributes are the law's)."""

    def __init__(self, law):
        self.law = law
        for attr in ('name', 'jumps_at_rest', 'kinked', 'needs_slope', 'shape_proportional',
                     'tire', 'branch_name', 'parameters'):
            setattr(self, attr, getattr(law, attr, None))

    def _call(self, method, *args):
        try:
            return getattr(self.law, method)(*args)
        except Exception as exc:
            raise _LawRaised(f'{self.law.name}.{method}: {type(exc).__name__}: {exc}') from exc

    def coefficients(self, omega_rad_s, groups):
        coeffs = self._call('coefficients', omega_rad_s, groups)
        return tuple(np.broadcast_to(np.asarray(c, dtype=float), np.shape(omega_rad_s))
                     for c in coeffs)

    def patch_term(self, coeffs, z0, z1, side, z2=None):
        if z2 is None:
            return self._call('patch_term', coeffs, z0, z1, side)
        return self._call('patch_term', coeffs, z0, z1, side, z2)

    def free_CWA(self, WA, KA, coeffs):
        return self._call('free_CWA', WA, KA, coeffs)

    def axle_coefficient(self, coeffs):
        return self._call('axle_coefficient', coeffs)


def _failed_point(tire, omega, H, p):
    """Return the ``Solution`` of points a loss law failed at: NaN, LOSS_LAW_FAILED."""
    nan = np.full(omega.shape, np.nan)
    values = {name: nan.copy() for name in SOLUTION_FIELDS}
    values.update(omega_rad_s=omega.copy(), deflection_m=H.copy(), pressure_Pa=p.copy(),
                  KA=np.full(omega.shape, float(tire.KA)),
                  alpha2=np.full(omega.shape, tire.alpha2),
                  c_bar=np.full(omega.shape, tire.viscous_c_bar),
                  flags=np.full(omega.shape, int(Flag.LOSS_LAW_FAILED), dtype=np.int64))
    return Solution(**values)


def _finite(arrays):
    """Return True where every array of ``arrays`` is finite (one broadcast shape)."""
    ok = True
    for array in arrays:
        ok = ok & np.isfinite(array)
    return ok


def _solve(tire, law, omega_in, H_in, p_in, include_shear, below_flat):
    """``solve`` once the law and the broadcast inputs are known (see there)."""
    checked = isinstance(law, _Guarded)
    shape = omega_in.shape
    flags = np.zeros(shape, dtype=np.int64)

    with np.errstate(invalid='ignore'):
        theta0_in = np.arccos(np.clip(1.0 - H_in / tire.outer_radius_m, -1.0, 1.0))
        below = (H_in < 0.0) & bool(below_flat)
        invalid = (~np.isfinite(omega_in) | ~np.isfinite(H_in) | ~np.isfinite(p_in)
                   | ((H_in < 0.0) & ~below) | (p_in < 0.0) | ~(theta0_in <= MAX_THETA0)
                   | (np.abs(omega_in) * tire.outer_radius_m > tire.max_speed_mps)
                   | (p_in > tire.max_pressure_Pa))
    flags |= np.where(invalid, int(Flag.INPUT_INVALID), 0)
    flags |= np.where(~invalid & (omega_in < 0.0), int(Flag.REVERSED_ROTATION), 0)
    # Solve the invalid points at a harmless stand-in and blank them at the end.
    omega = np.where(invalid, 0.0, np.abs(omega_in))
    p0 = np.where(invalid, 0.0, p_in)
    theta0 = np.where(invalid, 0.0, theta0_in)
    cos0 = np.cos(theta0)
    if below_flat:
        cos0 = np.where(below & ~invalid, 1.0 - H_in / tire.outer_radius_m, cos0)
        theta0 = np.where(below, np.nan, theta0)

    groups = dimensionless_groups(tire, omega, p0)
    WA, PA = groups['WA'], groups['PA']
    KA = np.full(shape, float(tire.KA))
    offset = contact_patch.static_offset(WA, KA, PA)
    coeff = law.coefficients(omega, groups)
    if checked:
        # A law's NaN/Inf fails that point: solved at a zero loss stand-in, then blanked.
        failed = ~invalid & ~_finite(coeff)
        coeff = tuple(np.where(failed, 0.0, c) for c in coeff)

    # Patch edges: first zeros of Pθ on each side (section IV).
    fwd, found_f = contact_patch.find_edges(cos0, WA, KA, offset, coeff, law, +1.0)
    aft, found_a = contact_patch.find_edges(cos0, WA, KA, offset, coeff, law, -1.0)
    flags |= np.where(~(found_f & found_a), int(Flag.EDGE_NOT_FOUND), 0)
    no_contact = (fwd == 0.0) & (aft == 0.0)
    flags |= np.where(no_contact, int(Flag.NO_CONTACT), 0)

    # Contact pressure p = p0 + Pθ·E·h·α²/a (DESIGN.md); none on the ground without contact.
    scale = tire.shell_pressure_scale_Pa
    peak_f = contact_patch.max_side_pressure(fwd, +1.0, cos0, WA, KA, offset, coeff, law)
    peak_a = contact_patch.max_side_pressure(aft, -1.0, cos0, WA, KA, offset, coeff, law)
    max_pressure = np.where(no_contact, 0.0, p0 + scale * np.maximum(peak_f, peak_a))

    # Free region (section V): the law's viscous CWA, or its equivalent there (Eq. 64), which
    # may differ fore and aft.
    cwa_f, cwa_a = law.free_CWA(WA, KA, coeff)
    if cwa_a is cwa_f:
        y_f, b_f_sq, b_a_sq = free_wave.wave_numbers_squared(WA, KA, cwa_f)
        y_a = y_f
    else:
        y_f, b_f_sq, _ = free_wave.wave_numbers_squared(WA, KA, cwa_f)
        y_a, _, b_a_sq = free_wave.wave_numbers_squared(WA, KA, cwa_a)
    if checked:
        cwa_f, cwa_a = (np.broadcast_to(np.asarray(c, dtype=float), shape) for c in (cwa_f, cwa_a))
        ends = [contact_patch.side_pressure(np.where(np.isfinite(u), u, 0.0), side, cos0, WA, KA,
                                            offset, coeff, law)
                for u, side in ((np.zeros(shape), 1.0), (np.zeros(shape), -1.0), (fwd, 1.0),
                                (aft, -1.0))]
        failed |= ~invalid & ~_finite([cwa_f, cwa_a, peak_f, peak_a] + ends)
        invalid = invalid | failed
    d_f, d_a = np.sqrt(y_f), np.sqrt(y_a)
    b_f, b_a = np.sqrt(np.maximum(b_f_sq, 0.0)), np.sqrt(np.maximum(b_a_sq, 0.0))
    flags |= np.where((b_f_sq < 0.0) | (b_a_sq < 0.0), int(Flag.OVERDAMPED_WAVE), 0)

    wa_crit = free_wave.critical_WA(KA)
    critical_speed = omega_from_WA(tire, wa_crit) * tire.outer_radius_m
    speed = omega * tire.outer_radius_m
    past = WA > wa_crit
    near = ~past & (speed >= tire.near_critical_fraction * critical_speed)
    flags |= np.where(past, int(Flag.PAST_CRITICAL_SPEED), 0)
    flags |= np.where(near, int(Flag.NEAR_CRITICAL_SPEED), 0)
    with np.errstate(invalid='ignore'):
        weak = ~(np.exp(-np.pi * np.minimum(d_f, d_a)) <= tire.weak_decay_threshold)
    flags |= np.where(weak, int(Flag.WEAK_WAVE_DECAY), 0)
    flags |= np.where(1.0 + KA - WA <= 0.0, int(Flag.SHELL_UNSTABLE), 0)

    # Shear mismatch at the edges, Eqs. 46, 49-52, the free shell on the patch's datum.
    z_p = free_wave.inflated_particular_solution(WA, KA, PA)
    shear_f = _edge_shear(tire, fwd, cos0, d_f, b_f, z_p)
    shear_a = _edge_shear(tire, aft, cos0, d_a, b_a, z_p)
    shear_f = np.where(no_contact, 0.0, shear_f)
    shear_a = np.where(no_contact, 0.0, shear_a)

    # Load and moment about the axle, Eq. 53; drag = moment / axle height.
    a, bw = tire.structural_radius_m, tire.width_m
    load = p0 * a * bw * (fwd + aft)
    moment = 0.5 * p0 * a * a * bw * (fwd**2 - aft**2)
    if include_shear:
        load = load + shear_f + shear_a
        moment = moment + a * (shear_f * fwd - shear_a * aft)
    axle_height = tire.outer_radius_m * cos0
    drag = moment / axle_height
    x_fwd = axle_height * np.tan(fwd)
    x_aft = -axle_height * np.tan(aft)

    def blank(values):
        return np.where(invalid, np.nan, values)

    if checked:
        flags = np.where(failed, int(Flag.LOSS_LAW_FAILED), flags)

    full = np.broadcast_to
    return Solution(
        omega_rad_s=np.where(invalid, omega_in, omega),
        speed_mps=blank(speed),
        deflection_m=H_in.copy(),
        pressure_Pa=p_in.copy(),
        theta0=blank(theta0),
        theta_fwd=blank(fwd), theta_aft=blank(aft),
        x_fwd_m=blank(x_fwd), x_aft_m=blank(x_aft),
        load_N=blank(load), drag_N=blank(drag), moment_Nm=blank(moment),
        max_pressure_Pa=blank(max_pressure),
        shear_fwd_N=blank(shear_f), shear_aft_N=blank(shear_a),
        decay_d=blank(d_f), decay_d_aft=blank(d_a),
        wavenumber_fwd=blank(b_f), wavenumber_aft=blank(b_a),
        critical_speed_mps=full(critical_speed, shape).copy(),
        Omega=blank(groups['Omega']), WA=blank(WA), CWA=blank(cwa_f),
        KA=KA, PA=blank(PA),
        alpha2=np.full(shape, tire.alpha2), c_bar=np.full(shape, tire.viscous_c_bar),
        flags=flags,
    )


def _edge_shear(tire, edge, cos0, d, b, z_p):
    """Shear mismatch Q at one edge [N] (Eq. 52): free z''' minus the patch's outward z̄'''."""
    S, K = free_wave.edge_constants(edge, cos0, d, b, z_p)
    free = free_wave.free_third_derivative_at_edge(d, b, S, K)
    _, _, _, patch3, _, _ = contact_patch.plane_shape(edge, cos0)
    return tire.shear_scale_N * (free - patch3)
