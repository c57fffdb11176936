"""The flexible steel double pendulum in Exudyn (C++ multibody code), a peer of beamjax's solvers.

``build_and_run(kind, ...)`` builds the model, integrates it with Exudyn's generalized-alpha and
returns the tip trajectory, the wall time of the integration and the Newton statistics.
``python benchmarks/exudyn_pendulum.py`` runs both kinds at 16 elements per beam.

Model (SI units throughout: m, kg, s, N, Pa):

* Two straight beams of length 1 m: beam 1 from (0, 0, 0) to (1, 0, 0), beam 2 from (1, 0, 0) to
  (2, 0, 0), horizontal, undeformed and at rest at t = 0, each with ``n_elements`` two-node
  elements of equal length.
* Solid rectangle, height h = 4 mm in the plane of motion (global Z), width b = 10 mm out of plane
  (global Y). Steel: E = 2.1e11 Pa (the parameter ``E``), nu = 0.3, G = E / (2 (1 + nu)),
  rho = 7850 kg/m^3. Section constants (`section`): A = b h; axial EA; shear G A in both
  transverse directions (shear correction factor 1); in-plane bending E I_y, I_y = b h^3 / 12
  (about Y); out-of-plane bending E I_z, I_z = h b^3 / 12 (about Z); torsion G J with the polar
  approximation J = I_y + I_z; mass per length rho A; rotary inertia per length rho I_y in the
  plane, rho diag(J, I_y, I_z) (axial, Y, Z) in 3-D.
* Gravity g = 9.81 m/s^2 along -Z, applied with ``LoadMassProportional`` on every element.
* A pin between ground and the first node of beam 1 at (0, 0, 0) and a hinge between the last node
  of beam 1 and the first node of beam 2 (two distinct coincident nodes at (1, 0, 0)), both about
  global Y: the pendulum swings in the X-Z plane.
* Exudyn's generalized-alpha (index-3 constraints, iteration on accelerations) with spectral
  radius ``rho_inf``, constant step ``dt`` (step-size adaptation off), Newton relative tolerance
  ``tolerance`` and absolute tolerance ``absolute_tolerance``; one thread; no solution, sensor or
  solver-information files; no visualization; verbose off.

Elements (both: Simo-Reissner kinematics with shear, consistent mass, rotary inertia included):

* ``kind="2d"``: ``ObjectBeamGeometricallyExact2D`` on ``NodeRigidBody2D`` nodes (x, y, angle):
  linear interpolation of positions and angle, axial, shear and bending strains at the element
  mid-point (one-point integration); mass matrix integrated with 3 Gauss points, i.e. consistent
  ``rho A l / 6 [[2, 1], [1, 2]]`` for positions and ``rho I_y l / 6 [[2, 1], [1, 2]]`` for the
  angle. Exudyn's plane is the global X-Z plane: global X -> Exudyn x, global Z -> Exudyn y
  (gravity along -y); results come back in global (X, Y, Z) with Y = 0. Joints:
  ``ObjectJointRevolute2D`` between ``MarkerBodyPosition`` (ground) / ``MarkerNodePosition``.
* ``kind="3d"``: ``ObjectBeamGeometricallyExact`` on ``NodeRigidBodyEP`` nodes (position and Euler
  parameters, one normalization constraint per node): interpolation on SE(3), constant strains per
  element; in Exudyn 1.13.6 its mass matrix is consistent too (translations, and the rotary inertia
  through the nodes' G matrices). Joints: ``ObjectJointRevoluteZ`` between ``MarkerBodyRigid``
  (ground) / ``MarkerNodeRigid`` whose frames (``localHT``) turn the joint z-axis onto global Y.
  ``NodeRigidBodyRotVecLG`` (rotation vector, Lie group) is not used: with this element Exudyn
  1.13.6's generalized-alpha Newton stalls in the first step (also with a numerical Jacobian).

The two elements differ only in the strain measure (SE(3) interpolation against linear
interpolation with the mid-point angle); the difference is O(l^2): the tips agree to about 7e-6 m
with 16 elements per beam and 1.7e-6 m with 32, against a discretization error of about 3e-4 m at
16 elements (the 16 to 32 change of the tip).

The tip (the last node of beam 2) is recorded by a ``SensorNode`` (``OutputVariableType.Position``)
stored in memory at t = 0, every ``record_every`` steps and at the last step; this costs one node
evaluation per stored step, within the run-to-run noise of the timing.
"""

