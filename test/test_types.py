"""
Type hints on the public boundaries, checked by mypy (``mypy.ini`` at the source root).

mypy reads the source tree, as the linters do. It reports only the modules named in ``TYPED``
and reads the rest of the package for their types (``follow_imports = silent``).
"""

import ast
import os
import subprocess
import sys
import textwrap

import pytest

# The modules mypy checks, each with the public names whose signatures must be fully typed
# (a class: its __init__ and every public method). To check one more module, add its line.
TYPED = {
    'tire_shell_ros/model/solve.py': ('solve',),
    'tire_shell_ros/model/inverse.py': ('deflection_for_load',),
    'tire_shell_ros/table/lookup.py': ('TireTable', 'SidedTable', 'make_table', 'load_table'),
    'tire_shell_ros/output_policy.py': ('fallback_pressure_Pa', 'status_name', 'check_input',
                                        'check_pressure', 'series_conditions', 'levels',
                                        'published_mask', 'summary_text'),
    'tire_shell_ros/node/parameters.py': ('Spec', 'Config', 'declare', 'validate'),
    'tire_shell_ros/bag/writer.py': ('BagWriter',),
    'tire_shell_ros/bag/reader.py': ('BagReader',),
}


def _mypy(source_root, *files):
    return subprocess.run(
        [sys.executable, '-m', 'mypy', '--config-file', str(source_root / 'mypy.ini'), *files],
        cwd=source_root, capture_output=True, text=True, timeout=600, check=False,
        env={**os.environ, 'MYPYPATH': str(source_root), 'NO_COLOR': '1'})


def _untyped(function, is_method):
    """Return the parameters (and 'return') of a def that carry no annotation."""
    args = function.args
    params = [*args.posonlyargs, *args.args]
    static = any(isinstance(d, ast.Name) and d.id == 'staticmethod'
                 for d in function.decorator_list)
    if is_method and not static:
        params = params[1:]                      # self / cls
    params += [*args.kwonlyargs, *(a for a in (args.vararg, args.kwarg) if a)]
    missing = [a.arg for a in params if a.annotation is None]
    if function.returns is None:
        missing.append('return')
    return missing


def _boundary_gaps(path, names):
    """Return {'module.name': [unannotated parts]} for the public names of one module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    defs = {node.name: node for node in tree.body
            if isinstance(node, (ast.FunctionDef, ast.ClassDef))}
    gaps = {}
    for name in names:
        assert name in defs, f'{path.name} defines no top-level {name}'
        node = defs[name]
        if isinstance(node, ast.FunctionDef):
            functions = [(name, node, False)]
        else:
            functions = [(f'{name}.{f.name}', f, True) for f in node.body
                         if isinstance(f, ast.FunctionDef)
                         and (not f.name.startswith('_') or f.name == '__init__')]
        for label, function, is_method in functions:
            missing = _untyped(function, is_method)
            if missing:
                gaps[label] = missing
    return gaps


@pytest.mark.parametrize('module', sorted(TYPED))
def test_public_boundaries_are_annotated(source_root, module):
    gaps = _boundary_gaps(source_root / module, TYPED[module])
    assert not gaps, f'{module}: unannotated parameters or returns: {gaps}'


def test_mypy_is_clean_on_the_typed_modules(source_root):
    result = _mypy(source_root, *sorted(TYPED))
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Success: no issues found' in result.stdout, result.stdout


def test_mypy_catches_a_wrong_call(source_root, tmp_path):
    """The hints have teeth: wrong calls of each boundary are reported, right ones are not."""
    usage = tmp_path / 'usage.py'
    usage.write_text(textwrap.dedent("""\
        from tire_shell_ros.model import deflection_for_load, solve, Tire
        from tire_shell_ros.table import TireTable


        def right(table: TireTable, tire: Tire) -> float:
            heights, flags = table.deflection_for_load([900.0, 1e3], 1.0, return_flags=True)
            load = solve(tire, 1.0, heights, loss='structural').load_N
            out = table.lookup(1.0, 0.02)
            return float(deflection_for_load(tire, load, 1.0)[0] + out['load_N'])


        def wrong(table: TireTable, tire: Tire) -> None:
            solve('bias_ply_7.50x14', 1.0, 0.02)
            deflection_for_load(tire, 1000.0, 1.0, loss=1)
            table.lookup(1.0, 0.02, tolerance=3)
            count: int = table.deflection_for_load(1000.0, 1.0)
            TireTable.load('table.npz', check_model='no')
        """))
    result = _mypy(source_root, str(usage))
    errors = [line for line in result.stdout.splitlines() if ': error:' in line]
    lines = sorted({int(line.split(':')[1]) for line in errors})
    assert lines == [13, 14, 15, 16, 17], result.stdout
