"""
The progress policy (``progress.py``): a tqdm bar only on a terminal, and never with --quiet.

``tire-shell build-table`` on a small grid runs as a real child process twice: with pipes
(nothing of tqdm on either stream, the step lines as before) and on a pseudo-terminal (``pty``:
the bar is drawn). ``--quiet`` silences both the bar and the step lines, never the result.
"""

import io
import os
import pty
import re
import subprocess

from tire_shell_ros.progress import Progress, shows_bar

SMALL_GRID = ('--n-omega', '3', '--n-pressure', '2', '--n-contact', '4')
# tqdm redraws a line with a carriage return; the bar of steps reads 'build-table [00:00, ...]'.
BAR = re.compile(r'\rbuild-table \[\d\d:\d\d(, [^\]\r]*)?\]')


def build_table(venv_bin, tmp_path, *extra):
    return [str(venv_bin / 'tire-shell'), 'build-table', '--tire', 'bias_ply_7.50x14',
            '--out', str(tmp_path / 'small.npz'), '--force', *SMALL_GRID, *extra]


def on_a_terminal(command, env):
    """Run ``command`` with stdin, stdout and stderr on one pseudo-terminal: (code, text)."""
    leader, follower = pty.openpty()
    try:
        child = subprocess.Popen(command, stdin=follower, stdout=follower, stderr=follower,
                                 env=env, close_fds=True)
    finally:
        os.close(follower)
    chunks = []
    try:
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:          # EIO: the child closed its side
                break
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        os.close(leader)
    return child.wait(timeout=120), b''.join(chunks).decode('utf-8', 'replace')


def test_no_bar_when_the_output_is_not_a_terminal(tmp_path, venv_bin, ros_env):
    done = subprocess.run(build_table(venv_bin, tmp_path), capture_output=True, text=True,
                          env=ros_env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ''                                 # tqdm draws on stderr: nothing
    assert '\r' not in done.stdout and 'it/s' not in done.stdout
    lines = done.stdout.splitlines()
    assert lines[0].startswith('build-table: solving 3 x 2 (Ω, p0) nodes')   # the step lines
    assert lines[-1].startswith('build-table: wrote ')
    quiet = subprocess.run(build_table(venv_bin, tmp_path, '--quiet'), capture_output=True,
                           text=True, env=ros_env, timeout=120)
    assert quiet.returncode == 0 and quiet.stderr == ''
    assert [line.split(':')[1].split()[0] for line in quiet.stdout.splitlines()] == \
        ['table', 'wrote']                                   # the result lines only


def test_a_bar_on_a_terminal_and_none_with_quiet(tmp_path, venv_bin, ros_env):
    code, text = on_a_terminal(build_table(venv_bin, tmp_path), ros_env)
    assert code == 0, text
    bars = [m.group(0) for m in BAR.finditer(text)]
    assert any('solved 48 grid nodes' in bar for bar in bars), text
    assert 'build-table: solving' not in text                # the note is in the bar
    assert 'build-table: wrote ' in text
    code, text = on_a_terminal(build_table(venv_bin, tmp_path, '--quiet'), ros_env)
    assert code == 0, text
    assert not BAR.search(text) and 'build-table [' not in text
    assert 'build-table: solving' not in text and 'build-table: wrote ' in text


def test_the_policy_judges_both_streams(tmp_path):
    leader, follower = pty.openpty()
    try:
        with open(follower, 'w', closefd=False) as terminal:
            pipe = io.StringIO()
            assert shows_bar(stdout=terminal, stderr=terminal)
            assert not shows_bar(quiet=True, stdout=terminal, stderr=terminal)
            assert not shows_bar(stdout=pipe, stderr=terminal)    # `> summary.json`
            assert not shows_bar(stdout=terminal, stderr=pipe)    # `2> log`
            with open(tmp_path / 'log', 'w') as log:
                assert not shows_bar(stdout=log, stderr=log)
            closed = io.StringIO()
            closed.close()
            assert not shows_bar(stdout=closed, stderr=terminal)
    finally:
        os.close(follower)
        os.close(leader)


def test_without_a_bar_notes_are_lines_and_counts_are_silent():
    out, err = io.StringIO(), io.StringIO()
    with Progress('process', total=3, unit='bag', stdout=out, stderr=err) as bar:
        assert not bar.shown
        bar.note('read 12 messages')
        bar.update(2)
        bar.set_total(4)
        bar.write('a.mcap: 12 outputs')
    assert out.getvalue() == 'process: read 12 messages\na.mcap: 12 outputs\n'
    assert err.getvalue() == ''
    out = io.StringIO()
    with Progress('process', quiet=True, stdout=out, stderr=err) as bar:
        bar.note('read 12 messages')
        bar.write('a.mcap: 12 outputs')                     # a result prints, quiet or not
    assert out.getvalue() == 'a.mcap: 12 outputs\n' and err.getvalue() == ''
    out = io.StringIO()
    with Progress('figures', line_prefix='', stdout=out, stderr=err) as bar:
        bar.note('wrote fig05.png')
    assert out.getvalue() == 'wrote fig05.png\n' and err.getvalue() == ''


COUNTED = """
from tire_shell_ros.progress import Progress
with Progress('process', total=3, unit='bag') as bar:
    for name in ('a', 'b', 'c'):
        bar.write(f'{name}: done')
        bar.update()
"""


def test_a_counted_bar_on_a_terminal_keeps_result_lines_whole(venv_bin, ros_env):
    code, text = on_a_terminal([str(venv_bin / 'python'), '-c', COUNTED], ros_env)
    assert code == 0, text
    assert re.search(r'process: 100%\|[^\r\n]*\| 3/3 \[', text), text
    # tqdm.write clears the bar before each result line: every line arrives whole.
    lines = [line.rstrip('\r').rsplit('\r', 1)[-1] for line in text.split('\n')]
    assert [line.strip() for line in lines if line.strip().endswith(': done')] == \
        ['a: done', 'b: done', 'c: done']
