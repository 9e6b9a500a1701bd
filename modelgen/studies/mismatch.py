"""Plant/model mismatch: the simulated plant built from a perturbed description.

The feedforward always runs on the nominal description; the PD loop's plant
(runtime_c/mg_loop.c) runs on the description `perturb` returns, compiled into a second
model library whose descriptor is handed to `mg_simulate_plant` (runtime_c/mg_sim.h).

What each perturbation means (docs/mismatch.md):

plant_payload [kg]
    The mass of the part carried at the end of the chain: the description's `[payload]`
    if it has one, else the rigid `tip` of the last body (single-link's tip mass). The
    part keeps its shape (length, centroid distance `com`); its inertia about its face
    scales with the mass (the same part, uniformly denser or lighter). A robot with
    neither has no payload to perturb and is refused.
plant_ei_scale
    Every flexible arm's EI times the factor. The plant's stiffness-proportional damping
    D_ee = d K_ee follows K (d is kept); modal damping zeta is recomputed from the new
    modes by the model itself.
plant_armature_scale
    Every joint's armature (reflected rotor inertia, included in M) times the factor. A
    robot with no armature on any joint is refused for a factor other than 1 (it would
    change nothing).
description
    A second description (a path, bundled name or Robot) to start from instead of the
    nominal one; the scales above then apply to it. It must have the nominal robot's
    joints and output type; its assumed modes, masses and lengths may differ.

`perturb(robot)` with no arguments returns `robot` itself: the unperturbed run is the
nominal run, bit for bit.
"""
from __future__ import annotations

from dataclasses import replace

from modelgen.description.inputs import RUN_INPUTS
from modelgen.description.spec import PLAUSIBLE, Robot, bundled, load

# ranges of the factors (a slip of units is refused, not simulated): the run-input table
PAYLOAD_RANGE = (RUN_INPUTS["plant_payload"].lo, RUN_INPUTS["plant_payload"].hi)   # kg
EI_SCALE_RANGE = (RUN_INPUTS["plant_ei_scale"].lo, RUN_INPUTS["plant_ei_scale"].hi)
ARMATURE_SCALE_RANGE = (RUN_INPUTS["plant_armature_scale"].lo,
                        RUN_INPUTS["plant_armature_scale"].hi)

# the Settings.plant keys and the CLI options that set them
OPTIONS = {"plant_payload": "--plant-payload", "plant_ei_scale": "--plant-ei-scale",
           "plant_armature_scale": "--plant-armature-scale", "description": "--plant"}


class MismatchError(ValueError):
    """A perturbation that is out of range or does not apply to the robot."""


def _number(key: str, v, lo: float, hi: float, unit: str = "") -> float:
    opt = OPTIONS[key]
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise MismatchError(f"{opt}: must be a number, got {v!r}") from None
    if not (lo <= x <= hi):           # also refuses NaN
        raise MismatchError(f"{opt} {v!r}: must lie in [{lo:g}, {hi:g}]{' ' + unit if unit else ''}")
    return x


def payload_part(robot: Robot) -> str | None:
    """Which part `plant_payload` sets: 'payload', 'tip' (the last body's) or None."""
    if robot.payload is not None:
        return "payload"
    if robot.bodies[-1].tip is not None:
        return "tip"
    return None


def _base(robot: Robot, description) -> Robot:
    if description is None:
        return robot
    if not isinstance(description, Robot):
        from modelgen.description import formats
        if formats.find(description).model != "planar":
            raise MismatchError(f"--plant {description}: a rigid URDF arm; the plant must be a "
                                "planar TOML description of the same robot (a bundled one: "
                                f"{', '.join(bundled())}, or a .toml file)")
    plant = description if isinstance(description, Robot) else load(description)
    if plant.n_joints != robot.n_joints:
        raise MismatchError(f"--plant {description}: the plant has {plant.n_joints} joints, "
                            f"the model {robot.name} {robot.n_joints}; the feedforward's "
                            "torques need the same joints")
    if plant.output != robot.output:
        raise MismatchError(f"--plant {description}: the plant's output is {plant.output!r}, "
                            f"the model's {robot.output!r}; the loop compares the same tip "
                            "coordinates")
    return plant


def perturb(robot: Robot, plant_payload: float | None = None, plant_ei_scale: float = 1.0,
            plant_armature_scale: float = 1.0, description=None) -> Robot:
    """The plant's description: `robot` (or `description`) with the payload's mass set,
    every arm's EI and every joint's armature scaled (module docstring). Raises
    MismatchError (a ValueError naming the option) for a value out of range or one that
    does not apply to the robot. No argument given: `robot` itself."""
    base = _base(robot, description)
    ei = _number("plant_ei_scale", plant_ei_scale, *EI_SCALE_RANGE)
    arm = _number("plant_armature_scale", plant_armature_scale, *ARMATURE_SCALE_RANGE)
    bodies = list(base.bodies)
    payload = base.payload
    if plant_payload is not None:
        m = _number("plant_payload", plant_payload, *PAYLOAD_RANGE, "kg")
        part = payload_part(base)
        if part is None:
            raise MismatchError(f"--plant-payload: {base.name} has no payload (no [payload] "
                                "and no tip on its last body)")
        old = base.payload if part == "payload" else bodies[-1].tip
        new = replace(old, mass=m, inertia=old.inertia * (m / old.mass))
        if part == "payload":
            payload = new
        else:
            bodies[-1] = replace(bodies[-1], tip=new)
    if ei != 1.0:
        if not any(b.arm is not None for b in bodies) or base.rigid:
            raise MismatchError(f"--plant-ei-scale {plant_ei_scale!r}: {base.name} has no flexible "
                                "arm (no EI to scale)")
        lo, hi, _ = PLAUSIBLE["EI"]
        for i, b in enumerate(bodies):
            if b.arm is not None:
                e = b.arm.EI * ei
                if not (lo <= e <= hi):
                    raise MismatchError(f"--plant-ei-scale {plant_ei_scale!r}: body[{i + 1}].arm.EI "
                                        f"would be {e:g} N m^2, outside [{lo:g}, {hi:g}]")
                bodies[i] = replace(b, arm=replace(b.arm, EI=e))
    if arm != 1.0:
        if not any(b.armature for b in bodies):
            raise MismatchError(f"--plant-armature-scale {plant_armature_scale!r}: {base.name} has "
                                "no armature on any joint (nothing to scale)")
        bodies = [replace(b, armature=b.armature * arm) for b in bodies]
    if base is robot and tuple(bodies) == robot.bodies and payload == robot.payload:
        return robot
    return replace(base, bodies=tuple(bodies), payload=payload)


def describe(plant: dict | None) -> str:
    """One line for the report: the perturbations given."""
    if not plant:
        return "the nominal description"
    parts = []
    for k, v in plant.items():
        if k == "description":
            parts.append(f"description {getattr(v, 'source', v)}")
        elif k == "plant_payload" and v is not None:
            parts.append(f"payload {float(v):g} kg")
        elif k in ("plant_ei_scale", "plant_armature_scale") and float(v) != 1.0:
            parts.append(f"{k[len('plant_'):].replace('_', ' ').replace('ei', 'EI')} "
                         f"x {float(v):g}")
    return ", ".join(parts) or "the nominal description"
