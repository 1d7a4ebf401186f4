"""
The documentation: a short README, links that resolve, and figure captions the code computes.

- README.md stays a page (under ``README_LIMIT_BYTES``); the rest lives in ``docs/*.md`` and
  CHANGELOG.md, each page linked from the README.
- Every relative link and image in those files resolves: the file exists, and an ``#anchor``
  names a heading of the target file by GitHub's rules (lower case, punctuation dropped, spaces
  to hyphens, ``-1``, ``-2`` for repeats).
- Every number a caption of the figure gallery (docs/figures.md) gives for the model is
  recomputed here from the committed ``docs/figures/series.csv`` and compared at the printed
  precision; the numbers that are not the model's (the report's own, the sweep's settings)
  are listed per caption, so a caption cannot gain an unchecked number either. Other numbers
  the docs quote from the code (critical speeds, deflection, tire constants) are recomputed
  with the model.
"""

import collections
import csv
import pathlib
import re

import numpy as np
import pytest

from tire_shell_ros.figures import series
from tire_shell_ros.model import solve
from tire_shell_ros.model.units import MPH_mps
from tire_shell_ros.tire_file import load_tire

README_LIMIT_BYTES = 25_000
BIAS, BELTED = 'bias_ply_7.50x14', 'belted_7.50x14'
GALLERY = 'docs/figures.md'
SERIES_CSV = 'docs/figures/series.csv'


def doc_pages(root):
    """Return the Markdown files of the documentation, relative to the source root."""
    pages = ['README.md', 'CHANGELOG.md']
    pages += sorted(str(p.relative_to(root)) for p in (root / 'docs').glob('*.md'))
    return pages


def _without_code(text):
    """Blank fenced blocks and turn inline code into plain words (links in code are not links)."""
    text = re.sub(r'^```.*?^```', lambda m: '\n' * m.group(0).count('\n'), text,
                  flags=re.S | re.M)
    return re.sub(r'`([^`\n]*)`', lambda m: m.group(1).replace('[', '(').replace(']', ')'), text)


def github_anchor(heading):
    """Return the anchor GitHub gives a heading's text (before de-duplication)."""
    text = re.sub(r'\[([^\]]*)\]\([^)]*\)', r'\1', heading)   # a link counts by its text
    text = text.replace('`', '').strip().lower()
    text = re.sub(r'[^\w\- ]', '', text)                      # \w: Unicode letters, _ kept
    return text.replace(' ', '-')


def anchors(path):
    """Every anchor of a Markdown file's headings, repeats numbered as GitHub does."""
    seen = collections.Counter()
    found = set()
    for line in _without_code(path.read_text()).splitlines():
        match = re.match(r'^#{1,6} +(.*?) *#* *$', line)
        if not match:
            continue
        base = github_anchor(match.group(1))
        found.add(f'{base}-{seen[base]}' if seen[base] else base)
        seen[base] += 1
    return found


def relative_links(path):
    """Yield (target, line number) for each relative link or image of a Markdown file."""
    for number, line in enumerate(_without_code(path.read_text()).splitlines(), 1):
        for match in re.finditer(r'!?\[[^\]]*\]\(([^)\s]+)(?: +"[^"]*")?\)', line):
            target = match.group(1)
            if not re.match(r'^[a-z][a-z0-9+.-]*:', target):   # http:, https:, mailto:
                yield target, number


def test_readme_is_a_page_not_a_handbook(source_root):
    size = len((source_root / 'README.md').read_bytes())
    assert size < README_LIMIT_BYTES, (
        f'README.md is {size} bytes, the limit is {README_LIMIT_BYTES}: move the detail to a '
        'page under docs/ and link it')


def test_github_anchor_rules():
    assert github_anchor('The ROS 2 node: `tire_shell_node`') == 'the-ros-2-node-tire_shell_node'
    assert github_anchor("Bags: record, play (MCAP in rosbag2's layout)") == (
        'bags-record-play-mcap-in-rosbag2s-layout')
    assert github_anchor('Node (`tire_shell_node`), 4 wheels × 1 kHz') == (
        'node-tire_shell_node-4-wheels--1-khz')
    assert github_anchor('[a link](x.md) here') == 'a-link-here'


