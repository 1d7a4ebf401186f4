"""
The BAG arguments of ``tire-shell process`` as named inputs, checked before any work.

An argument is

- a bag: a ``.mcap`` file, or a folder with a ``metadata.yaml``, or a folder with ``.mcap``
  files and no subfolder holding bag files (a split bag, or one whose recorder was killed
  before it wrote ``metadata.yaml``: one bag, as ``BagReader`` reads it);
- a folder holding bags: any other folder; its entries that are bags (folders and ``.mcap``
  files, one level down, hidden entries skipped) in name order. A folder of loose ``.mcap``
  files alone is one split bag by the rule above: give ``'drives/*.mcap'`` to take each file
  as a bag;
- a glob (``drives/*.mcap``, quoted so the shell leaves it): the bags among its matches, in
  name order; matches that are no bag (a README) are skipped.

Any other existing path is an input too, a folder with no bag in it included: the bag reader
says why it is no bag (alone, exit 2; among many, in that bag's summary). A path that does
not exist, or a glob that matches no bag, is refused before any work.

Each input is named after its bag (``bag.tire_table.bag_stem``: the folder's name, or the
``.mcap`` stem): its outputs are ``OUT/<name>/`` and ``OUT/<name>.<fmt>``, so two inputs with
one name are refused, naming both, before any bag is read.
"""

import dataclasses
import glob
import os
import pathlib

from tire_shell_ros.bag.folder import METADATA_FILE
from tire_shell_ros.bag.tire_table import bag_stem
from tire_shell_ros.quoting import quote, quote_path

GLOB_CHARACTERS = frozenset('*?[')


class InputError(ValueError):
    """A BAG argument names nothing usable, or two inputs share a name (a usage error)."""


@dataclasses.dataclass(frozen=True)
class BagInput:
    """One input bag: the name of its outputs and its path (absolute)."""

    name: str
    path: str


def is_pattern(argument):
    """Tell whether an argument is a glob: it has ``*?[`` and no path has that name."""
    return bool(GLOB_CHARACTERS & set(argument)) and not os.path.lexists(argument)


def _bag_files(path):
    """Return (has metadata.yaml, has .mcap files, has subfolders with either) of a folder."""
    meta = mcap = nested = False
    with os.scandir(path) as entries:
        for entry in entries:
            if entry.name == METADATA_FILE:
                meta = True
            elif entry.name.endswith('.mcap') and entry.is_file():
                mcap = True
            elif not entry.name.startswith('.') and entry.is_dir():
                nested = nested or _bag_files_inside(entry.path)
    return meta, mcap, nested


def _bag_files_inside(path):
    try:
        with os.scandir(path) as entries:
            return any(e.name == METADATA_FILE or e.name.endswith('.mcap') for e in entries)
    except OSError:
        return False


def is_bag(path):
    """
    Tell whether ``path`` is one bag (module docstring).

    A folder is one bag if it has a ``metadata.yaml``, or ``.mcap`` files and no subfolder
    with bag files (then its ``.mcap`` files are bags of a folder holding bags).
    """
    path = pathlib.Path(path)
    if path.is_file():
        return path.suffix == '.mcap' or path.name == METADATA_FILE
    if not path.is_dir():
        return False
    try:
        meta, mcap, nested = _bag_files(path)
    except OSError:
        return True           # unreadable: a bag to report, not a folder to look into
    return meta or (mcap and not nested)


def _bags_in(folder):
    """Return the bags one level inside a folder that is no bag, in name order."""
    with os.scandir(folder) as entries:
        names = sorted(e.name for e in entries if not e.name.startswith('.'))
    return [os.path.join(folder, name) for name in names if is_bag(os.path.join(folder, name))]


def expand(arguments):
    """
    Return the inputs the BAG arguments name, and whether they are several (module docstring).

    Parameters
    ----------
    arguments : sequence of str
        The command line's BAG arguments.

    Returns
    -------
    (list of BagInput, bool)
        The inputs in argument order, and True when the output is a folder of bags: more than
        one argument, or a folder holding bags, or a glob (even one that matches one bag, so
        the layout follows the command, not what the pattern happened to match).

    Raises
    ------
    InputError
        If an argument names nothing, a folder or glob holds no bag, or two inputs share a
        name.

    """
    paths, several = [], len(arguments) > 1
    for argument in arguments:
        if is_pattern(argument):
            several = True
            found = [m for m in sorted(glob.glob(argument)) if is_bag(m)]
            if not found:
                raise InputError(f'{quote(argument)} matches no bag (no .mcap file or bag '
                                 'folder)')
            paths.extend(found)
        elif not os.path.lexists(argument):
            raise InputError(f'{quote_path(argument)}: no such bag, folder or file')
        elif os.path.isdir(argument) and not is_bag(argument) and (
                found := _bags_in(argument)):
            several = True
            paths.extend(found)
        else:
            paths.append(argument)
    inputs = [BagInput(bag_stem(p), os.path.abspath(p)) for p in paths]
    check_names(inputs)
    return inputs, several


def check_names(inputs):
    """
    Refuse two inputs with one name, or a name that cannot be a file name in OUT.

    Raises
    ------
    InputError
        Naming the inputs (both paths).

    """
    seen = {}
    for item in inputs:
        if item.name in ('', '.', '..'):
            raise InputError(f'{quote_path(item.path)}: its name {quote(item.name)} cannot '
                             'name an output')
        if item.name in seen:
            other = seen[item.name]
            what = ('is given twice' if other.path == item.path
                    else f'and {quote_path(other.path)} are both named {quote(item.name)}')
            raise InputError(f'{quote_path(item.path)} {what}: their outputs would be one '
                             f'{quote(item.name)} in OUT; rename one or process them apart')
        seen[item.name] = item


def check_outside(inputs, out_dir):
    """
    Refuse an input that is (inside) OUT, or holds OUT: ``--overwrite`` could delete it.

    Raises
    ------
    InputError
        Naming the input.

    """
    target = pathlib.Path(out_dir).resolve()
    for item in inputs:
        source = pathlib.Path(item.path).resolve()
        if source == target or target in source.parents or source in target.parents:
            raise InputError(f'the input {quote_path(item.path)} and the output '
                             f'{quote_path(out_dir)} overlap: write the outputs somewhere '
                             'else')
