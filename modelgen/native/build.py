"""Compile generated C (and the runtimes) with the system compiler."""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from modelgen.description.spec import Robot
from modelgen.emit.folder import write
from modelgen.resources import RUNTIME

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]


class BuildError(RuntimeError):
    pass


def compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        raise BuildError("no C compiler found (set CC)")
    return cc


def build_shared(src_dir: Path, robot: Robot, out: Path, extra=("-O2",)) -> Path:
    """Compile <m>_casadi.c and <m>_model.c of a generated folder, with runtime_c's
    mg_batch.c (many states per call from Python), into a shared library."""
    m = robot.cname
    srcs = [str(Path(src_dir) / f"{m}_casadi.c"), str(Path(src_dir) / f"{m}_model.c"),
            str(RUNTIME / "mg_batch.c")]
    cmd = [compiler(), *STRICT, *extra, "-fPIC", "-shared", "-I", str(src_dir), "-o", str(out),
           *srcs, "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"compiling {src_dir} failed:\n$ {' '.join(cmd)}\n{r.stderr}")
    return Path(out)


_built: dict[str, Path] = {}
_digest: list[str] = []


def cache_root() -> Path:
    """The per-user build cache: $MODELGEN_CACHE, else $XDG_CACHE_HOME/modelgen/build,
    else ~/.cache/modelgen/build."""
    env = os.environ.get("MODELGEN_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "modelgen" / "build"


def source_digest() -> str:
    """Hash of everything that decides what modelgen generates and compiles: the package's
    Python sources, the templates and runtime_c (computed once per process)."""
    if not _digest:
        from modelgen.resources import TEMPLATES
        pkg = Path(__file__).resolve().parent.parent
        h = hashlib.sha256()
        for root in (pkg, TEMPLATES, RUNTIME):
            for f in sorted(root.rglob("*")):
                if f.is_file() and f.suffix in (".py", ".j2", ".c", ".h"):
                    h.update(str(f.relative_to(root)).encode())
                    h.update(f.read_bytes())
        _digest.append(h.hexdigest())
    return _digest[0]


def build_with_runtime(files, cname: str, sources, what: str, extra=("-O2",),
                       main: str | None = None, defines=(), key: str | None = None,
                       cached_only: bool = False) -> Path | None:
    """Generated model files + runtime_c `sources` compiled strict into a shared library,
    or with `main` (a runtime_c file with main()) into an executable.

    `files` is the generated folder (name -> bytes) or a callable returning it. Results are
    cached on disk (`cache_root()`) by a hash of what goes in: with `key` (a complete
    description of the model, e.g. the repr of the Robot) the hash is of key, the sources
    of modelgen itself, the compiler and its flags, so a cache hit needs no code
    generation at all; without it, of the files. Safe under concurrency: each build is
    made in a private folder and renamed into place; a loser of the race uses the
    winner's (identical) build. With cached_only (and key): the cached build, or None
    when there is none (nothing is generated or compiled)."""
    cc = compiler()
    tag = repr((cname, tuple(sources), tuple(extra), main, tuple(defines), cc)).encode()
    if cached_only:
        if key is None:
            raise ValueError("cached_only needs key")
        digest = hashlib.sha256(source_digest().encode() + key.encode() + tag).hexdigest()
        name = f"{cname}_{main[:-2]}" if main else f"lib{cname}_rt.so"
        hit = _built.get(digest) or cache_root() / digest[:32] / name
        return hit if hit.is_file() and os.environ.get("MODELGEN_NO_CACHE") != "1" else None
    if key is not None:
        digest = hashlib.sha256(source_digest().encode() + key.encode() + tag).hexdigest()
    else:
        if callable(files):
            files = files()
        digest = hashlib.sha256(b"".join(k.encode() + files[k] for k in sorted(files)) + tag
                                + b"".join(p.read_bytes() for p in sorted(RUNTIME.glob("*.[ch]")))
                                ).hexdigest()
    if digest in _built:
        return _built[digest]
    name = f"{cname}_{main[:-2]}" if main else f"lib{cname}_rt.so"
    final = cache_root() / digest[:32]
    if (final / name).is_file() and os.environ.get("MODELGEN_NO_CACHE") != "1":
        _built[digest] = final / name
        return final / name
    if callable(files):
        files = files()
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        probe = Path(tempfile.mkdtemp(prefix=".probe-", dir=final.parent))
        probe.rmdir()
    except OSError as e:
        raise OSError(e.errno, f"the build cache cannot be written ({e.strerror}); set "
                      f"MODELGEN_CACHE to a writable folder", str(final.parent)) from None
    d = Path(tempfile.mkdtemp(prefix=f".{digest[:12]}-", dir=final.parent))
    try:
        write(files, d / "gen", force=True)
        srcs = [RUNTIME / s for s in sources] + ([RUNTIME / main] if main else [])
        cmd = [cc, *STRICT, *extra, *(() if main else ("-fPIC", "-shared")), *defines,
               "-I", str(RUNTIME), "-I", str(d / "gen"), "-o", str(d / name), *map(str, srcs),
               str(d / "gen" / f"{cname}_casadi.c"), str(d / "gen" / f"{cname}_model.c"),
               "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode:
            raise BuildError(f"building {what} failed:\n$ {' '.join(cmd)}\n{r.stderr}")
        try:
            os.rename(d, final)
            d = None
        except OSError:                 # another process finished first: use its build
            if not (final / name).is_file():
                shutil.rmtree(final, ignore_errors=True)
                os.rename(d, final)
                d = None
    finally:
        if d is not None:
            shutil.rmtree(d, ignore_errors=True)
    _built[digest] = final / name
    return final / name
