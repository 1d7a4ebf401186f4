"""
The package's metadata is complete, the way rosdep, colcon and ``ros2 run`` read it.

package.xml declares every dependency the code imports (as rosdep keys), setup.cfg puts the
scripts where ``ros2 run`` looks, and setup.py installs every file under config/, launch/ and
bags/. These read the source tree; test_installed.py checks the install itself.
"""

import ast
import configparser
import json
import pathlib
import re
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

PACKAGE = 'tire_shell_ros'

# Top-level import name -> rosdep key. A new third-party import fails
# test_every_import_is_a_declared_dependency until it is added here and to package.xml.
ROSDEP_KEYS = {
    'ament_index_python': 'ament_index_python',
    'builtin_interfaces': 'builtin_interfaces',
    'dask': 'python3-dask',
    'diagnostic_msgs': 'diagnostic_msgs',
    'distributed': 'python3-distributed',
    'duckdb': 'python3-duckdb-pip',
    'foxglove': 'python3-foxglove-sdk-pip',
    'geometry_msgs': 'geometry_msgs',
    'hypothesis': 'python3-hypothesis',
    'lz4': 'python3-lz4',
    'matplotlib': 'python3-matplotlib',
    'mcap': 'python3-mcap-pip',
    'mcap_ros2': 'python3-mcap-ros2-support-pip',
    'mujoco': 'python3-mujoco-pip',
    'nav_msgs': 'nav_msgs',
    'numba': 'python3-numba',
    'numpy': 'python3-numpy',
    'psutil': 'python3-psutil',
    'pyarrow': 'python3-pyarrow-pip',
    'pytest': 'python3-pytest',
    'rcl_interfaces': 'rcl_interfaces',
    'rclpy': 'rclpy',
    'rosbags': 'python3-rosbags-pip',
    'rosgraph_msgs': 'rosgraph_msgs',
    'scipy': 'python3-scipy',
    'sensor_msgs': 'sensor_msgs',
    'std_msgs': 'std_msgs',
    'tqdm': 'python3-tqdm',
    'websockets': 'python3-websockets',
    'yaml': 'python3-yaml',
    'zstandard': 'python3-zstandard',
}
# Tools of the test and build machinery itself, not of the package.
NOT_DEPENDENCIES = {'setuptools', 'colcon_core', PACKAGE}


def _package_xml(source_root):
    return ElementTree.parse(source_root / 'package.xml').getroot()


def _tags(root, tag):
    return [element.text.strip() for element in root.findall(tag)]


def _imported_top_level_modules(folder):
    """Map each third-party top-level import under ``folder`` to the files that import it."""
    # Helper modules beside the tests and benchmarks (bench/ imports test/scalar_reference.py).
    local = {p.stem for side in ('test', 'bench') for p in (folder.parent / side).glob('*.py')}
    local |= {p.parent.name for p in folder.glob('*/*.py')}
    found = {}
    for path in sorted(folder.rglob('*.py')):
        tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names | NOT_DEPENDENCIES | local:
                    found.setdefault(top, set()).add(str(path.relative_to(folder.parent)))
    return found


def _missing_keys(imports, declared):
    unknown = {m: sorted(f) for m, f in imports.items() if m not in ROSDEP_KEYS}
    assert not unknown, (
        f'imports with no rosdep key in {__name__}.ROSDEP_KEYS (add one, and declare it in '
        f'package.xml): {unknown}')
    return {ROSDEP_KEYS[m]: sorted(f) for m, f in imports.items()
            if ROSDEP_KEYS[m] not in declared}


def test_package_xml_is_format_3_ament_python(source_root):
    root = _package_xml(source_root)
    assert root.tag == 'package' and root.get('format') == '3'
    assert _tags(root, 'name') == [PACKAGE]
    assert _tags(root, 'export/build_type') == ['ament_python']
    assert _tags(root, 'license') and root.find('maintainer').get('email')


def test_package_xml_version_matches_setup_py(source_root, setup_data):
    assert _tags(_package_xml(source_root), 'version') == [setup_data['version']]
    assert setup_data['name'] == PACKAGE


def test_every_runtime_import_is_an_exec_depend(source_root):
    declared = set(_tags(_package_xml(source_root), 'exec_depend'))
    missing = _missing_keys(_imported_top_level_modules(source_root / PACKAGE), declared)
    assert not missing, f'package.xml lacks <exec_depend> for: {missing}'


@pytest.mark.parametrize('folder', ['test', 'bench'])
def test_every_test_and_bench_import_is_declared(source_root, folder):
    root = _package_xml(source_root)
    declared = set(_tags(root, 'exec_depend')) | set(_tags(root, 'test_depend'))
    missing = _missing_keys(_imported_top_level_modules(source_root / folder), declared)
    assert not missing, f'package.xml lacks <test_depend> for: {missing}'


