"""
The colcon path: ``colcon build`` then ``colcon test`` in a workspace, as a ROS user does.

The source is copied into ``<tmp>/src/tire_shell_ros`` and built with the colcon of this
environment (colcon-common-extensions, pinned in requirements.txt). No ROS install is needed
for an ament_python package: colcon-ros reads package.xml with catkin_pkg and runs setup.py.
"""

import os
import pathlib
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

PACKAGE = 'tire_shell_ros'
CONSOLE_SCRIPTS = ('tire-shell', 'tire_shell_node', 'tire_shell_wheels', 'tire_shell_record',
                   'tire_shell_play', 'tire_shell_monitor', 'tire_shell_sim')
# `colcon test` runs only the package's metadata and install checks: fast, and no recursion
# into this file.
COLCON_TEST_FILES = ('test/test_package_layout.py', 'test/test_installed.py')
NOT_COPIED = ('.git', '.venv', 'build', 'install', 'log', 'out', '*.egg-info', '__pycache__',
              '.pytest_cache', '.hypothesis', '.ruff_cache')


def _not_copied(folder, names):
    """Leave out VCS data, build products and any virtual environment (TIRE_SHELL_VENV)."""
    skipped = set(shutil.ignore_patterns(*NOT_COPIED)(folder, names))
    return skipped | {name for name in names
                      if (pathlib.Path(folder) / name / 'pyvenv.cfg').is_file()}


def _colcon_env(tmp_path):
    env = dict(os.environ)
    # The outer run's markers and paths must not leak into the workspace's environment.
    for name in ('TIRE_SHELL_INSTALLED_TEST', 'PYTHONPATH', 'COLCON_PREFIX_PATH',
                 'PYTEST_ADDOPTS'):
        env.pop(name, None)
    env['COLCON_HOME'] = str(tmp_path / 'colcon_home')  # no user defaults.yaml
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PATH'] = str(pathlib.Path(sys.executable).parent) + os.pathsep + env.get('PATH', '')
    return env


def _run(cmd, cwd, env, timeout=600):
    result = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=timeout, check=False)
    return result, f'$ {" ".join(cmd)}\n{result.stdout}\n{result.stderr}'


@pytest.fixture(scope='module')
def workspace(source_root, tmp_path_factory):
    """Copy the source into a fresh workspace and `colcon build` it; return the workspace."""
    colcon = pathlib.Path(sys.executable).parent / 'colcon'
    assert colcon.is_file(), f'colcon is not installed next to {sys.executable}'
    ws = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(source_root, ws / 'src' / PACKAGE, symlinks=True, ignore=_not_copied)
    env = _colcon_env(ws)
    result, log = _run([str(colcon), 'build', '--event-handlers', 'console_cohesion+'], ws, env)
    assert result.returncode == 0, f'colcon build failed:\n{log}'
    return ws


def test_colcon_build_installs_console_scripts_where_ros2_run_looks(workspace):
    lib = workspace / 'install' / PACKAGE / 'lib' / PACKAGE
    for script in CONSOLE_SCRIPTS:
        path = lib / script
        assert path.is_file() and os.access(path, os.X_OK), f'{script} not in {lib}'
        shebang = path.read_text(encoding='utf-8').splitlines()[0]
        assert shebang.startswith('#!') and 'python' in shebang, f'{path}: {shebang}'


def test_colcon_build_installs_share_files_and_package_marker(workspace, source_root):
    prefix = workspace / 'install' / PACKAGE
    share = prefix / 'share' / PACKAGE
    assert (share / 'package.xml').read_bytes() == (source_root / 'package.xml').read_bytes()
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    tires = sorted(p.name for p in (share / 'config' / 'tires').glob('*.yaml'))
    assert {'bias_ply_7.50x14.yaml', 'belted_7.50x14.yaml'} <= set(tires), tires
    launch = sorted(p.name for p in (share / 'launch').glob('*.launch.py'))
    source_launch = sorted(p.name for p in (source_root / 'launch').glob('*.launch.py'))
    assert source_launch, 'no launch/*.launch.py in the source tree'
    assert launch == source_launch


def test_sourced_workspace_runs_the_cli(workspace):
    # What a ROS user does after building: source the workspace, then run the tool.
    script = (f'source {workspace}/install/setup.bash && '
              f'{workspace}/install/{PACKAGE}/lib/{PACKAGE}/tire-shell --help && '
              'python -c "import tire_shell_ros; print(tire_shell_ros.__file__)"')
    result, log = _run(['bash', '-c', script], workspace, _colcon_env(workspace), timeout=120)
    assert result.returncode == 0, log
    assert 'solve' in result.stdout and 'demo' in result.stdout, log
    imported_from = pathlib.Path(result.stdout.strip().splitlines()[-1])
    assert imported_from.is_relative_to(workspace / 'install' / PACKAGE), log


def test_colcon_test_passes_and_test_result_reports_no_failure(workspace):
    colcon = str(pathlib.Path(sys.executable).parent / 'colcon')
    env = _colcon_env(workspace)
    result, log = _run([colcon, 'test', '--packages-select', PACKAGE,
                        '--event-handlers', 'console_cohesion+',
                        '--pytest-args', *COLCON_TEST_FILES], workspace, env)
    assert result.returncode == 0, f'colcon test failed:\n{log}'

    junit = workspace / 'build' / PACKAGE / 'pytest.xml'
    suite = ElementTree.parse(junit).getroot()
    suite = suite if suite.tag == 'testsuite' else suite.find('testsuite')
    counts = {key: int(suite.get(key)) for key in ('tests', 'failures', 'errors')}
    assert counts['tests'] >= 10 and counts['failures'] == 0 and counts['errors'] == 0, (
        f'{counts}\n{log}')

    result, log = _run([colcon, 'test-result', '--all', '--verbose'], workspace, env)
    assert result.returncode == 0, f'colcon test-result reports failures:\n{log}'
    assert '0 errors, 0 failures' in result.stdout, log
