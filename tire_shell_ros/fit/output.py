"""
The fitted tire files of ``tire-shell fit``: one ``<base>_<name>.yaml`` per tire alias.

Part of ``tire_shell_ros.fit`` (after ``table``). A fitted file is its base file with the
fitted values, ``name`` and ``provenance`` replaced in place, so its key order and comments
stay (a changed value's comment says it was fitted and what the base file had). The edited
text is parsed back and must equal the intended document, else the document is written plainly
(same structure, no comments); either way it is checked with ``tire_file.tire_from_dict`` as
``load_tire`` will check it. An existing file is never replaced without ``overwrite``.
"""

import os
import pathlib

import yaml

from tire_shell_ros.bounded_yaml import parse_bounded_yaml, YamlRefused
from tire_shell_ros.quoting import quote_path
from tire_shell_ros.tire_file import tire_from_dict, TireFileError

# Width at which the provenance text is wrapped in the file (its first line starts after the
# key, at about column 12).
YAML_WIDTH = 84


class OutputError(ValueError):
    """A fitted tire file that cannot be written (exists, unwritable), with the path."""


def fitted_name(base_name, set_name):
    """Return the fitted tire's name, ``<base tire name>_<observation set name>``."""
    return f'{base_name}_{set_name}'


def provenance_text(result, alias):
    """Say what was fitted to what: the observation file, the free keys, the cost."""
    observation_set = result.observation_set
    document = observation_set.tires[alias]
    fitted = []
    for entry, value, se in zip(observation_set.free, result.x, result.std_x):
        if alias in entry.aliases:
            shared = f', shared with {", ".join(a for a in entry.aliases if a != alias)}' \
                if len(entry.aliases) > 1 else ''
            fitted.append(f'{entry.key} = {value:.8g} +- {se:.2g} (was {entry.start:.8g}'
                          f'{shared})')
    count = len(observation_set.observations)
    text = (f'tire-shell fit {observation_set.name!r} ({pathlib.Path(observation_set.path).name},'
            f' {count} observations, cost {result.cost:.6g}) from {document.name}: '
            + ('; '.join(fitted) if fitted else 'no value of this tire was free') + '.')
    base = document.document.get('provenance')
    if isinstance(base, str) and base:
        text += f' Base file: {" ".join(base.split())}'
    return text


def _scalar_text(value, width=YAML_WIDTH):
    """YAML text of one scalar, as the safe dumper writes it (no document end marker)."""
    text = yaml.safe_dump(value, width=width, allow_unicode=True)
    if text.endswith('\n...\n'):
        text = text[:-len('\n...\n')]
    return text.rstrip('\n')


def _value_nodes(node, prefix=()):
    """Yield (dotted key, scalar value node) of a composed YAML mapping, depth first."""
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            if isinstance(key, yaml.ScalarNode):
                yield from _value_nodes(value, prefix + (key.value,))
    elif isinstance(node, yaml.ScalarNode) and prefix:
        yield '.'.join(prefix), node


def _edited_text(text, replacements, header):
    """
    Return ``text`` with scalar values replaced in place, or None where it cannot be done.

    ``replacements`` maps a dotted key to (new YAML text, comment or None); a comment replaces
    the rest of the value's line when nothing but a comment follows the value there (a flow
    mapping's next entries stay).
    """
    try:
        nodes = dict(_value_nodes(yaml.compose(text, Loader=yaml.SafeLoader)))
    except yaml.YAMLError:
        return None
    if any(key not in nodes for key in replacements):
        return None
    edits = []
    for key, (new, comment) in replacements.items():
        node = nodes[key]
        start, end = node.start_mark.index, node.end_mark.index
        line_end = text.find('\n', end)
        line_end = len(text) if line_end < 0 else line_end
        rest = text[end:line_end].strip()
        if comment is not None and (not rest or rest.startswith('#')):
            end = line_end               # the value ends its line: its comment is replaced
            new = f'{new}  # {comment}'
        elif text[start:end].endswith('\n'):
            new += '\n'                  # a block scalar's span ends with its line
        edits.append((start, end, new))
    edits.sort(reverse=True)
    for (start, end, _new), (next_start, next_end, _n) in zip(edits[1:], edits):
        if end > next_start:
            return None                  # overlapping spans: do not guess
    for start, end, new in edits:
        text = text[:start] + new + text[end:]
    return header + text


