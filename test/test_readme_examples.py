"""The README's command-line examples run as printed (section "Command line: tire-shell")."""

import json
import os
import pathlib
import re
import shlex
import subprocess

import pytest

from tire_shell_ros import paths

SECTION = '## Command line: `tire-shell`'


def readme_commands(source_root):
    """Return the lines of the first bash block after the section heading, in order."""
    text = (source_root / 'README.md').read_text()
    assert SECTION in text, 'README lost its command-line section'
    after = text.split(SECTION, 1)[1]
    block = re.search(r'```bash\n(.*?)```', after, re.S).group(1)
    return [line for line in block.splitlines() if line.strip()]


def test_every_cli_example_runs(source_root, tmp_path, venv_bin, ros_env):
    commands = readme_commands(source_root)
    assert len(commands) >= 8 and all(c.startswith('tire-shell ') for c in commands)
    os.symlink(paths.share_dir() / 'bags', tmp_path / 'bags')
    env = dict(ros_env, TIRE_SHELL_CACHE=os.environ.get('TIRE_SHELL_CACHE', ''))
    if not env['TIRE_SHELL_CACHE']:
        env.pop('TIRE_SHELL_CACHE')
    for command in commands:
        argv = shlex.split(command)
        argv[0] = str(venv_bin / argv[0])
        done = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, env=env,
                              timeout=300)
        assert done.returncode == 0, f'{command}\n{done.stdout}\n{done.stderr}'
        if '--json' in argv:
            parsed = json.loads(done.stdout)
            first = parsed[0] if isinstance(parsed, list) else parsed
            assert first['load_N'] > 0 and isinstance(first['flags'], list)
    assert (tmp_path / 'drive.png').stat().st_size > 20_000
    assert (tmp_path / 'drive_outputs' / 'metadata.yaml').is_file()
    assert len(list((tmp_path / 'figures').glob('*.png'))) >= 12


@pytest.mark.parametrize('path', ['README.md'])
def test_readme_images_exist(source_root, path):
    text = (source_root / path).read_text()
    images = re.findall(r'!\[[^\]]*\]\(([^)]+)\)', text)
    assert images
    missing = [i for i in images if not (source_root / i).is_file()]
    assert not missing, missing
    assert pathlib.Path(source_root / 'docs' / 'figures' / 'series.csv').is_file()
