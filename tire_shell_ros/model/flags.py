"""
Validity flags carried with every operating point (a bit mask, one int per point).

The math never raises in the middle of a vector: an invalid point becomes NaN plus a flag.
``flag_names`` turns a mask into the strings the CLI and diagnostics print.
"""

import enum

import numpy as np


class Flag(enum.IntFlag):
    """Why a point's numbers need care. Bits are stable: they are stored in tables and bags."""

    NONE = 0
    NO_CONTACT = 1 << 0            # Pθ(0) <= 0 (Eq. 22 with Eq. 24): the shell does not flatten
    PAST_CRITICAL_SPEED = 1 << 1   # beyond the undamped standing-wave speed (Eq. 38, CWA = 0)
    NEAR_CRITICAL_SPEED = 1 << 2   # within the configured margin below it
    WEAK_WAVE_DECAY = 1 << 3       # exp(-d·π) not small: "indefinite diameter" (Eq. 41b) fails
    INPUT_INVALID = 1 << 4         # NaN/Inf, negative speed, deflection or pressure
    SHELL_UNSTABLE = 1 << 5        # 1 + KA - WA <= 0: no static free-region particular solution
    EDGE_NOT_FOUND = 1 << 6        # no zero of Pθ before the search limit on one side
    OUT_OF_TABLE = 1 << 7          # table input clamped to the grid (never extrapolated)
    STALE_INPUT = 1 << 8           # node: an input older than stale_timeout
    REVERSED_ROTATION = 1 << 9     # Ω < 0 was solved as |Ω| (the model is for forward rolling)
    OVERDAMPED_WAVE = 1 << 10      # Eq. 39 gives b² < 0 on a side: no oscillation; b reported 0
    LOSS_LAW_FAILED = 1 << 11      # a plug-in loss law raised or gave NaN/Inf here: NaN outputs


def flag_names(mask):
    """Return the list of flag names set in one integer mask."""
    mask = int(mask)
    return [f.name.lower() for f in Flag if f.value and mask & f.value]


def any_flag(mask, flags):
    """Vectorized test of ``mask & flags`` for an array of masks."""
    return (np.asarray(mask, dtype=np.int64) & int(flags)) != 0
