"""Compute, draw and write every figure plus one long-format CSV of every plotted series."""

import csv
import dataclasses
import pathlib
import time

from tire_shell_ros.figures import series
from tire_shell_ros.model.units import INCH_m, PSI_Pa

CSV_NAME = 'series.csv'
FORMATS = ('png', 'svg', 'pdf')
# The shell constants a figure's note names when a constant set changes them (the loss law's
# own coefficient is in every note already): (attribute, symbol, factor SI -> unit, format).
NOTED_CONSTANTS = (('thickness_m', 'h', 1.0 / INCH_m, '{:.3f} in'),
                   ('youngs_modulus_Pa', 'E', 1.0 / PSI_Pa, '{:.0f} psi'),
                   ('structural_radius_m', 'a', 1.0 / INCH_m, '{:.3f} in'))


def constants_note(label, tires, reference):
    """
    Say which constants of ``tires`` differ from ``reference`` (same order), for a note line.

    Returns e.g. ``'report fit: E = 1805 psi'``; only ``label`` if none differs.
    """
    changed = []
    for attribute, symbol, factor, shown in NOTED_CONSTANTS:
        values = {getattr(t, attribute) for t in tires}
        before = {getattr(t, attribute) for t in reference}
        if values != before and len(values) == 1:
            changed.append(f'{symbol} = {shown.format(values.pop() * factor)}')
    return f'{label}: {", ".join(changed)}' if changed else label


def write_csv(figures, path):
    """Write ``series.csv_rows`` to ``path`` (10 significant digits) and return the row count."""
    count = 0
    with open(path, 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(series.CSV_HEADER)
        for fig, name, x, x_unit, y, y_unit in series.csv_rows(figures):
            writer.writerow((fig, name, f'{x:.10g}', x_unit, f'{y:.10g}', y_unit))
            count += 1
    return count


def write_figures(out_dir, tires, *, points=series.DEFAULT_POINTS, fmt='png', dpi=None,
                  progress=None, tick=None, note=''):
    """
    Write every figure as ``<key>.<fmt>`` and ``series.csv`` into ``out_dir``.

    Parameters
    ----------
    out_dir : path-like
        Output folder, created if missing; existing figure files of the same names are
        replaced (they are generated output).
    tires : sequence of Tire
        The tires to compare (the report's two 7.50x14 tires).
    points : int
        Speed samples over 0-120 mph (and the resolution of the profile figures).
    fmt : {'png', 'svg', 'pdf'}
        Image format.
    dpi : float, optional
        Raster resolution; default ``render.DPI``.
    progress : callable, optional
        Called with one line of text per written file.
    tick : callable, optional
        Called as ``tick(done, total)`` after each written file (total: the images and the
        CSV), for a progress bar.
    note : str, optional
        Appended to every figure's note line (e.g. which constant set drew it).

    Returns
    -------
    list of pathlib.Path
        The image files, then the CSV.

    """
    from tire_shell_ros.figures import render  # matplotlib only when drawing

    if fmt not in FORMATS:
        raise ValueError(f'format must be one of {FORMATS}, not {fmt!r}')
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda _text: None)
    started = time.perf_counter()
    count = tick or (lambda _done, _total: None)
    figures = series.all_figures(tires, points)
    if note:
        figures = [dataclasses.replace(data, note=f'{data.note}; {note}') for data in figures]
    say(f'computed {len(figures)} figures at {points} points in '
        f'{time.perf_counter() - started:.1f} s')
    written = []
    total = len(figures) + 1
    for data in figures:
        begun = time.perf_counter()
        path = render.render(data, out / f'{data.key}.{fmt}', dpi=dpi or render.DPI)
        written.append(path)
        say(f'wrote {path} (Fig. {data.number}, {len(data.series)} series, '
            f'{time.perf_counter() - begun:.1f} s)')
        count(len(written), total)
    csv_path = out / CSV_NAME
    rows = write_csv(figures, csv_path)
    written.append(csv_path)
    count(len(written), total)
    say(f'wrote {csv_path} ({rows} rows) in {time.perf_counter() - started:.1f} s total')
    return written
