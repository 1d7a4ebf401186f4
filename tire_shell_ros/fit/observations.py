"""
The observation file of ``tire-shell fit``: read, checked, turned into plain records.

Part of ``tire_shell_ros.fit`` (after ``table``): reads YAML (JSON is YAML too) with the
bounded safe loader, as tire files are read, and the tire files it names through
``fit.tire_keys``. The contract (issue 14, docs/fit.md)::

    name: report            # suffix of the fitted tires' names and files
    tires:                  # alias: shipped tire name or tire YAML path, the starting point
      bias: bias_ply_7.50x14
    free:                   # one entry per free value; the aliases in `tires` share it
      - {key: shell.thickness_m, tires: [bias], bounds: [0.02, 0.06]}
    observations:
      - {tire: bias, quantity: max_pressure_Pa, speed_mps: 0.0, theta0: 0.375,
         pressure_Pa: 165474.18, loss: viscous, value: 196501.0, sigma: 3450.0,
         source: "section VII"}

Anything the fit cannot use raises ``ObservationError`` naming the file and the entry
(``report.yaml: observations[3]: unknown quantity 'lod_N'``), before any fitting starts: every
observation's operating point is solved once with the starting constants, so a point outside
a tire's validity or an unknown loss law is caught here. An observation without ``loss`` is
solved with the model's default law: viscous, or the law its tire file names (``loss.law``), as
``tire-shell solve`` does.
"""

import dataclasses
import math
import re

from tire_shell_ros.bounded_yaml import load_bounded_yaml, YamlRefused
from tire_shell_ros.fit import quantities as q
from tire_shell_ros.fit.tire_keys import TireDocument, TireKeyError
from tire_shell_ros.model import Flag, solve
from tire_shell_ros.model.solve import MAX_THETA0
from tire_shell_ros.quoting import quote, quote_path, shorten
from tire_shell_ros.tire_file import TireFileError

# An observation file is text someone typed or generated: a few kB. Larger is refused unread.
OBSERVATION_FILE_LIMIT_BYTES = 4 << 20
# YAML entries accepted (each observation is about 25): thousands of observations.
OBSERVATION_FILE_MAX_NODES = 200_000
# `name` goes into file names: a plain identifier.
NAME_PATTERN = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]{0,63}')

TOP_FIELDS = ('name', 'description', 'tires', 'free', 'observations')
FREE_FIELDS = ('key', 'tires', 'bounds')
OBSERVATION_FIELDS = ('tire', 'tires', 'quantity', 'of', 'speed_mps', 'omega_rad_s', 'theta0',
                      'deflection_m', 'pressure_Pa', 'loss', 'value', 'sigma', 'source')
# Start values of one shared constant in different tire files must agree to this (relative).
SHARED_START_RTOL = 1e-12


class ObservationError(ValueError):
    """An observation file the fit cannot use; the message names the file and the entry."""


@dataclasses.dataclass(frozen=True)
class FreeConstant:
    """
    One free value of the fit, shared by the tire files of ``aliases``.

    Attributes
    ----------
    index : int
        Its position in ``free``.
    key : str
        Dotted key of the tire files (``shell.thickness_m``).
    aliases : tuple of str
        The tires that share it.
    lower, upper : float
        Bounds, in the key's unit; ``lower < start < upper`` or on a bound.
    start : float
        The tire files' value, where the fit starts.
    label : str
        The key, or ``key[alias,...]`` when another entry frees the same key for other tires.

    """

    index: int
    key: str
    aliases: tuple
    lower: float
    upper: float
    start: float
    label: str


@dataclasses.dataclass(frozen=True)
class Observation:
    """One observed number: a quantity of one or two tires at an operating point."""

    index: int
    quantity: str
    aliases: tuple
    of: str | None
    point: q.OperatingPoint
    value: float
    sigma: float
    source: str

    @property
    def unit(self):
        """Unit of ``value`` and ``sigma``."""
        return q.QUANTITY_UNITS[self.quantity]

    def describe(self):
        """Short text naming the observation for messages and tables."""
        what = self.quantity + (f' of {self.of}' if self.of else '')
        source = f', {self.source}' if self.source else ''
        return f'observations[{self.index}] ({what}, {"/".join(self.aliases)}{source})'


@dataclasses.dataclass(frozen=True)
class ObservationSet:
    """A checked observation file: its tires, free values and observations."""

    path: str
    name: str
    description: str
    tires: dict            # alias -> TireDocument
    free: tuple            # FreeConstant
    observations: tuple    # Observation


def _fail(path, where, text):
    prefix = f'{where}: ' if where else ''
    raise ObservationError(f'{quote_path(path)}: {prefix}{shorten(text)}')


def _mapping(path, where, node, allowed, required):
    if not isinstance(node, dict):
        _fail(path, where, f'must be a mapping with {", ".join(required)}, got {quote(node)}')
    unknown = [k for k in node if k not in allowed]
    if unknown:
        _fail(path, where, f'unknown field {quote(unknown[0])} (known: {", ".join(allowed)})')
    missing = [k for k in required if k not in node]
    if missing:
        _fail(path, where, f'missing field {missing[0]}')


