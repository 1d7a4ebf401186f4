"""
Every series of the report's Figures 5-15 (and a standing-wave figure), as plain arrays.

Pure: the model in, numbers out; no matplotlib and no files. ``render`` draws what this module
computes and ``build`` writes it, so a test can check the plotted numbers against ``solve()``
without drawing anything.

The report's setting (sections VI and VII): the two 7.50x14 tires, a fixed deflection
θ0 = 0.375 (H = a0·(1 - cos θ0)), 0-120 mph with Ω = V/a0, inflation 24 and 40 psi for the
viscous law and 24 psi for the structural law. Values are in the report's units (mph, lbf,
psi, in); each figure names the factor to SI for its secondary axes.
"""

import dataclasses

import numpy as np

from tire_shell_ros.figures import loss_law_figure
from tire_shell_ros.model import free_wave, profiles, solve, STRUCTURAL, VISCOUS
from tire_shell_ros.model.flags import any_flag, Flag
from tire_shell_ros.model.groups import deflection_from_theta0
from tire_shell_ros.model.units import INCH_m, LBF_N, MPH_mps, PSI_Pa

THETA0 = 0.375                    # the report's deflection for Figs. 5-15 [rad]
SPEED_MAX_MPH = 120.0             # the report's speed range is 0-120 mph
VISCOUS_PRESSURES_PSI = (24.0, 40.0)
STRUCTURAL_PRESSURES_PSI = (24.0,)
PROFILE_SPEEDS_MPH = (0.0, 100.0)  # Figs. 9 and 15
WAVE_SPEEDS_MPH = (40.0, 100.0)    # the standing-wave figure
WAVE_PRESSURE_PSI = 24.0
# The structural loss is rate independent, so every rolling speed has the full loss and rest
# has none (Eq. 56): the curves jump at 0 mph. A curve's 0 mph point is the rolling limit,
# solved at this angular speed; the state at rest is a separate one-point series.
ROLLING_LIMIT_RAD_S = 1e-6
# Where the aft half of a pressure profile stops: the left-hand limit at θ = 0 [rad].
AFT_OF_CENTER_RAD = 1e-12
DEFAULT_POINTS = 61               # speed samples over 0-120 mph (every 2 mph)
MIN_POINTS = 3
# Every 0.1 mph, about a minute of solving; 10^8 points took all the memory there was.
MAX_POINTS = 1201

SPEED_AXIS = ('speed [mph]', 'mph', ('m/s', MPH_mps))
# Figs. 5 and 11 draw both edges: θ_F ahead of the axle and -θ_A behind it.
EDGES = (('theta_F', lambda s: s.theta_fwd), ('-theta_A', lambda s: -s.theta_aft))


@dataclasses.dataclass(frozen=True)
class Series:
    """
    One plotted curve: ``x`` and ``y`` in the figure's units.

    ``color_key`` and ``dash_key`` name the groups a renderer should tell apart by color and
    by line style; ``marker_only`` marks a series drawn as points (the structural law's state
    at rest); ``reference`` a thin guide line (e.g. the free shell's level z_p);
    ``past_critical`` is True where the model flags PAST_CRITICAL_SPEED.
    """

    name: str
    label: str
    x: np.ndarray
    y: np.ndarray
    color_key: str
    dash_key: str = ''
    panel: int = 0
    marker_only: bool = False
    past_critical: np.ndarray = None
    reference: bool = False


@dataclasses.dataclass(frozen=True)
class FigureData:
    """
    One figure: axes, units, series, critical speeds and the past-critical spans.

    ``x_si``/``y_si`` are (unit, factor) with value_SI = factor · value, for secondary axes.
    ``critical_mph`` maps a tire name to its critical speed; ``past_critical_mph`` maps it to
    the (start, end) of the speed range its points are flagged past critical; ``tire_labels``
    maps it to the legend's short name.
    """

    key: str
    number: int
    title: str
    loss: str
    note: str
    x_label: str
    x_unit: str
    y_label: str
    y_unit: str
    series: list
    x_si: tuple = None
    y_si: tuple = None
    panel_titles: tuple = ()
    critical_mph: dict = dataclasses.field(default_factory=dict)
    past_critical_mph: dict = dataclasses.field(default_factory=dict)
    tire_labels: dict = dataclasses.field(default_factory=dict)
    legend_columns: int = 1


REPORT_TIRE_WORDS = {'bias_ply_7.50x14': 'bias ply', 'belted_7.50x14': 'belted'}
# The fitted tires of config/observations/report.yaml: '<report tire>_report_fit'.
REPORT_FIT_SUFFIX = '_report_fit'


