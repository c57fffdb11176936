"""The roll-up of a steel cantilever into a full circle in Exudyn (C++ multibody code), a peer of
beamjax's static solver.

``build_and_solve(kind, ...)`` builds the cantilever, solves it with Exudyn's static solver and
returns the tip, the wall time of the solve and the Newton statistics.
``python benchmarks/exudyn_rollup.py`` runs both kinds at 16 elements.

Model (SI units: m, N, Pa): a straight beam of length L = 1 m along global X with ``n_elements``
two-node elements of equal length, the section of the double pendulum
(`exudyn_pendulum.section`: steel, 10 mm wide, 4 mm high in the plane of bending X-Z), clamped at
x = 0 (every coordinate of the first node fixed by a coordinate constraint), loaded at the free
end by a moment about global Y, ramped linearly with Exudyn's load factor over ``load_steps``
equal load steps (adaptive load steps off) to M = 2 pi EI_y / L, which bends the beam into a
full circle: the exact tip is back at the clamp, (0, 0, 0). Static solver: Newton with a new
Jacobian every iteration (``useModifiedNewton`` False), relative tolerance ``tolerance``
(the residual norm against the step's initial one), absolute tolerance ``absolute_tolerance``,
Eigen's sparse LU, one thread, no files.

Elements (as in `exudyn_pendulum`): ``kind="2d"`` ``ObjectBeamGeometricallyExact2D`` on
``NodeRigidBody2D`` nodes (its plane is X-Z, the moment about its z-axis); ``kind="3d"``
``ObjectBeamGeometricallyExact`` on ``NodeRigidBodyEP`` nodes (the clamp fixes the three
positions and the Euler parameters e1, e2, e3; the normalization constraint fixes e0). Both
elements have constant strains and curvature per element, which the roll-up's exact solution
has: their tips are exact up to round-off and the Newton tolerance.
"""

import time

import numpy as np

import exudyn as exu
import exudyn.itemInterface as ei
from exudyn_pendulum import LENGTH, quiet_settings, section


def _settings(load_steps, tolerance, absolute_tolerance, max_iterations):
    s = quiet_settings()
    st = s.staticSolver
    st.numberOfLoadSteps = load_steps
    st.loadStepGeometric = False
    st.adaptiveStep = False
    st.verboseMode = 0
    st.verboseModeFile = 0
    st.newton.useModifiedNewton = False
    st.newton.relativeTolerance = tolerance
    st.newton.absoluteTolerance = absolute_tolerance
    st.newton.maxIterations = max_iterations
    return s


def _clamp(mbs, ground, node, n_coordinates):
    for c in range(n_coordinates):
        mbs.AddObject(ei.CoordinateConstraint(markerNumbers=[
            mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0)),
            mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=node, coordinate=c))],
            visualization=ei.VCoordinateConstraint(show=False)))


