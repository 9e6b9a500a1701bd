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
