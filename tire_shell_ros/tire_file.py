"""
Read and write tire YAML files (SI units) and turn them into ``model.Tire``.

A tire file names every constant with its unit in the key; a missing field, a non-number, a
value out of its physical range or an unknown key gets a ``TireFileError`` naming the file and
the field. Its ``loss`` section may name a loss law, ``law: NAME``, a shipped law or a plug-in
registered under the entry-point group ``tire_shell_ros.loss_laws`` (``model.loss_registry``),
followed by that law's own numbers; a name that is not registered, or looks like a module path,
is refused, and the law validates its numbers. A tire file is data from anyone: it is read
within ``TIRE_FILE_LIMIT_BYTES``, without YAML anchors or aliases and at most
``bounded_yaml.MAX_DEPTH`` levels deep (``bounded_yaml``), and values appear in messages only
through ``quoting.quote``. It never names code to run (the safe loader's tags only; a loss law
by its registered name only).
"""

import dataclasses
import math
import os
import pathlib

import yaml

from tire_shell_ros import paths
from tire_shell_ros.bounded_yaml import load_bounded_yaml, YamlRefused
from tire_shell_ros.model import loss_registry
from tire_shell_ros.model.loss_laws import LossLawError
from tire_shell_ros.model.tire import Tire
from tire_shell_ros.quoting import quote, quote_path

# A tire file is about 1 kB; a larger one is refused before it is read.
TIRE_FILE_LIMIT_BYTES = 1 << 20
# A tire's name is a file-name-like identifier (cache files are named for it).
NAME_LIMIT = 128
# Unknown keys a message lists before "and N more".
SHOWN_KEYS = 5

# YAML path -> (Tire attribute, lower bound, upper bound, inclusive lower?)
FIELDS = {
    ('shell', 'density_kg_m3'): ('density_kg_m3', 0.0, 1e5, False),
    ('shell', 'youngs_modulus_Pa'): ('youngs_modulus_Pa', 0.0, 1e13, False),
    ('shell', 'structural_radius_m'): ('structural_radius_m', 0.0, 10.0, False),
    ('shell', 'outer_radius_m'): ('outer_radius_m', 0.0, 10.0, False),
    ('shell', 'thickness_m'): ('thickness_m', 0.0, 1.0, False),
    ('shell', 'width_m'): ('width_m', 0.0, 5.0, False),
    ('foundation', 'KA'): ('KA', 0.0, 1e6, False),
    ('loss', 'viscous_c_bar'): ('viscous_c_bar', 0.0, 1e3, True),
    ('loss', 'structural_g'): ('structural_g', 0.0, 1e3, True),
    ('inflation_pressure_Pa',): ('inflation_pressure_Pa', 0.0, 1e8, False),
}
OPTIONAL = {
    ('validity', 'near_critical_fraction'): ('near_critical_fraction', 0.0, 1.0, False),
    ('validity', 'weak_decay_threshold'): ('weak_decay_threshold', 0.0, 1.0, False),
    ('validity', 'max_speed_mps'): ('max_speed_mps', 0.0, 1e4, False),
    ('validity', 'max_pressure_Pa'): ('max_pressure_Pa', 0.0, 1e9, False),
}
KNOWN_TOP = {'name', 'description', 'provenance', 'shell', 'foundation', 'loss',
             'inflation_pressure_Pa', 'validity'}
# The loss section's key naming its law (the rest of the section: the law's numbers).
LAW_KEY = 'law'


class TireFileError(ValueError):
    """A tire file that cannot be used, with the file and field in the message."""


def _keys(keys):
    """Show a few unknown keys, quoted, in a stable order (keys may be of any type)."""
    ordered = sorted(keys, key=lambda k: (type(k).__name__, str(k)[:200]))
    shown = ', '.join(quote(k) for k in ordered[:SHOWN_KEYS])
    more = len(ordered) - SHOWN_KEYS
    return f'[{shown}]' + (f' and {more} more' if more > 0 else '')