def tire_label(tire):
    """
    Short legend name: 'bias ply, KA 350' for the report's tires, else the tire's name.

    The report-fit tires are 'bias ply (report fit), KA 350'.
    """
    base = tire.name.removesuffix(REPORT_FIT_SUFFIX)
    kind = REPORT_TIRE_WORDS.get(base)
    if kind is None:
        return f'{tire.name}, KA {tire.KA:g}'
    fitted = ' (report fit)' if base != tire.name else ''
    return f'{kind}{fitted}, KA {tire.KA:g}'


def speeds_mph(points):
    """Return the speed samples, 0 to ``SPEED_MAX_MPH`` inclusive [mph]."""
    return np.linspace(0.0, SPEED_MAX_MPH, int(points))


def deflection_m(tire):
    """Return the figures' deflection H = a0·(1 - cos θ0) [m] (Fig. 4)."""
    return float(deflection_from_theta0(tire, THETA0))


def omega_rad_s(tire, speed_mph):
    """Wheel angular speed Ω = V/a0 [rad/s] for a forward speed in mph (Eq. 54)."""
    return np.asarray(speed_mph, dtype=float) * MPH_mps / tire.outer_radius_m


def _loss_note(tire, loss):
    if loss == VISCOUS:
        return f'viscous loss law, c̄ = {tire.viscous_c_bar:g} (Eq. 55)'
    return f'structural loss law, g = {tire.structural_g:g} (Eq. 56, ours)'


def _note(tires, loss, extra=''):
    deflections_mm = sorted({round(deflection_m(t) * 1e3, 1) for t in tires})
    h_text = ', '.join(f'{h:g}' for h in deflections_mm)
    text = f'{_loss_note(tires[0], loss)}; θ0 = {THETA0:g} rad (H = {h_text} mm)'
    return text + (f'; {extra}' if extra else '')


def sweep(tire, loss, pressure_psi, points):
    """
    Solve one tire over the speed range at θ0 and one inflation pressure.

    Returns
    -------
    speed_mph : ndarray
        The speed samples [mph].
    rolling : Solution
        The model at each speed; for the structural law the 0 mph sample is the rolling limit
        (Ω = ``ROLLING_LIMIT_RAD_S``), not rest.
    rest : Solution or None
        The structural law's state at rest (no loss), None for the viscous law (continuous).

    """
    v = speeds_mph(points)
    omega = omega_rad_s(tire, v)
    rest = None
    if loss == STRUCTURAL:
        omega = np.where(v > 0.0, omega, ROLLING_LIMIT_RAD_S)
        rest = solve(tire, 0.0, deflection_m(tire), pressure_psi * PSI_Pa, loss=loss)
    rolling = solve(tire, omega, deflection_m(tire), pressure_psi * PSI_Pa, loss=loss)
    return v, rolling, rest


def _past(sol):
    return any_flag(sol.flags, Flag.PAST_CRITICAL_SPEED)


def _critical(tires):
    """Critical speed per tire name [mph]: the tire's alone, not the load's (Eq. 38, CWA = 0)."""
    return {t.name: float(solve(t, 0.0, deflection_m(t)).critical_speed_mps) / MPH_mps
            for t in tires}


def _labels(tires):
    return {t.name: tire_label(t) for t in tires}


def _past_spans(tires, sweeps):
    """Speed range flagged past critical, per tire: (critical speed, last flagged speed)."""
    spans = {}
    critical = _critical(tires)
    for (tire, _p), (v, sol, _rest) in sweeps.items():
        past = _past(sol)
        if np.any(past):
            spans[tire.name] = (critical[tire.name], float(v[past].max()))
    return spans


def _speed_figure(key, number, title, tires, loss, sweeps, y_label, y_unit, y_si, quantities):
    """
    Build a figure of quantities against speed, one curve per (tire, pressure, quantity).

    ``quantities`` is a list of (suffix, function of Solution -> y array); an empty suffix
    means one quantity per (tire, pressure).
    """
    series = []
    for (tire, p_psi), (v, sol, rest) in sweeps.items():
        base = f'{tire.name} {p_psi:g} psi'
        label = f'{tire_label(tire)}, {p_psi:g} psi'
        for suffix, value in quantities:
            name = f'{base} {suffix}'.strip()
            series.append(Series(name=name, label=label, x=v.copy(), y=value(sol),
                                 color_key=tire.name, dash_key=f'{p_psi:g} psi',
                                 past_critical=_past(sol)))
            if rest is not None:
                series.append(Series(name=f'{name} at rest', label=f'{label}, at rest',
                                     x=np.zeros(1), y=np.atleast_1d(value(rest)),
                                     color_key=tire.name, dash_key=f'{p_psi:g} psi',
                                     marker_only=True, past_critical=np.zeros(1, bool)))
    extra = 'open markers: at rest (no loss)' if loss == STRUCTURAL else ''
    return FigureData(key=key, number=number, title=title, loss=loss,
                      note=_note(tires, loss, extra), x_label=SPEED_AXIS[0],
                      x_unit=SPEED_AXIS[1], x_si=SPEED_AXIS[2], y_label=y_label, y_unit=y_unit,
                      y_si=y_si, series=series, critical_mph=_critical(tires),
                      tire_labels=_labels(tires), past_critical_mph=_past_spans(tires, sweeps))


