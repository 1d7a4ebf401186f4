"""The README's tire-shell examples run as printed (sections "Command line", "Your own tire")."""

import json
import os
import pathlib
import re
import shlex
import subprocess

import pytest

from tire_shell_ros import paths

SECTIONS = ('## Command line: `tire-shell`', '### Your own tire')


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


def test_every_cli_example_runs(source_root, tmp_path, venv_bin, ros_env):
    commands = readme_commands(source_root)
    assert len(commands) >= 8 and all(c.startswith('tire-shell ') for c in commands)
    os.symlink(paths.share_dir() / 'bags', tmp_path / 'bags')
    for command in commands:
        argv = shlex.split(command)
        argv[0] = str(venv_bin / argv[0])
        done = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, env=ros_env,
                              timeout=300)
        assert done.returncode == 0, f'{command}\n{done.stdout}\n{done.stderr}'
        if '--json' in argv:
            parsed = json.loads(done.stdout)
            first = parsed[0] if isinstance(parsed, list) else parsed
            assert first['load_N'] > 0 and isinstance(first['flags'], list)
    assert (tmp_path / 'drive.png').stat().st_size > 20_000
    assert (tmp_path / 'drive_outputs' / 'metadata.yaml').is_file()
    assert len(list((tmp_path / 'figures').glob('*.png'))) >= 12
    assert (tmp_path / 'my_tire.yaml').is_file()


@pytest.mark.parametrize('path', ['README.md'])
def test_readme_images_exist(source_root, path):
    text = (source_root / path).read_text()
    images = re.findall(r'!\[[^\]]*\]\(([^)]+)\)', text)
    assert images
    missing = [i for i in images if not (source_root / i).is_file()]
    assert not missing, missing
    assert pathlib.Path(source_root / 'docs' / 'figures' / 'series.csv').is_file()
