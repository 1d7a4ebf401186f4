"""
The road: a height profile along x, piecewise linear between samples (no MuJoCo here).

The report's road is a frictionless plane; a profile makes it a frictionless surface
z = h(x), the same across the whole width. The simulator asks it for the height and slope
under each wheel centre; coupling ``estimate`` builds a MuJoCo height field from the same
samples, so both couplings drive over one road.
"""

import numpy as np


class Road:
    """
    A road surface z = h(x) [m], linear between samples, flat beyond the last ones.

    Parameters
    ----------
    x_m, z_m : array_like
        Sample positions along x (strictly increasing) [m] and heights [m]; None for the flat
        road z = 0.

    """

    def __init__(self, x_m=None, z_m=None):
        if x_m is None:
            self.x_m = np.array([0.0, 1.0])
            self.z_m = np.zeros(2)
        else:
            self.x_m = np.asarray(x_m, dtype=float)
            self.z_m = np.asarray(z_m, dtype=float)
            if (self.x_m.ndim != 1 or self.x_m.shape != self.z_m.shape
                    or self.x_m.size < 2 or not np.all(np.diff(self.x_m) > 0)
                    or not np.all(np.isfinite(self.z_m))):
                raise ValueError('a road needs two or more increasing x samples and finite '
                                 'heights of the same shape')
        self.flat = not np.any(self.z_m)
        self._slopes = np.diff(self.z_m) / np.diff(self.x_m)

    def height(self, x_m):
        """Road height [m] under ``x_m`` [m] (array or scalar)."""
        if self.flat:
            return np.zeros_like(np.asarray(x_m, dtype=float))
        return np.interp(x_m, self.x_m, self.z_m)

    def slope(self, x_m):
        """Road slope dh/dx [-] under ``x_m`` (0 beyond the samples; a kink takes its right)."""
        x = np.asarray(x_m, dtype=float)
        if self.flat:
            return np.zeros_like(x)
        index = np.searchsorted(self.x_m, x, side='right') - 1
        inside = (index >= 0) & (index < self._slopes.size)
        return np.where(inside, self._slopes[np.clip(index, 0, self._slopes.size - 1)], 0.0)

    @property
    def extent_m(self):
        """(first, last) sample position [m]."""
        return float(self.x_m[0]), float(self.x_m[-1])
