"""
The suite runs against the installed package, and the install carries every data file.

Under ``scripts/test.sh`` (which sets TIRE_SHELL_INSTALLED_TEST=1) the package must come from
the venv's site-packages; under ``colcon test`` from the workspace's install space. A developer
running pytest on an editable install gets an explicit skip here, never a silent pass.
"""

import os
import pathlib
import sys
import sysconfig

import pytest

import tire_shell_ros
from tire_shell_ros import paths

PACKAGE = 'tire_shell_ros'
CONSOLE_SCRIPTS = ('tire-shell', 'tire_shell_node', 'tire_shell_wheels', 'tire_shell_record',
                   'tire_shell_play', 'tire_shell_monitor', 'tire_shell_sim')


def _package_dir():
    return pathlib.Path(tire_shell_ros.__file__).resolve().parent


def _is_under(path, folder):
    try:
        path.resolve().relative_to(pathlib.Path(folder).resolve())
        return True
    except ValueError:
        return False


def _prefix():
    """Return the install prefix the package came from (``.../lib/pythonX.Y/site-packages/..``)."""
    package_dir = _package_dir()
    site = package_dir.parent
    assert site.name in ('site-packages', 'dist-packages'), (
        f'{PACKAGE} imported from {package_dir}, which is not in a site-packages folder')
    return site.parent.parent.parent


@pytest.fixture(scope='module')
def installed(source_root):
    """Skip (visibly) an editable/source import unless the run requires the installed copy."""
    required = os.environ.get('TIRE_SHELL_INSTALLED_TEST') == '1'
    from_source = _is_under(_package_dir(), source_root)
    if from_source and not required:
        pytest.skip(f'{PACKAGE} is imported from the source tree (editable install); '
                    'run scripts/test.sh to test the installed package')
    return _prefix()


def test_package_is_imported_from_site_packages_not_the_source_tree(installed, source_root):
    assert not _is_under(_package_dir(), source_root / PACKAGE), (
        f'{PACKAGE} was imported from the source tree {source_root}')
    if os.environ.get('TIRE_SHELL_INSTALLED_TEST') == '1':
        purelib = sysconfig.get_paths()['purelib']
        assert _is_under(_package_dir(), purelib), (
            f'{PACKAGE} imported from {_package_dir()}, not the venv site-packages {purelib}')


def test_share_dir_resolves_to_the_installed_share(installed):
    share = paths.share_dir()
    assert share.resolve() == (installed / 'share' / PACKAGE).resolve()


def test_installed_share_has_config_launch_and_package_marker(installed, source_root):
    share = installed / 'share' / PACKAGE
    assert (share / 'package.xml').read_bytes() == (source_root / 'package.xml').read_bytes()
    marker = installed / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file(), f'ament index marker missing: {marker}'

    tires = sorted(p.name for p in (share / 'config' / 'tires').glob('*.yaml'))
    assert 'bias_ply_7.50x14.yaml' in tires and 'belted_7.50x14.yaml' in tires, tires

    launch = sorted(p.name for p in (share / 'launch').glob('*.launch.py'))
    source_launch = sorted(p.name for p in (source_root / 'launch').glob('*.launch.py'))
    assert source_launch, 'no launch/*.launch.py in the source tree'
    assert launch == source_launch


@pytest.mark.parametrize('folder', ['config', 'launch', 'bags'])
def test_every_source_data_file_is_installed_unchanged(installed, source_root, folder):
    share = installed / 'share' / PACKAGE
    source_files = sorted(
        p.relative_to(source_root) for p in (source_root / folder).rglob('*')
        if p.is_file() and '__pycache__' not in p.parts)
    missing = [str(rel) for rel in source_files if not (share / rel).is_file()]
    assert not missing, f'not installed under {share}: {missing} (add them to setup.py)'
    changed = [str(rel) for rel in source_files
               if (share / rel).read_bytes() != (source_root / rel).read_bytes()]
    assert not changed, f'installed copies differ from the source (re-install): {changed}'


@pytest.mark.parametrize('script', CONSOLE_SCRIPTS)
def test_console_script_is_installed(installed, script):
    if os.environ.get('TIRE_SHELL_INSTALLED_TEST') == '1':
        folder = pathlib.Path(sys.executable).parent  # the venv's bin/
    else:
        folder = installed / 'lib' / PACKAGE  # setup.cfg's script_dir, where `ros2 run` looks
    path = folder / script
    assert path.is_file() and os.access(path, os.X_OK), f'{script} not installed in {folder}'