def test_every_relative_link_resolves(source_root):
    broken = []
    count = 0
    for page in doc_pages(source_root):
        path = source_root / page
        for target, line in relative_links(path):
            count += 1
            file_part, _hash, anchor = target.partition('#')
            dest = (path.parent / file_part).resolve() if file_part else path
            where = f'{page}:{line}: {target}'
            if not dest.exists():
                broken.append(f'{where}: no such file')
            elif anchor and dest.suffix == '.md' and anchor not in anchors(dest):
                broken.append(f'{where}: no heading with that anchor in {dest.name}')
            elif anchor and dest.suffix != '.md':
                broken.append(f'{where}: an anchor into a file that is not Markdown')
    assert count > 50, 'the link scan found almost no links: is the pattern broken?'
    assert not broken, '\n'.join(broken)


def test_every_docs_page_is_linked_from_the_readme(source_root):
    linked = {(source_root / t.partition('#')[0]).resolve()
              for t, _line in relative_links(source_root / 'README.md') if t.partition('#')[0]}
    pages = [source_root / p for p in doc_pages(source_root) if p != 'README.md']
    missing = [str(p.relative_to(source_root)) for p in pages if p.resolve() not in linked]
    assert not missing, f'not linked from README.md: {missing}'


# --- the figure gallery -------------------------------------------------------------------

class Series:
    """The committed series.csv: one (x, y) array pair per (figure, series)."""

    def __init__(self, path):
        table = collections.defaultdict(lambda: ([], []))
        with open(path, newline='') as stream:
            for row in csv.DictReader(stream):
                xs, ys = table[(row['figure'], row['series'])]
                xs.append(float(row['x']))
                ys.append(float(row['y']))
        self.table = {key: (np.array(xs), np.array(ys)) for key, (xs, ys) in table.items()}

    def xy(self, figure, name):
        return self.table[(figure, name)]

    def y(self, figure, name):
        return self.xy(figure, name)[1]

    def at(self, figure, name, x):
        """Return the y of the sample at exactly x."""
        xs, ys = self.xy(figure, name)
        (index,) = np.flatnonzero(xs == x)
        return float(ys[index])

    def patch_length(self, figure, tire, p_psi):
        """θ_F + θ_A against speed (Figs. 5 and 11 plot θ_F and −θ_A)."""
        prefix = f'{tire} {p_psi:g} psi'
        xs, fwd = self.xy(figure, f'{prefix} theta_F')
        return xs, fwd - self.y(figure, f'{prefix} -theta_A')


def crossing(xs, belted, bias):
    """Speed where the belted curve crosses the bias ply's, interpolated linearly; only one."""
    diff = np.asarray(belted) - np.asarray(bias)
    # At 0 mph the viscous drags are both zero (no sign), and a structural curve's 0 mph
    # sample is its rolling limit: a crossover is a speed above that.
    rolling = xs > 0.0
    xs, diff = xs[rolling], diff[rolling]
    (i,) = np.flatnonzero(np.sign(diff[:-1]) != np.sign(diff[1:]))
    return float(xs[i] - diff[i] * (xs[i + 1] - xs[i]) / (diff[i + 1] - diff[i]))


def centre_of_pressure_in(xs, ys):
    """Centre of a pressure profile [in]: ∫x·p dx / ∫p dx."""
    return float(np.trapezoid(xs * ys, xs) / np.trapezoid(ys, xs))


def f0(v):
    return f'{v:.0f}'


def f1(v):
    return f'{v:.1f}'


def f2(v):
    return f'{v:.2f}'


def f3(v):
    return f'{v:.3f}'


def g(v):
    return f'{v:g}'


# The sweep's settings, as the captions print them.
P24, P40 = (g(p) for p in series.VISCOUS_PRESSURES_PSI)
REST, V100 = (g(v) for v in series.PROFILE_SPEEDS_MPH)
W40, W100 = (g(v) for v in series.WAVE_SPEEDS_MPH)
V120 = g(series.SPEED_MAX_MPH)
# Speeds a caption picks to quote a value at [mph].
RATIO_MPH = 60.0
D_FROM_MPH, D_TO_MPH = 20.0, 100.0


