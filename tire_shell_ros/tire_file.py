"""
Read and write tire YAML files (SI units) and turn them into ``model.Tire``.

A tire file names every constant with its unit in the key; a missing field, a non-number, a
value out of its physical range or an unknown key gets a ``TireFileError`` naming the file and
the field.
"""

import math
import pathlib

import yaml

from tire_shell_ros import paths
from tire_shell_ros.model.tire import Tire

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


class TireFileError(ValueError):
    """A tire file that cannot be used, with the file and field in the message."""


def resolve_tire_path(name_or_path):
    """Return the YAML path for a shipped tire name or a user's file path."""
    candidate = pathlib.Path(str(name_or_path)).expanduser()
    if candidate.suffix in ('.yaml', '.yml') or candidate.exists():
        if not candidate.is_file():
            raise TireFileError(f'tire file {candidate} does not exist')
        return candidate
    shipped = paths.tires_dir() / f'{name_or_path}.yaml'
    if shipped.is_file():
        return shipped
    names = ', '.join(sorted(p.stem for p in paths.tires_dir().glob('*.yaml')))
    raise TireFileError(f'unknown tire {name_or_path!r}: give a YAML path or one of: {names}')


def load_tire(name_or_path):
    """Load a tire by shipped name (``bias_ply_7.50x14``) or YAML path."""
    path = resolve_tire_path(name_or_path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise TireFileError(f'{path}: cannot read tire YAML: {exc}') from None
    return tire_from_dict(document, source=str(path))


def tire_from_dict(document, source='<dict>'):
    """Validate a parsed tire document and build a ``Tire``."""
    if not isinstance(document, dict):
        raise TireFileError(f'{source}: a tire file is a mapping, got {type(document).__name__}')
    unknown = set(document) - KNOWN_TOP
    if unknown:
        raise TireFileError(f'{source}: unknown field(s) {sorted(unknown)} '
                            f'(units go in the key, e.g. youngs_modulus_Pa)')
    values = {'name': str(document.get('name') or pathlib.Path(source).stem)}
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
            if isinstance(node, bool) or not isinstance(node, (int, float)):
                raise TireFileError(f'{source}: field {dotted} must be a number in SI units, '
                                    f'got {node!r}')
            value = float(node)
            ok = math.isfinite(value) and value <= high and (
                value >= low if inclusive else value > low)
            if not ok:
                bound = '>=' if inclusive else '>'
                raise TireFileError(f'{source}: field {dotted} = {value!r} is out of range '
                                    f'(must be {bound} {low} and <= {high})')
            values[attr] = value
    for section in ('shell', 'foundation', 'loss', 'validity'):
        known = {k[1] for k in list(FIELDS) + list(OPTIONAL) if k[0] == section}
        extra = set(document.get(section) or {}) - known
        if extra:
            raise TireFileError(f'{source}: unknown field(s) in {section}: {sorted(extra)}')
    if values['outer_radius_m'] <= values['structural_radius_m']:
        raise TireFileError(f'{source}: shell.outer_radius_m must exceed '
                            f'shell.structural_radius_m (a0 > a)')
    return Tire(**values)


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
    return document


def save_tire(tire, path, description='', provenance='', overwrite=False):
    """Write a tire YAML file; refuses to replace an existing file unless ``overwrite``."""
    path = pathlib.Path(path)
    if path.exists() and not overwrite:
        raise TireFileError(f'{path} exists; pass overwrite to replace it')
    text = yaml.safe_dump(tire_to_dict(tire, description, provenance), sort_keys=False)
    path.write_text('# tire_shell_ros tire file, SI units (written by tire-shell calibrate)\n'
                    + text)
    return path