import time

import numpy as np

import exudyn as exu
import exudyn.itemInterface as ei

LENGTH = 1.0
HEIGHT = 4e-3
WIDTH = 10e-3
NU = 0.3
DENSITY = 7850.0
GRAVITY = 9.81


def section(E=2.1e11, nu=NU, b=WIDTH, h=HEIGHT, rho=DENSITY, shear_factor=1.0):
    """Constants of the solid b x h rectangle (m, Pa, kg/m^3): A (m^2), I_y = b h^3/12 (in plane),
    I_z = h b^3/12, J = I_y + I_z (m^4), EA, GA (N), EI_y, EI_z, GJ (N m^2), rho A (kg/m),
    rho I_y, rho I_z, rho J (kg m)."""
    G = E / (2.0 * (1.0 + nu))
    A = b * h
    Iy = b * h**3 / 12.0
    Iz = h * b**3 / 12.0
    J = Iy + Iz
    return {"A": A, "Iy": Iy, "Iz": Iz, "J": J, "EA": E * A, "GA": shear_factor * G * A,
            "EIy": E * Iy, "EIz": E * Iz, "GJ": G * J, "rhoA": rho * A, "rhoIy": rho * Iy,
            "rhoIz": rho * Iz, "rhoJ": rho * J}


def quiet_settings(sparse=True):
    """Exudyn settings with no solution, restart or solver-information files, no statistics or
    timing output, one thread, and Eigen's sparse LU (``sparse``) or Exudyn's dense LU."""
    s = exu.SimulationSettings()
    s.solution.file.write = False
    s.solution.restart.write = False
    s.solution.solverInformationFileName = ""
    s.parallel.numberOfThreads = 1
    s.show.statistics = False
    s.show.computationTime = False
    s.linearSolver.solverType = exu.LinearSolverType.EigenSparse if sparse else exu.LinearSolverType.EXUdense
    return s


def _settings(n_steps, t_end, dt, rho_inf, tolerance, absolute_tolerance, record_every,
              modified_newton, sparse):
    s = quiet_settings(sparse)
    ti = s.timeIntegration
    ti.solverType = exu.DynamicSolverType.GeneralizedAlpha
    ti.numberOfSteps = n_steps
    ti.startTime = 0.0
    ti.endTime = t_end
    ti.adaptiveStep = False
    ti.automaticStepSize = False
    ti.verboseMode = 0
    ti.verboseModeFile = 0
    ti.generalizedAlpha.spectralRadius = rho_inf
    ti.generalizedAlpha.computeInitialAccelerations = True
    ti.newton.relativeTolerance = tolerance
    ti.newton.absoluteTolerance = absolute_tolerance
    ti.newton.useModifiedNewton = modified_newton
    s.solution.file.writeInitialValues = True  # also makes the sensors store t = 0
    s.solution.sensors.writePeriod = record_every * dt
    return s


def _build_2d(mbs, n, sec):
    """Two chains of NodeRigidBody2D + ObjectBeamGeometricallyExact2D in Exudyn's x-y plane
    (global X-Z); returns the tip node."""
    le = LENGTH / n
    ground = mbs.AddObject(ei.ObjectGround(referencePosition=[0.0, 0.0, 0.0]))
    first, last = [], []
    for k in range(2):
        nodes = [mbs.AddNode(ei.NodeRigidBody2D(referenceCoordinates=[k * LENGTH + i * le, 0.0, 0.0],
                                                visualization=ei.VNodeRigidBody2D(show=False)))
                 for i in range(n + 1)]
        for i in range(n):
            beam = mbs.AddObject(ei.ObjectBeamGeometricallyExact2D(
                nodeNumbers=[nodes[i], nodes[i + 1]], length=le, massPerLength=sec["rhoA"],
                crossSectionInertia=sec["rhoIy"], bendingStiffness=sec["EIy"], axialStiffness=sec["EA"],
                shearStiffness=sec["GA"], visualization=ei.VObjectBeamGeometricallyExact2D(show=False)))
            mbs.AddLoad(ei.LoadMassProportional(markerNumber=mbs.AddMarker(ei.MarkerBodyMass(bodyNumber=beam)),
                                                loadVector=[0.0, -GRAVITY, 0.0]))
        first.append(nodes[0])
        last.append(nodes[-1])
    pin = [mbs.AddMarker(ei.MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0])),
           mbs.AddMarker(ei.MarkerNodePosition(nodeNumber=first[0]))]
    hinge = [mbs.AddMarker(ei.MarkerNodePosition(nodeNumber=last[0])),
             mbs.AddMarker(ei.MarkerNodePosition(nodeNumber=first[1]))]
    for markers in (pin, hinge):
        mbs.AddObject(ei.ObjectJointRevolute2D(markerNumbers=markers,
                                               visualization=ei.VObjectJointRevolute2D(show=False)))
    return last[1]