def _number(path, where, node, positive=False, finite=True):
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        _fail(path, where, f'must be a number, got {quote(node)}')
    try:
        value = float(node)
    except OverflowError:
        _fail(path, where, f'{quote(node)} is too large')
    if math.isnan(value) or (finite and not math.isfinite(value)):
        _fail(path, where, f'must be a finite number, got {quote(node)}')
    if positive and not value > 0.0:
        _fail(path, where, f'must be > 0, got {quote(node)}')
    return value


def _text(path, where, node):
    if not isinstance(node, str):
        _fail(path, where, f'must be a text, got {quote(node)}')
    return node


def _aliases(path, where, node, tires):
    if not isinstance(node, list) or not node:
        _fail(path, where, f'must be a list of tire aliases, got {quote(node)}')
    for alias in node:
        if not isinstance(alias, str) or alias not in tires:
            _fail(path, where, f'unknown tire alias {quote(alias)} (tires of the file: '
                               f'{", ".join(tires)})')
    if len(set(node)) != len(node):
        _fail(path, where, 'names a tire twice')
    return tuple(node)


def load_observations(path):
    """
    Read and check an observation file.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML (or JSON) file.

    Returns
    -------
    ObservationSet

    Raises
    ------
    ObservationError
        Naming the file and the entry: not YAML, a missing or unknown field, an unknown tire,
        key, quantity or loss law, bounds that exclude the start, a point outside a tire's
        validity, a sigma <= 0.

    """
    path = str(path)
    try:
        document = load_bounded_yaml(path, limit_bytes=OBSERVATION_FILE_LIMIT_BYTES,
                                     max_nodes=OBSERVATION_FILE_MAX_NODES)
    except YamlRefused as exc:
        _fail(path, '', f'cannot read the observation file: {exc}')
    _mapping(path, '', document, TOP_FIELDS, ('name', 'tires', 'free', 'observations'))
    name = _text(path, 'name', document['name'])
    if not NAME_PATTERN.fullmatch(name):
        _fail(path, 'name', f'{quote(name)} is not a plain name (letters, digits, _ . -, at '
                            f'most 64; it is part of file names)')
    description = _text(path, 'description', document.get('description', ''))
    tires = _tires(path, document['tires'])
    free = _free(path, document['free'], tires)
    observations = _observations(path, document['observations'], tires)
    return ObservationSet(path=path, name=name, description=description, tires=tires,
                          free=free, observations=observations)


def _tires(path, node):
    if not isinstance(node, dict) or not node:
        _fail(path, 'tires', f'must map aliases to tire names or paths, got {quote(node)}')
    tires = {}
    for alias, source in node.items():
        where = f'tires.{alias}'
        if not isinstance(alias, str) or not NAME_PATTERN.fullmatch(alias):
            _fail(path, 'tires', f'alias {quote(alias)} is not a plain name')
        _text(path, where, source)
        try:
            tires[alias] = TireDocument(source)
        except TireFileError as exc:
            _fail(path, where, str(exc))
    return tires


def _free(path, node, tires):
    if not isinstance(node, list) or not node:
        _fail(path, 'free', f'must be a list of free values, got {quote(node)}')
    entries, seen = [], {}
    for index, entry in enumerate(node):
        where = f'free[{index}]'
        _mapping(path, where, entry, FREE_FIELDS, FREE_FIELDS)
        key = _text(path, f'{where}.key', entry['key'])
        aliases = _aliases(path, f'{where}.tires', entry['tires'], tires)
        bounds = entry['bounds']
        if not isinstance(bounds, list) or len(bounds) != 2:
            _fail(path, f'{where}.bounds', f'must be [lower, upper], got {quote(bounds)}')
        lower, upper = (_number(path, f'{where}.bounds', b, finite=False) for b in bounds)
        if not lower < upper:
            _fail(path, f'{where}.bounds', f'lower {lower:g} must be below upper {upper:g}')
        starts = []
        for alias in aliases:
            if (key, alias) in seen:
                _fail(path, where, f'{key} of {alias} is free in free[{seen[key, alias]}] too')
            seen[key, alias] = index
            try:
                starts.append(tires[alias].value(key))
            except TireKeyError as exc:
                _fail(path, f'{where}.key', f'unknown key: {exc}')
        start = starts[0]
        for alias, other in zip(aliases, starts):
            if abs(other - start) > SHARED_START_RTOL * max(abs(start), abs(other)):
                _fail(path, where, f'{key} starts at {start:.10g} in {aliases[0]} but '
                                   f'{other:.10g} in {alias}: a shared value needs one start '
                                   f'(free them in separate entries)')
        if not lower <= start <= upper:
            _fail(path, f'{where}.bounds', f'[{lower:g}, {upper:g}] excludes the start value '
                                           f'{key} = {start:.10g}')
        for bound in (lower, upper):
            if math.isfinite(bound):
                for alias in aliases:
                    try:
                        tires[alias].tire_with({key: bound})
                    except TireFileError as exc:
                        _fail(path, f'{where}.bounds', f'bound {bound:g} makes no tire: {exc}')
        entries.append((index, key, aliases, lower, upper, start))
    repeated = {key for _i, key, *_rest in entries
                if sum(1 for e in entries if e[1] == key) > 1}
    return tuple(
        FreeConstant(index=i, key=key, aliases=aliases, lower=lower, upper=upper, start=start,
                     label=f'{key}[{",".join(aliases)}]' if key in repeated else key)
        for i, key, aliases, lower, upper, start in entries)


