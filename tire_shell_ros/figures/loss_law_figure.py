"""
Drag against speed under the three shipped loss laws: viscous, structural and both at once.

Beside the report's Figs. 7 (viscous) and 13 (structural): the combined law
(``model.loss_laws.CombinedLaw``, both coefficients from the tire file) at the same setting,
24 psi and θ0 = 0.375. Pure numbers from ``solve``; ``series`` turns them into the figure
(``series.loss_law_figure``), ``render`` draws it. A law that jumps at rest (structural,
combined: Eq. 56's loss is on at every Ω > 0) has its 0 mph sample at the rolling limit and its
state at rest as a separate point, as Figs. 11-15 have.
"""

import numpy as np

from tire_shell_ros.model import COMBINED, law_for, solve, STRUCTURAL, VISCOUS
from tire_shell_ros.model.flags import any_flag, Flag
from tire_shell_ros.model.groups import deflection_from_theta0

KEY = 'fig17_drag_loss_laws'
NUMBER = 17
LAWS = (VISCOUS, STRUCTURAL, COMBINED)
PRESSURE_PSI = 24.0


def drag_curves(tires, speeds_mph, *, theta0, rolling_limit_rad_s, mph_mps, psi_pa, lbf_n):
    """
    Return {(tire name, law): (drag [lbf], past critical, drag at rest [lbf] or None)}.

    The three shipped laws for every tire, and a tire file's own law (``loss.law``) too.

    Parameters
    ----------
    tires : list of Tire
        The tires (each solved with its own constants).
    speeds_mph : ndarray
        Speed samples [mph].
    theta0 : float
        Deflection as θ0 [rad], H = a0·(1 - cos θ0).
    rolling_limit_rad_s : float
        Ω of the 0 mph sample of a law that jumps at rest [rad/s].
    mph_mps, psi_pa, lbf_n : float
        Unit factors (m/s per mph, Pa per psi, N per lbf).

    """
    out = {}
    for tire in tires:
        H = float(deflection_from_theta0(tire, theta0))
        p0 = PRESSURE_PSI * psi_pa
        omega = np.asarray(speeds_mph, dtype=float) * mph_mps / tire.outer_radius_m
        # A tire file naming a law of its own (a plug-in) adds its curve to the three.
        own = (tire.loss_law,) if tire.loss_law and tire.loss_law not in LAWS else ()
        for name in LAWS + own:
            law = law_for(tire, name)
            rest = None
            if law.jumps_at_rest:
                omega_l = np.where(omega > 0.0, omega, rolling_limit_rad_s)
                rest = float(solve(tire, 0.0, H, p0, loss=law).drag_N) / lbf_n
            else:
                omega_l = omega
            sol = solve(tire, omega_l, H, p0, loss=law)
            out[(tire.name, name)] = (sol.drag_N / lbf_n,
                                      any_flag(sol.flags, Flag.PAST_CRITICAL_SPEED), rest)
    return out