def build_and_solve(kind="3d", n_elements=16, load_steps=40, tolerance=1e-8, absolute_tolerance=1e-10,
                    max_iterations=25):
    """Build the cantilever in Exudyn and solve the roll-up.

    Args:
        kind: "2d" (ObjectBeamGeometricallyExact2D) or "3d" (ObjectBeamGeometricallyExact).
        n_elements: elements of the beam.
        load_steps: equal load steps from 0 to the full moment.
        tolerance, absolute_tolerance: Exudyn's Newton ``relativeTolerance`` and
            ``absoluteTolerance``.
        max_iterations: Newton iterations per load step.

    Returns:
        dict with "tip" (3,): global X, Y, Z of the free end (m); "wall_s": wall time of
        exu.SolveStatic (s); "build_s"; "newton_iterations" (``it.newtonStepsCount``);
        "jacobians" (``it.newtonJacobiCount``); "load_steps"; "converged" (SolveStatic's flag).
    """
    if kind not in ("2d", "3d"):
        raise ValueError(f"kind {kind!r} is not valid; choose '2d' or '3d'")
    sec = section()
    moment = 2.0 * np.pi * sec["EIy"] / LENGTH
    le = LENGTH / n_elements
    t0 = time.perf_counter()
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    ground = mbs.AddNode(ei.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0],
                                            visualization=ei.VNodePointGround(show=False)))
    if kind == "2d":
        nodes = [mbs.AddNode(ei.NodeRigidBody2D(referenceCoordinates=[i * le, 0.0, 0.0],
                                                visualization=ei.VNodeRigidBody2D(show=False)))
                 for i in range(n_elements + 1)]
        for i in range(n_elements):
            mbs.AddObject(ei.ObjectBeamGeometricallyExact2D(
                nodeNumbers=[nodes[i], nodes[i + 1]], length=le, massPerLength=sec["rhoA"],
                crossSectionInertia=sec["rhoIy"], bendingStiffness=sec["EIy"], axialStiffness=sec["EA"],
                shearStiffness=sec["GA"], visualization=ei.VObjectBeamGeometricallyExact2D(show=False)))
        _clamp(mbs, ground, nodes[0], 3)
        # Exudyn's x-y plane is global X-Z: a positive moment about its z turns x toward y (global Z),
        # as a moment about global -Y does
        torque = [0.0, 0.0, moment]
    else:
        bs = exu.BeamSection()
        bs.stiffnessMatrix = np.diag([sec["EA"], sec["GA"], sec["GA"], sec["GJ"], sec["EIy"], sec["EIz"]])
        bs.inertia = np.diag([sec["rhoJ"], sec["rhoIy"], sec["rhoIz"]])
        bs.massPerLength = sec["rhoA"]
        nodes = [mbs.AddNode(ei.NodeRigidBodyEP(referenceCoordinates=[i * le, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                                                visualization=ei.VNodeRigidBodyEP(show=False)))
                 for i in range(n_elements + 1)]
        for i in range(n_elements):
            mbs.AddObject(ei.ObjectBeamGeometricallyExact(
                nodeNumbers=[nodes[i], nodes[i + 1]], length=le, sectionData=bs,
                visualization=ei.VObjectBeamGeometricallyExact(show=False)))
        mbs.AddObject(ei.CoordinateConstraint(markerNumbers=[  # e1 = e2 = e3 = 0 below
            mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0)),
            mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=nodes[0], coordinate=0))],
            visualization=ei.VCoordinateConstraint(show=False)))
        for c in (1, 2, 4, 5, 6):
            mbs.AddObject(ei.CoordinateConstraint(markerNumbers=[
                mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0)),
                mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=nodes[0], coordinate=c))],
                visualization=ei.VCoordinateConstraint(show=False)))
        torque = [0.0, -moment, 0.0]
    mbs.AddLoad(ei.LoadTorqueVector(markerNumber=mbs.AddMarker(ei.MarkerNodeRigid(nodeNumber=nodes[-1])),
                                    loadVector=torque))
    mbs.Assemble()
    settings = _settings(load_steps, tolerance, absolute_tolerance, max_iterations)
    build_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    converged = exu.SolveStatic(mbs, settings, storeSolver=True)
    wall_s = time.perf_counter() - t0
    it = mbs.sys["staticSolver"].it
    p = np.asarray(mbs.GetNodeOutput(nodes[-1], exu.OutputVariableType.Position))
    if kind == "2d":
        p = np.array([p[0], 0.0, p[1]])
    return {"tip": p, "wall_s": wall_s, "build_s": build_s, "newton_iterations": int(it.newtonStepsCount),
            "jacobians": int(it.newtonJacobiCount), "load_steps": load_steps, "converged": bool(converged)}


def main():
    for kind in ("2d", "3d"):
        r = build_and_solve(kind)
        print(f"{kind}: {r['wall_s'] * 1e3:8.2f} ms, {r['newton_iterations']} Newton iterations "
              f"({r['wall_s'] / r['newton_iterations'] * 1e6:.1f} us each), {r['jacobians']} jacobians, "
              f"tip {np.array2string(r['tip'], precision=3)} m (exact: 0), converged {r['converged']}")


if __name__ == "__main__":
    main()
