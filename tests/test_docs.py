"""The repository stands alone: no file points to material outside it, and every relative
link in the Markdown documents resolves to a file in the repository."""
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _tracked():
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    files = out.stdout.split() if out.returncode == 0 else []
    if not files:       # not a git checkout (an sdist): every file
        files = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file()]
    return [ROOT / f for f in files if (ROOT / f).is_file()]


def test_nothing_points_outside_the_repository():
    bad = []
    pat = re.compile(r"THEORY\.md|\bTHEORY (section|§|\d)|\.\./shared|shared/seeds|shared/notes")
    for f in _tracked():
        if f.suffix in (".png", ".so", ".o", ".a") or f.name == "test_docs.py":
            continue
        try:
            text = f.read_text()
        except UnicodeDecodeError:
            continue
        for i, line in enumerate(text.splitlines(), 1):
            if pat.search(line):
                bad.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()[:100]}")
    assert not bad, "\n".join(bad)


def test_markdown_links_resolve():
    bad = []
    for f in _tracked():
        if f.suffix != ".md":
            continue
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", f.read_text()):
            if re.match(r"[a-z]+://", target) or target.startswith("mailto:"):
                continue
            if not (f.parent / target).exists():
                bad.append(f"{f.relative_to(ROOT)}: {target}")
    assert not bad, "\n".join(bad)


def test_the_run_input_page_is_the_run_input_table():
    """docs/inputs.md shows RUN_INPUTS (modelgen/description/inputs.py) row for row: the
    one table of run inputs is also the documentation's."""
    from modelgen.description.inputs import markdown_table
    text = (ROOT / "docs" / "inputs.md").read_text()
    assert text.endswith(markdown_table()), "regenerate the table in docs/inputs.md"


def test_runtime_source_lists_are_the_ones_of_resources():
    """The runtime sources written out in docs/packaging.md, examples/Makefile and
    README's runtime table (the mg_ff.h row) are modelgen/resources.py's lists, in the
    same order where the order is the link order."""
    from modelgen.resources import FEEDFORWARD_SOURCES, PLANAR_RUNTIME, SPATIAL_RUNTIME
    pk = (ROOT / "docs" / "packaging.md").read_text()
    rows = dict(re.findall(r"^\| (planar flexible \(TOML\)|rigid arm \(URDF\)) \| `([^`]*)` \|$",
                           pk, re.M))
    assert rows["planar flexible (TOML)"].split() == list(PLANAR_RUNTIME["sources"])
    assert rows["rigid arm (URDF)"].split() == list(SPATIAL_RUNTIME["sources"])
    mk = (ROOT / "examples" / "Makefile").read_text()
    rt = re.search(r"^RT_SRC = (.*?)\n(?!\s)", mk, re.M | re.S).group(1)
    assert [s.replace("$(RT)/", "") for s in rt.replace("\\", " ").split()] == \
        list(PLANAR_RUNTIME["sources"])
    rd = (ROOT / "README.md").read_text()
    ff = re.search(r"^\| `mg_ff\.h` \|.*\| `([^`]*)` \|$", rd, re.M).group(1)
    assert set(ff.split()) == set(FEEDFORWARD_SOURCES)
