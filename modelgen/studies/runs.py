"""The record of one `simulate` run and the plant build before it, shared by
studies/simulate.py and the offline solvers it calls (studies/optimal.py), which import
this module and not each other."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from modelgen.description.spec import Robot


@dataclass
class Result:
    robot: Robot
    settings: object          # the run's studies.simulate.Settings
    traj: object
    theta0: np.ndarray
    out: dict
    ff_metrics: dict
    cl_metrics: dict
    wall_s: float
    params: dict = field(default_factory=dict)   # the resolved feedforward parameters
    extra: dict = field(default_factory=dict)


def plant_build_s(rt, plant) -> float:
    """Build (or find in the cache) the mismatched plant's library before the timed
    simulation; the seconds it took (0 without a plant)."""
    if plant is None:
        return 0.0
    t0 = time.perf_counter()
    rt.plant_model(plant)
    return time.perf_counter() - t0