@pytest.mark.parametrize('tag', ['exec_depend', 'test_depend'])
def test_dependencies_are_sorted_and_unique(source_root, tag):
    keys = _tags(_package_xml(source_root), tag)
    assert keys, f'no <{tag}> in package.xml'
    assert keys == sorted(set(keys)), f'<{tag}> entries must be sorted and unique: {keys}'


def test_setup_cfg_puts_scripts_where_ros2_run_looks(source_root):
    config = configparser.ConfigParser()
    config.read(source_root / 'setup.cfg')
    assert config.get('develop', 'script_dir') == f'$base/lib/{PACKAGE}'
    assert config.get('install', 'install_scripts') == f'$base/lib/{PACKAGE}'


def test_resource_marker_exists_and_is_installed(source_root, setup_data):
    assert (source_root / 'resource' / PACKAGE).is_file()
    installed = dict(_data_file_map(setup_data))
    assert installed.get(f'resource/{PACKAGE}') == (
        f'share/ament_index/resource_index/packages/{PACKAGE}')
    assert installed.get('package.xml') == f'share/{PACKAGE}/package.xml'


@pytest.mark.parametrize('folder', ['config', 'launch', 'bags'])
def test_setup_py_installs_every_data_file(source_root, setup_data, folder):
    installed = dict(_data_file_map(setup_data))
    tree = sorted(
        str(p.relative_to(source_root)) for p in (source_root / folder).rglob('*')
        if p.is_file() and '__pycache__' not in p.parts and p.suffix != '.pyc')
    missing = [rel for rel in tree if rel not in installed]
    assert not missing, f'setup.py data_files does not install: {missing}'
    misplaced = {rel: installed[rel] for rel in tree if installed[rel] != f'share/{PACKAGE}/{rel}'}
    assert not misplaced, f'installed outside share/{PACKAGE}/<path>: {misplaced}'


def test_data_files_all_exist(source_root, setup_data):
    absent = [src for src, _ in _data_file_map(setup_data) if not (source_root / src).is_file()]
    assert not absent, f'setup.py data_files names files that do not exist: {absent}'


def test_console_scripts_point_at_existing_main_functions(source_root, setup_data):
    problems = []
    for spec in setup_data['console_scripts']:
        name, target = (part.strip() for part in spec.split('='))
        module, function = target.split(':')
        path = source_root.joinpath(*module.split('.')).with_suffix('.py')
        if not path.is_file():
            problems.append(f'{name}: {path.relative_to(source_root)} does not exist')
            continue
        tree = ast.parse(path.read_text(encoding='utf-8'))
        if not any(isinstance(node, ast.FunctionDef) and node.name == function
                   for node in tree.body):
            problems.append(f'{name}: no top-level {function}() in {module}')
    assert not problems, problems


def test_requirements_are_all_pinned(source_root):
    lines = (source_root / 'requirements.txt').read_text(encoding='utf-8').splitlines()
    requirements = [line.split('#')[0].strip() for line in lines]
    requirements = [r for r in requirements if r]
    unpinned = [r for r in requirements if not re.fullmatch(r'[A-Za-z0-9_.\-\[\]]+==[\w.]+', r)]
    assert requirements and not unpinned, f'requirements.txt lines not pinned with ==: {unpinned}'


def _data_file_map(setup_data):
    """Yield (source path, install path) for every file in setup.py's data_files."""
    for install_dir, files in setup_data['data_files']:
        for src in files:
            yield src, f'{install_dir}/{pathlib.PurePosixPath(src).name}'


_SETUP_PROBE = """
import json, sys
import setuptools

captured = {}
def fake_setup(**kwargs):
    captured.update(kwargs)
setuptools.setup = fake_setup
sys.argv = ['setup.py']
exec(compile(open('setup.py').read(), 'setup.py', 'exec'), {'__name__': '__main__'})
print(json.dumps({
    'name': captured['name'],
    'version': captured['version'],
    'data_files': captured.get('data_files', []),
    'console_scripts': captured.get('entry_points', {}).get('console_scripts', []),
}))
"""


@pytest.fixture(scope='module')
def setup_data(source_root):
    """Return setup.py's keyword arguments (name, version, data_files, console_scripts)."""
    result = subprocess.run([sys.executable, '-c', _SETUP_PROBE], cwd=source_root,
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, f'setup.py could not be read:\n{result.stderr}'
    return json.loads(result.stdout.strip().splitlines()[-1])
