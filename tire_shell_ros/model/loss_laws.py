"""
Loss laws: what the model calls wherever a loss enters (sections III, V, VI and VII).

The report closes its viscous example (section VI) saying users "will probably find it
necessary to generate their own individual loss laws and to insert them into the appropriate
equations of this report". A loss law enters in two places:

- the contact patch: the damping pressure of Eq. 22 (viscous: -CWA·z̄'; structural, Eq. 63:
  -g·KA·|z̄|·sign(z̄')), evaluated on the plane shape z̄, z̄' of Eqs. 24-25 (``patch_term``);
- the free region: the viscous CWA of Eqs. 38-39, or a law's viscous equivalent there (the
  structural law's Eq. 64) (``free_CWA``).

The table builder asks a law what shape its solutions have (``jumps_at_rest``, ``kinked``,
``branch``, ``axle_coefficient``, ``shape_proportional``) instead of knowing laws by name.

A law works on arrays, as the model does: one instance per tire (``LossLaw(tire)``: its
constants, validated), ``coefficients`` once per operating point, then ``patch_term`` on
arrays of angles inside the edge searches. Three laws ship (``VISCOUS``, ``STRUCTURAL``,
``COMBINED``); a user's own is a subclass in an installed package (``model.loss_registry``).
Pure numpy, no files.
"""

import math

import numpy as np

from tire_shell_ros.model import free_wave

VISCOUS = 'viscous'
STRUCTURAL = 'structural'
COMBINED = 'combined'
# The two smooth branches of a law with |z̄| (a kink at z̄ = 0, i.e. θ = θ0): |z̄| taken as
# -z̄ (inside |θ| < θ0, where z̄ < 0) or as +z̄ (outside) at every θ.
INNER = 'inner'
OUTER = 'outer'
BRANCHES = (INNER, OUTER)


class LossLawError(ValueError):
    """A loss law that cannot be used: unknown, not installed, or with wrong parameters."""