def _fig05(s):
    fig = 'fig05_patch_viscous'
    cross = {p: crossing(s.patch_length(fig, BELTED, p)[0], s.patch_length(fig, BELTED, p)[1],
                         s.patch_length(fig, BIAS, p)[1]) for p in (24, 40)}
    return ['40',   # the report's
            f1(cross[24]), P24, f1(cross[40]), P40]


def _speed_crossings(s, fig, pressures):
    return {p: crossing(s.xy(fig, f'{BELTED} {p:g} psi')[0], s.y(fig, f'{BELTED} {p:g} psi'),
                        s.y(fig, f'{BIAS} {p:g} psi')) for p in pressures}


def _fig06(s):
    cross = _speed_crossings(s, 'fig06_load_viscous', (24, 40))
    return ['40', P24, '30', P40,   # the report's crossovers
            f1(cross[24]), f1(cross[40])]


def _fig07(s):
    fig = 'fig07_drag_viscous'
    peaks = [float(xs[np.argmax(ys)]) for xs, ys in
             (s.xy(fig, f'{t} {p} psi') for t in (BIAS, BELTED) for p in (24, 40))]
    ratio = {p: s.at(fig, f'{BELTED} {p} psi', RATIO_MPH) / s.at(fig, f'{BIAS} {p} psi', RATIO_MPH)
             for p in (24, 40)}
    return [f0(min(peaks)), f0(max(peaks)), f2(ratio[24]), g(RATIO_MPH), P24, f2(ratio[40]), P40]


def _fig08(s):
    cross = _speed_crossings(s, 'fig08_max_pressure_viscous', (24, 40))
    return ['40', '60', '40', P24,   # the report's: beyond 40-60 mph, under 40 psi at 24 psi
            f1(cross[24]), P24, f1(cross[40]), P40]


def _fig09(s):
    fig = 'fig09_pressure_viscous'
    cop = {t: centre_of_pressure_in(*s.xy(fig, f'{t} {V100} mph')) for t in (BIAS, BELTED)}
    return [V100, P24, V100, f2(cop[BIAS]), f2(cop[BELTED]), V100]


def _fig10(s):
    fig = 'fig10_waves_viscous'
    peak = {t: float(s.xy(fig, f'{t} b_A')[0][np.argmax(s.y(fig, f'{t} b_A'))])
            for t in (BIAS, BELTED)}
    return ['20', '100', '40',   # the report's
            f1(s.at(fig, f'{BIAS} d', D_FROM_MPH)), g(D_FROM_MPH),
            f1(s.at(fig, f'{BIAS} d', D_TO_MPH)), g(D_TO_MPH), f0(peak[BIAS]), f0(peak[BELTED])]


def _fig11(s):
    lengths = {t: s.patch_length('fig11_patch_structural', t, 24)[1] for t in (BELTED, BIAS)}
    return [P24, V120] + [f3(v) for t in (BELTED, BIAS) for v in (lengths[t][0], lengths[t][-1])]


def _fig12(s):
    fig = 'fig12_load_structural'
    rest = {t: s.y(fig, f'{t} 24 psi at rest')[0] for t in (BIAS, BELTED)}
    rolling = {t: s.y(fig, f'{t} 24 psi') for t in (BIAS, BELTED)}
    return [P24, '20',   # the report's dip
            f0(rest[BIAS]), f0(rolling[BIAS][0]), f0(rest[BELTED]), f0(rolling[BELTED][0]),
            f0(rolling[BELTED][-1]), V120]


def _fig13(s):
    cross = _speed_crossings(s, 'fig13_drag_structural', (24,))
    return [P24, '20',   # the report's peak point
            f1(cross[24])]


def _fig14(s):
    fig = 'fig14_max_pressure_structural'
    rest = {t: s.y(fig, f'{t} 24 psi at rest')[0] for t in (BIAS, BELTED)}
    top = {t: s.y(fig, f'{t} 24 psi')[-1] for t in (BIAS, BELTED)}
    cross = _speed_crossings(s, fig, (24,))
    return [P24, '28.5', '25.5', '43', '49', V120,   # the report's quotes
            f1(rest[BIAS]), f1(rest[BELTED]), f1(top[BIAS]), f1(top[BELTED]), V120,
            f1(cross[24])]


