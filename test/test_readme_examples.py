"""
The README's examples run as printed, and its demo table is what the code computes.

The command examples of sections "Command line" and "Your own tire" run in order in one
folder. The quick-start demo table's offline columns (inputs, offline outputs, load range,
largest drag) are recomputed from the ``tire-shell process`` run among those examples, on the
same sample bag; its live columns must agree with them as the README says they do (every live
output matched and identical).
"""

import json
import os
import re
import shlex
import subprocess

import numpy as np
import pytest

from tire_shell_ros import paths
from tire_shell_ros.bag import BagReader
from tire_shell_ros.bag.tire_messages import decode_multiarray

SECTIONS = ('## Command line: `tire-shell`', '### Your own tire')
DEMO_COLUMNS = ('wheel', 'inputs', 'node_in', 'node_out', 'outputs', 'offline', 'load_N',
                'max_drag_N', 'matched', 'identical')


def readme_commands(source_root):
    """Return the lines of the first bash block after each section heading, in order."""
    text = (source_root / 'README.md').read_text()
    commands = []
    for section in SECTIONS:
        assert section in text, f'README lost its section {section!r}'
        after = text.split(section, 1)[1]
        block = re.search(r'```bash\n(.*?)```', after, re.S).group(1)
        commands += [line for line in block.splitlines() if line.strip()]
    return commands


def readme_demo_table(source_root):
    """Return the quick-start demo table as {wheel: {column: text}}."""
    text = (source_root / 'README.md').read_text()
    block = re.search(r'^```\n(wheel +inputs .*?)^```', text, re.S | re.M).group(1)
    _header, *lines = block.splitlines()
    rows = [dict(zip(DEMO_COLUMNS, line.split(), strict=True)) for line in lines]
    return {row['wheel']: row for row in rows}


@pytest.fixture(scope='module')
def examples(source_root, venv_bin, tmp_path_factory):
    """Run every example in one folder holding the sample bag; return it and each result."""
    folder = tmp_path_factory.mktemp('readme_examples')
    os.symlink(paths.share_dir() / 'bags', folder / 'bags')
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    results = []
    for command in readme_commands(source_root):
        argv = shlex.split(command)
        argv[0] = str(venv_bin / argv[0])
        results.append((command, argv, subprocess.run(
            argv, cwd=folder, capture_output=True, text=True, env=env, timeout=300)))
    return folder, results


def test_every_cli_example_runs(examples):
    folder, results = examples
    assert len(results) >= 8 and all(c.startswith('tire-shell ') for c, _a, _d in results)
    for command, argv, done in results:
        assert done.returncode == 0, f'{command}\n{done.stdout}\n{done.stderr}'
        if '--json' in argv:
            parsed = json.loads(done.stdout)
            first = parsed[0] if isinstance(parsed, list) else parsed
            assert first['load_N'] > 0 and isinstance(first['flags'], list)
    assert (folder / 'drive.png').stat().st_size > 20_000
    assert (folder / 'drive_outputs' / 'metadata.yaml').is_file()
    assert len(list((folder / 'figures').glob('*.png'))) >= 12
    assert (folder / 'my_tire.yaml').is_file()


def test_demo_table_is_the_sample_bag_processed(examples, source_root):
    """The quick-start table's offline columns are ``process`` of bags/sample_drive."""
    folder, _results = examples
    table = readme_demo_table(source_root)
    assert sorted(table) == ['fl', 'fr', 'rl', 'rr']
    with BagReader(folder / 'drive_outputs') as reader:
        counts = {t: info.message_count for t, info in reader.topics.items()}
        states = {w: reader.read_topic(f'/{w}/tire_state')[1] for w in table}
    for wheel, row in table.items():
        labels, state = decode_multiarray(states[wheel])
        load = state[:, labels.index('load_N')]
        drag = state[:, labels.index('drag_N')]
        computed = {
            'inputs': str(counts[f'/{wheel}/wheel_speed']),
            'offline': str(len(state)),
            'load_N': f'{np.min(load):.0f}..{np.max(load):.0f}',
            'max_drag_N': f'{np.max(drag):.1f}',
        }
        printed = {column: row[column] for column in computed}
        assert printed == computed, f'README demo table, wheel {wheel}: run the demo again'
        # The live columns as the README explains them: every input reached the node, every
        # output the recorder, and each one has an identical offline twin.
        assert row['node_in'] == row['inputs']
        assert row['outputs'] == row['node_out'] == row['offline']
        assert row['matched'] == row['identical'] == row['outputs']
