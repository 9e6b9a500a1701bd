"""Every feedforward of the registry, run through the C table by name, against the
independent reference the registry names for it (sample by sample, 1e-8 relative): a
method added to the registry is compared with its reference without a new test."""
import numpy as np
import pytest

from modelgen.checks import refsim
from modelgen.description import spec
from modelgen.native import feedforward as ffreg
from modelgen.native.runtime import Runtime
from modelgen.planar import kinematics
from modelgen.studies import manoeuvres

K = 150


@pytest.fixture(scope="module")
def setup():
    r = spec.load("thesis-3dof")
    tr = manoeuvres.get("line", r)
    return r, tr, Runtime(r), kinematics.ik(r, tr.p[0], branch=-1)


def test_every_method_has_its_reference_or_solver():
    """A causal method without an independent reference (refsim.REFERENCES), or an
    offline one without a solver (simulate.solvers()), is an incomplete registry entry."""
    from modelgen.studies.simulate import solvers
    for name, m in ffreg.METHODS.items():
        assert name in (refsim.REFERENCES if m.causal else solvers()), name
    assert set(refsim.REFERENCES) | set(solvers()) == set(ffreg.METHODS)


@pytest.mark.parametrize("method", [m for m in ffreg.METHODS if m in refsim.REFERENCES])
def test_c_row_matches_the_registered_reference(setup, method):
    r, tr, rt, th0 = setup
    values = ffreg.resolve(method, {})
    c = rt.simulate((tr.p[:K], tr.pd[:K], tr.pdd[:K]), ff=ffreg.METHODS[method].c_name("full"),
                    theta0=th0, params=values, loop=False)
    ref = refsim.make(method, r, values, th0, 1e-3)
    out = np.array([np.concatenate(ref.step(tr.p[k], tr.pd[k], tr.pdd[k])[:3])
                    for k in range(K)])
    got = np.hstack([c["tau_ff"], c["theta_d"], c["thetad_d"]])
    scale = np.abs(out).max(axis=0) + 1e-300
    assert (np.abs(got - out) / scale).max() < 1e-8


def test_c_defaults_are_the_registry_defaults(setup):
    """mg_ff_defaults() (runtime_c/mg_ff.c, for C callers) and the registry's defaults
    (the run-input table, for every front end) are one set of numbers: compared through
    the compiled library, so a default changed in one place fails here."""
    import math

    from modelgen.description.inputs import RUN_INPUTS
    from modelgen.native.cabi import FFArgs
    _, _, rt, _ = setup
    f = rt.lib.mg_ff_defaults
    f.restype, f.argtypes = FFArgs, []
    a = f()
    params = [p for p in ffreg.PARAMS.values() if p.c_arg]
    assert {p.c_field for p in params} | {"Ts"} == {n for n, _ in FFArgs._fields_} - {"theta_star"}
    for p in params:
        assert math.isclose(getattr(a, p.c_field), p.default, rel_tol=0, abs_tol=0), p.name
    assert a.Ts == RUN_INPUTS["Ts"].default and not a.theta_star
