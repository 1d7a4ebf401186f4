"""
A tire's constants in SI and the derived shell quantities of Eqs. 12-18.

These do not depend on the operating point.

Only plain numbers live here; reading YAML is ``tire_shell_ros.tire_file``'s job.
"""

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class Tire:
    """
    Elastically supported cylindrical shell standing in for a tire (section VI, Eq. 53 list).

    Attributes
    ----------
    name : str
        Identifier, e.g. ``bias_ply_7.50x14``.
    density_kg_m3 : float
        Shell material density ρ [kg/m³].
    youngs_modulus_Pa : float
        Shell Young's modulus E [Pa].
    structural_radius_m : float
        a, radius to the mid-line of the shell [m].
    outer_radius_m : float
        a0, undeformed outside radius [m]; forward speed V = Ω·a0.
    thickness_m : float
        h, shell thickness [m].
    width_m : float
        b_w, shell (tread) width [m].
    KA : float
        Dimensionless foundation modulus k̄/α² (Eq. 18); 350 bias ply, 190 belted (section IV).
    viscous_c_bar : float
        Dimensionless viscous damping c̄ = a·c·c1/(E·h) (Eq. 16); the report uses 0.13 (Eq. 55).
    structural_g : float
        Structural damping constant g (Eq. 56); the report gives no value, see the tire YAML.
    inflation_pressure_Pa : float
        Default inflation pressure p0 [Pa].
    near_critical_fraction : float
        Flag NEAR_CRITICAL_SPEED above this fraction of the critical speed.
    weak_decay_threshold : float
        Flag WEAK_WAVE_DECAY where exp(-d·π) exceeds this: the wave has not died out by the top of
        the wheel, so dropping the growing exponentials (Eq. 41b, 44) is not justified.
    max_speed_mps : float
        Speeds above this are invalid input (NaN + INPUT_INVALID), not extrapolated physics.
    max_pressure_Pa : float
        Inflation pressures above this are invalid input.
    loss_law : str
        The tire file's ``loss.law``: the law its solves use unless one is chosen ('': none
        named, viscous; ``model.loss_registry``).
    loss_parameters : tuple of (str, float)
        That law's own numbers from the tire file's ``loss`` section, sorted by key (part of
        ``as_dict``, hence of a table's header and cache key).

    """

    name: str
    density_kg_m3: float
    youngs_modulus_Pa: float
    structural_radius_m: float
    outer_radius_m: float
    thickness_m: float
    width_m: float
    KA: float
    viscous_c_bar: float
    structural_g: float
    inflation_pressure_Pa: float
    near_critical_fraction: float = 0.9
    weak_decay_threshold: float = 0.1
    max_speed_mps: float = 150.0
    max_pressure_Pa: float = 1.0e6
    loss_law: str = ''
    loss_parameters: tuple[tuple[str, float], ...] = ()

    @property
    def alpha2(self):
        """α² = h²/(12·a²) (Eq. 7)."""
        return self.thickness_m**2 / (12.0 * self.structural_radius_m**2)

    @property
    def wave_speed_mps(self):
        """c1 = sqrt(E/ρ) [m/s] (Eq. 12)."""
        return math.sqrt(self.youngs_modulus_Pa / self.density_kg_m3)

    @property
    def shell_pressure_scale_Pa(self):
        """E·h·α²/a [Pa]: multiplies Pθ (Eq. 18) to give the contact pressure term of Eq. 16."""
        return self.youngs_modulus_Pa * self.thickness_m * self.alpha2 / self.structural_radius_m

    @property
    def shear_scale_N(self):
        """E·h³·b_w/(12·a²) [N]: the factor of the shear mismatch, Eqs. 49 and 52."""
        return (self.youngs_modulus_Pa * self.thickness_m**3 * self.width_m
                / (12.0 * self.structural_radius_m**2))

    def replace(self, **changes):
        """Return a copy with some constants changed (calibration uses this)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self):
        """Return the constants as a plain dict (for table headers and YAML)."""
        return dataclasses.asdict(self)
