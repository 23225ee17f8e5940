"""The core's imports: every module of ``ciscvx_core`` imports on its own (no ROS, no repository
on ``sys.path``), its module-level imports form no cycle, and the CLI imports a command's module
only when that command is parsed."""
import ast
import os
import shutil
import subprocess
import sys
import textwrap

from conftest import REPO

CORE = os.path.join(REPO, 'ciscvx_core')
# never importable from the core: ROS, the interface messages, the nodes and the repository's
# benchmarks (the nodes and ciscvx_core are installed in the venv as well, hence blocked by name)
BLOCKED = ('rclpy', 'ament_index_python', 'ciscvx_interfaces', 'ciscvx_ros', 'benchmarks')

_IMPORT_ALL = textwrap.dedent('''
    import importlib, importlib.abc, os, pkgutil, sys, traceback

    BLOCKED, COPY = {blocked!r}, {copy!r}
    attempts = []

    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split('.')[0] in BLOCKED:
                attempts.append(name)
                raise ImportError(f'{{name}} is blocked in this test')
            return None

    sys.meta_path.insert(0, Block())
    sys.path.insert(0, COPY)
    import ciscvx_core
    assert ciscvx_core.__file__.startswith(COPY), ciscvx_core.__file__
    names, failed = [], []
    for m in pkgutil.walk_packages(ciscvx_core.__path__, 'ciscvx_core.',
                                   onerror=lambda name: failed.append((name, 'walk failed'))):
        if m.name.rpartition('.')[2] == '__main__':          # runs the CLI when imported
            continue
        names.append(m.name)
        try:
            mod = importlib.import_module(m.name)
            assert mod.__file__.startswith(COPY), mod.__file__
        except BaseException:
            failed.append((m.name, traceback.format_exc(limit=4)))
    for name, tb in failed:
        print('FAILED', name, tb, sep='\\n')
    print('blocked imports tried:', sorted(set(attempts)))
    print('imported', len(names), 'modules')
    sys.exit(1 if failed or attempts else 0)
''')


def test_every_core_module_imports_without_ros_or_the_repository(tmp_path):
    copy = tmp_path / 'site'
    shutil.copytree(CORE, copy / 'ciscvx_core', ignore=shutil.ignore_patterns('__pycache__'))
    code = _IMPORT_ALL.format(blocked=BLOCKED, copy=str(copy))
    env = {k: v for k, v in os.environ.items() if k not in ('PYTHONPATH', 'PYTHONHOME')}
    # -I: no PYTHONPATH, no user site, neither the current directory nor a script's on sys.path
    proc = subprocess.run([sys.executable, '-I', '-c', code], cwd=str(tmp_path), env=env,
                          capture_output=True, text=True, timeout=600)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-6000:]
    assert 'blocked imports tried: []' in out and int(out.split('imported ')[1].split()[0]) > 40


# ---- the module-level import graph

def _modules():
    """{module name: (path, is_package)} of every .py file under ciscvx_core/."""
    out = {}
    for d, _, files in os.walk(CORE):
        for f in files:
            if f.endswith('.py'):
                path = os.path.join(d, f)
                name = os.path.relpath(path, REPO)[:-3].replace(os.sep, '.')
                is_pkg = name.endswith('.__init__')
                out[name[:-len('.__init__')] if is_pkg else name] = (path, is_pkg)
    return out


def _module_level_imports(body):
    """The Import/ImportFrom nodes executed when the module is imported: top-level statements
    and those inside module-level if/try/with blocks, not inside functions or classes' methods,
    and not under ``if TYPE_CHECKING:``."""
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If):
            test = node.test
            if getattr(test, 'id', getattr(test, 'attr', None)) == 'TYPE_CHECKING':
                yield from _module_level_imports(node.orelse)
            else:
                yield from _module_level_imports(node.body)
                yield from _module_level_imports(node.orelse)
        elif isinstance(node, (ast.Try, getattr(ast, 'TryStar', ast.Try))):
            for block in (node.body, node.orelse, node.finalbody):
                yield from _module_level_imports(block)
            for handler in node.handlers:
                yield from _module_level_imports(handler.body)
        elif isinstance(node, (ast.With, ast.ClassDef)):
            yield from _module_level_imports(node.body)


def import_graph():
    """{module: set of ciscvx_core modules it imports at module level}. Importing ``a.b.c``
    also runs the packages ``a`` and ``a.b``, so those are edges too, except the importing
    module's own enclosing packages (already being imported when it runs)."""
    mods = _modules()
    graph = {}
    for name, (path, is_pkg) in mods.items():
        with open(path) as f:
            tree = ast.parse(f.read(), path)
        package = name if is_pkg else name.rpartition('.')[0]
        targets = set()
        for node in _module_level_imports(tree.body):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
                continue
            if node.level:
                parts = package.split('.')
                base = '.'.join(parts[:len(parts) - node.level + 1]
                                + ([node.module] if node.module else []))
            else:
                base = node.module
            targets.add(base)
            targets.update(f'{base}.{a.name}' for a in node.names if f'{base}.{a.name}' in mods)
        parts = name.split('.')
        own = {'.'.join(parts[:i]) for i in range(1, len(parts) + 1)}
        edges = set()
        for t in targets:
            tp = t.split('.')
            edges.update(m for m in ('.'.join(tp[:i]) for i in range(1, len(tp) + 1))
                         if m in mods and m not in own)
        graph[name] = edges
    return graph


def find_cycle(graph):
    """One cycle of ``graph`` as a list ``[a, b, ..., a]``, or None."""
    state = {}                                   # 1: on the current path, 2: done
    path = []

    def visit(v):
        state[v] = 1
        path.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == 1:
                return path[path.index(w):] + [w]
            if w not in state:
                cycle = visit(w)
                if cycle:
                    return cycle
        path.pop()
        state[v] = 2
        return None

    for v in sorted(graph):
        if v not in state:
            cycle = visit(v)
            if cycle:
                return cycle
    return None


def test_find_cycle_names_a_cycle():
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b'}, 'b': set(), 'c': {'a', 'b'}}) is None


def test_core_module_level_imports_have_no_cycle():
    graph = import_graph()
    assert {'ciscvx_core.cli', 'ciscvx_core.plan', 'ciscvx_core.outcome',
            'ciscvx_core.scp.recorder'} <= set(graph)
    assert 'ciscvx_core.canonical' in graph['ciscvx_core.scp.loop']     # the graph sees edges
    cycle = find_cycle(graph)
    assert cycle is None, 'import cycle: ' + ' -> '.join(cycle)


# ---- the CLI's command table

def test_cli_imports_a_command_module_only_for_that_command():
    code = textwrap.dedent('''
        import sys
        from ciscvx_core import cli
        mods = [m for m, _ in cli.COMMANDS.values()]
        loaded = lambda: sorted(m for m in mods if m in sys.modules)
        help_text = cli.build_parser().format_help()
        assert all(name in help_text for name in cli.COMMANDS), help_text
        assert loaded() == [], loaded()
        args = cli.build_parser('solve').parse_args(['solve', '--task', 't.yaml', '--out', 'o'])
        assert (args.task, args.out, args.set) == ('t.yaml', 'o', []), args
        assert loaded() == ['ciscvx_core.io.solve_command'], loaded()
        print('ok')
    ''')
    proc = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip() == 'ok', proc.stdout + proc.stderr
    top = subprocess.run([sys.executable, '-m', 'ciscvx_core', '--help'], cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert top.returncode == 0 and 'check-dynamics' in top.stdout and 'solve' in top.stdout
    assert 'bench' not in top.stdout.split()