def _pressure_profile_figure(key, number, tires, loss, points):
    """
    Contact pressure against ground position at 0 and 100 mph, 24 psi (Figs. 9, 15).

    Each curve runs over the patch [-θ_A, θ_F] from ``profiles.contact_pressure`` and starts
    and ends with a zero-pressure point at the edges: the road carries no pressure outside the
    patch, so the report's near-rectangles close.
    """
    p_psi = STRUCTURAL_PRESSURES_PSI[0]
    series = []
    for tire in tires:
        H = deflection_m(tire)
        for v_mph in PROFILE_SPEEDS_MPH:
            omega = float(omega_rad_s(tire, v_mph))
            sol = solve(tire, omega, H, p_psi * PSI_Pa, loss=loss)
            # Each side ends at its own limit at θ = 0, so the structural law's jump there (its
            # loss term changes sign with the motion, Eq. 63) is drawn vertical, not sloped.
            n_side = max(int(points), 2)
            theta = np.concatenate([np.linspace(-float(sol.theta_aft), -AFT_OF_CENTER_RAD, n_side),
                                    np.linspace(0.0, float(sol.theta_fwd), n_side)])
            p_Pa, x_m = profiles.contact_pressure(tire, omega, H, p_psi * PSI_Pa, theta,
                                                  loss=loss)
            x_in = np.concatenate([x_m[:1], x_m, x_m[-1:]]) / INCH_m
            y_psi = np.concatenate([[0.0], p_Pa / PSI_Pa, [0.0]])
            state = 'at rest' if v_mph == 0.0 else f'{v_mph:g} mph'
            if _past(sol):
                state += ' (past critical)'
            series.append(Series(
                name=f'{tire.name} {v_mph:g} mph', label=f'{tire_label(tire)}, {state}',
                x=x_in, y=y_psi, color_key=tire.name, dash_key=f'{v_mph:g} mph',
                past_critical=np.full(x_in.shape, bool(_past(sol)))))
    title = 'Contact pressure vs. position for static and 100 mph conditions'
    return FigureData(key=key, number=number, title=title, loss=loss,
                      note=_note(tires, loss, f'{p_psi:g} psi; x forward of the axle'),
                      x_label='position along the road, x (forward +) [in]', x_unit='in',
                      x_si=('mm', INCH_m * 1e3), y_label='contact pressure [psi]',
                      y_unit='psi', y_si=('kPa', PSI_Pa * 1e-3), series=series,
                      critical_mph=_critical(tires), tire_labels=_labels(tires))


