"""
One claim of the report, what the model gives for it with each constant set, and the verdict.

Part of ``tire_shell_ros.claims``. Plain records and the number formats of the claims table:
values are shown in the report's units (mph, psi, lbf, in) at a fixed precision, so the
generated page is the same bytes for the same numbers.
"""

import collections.abc
import dataclasses

from tire_shell_ros.model.units import INCH_m, LBF_N, MPH_mps, PSI_Pa

# Verdicts, per constant set.
REPRODUCED = 'reproduced'
PARTLY = 'partly'            # part of a compound claim holds, the rest not (the text says which)
NOT_REPRODUCED = 'not reproduced'
OFF = 'off'                  # a quoted number, missed by more than REPRODUCED_WITHIN_SIGMA
INCONSISTENT = 'inconsistency'   # the report against its own equations or its own choices
VERDICTS = (REPRODUCED, PARTLY, NOT_REPRODUCED, OFF, INCONSISTENT)
# A quoted number is reproduced when the model lands within this many of its sigmas (the
# precision the report's own reading allows, config/observations/report.yaml).
REPRODUCED_WITHIN_SIGMA = 2.0

PRINTED = 'printed'
FITTED = 'fitted'
CONSTANT_SETS = (PRINTED, FITTED)


def verdict(holds, partly=False):
    """Return the verdict of a trend claim: reproduced, partly (some of it) or not."""
    if holds:
        return REPRODUCED
    return PARTLY if partly else NOT_REPRODUCED


def tire_label(tire, bias):
    """Return how the page names a tire: 'bias ply' for ``bias``, else 'belted'."""
    return 'bias ply' if tire is bias else 'belted'


@dataclasses.dataclass(frozen=True)
class Finding:
    """
    What the model gives for a claim with one constant set.

    Attributes
    ----------
    text : str
        The model's value or outcome, in the report's units.
    verdict : str
        One of ``VERDICTS``.
    numbers : dict
        The numbers behind ``text`` (SI or dimensionless, names with units), for ``--json``
        and the tests.

    """

    text: str
    verdict: str
    numbers: dict = dataclasses.field(default_factory=dict)

    def as_dict(self):
        """Return the JSON record."""
        return {'text': self.text, 'verdict': self.verdict, 'numbers': self.numbers}


@dataclasses.dataclass(frozen=True)
class Claim:
    """
    A checkable claim: the report's words and value, the model's findings, and why.

    Attributes
    ----------
    key : str
        Stable identifier (tests name claims by it).
    source : str
        Section and figure or equation of the report.
    claim : str
        The report's words (quoted) or a short statement of its number.
    report : str
        The report's value or trend, in its units.
    findings : dict
        {constant set: Finding}, ``CONSTANT_SETS`` order.
    note : str
        The computation behind the verdicts (for an inconsistency: what shows it).

    """

    key: str
    source: str
    claim: str
    report: str
    findings: dict
    note: str = ''

    def verdict(self, constant_set):
        """Return the verdict with one constant set."""
        return self.findings[constant_set].verdict

    def as_dict(self):
        """Return the JSON record."""
        return {'key': self.key, 'source': self.source, 'claim': self.claim,
                'report': self.report,
                'findings': {k: f.as_dict() for k, f in self.findings.items()},
                'note': self.note}


def mph(speed_mps, digits=1):
    """Format a speed [m/s] in mph."""
    return f'{speed_mps / MPH_mps:.{digits}f} mph'


def psi(pressure_Pa, digits=1):
    """Format a pressure [Pa] in psi."""
    return f'{pressure_Pa / PSI_Pa:.{digits}f} psi'


def lbf(force_N, digits=0):
    """Format a force [N] in lbf (a leading + for positive values)."""
    return f'{force_N / LBF_N:+.{digits}f} lbf'


def inches(length_m, digits=2):
    """Format a length [m] in inches."""
    return f'{length_m / INCH_m:.{digits}f} in'


def percent(ratio, digits=0, signed=True):
    """Format a ratio as per cent (0.05 -> '+5 %')."""
    sign = '+' if signed else ''
    return f'{100.0 * ratio:{sign}.{digits}f} %'


def sigmas(normalized):
    """Format a normalized residual ('+1.32σ')."""
    return f'{normalized:+.2f}σ'


@dataclasses.dataclass(frozen=True)
class ClaimSpec:
    """
    A claim as the report states it, and the computation that checks it on a constant set.

    ``key``, ``source``, ``claim``, ``report`` and ``note`` are ``Claim``'s; ``find`` is
    ``find(bias, belted) -> Finding``, called once per constant set.
    """

    key: str
    source: str
    claim: str
    report: str
    find: collections.abc.Callable
    note: str = ''

    def evaluate(self, sets):
        """Return the ``Claim`` with its findings on ``sets`` ({name: (bias, belted)})."""
        return Claim(key=self.key, source=self.source, claim=self.claim, report=self.report,
                     findings={name: self.find(*pair) for name, pair in sets.items()},
                     note=self.note)
