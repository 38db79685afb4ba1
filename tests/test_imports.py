"""The modules of gdpnet/ import each other without circles, counting imports inside functions."""
import ast
import glob
import os

from conftest import ROOT

PACKAGE = "gdpnet"
PKG_DIR = os.path.join(ROOT, PACKAGE)
INIT = "__init__"


def _modules() -> dict:
    """module name -> parsed source, for every gdpnet/*.py."""
    out = {}
    for path in sorted(glob.glob(os.path.join(PKG_DIR, "*.py"))):
        with open(path, encoding="utf-8") as f:
            out[os.path.splitext(os.path.basename(path))[0]] = ast.parse(f.read(), path)
    return out


def _compiled() -> set:
    """Names of the compiled submodules (gdpnet/_native*.so, its .pyi stub)."""
    names = {os.path.basename(p).split(".")[0] for p in glob.glob(os.path.join(PKG_DIR, "*.so"))}
    return names | {os.path.basename(p)[:-4] for p in glob.glob(os.path.join(PKG_DIR, "*.pyi"))}


def _targets(node: ast.AST, modules) -> set:
    """The gdpnet modules one import statement names (at any depth of the file);
    ``modules``: the names of the package's submodules."""
    found = set()
    if isinstance(node, ast.Import):  # import gdpnet, import gdpnet.x [as y]
        for alias in node.names:
            parts = alias.name.split(".")
            if parts[0] == PACKAGE:
                found.add(parts[1] if len(parts) > 1 and parts[1] in modules else INIT)
    elif isinstance(node, ast.ImportFrom):
        if node.level == 1:  # from . import x / from .x import y
            base = node.module.split(".") if node.module else []
        elif node.level == 0 and node.module and node.module.split(".")[0] == PACKAGE:
            base = node.module.split(".")[1:]  # from gdpnet import x / from gdpnet.x import y
        else:
            return found
        if base:
            found.add(base[0] if base[0] in modules else INIT)
        else:
            for alias in node.names:  # a submodule, or a name of the package's __init__
                found.add(alias.name if alias.name in modules else INIT)
    return found


def import_graph() -> dict:
    """module -> the gdpnet modules it imports (compiled modules such as _native have no
    .py and import nothing of the package, so they are left out)."""
    modules = _modules()
    known = set(modules) | _compiled()
    graph = {}
    for name, tree in modules.items():
        edges = set()
        for node in ast.walk(tree):
            edges |= _targets(node, known)
        edges.discard(name)
        graph[name] = sorted(edges & set(modules))
    return graph


def find_cycle(graph: dict):
    """One cycle as a list of modules (first == last), or None."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in graph.get(node, ()):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def test_the_graph_sees_every_kind_of_import():
    graph = import_graph()
    assert "vocaset" in graph["experiment"]       # from . import ..., vocaset
    assert "bake" in graph["experiment"]          # from .bake import MEAN_STYLE
    assert INIT in graph["check"]                 # import gdpnet as g, inside a function
    assert "bench" in graph["check"]              # from .bench import ..., inside a function
    assert "cli" in graph["__main__"]             # from .cli import main
    assert INIT not in graph["geometry"]          # from . import _native: compiled, not __init__


def test_finds_a_cycle_when_there_is_one():
    assert find_cycle({"a": ["b"], "b": ["c"], "c": ["a"], "d": []}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": ["b"], "b": [], "c": ["a", "b"]}) is None


def test_no_import_cycle():
    graph = import_graph()
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle in gdpnet/: " + " -> ".join(cycle)
