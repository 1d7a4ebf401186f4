"""Draw a bag's load, drag, patch edges and speed against time (matplotlib Agg, no pyplot)."""

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

WHEEL_COLORS = {'/fl': '#1f77b4', '/fr': '#d62728', '/rl': '#2ca02c', '/rr': '#9467bd'}
SPARE_COLORS = ('#ff7f0e', '#8c564b', '#e377c2', '#7f7f7f', '#17becf')


def _color(ns, index):
    return WHEEL_COLORS.get(ns, SPARE_COLORS[index % len(SPARE_COLORS)])


def _thin(t, v, limit=4000):
    """Every k-th sample, so a 1 kHz hour does not make a 100 MB vector plot."""
    step = max(1, len(t) // limit)
    return t[::step], v[::step]


def render_bag(wheels, out_path, title='', dpi=110, image_format=None):
    """
    Write a four-panel PNG: load, drag, patch edges, wheel speed against time.

    Parameters
    ----------
    wheels : list of bag_series.WheelSeries
        The bag's wheels.
    out_path : path-like or binary file
        PNG (or any format matplotlib knows by the suffix) to write.
    title : str
        Figure title.
    dpi : int
        Resolution.
    image_format : str or None
        ``png``, ``svg``, ``pdf``...; None: from ``out_path``'s suffix (needed for a file).

    """
    figure = Figure(figsize=(9.0, 9.5), dpi=dpi)
    FigureCanvasAgg(figure)
    axes = figure.subplots(4, 1, sharex=True)
    panels = (
        (axes[0], 'vertical load [N]', lambda w: [('load_N', 1.0, '-')]),
        (axes[1], 'rolling drag [N]', lambda w: [('drag_N', 1.0, '-')]),
        (axes[2], 'patch edges x [mm], +x forward',
         lambda w: [('x_fwd_m', 1e3, '-'), ('x_aft_m', 1e3, '--')]),
    )
    for i, wheel in enumerate(wheels):
        color = _color(wheel.namespace, i)
        label = wheel.namespace.strip('/') or 'wheel'
        for ax, _ylabel, fields in panels:
            for field, scale, style in fields(wheel):
                if field in wheel.state:
                    t, v = _thin(*wheel.state[field])
                    ax.plot(t, v * scale, style, color=color, lw=0.9,
                            label=label if style == '-' else None)
        if 'wheel_speed' in wheel.inputs:
            t, omega = _thin(*wheel.inputs['wheel_speed'])
            axes[3].plot(t, omega, color=color, lw=0.9, label=label)
    for ax, ylabel, _fields in panels:
        ax.set_ylabel(ylabel, fontsize=9)
    axes[3].set_ylabel('wheel speed Ω [rad/s]', fontsize=9)
    axes[3].set_xlabel('time from bag start [s]')
    axes[2].text(0.01, 0.04, 'solid: forward edge, dashed: aft edge', fontsize=7,
                 transform=axes[2].transAxes)
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, ncol=4, loc='upper right')
        if not ax.lines:
            ax.text(0.5, 0.5, 'not in this bag', ha='center', va='center',
                    transform=ax.transAxes, color='0.5')
    if wheels and any('flags' in w.state for w in wheels):
        flagged = [np.count_nonzero(w.state['flags'][1]) for w in wheels if 'flags' in w.state]
        title = f'{title}  ({sum(flagged)} flagged estimates)' if title else ''
    figure.suptitle(title, fontsize=11)
    figure.tight_layout()
    figure.savefig(out_path, format=image_format)