def _fig15(s):
    fig = 'fig15_pressure_structural'
    profile = {t: s.xy(fig, f'{t} {V100} mph') for t in (BELTED, BIAS)}
    length = {t: float(np.ptp(xs)) for t, (xs, _ys) in profile.items()}
    peak = {t: float(np.max(ys)) for t, (_xs, ys) in profile.items()}
    return [V100, P24, V100,
            f1(length[BELTED]), f1(length[BIAS]), f1(peak[BELTED]), f1(peak[BIAS])]


def _one_for_both_tires(values):
    """Return the value a caption quotes for both tires; both must print the same."""
    assert len(set(values)) == 1, f'the tires differ ({values}): the caption must say which'
    return values[0]


def _fig16(s):
    d = _one_for_both_tires([f1(s.at('fig10_waves_viscous', f'{t} d', float(W100)))
                             for t in (BIAS, BELTED)])
    b_fwd = _one_for_both_tires([f0(10.0 * s.at('fig10_waves_viscous', f'{t} b_F/10',
                                                 float(W100))) for t in (BIAS, BELTED)])
    return [W40, W100, P24, W100, d, b_fwd]


def _fig17(s):
    fig = 'fig17_drag_loss_laws'
    start = [f1(s.y(fig, f'{t} combined')[0]) for t in (BIAS, BELTED)]
    for t, value in zip((BIAS, BELTED), start):   # the structural law's, on rolling
        assert f1(s.y(fig, f'{t} structural')[0]) == value
    peaks = []
    for t in (BIAS, BELTED):
        xs, ys = s.xy(fig, f'{t} combined')
        peaks += [f1(ys.max()), f0(xs[np.argmax(ys)])]
    return [P24, *start, *peaks]


CAPTION_NUMBERS = {5: _fig05, 6: _fig06, 7: _fig07, 8: _fig08, 9: _fig09, 10: _fig10,
                   11: _fig11, 12: _fig12, 13: _fig13, 14: _fig14, 15: _fig15, 16: _fig16,
                   17: _fig17}


@pytest.fixture(scope='module')
def committed(source_root):
    path = source_root / SERIES_CSV
    if not path.exists():
        pytest.skip('docs/figures not generated in this tree')
    return Series(path)


@pytest.fixture(scope='module')
def gallery(source_root):
    """Return {figure number: (image path, caption text)} of docs/figures.md."""
    text = (source_root / GALLERY).read_text()
    found = re.findall(r'^!\[Fig\. (\d+)\]\(([^)]+)\)\n(.+?)(?=\n\n|\n!\[|\Z)', text,
                       flags=re.S | re.M)
    return {int(n): (image, ' '.join(caption.split())) for n, image, caption in found}


def caption_numbers(caption):
    """Return the numbers of a caption in order, less its label and equation references."""
    text = re.sub(r'^Fig\. \d+(?: \(not in the report\))?', '', caption)
    text = re.sub(r'Eqs?\. \d+[a-z]?(?:[–-]\d+[a-z]?)?', '', text)
    text = re.sub(r'`[^`]*`', '', text)
    return re.findall(r'\d+(?:\.\d+)?', text)


def test_gallery_shows_every_figure_once(gallery, committed, source_root):
    figures = {key for key, _name in committed.table}
    assert sorted(gallery) == sorted(CAPTION_NUMBERS)
    images = {pathlib.Path(image).stem for image, _caption in gallery.values()}
    assert images == figures
    for number, (image, _caption) in gallery.items():
        assert pathlib.Path(image).stem.startswith(f'fig{number:02d}_'), image


@pytest.mark.parametrize('number', sorted(CAPTION_NUMBERS))
def test_caption_numbers_are_the_series(number, gallery, committed):
    """Each caption's numbers, in order, are the series' (or listed as not the model's)."""
    _image, caption = gallery[number]
    expected = CAPTION_NUMBERS[number](committed)
    assert caption_numbers(caption) == expected, (
        f'Fig. {number} caption in {GALLERY} quotes {caption_numbers(caption)}; the committed '
        f'series gives {expected}\n{caption}')