def resolve_tire_path(name_or_path):
    """Return the YAML path for a shipped tire name or a user's file path."""
    text = str(name_or_path)
    candidate = pathlib.Path(text).expanduser()
    try:
        is_path = candidate.suffix in ('.yaml', '.yml') or os.sep in text or candidate.exists()
        if is_path:
            if candidate.is_file():
                return candidate
            if candidate.exists():
                raise TireFileError(f'tire file {quote_path(candidate)} is not a regular file')
            raise TireFileError(f'tire file {quote_path(candidate)} does not exist')
        shipped = paths.tires_dir() / f'{text}.yaml'
        if shipped.is_file():
            return shipped
    except (OSError, ValueError) as exc:  # a name too long for a path, or with a NUL in it
        if isinstance(exc, TireFileError):
            raise
        raise TireFileError(f'tire {quote(text)} is neither a shipped name nor a readable path '
                            f'({getattr(exc, "strerror", None) or exc})') from None
    names = ', '.join(sorted(p.stem for p in paths.tires_dir().glob('*.yaml')))
    raise TireFileError(f'unknown tire {quote(text)}: give a YAML path or one of: {names}')


def load_tire(name_or_path):
    """Load a tire by shipped name (``bias_ply_7.50x14``) or YAML path."""
    path = resolve_tire_path(name_or_path)
    try:
        document = load_bounded_yaml(path, limit_bytes=TIRE_FILE_LIMIT_BYTES)
    except YamlRefused as exc:
        raise TireFileError(f'{quote_path(path)}: cannot read tire YAML: {exc}') from None
    return tire_from_dict(document, source=str(path))


def _number(source, dotted, node, low, high, inclusive):
    """Return the field's value as a float in its range, or raise TireFileError naming it."""
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        raise TireFileError(f'{source}: field {dotted} must be a number in SI units, '
                            f'got {quote(node)}')
    try:
        value = float(node)
    except OverflowError:  # an integer beyond any float
        value = math.inf
    ok = math.isfinite(value) and value <= high and (value >= low if inclusive else value > low)
    if not ok:
        bound = '>=' if inclusive else '>'
        raise TireFileError(f'{source}: field {dotted} = {quote(node)} is out of range '
                            f'(must be {bound} {low} and <= {high})')
    return value


def _name(source, document):
    name = document.get('name')
    if name is None or name == '':
        return pathlib.Path(source).stem[:NAME_LIMIT]
    if isinstance(name, (dict, list, bool)) or len(str(name)) > NAME_LIMIT:
        raise TireFileError(f'{source}: name must be a text of at most {NAME_LIMIT} '
                            f'characters, got {quote(name)}')
    return str(name)


def tire_from_dict(document, source='<dict>'):
    """Validate a parsed tire document and build a ``Tire``."""
    source = quote_path(source)
    if not isinstance(document, dict):
        got = 'nothing (an empty file)' if document is None else type(document).__name__
        raise TireFileError(f'{source}: a tire file is a mapping, got {got}')
    unknown = set(document) - KNOWN_TOP
    if unknown:
        raise TireFileError(f'{source}: unknown field(s) {_keys(unknown)} '
                            f'(units go in the key, e.g. youngs_modulus_Pa)')
    for section in ('shell', 'foundation', 'loss', 'validity'):
        if section in document and not isinstance(document[section], dict):
            raise TireFileError(f'{source}: {section} must be a mapping of fields, got '
                                f'{quote(document[section])}')
    values = {'name': _name(source, document)}
    for spec, required in ((FIELDS, True), (OPTIONAL, False)):
        for key_path, (attr, low, high, inclusive) in spec.items():
            dotted = '.'.join(key_path)
            node = document
            for key in key_path:
                node = node.get(key) if isinstance(node, dict) else None
            if node is None:
                if required:
                    raise TireFileError(f'{source}: missing field {dotted}')
                continue
            values[attr] = _number(source, dotted, node, low, high, inclusive)
    law_keys = _loss_law(source, document.get('loss') or {}, values)
    for section in ('shell', 'foundation', 'loss', 'validity'):
        known = {k[1] for k in list(FIELDS) + list(OPTIONAL) if k[0] == section}
        if section == 'loss':
            known |= law_keys
        extra = set(document.get(section) or {}) - known
        if extra:
            hint = '' if section != 'loss' or law_keys else (
                " (a loss law's own numbers follow its name, loss.law)")
            raise TireFileError(f'{source}: unknown field(s) in {section}: {_keys(extra)}{hint}')
    if values['outer_radius_m'] <= values['structural_radius_m']:
        raise TireFileError(f'{source}: shell.outer_radius_m must exceed '
                            f'shell.structural_radius_m (a0 > a)')
    tire = Tire(**values)
    if tire.loss_law:
        try:
            loss_registry.law_for(tire)
        except LossLawError as exc:
            raise TireFileError(f'{source}: loss.law {quote(tire.loss_law)}: {exc}') from None
    return tire


