"""
The documentation: a short README and links that resolve.

- README.md stays a page (under ``README_LIMIT_BYTES``); the rest lives in ``docs/*.md`` and
  CHANGELOG.md, each page linked from the README.
- Every relative link and image in those files resolves: the file exists, and an ``#anchor``
  names a heading of the target file by GitHub's rules (lower case, punctuation dropped, spaces
  to hyphens, ``-1``, ``-2`` for repeats).
"""

import collections
import re

README_LIMIT_BYTES = 25_000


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
