"""Documents (the review documents of `modelgen derive`) from jinja2 templates, with one
escaping rule per format.

LaTeX: every value a template interpolates is escaped by the environment (`finalize`),
so `_ ^ # & % $ { } ~ \\` in a robot's, joint's or file's name can never break the
document; LaTeX that modelgen writes itself (math, commands) is passed as `TeX(...)`,
which the rule leaves alone. Markdown: values are written as they are, and a table cell
escapes its `|`. The document frame (\\documentclass ... \\end{document}) is
templates/article.tex.j2, shared by every LaTeX document.
"""
from __future__ import annotations

import jinja2

from modelgen.resources import TEMPLATES

_TEX_SPECIAL = {"\\": r"\textbackslash{}", "{": r"\{", "}": r"\}", "$": r"\$", "&": r"\&",
                "#": r"\#", "^": r"\^{}", "_": r"\_", "%": r"\%", "~": r"\~{}",
                "<": r"\textless{}", ">": r"\textgreater{}", "|": r"\textbar{}"}


def tex_escape(s) -> str:
    """The one LaTeX escaping rule: every character LaTeX treats specially, as text."""
    return "".join(_TEX_SPECIAL.get(c, c) for c in str(s))


class TeX(str):
    """LaTeX written by modelgen itself: not escaped again."""


def _tex_finalize(v):
    if v is None:
        return ""
    return v if isinstance(v, TeX) else tex_escape(v)


def md_cell(v) -> str:
    return str(v).replace("|", r"\|").replace("\n", " ")


def environment(fmt: str) -> jinja2.Environment:
    """The templates for documents in `fmt` ("md" or "tex")."""
    kw = {"finalize": _tex_finalize} if fmt == "tex" else {}
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False, **kw)
    env.filters["cell"] = md_cell
    env.filters["tex"] = TeX
    return env


def render(name: str, fmt: str, **context) -> str:
    return environment(fmt).get_template(name).render(**context)


def article(title: str, body: str) -> str:
    """A complete LaTeX article around `body` (LaTeX, not escaped) titled `title` (text,
    escaped)."""
    return render("article.tex.j2", "tex", title=title, body=TeX(body))
