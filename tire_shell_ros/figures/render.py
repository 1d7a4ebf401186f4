"""
Draw ``series.FigureData`` with matplotlib's Agg canvas (no pyplot, no display).

Only drawing lives here: every number comes from ``series``. Color tells the groups of a
series' ``color_key`` apart, line style those of its ``dash_key``; speeds flagged past the
critical speed are shaded lightly per tire, and each tire's critical speed is a dotted line.
"""

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DPI = 110
FIGSIZE_IN = (7.6, 5.0)
# Tire and quantity colors: colour-blind-safe pairs from matplotlib's tab10.
COLORS = {
    'bias_ply_7.50x14': '#1f77b4', 'belted_7.50x14': '#d62728',
    'bias_ply_7.50x14_report_fit': '#1f77b4', 'belted_7.50x14_report_fit': '#d62728',
    'd': '#2ca02c', 'b_A': '#9467bd', 'b_F/10': '#ff7f0e',
    '40 mph': '#1f77b4', '100 mph': '#d62728',
}
FALLBACK_COLORS = ('#8c564b', '#e377c2', '#7f7f7f', '#bcbd22', '#17becf')
DASHES = ('-', '--', '-.', ':')


def _style_map(keys, known=None):
    """Map each distinct key, in first-seen order, to a style (known ones first)."""
    mapping, spare = {}, 0
    for key in keys:
        if key in mapping:
            continue
        if known is not None and key in known:
            mapping[key] = known[key]
        elif known is not None:
            mapping[key] = FALLBACK_COLORS[spare % len(FALLBACK_COLORS)]
            spare += 1
        else:
            mapping[key] = DASHES[len(mapping) % len(DASHES)]
    return mapping


def _secondary_axes(ax, data):
    """Add the SI scale of x (on top) and of y (at the right) where the series give one."""
    for name, side, si in (('x', 'top', data.x_si), ('y', 'right', data.y_si)):
        if not si:
            continue
        unit, factor = si
        # Bind the factor now: both axes' lambdas would otherwise share the last one.
        scale = getattr(ax, f'secondary_{name}axis')(
            side, functions=(lambda v, f=factor: v * f, lambda v, f=factor: v / f))
        getattr(scale, f'set_{name}label')(f'[{unit}]', fontsize=8)
        scale.tick_params(labelsize=7)


def _mark_critical(ax, data, top_label):
    """Shade each tire's flagged past-critical speeds and draw its critical speed (dotted)."""
    if data.x_unit != 'mph':
        return
    for name, mph in data.critical_mph.items():
        color = COLORS.get(name, '#555555')
        ax.axvline(mph, color=color, linestyle=':', linewidth=1.1, alpha=0.8)
        if name in data.past_critical_mph:
            start, end = data.past_critical_mph[name]
            ax.axvspan(start, end, color=color, alpha=0.05, linewidth=0)
        if top_label:
            short = data.tire_labels.get(name, name).split(',')[0]
            ax.annotate(f'critical, {short}', xy=(mph, 1.0), xycoords=('data', 'axes fraction'),
                        xytext=(2, -3), textcoords='offset points', rotation=90, va='top',
                        ha='left', fontsize=6.5, color=color)


def _critical_note(data):
    if data.x_unit != 'mph' or not data.critical_mph:
        return ''
    speeds = '; '.join(f'{data.tire_labels.get(name, name).split(",")[0]} {mph:.1f} mph'
                       for name, mph in data.critical_mph.items())
    return (f'dotted: undamped critical speed ({speeds}); '
            f'shaded: flagged past_critical_speed')


def _draw_series(ax, series, colors, dashes):
    seen = set()
    for s in series:
        label = None if s.label in seen else s.label
        seen.add(s.label)
        color = colors[s.color_key]
        if s.marker_only:
            ax.plot(s.x, s.y, linestyle='none', marker='o', markersize=6,
                    markerfacecolor='white', markeredgecolor=color, label=label, zorder=3,
                    clip_on=False)
        else:
            ax.plot(s.x, s.y, color=color, linestyle=dashes[s.dash_key],
                    linewidth=0.9 if s.reference else 1.6, label=label)


def render(data, path, dpi=DPI):
    """Draw one figure to ``path`` (format from the suffix) and return the path."""
    panels = max([s.panel for s in data.series] + [0]) + 1
    height = FIGSIZE_IN[1] if panels == 1 else 3.1 * panels + 0.6
    fig = Figure(figsize=(FIGSIZE_IN[0], height), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(panels, 1, sharex=True, squeeze=False)[:, 0]
    colors = _style_map((s.color_key for s in data.series), COLORS)
    dashes = _style_map(s.dash_key for s in data.series)
    for index, ax in enumerate(axes):
        in_panel = [s for s in data.series if s.panel == index]
        _draw_series(ax, in_panel, colors, dashes)
        _mark_critical(ax, data, top_label=True)
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.tick_params(labelsize=8)
        ax.set_ylabel(data.y_label, fontsize=9)
        if data.panel_titles:
            ax.set_title(data.panel_titles[index], fontsize=9, loc='left')
        _secondary_axes(ax, data)
        if data.legend_columns > 1:
            # A wide legend goes on top, in head room added above the curves.
            low, high = ax.get_ylim()
            ax.set_ylim(low, high + 0.22 * (high - low))
        ax.legend(fontsize=7.5, framealpha=0.85, ncols=data.legend_columns,
                  loc='best' if data.legend_columns == 1 else 'upper center')
    if data.x_unit in ('mph', 'rad'):   # sweeps and angles end where the data ends
        axes[0].set_xlim(min(float(s.x.min()) for s in data.series),
                         max(float(s.x.max()) for s in data.series))
    axes[-1].set_xlabel(data.x_label, fontsize=9)
    number = f'Fig. {data.number}' if data.number <= 15 else f'Fig. {data.number} (extra)'
    fig.suptitle(f'{number}: {data.title}', fontsize=11, fontweight='bold')
    notes = [data.note, _critical_note(data)]
    fig.text(0.01, 0.005, '\n'.join(n for n in notes if n), fontsize=7, color='#444444',
             va='bottom', ha='left')
    fig.tight_layout(rect=(0.0, 0.05 if panels == 1 else 0.035, 1.0, 1.0))
    fig.savefig(path, dpi=dpi)
    return path