def _build_3d(mbs, n, sec):
    """Two chains of NodeRigidBodyEP + ObjectBeamGeometricallyExact along global X (local axes =
    global axes in the reference configuration); returns the tip node."""
    le = LENGTH / n
    bs = exu.BeamSection()
    bs.stiffnessMatrix = np.diag([sec["EA"], sec["GA"], sec["GA"], sec["GJ"], sec["EIy"], sec["EIz"]])
    bs.inertia = np.diag([sec["rhoJ"], sec["rhoIy"], sec["rhoIz"]])
    bs.massPerLength = sec["rhoA"]
    ground = mbs.AddObject(ei.ObjectGround(referencePosition=[0.0, 0.0, 0.0]))
    first, last = [], []
    for k in range(2):
        nodes = [mbs.AddNode(ei.NodeRigidBodyEP(
            referenceCoordinates=[k * LENGTH + i * le, 0.0, 0.0] + [1.0, 0.0, 0.0, 0.0],
            visualization=ei.VNodeRigidBodyEP(show=False))) for i in range(n + 1)]
        for i in range(n):
            beam = mbs.AddObject(ei.ObjectBeamGeometricallyExact(
                nodeNumbers=[nodes[i], nodes[i + 1]], length=le, sectionData=bs,
                visualization=ei.VObjectBeamGeometricallyExact(show=False)))
            mbs.AddLoad(ei.LoadMassProportional(markerNumber=mbs.AddMarker(ei.MarkerBodyMass(bodyNumber=beam)),
                                                loadVector=[0.0, 0.0, -GRAVITY]))
        first.append(nodes[0])
        last.append(nodes[-1])
    joint_frame = exu.HT(rotation=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
                         translation=[0.0, 0.0, 0.0])  # its z-axis is global Y
    pin = [mbs.AddMarker(ei.MarkerBodyRigid(bodyNumber=ground, localHT=joint_frame)),
           mbs.AddMarker(ei.MarkerNodeRigid(nodeNumber=first[0], localHT=joint_frame))]
    hinge = [mbs.AddMarker(ei.MarkerNodeRigid(nodeNumber=last[0], localHT=joint_frame)),
             mbs.AddMarker(ei.MarkerNodeRigid(nodeNumber=first[1], localHT=joint_frame))]
    for markers in (pin, hinge):
        mbs.AddObject(ei.ObjectJointRevoluteZ(markerNumbers=markers,
                                              visualization=ei.VObjectJointRevoluteZ(show=False)))
    return last[1]