def _wave_figure(key, tires, points):
    """
    Radial deflection all around the tire at 40 and 100 mph (viscous law, 24 psi).

    ``profiles.radial_deflection`` times the shell radius a, over -π..π (the free solution
    has no meaning beyond the top of the wheel). One panel per tire.
    """
    n_theta = 8 * int(points) + 1
    theta = np.linspace(-np.pi, np.pi, n_theta)
    series = []
    titles = []
    for panel, tire in enumerate(tires):
        H = deflection_m(tire)
        critical = _critical([tire])[tire.name]
        titles.append(f'{tire_label(tire)} (critical speed {critical:.1f} mph)')
        for v_mph in WAVE_SPEEDS_MPH:
            omega = float(omega_rad_s(tire, v_mph))
            sol = solve(tire, omega, H, WAVE_PRESSURE_PSI * PSI_Pa, loss=VISCOUS)
            z = profiles.radial_deflection(tire, omega, H, WAVE_PRESSURE_PSI * PSI_Pa, theta,
                                           loss=VISCOUS)
            past = bool(_past(sol))
            state = ', past critical' if past else ''
            series.append(Series(
                name=f'{tire.name} {v_mph:g} mph', label=f'{v_mph:g} mph{state}',
                x=theta.copy(), y=z * tire.structural_radius_m / INCH_m,
                color_key=f'{v_mph:g} mph', panel=panel,
                past_critical=np.full(theta.shape, past)))
            # The level the free shell tends to far from the patch, on the patch's datum (the
            # inflated shell): its centrifugal growth (Eq. 30 less Eq. 20's inflation).
            z_p = float(free_wave.inflated_particular_solution(sol.WA, sol.KA, sol.PA))
            series.append(Series(
                name=f'{tire.name} {v_mph:g} mph z_p',
                label=f'{v_mph:g} mph, free level z_p·a (Eq. 30, inflated datum)',
                x=np.array([-np.pi, np.pi]), y=np.full(2, z_p * tire.structural_radius_m / INCH_m),
                color_key=f'{v_mph:g} mph', dash_key='z_p', panel=panel, reference=True,
                past_critical=np.full(2, past)))
    note = _note(tires, VISCOUS, f'{WAVE_PRESSURE_PSI:g} psi; θ > 0 ahead of the patch')
    return FigureData(key=key, number=16, title='Radial deflection around the tire',
                      loss=VISCOUS, note=note, x_label='angle from the axle vertical, θ [rad]',
                      x_unit='rad', y_label='radial deflection w = z·a [in]', y_unit='in',
                      y_si=('mm', INCH_m * 1e3), series=series, panel_titles=tuple(titles),
                      legend_columns=2,
                      critical_mph=_critical(tires), tire_labels=_labels(tires))


def viscous_figures(tires, points=DEFAULT_POINTS):
    """Figures 5-10: the viscous loss law (section VI)."""
    sweeps = {(t, p): sweep(t, VISCOUS, p, points) for t in tires for p in VISCOUS_PRESSURES_PSI}
    force = ('kN', LBF_N * 1e-3)
    pressure = ('kPa', PSI_Pa * 1e-3)
    figs = [
        _speed_figure('fig05_patch_viscous', 5, 'Contact patch position vs. velocity', tires,
                      VISCOUS, sweeps, 'patch edges θ_F (ahead, > 0) and −θ_A (behind) [rad]',
                      'rad', None, EDGES),
        _speed_figure('fig06_load_viscous', 6, 'Vertical load vs. velocity', tires, VISCOUS,
                      sweeps, 'vertical load [lbf]', 'lbf', force,
                      [('', lambda s: s.load_N / LBF_N)]),
        _speed_figure('fig07_drag_viscous', 7, 'Drag force vs. velocity', tires, VISCOUS,
                      sweeps, 'drag force at the axle [lbf]', 'lbf', force,
                      [('', lambda s: s.drag_N / LBF_N)]),
        _speed_figure('fig08_max_pressure_viscous', 8, 'Maximum contact pressure vs. velocity',
                      tires, VISCOUS, sweeps, 'maximum contact pressure [psi]', 'psi',
                      pressure, [('', lambda s: s.max_pressure_Pa / PSI_Pa)]),
        _pressure_profile_figure('fig09_pressure_viscous', 9, tires, VISCOUS, points),
        _wave_parameter_figure(tires, points),
    ]
    return figs


def _wave_parameter_figure(tires, points):
    """
    Fig. 10: d, b_A and b_F/10 (the report's one-tenth scale) against speed.

    Eqs. 38-40 do not depend on deflection or inflation, so one pressure (24 psi) serves.
    """
    p_psi = VISCOUS_PRESSURES_PSI[0]
    sweeps = {(t, p_psi): sweep(t, VISCOUS, p_psi, points) for t in tires}
    series = []
    quantities = (('d', 'd', lambda s: s.decay_d),
                  ('b_A', 'b_A', lambda s: s.wavenumber_aft),
                  ('b_F/10', 'b_F / 10', lambda s: s.wavenumber_fwd / 10.0))
    for (tire, _p), (v, sol, _rest) in sweeps.items():
        for name, label, value in quantities:
            series.append(Series(name=f'{tire.name} {name}', label=f'{label}, {tire_label(tire)}',
                                 x=v.copy(), y=value(sol), color_key=name, dash_key=tire.name,
                                 past_critical=_past(sol)))
    note = _note(tires, VISCOUS, 'independent of deflection and inflation')
    return FigureData(key='fig10_waves_viscous', number=10,
                      title='Damping factor and wave numbers vs. velocity', loss=VISCOUS,
                      note=note, x_label=SPEED_AXIS[0], x_unit=SPEED_AXIS[1], x_si=SPEED_AXIS[2],
                      y_label='d, b_A and b_F/10 [1/rad]', y_unit='1/rad', series=series,
                      critical_mph=_critical(tires), tire_labels=_labels(tires),
                      past_critical_mph=_past_spans(tires, sweeps))