class LossLaw:
    """
    A loss law of the rolling shell: how damping enters Eq. 22 and Eqs. 38-39.

    Subclass it, set the class attributes and implement ``coefficients``, ``patch_term`` and
    ``free_CWA`` (``ViscousLaw`` is the simplest example). An instance belongs to one tire.

    Class attributes
    ----------------
    name : str
        The law's name (a tire file's ``loss.law``); set by the registry for a plug-in.
    PARAMETERS : dict
        ``{key: (low, high)}``: the law's own numbers, read from the tire file's ``loss``
        section (SI units, the unit in the key, as every tire-file key); each must be given and
        lie in [low, high]. ``loss.viscous_c_bar`` and ``loss.structural_g`` are every tire's
        (``Tire`` attributes), not listed here.
    jumps_at_rest : bool
        The loss does not vanish as Ω -> 0+ but is absent at Ω = 0 (structural damping is
        rate independent, Eq. 56): the table adds a part for Ω = 0 exactly.
    kinked : bool
        ``patch_term`` has a kink at z̄ = 0 (it uses |z̄|, Eq. 63): edges bend where they pass
        θ0, and the table tabulates each edge on each ``branch`` of |z̄|.
    needs_slope : bool
        ``patch_term`` uses z̄' (when False the edge search skips computing it).
    shape_proportional : bool
        ``patch_term`` at a fixed θ is proportional to cos θ0 (it is linear in z̄' alone, as
        the viscous law's): then Pθ = N - cos θ0·G(θ) and the patch has a virtual onset
        (``model.solve.virtual_onset_cos_theta0``), the table's sqrt origin.
    peak_at_axle : bool
        The patch pressure is largest at θ = 0+ (the structural law's: its term adds
        g·KA·|z̄| there, and nothing tilts Pθ forward).
    kink_rule : str
        How a table of a kinked law finds the branch at a deflection: ``'closed_form'`` (the
        structural law's edges pass θ0 together, ``model.solve.structural_kink_cos_theta0``)
        or ``'edge'`` (per side: the inner branch unless its edge lies beyond θ0; for a |z̄|
        term that opposes the motion, where the outer branch's edge is the larger forward and
        the smaller aft, which the table tests). The table's sqrt origins take each branch as
        affine in cos θ0, as the shipped laws are (``table.side_roots``).

    """

    name = ''
    PARAMETERS: dict = {}
    jumps_at_rest = False
    kinked = False
    needs_slope = True
    shape_proportional = False
    peak_at_axle = False
    kink_rule = 'edge'

    def __init__(self, tire, branch=None):
        self.tire = tire
        self.branch_name = branch
        if branch is not None and (not self.kinked or branch not in BRANCHES):
            raise LossLawError(f'loss law {self.name!r} has no branch {branch!r}')
        given = dict(getattr(tire, 'loss_parameters', ()) or ())
        if self.PARAMETERS and getattr(tire, 'loss_law', '') not in ('', self.name):
            raise LossLawError(
                f'loss law {self.name!r} takes its parameters ({", ".join(self.PARAMETERS)}) '
                f'from a tire file naming it (loss.law: {self.name}); tire {tire.name!r} '
                f'names {tire.loss_law!r}')
        if getattr(tire, 'loss_law', '') != self.name:
            given = {}
        missing = [key for key in self.PARAMETERS if key not in given]
        if missing:
            raise LossLawError(f'loss law {self.name!r} needs '
                               f'{", ".join("loss." + k for k in missing)} in the tire file')
        unknown = sorted(set(given) - set(self.PARAMETERS))
        if unknown:
            raise LossLawError(f'loss law {self.name!r} takes no parameter '
                               f'{", ".join("loss." + k for k in unknown)}')
        self.parameters = {}
        for key, (low, high) in self.PARAMETERS.items():
            value = given[key]
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and low <= value <= high):
                raise LossLawError(f'loss law {self.name!r}: loss.{key} = {value!r} is out of '
                                   f'range (must be a number in [{low:g}, {high:g}])')
            self.parameters[key] = float(value)
        self.check()

    def check(self):
        """Raise ``LossLawError`` for parameters the law cannot use (beyond their ranges)."""

    def branch(self, which):
        """Return the law on one smooth branch of |z̄| (``INNER`` or ``OUTER``; kinked laws)."""
        return type(self)(self.tire, branch=which)

    @property
    def label(self):
        """The law's name, with its branch (``structural_inner``): table headers, messages."""
        return self.name if self.branch_name is None else f'{self.name}_{self.branch_name}'

    def describe(self):
        """Return {name, parameters}: what a table header records of the law."""
        return {'name': self.name, 'parameters': dict(self.parameters)}

    def coefficients(self, omega_rad_s, groups):
        """
        Return the law's per-point numbers, a tuple of arrays of the points' shape.

        Parameters
        ----------
        omega_rad_s : ndarray
            Wheel speed Ω >= 0 [rad/s].
        groups : dict
            ``model.groups.dimensionless_groups`` at the points (Omega, WA, CWA, PA).

        """
        raise NotImplementedError

    def patch_term(self, coeffs, z0, z1, side, z2=None):
        """
        Return the damping term of Eq. 22 on one side of the patch (and d/du with ``z2``).

        Pθ = (the elastic and centrifugal terms) + this term, at u = |θ| on side ``side``
        (+1 forward, -1 aft): viscous ``side·CWA·z1``, structural ``side·g·KA·|z0|``.

        Parameters
        ----------
        coeffs : tuple of ndarray
            ``coefficients`` at the points.
        z0, z1 : ndarray
            z̄ (Eq. 24) and the outward slope dz̄/du = side·z̄' (Eq. 25, >= 0 on the plane);
            z1 is None where ``needs_slope`` is false and no derivative is asked.
        side : float
            +1 forward, -1 aft: the sign of z̄' (the shell's radial velocity -Ω·z̄').
        z2 : ndarray, optional
            d²z̄/du² (Eq. 26): also return d(term)/du.

        """
        raise NotImplementedError

    def free_CWA(self, WA, KA, coeffs):
        """
        Return the viscous-equivalent CWA of the free region fore and aft (Eqs. 38-40, 64).

        The free shell's waves (Eq. 41) come from a loss linear in z̄'; a law enters Eq. 38
        through the CWA that does the same work on the wave. Returns (forward, aft); the same
        array twice where both sides share it (one Eq. 38 solve then serves both).
        """
        raise NotImplementedError

    def axle_coefficient(self, coeffs):
        """
        Return L with ``patch_term`` = side·L·(1 - cos θ0) at θ = 0 (forward side, arrays).

        At θ = 0, z̄ = cos θ0 - 1 and z̄' = 0 (Eqs. 24-25), so Pθ(0±) is linear in cos θ0 and
        the contact onset has a closed form (``model.solve.contact_onset_cos_theta0``). The
        default evaluates the term at z̄ = -1, z̄' = 0: exact for a law linear in |z̄| there
        (every shipped law; 0 for one that depends on z̄' alone). The table builder checks the
        onset against the solver either way.
        """
        one = np.ones(np.shape(coeffs[0]))
        return self.patch_term(coeffs, -one, 0.0 * one, 1.0)

    def kink_CWA(self, coeffs):
        """
        Return C with ``patch_term`` = side·C·z1 at z̄ = 0 (kinked laws): the edges' θ0 crossing.

        Where an edge passes θ0 (z̄ = 0) a law linear in |z̄| and z̄' leaves only its z̄' term;
        ``model.solve.kink_cos_theta0`` solves Pθ(θ0) = 0 with it. Default: the term at
        z̄ = 0, z1 = 1.
        """
        zero = np.zeros(np.shape(coeffs[0]))
        return self.patch_term(coeffs, zero, zero + 1.0, 1.0)