def build_and_run(kind="2d", n_elements=16, t_end=1.0, dt=1e-3, rho_inf=0.8, E=2.1e11, tolerance=1e-6,
                  record_every=1, absolute_tolerance=1e-10, modified_newton=True, sparse=True):
    """Build the double pendulum in Exudyn and integrate it with generalized-alpha.

    Args:
        kind: "2d" (ObjectBeamGeometricallyExact2D) or "3d" (ObjectBeamGeometricallyExact).
        n_elements: elements per beam.
        t_end: end time (s), a multiple of ``dt``.
        dt: time step (s).
        rho_inf: spectral radius at infinity of generalized-alpha.
        E: Young's modulus (Pa); G = E / (2 (1 + nu)) follows it, density stays 7850 kg/m^3.
        tolerance: Newton relative tolerance (Exudyn ``newton.relativeTolerance``: the L2 norm of
            the residual must fall to this fraction of the step's initial residual). Exudyn's
            residual has a round-off floor of about 1e-7 here, so tolerances much below 1e-7 fail.
        record_every: store the tip at t = 0, every this many steps and at the last step.
        absolute_tolerance: Newton absolute tolerance on the residual norm (Exudyn
            ``newton.absoluteTolerance``); the default is below the round-off floor, so the
            relative tolerance decides.
        modified_newton: Exudyn's modified Newton (its default: the factored iteration matrix is
            kept across iterations and steps and refreshed when the contraction is poor), else a
            new iteration matrix in every iteration.
        sparse: Eigen sparse LU (True) or Exudyn's dense LU (False).

    Returns:
        dict with "tip" (T, 3): global X, Y, Z of the free end of beam 2 (m); "time" (T,) (s);
        "wall_s": wall time of exu.SolveDynamic (s); "build_s": building and assembling the model
        (s); "steps"; "newton_iterations": total Newton iterations of the run (Exudyn
        ``it.newtonStepsCount``: one residual and one solve with the current factorization each);
        "jacobians": iteration-matrix evaluations and factorizations (``it.newtonJacobiCount``);
        "n_coordinates" (ODE2 coordinates) and "n_constraints" (algebraic equations).
    """
    if kind not in ("2d", "3d"):
        raise ValueError(f"kind {kind!r} is not valid; choose '2d' or '3d'")
    n_steps = int(round(t_end / dt))
    if n_steps < 1 or abs(n_steps * dt - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError("t_end must be a positive multiple of dt")
    if record_every < 1:
        raise ValueError("record_every must be >= 1")
    t0 = time.perf_counter()
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    tip = (_build_2d if kind == "2d" else _build_3d)(mbs, n_elements, section(E=E))
    sensor = mbs.AddSensor(ei.SensorNode(nodeNumber=tip, outputVariableType=exu.OutputVariableType.Position,
                                         storeInternal=True, writeToFile=False,
                                         visualization=ei.VSensorNode(show=False)))
    mbs.Assemble()
    settings = _settings(n_steps, t_end, dt, rho_inf, tolerance, absolute_tolerance, record_every,
                         modified_newton, sparse)
    build_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    exu.SolveDynamic(mbs, settings, storeSolver=True)
    wall_s = time.perf_counter() - t0
    it = mbs.sys["dynamicSolver"].it

    data = np.asarray(mbs.GetSensorStoredData(sensor))
    t, p = data[:, 0], data[:, 1:4]
    if kind == "2d":
        p = np.stack([p[:, 0], np.zeros_like(p[:, 0]), p[:, 1]], axis=1)
    return {"tip": p, "time": t, "wall_s": wall_s, "build_s": build_s, "steps": n_steps,
            "newton_iterations": int(it.newtonStepsCount), "jacobians": int(it.newtonJacobiCount),
            "n_coordinates": int(mbs.systemData.ODE2Size()), "n_constraints": int(mbs.systemData.AEsize())}


def tip_at(result, t):
    """Tip (3,) of a `build_and_run` result at the stored time nearest to t (s)."""
    return result["tip"][int(np.argmin(np.abs(result["time"] - t)))]


def main():
    results = {}
    for kind in ("2d", "3d"):
        r = build_and_run(kind, n_elements=16)
        results[kind] = r
        print(f"{kind}: {r['wall_s'] / r['steps'] * 1e6:8.1f} us/step wall, "
              f"{r['newton_iterations'] / r['steps']:.3f} Newton iterations/step, "
              f"{r['jacobians'] / r['steps']:.3f} jacobians/step, {r['n_coordinates']} coordinates + "
              f"{r['n_constraints']} constraints, build {r['build_s'] * 1e3:.1f} ms")
        for t in (0.5, 1.0):
            x, y, z = tip_at(r, t)
            print(f"    tip at t = {t:.1f} s: X = {x:+.9f}  Y = {y:+.3e}  Z = {z:+.9f} m")
    d = np.max(np.linalg.norm(results["2d"]["tip"] - results["3d"]["tip"], axis=1))
    print(f"max |tip 2d - tip 3d| over the run: {d:.3e} m")


if __name__ == "__main__":
    main()
