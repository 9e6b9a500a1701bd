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
