"""
The package's import graph: no cycle, layers run one way, no module too long.

Every module of ``tire_shell_ros`` in the source tree (what a contributor edits) is parsed with
``ast``, and every ``import``/``from ... import`` of a package module counts, at any depth: an
import inside a function is an edge like any other, since it only moves the circle from import
time to call time. ``from pkg import name`` is an edge to ``pkg.name`` when that is a module,
else to ``pkg`` (a package's ``__init__``).
"""

import ast

import pytest

PACKAGE = 'tire_shell_ros'

# The layer order of DESIGN.md (model -> table -> bag -> node -> cli), with every other part of
# the package placed by what it imports. A module may import modules of its own layer and of
# the layers before it, never of a later one.
#   model      the report's math: no ROS, no files, imports nothing else of the package.
#   top-level  the modules directly in tire_shell_ros/ (paths, outputs, output_policy,
#              tire_file, ...): helpers for every layer above the model; they import the model
#              and each other, and the model imports none of them ("no files").
#   table      grid, file format, interpolation.
#   fit        tire-file constants fitted to observations: the model and tire files, below
#              figures (the claims table builds on it).
#   figures    the report's figures from the model (series, render): beside the table, and
#              below bag, since they read no bag.
#   claims     the report's claims against the model (docs/claims.md): the fit's quantities
#              and the figures' sweeps, nothing of bags or ROS.
#   bag        MCAP bags, no DDS.
#   plots      plots of a recorded bag: they read bags (bag.reader), nothing of ROS.
#   fleet      many bags through process on Dask (bag.process, bag.tire_table), no ROS.
#   node       the rclpy node and its runner.
#   ros        rclpy tools built on the node and bags: record, play, monitor, demo.
#   sim        the MuJoCo vehicle simulator: above the node and the recorder, which it starts
#              as child processes and whose topics it speaks.
#   cli        argument parsing only; imports anything below it.
LAYERS = ('model', 'top-level', 'table', 'fit', 'figures', 'claims', 'bag', 'plots', 'fleet',
          'node', 'ros', 'sim', 'cli')
TOP_LEVEL = 'top-level'

# No module over this many lines (issue 12), unless it is one cohesive class: name it here
# with the reason.
MAX_LINES = 650
LONG_MODULE_EXCEPTIONS = {}


