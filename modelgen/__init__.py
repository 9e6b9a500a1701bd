"""modelgen: symbolic models of robot arms with flexible links, their C, and the studies
run on that C.

The public Python API (docs/python.md) is `modelgen.api`, re-exported here:
`import modelgen as mg; model = mg.build(mg.load("thesis-3dof"))`. It is imported on
first use of one of its names, so that `import modelgen.description` (and every module
below the API's layer) does not import the studies.
"""
from typing import TYPE_CHECKING

__version__ = "0.1.0"

# the names of modelgen.api that `modelgen` itself offers
API = ("load", "build", "Model", "simulate", "modes", "stability", "identify",
       "IdentificationResult", "SimulationResult", "ControlResult", "ModesResult", "StabilityResult",
       "StabilityMapResult", "InputError", "SpecError", "BuildError", "FitFailed", "OutputError")

if TYPE_CHECKING:            # for type checkers: the same names, statically
    from modelgen.api import (BuildError, ControlResult, FitFailed, IdentificationResult,
                              InputError, OutputError,
                              Model, ModesResult,
                              SimulationResult, SpecError, StabilityMapResult,
                              StabilityResult, build, identify, load, modes, simulate,
                              stability)


def __getattr__(name: str):
    if name in API:
        from modelgen import api
        return getattr(api, name)
    raise AttributeError(f"module 'modelgen' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(API))