def _loss_law(source, loss, values):
    """
    Read ``loss.law`` and the law's own numbers into ``values``; return the keys they use.

    The name is looked up among the registered laws only (never imported as a path); each of
    the law's ``PARAMETERS`` must be a number in its range.
    """
    if LAW_KEY not in loss:
        return set()
    name = loss[LAW_KEY]
    try:
        cls = loss_registry.law_class(name)
    except LossLawError as exc:
        raise TireFileError(f'{source}: loss.law {quote(name)}: {exc}') from None
    parameters = {}
    for key, (low, high) in cls.PARAMETERS.items():
        if loss.get(key) is None:
            raise TireFileError(f'{source}: loss.law {quote(name)}: missing field loss.{key} '
                                f"(the law's parameters: "
                                f'{", ".join("loss." + k for k in cls.PARAMETERS)})')
        parameters[key] = _number(source, f'loss.{key}', loss[key], low, high, True)
    values['loss_law'] = name
    values['loss_parameters'] = tuple(sorted(parameters.items()))
    return {LAW_KEY} | set(cls.PARAMETERS)


def tire_from_record(record, source='<record>'):
    """
    Validate a flat tire record (``Tire.as_dict()``, as a table header stores it); a ``Tire``.

    The same checks as a tire file's (``tire_from_dict``): a table's tire is data from anyone
    too, and an outer radius of 0 in it made every lookup divide by zero.
    """
    names = [f.name for f in dataclasses.fields(Tire)]
    # A record from before loss laws were named (issue 15) lacks the last two.
    older = set(names) - {'loss_law', 'loss_parameters'}
    if not isinstance(record, dict) or set(record) not in (set(names), older):
        got = _keys(record) if isinstance(record, dict) else quote(record)
        raise TireFileError(f'{source}: a tire record has the entries {", ".join(names)}; '
                            f'got {got}')
    document = {'name': record['name']}
    for key_path, (attr, *_rest) in list(FIELDS.items()) + list(OPTIONAL.items()):
        node = document
        for key in key_path[:-1]:
            node = node.setdefault(key, {})
        node[key_path[-1]] = record[attr]
    law = record.get('loss_law') or ''
    pairs = record.get('loss_parameters') or ()
    if not (isinstance(pairs, (list, tuple)) and all(
            isinstance(p, (list, tuple)) and len(p) == 2 and isinstance(p[0], str)
            for p in pairs)) or not isinstance(law, str) or (pairs and not law):
        raise TireFileError(f'{source}: malformed loss law entries in a tire record: '
                            f'{quote(law)}, {quote(pairs)}')
    if law:
        document['loss'][LAW_KEY] = law
        document['loss'].update(dict(pairs))
    return tire_from_dict(document, source=source)


def tire_to_dict(tire, description='', provenance=''):
    """Return the YAML document for a ``Tire`` (the inverse of ``tire_from_dict``)."""
    document = {'name': tire.name}
    if description:
        document['description'] = description
    if provenance:
        document['provenance'] = provenance
    for key_path, (attr, *_rest) in list(FIELDS.items()) + list(OPTIONAL.items()):
        node = document
        for key in key_path[:-1]:
            node = node.setdefault(key, {})
        node[key_path[-1]] = float(getattr(tire, attr))
    if tire.loss_law:
        document['loss'][LAW_KEY] = tire.loss_law
        document['loss'].update({key: float(value) for key, value in tire.loss_parameters})
    return document


def save_tire(tire, path, description='', provenance='', overwrite=False):
    """
    Write a tire YAML file; refuses to replace an existing file unless ``overwrite``.

    The document is validated as ``load_tire`` will read it, so a file that would not load
    (say, a negative inflation pressure) is never written.
    """
    path = pathlib.Path(path)
    document = tire_to_dict(tire, description, provenance)
    tire_from_dict(document, source=str(path))
    text = yaml.safe_dump(document, sort_keys=False)
    try:
        if path.exists() and not overwrite:
            raise TireFileError(f'{quote_path(path)} exists; pass overwrite to replace it')
        path.write_text('# tire_shell_ros tire file, SI units (written by tire-shell '
                        'calibrate)\n' + text)
    except OSError as exc:
        raise TireFileError(f'{quote_path(path)}: cannot write the tire file: '
                            f'{exc.strerror or exc}') from None
    return path
