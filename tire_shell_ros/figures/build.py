"""Compute, draw and write every figure plus one long-format CSV of every plotted series."""

import csv
import pathlib
import time

from tire_shell_ros.figures import series

CSV_NAME = 'series.csv'
FORMATS = ('png', 'svg', 'pdf')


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
                  progress=None):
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
    figures = series.all_figures(tires, points)
    say(f'computed {len(figures)} figures at {points} points in '
        f'{time.perf_counter() - started:.1f} s')
    written = []
    for data in figures:
        tick = time.perf_counter()
        path = render.render(data, out / f'{data.key}.{fmt}', dpi=dpi or render.DPI)
        written.append(path)
        say(f'wrote {path} (Fig. {data.number}, {len(data.series)} series, '
            f'{time.perf_counter() - tick:.1f} s)')
    csv_path = out / CSV_NAME
    rows = write_csv(figures, csv_path)
    written.append(csv_path)
    say(f'wrote {csv_path} ({rows} rows) in {time.perf_counter() - started:.1f} s total')
    return written
