"""
An example loss law: viscous damping whose coefficient grows with forward speed.

c̄(V) = c̄0·(1 + k·V), c̄0 the tire file's ``loss.viscous_c_bar`` (Eq. 16) and k its
``loss.speed_coefficient_s_m`` [s/m]. Everything else is the viscous law's: the damping
pressure CWA·z̄' in the patch (Eq. 22), the same CWA in the free region (Eq. 38), so only
``c_bar`` is overridden. Registered as ``speed_viscous`` (pyproject.toml).
"""

import numpy as np

from tire_shell_ros.model.loss_laws import LossLawError, ViscousLaw


class SpeedViscousLaw(ViscousLaw):
    """Viscous damping c̄(V) = c̄0·(1 + k·V); k in [0, 1] s/m from the tire file."""

    PARAMETERS = {'speed_coefficient_s_m': (0.0, 1.0)}

    def check(self):
        """Refuse a tire whose c̄ would be zero: the law then is no loss at all."""
        if not self.tire.viscous_c_bar > 0.0:
            raise LossLawError('speed_viscous needs loss.viscous_c_bar > 0')

    def c_bar(self, speed_mps):
        """Return c̄ at forward speeds V [m/s] (arrays): c̄0·(1 + k·V)."""
        k = self.parameters['speed_coefficient_s_m']
        return self.tire.viscous_c_bar * (1.0 + k * np.asarray(speed_mps, dtype=float))
