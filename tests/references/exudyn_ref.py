"""The external nonlinear flexible-multibody reference: one flexible link in Exudyn.

Exudyn (a test extra) integrates the arm as geometrically exact planar (Simo-Reissner)
beam elements: nodes with position and cross-section angle, exact large rotations, axial
and shear strain (the shear stiffness is set 100x the axial one, so the arm behaves as an
Euler-Bernoulli beam). Nothing here linearises the deflection or adds a stiffening term
by hand. The hub and the tip are rigid bodies on the arm's first and last node; the joint
is a revolute joint at the origin (hub face), driven by a torque, or by a prescribed angle
through a constraint on the first node's angle. Gravity acts on every element and body.
The time integrator is Exudyn's generalized-alpha (spectral radius 0.9).

Its Newton iteration stalls near a relative residual of 1e-8 in the default residual mode;
`newton.residualMode = 1` converges.
"""
from __future__ import annotations

import math

import numpy as np


def simulate_link(link, gravity=(0.0, 0.0), theta0: float = 0.0, t_end: float = 1.0,
                  dt: float = 1e-3, n_el: int = 32, tau=None, prescribed=None, EA=None,
                  every: int = 1):
    """One link (a references.fe.Link) turning about the origin from rest, undeformed at
    theta0. tau(t) -> joint torque, or prescribed(t) -> joint angle. Returns rows
    (t, theta, transverse deflection of the arm end in the body frame, its axial
    displacement) every `every` steps."""
    import exudyn as exu
    from exudyn.itemInterface import (CoordinateConstraint, LoadMassProportional,
                                      LoadTorqueVector, MarkerBodyMass, MarkerBodyPosition,
                                      MarkerBodyRigid, MarkerNodeCoordinate, NodePointGround,
                                      NodeRigidBody2D, ObjectBeamGeometricallyExact2D,
                                      ObjectGround, ObjectJointRevolute2D, ObjectRigidBody2D)
    arm, hub, tip = link.arm, link.hub, link.tip
    L, a = arm.length, hub.length
    rhoA = arm.mass / L
    ea = arm.ea() if EA is None else EA
    h = L / n_el
    # rotary inertia of the sections, rho I = rho A EI/EA (negligible; it keeps the
    # mass matrix regular for the angle coordinates)
    ea_ratio = arm.EI / ea
    c, s = math.cos(theta0), math.sin(theta0)
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    nodes = [mbs.AddNode(NodeRigidBody2D(referenceCoordinates=[(a + i * h) * c, (a + i * h) * s,
                                                                 theta0]))
             for i in range(n_el + 1)]
    g3 = [float(gravity[0]), float(gravity[1]), 0.0]
    bodies = []
    for i in range(n_el):
        bodies.append(mbs.AddObject(ObjectBeamGeometricallyExact2D(
            nodeNumbers=[nodes[i], nodes[i + 1]], length=h, massPerLength=rhoA,
            crossSectionInertia=rhoA * ea_ratio, bendingStiffness=arm.EI, axialStiffness=ea,
            shearStiffness=100 * ea)))
    hub_body = mbs.AddObject(ObjectRigidBody2D(
        nodeNumber=nodes[0], mass=hub.mass, centerOfMass=[hub.com - a, 0.0],
        inertia=hub.inertia - hub.mass * hub.com**2 + hub.mass * (hub.com - a)**2
        + link.armature))
    bodies.append(hub_body)
    if tip is not None and (tip.mass or tip.inertia):
        bodies.append(mbs.AddObject(ObjectRigidBody2D(nodeNumber=nodes[-1], mass=tip.mass,
                                                      centerOfMass=[tip.com, 0.0],
                                                      inertia=tip.inertia)))
    if any(g3):
        for b in bodies:
            mbs.AddLoad(LoadMassProportional(markerNumber=mbs.AddMarker(MarkerBodyMass(bodyNumber=b)),
                                             loadVector=g3))
    ground = mbs.AddObject(ObjectGround())
    m0 = mbs.AddMarker(MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
    m1 = mbs.AddMarker(MarkerBodyPosition(bodyNumber=hub_body, localPosition=[-a, 0.0, 0.0]))
    mbs.AddObject(ObjectJointRevolute2D(markerNumbers=[m0, m1]))
    if prescribed is not None:
        gn = mbs.AddNode(NodePointGround())
        mg = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=gn, coordinate=0))
        ma = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=nodes[0], coordinate=2))
        mbs.AddObject(CoordinateConstraint(
            markerNumbers=[mg, ma], offsetUserFunction=lambda mbs, t, i, off: prescribed(t) - theta0))
    elif tau is not None:
        mr = mbs.AddMarker(MarkerBodyRigid(bodyNumber=hub_body))
        mbs.AddLoad(LoadTorqueVector(markerNumber=mr, loadVectorUserFunction=lambda mbs, t, v:
                                     [0.0, 0.0, float(tau(t))]))
    mbs.Assemble()
    out = []
    P = exu.OutputVariableType

    def record(t):
        x0 = mbs.GetNodeOutput(nodes[0], P.Coordinates)
        th = theta0 + x0[2]
        p0 = np.asarray(mbs.GetNodeOutput(nodes[0], P.Position))[:2]
        p1 = np.asarray(mbs.GetNodeOutput(nodes[-1], P.Position))[:2]
        d = p1 - p0
        out.append((t, th, -math.sin(th) * d[0] + math.cos(th) * d[1],
                    math.cos(th) * d[0] + math.sin(th) * d[1] - L))

    count = [0]

    def post(mbs, t):     # after each step: the state at t
        t = mbs.systemData.GetTime()
        if t <= out[-1][0]:           # the hook also runs once at the initial time
            return True
        count[0] += 1
        if count[0] % every == 0:
            record(t)
        return True

    record(0.0)
    sim = exu.SimulationSettings()
    ti = sim.timeIntegration
    ti.numberOfSteps = int(round(t_end / dt))
    ti.endTime = t_end
    ti.generalizedAlpha.spectralRadius = 0.9
    ti.newton.residualMode = 1
    ti.verboseMode = 0
    ti.adaptiveStep = False
    sim.solution.file.write = False
    sim.displayComputationTime = False
    sim.displayStatistics = False
    # recorded after each step (a pre-step hook sees the previous step's state with the
    # new time)
    mbs.SetPostStepUserFunction(post)
    mbs.SolveDynamic(sim)
    return np.array(out)
