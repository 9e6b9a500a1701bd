"""The installable C package of a generated folder.

A generated folder builds one static library, lib<m>.a, holding the model and the
runtime_c sources its runtimes need (copied into the folder, so the folder builds and
installs on its own), and installs it with `make install PREFIX=...` or CMake's
`install()`: headers in include/<m>/, the library in lib/, a pkg-config file
lib/pkgconfig/<m>.pc and a CMake package lib/cmake/<m>/ for `find_package(<m>)`
(imported target <m>::<m>). The model header carries the modelgen version and a digest
of the library's sources (docs/packaging.md).
"""
from __future__ import annotations

import hashlib

from modelgen.emit.folder import MANIFEST, manifest
from modelgen.emit.precision import selftest_context
from modelgen.resources import PLANAR_RUNTIME, RUNTIME, SPATIAL_RUNTIME

# what each kind of model's runtimes need: one list, in modelgen/resources.py


def runtime_files(kind: str) -> dict[str, bytes]:
    """The runtime_c headers and sources copied into a folder of `kind` ("planar" or
    "spatial"), name -> bytes."""
    rt = PLANAR_RUNTIME if kind == "planar" else SPATIAL_RUNTIME
    return {n: (RUNTIME / n).read_bytes() for n in rt["headers"] + rt["sources"]}


def digest(files: dict[str, bytes], names) -> str:
    """SHA-256 (hex) over the named files in name order, each as name, NUL, size, NUL,
    bytes: what `<M>_MODEL_DIGEST` states about the library's sources."""
    h = hashlib.sha256()
    for n in sorted(names):
        data = files[n]
        h.update(n.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
    return h.hexdigest()


def context(m: str, kind: str, files: dict[str, bytes], version: str,
            real: str = "double") -> dict:
    """Template variables of the packaging files: the library's sources and installed
    headers, the version split for CMake and the header macros, and the digest of every
    library source present in `files` (call it once the model's .c and the CasADi
    sources are in, before <m>_model.h is rendered: the digest is written there)."""
    rt = PLANAR_RUNTIME if kind == "planar" else SPATIAL_RUNTIME
    model_src = [f"{m}_casadi.c", f"{m}_model.c"]
    headers = [f"{m}_model.h", f"{m}_casadi.h", *rt["headers"]]
    lib_src = model_src + list(rt["sources"])
    parts = (version.split("+")[0].split(".") + ["0", "0", "0"])[:3]
    nums = [int("".join(c for c in p if c.isdigit()) or 0) for p in parts]
    return dict(model_sources=model_src, runtime_sources=list(rt["sources"]),
                lib_sources=lib_src, headers=headers,
                version_parts=nums, cmake_version=".".join(str(v) for v in nums),
                digest=digest(files, [n for n in lib_src + headers if n != f"{m}_model.h"]),
                real=real)


def render(env, ctx: dict) -> dict[str, bytes]:
    """The files `make install` and CMake's install() put beside the library."""
    m = ctx["m"]
    out = {}
    for tpl, name in (("package_config.cmake.j2", f"{m}Config.cmake"),
                      ("package_version.cmake.j2", f"{m}ConfigVersion.cmake"),
                      ("package_targets.cmake.j2", f"{m}Targets-make.cmake.in"),
                      ("package.pc.j2", f"{m}.pc.in")):
        out[name] = env.get_template(tpl).render(**ctx).encode()
    return out


def complete(files: dict[str, bytes], env, ctx: dict, kind: str, model_c: str,
             templates) -> dict[str, bytes]:
    """The rest of a model folder once `files` holds the CasADi sources: the runtime
    sources (the folder builds lib<m>.a on its own), <m>_model.c from `model_c`, then the
    header and build files from `templates` ((template, name) pairs, rendered with the
    package context: the header states the digest of the sources before it; the self-test
    reads `real` and emit.precision.selftest_context), the package files and the
    manifest."""
    m, real = ctx["m"], ctx["real"]
    files.update(runtime_files(kind))
    ctx.update(selftest_context(real))
    files[f"{m}_model.c"] = env.get_template(model_c).render(**ctx).encode()
    ctx.update(context(m, kind, files, ctx["version"], real))
    for tpl, name in templates:
        files[name] = env.get_template(tpl).render(**ctx).encode()
    files.update(render(env, ctx))
    files[MANIFEST] = manifest(files)
    return files
