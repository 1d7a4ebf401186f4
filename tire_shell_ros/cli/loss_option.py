"""
The verbs' ``--loss LAW`` option: a loss law by its registered name, checked against the tire.

Default: the tire file's ``loss.law`` (viscous when it names none); an explicit ``--loss``
wins. A name that is not registered, looks like a module path, or whose parameters the tire
file does not give is a ``CliError`` (exit 2) naming the law, the tire file and what is wrong.
"""

from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.model import law_for, LossLawError, registered_names
from tire_shell_ros.quoting import quote, quote_path
from tire_shell_ros.tire_file import resolve_tire_path, TireFileError


def add_loss_argument(parser, help_text='loss law'):
    """Add ``--loss LAW`` (no choices: plug-ins register more names than argparse knows)."""
    parser.add_argument('--loss', default=None, metavar='LAW',
                        help=f'{help_text}: viscous, structural, combined or an installed '
                             "plug-in's name (default: the tire file's loss.law, else viscous)")


def loss_law(tire, name, tire_arg):
    """
    Return the ``LossLaw`` that runs for ``tire`` (``name``, else the tire file's law).

    Raises
    ------
    CliError
        The law cannot be used, with the law, the tire file and the reason.

    """
    try:
        return law_for(tire, name)
    except LossLawError as exc:
        try:
            where = quote_path(resolve_tire_path(tire_arg))
        except TireFileError:
            where = quote(str(tire_arg))
        shown = quote(name) if name else f'{quote(tire.loss_law)} (loss.law)'
        raise CliError(f'loss law {shown} for tire file {where}: {exc} (laws installed: '
                       f'{", ".join(registered_names())})') from None
