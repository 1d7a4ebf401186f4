"""
The linters a ROS package carries: ament_flake8 and ament_pep257 rules, through ruff.

ruff.toml at the source root reproduces the ament configuration (99 columns, single quotes,
google import order, pydocstyle's 'ament' convention with D213). The check reads the source
tree, since that is what a contributor edits.
"""

import os
import pathlib
import re
import shutil
import subprocess
import sys

import pytest

LINTED_FOLDERS = ('tire_shell_ros', 'test', 'bench', 'launch', 'scripts')


def _ruff():
    candidate = pathlib.Path(sys.executable).parent / 'ruff'
    if candidate.is_file():
        return str(candidate)
    found = shutil.which('ruff')
    assert found, 'ruff is not installed (it is pinned in requirements.txt)'
    return found


def _python_files(source_root):
    files = [source_root / 'setup.py']
    for folder in LINTED_FOLDERS:
        files += sorted(p for p in (source_root / folder).rglob('*.py')
                        if '__pycache__' not in p.parts)
    return [str(p.relative_to(source_root)) for p in files]


def _run_ruff(source_root, *args):
    return subprocess.run(
        [_ruff(), *args, '--config', str(source_root / 'ruff.toml'), '--no-cache'],
        cwd=source_root, capture_output=True, text=True, timeout=300, check=False,
        env={**os.environ, 'NO_COLOR': '1'})


@pytest.mark.linter
def test_ruff_config_selects_the_ament_rules(source_root):
    result = _run_ruff(source_root, 'check', '--show-settings', 'setup.py')
    assert result.returncode == 0, result.stderr
    settings = result.stdout
    assert 'linter.line_length = 99' in settings
    block = settings.split('linter.rules.enabled = [', 1)[1].split(']', 1)[0]
    enabled = set(re.findall(r'\(([A-Z]+[0-9]+)\)', block))
    # 99 columns, single quotes, google import order, D213 and D211, pyflakes.
    wanted = {'E501', 'Q000', 'I001', 'D213', 'D211', 'D401', 'F401', 'W291', 'E302', 'A001',
              'RUF100'}
    assert wanted <= enabled, f'ruff.toml does not enable {sorted(wanted - enabled)}'
    # ament ignores these: D212 is D213's opposite, D203 D211's; N806 would reject load_N.
    unwanted = {'D100', 'D103', 'D203', 'D212', 'D404', 'N806'}
    assert not unwanted & enabled, f'ruff.toml enables {sorted(unwanted & enabled)}'


@pytest.mark.linter
def test_ruff_is_clean(source_root):
    files = _python_files(source_root)
    assert 'setup.py' in files and len(files) > 1
    result = _run_ruff(source_root, 'check', '--output-format=concise', *files)
    assert result.returncode == 0, (
        f'ruff found style problems (fix them, `ruff check --fix` helps):\n'
        f'{result.stdout}{result.stderr}')


@pytest.mark.linter
def test_pre_commit_runs_the_same_ruff_check(source_root):
    import yaml
    config = yaml.safe_load((source_root / '.pre-commit-config.yaml').read_text())
    hooks = [hook for repo in config['repos'] for hook in repo['hooks']]
    ruff = [hook for hook in hooks if hook['id'] == 'ruff']
    assert ruff and ruff[0]['entry'].split() == ['ruff', 'check', '--config', 'ruff.toml']
    # A local hook: pre-commit downloads nothing to run it.
    assert all(repo['repo'] == 'local' for repo in config['repos'])
