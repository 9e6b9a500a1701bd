"""The review document (`modelgen derive`): both formats, and that what it shows is right."""
import re
import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pytest

from modelgen.studies import report
from modelgen.planar import shapes
from modelgen.planar.chain import derive
from modelgen.planar.functions import functions
from modelgen.description.spec import bundled, load

ROBOTS = bundled()


@pytest.fixture(scope="module")
def docs():
    """Every bundled robot rendered once in each format."""
    return {(n, f): report.render(load(n), f) for n in ROBOTS for f in report.FORMATS}


def _md_tables(text):
    """Markdown tables as lists of rows (cells stripped), outside code blocks."""
    tables, cur, in_code = [], None, False
    for line in text.splitlines():
        if line.startswith("```"):
            in_code = not in_code
            continue
        if not in_code and line.startswith("|"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            cur = cur if cur is not None else []
            cur.append(cells)
            continue
        if cur is not None:
            tables.append(cur)
            cur = None
    if cur is not None:
        tables.append(cur)
    return tables


def _table_after(text, heading):
    return _md_tables(text[text.index(heading):])[0]


def _tex_text_outside_math(tex):
    body = tex[tex.index(r"\begin{document}"):]
    body = re.sub(r"\\begin\{align\*\}.*?\\end\{align\*\}", "", body, flags=re.S)
    body = re.sub(r"\\\[.*?\\\]", "", body, flags=re.S)
    body = re.sub(r"(?<!\\)\$.*?(?<!\\)\$", "", body, flags=re.S)
    return body


# ------------------------------------------------------------------ both formats

@pytest.mark.parametrize("name", ROBOTS)
def test_markdown_is_well_formed(docs, name):
    md = docs[name, "md"]
    assert md.startswith(f"# modelgen review: {name}\n")
    assert md.count("```") % 2 == 0
    for sec in ("## Parameters", "## Coordinates", "## Shape functions", "## Segments",
                "## Which coordinates", "## Operation counts"):
        assert sec in md
    tables = _md_tables(md)
    assert len(tables) >= 8
    for t in tables:
        assert len(t) >= 3, t                                   # header, rule, a row
        assert all(re.fullmatch(r":?-+:?", c) for c in t[1]), t[1]
        assert {len(r) for r in t} == {len(t[0])}, t[0]         # every row as wide as the header


@pytest.mark.parametrize("name", ROBOTS)
def test_latex_is_a_complete_escaped_document(docs, name):
    tex = docs[name, "tex"]
    r = load(name)
    assert tex.startswith(r"\documentclass") and "{article}" in tex.splitlines()[0]
    assert tex.count(r"\begin{document}") == 1 and tex.rstrip().endswith(r"\end{document}")
    pkgs = set(re.findall(r"\\usepackage(?:\[[^]]*\])?\{([^}]*)\}", tex))
    assert pkgs <= {"amsmath", "booktabs", "longtable"}
    assert tex.isascii()                                        # no raw unicode for pdflatex
    for env in ("longtable", "align*", "itemize"):
        assert tex.count(rf"\begin{{{env}}}") == tex.count(rf"\end{{{env}}}")
    assert tex.count(r"\begingroup") == tex.count(r"\endgroup")
    # underscores: escaped in text (the C names), only bare inside math
    assert r.cname.replace("_", r"\_") in tex
    assert re.search(r"(?<!\\)_", _tex_text_outside_math(tex)) is None
    assert tex.count("{") - tex.count(r"\{") == tex.count("}") - tex.count(r"\}")


def test_unknown_format_is_refused():
    with pytest.raises(ValueError, match="unknown format"):
        report.render(load("single-link"), "html")


def test_deterministic(docs):
    assert report.render(load("thesis-3dof"), "md") == docs["thesis-3dof", "md"]


# ------------------------------------------------------------------ content

def test_shape_polynomials_are_the_exact_sympy_ones(docs):
    md = docs["thesis-3dof", "md"]
    r = load("thesis-3dof")
    n = 0
    for b in r.bodies:
        if b.arm is None:
            continue
        for k, psi in enumerate(shapes.polynomial_basis(b.arm.length, b.arm.mass, b.arm.modes),
                                1):
            assert f"ψ{k}(x) = {psi}\n" in md
            n += 1
    assert n == 4
    # the exact root checks: psi(0) = psi'(0) = 0 for every member, orthonormality exact
    assert md.count("Orthonormality, exact: ∫ψi ψj dm = δij for all i, j: holds.") == 2
    for t in _md_tables(md):
        if t[0][:3] == ["k", "ψk(0)", "ψk'(0)"]:
            assert all(row[1] == "0" and row[2] == "0" and row[5] == "1" for row in t[2:])


def test_arm_integrals_printed_to_12_digits(docs):
    md = docs["single-link", "md"]
    ai = shapes.arm_integrals(load("single-link").bodies[0].arm)
    for v in (*ai.Spsi, *ai.Sxpsi, *ai.psi_l, *ai.dpsi_l, ai.Kee[0, 0], ai.Kee[1, 1]):
        assert f"| {float(v):.12g} |" in md
    assert f"| {ai.Kee[0, 1]:.12g} |" in md


def test_gram_matrices_are_the_segments(docs):
    md = docs["thesis-3dof", "md"]
    segs = derive(load("thesis-3dof")).segments
    assert md.count("### Segment ") == len(segs) == 5
    assert "### Segment 5: body 3, hub frame (hub, payload)" in md
    t = _table_after(md, "### Segment 1:")
    G = np.array([[float(c) for c in row[1:]] for row in t[2:]])
    np.testing.assert_allclose(G, segs[0].G, rtol=1e-11, atol=0)
    assert "M = Σ_jl G_jl J_jᵀ J_l" in md and "C = Σ_jl G_jl J_jᵀ dJ_l/dt" in md


def test_eigen_basis_prints_beta_and_sigma():
    r = load("single-link")
    r = replace(r, name="single-link-eigen",
                bodies=tuple(replace(b, arm=replace(b.arm, basis="eigen")) for b in r.bodies))
    md = report.render(r, "md")
    assert "cosh(βk x/l) - cos(βk x/l) - σk (sinh(βk x/l) - sin(βk x/l))" in md
    assert "| 1 | 1.87510406871 | 0.734095513759 |" in md
    assert "| 2 | 4.69409113297 | 1.01846731876 |" in md
    tex = report.render(r, "tex")
    assert r"\sigma_k" in tex and tex.rstrip().endswith(r"\end{document}")


def test_rigid_robot_renders():
    r = load("thesis-3dof").as_rigid()
    md = report.render(r, "md")
    assert "No elastic coordinates" in md
    assert "M[θ1,θ1] = " in md and "cos(θ2 + θ3)" in md


# ------------------------------------------------------------------ dependency table

def test_dependencies_thesis_3dof():
    r = load("thesis-3dof")
    deps = report.mass_dependencies(r).deps
    th1, th2, th3 = 0, 1, 2
    elastic = set(range(3, 7))
    assert set(deps[th1, th1]) == {th2, th3} | elastic           # not theta1
    assert all(th1 not in v for v in deps.values())             # base rotation invariance
    assert deps[th3, th3] == ()                                 # last body about its joint
    assert all(th1 not in deps[i, th3] for i in range(3))
    assert set(deps[th2, th2]) == {th3, 5, 6}                   # body 3 pose in body 2's frame
    # an independent check of the claims by central differences on the generated M
    mass = next(g.fn for g in functions(r) if g.slot == "mass")
    q0 = np.array([0.3, 1.2, -1.5, 0.02, -0.01, 0.015, 0.005])
    e = np.eye(7) * 1e-6
    dM = [(np.array(mass(q0 + e[k])) - np.array(mass(q0 - e[k]))) / 2e-6 for k in range(7)]
    noise = 1e-9 * np.max(np.abs(np.array(mass(q0)))) / 1e-6   # roundoff of the difference
    assert np.max(np.abs(dM[th1])) < noise
    for k in {th2, th3} | elastic:
        assert abs(dM[k][th1, th1]) > 1e-2
    assert abs(dM[th2][th3, th3]) < noise and abs(dM[th3][th2, th2]) > 1e-2


def test_dependency_table_in_markdown(docs):
    md = docs["thesis-3dof", "md"]
    t = _table_after(md, "## Which coordinates")
    assert t[0] == ["M", "θ1", "θ2", "θ3", "q1_1", "q1_2", "q2_1", "q2_2"]
    rows = {row[0]: row[1:] for row in t[2:]}
    assert rows["θ1"][0] == "θ2, θ3, q1_1, q1_2, q2_1, q2_2"
    assert rows["θ3"][2] == "const"
    assert rows["θ2"][0] == ""                                  # lower triangle left empty
    assert "M does not depend on θ1." in md
    cb = _table_after(docs["clamped-beam", "md"], "## Which coordinates")
    assert cb[2][1] == "q1_1…q1_10"                             # runs are shortened


# ------------------------------------------------------------------ small models: M itself

def test_mass_entries_single_link(docs):
    r = load("single-link")
    ents = report.mass_entries(r)
    assert [(e.i, e.j) for e in ents] == [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    assert all(e.expr is not None for e in ents)                # simplified and checked
    md = docs["single-link", "md"]
    assert "## Entries of M" in md
    line = next(x for x in md.splitlines() if x.startswith("M[q1_1,q1_1] = "))
    assert "θ1" not in line and "cos(3.86672407532*q1_1 + 23.2088813384*q1_2)" in line
    assert "## Entries of M" not in docs["thesis-3dof", "md"]   # n_q = 7 > 4


# ------------------------------------------------------------------ operation counts

@pytest.mark.parametrize("name", ROBOTS)
def test_operation_counts_match_the_generated_functions(docs, name):
    r = load(name)
    fns = functions(r)
    rows = {row[0].strip("`"): row for row in _table_after(docs[name, "md"],
                                                           "## Operation counts")[2:]}
    assert list(rows) == [g.fn.name() for g in fns]
    for g in fns:
        row = rows[g.fn.name()]
        assert int(row[3]) == g.fn.n_instructions()
        assert int(row[6]) == g.fn.n_nodes()
        assert row[2] != "n/a" and int(row[2]) >= int(row[3])   # CSE never adds work


@pytest.mark.parametrize("name", ROBOTS)
def test_uncse_functions_compute_the_same(name):
    """The rebuilt (no-CSE) functions are the generated ones, so the counts compare alike."""
    r = load(name)
    raws = report.uncse_functions(r)
    rng = np.random.default_rng(3)
    for g in functions(r):
        raw = raws[g.slot]
        args = [rng.uniform(-1, 1, g.fn.size_in(i)) for i in range(g.fn.n_in())]
        if g.slot == "rigid_ik":
            args[1] = np.array([1.0])
        a, b = g.fn(*args), raw(*args)
        for x, y in zip(a if isinstance(a, (list, tuple)) else [a],
                        b if isinstance(b, (list, tuple)) else [b]):
            np.testing.assert_allclose(np.array(y), np.array(x), rtol=1e-12, atol=1e-12,
                                       err_msg=g.slot)


# ------------------------------------------------------------------ LaTeX compiles

_TABLES = ("tabular", "longtable")
_MATH = ("align*", "align", "equation", "equation*", "gather*", "multline*")


def _tex_parses(tex: str) -> None:
    """A TeX-aware check without a TeX engine: pylatexenc parses the whole document
    strictly (balanced groups and environments), and in text (outside math) no `_ ^ #`
    is bare and `&` appears only as a column separator of a table or alignment."""
    pytest.importorskip("pylatexenc")
    from pylatexenc import latexwalker as lw
    nodes, _, _ = lw.LatexWalker(tex, tolerant_parsing=False).get_latex_nodes()
    assert tex.lstrip().startswith(r"\documentclass")
    envs = [n for n in nodes if n.isNodeType(lw.LatexEnvironmentNode)]
    assert [e.environmentname for e in envs] == ["document"], "one document environment"
    bad = []

    def walk(ns, in_table):
        for n in ns or ():
            if n is None or n.isNodeType(lw.LatexMathNode):
                continue
            if n.isNodeType(lw.LatexCharsNode):
                text = n.chars
                bad.extend(c for c in "_^#" if c in text)
                if "&" in text and not in_table:
                    bad.append("&")
            elif n.isNodeType(lw.LatexEnvironmentNode):
                if n.environmentname not in _MATH:
                    walk(n.nodelist, in_table or n.environmentname in _TABLES)
            elif n.isNodeType(lw.LatexGroupNode):
                walk(n.nodelist, in_table)
            elif n.isNodeType(lw.LatexMacroNode) and n.nodeargd is not None:
                walk([a for a in n.nodeargd.argnlist if a is not None], in_table)
    walk(nodes, False)
    assert not bad, f"unescaped {sorted(set(bad))} in text"


def _tex_compiles(tex: str, where) -> None:
    """pdflatex builds the document (where a TeX engine with the document's packages is
    installed; always checked by _tex_parses)."""
    pkgs = re.findall(r"\\usepackage(?:\[[^]]*\])?\{([^}]*)\}", tex)
    if shutil.which("pdflatex") is None or shutil.which("kpsewhich") is None or any(
            subprocess.run(["kpsewhich", f"{p}.sty"], capture_output=True).returncode
            for p in pkgs):
        return
    (where / "doc.tex").write_text(tex)
    p = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "doc.tex"],
                       cwd=where, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout[-3000:]
    assert (where / "doc.pdf").stat().st_size > 0
    log = (where / "doc.log").read_text(errors="replace")
    assert "Overfull \\hbox" not in log


@pytest.mark.parametrize("name", ["single-link", "thesis-3dof"])
def test_latex_compiles(docs, name, tmp_path):
    _tex_parses(docs[name, "tex"])
    _tex_compiles(docs[name, "tex"], tmp_path)


@pytest.mark.parametrize("name", ["dd-arm", "ur5", "hostile"])
def test_urdf_arm_latex_is_a_compilable_escaped_document(name, tmp_path):
    """`derive ARM --format tex` for a URDF arm is a complete LaTeX article (it used to be
    a bare fragment without \\documentclass) with `_ ^ # &` of every name escaped by the
    one rule of emit/documents.py."""
    from pathlib import Path

    from modelgen.description import formats
    from modelgen.studies import report_spatial
    ref = name
    if name == "hostile":
        dd = Path(formats.find("dd-arm").load("dd-arm").source)
        text = dd.read_text().replace('name="joint1"', 'name="joint_1^#&amp;x"') \
            .replace('"base_link"', '"base_#link%~"')
        (tmp_path / "arm_$^.urdf").write_text(text)
        ref = str(tmp_path / "arm_$^.urdf")
    arm = formats.find(ref).load(ref)
    tex = report_spatial.render(arm, "tex")
    assert tex.startswith(r"\documentclass") and tex.rstrip().endswith(r"\end{document}")
    if name == "hostile":
        assert r"joint\_1\^{}\#\&x" in tex and r"base\_\#link\%\~{}" in tex
    _tex_parses(tex)
    _tex_compiles(tex, tmp_path)


# ------------------------------------------------------------------ gravity and stiffening

def _angled_stiffened(tmp_path):
    """single-link (one mode) in gravity at an angle, with foreshortening: a stiffened
    model small enough to render in seconds."""
    src = load("single-link").source
    text = open(src).read().replace('name = "single-link"', 'name = "angled-link"') \
        .replace("modes = 2", "modes = 1")
    text += '\n[gravity]\ng = 9.81\ndirection = [0.6, -0.8]\n\n[model]\nstiffening = "foreshortening"\n'
    p = tmp_path / "angled-link.toml"
    p.write_text(text)
    return load(str(p))


def _gravity_lines(md):
    block = md[md.index("### V_g and g at the undeformed configuration"):]
    block = block[block.index("```") + 4:]
    return block[:block.index("```")].strip().splitlines()


@pytest.mark.parametrize("which", ["vertical-2link", "angled"])
def test_gravity_terms_against_the_independent_model(docs, tmp_path, which):
    """derive prints V_g, the structure of g(q) and the constants that enter it: the printed
    V_g(theta, 0) and g_i(theta, 0) evaluated at random angles equal the independent
    quadrature model's potential and gravity force (checks/numref.py: particles, m g . r)
    to the 12 printed digits; 'depends on' equals the coordinates whose central
    difference of numref's g_i is nonzero; the G_1j of the P bases add up to the robot's
    mass; and with stiffening the H(l) printed for each arm equals numref's quadrature."""
    import sympy as sp
    from modelgen.checks.numref import NumericModel, make_shapes
    r = load("vertical-2link") if which == "vertical-2link" else _angled_stiffened(tmp_path)
    md = docs["vertical-2link", "md"] if which == "vertical-2link" else report.render(r, "md")
    dx, dy = r.gravity.direction
    assert f"gravity g = 9.81 m/s^2 along [{report._fmt(dx)}, {report._fmt(dy)}]" in md
    assert "no gravity" not in md
    nm = NumericModel(r)
    N, n = r.n_joints, r.n_q
    th = sp.symbols(" ".join(f"θ{i + 1}" for i in range(N)))
    th = th if isinstance(th, tuple) else (th,)
    lines = _gravity_lines(md)
    assert len(lines) == 1 + n
    funcs = [sp.lambdify(th, sp.sympify(ln.split(" = ", 1)[1], locals={str(s): s for s in th}))
             for ln in lines]
    rng = np.random.default_rng(3)
    for _ in range(4):
        q = np.zeros(n)
        q[:N] = rng.uniform(-np.pi, np.pi, N)
        ref = np.concatenate([[nm.potential_energy(q)], nm.gravity_force(q)])
        got = np.array([float(f(*q[:N])) for f in funcs])
        assert np.abs(got - ref).max() <= 1e-10 * np.abs(ref).max()
    # which coordinates each g_i depends on, by central differences of numref's g
    tab = _table_after(md, "### Which coordinates each entry of g depends on")
    coords = report.coordinates(r)
    dmax = np.zeros((n, n))
    for _ in range(3):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, N), rng.uniform(-0.05, 0.05, n - N)])
        for k in range(n):
            e = np.zeros(n)
            e[k] = 1e-5
            dmax[:, k] = np.maximum(dmax[:, k], np.abs(nm.gravity_force(q + e) -
                                                       nm.gravity_force(q - e)) / 2e-5)
    for i, row in enumerate(tab[2:]):
        listed = {s.strip() for s in row[1].split(",")}
        expect = {coords[k].md for k in range(n) if dmax[i, k] > 1e-6 * dmax.max()}
        assert listed == expect, (row[0], listed, expect)
    # the mass moments of V_g: the P bases carry every part's mass
    gt = _table_after(md, "## Gravity")
    total = sum(float(row[3]) for row in gt[2:] if row[2].startswith("P ="))
    parts = [p for b in r.bodies for p in (b.hub, b.tip) if p is not None] + \
        [b.arm for b in r.bodies if b.arm is not None] + \
        ([r.payload] if r.payload is not None else [])
    assert total == pytest.approx(sum(p.mass for p in parts), rel=1e-11)
    if which == "vertical-2link":
        # by hand from the description: the joint-1 and joint-2 moments of the links
        b1, b2, pl = r.bodies[0], r.bodies[1], r.payload
        L1 = b1.hub.length + b1.arm.length + b1.tip.length
        m1 = b1.hub.mass * b1.hub.com + b1.arm.mass * (b1.hub.length + b1.arm.length / 2) + \
            b1.tip.mass * (b1.hub.length + b1.arm.length + b1.tip.com)
        a2 = b2.hub.length + b2.arm.length
        m2 = b2.hub.mass * b2.hub.com + b2.arm.mass * (b2.hub.length + b2.arm.length / 2) + \
            pl.mass * (a2 + pl.com)
        outer = b2.hub.mass + b2.arm.mass + pl.mass
        g = r.gravity.g
        assert lines[0] == (f"V_g(θ, 0) = {report._fmt(g * (m1 + outer * L1))}*sin(θ1) + "
                            f"{report._fmt(g * m2)}*sin(θ1 + θ2)")
        assert "## Geometric stiffening" not in md
    else:
        sec = md[md.index("## Geometric stiffening (foreshortening)"):]
        arm = r.bodies[0].arm
        H = make_shapes(arm, r.arm_modes[0]).shortening(arm.length)[0]
        tabH = _md_tables(sec)[0]
        got = np.array([[float(c) for c in row[1:]] for row in tabH[2:]])
        assert np.abs(got - H).max() <= 1e-11 * np.abs(H).max()
        assert "c4 = -1/2 q1_1 q1_1 R(β) e1" in md      # the segment's stiffening bases


def test_gravity_latex_compiles(docs, tmp_path):
    tex = docs["vertical-2link", "tex"]
    assert r"\section{Gravity}" in tex and r"V_g(\theta, 0)" in tex
    _tex_parses(tex)
    _tex_compiles(tex, tmp_path)
