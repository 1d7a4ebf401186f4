"""
Loss laws by name: the shipped ones, and a user's own from an installed package.

A plug-in law is a ``model.loss_laws.LossLaw`` subclass in an installed Python package that
registers it under the entry-point group ``tire_shell_ros.loss_laws`` (``NAME = module:Class``
in its ``pyproject.toml``). A tire file names a law by that NAME (``loss: {law: NAME, ...}``),
never by a module path: a name is a plain identifier, looked up among the shipped laws and the
registered entry points only, so a tire file from elsewhere cannot make this process import
code the user did not install. The lookup is the Python packaging system's (installed
distributions' metadata, ``importlib.metadata``); the model reads no file of its own.

Which law runs: an explicit choice (``solve(..., loss=NAME)``, the CLI's ``--loss``, the
node's ``loss_law``) if given, else the tire file's ``loss.law``, else ``viscous``.
"""

import importlib.metadata
import re

from tire_shell_ros.model.loss_laws import (
    BRANCHES,
    LossLaw,
    LossLawError,
    SHIPPED,
    VISCOUS,
)

ENTRY_POINT_GROUP = 'tire_shell_ros.loss_laws'
# A law's name: an identifier, no module path (no ':', '.', '/'), at most 64 characters.
NAME_PATTERN = re.compile(r'[A-Za-z][A-Za-z0-9_-]{0,63}')
# Plug-in classes found so far, by name (entry points are read once per process and name).
_FOUND = {}


def check_name(name):
    """Return ``name`` if it is a well-formed law name; else raise ``LossLawError`` saying why."""
    if not isinstance(name, str):
        raise LossLawError(f'a loss law is named by a text, got {type(name).__name__}')
    if any(c in name for c in ':./\\'):
        raise LossLawError(f'loss law {_shown(name)} looks like a module or file path: a tire '
                           f'file names a registered law (entry point group '
                           f'{ENTRY_POINT_GROUP}), never code to import')
    if not NAME_PATTERN.fullmatch(name):
        raise LossLawError(f'loss law {_shown(name)} is not a law name (letters, digits, _ '
                           f'and -, starting with a letter, at most 64 characters)')
    return name


def _shown(name):
    text = repr(name)
    return text if len(text) <= 80 else text[:77] + '...'


def _entry_points():
    return importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)


def registered_names():
    """Return the names of every law this process can use: shipped, then installed plug-ins."""
    plugins = sorted({ep.name for ep in _entry_points()} - set(SHIPPED))
    return list(SHIPPED) + plugins


def law_class(name):
    """
    Return the ``LossLaw`` subclass registered under ``name``.

    Raises
    ------
    LossLawError
        A malformed name, none registered, or an entry point that fails to load or is not a
        ``LossLaw`` (the message names the law and what is wrong).

    """
    check_name(name)
    if name in SHIPPED:
        return SHIPPED[name]
    if name in _FOUND:
        return _FOUND[name]
    matches = [ep for ep in _entry_points() if ep.name == name]
    if not matches:
        raise LossLawError(f'loss law {_shown(name)} is not registered: the laws installed are '
                           f'{", ".join(registered_names())} (a plug-in registers under the '
                           f'entry point group {ENTRY_POINT_GROUP})')
    if len({ep.value for ep in matches}) > 1:
        raise LossLawError(f'loss law {_shown(name)} is registered by more than one package '
                           f'({", ".join(sorted(ep.value for ep in matches))})')
    try:
        cls = matches[0].load()
    except Exception as exc:
        raise LossLawError(f'loss law {_shown(name)} ({matches[0].value}) fails to load: '
                           f'{type(exc).__name__}: {exc}') from None
    if not (isinstance(cls, type) and issubclass(cls, LossLaw)):
        raise LossLawError(f'loss law {_shown(name)} ({matches[0].value}) is not a '
                           f'tire_shell_ros.model.loss_laws.LossLaw subclass')
    cls.name = name
    _FOUND[name] = cls
    return cls


def law_for(tire, loss=None):
    """
    Return the loss law that runs for ``tire``: a ``LossLaw`` instance (validated).

    Parameters
    ----------
    tire : Tire
        Its constants (and its tire file's ``loss.law`` and parameters).
    loss : LossLaw, str or None
        A law (returned as is), a law's name, optionally with a branch
        (``structural_inner``), or None: the tire file's law (viscous when it names none).

    Raises
    ------
    LossLawError
        Unknown law, or parameters the law refuses.

    """
    if isinstance(loss, LossLaw):
        return loss
    name = loss if loss else (getattr(tire, 'loss_law', '') or VISCOUS)
    branch = None
    if isinstance(name, str) and name not in SHIPPED:
        base, _, suffix = name.rpartition('_')
        if base in SHIPPED and suffix in BRANCHES and SHIPPED[base].kinked:
            name, branch = base, suffix
    cls = law_class(name)
    try:
        law = cls(tire, branch=branch)
    except LossLawError:
        raise
    except Exception as exc:
        raise LossLawError(f'loss law {_shown(name)} refuses tire {tire.name!r}: '
                           f'{type(exc).__name__}: {exc}') from None
    return law
