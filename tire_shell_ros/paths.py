"""
Where the package's installed files are: config, launch, sample bags, table cache.

Works in a colcon install (ament index), a plain venv (``<prefix>/share``) and a source tree.
"""

import importlib.util
import os
import pathlib
import shutil
import sys

PACKAGE = 'tire_shell_ros'


def share_dir():
    """Return the package's share directory (``.../share/tire_shell_ros``)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return pathlib.Path(get_package_share_directory(PACKAGE))
    except Exception:  # the ament index is absent or the package not registered in it
        pass
    candidate = pathlib.Path(sys.prefix) / 'share' / PACKAGE
    if (candidate / 'config').is_dir():
        return candidate
    source_tree = pathlib.Path(__file__).resolve().parent.parent
    if (source_tree / 'config').is_dir():
        return source_tree
    raise FileNotFoundError(
        f'cannot find the {PACKAGE} share directory (config/, bags/); is the package installed?')


def console_script(name):
    """
    Return the installed console script ``name``: beside this interpreter, else on PATH.

    Raises
    ------
    FileNotFoundError
        If it is in neither place (the package is not installed).

    """
    beside = pathlib.Path(sys.executable).parent / name
    if beside.exists():
        return str(beside)
    found = shutil.which(name)
    if not found:
        raise FileNotFoundError(f'{name} is not installed (run scripts/setup_venv.sh, or '
                                'pip install -e .)')
    return found


def config_dir():
    """Return the installed ``config/`` directory."""
    return share_dir() / 'config'


def tires_dir():
    """Return the directory of the shipped tire YAML files."""
    return config_dir() / 'tires'


def cache_dir():
    """
    Return the lookup-table cache directory, creating it.

    ``$TIRE_SHELL_CACHE`` wins, then ``$XDG_CACHE_HOME/tire_shell_ros``, then
    ``~/.cache/tire_shell_ros``.
    """
    root = os.environ.get('TIRE_SHELL_CACHE')
    if not root:
        xdg = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
        root = os.path.join(xdg, PACKAGE)
    path = pathlib.Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def load_launch_module():
    """
    Import the installed ``launch/tire_shell.launch.py`` as a module.

    It imports ``launch`` only inside ``generate_launch_description``, so tools without the
    launch package (tests, benches, the demo) can use its ``wheel_node_settings``.
    """
    path = share_dir() / 'launch' / 'tire_shell.launch.py'
    spec = importlib.util.spec_from_file_location('tire_shell_launch', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
