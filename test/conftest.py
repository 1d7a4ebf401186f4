"""
Shared set-up for every test: DDS on this machine, and the package imported as installed.

Tests run against the installed package (``scripts/test.sh`` runs the venv's pytest with
``--import-mode=importlib``; ``colcon test`` runs ``python -m pytest`` from the source folder).
Either way the source tree must not shadow the installed copy, so it is taken off ``sys.path``
here, before any test module imports ``tire_shell_ros``. The test folder itself is put on
``sys.path`` instead, so plain helper modules in it (``from scalar_reference import ...``)
import under the importlib mode too; it holds no package that could shadow the installed one.
"""

import os
import pathlib
import sys

import pytest

TEST_DIR = pathlib.Path(__file__).resolve().parent
SOURCE_ROOT = TEST_DIR.parent


def _is_source_root(entry):
    """Tell whether a ``sys.path`` entry is the source tree (``''`` is the working directory)."""
    try:
        return pathlib.Path(entry or os.getcwd()).resolve() == SOURCE_ROOT
    except OSError:
        return False


# The colcon path runs `python -m pytest` with the source folder as working directory, which
# puts that folder first on sys.path. Drop it so `import tire_shell_ros` finds the installed
# package (an editable install keeps working: its finder is on sys.meta_path, not sys.path).
sys.path[:] = [entry for entry in sys.path if not _is_source_root(entry)]
if str(TEST_DIR) not in sys.path:
    sys.path.insert(0, str(TEST_DIR))

# DDS stays on this machine for this process and every child it starts: loopback discovery
# only, and the inherited domain (scripts/test.sh and CI set one; 42 otherwise).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '42')
# Plots never need a display.
os.environ.setdefault('MPLBACKEND', 'Agg')


@pytest.fixture(scope='session')
def source_root():
    """Return the source tree (the folder holding package.xml), for tests of its files."""
    return SOURCE_ROOT


@pytest.fixture(scope='session')
def venv_bin():
    """Return the folder of the running interpreter, where the console scripts are installed."""
    return pathlib.Path(sys.executable).parent


@pytest.fixture
def ros_env():
    """
    Return an environment for child processes that use DDS.

    A copy of ``os.environ`` with loopback-only discovery and the session's ROS_DOMAIN_ID.
    """
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = os.environ['ROS_DOMAIN_ID']
    return env


@pytest.fixture
def env(tmp_path):
    """Return an environment for child processes with a table cache of the test's own."""
    out = dict(os.environ)
    out['TIRE_SHELL_CACHE'] = str(tmp_path / 'cache')
    out['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return out


def pytest_configure(config):
    """Register the markers the suite uses, so a typo in one is an error, not a new mark."""
    config.addinivalue_line('markers', 'linter: style checks (ruff with the ament rules)')
