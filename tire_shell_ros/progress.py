"""
Progress of a long command: the one place that decides whether a bar is shown, and where.

Top-level layer (a helper for the layers above the model); it imports tqdm and nothing of the
package. The policy:

- A tqdm bar is shown only when standard output and standard error are both terminals and the
  command was not given ``--quiet``. Standard output is the issue's rule (a person is
  watching: ``tire-shell process ... > summary.json``, a pipe or CI give no bar); standard
  error must be a terminal too, since the bar is drawn there and its carriage-return redraws
  would otherwise fill a log file (``2> log``).
- The bar is drawn on standard error, so standard output carries only the command's results
  (its lines, ``--json``), never a redraw.
- Without a bar, counts (``update``) show nothing. A step note (``note``, the text callbacks
  ``build_table(progress=...)`` and ``process_bag(progress=...)`` take) is printed as a line
  ``<label>: <text>`` (or another prefix) on standard output, as these commands printed them
  before bars, unless ``--quiet``; with a bar it is the bar's trailing text instead.
- Result lines (``write``) are printed in every case, ``--quiet`` included, above the bar
  when there is one (``tqdm.write`` clears and redraws it).
"""

import os
import sys

from tqdm import tqdm

# Redraw at most this often [s]: a bar over a million messages must not cost a write each.
MIN_INTERVAL_S = 0.1
# Size of a terminal that reports none (a pseudo-terminal nobody sized): columns, lines.
FALLBACK_SIZE = (80, 24)
# A bar of unknown length (steps, not counts) shows its elapsed time and the last note.
UNKNOWN_TOTAL_FORMAT = '{desc} [{elapsed}{postfix}]'


def _is_terminal(stream):
    try:
        return bool(stream is not None and stream.isatty())
    except (AttributeError, ValueError, OSError):   # no isatty, or a closed stream
        return False


def _width(stream):
    """Return the terminal's width, or None where it reports none (0 columns)."""
    try:
        return os.get_terminal_size(stream.fileno()).columns or None
    except (AttributeError, ValueError, OSError):
        return None


def shows_bar(quiet=False, stdout=None, stderr=None):
    """
    Tell whether a command shows a progress bar (module docstring: the policy).

    Parameters
    ----------
    quiet : bool
        The command's ``--quiet``.
    stdout, stderr : file, optional
        The streams to judge; default ``sys.stdout`` and ``sys.stderr`` at the call.

    """
    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    return not quiet and _is_terminal(stdout) and _is_terminal(stderr)


class Progress:
    """
    Progress of one command or stage: a tqdm bar on a terminal, else plain lines or nothing.

    Parameters
    ----------
    label : str
        The bar's description and the prefix of its lines (``build-table``, ``process``).
    total : int, optional
        Units of work (bags, messages, files); None: a bar of steps, which shows elapsed time
        and the last note.
    unit : str
        Name of one unit (``bag``, ``msg``, ``file``).
    unit_scale : bool
        Show large counts as 1.2M (for messages).
    quiet : bool
        The command's ``--quiet``: no bar and no step lines.
    stdout, stderr : file, optional
        Where lines and the bar go; default ``sys.stdout`` and ``sys.stderr`` at creation.
    line_prefix : str, optional
        What a note's line starts with; default ``'<label>: '`` (``''`` for a command whose
        lines never had a prefix).

    Examples
    --------
    >>> with Progress('build-table', quiet=args.quiet) as bar:
    ...     table = build_table(tire, progress=bar.note)
    >>> with Progress('process', total=len(bags), unit='bag', quiet=args.quiet) as bar:
    ...     for bag in bags:
    ...         bar.write(f'{bag}: done')
    ...         bar.update()

    """

    def __init__(self, label, *, total=None, unit='it', unit_scale=False, quiet=False,
                 stdout=None, stderr=None, line_prefix=None):
        self.label = label
        self.line_prefix = f'{label}: ' if line_prefix is None else line_prefix
        self.quiet = quiet
        self._stdout = sys.stdout if stdout is None else stdout
        stderr = sys.stderr if stderr is None else stderr
        self.shown = shows_bar(quiet, self._stdout, stderr)
        self._bar = None
        if self.shown:
            # Follow the terminal's size as it is resized; a fixed one where it reports none
            # (tqdm would draw a bar of 0 columns, or hide it below row -1: nothing).
            sized = _width(stderr) is not None
            columns, lines = (None, None) if sized else FALLBACK_SIZE
            self._bar = tqdm(desc=label, total=total, unit=unit, unit_scale=unit_scale,
                             file=stderr, dynamic_ncols=sized, ncols=columns, nrows=lines,
                             leave=True, mininterval=MIN_INTERVAL_S,
                             bar_format=UNKNOWN_TOTAL_FORMAT if total is None else None)

    def update(self, count=1):
        """Count ``count`` more units done."""
        if self._bar is not None:
            self._bar.update(count)

    def set_total(self, total):
        """Change the number of units (known only once work started, e.g. messages)."""
        if self._bar is not None:
            self._bar.total = total
            self._bar.refresh()

    def note(self, text):
        """Show a step's text: the bar's trailing text, else a line (none with quiet)."""
        if self._bar is not None:
            self._bar.set_postfix_str(str(text))
        elif not self.quiet:
            print(f'{self.line_prefix}{text}', file=self._stdout, flush=True)

    def write(self, text):
        """Print a result line on standard output (above the bar when there is one)."""
        if self._bar is not None:
            tqdm.write(str(text), file=self._stdout)
            self._stdout.flush()
        else:
            print(text, file=self._stdout, flush=True)

    def close(self):
        """Finish the bar (it stays on the screen with its final count); idempotent."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        """Return the progress."""
        return self

    def __exit__(self, exc_type, exc, tb):
        """Close the bar."""
        self.close()
