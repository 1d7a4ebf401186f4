"""
Vehicle files: which MuJoCo model, which tire, which bodies are the wheels (no MuJoCo here).

A vehicle file is YAML (``config/vehicles/<name>.yaml``, or a user's path)::

    name: sedan_7.50x14
    model: sedan_7.50x14.xml        # MJCF, relative to this file
    tire: bias_ply_7.50x14           # shipped tire name or tire YAML path
    chassis_body: chassis            # the free-joint body: base_link
    wheels:                          # namespace -> body, strut, contact geom, JointState name
      fl: {body: fl_wheel, strut: fl_strut, geom: fl_tire, joint: fl_wheel_joint}

The physics (masses, springs, dampers, geometry) is the model's; this file ties it to the tire
and to the ROS graph. Read within the same limits as tire files (``bounded_yaml``).
"""

import dataclasses
import pathlib

from tire_shell_ros import paths
from tire_shell_ros.bounded_yaml import load_bounded_yaml, YamlRefused
from tire_shell_ros.quoting import quote, quote_path

VEHICLE_FILE_LIMIT_BYTES = 64 * 1024
# The MJCF model is parsed by MuJoCo, whole: a vehicle of bodies and joints is kilobytes.
MODEL_FILE_LIMIT_BYTES = 4 * 1024 * 1024
DEFAULT_VEHICLE = 'sedan_7.50x14'
WHEEL_KEYS = ('body', 'strut', 'geom', 'joint')
TOP_KEYS = {'name', 'description', 'model', 'tire', 'chassis_body', 'wheels'}
NAME_LIMIT = 256


class VehicleFileError(ValueError):
    """A vehicle file that cannot be used: the message names the file and the field."""


@dataclasses.dataclass(frozen=True)
class WheelSpec:
    """One wheel: ROS namespace, MJCF body, strut joint and contact geom, JointState name."""

    name: str
    body: str
    strut: str
    geom: str
    joint: str


@dataclasses.dataclass(frozen=True)
class VehicleSpec:
    """A vehicle file's content, checked (``load_vehicle``)."""

    name: str
    description: str
    path: pathlib.Path
    model_path: pathlib.Path
    tire: str
    chassis_body: str
    wheels: tuple[WheelSpec, ...]

    @property
    def wheel_names(self):
        """The wheel namespaces, in file order."""
        return tuple(w.name for w in self.wheels)


def vehicles_dir():
    """Return the directory of the shipped vehicle files."""
    return paths.config_dir() / 'vehicles'


def resolve_vehicle_path(name_or_path):
    """Return the YAML path of a shipped vehicle name or a user's file path."""
    text = str(name_or_path)
    candidate = pathlib.Path(text).expanduser()
    try:
        if candidate.suffix in ('.yaml', '.yml') or '/' in text or candidate.exists():
            if candidate.is_file():
                return candidate
            raise VehicleFileError(f'vehicle file {quote_path(candidate)} does not exist or is '
                                   'not a regular file')
        shipped = vehicles_dir() / f'{text}.yaml'
        if shipped.is_file():
            return shipped
    except (OSError, ValueError) as exc:
        if isinstance(exc, VehicleFileError):
            raise
        raise VehicleFileError(f'vehicle {quote(text)} is neither a shipped name nor a '
                               f'readable path ({getattr(exc, "strerror", None) or exc})'
                               ) from None
    names = ', '.join(sorted(p.stem for p in vehicles_dir().glob('*.yaml')))
    raise VehicleFileError(f'unknown vehicle {quote(text)}: give a YAML path or one of: {names}')


def _text(source, document, key, required=True):
    value = document.get(key)
    if value is None or value == '':
        if required:
            raise VehicleFileError(f'{source}: missing field {key}')
        return ''
    if not isinstance(value, str) or len(value) > NAME_LIMIT * 4:
        raise VehicleFileError(f'{source}: field {key} must be a text, got {quote(value)}')
    return value


def _wheel(source, name, entry):
    if not isinstance(name, str) or not name.strip('/') or len(name) > NAME_LIMIT:
        raise VehicleFileError(f'{source}: wheel name {quote(name)} is not a namespace')
    if not isinstance(entry, dict):
        raise VehicleFileError(f'{source}: wheels.{name} must be a mapping of '
                               f'{", ".join(WHEEL_KEYS)}, got {quote(entry)}')
    unknown = set(entry) - set(WHEEL_KEYS)
    if unknown:
        raise VehicleFileError(f'{source}: unknown field(s) in wheels.{name}: '
                               f'{", ".join(sorted(map(str, unknown)))}')
    values = {key: _text(source, entry, key) for key in WHEEL_KEYS}
    return WheelSpec(name=name.strip('/'), **values)


def vehicle_from_dict(document, path):
    """Validate a parsed vehicle document read from ``path``; return a ``VehicleSpec``."""
    path = pathlib.Path(path)
    source = quote_path(path)
    if not isinstance(document, dict):
        raise VehicleFileError(f'{source}: a vehicle file is a mapping, got '
                               f'{type(document).__name__}')
    unknown = set(document) - TOP_KEYS
    if unknown:
        raise VehicleFileError(f'{source}: unknown field(s) '
                               f'{", ".join(sorted(map(str, unknown)))}')
    wheels = document.get('wheels')
    if not isinstance(wheels, dict) or not wheels:
        raise VehicleFileError(f'{source}: wheels must map each wheel namespace to its body, '
                               'strut, geom and joint')
    specs = tuple(_wheel(source, name, entry) for name, entry in wheels.items())
    for key in ('body', 'strut', 'geom', 'joint'):
        seen = [getattr(w, key) for w in specs]
        if len(set(seen)) != len(seen):
            raise VehicleFileError(f'{source}: two wheels share a {key}: {", ".join(seen)}')
    model = pathlib.Path(_text(source, document, 'model')).expanduser()
    if not model.is_absolute():
        model = path.parent / model
    try:
        size = model.stat().st_size if model.is_file() else None
    except OSError:
        size = None
    if size is None:
        raise VehicleFileError(f'{source}: model {quote_path(model)} does not exist or is not '
                               'a regular file')
    if size > MODEL_FILE_LIMIT_BYTES:
        raise VehicleFileError(f'{source}: model {quote_path(model)} is {size} bytes, more than '
                               f'the {MODEL_FILE_LIMIT_BYTES}-byte limit')
    return VehicleSpec(
        name=_text(source, document, 'name', required=False)[:NAME_LIMIT] or path.stem,
        description=_text(source, document, 'description', required=False),
        path=path, model_path=model, tire=_text(source, document, 'tire'),
        chassis_body=_text(source, document, 'chassis_body'), wheels=specs)


def load_vehicle(name_or_path=DEFAULT_VEHICLE):
    """Load a vehicle file by shipped name (``sedan_7.50x14``) or YAML path."""
    path = resolve_vehicle_path(name_or_path)
    try:
        document = load_bounded_yaml(path, limit_bytes=VEHICLE_FILE_LIMIT_BYTES)
    except YamlRefused as exc:
        raise VehicleFileError(f'{quote_path(path)}: cannot read vehicle YAML: {exc}') from None
    return vehicle_from_dict(document, path)
