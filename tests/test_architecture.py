"""The package's layers (docs/architecture.md): every import, at module level or inside a
function, points to the importer's own layer or one below it."""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "modelgen"
LAYERS = {"resources": 0, "description": 0, "symbolic": 1, "dynamics": 1, "planar": 2, "spatial": 2,
          "emit": 3, "native": 4, "checks": 5, "fmi": 5, "studies": 6, "embedded": 6, "cli": 7, "commands": 7, "api": 7,
          "__init__": 0, "__main__": 7}


def _layer(module: str) -> int:
    parts = module.split(".")
    assert parts[0] == "modelgen", module
    if len(parts) == 1:
        return 0
    return LAYERS[parts[1]]


def _imports(path: Path):
    mod = "modelgen." + ".".join(path.relative_to(PKG).with_suffix("").parts)
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("modelgen"):
            if node.module == "modelgen":
                for a in node.names:
                    yield mod, f"modelgen.{a.name}" if a.name in LAYERS else "modelgen"
            else:
                yield mod, node.module
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("modelgen"):
                    yield mod, a.name
        elif isinstance(node, ast.ImportFrom) and node.level:
            raise AssertionError(f"{mod}: relative import (use absolute modelgen.* imports)")


def test_imports_point_down():
    bad = []
    files = sorted(PKG.rglob("*.py"))
    assert len(files) > 30
    for f in files:
        for importer, imported in _imports(f):
            # the package's __init__ re-exports the public API (layer 7) lazily, on first
            # use of one of its names (PEP 562 __getattr__), and for type checkers
            if importer == "modelgen.__init__" and imported == "modelgen.api":
                continue
            if _layer(imported) > _layer(importer):
                bad.append(f"{importer} imports {imported}")
    assert not bad, "\n".join(bad)


def test_every_subpackage_has_a_layer():
    for d in PKG.iterdir():
        if d.is_dir() and (d / "__init__.py").exists():
            assert d.name in LAYERS, d.name


def test_every_subpackage_ships_in_the_wheel():
    """A subpackage missing from pyproject's explicit package list would be absent from
    the wheel: the checkout works, an installed modelgen fails on import."""
    import tomllib
    listed = set(tomllib.loads((PKG.parent / "pyproject.toml").read_text())
                 ["tool"]["setuptools"]["packages"])
    found = {"modelgen." + ".".join(d.relative_to(PKG).parts)
             for d in PKG.rglob("*") if d.is_dir() and (d / "__init__.py").exists()}
    assert found - listed == set(), f"add to [tool.setuptools] packages: {sorted(found - listed)}"


def test_package_init_imports_the_api_lazily_only():
    """`import modelgen.description` must not import the studies: modelgen/__init__.py
    imports modelgen.api only inside __getattr__ or under TYPE_CHECKING."""
    tree = ast.parse((PKG / "__init__.py").read_text())
    for node in tree.body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            mods = [node.module] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
            assert not any(m and m.startswith("modelgen") for m in mods), ast.dump(node)
    import subprocess
    import sys
    code = ("import sys, modelgen, modelgen.description.spec; "
            "print('modelgen.api' in sys.modules, 'modelgen.studies' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"]


def _graph():
    """module -> the package's modules it imports (module level or inside a function)."""
    mods = {}
    for f in PKG.rglob("*.py"):
        parts = f.relative_to(PKG).with_suffix("").parts
        m = ".".join(("modelgen",) + parts)
        mods[m[:-len(".__init__")] if m.endswith(".__init__") else m] = f
    g = {m: set() for m in mods}
    for m, f in mods.items():
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and \
                    node.module.startswith("modelgen"):
                for a in node.names:
                    t = f"{node.module}.{a.name}"
                    if node.module == "modelgen" and a.name == "__version__":
                        continue    # the version string, not the package's lazy API facade
                    g[m].add(t if t in mods else node.module)
            elif isinstance(node, ast.Import):
                g[m].update(a.name for a in node.names if a.name in mods)
    return {m: {t for t in ts if t in mods and t != m} for m, ts in g.items()}


def test_no_import_cycles():
    """No module imports, directly or through others, a module that imports it (a
    function-level import included): the graph is acyclic, so every module can be read,
    tested and replaced from the bottom up."""
    g = _graph()
    state, cycles = {}, []

    def visit(m, path):
        state[m] = 1
        for t in sorted(g[m]):
            if state.get(t) == 1:
                cycles.append(" -> ".join(path[path.index(t):] + [t]))
            elif t not in state:
                visit(t, path + [t])
        state[m] = 2
    for m in sorted(g):
        if m not in state:
            visit(m, [m])
    assert not cycles, "\n".join(cycles)


def test_no_module_is_imported_by_a_string():
    """importlib.import_module / __import__ / "package.module:attribute" strings hide an
    import from the layer and cycle checks above: every import is an import statement."""
    import re
    pat = re.compile(r"import_module\(|__import__\(|[\"']modelgen(\.\w+)+:\w+[\"']")
    bad = [f"{f.relative_to(PKG.parent)}:{i}: {line.strip()}"
           for f in sorted(PKG.rglob("*.py"))
           for i, line in enumerate(f.read_text().splitlines(), 1) if pat.search(line)]
    assert not bad, "\n".join(bad)


def test_the_default_feedforward_is_named_once():
    """`--ff`'s default is native/feedforward.py DEFAULT: no other module spells a method
    name as a default (a keyword default, an `or` fallback, a dict .get fallback). The
    independent reference (checks/refsim.py) keeps its own defaults on purpose."""
    import re
    from modelgen.native.feedforward import DEFAULT, METHODS
    assert DEFAULT in METHODS
    names = "|".join(re.escape(m) for m in METHODS)
    pat = re.compile(rf"""(?:\b(?:ff|default)\s*(?::\s*str\s*)?=\s*|\bor\s+|\.get\(["']ff["'],\s*)["']({names})["']""")
    bad = []
    for f in sorted(PKG.rglob("*.py")):
        rel = f.relative_to(PKG).as_posix()
        if rel in ("native/feedforward.py", "checks/refsim.py"):
            continue
        for i, line in enumerate(f.read_text().splitlines(), 1):
            code = line.split("#")[0]
            if pat.search(code):
                bad.append(f"{rel}:{i}: {line.strip()}")
    assert not bad, "\n".join(bad)
