"""`modelgen check --dir DIR`: the folder itself, before and beside the comparisons.

The comparisons compile the folder's model sources with the package's own runtimes; a
user builds the folder with its own Makefile and its own copies of the runtimes. So the
folder is also checked as a user has it:

* `verify(dir)`: every file its manifest (.modelgen-manifest, written by `generate`)
  lists must be there; files whose SHA-256 differs from what was written are reported
  (they are checked as they are now);
* `build(dir)`: the folder's own `make check` in a copy of it (the folder is never
  written): its library from its own sources and runtime copies with its own CFLAGS
  (-std=c99 -Werror ...), its self-test linked against that library and run.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from modelgen.checks.harness import CheckResult, Mismatch
from modelgen.emit.folder import MANIFEST

NAME = "the folder's own build (make check: library, self-test run)"


def verify(d: Path) -> tuple[list[str], list[str]]:
    """(missing, changed): the manifest's files that are absent, and those whose SHA-256
    is not the one written. No manifest: ([], [])."""
    mf = Path(d) / MANIFEST
    if not mf.is_file():
        return [], []
    missing, changed = [], []
    for line in mf.read_text(errors="replace").splitlines():
        if not line or line.startswith("#") or "  " not in line:
            continue
        digest, name = line.split("  ", 1)
        f = Path(d) / name
        if not f.is_file():
            missing.append(name)
        elif hashlib.sha256(f.read_bytes()).hexdigest() != digest:
            changed.append(name)
    return missing, changed


def build(d: Path) -> CheckResult:
    """The folder's `make check` in a temporary copy (CC from the environment, as `make`
    takes it); skipped without make or a Makefile."""
    d = Path(d)
    make = shutil.which("make")
    if make is None:
        return CheckResult.skip(NAME, "make is not installed")
    if not (d / "Makefile").is_file():
        return CheckResult.skip(NAME, f"{d} has no Makefile")
    with tempfile.TemporaryDirectory(prefix="modelgen-dir-") as tmp:
        copy = Path(tmp) / d.name
        shutil.copytree(d, copy, ignore=shutil.ignore_patterns("*.o", "*.a", "*.so"))
        env = dict(os.environ)
        env.pop("MAKEFLAGS", None)
        r = subprocess.run([make, "-s", "-C", str(copy), "check"], capture_output=True,
                           text=True, env=env)
    res = CheckResult(NAME, 0.0, 0.0)
    if r.returncode != 0:
        out = (r.stdout + r.stderr).replace(str(copy), str(d)).strip().splitlines()
        tail = "\n".join(out[-12:])
        res.add(Mismatch(NAME, f"make -C {d} check", {}, "exit status 0",
                         f"exit status {r.returncode}:\n{tail}", float("inf"), 0.0))
        res.worst = float("inf")
    return res