def fitted_document_text(result, alias):
    """
    Return (document, YAML text) of the fitted tire file of one alias.

    Raises
    ------
    TireFileError
        The fitted document makes no tire (cannot happen within valid bounds).

    """
    observation_set = result.observation_set
    base = observation_set.tires[alias]
    values = result.parameters[alias]
    name = fitted_name(base.name, observation_set.name)
    provenance = provenance_text(result, alias)
    document = base.document_with(values)
    document['name'] = name
    document['provenance'] = provenance
    header = (f'# Fitted by tire-shell fit to {observation_set.name!r} '
              f'({pathlib.Path(observation_set.path).name}) from {base.name}; see provenance.\n')
    replacements = {'name': (_scalar_text(name), None),
                    'provenance': (_scalar_text(provenance), None)}
    for key, value in values.items():
        note = _comment(base, key)
        replacements[key] = (_scalar_text(float(value)),
                             f'fitted (base {base.value(key):.10g}' + (f': {note})' if note
                                                                        else ')'))
    text = _edited_text(base.text, replacements, header)
    try:
        same = text is not None and parse_bounded_yaml(text) == document
    except YamlRefused:
        same = False
    if not same:
        text = header + yaml.safe_dump(document, sort_keys=False, width=YAML_WIDTH,
                                       allow_unicode=True)
    tire_from_dict(parse_bounded_yaml(text), source=name)
    return document, text


def _comment(base, key):
    """Return the base file's comment on a key's line (empty if none)."""
    nodes = dict(_value_nodes(yaml.compose(base.text, Loader=yaml.SafeLoader)))
    node = nodes.get(key)
    if node is None:
        return ''
    line_end = base.text.find('\n', node.end_mark.index)
    rest = base.text[node.end_mark.index:None if line_end < 0 else line_end]
    return rest.split('#', 1)[1].strip() if '#' in rest else ''


def output_paths(observation_set, out_dir):
    """Return {alias: path} of the fitted tire files an observation set makes in ``out_dir``."""
    return {alias: pathlib.Path(out_dir) / f'{fitted_name(document.name, observation_set.name)}'
                                           '.yaml'
            for alias, document in observation_set.tires.items()}


def refuse_existing(paths):
    """Raise ``OutputError`` for the first of ``paths`` that exists (checked before a fit)."""
    for path in paths:
        if os.path.lexists(path):
            raise OutputError(f'{quote_path(path)} exists; pass --overwrite to replace it')


def write_fitted_tires(result, out_dir, overwrite=False):
    """
    Write one fitted tire file per alias into ``out_dir`` (made if missing).

    All files are prepared and every existing one refused before any is written.

    Returns
    -------
    dict
        {alias: path written}.

    Raises
    ------
    OutputError
        A file exists (and not ``overwrite``) or cannot be written.

    """
    out_dir = pathlib.Path(out_dir)
    texts = {}
    for alias in result.observation_set.tires:
        try:
            document, text = fitted_document_text(result, alias)
        except TireFileError as exc:
            raise OutputError(str(exc)) from None
        texts[alias] = (out_dir / f'{document["name"]}.yaml', text)
    if not overwrite:
        refuse_existing(path for path, _text in texts.values())
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        for path, text in texts.values():
            with open(path, 'w' if overwrite else 'x', encoding='utf-8') as handle:
                handle.write(text)
    except OSError as exc:
        raise OutputError(f'{quote_path(exc.filename or out_dir)}: cannot write the fitted '
                          f'tire: {exc.strerror or exc}') from None
    return {alias: path for alias, (path, _text) in texts.items()}