def test_captions_say_what_the_series_shows(committed):
    """The words of the captions that are claims about the curves' shapes."""
    s = committed
    for p in (24, 40):       # Fig. 7: belted above bias ply, more drag at more pressure
        xs, bias = s.xy('fig07_drag_viscous', f'{BIAS} {p} psi')
        belted = s.y('fig07_drag_viscous', f'{BELTED} {p} psi')
        assert np.all(belted[xs > 0] > bias[xs > 0])
        for curve in (bias, belted):   # rising up to the peak
            assert np.all(np.diff(curve[:np.argmax(curve) + 1]) > 0)
    for t in (BIAS, BELTED):
        low = s.y('fig07_drag_viscous', f'{t} 24 psi')
        high = s.y('fig07_drag_viscous', f'{t} 40 psi')
        assert np.all(high[1:] > low[1:])
    # Fig. 17: the combined law's drag above either law alone at every rolling speed.
    for t in (BIAS, BELTED):
        xs, combined = s.xy('fig17_drag_loss_laws', f'{t} combined')
        alone = np.maximum(s.y('fig17_drag_loss_laws', f'{t} viscous'),
                           s.y('fig17_drag_loss_laws', f'{t} structural'))
        assert np.all(combined[xs > 0] > alone[xs > 0])
    # Fig. 9: at rest the bias ply's patch is longer and higher, at 100 mph the belted's.
    fig9 = {(t, v): s.xy('fig09_pressure_viscous', f'{t} {v} mph')
            for t in (BIAS, BELTED) for v in (REST, V100)}
    for v, longer, shorter in ((REST, BIAS, BELTED), (V100, BELTED, BIAS)):
        assert np.ptp(fig9[(longer, v)][0]) > np.ptp(fig9[(shorter, v)][0])
        assert fig9[(longer, v)][1].max() > fig9[(shorter, v)][1].max()
    # Fig. 11: the patch shifts forward at once on rolling; the belted one keeps growing.
    for t in (BIAS, BELTED):
        fwd = s.y('fig11_patch_structural', f'{t} 24 psi theta_F')
        aft = s.y('fig11_patch_structural', f'{t} 24 psi -theta_A')
        rest_shift = (s.y('fig11_patch_structural', f'{t} 24 psi theta_F at rest')
                      + s.y('fig11_patch_structural', f'{t} 24 psi -theta_A at rest'))
        assert rest_shift[0] == pytest.approx(0.0, abs=1e-12) and fwd[0] + aft[0] > 0.01
    assert np.all(np.diff(s.patch_length('fig11_patch_structural', BELTED, 24)[1]) > 0)
    # Fig. 12: the bias ply's load rises from its rolling value on.
    assert np.all(np.diff(s.y('fig12_load_structural', f'{BIAS} 24 psi')) >= 0)
    # Fig. 13: drag is largest just above rest and falls; the belted's is lower at the top.
    for t in (BIAS, BELTED):
        assert np.all(np.diff(s.y('fig13_drag_structural', f'{t} 24 psi')) < 0)
    assert (s.y('fig13_drag_structural', f'{BELTED} 24 psi')[-1]
            < s.y('fig13_drag_structural', f'{BIAS} 24 psi')[-1])


# --- other numbers the docs quote from the code ----------------------------------------------

@pytest.fixture(scope='module')
def tires():
    return {name: load_tire(name) for name in (BIAS, BELTED)}


def _critical_mph(tires):
    """Each tire's undamped critical speed [mph], as the figures mark it (series.py)."""
    return [float(solve(tires[t], 0.0, series.deflection_m(tires[t])).critical_speed_mps)
            / MPH_mps for t in (BIAS, BELTED)]