class ViscousLaw(LossLaw):
    """
    Viscous damping c̄ (Eq. 16): the damping pressure CWA·z̄' in Eq. 22, CWA = c̄·Ω̄/α² (Eq. 18).

    A speed-dependent viscous law only overrides ``c_bar`` (see docs/loss_laws.md).
    """

    name = VISCOUS
    shape_proportional = True

    def c_bar(self, speed_mps):
        """Return c̄ at forward speeds V = Ω·a0 [m/s]; the tire's ``viscous_c_bar`` here."""
        return np.full(np.shape(speed_mps), self.tire.viscous_c_bar)

    def coefficients(self, omega_rad_s, groups):
        if type(self).c_bar is ViscousLaw.c_bar:
            return (groups['CWA'],)
        c_bar = np.asarray(self.c_bar(np.asarray(omega_rad_s) * self.tire.outer_radius_m),
                           dtype=float)
        return (c_bar * groups['Omega'] / self.tire.alpha2,)                 # Eq. 18

    def patch_term(self, coeffs, z0, z1, side, z2=None):
        (cwa,) = coeffs
        term = side * (cwa * z1)                 # +CWA·z̄'(θ): z̄' is odd, so side·z̄'(u)
        if z2 is None:
            return term
        return term, side * (cwa * z2)

    def free_CWA(self, WA, KA, coeffs):
        return coeffs[0], coeffs[0]

    def axle_coefficient(self, coeffs):
        return 0.0 * coeffs[0]

    def kink_CWA(self, coeffs):
        return coeffs[0]