def structural_figures(tires, points=DEFAULT_POINTS):
    """Figures 11-15: the structural loss law (section VII), 24 psi."""
    sweeps = {(t, p): sweep(t, STRUCTURAL, p, points)
              for t in tires for p in STRUCTURAL_PRESSURES_PSI}
    return [
        _speed_figure('fig11_patch_structural', 11, 'Contact patch position vs. velocity', tires,
                      STRUCTURAL, sweeps,
                      'patch edges θ_F (ahead, > 0) and −θ_A (behind) [rad]', 'rad', None,
                      EDGES),
        _speed_figure('fig12_load_structural', 12, 'Vertical load vs. velocity', tires,
                      STRUCTURAL, sweeps, 'vertical load [lbf]', 'lbf', ('kN', LBF_N * 1e-3),
                      [('', lambda s: s.load_N / LBF_N)]),
        _speed_figure('fig13_drag_structural', 13, 'Drag force vs. velocity', tires, STRUCTURAL,
                      sweeps, 'drag force at the axle [lbf]', 'lbf', ('kN', LBF_N * 1e-3),
                      [('', lambda s: s.drag_N / LBF_N)]),
        _speed_figure('fig14_max_pressure_structural', 14,
                      'Maximum contact pressure vs. velocity', tires, STRUCTURAL, sweeps,
                      'maximum contact pressure [psi]', 'psi', ('kPa', PSI_Pa * 1e-3),
                      [('', lambda s: s.max_pressure_Pa / PSI_Pa)]),
        _pressure_profile_figure('fig15_pressure_structural', 15, tires, STRUCTURAL, points),
    ]


def all_figures(tires, points=DEFAULT_POINTS):
    """Every figure, in file order: Figs. 5-15 of the report, then the standing waves (16)."""
    if int(points) < MIN_POINTS:
        raise ValueError(f'points must be at least {MIN_POINTS}, got {points}')
    if int(points) > MAX_POINTS:
        raise ValueError(f'points must be at most {MAX_POINTS}, got {points}')
    tires = list(tires)
    return (viscous_figures(tires, points) + structural_figures(tires, points)
            + [_wave_figure('fig16_standing_wave', tires, points),
               loss_law_figure_data(tires, points)])


def loss_law_figure_data(tires, points=DEFAULT_POINTS):
    """Fig. 17 (ours): drag vs. speed under the viscous, structural and combined laws."""
    v = speeds_mph(points)
    curves = loss_law_figure.drag_curves(
        tires, v, theta0=THETA0, rolling_limit_rad_s=ROLLING_LIMIT_RAD_S, mph_mps=MPH_mps,
        psi_pa=PSI_Pa, lbf_n=LBF_N)
    series = []
    for (name, law), (drag, past, rest) in curves.items():
        tire = next(t for t in tires if t.name == name)
        label = f'{tire_label(tire)}, {law}'
        series.append(Series(name=f'{name} {law}', label=label, x=v.copy(), y=drag,
                             color_key=name, dash_key=law, past_critical=past))
        if rest is not None:
            series.append(Series(name=f'{name} {law} at rest', label=f'{label}, at rest',
                                 x=np.zeros(1), y=np.array([rest]), color_key=name,
                                 dash_key=law, marker_only=True, past_critical=np.zeros(1, bool)))
    t0 = tires[0]
    note = (f'viscous c̄ = {t0.viscous_c_bar:g}, structural g = {t0.structural_g:g}, combined: '
            f'both; {loss_law_figure.PRESSURE_PSI:g} psi, θ0 = {THETA0:g} rad; open markers: '
            'at rest')
    return FigureData(key=loss_law_figure.KEY, number=loss_law_figure.NUMBER,
                      title='Drag force vs. velocity, three loss laws', loss='combined',
                      note=note, x_label=SPEED_AXIS[0], x_unit=SPEED_AXIS[1], x_si=SPEED_AXIS[2],
                      y_label='drag force at the axle [lbf]', y_unit='lbf',
                      y_si=('kN', LBF_N * 1e-3), series=series, legend_columns=2,
                      critical_mph=_critical(tires), tire_labels=_labels(tires))


CSV_HEADER = ('figure', 'series', 'x', 'x_unit', 'y', 'y_unit')


def csv_rows(figures):
    """Yield the long-format rows (figure, series, x, x_unit, y, y_unit) of every series."""
    for fig in figures:
        for s in fig.series:
            for x, y in zip(s.x, s.y):
                yield fig.key, s.name, float(x), fig.x_unit, float(y), fig.y_unit
