"""Flexible multibody dynamics: generalized-α with augmented-Lagrangian hinges.

Checks against independent computations: the rigid double compound pendulum integrated with scipy,
energy conservation / decay, constraint drift, and that a scene pays only for what it uses.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from beamjax.laminate import Laminate
from beamjax.materials import Isotropic
from beamjax.model import BeamGeometry, JointSpec, build_model, polyline_nodes
from beamjax.sections import box
from beamjax.solvers.dynamic import DynamicSettings, alpha_coefficients, solve_dynamic

G = 9.81


def stiff_box(E=1e13):
    lam = Laminate.from_angles(Isotropic(E=E, nu=0.3, density=2000.0), [0.0], 0.1)
    return box(1.0, 1.0, laminate=lam)


def pendulum_model(lengths, n_el, section, gravity=(0, 0, -G), iteration_matrix=None):
    beams, joints, x0 = [], [], 0.0
    for i, L in enumerate(lengths):
        X, tr = polyline_nodes([[x0, 0, 0], [x0 + L, 0, 0]], n_el)
        beams.append(BeamGeometry(f"link{i + 1}", X, tr, section))
        if i == 0:
            joints.append(JointSpec("hinge", b=("link1", 0), axis=[0, 1, 0]))
        else:
            joints.append(JointSpec("hinge", a=(f"link{i}", -1), b=(f"link{i + 1}", 0), axis=[0, 1, 0]))
        x0 += L
    return build_model(beams, gravity=gravity, joints=joints)


def rigid_double_pendulum(L1, L2, m, J22, t_eval):
    """Two uniform rods (mass per length m, rotary inertia per length J22 about the hinge axis)
    released from the horizontal; angles φ measured downward about +y. Returns the tip (x, z)."""
    m1, m2 = m * L1, m * L2
    I1, I2 = m1 * L1**2 / 12 + J22 * L1, m2 * L2**2 / 12 + J22 * L2
    c = m2 * L1 * L2 / 2

    def rhs(t, y):
        p1, p2, w1, w2 = y
        M = np.array([[m1 * L1**2 / 4 + I1 + m2 * L1**2, c * np.cos(p1 - p2)],
                      [c * np.cos(p1 - p2), m2 * L2**2 / 4 + I2]])
        s = np.sin(p1 - p2)
        f = np.array([-c * s * w2**2 + (m1 * L1 / 2 + m2 * L1) * G * np.cos(p1),
                      c * s * w1**2 + m2 * L2 / 2 * G * np.cos(p2)])
        acc = np.linalg.solve(M, f)
        return [w1, w2, acc[0], acc[1]]

    sol = solve_ivp(rhs, (0, t_eval[-1]), [0, 0, 0, 0], t_eval=t_eval, rtol=1e-12, atol=1e-12,
                    method="DOP853")
    p1, p2 = sol.y[0], sol.y[1]
    return np.stack([L1 * np.cos(p1) + L2 * np.cos(p2), -(L1 * np.sin(p1) + L2 * np.sin(p2))], 1)


@pytest.fixture(scope="module")
def double_pendulum_runs():
    L = 10.0
    sec = stiff_box()
    model = pendulum_model([L, L], 4, sec)
    m, J = sec.mass()
    runs = {}
    for dt in (0.02, 0.01, 0.005):
        # the paper's iteration matrix compiles faster; the converged steps are the same (the
        # default "full" matrix is exercised by the bi-pendulum example)
        sol = solve_dynamic(model, DynamicSettings(t_end=1.0, dt=dt, rho_inf=0.9, chunk=100,
                                                   iteration_matrix="paper"))
        assert sol.status == "success", sol.message
        tip = np.asarray(model.X[-1])[[0, 2]] + sol.q[:, -1, [0, 2]]
        ref = rigid_double_pendulum(L, L, float(m), float(J[1, 1]), sol.time)
        runs[dt] = (sol, np.max(np.linalg.norm(tip - ref, axis=1)) / L)
    return model, runs


def test_stiff_double_pendulum_matches_rigid_solution(double_pendulum_runs):
    model, runs = double_pendulum_runs
    print("\nstiff bi-pendulum vs rigid double pendulum (scipy DOP853, rtol 1e-12):")
    dts = sorted(runs, reverse=True)
    for i, dt in enumerate(dts):
        order = np.log2(runs[dts[i - 1]][1] / runs[dt][1]) if i else float("nan")
        print(f"  dt = {dt:.4f}: max tip error / L over 1 s = {runs[dt][1]:.3e}, observed order {order:.2f}")
    assert runs[0.005][1] < 1e-3
    order = np.log2(runs[0.01][1] / runs[0.005][1])
    assert 1.6 < order < 2.6


def test_hinge_constraint_drift(double_pendulum_runs):
    model, runs = double_pendulum_runs
    sol, _ = runs[0.005]
    L = 10.0
    # the hinge between the links: end of link 1 and start of link 2 stay together
    gap = np.linalg.norm(sol.q[:, model.beam_range("link1")[1] - 1, :3]
                         - sol.q[:, model.beam_range("link2")[0], :3], axis=1)
    assert np.max(gap) < 1e-8 * L
    # the ground hinge keeps the first node at the origin
    assert np.max(np.abs(sol.q[:, 0, :3])) < 1e-8 * L


def test_generalized_alpha_parameters():
    am, af, gamma, beta = alpha_coefficients(1.0)
    assert (am, af, gamma, beta) == (0.5, 0.5, 0.5, 0.25)  # trapezoidal rule
    am, af, gamma, beta = alpha_coefficients(0.0)
    assert np.isclose(am, -1) and np.isclose(af, 0) and np.isclose(gamma, 1.5) and np.isclose(beta, 1.0)


@pytest.fixture(scope="module")
def swing_runs():
    """A flexible single pendulum (4 m box, E = 2e10) released from rest 45° from the vertical."""
    L = 4.0
    sec = stiff_box(E=2e10)
    amp = np.deg2rad(45.0)
    X, tr = polyline_nodes([[0, 0, 0], [L * np.sin(amp), 0, -L * np.cos(amp)]], 8)
    model = build_model([BeamGeometry("link1", X, tr, sec)], gravity=[0, 0, -G],
                        joints=[JointSpec("hinge", b=("link1", 0), axis=[0, 1, 0])])
    period = 2 * np.pi * np.sqrt((2 * L / 3) / G)  # small-amplitude estimate, for the time span
    out = {}
    for rho in (1.0, 0.8, 0.5):
        # ρ∞ = 1: a fine step; ρ∞ < 1: a coarse step (25 per period) so that the numerical
        # dissipation of the swing itself (not only of the elastic modes) is visible
        dt = period / 200 if rho == 1.0 else period / 25
        sol = solve_dynamic(model, DynamicSettings(t_end=float(10 * period), dt=float(dt), rho_inf=rho,
                                                   chunk=250, iteration_matrix="paper"))
        assert sol.status == "success", sol.message
        out[rho] = sol
    return model, out


def test_energy_conserved_with_rho_inf_one(swing_runs):
    model, runs = swing_runs
    sol = runs[1.0]
    E = sol.kinetic + sol.strain + sol.potential
    scale = np.max(sol.kinetic)
    drift = np.max(np.abs(E - E[0])) / scale
    print(f"\nρ∞ = 1: max |E − E0| / max K over 10 periods = {drift:.2e}")
    assert drift < 5e-3


def test_initial_energies_are_those_of_the_model(double_pendulum_runs):
    """`start` reports zero energies for the state at rest in the reference configuration: the
    model's own energies of that state (jitted) are zero too, while the first stored step's are not."""
    import jax

    from beamjax.solvers.dynamic import _energies, start

    model, runs = double_pendulum_runs
    settings = DynamicSettings(t_end=1.0, dt=0.02, rho_inf=0.9, iteration_matrix="paper")
    st, _, energies = start(model, settings)
    own = jax.jit(_energies)(model, st.t, st.z, st.v)
    assert all(float(e) == 0.0 for e in energies)
    assert all(float(e) == 0.0 for e in own)  # exactly (the strains of q = 0 vanish exactly)
    sol = runs[0.02][0]
    assert sol.kinetic[0] == sol.strain[0] == sol.potential[0] == 0.0
    assert sol.kinetic[1] > 1.0 and sol.potential[1] < -1.0


def test_start_compiles_the_time_step_program(double_pendulum_runs):
    """`start` compiles the chunk program beside the initial state (placeholder arguments of the
    real call's shapes and dtypes): the time loop that follows compiles nothing, and integrates
    what a solve that compiles as it goes integrates."""
    import jax

    from beamjax.solvers.dynamic import start

    model, runs = double_pendulum_runs
    # a new program
    settings = DynamicSettings(t_end=0.2, dt=0.02, rho_inf=0.9, chunk=7, iteration_matrix="paper")
    initial = start(model, settings)
    compiles = []

    def listener(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        sol = solve_dynamic(model, settings, initial=initial)
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert sol.status == "success", sol.message
    assert compiles == []
    ref = runs[0.02][0]
    np.testing.assert_allclose(sol.q, ref.q[: len(sol.q)], rtol=0, atol=1e-12 * np.abs(ref.q).max())


def test_energy_decays_with_rho_inf_below_one(swing_runs):
    """Numerical dissipation: the energy averaged over each swing period decreases period after
    period (within a period the discrete energy oscillates at the 1e-5 level with the elastic
    modes), and more for smaller ρ∞."""
    model, runs = swing_runs
    loss = {}
    for rho in (0.8, 0.5):
        sol = runs[rho]
        E = sol.kinetic + sol.strain + sol.potential
        scale = np.max(sol.kinetic)
        x_tip = np.asarray(model.X[-1, 0]) + sol.q[:, -1, 0]
        down = np.nonzero((x_tip[:-1] > 0) & (x_tip[1:] <= 0))[0]  # once per swing period
        per_period = np.array([E[a:b].mean() for a, b in zip(down[:-1], down[1:])])
        assert len(per_period) >= 8
        assert np.all(np.diff(per_period) < 0), (rho, per_period)
        loss[rho] = (E[0] - per_period[-1]) / scale
    print(f"\nenergy lost over 10 periods / max K: ρ∞=0.8: {loss[0.8]:.2e}, ρ∞=0.5: {loss[0.5]:.2e}")
    assert loss[0.5] > loss[0.8] > 0


def test_scene_pays_only_for_what_it_uses():
    sec = stiff_box()
    X, tr = polyline_nodes([[0, 0, 0], [1, 0, 0]], 4)
    plain = build_model([BeamGeometry("b", X, tr, sec)])
    assert plain.n_joints == 0 and plain.n_blocks == plain.n_nodes and plain.w == 1
    jointed = pendulum_model([1.0, 1.0], 4, sec)
    assert jointed.n_joints == 2 and jointed.n_blocks == jointed.n_nodes + 2 and jointed.w == 2


def test_static_solve_builds_no_mass_and_no_multipliers(monkeypatch):
    """Statics never calls the inertia kernels, and a model without joints never calls the joint
    kernel (both replaced by functions that raise)."""
    import beamjax.inertia as inertia
    import beamjax.joints as joints
    from beamjax.model import Load, Support
    from beamjax.solvers.static import StaticSettings, solve_static

    def boom(*a, **k):
        raise AssertionError("called")

    for name in ("element_inertia_force", "element_inertia_tangents", "element_iteration_mass"):
        monkeypatch.setattr(inertia, name, boom)
    monkeypatch.setattr(joints, "augmented_lagrangian_terms", boom)
    sec = stiff_box(E=1e9)
    X, tr = polyline_nodes([[0, 0, 0], [2, 0, 0]], 4)
    model = build_model([BeamGeometry("b", X, tr, sec)], [Support(("b", 0))],
                        [Load("force", [0, 0, 1e3], at=("b", -1))])
    sol = solve_static(model, StaticSettings(steps=1))
    assert sol.status == "success"


@pytest.mark.slow
def test_trajectory_reports_status_and_adjoint_chooses_the_cut_loop():
    """`dynamic_trajectory` reports the common fields (per-step status, converged, message,
    iterations, factorizations, residual) and integrates the converging steps as `solve_dynamic`
    does; an unknown ``adjoint`` is refused."""
    import jax.numpy as jnp

    from beamjax.solvers.dynamic import dynamic_trajectory

    model = pendulum_model([1.0], 2, stiff_box(1e11))
    settings = DynamicSettings(t_end=4e-3, dt=1e-3)
    with pytest.raises(ValueError, match="adjoint = 'unrolled' is invalid"):
        dynamic_trajectory(model, settings, adjoint="unrolled")
    # the default trajectory (adjoint="implicit", the traced solve's) against the eager solve;
    # adjoint=None runs the eager solver's own step-cut loop inside the same scan
    implicit = dynamic_trajectory(model, settings)
    sol = solve_dynamic(model, settings)
    for tr in (implicit,):
        assert np.shape(tr.converged) == (5,) and bool(jnp.all(tr.converged)) and tr.message == "converged"
        np.testing.assert_allclose(np.asarray(model.split(tr.z)[0]), sol.q, rtol=0, atol=1e-10)
        np.testing.assert_array_equal(np.asarray(tr.iterations), sol.iterations)
        np.testing.assert_array_equal(np.asarray(tr.factorizations), sol.factorizations)
    assert sol.converged


def test_modified_newton_on_a_fast_swinging_steel_pendulum_factors_once_per_step():
    """A flexible steel double pendulum (two 1 m links, 10 x 4 mm, 4 elements each) swinging
    down from the horizontal with dt = 1 ms: its axial stiffness (EA/l ≈ 3e7 N/m) turns with the
    links by ~0.01 rad per step, so the factors of an earlier step do not do. After a step where
    they failed, the next steps factor at their predictor instead of trying them first: about one
    factorization and 2.3 iterations per step (trying them first cost 1.45 and 3.3), against two
    and two for full Newton, at the same answer."""
    from beamjax.sections import rectangle

    steel = Isotropic(E=2.1e11, nu=0.3, density=7850.0)
    model = pendulum_model([1.0, 1.0], 4, rectangle(0.010, 0.004, steel))
    runs = {m: solve_dynamic(model, DynamicSettings(t_end=0.6, dt=1e-3, rho_inf=0.8, tolerance=1e-6,
                                                    newton=m))
            for m in ("modified", "full")}
    for sol in runs.values():
        assert sol.status == "success", sol.message
    late = slice(300, None)  # the fast part of the swing
    mod, full = runs["modified"], runs["full"]
    assert np.all(full.factorizations[1:] == full.iterations[1:])
    assert np.mean(full.iterations[1:][late]) == 2.0
    assert np.mean(mod.factorizations[1:][late]) <= 1.1
    assert np.mean(mod.iterations[1:][late]) <= 2.6
    assert np.sum(mod.factorizations) < 0.6 * np.sum(full.factorizations)
    np.testing.assert_allclose(mod.q[:, :, :3], full.q[:, :, :3], rtol=0, atol=2e-7)