def module_name(root, path):
    """Dotted name of a source file under ``root`` (the folder holding the package)."""
    parts = list(path.relative_to(root).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def package_modules(root, package=PACKAGE):
    """Return {dotted name: path} of every module of ``package`` under ``root``."""
    files = sorted(p for p in (root / package).rglob('*.py') if '__pycache__' not in p.parts)
    return {module_name(root, p): p for p in files}


def _is_package(path):
    return path.name == '__init__.py'


def _resolve_from(name, path, node):
    """Return the absolute module an ``ImportFrom`` names (relative imports resolved)."""
    if not node.level:
        return node.module or ''
    base = name.split('.') if _is_package(path) else name.split('.')[:-1]
    base = base[:len(base) - (node.level - 1)]
    return '.'.join(base + ([node.module] if node.module else []))


def imported_modules(name, path, modules):
    """Package modules that module ``name`` (file ``path``) imports anywhere: {module: line}."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = {}

    def add(target, line):
        if target in modules and target != name:
            found.setdefault(target, line)

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                # `import a.b.c` binds and runs a.b.c: the longest prefix that is a module.
                dotted = alias.name.split('.')
                while dotted and '.'.join(dotted) not in modules:
                    dotted.pop()
                add('.'.join(dotted), node.lineno)
        elif isinstance(node, ast.ImportFrom):
            source = _resolve_from(name, path, node)
            for alias in node.names:
                sub = f'{source}.{alias.name}'
                add(sub if sub in modules else source, node.lineno)
    return found


def import_graph(root, package=PACKAGE):
    """Return ({module: {imported module: line}}, {module: path}) for the whole package."""
    modules = package_modules(root, package)
    graph = {name: imported_modules(name, path, modules) for name, path in modules.items()}
    return graph, modules


def tangles(graph):
    """Return the strongly connected components of more than one module (Tarjan), sorted."""
    index, low, stack, on_stack, components = {}, {}, [], set(), []

    def visit(v):
        # Recursion depth is bounded by the module count (~100).
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(components)


def cycles(graph):
    """
    Return one import circle per tangle: a path ``[a, b, ..., a]`` through its modules.

    The path shows which imports close the circle; the tangle may hold more modules.
    """
    return [_circle_in(graph, set(c)) for c in tangles(graph)]


def _circle_in(graph, component):
    """One circle through a strongly connected component, start module repeated at the end."""
    start = min(component)
    parents, frontier = {start: None}, [start]
    while frontier:                      # breadth first: the shortest way back to start
        nxt = []
        for v in frontier:
            for w in sorted(graph[v]):
                if w == start:
                    path = [v]
                    while parents[path[-1]] is not None:
                        path.append(parents[path[-1]])
                    return path[::-1] + [start]
                if w in component and w not in parents:
                    parents[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f'no circle in component {sorted(component)}')


def describe_circle(graph, modules, root, circle):
    steps = []
    for a, b in zip(circle, circle[1:]):
        where = modules[a].relative_to(root)
        steps.append(f'{a} -> {b} ({where}:{graph[a][b]})')
    return '\n    '.join(steps)


def layer_of(name, modules):
    """Return the layer of a package module (``LAYERS``); None where no rule places it."""
    parts = name.split('.')
    if len(parts) == 1:
        return TOP_LEVEL                 # the package's own __init__
    if parts[1] in LAYERS:
        return parts[1]
    if len(parts) == 2 and not _is_package(modules[name]):
        return TOP_LEVEL
    return None                          # a subpackage that LAYERS does not name


@pytest.fixture(scope='module')
def graph_and_modules(source_root):
    graph, modules = import_graph(source_root)
    assert len(modules) > 50, f'found only {len(modules)} modules under {source_root}'
    return graph, modules


def test_no_import_cycle(graph_and_modules, source_root):
    graph, modules = graph_and_modules
    found = tangles(graph)
    text = '\n  '.join(f'{", ".join(c)}; one circle:\n    '
                       + describe_circle(graph, modules, source_root, _circle_in(graph, set(c)))
                       for c in found)
    assert not found, (f'{len(found)} set(s) of modules importing each other in a circle '
                       f'(imports inside functions counted):\n  {text}')


def test_every_module_has_a_layer(graph_and_modules):
    graph, modules = graph_and_modules
    unplaced = sorted(m for m in graph if layer_of(m, modules) is None)
    assert not unplaced, f'modules in no layer of test_imports.LAYERS: {unplaced}'


def test_layers_run_one_way(graph_and_modules, source_root):
    graph, modules = graph_and_modules
    rank = {layer: k for k, layer in enumerate(LAYERS)}
    upward = []
    for a in sorted(graph):
        for b, line in sorted(graph[a].items()):
            la, lb = layer_of(a, modules), layer_of(b, modules)
            if la is not None and lb is not None and rank[lb] > rank[la]:
                upward.append(f'{a} ({la}) imports {b} ({lb}) at '
                              f'{modules[a].relative_to(source_root)}:{line}')
    assert not upward, ('imports against the layer order ' + ' -> '.join(LAYERS) + ':\n  '
                        + '\n  '.join(upward))


def test_no_module_is_too_long(graph_and_modules, source_root):
    _graph, modules = graph_and_modules
    long = {name: len(path.read_text().splitlines()) for name, path in modules.items()}
    over = sorted(f'{modules[n].relative_to(source_root)}: {k} lines' for n, k in long.items()
                  if k > MAX_LINES and n not in LONG_MODULE_EXCEPTIONS)
    assert not over, f'modules over {MAX_LINES} lines (split them, or name the one cohesive ' \
                     f'class and why in LONG_MODULE_EXCEPTIONS): {over}'
    stale = sorted(n for n in LONG_MODULE_EXCEPTIONS if long.get(n, 0) <= MAX_LINES)
    assert not stale, f'LONG_MODULE_EXCEPTIONS names modules that are short now: {stale}'


# ------------------------------------------------------------------- the checker checks itself
def _write_package(root, files):
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_graph_sees_function_level_and_relative_imports(tmp_path):
    _write_package(tmp_path, {
        'pkg/__init__.py': 'from pkg.sub import thing\n',
        'pkg/sub/__init__.py': '',
        'pkg/sub/a.py': 'from pkg.sub import b\n',
        'pkg/sub/b.py': 'def f():\n    from . import c\n    return c\n',
        'pkg/sub/c.py': 'import pkg.sub.a.nothing\n',
        'pkg/sub/thing.py': 'from .. import helper\n',
        'pkg/helper.py': 'import os\n',
    })
    graph, _modules = import_graph(tmp_path, 'pkg')
    assert graph['pkg'] == {'pkg.sub.thing': 1}
    assert graph['pkg.sub.a'] == {'pkg.sub.b': 1}             # a submodule, not pkg.sub
    assert graph['pkg.sub.b'] == {'pkg.sub.c': 2}             # inside a function, relative
    assert graph['pkg.sub.c'] == {'pkg.sub.a': 1}             # longest prefix that is a module
    assert graph['pkg.sub.thing'] == {'pkg.helper': 1}
    assert cycles(graph) == [['pkg.sub.a', 'pkg.sub.b', 'pkg.sub.c', 'pkg.sub.a']]


def test_a_from_import_of_a_name_is_an_edge_to_the_package(tmp_path):
    _write_package(tmp_path, {
        'pkg/__init__.py': 'from pkg.low import VALUE\n',
        'pkg/low.py': 'from pkg import OTHER\nVALUE = 1\n',
    })
    graph, _modules = import_graph(tmp_path, 'pkg')
    assert graph['pkg.low'] == {'pkg': 1}
    assert cycles(graph) == [['pkg', 'pkg.low', 'pkg']]