def _observations(path, node, tires):
    if not isinstance(node, list) or not node:
        _fail(path, 'observations', f'must be a list of observations, got {quote(node)}')
    return tuple(_observation(path, index, entry, tires) for index, entry in enumerate(node))


def _one_of(path, where, entry, names, required):
    given = [name for name in names if name in entry]
    if len(given) > 1:
        _fail(path, where, f'give one of {" or ".join(names)}, not both')
    if required and not given:
        _fail(path, where, f'missing field {" or ".join(names)}')
    return given[0] if given else None


def _observation(path, index, entry, tires):
    where = f'observations[{index}]'
    _mapping(path, where, entry, OBSERVATION_FIELDS, ('quantity', 'value', 'sigma'))
    quantity = entry['quantity']
    if quantity not in q.QUANTITIES:
        _fail(path, where, f'unknown quantity {quote(quantity)} (any key of tire-shell solve '
                           f'--json but flags, {q.PATCH_LENGTH}, {q.CROSSOVER} or {q.PEAK})')
    count = q.TIRE_COUNT[quantity]
    which = _one_of(path, where, entry, ('tire', 'tires'), required=True)
    if which == 'tire':
        aliases = _aliases(path, f'{where}.tire', [entry['tire']], tires)
    else:
        aliases = _aliases(path, f'{where}.tires', entry['tires'], tires)
    if len(aliases) != count:
        _fail(path, where, f'{quantity} compares {count} tire(s), got {len(aliases)}')
    of = entry.get('of')
    if quantity in q.SPEED_QUANTITIES:
        if of not in q.POINT_QUANTITIES:
            _fail(path, f'{where}.of', f'{quantity} needs `of`: one of the point quantities '
                                       f'(load_N, {q.PATCH_LENGTH}, ...), got {quote(of)}')
    elif 'of' in entry:
        _fail(path, f'{where}.of', f'only {q.CROSSOVER} and {q.PEAK} take `of`')
    speed = _one_of(path, where, entry, ('speed_mps', 'omega_rad_s'),
                    required=quantity not in q.SPEED_QUANTITIES)
    if speed and quantity in q.SPEED_QUANTITIES:
        _fail(path, f'{where}.{speed}', f'{quantity} finds the speed: give no {speed}')
    vertical = _one_of(path, where, entry, ('theta0', 'deflection_m'), required=True)
    numbers = {name: _number(path, f'{where}.{name}', entry[name])
               for name in (speed, vertical, 'pressure_Pa') if name and name in entry}
    for name, value in numbers.items():
        if value < 0.0:
            _fail(path, f'{where}.{name}', f'must be >= 0, got {value:g}')
    loss = _text(path, f'{where}.loss', entry['loss']) if 'loss' in entry else None
    point = q.OperatingPoint(loss=loss, **numbers)
    observation = Observation(
        index=index, quantity=quantity, aliases=aliases, of=of, point=point,
        value=_number(path, f'{where}.value', entry['value']),
        sigma=_number(path, f'{where}.sigma', entry['sigma'], positive=True),
        source=_text(path, f'{where}.source', entry.get('source', '')))
    for alias in aliases:
        _check_point(path, where, alias, tires[alias].tire, point)
    return observation


def _check_point(path, where, alias, tire, point):
    """Solve the point once with the starting constants: the model's own validity check."""
    omega = point.omega_for(tire)
    try:
        solution = solve(tire, 0.0 if omega is None else omega, point.deflection_for(tire),
                         point.pressure_for(tire), **point.solve_options())
    except ValueError as exc:       # model.solve refuses a loss law it does not know
        _fail(path, f'{where}.loss', str(exc))
    if int(solution.flags) & int(Flag.INPUT_INVALID):
        shown = ', '.join(f'{k} {v:g}' for k, v in dataclasses.asdict(point).items()
                          if isinstance(v, float))
        _fail(path, where, f'the point ({shown}) is outside the validity of tire {alias} '
                           f'({tire.name}: speed <= {tire.max_speed_mps:g} m/s, pressure <= '
                           f'{tire.max_pressure_Pa:g} Pa, theta0 <= {MAX_THETA0:g} rad)')