class StructuralLaw(LossLaw):
    """
    Structural (hysteresis) damping, section VII: g·KA·|z̄| against the motion (Eqs. 56-63).

    Rate independent: the same at every Ω > 0 and absent at rest. In the free region its
    viscous equivalent is Eq. 64, c = g·KA·|z̄/z̄'|, per side (``free_wave``).
    """

    name = STRUCTURAL
    jumps_at_rest = True
    kinked = True
    needs_slope = False
    peak_at_axle = True
    kink_rule = 'closed_form'

    def _sign(self, z0):
        if self.branch_name is None:
            return np.sign(z0)
        return -1.0 if self.branch_name == INNER else 1.0

    def coefficients(self, omega_rad_s, groups):
        # Rate independent: the same at every speed above zero, absent at rest (Eq. 56).
        return (np.where(np.asarray(omega_rad_s) > 0.0,
                         self.tire.structural_g * self.tire.KA, 0.0),)

    def patch_term(self, coeffs, z0, z1, side, z2=None):
        (gka,) = coeffs
        # Eq. 63-64: the loss pressure is g·KA·|z̄| against the motion; sign(z̄') = side.
        sign = self._sign(z0)
        term = side * (gka * (sign * z0))
        if z2 is None:
            return term
        return term, side * (gka * sign * z1)

    def free_CWA(self, WA, KA, coeffs):
        return (free_wave.structural_equivalent_CWA(WA, KA, coeffs[0], +1),
                free_wave.structural_equivalent_CWA(WA, KA, coeffs[0], -1))

    def axle_coefficient(self, coeffs):
        return coeffs[0]

    def kink_CWA(self, coeffs):
        return 0.0 * coeffs[0]


class CombinedLaw(StructuralLaw):
    """
    Viscous and structural damping at once: CWA·z̄' + g·KA·|z̄|·sign(z̄') (Eqs. 22 and 63).

    Both coefficients from the tire file (``viscous_c_bar``, ``structural_g``). In the free
    region the structural part's Eq. 64 equivalent adds to the viscous CWA, per side.
    """

    name = COMBINED
    needs_slope = True
    peak_at_axle = False
    kink_rule = 'edge'

    def coefficients(self, omega_rad_s, groups):
        return (groups['CWA'],) + StructuralLaw.coefficients(self, omega_rad_s, groups)

    def patch_term(self, coeffs, z0, z1, side, z2=None):
        cwa, gka = coeffs
        sign = self._sign(z0)
        term = side * (cwa * z1 + gka * (sign * z0))
        if z2 is None:
            return term
        return term, side * (cwa * z2 + gka * sign * z1)

    def free_CWA(self, WA, KA, coeffs):
        # Eq. 64's equivalent depends on Ω alone (WA, CWA, g·KA; KA is the tire's), not on
        # the deflection or pressure: solved once per distinct Ω (a table's rows share few).
        cwa, gka = coeffs
        WA, KA, cwa, gka = np.broadcast_arrays(WA, KA, cwa, gka)
        flat = [np.ravel(a) for a in (WA, KA, cwa, gka)]
        # Distinct WA first (a 1-D sort, fast); the rows of one WA share the other keys too
        # wherever the keys depend on Ω alone, else the distinct rows of all four keys.
        _, first, index = np.unique(flat[0], return_index=True, return_inverse=True)
        if all(np.array_equal(a, a[first][index], equal_nan=True) for a in flat[1:]):
            unique = np.stack([a[first] for a in flat], axis=1)
        else:
            unique, index = np.unique(np.stack(flat, axis=1), axis=0, return_inverse=True)
        index = np.ravel(index)
        u_wa, u_ka, u_cwa, u_gka = unique.T
        return tuple(
            free_wave.structural_equivalent_CWA(u_wa, u_ka, u_gka, side,
                                                viscous_CWA=u_cwa)[index].reshape(WA.shape)
            for side in (+1, -1))

    def axle_coefficient(self, coeffs):
        return coeffs[1]

    def kink_CWA(self, coeffs):
        return coeffs[0]


SHIPPED = {VISCOUS: ViscousLaw, STRUCTURAL: StructuralLaw, COMBINED: CombinedLaw}
