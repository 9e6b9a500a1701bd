"""A C++ controller can include every runtime header and link the C runtimes and a
generated model (extern "C" guards; the headers are valid C++11)."""
import shutil
import subprocess
from pathlib import Path

import pytest

from modelgen.native.build import STRICT
from modelgen.native.runtime import SOURCES
from modelgen.resources import RUNTIME

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated" / "thesis-3dof"

PROGRAM = r"""
#include "thesis_3dof_model.h"
#include "mg_batch.h"
#include "mg_ff.h"
#include "mg_linalg.h"
#include "mg_loop.h"
#include "mg_mtip.h"
#include "mg_rigid.h"
#include "mg_sdre.h"
#include "mg_sim.h"
#include "mg_status.h"
#include "mg_svd.h"
#include "mg_work.h"
#include "mg_ctl.h"
#include "mg_rigid_model.h"
#include <cstdio>
#include <vector>

int main() {
    const mg_model *m = &thesis_3dof_model;
    const mg_ff_method *ff = mg_ff_find("modified-tip");
    if (!ff) return 3;
    mg_ff_args a = mg_ff_defaults();
    mg_worksize ws = ff->work_size(m);
    std::vector<double> rw(ws.n_real);
    std::vector<mg_int> iw(ws.n_int + 1);
    mg_ff_state s;
    double th0[3] = {0.95, -0.42, -0.53};
    int st = ff->init(&s, m, &a, th0, rw.data(), rw.size(), iw.data(), iw.size());
    double p[3] = {0, 0, 0}, z[3] = {0, 0, 0}, tau[3], th[3], thd[3], pff[3];
    if (!st) st = ff->step(&s, p, z, z, tau, th, thd, pff);
    /* one call into each other runtime, so every header's linkage is exercised */
    mg_worksize wl = mg_loop_work_size(m), wsim = mg_sim_work_size(m);
    mg_worksize wr = mg_rigid_work_size(m), wm = mg_mtip_work_size(m);
    if (!wl.n_real || wsim.n_real < wl.n_real || !wr.n_real || !wm.n_real) return 4;
    double A[4] = {2, 0, 0, 3}, U[4], sv[2], V[4], work[16];
    if (mg_svd(2, A, U, sv, V, work) != MG_OK || sv[0] != 3.0) return 5;
    mg_int piv[2];
    if (mg_lu(2, A, piv) != MG_OK) return 6;
    std::printf("%s\n", mg_status_str(st));
    return st;
}
"""


def test_cpp_program_links_the_runtimes(tmp_path, cc):
    cxx = shutil.which("c++") or shutil.which("g++")
    if not cxx:
        pytest.skip("no C++ compiler")
    objs = []
    runtime = dict.fromkeys((*SOURCES, "mg_batch.c"))   # each once: SOURCES may hold it
    for src in [*(RUNTIME / s for s in runtime),
                GEN / "thesis_3dof_casadi.c", GEN / "thesis_3dof_model.c"]:
        o = tmp_path / (src.stem + ".o")
        subprocess.run([cc, *STRICT, "-O1", "-I", str(RUNTIME), "-I", str(GEN), "-c", "-o",
                        str(o), str(src)], check=True, capture_output=True, text=True)
        objs.append(str(o))
    (tmp_path / "main.cpp").write_text(PROGRAM)
    exe = tmp_path / "main"
    r = subprocess.run([cxx, "-std=c++11", "-Wall", "-Wextra", "-Werror", "-pedantic",
                        "-I", str(RUNTIME), "-I", str(GEN), "-o", str(exe),
                        str(tmp_path / "main.cpp"), *objs, "-lm"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stdout + out.stderr