def _quotes(tires, s):
    critical = _critical_mph(tires)
    bias, belted = tires[BIAS], tires[BELTED]
    deflections_mm = {round(series.deflection_m(t) * 1e3, 1) for t in tires.values()}
    assert len(deflections_mm) == 1, 'the two tires have different figure deflections'
    twenty = 20.0   # the report's structural peak point, where g is chosen
    return [
        ('README.md', 'Past {:.0f} km/h the bias-ply tire is beyond its standing-wave critical',
         [critical[0] * MPH_mps * 3.6]),
        ('README.md', 'past the critical speed ({:.1f} mph bias ply, {:.1f} mph belted)',
         critical),
        ('README.md', 'Past the critical speed ({:.0f} mph bias ply, {:.0f} mph belted, with',
         critical),
        ('README.md', 'viscous (c̄ = {:g}, Eq. 55), structural (section VII; g = {:.2f} is ours)',
         [bias.viscous_c_bar, bias.structural_g]),
        ('docs/model.md', 'the critical speed ({:.1f} mph bias ply, {:.1f} mph belted)',
         critical),
        ('docs/model.md', 'viscous (sections III–VI, c̄ = {:g}, Eq. 55)', [bias.viscous_c_bar]),
        ('docs/model.md', 'ours, {:.2f}, makes the structural drag about equal to the viscous '
         'drag at {:g} mph ({:.1f} against {:.1f} lbf;',
         [bias.structural_g, twenty, s.at('fig13_drag_structural', f'{BIAS} 24 psi', twenty),
          s.at('fig07_drag_viscous', f'{BIAS} 24 psi', twenty)]),
        ('docs/model.md', 'within 10 % of the quoted 28.5 psi (bias: {:.1f}) and 25.5 psi '
         '(belted: {:.1f})',
         [s.y('fig14_max_pressure_structural', f'{t} 24 psi at rest')[0] for t in (BIAS, BELTED)]),
        (GALLERY, 'both 7.50x14 tires (bias ply `KA = {:g}`, belted `KA = {:g}`)',
         [bias.KA, belted.KA]),
        (GALLERY, 'deflection θ0 = {:g} rad, i.e. H = a0·(1 − cos θ0) = {:.1f} mm',
         [series.THETA0, deflections_mm.pop()]),
        (GALLERY, 'inflation {:g} and {:g} psi for the viscous law (c̄ = {:g}) and {:g} psi for '
         'the structural law', [*series.VISCOUS_PRESSURES_PSI, bias.viscous_c_bar,
                                series.STRUCTURAL_PRESSURES_PSI[0]]),
        (GALLERY, 'undamped critical speed (bias ply {:.1f} mph, belted {:.1f} mph)', critical),
        (GALLERY, '`--points N` (speed samples over 0-{:g} mph, default {:d}, at least {:d};',
         [series.SPEED_MAX_MPH, series.DEFAULT_POINTS, series.MIN_POINTS]),
        (GALLERY, '`fig06_load_viscous, bias_ply_7.50x14 24 psi, 0, mph, {:.2f}, lbf`',
         [s.at('fig06_load_viscous', f'{BIAS} 24 psi', 0.0)]),
    ]


def test_quoted_numbers_are_the_codes(source_root, tires, committed):
    wrong = []
    for page, template, values in _quotes(tires, committed):
        text = ' '.join((source_root / page).read_text().split())
        quote = ' '.join(template.format(*values).split())
        if quote not in text:
            wrong.append(f'{page} should say: {quote}')
    assert not wrong, '\n'.join(wrong)


def test_every_node_parameter_is_in_the_readme_table_and_the_shipped_params(source_root):
    import yaml

    from tire_shell_ros.node.parameters import SPECS
    readme = (source_root / 'README.md').read_text(encoding='utf-8')
    rows = {line.split('|')[1].strip().strip('`') for line in readme.splitlines()
            if line.startswith('| `')}
    shipped = yaml.safe_load((source_root / 'config' / 'params.yaml').read_text())
    shared = shipped['/**']['ros__parameters']
    for spec in SPECS:
        assert spec.name in rows, f'README parameter table lacks {spec.name}'
        assert spec.name in shared or spec.name in ('wheel_joint', 'frame_id'), spec.name


def test_every_docs_page_lists_every_page_in_its_navigation(source_root):
    """The line under each page's title links README and every docs page, itself in bold."""
    pages = sorted(p.name for p in (source_root / 'docs').glob('*.md'))
    for name in pages:
        lines = (source_root / 'docs' / name).read_text().split('\n')
        nav = ' '.join(lines[2:lines.index('', 2)])
        links = set(re.findall(r'\]\(([^)]+)\)', nav))
        assert '../README.md' in links, name
        assert links == {'../README.md'} | (set(pages) - {name}), (
            f'docs/{name} navigation lacks {sorted(set(pages) - {name} - links)}')
        assert re.search(r'\*\*[^*]+\*\*', nav), f'docs/{name} does not mark itself'
