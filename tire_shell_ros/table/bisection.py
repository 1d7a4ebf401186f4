"""
The table's inverse by a vectorized bisection on the interpolated load (numpy).

``TireTable.deflection_for_load`` without numba, and the baseline the compiled inverse
(``inverse_kernel``) is measured and checked against.
"""

import numpy as np

from tire_shell_ros.model.flags import Flag

_OUT = int(Flag.OUT_OF_TABLE)
_INVALID = int(Flag.INPUT_INVALID)
_NO_CONTACT = int(Flag.NO_CONTACT)


def deflection_for_load(table, load_N, omega_rad_s, pressure_Pa=None, *, return_flags=False,
                        iterations=48):
    """
    ``deflection_for_load`` of ``table`` (a ``TireTable``) by bisection on its load.

    ``iterations`` steps halve the bracket from the onset to the largest deflection (48:
    ~1e-16 m); the upper end is returned. Arguments and results as
    ``TireTable.deflection_for_load``.
    """
    if pressure_Pa is None:
        pressure_Pa = table.tire.inflation_pressure_Pa
    load, om, p = np.broadcast_arrays(*(np.asarray(x, dtype=float)
                                        for x in (load_N, omega_rad_s, pressure_Pa)))
    shape = load.shape
    load = load.ravel()
    oc, _hc, pc, flags, invalid, _shape, _raw = table._clamp_arrays(om, 0.0, p)
    invalid |= ~np.isfinite(load)
    flags = np.where(invalid, _INVALID, flags & ~_OUT)
    flags |= np.where(~invalid & ((oc != np.abs(om.ravel())) | (pc != p.ravel())), _OUT, 0)
    h_max = table.rolling.h_max
    lo = np.minimum(table._onset(oc, pc), h_max)
    hi = np.full(lo.shape, h_max)
    load_lo = table._load_at(oc, lo, pc)
    load_hi = table._load_at(oc, hi, pc)
    below = load <= load_lo
    above = load > load_hi
    work = np.nonzero(~(below | above | invalid))[0]
    if work.size:
        a, b = lo[work], hi[work]
        o_w, p_w, target = oc[work], pc[work], load[work]
        for _ in range(iterations):
            mid = 0.5 * (a + b)
            up = table._load_at(o_w, mid, p_w) < target
            a = np.where(up, mid, a)
            b = np.where(up, b, mid)
        lo[work] = b
    result = np.where(above, hi, lo)
    flags |= np.where(~invalid & (load <= 0.0), _NO_CONTACT, 0)
    flags |= np.where(~invalid & ((below & (load > 0.0)) | above), _OUT, 0)
    result = np.where(invalid, np.nan, result).reshape(shape)
    if return_flags:
        return result, flags.reshape(shape)
    return result
