"""Rotating beams driven by a hinge: centrifugal stiffening, the spin-up manoeuvre, and
what the paper's simplified iteration matrix costs.

Every scene is the beam of Simo & Vu-Quoc (1986), "On the dynamics of flexible beams under large
overall motions — the plane case", J. Appl. Mech. 53: 849–863: L = 10, EA = 2.8e7, GA = 1e7,
EI = 1.4e4, ρA = 1.2, ρI = 6e-4 (GJ = 1.4e4 is ours; the plane problem does not need it), along +X
from the origin, 8 elements, with a driven hinge about Z at its root, a tip force along Z (the
flap pulse of the stiffening test, zero elsewhere) and a tip rigid body (zero except in the
iteration-matrix test). All scenes therefore share one model structure, one time span and one
history layout: they compile once per iteration matrix, and dt, ρ∞ and every value are leaves.

References are independent computations (numpy/scipy), not beamjax:
* `ritz_matrices`: Rayleigh–Ritz (Galerkin) with 8 exact clamped-free Euler–Bernoulli modes of the
  rotating beam (zero hub radius): M q̈ + [K0 + Ω² (G ∓ M)] q = −α f, with the centrifugal
  stiffness G_ij = ∫ ½ ρA (L² − x²) φ_i' φ_j' dx, −M (centrifugal softening) for in-plane
  (lead-lag) motion only, and the forcing −ρA α x of the angular acceleration α. Shear
  (EI / GA L² = 1.4e-5) and rotary inertia are negligible for this beam.
* the Southwell coefficient of the first flap mode, K = ∫½(L² − x²)φ'² dx / ∫φ² dx = 1.1933 (exact
  mode, Ω → 0), which is the value tabulated by Wright, Smith, Thresher & Wang (1982), "Vibration
  modes of centrifugally stiffened beams", J. Appl. Mech. 49: 197–202 (K1 = 1.193).

The published spin-up curve: the tip deflection of Simo & Vu-Quoc (1988, CMAME 66: 125–161,
Example 5.1, the 1986 plane problem in their space formulation), digitized from the paper's figure
by the dynLattice project (tests/data/simo_vu_quoc_spin_up_u2.csv, source in its header);
`test_spin_up_matches_simo_vu_quoc` compares with it, `test_spin_up_matches_linear_rotating_beam`
with the modal superposition above, and the time-step convergence is checked too.
"""


import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import shared

from beamjax.inertia import PointMass
from beamjax.model import BeamGeometry, JointSpec, Load, build_model, polyline_nodes
from beamjax.sections import matrix
from beamjax.solvers.dynamic import DynamicSettings, solve_dynamic

pytestmark = pytest.mark.slow  # compiles reverse-mode or long transient programs

DATA = shared.DATA
L, EI, RHO_A = 10.0, 1.4e4, 1.2
SECTION = matrix(classical={"EA": 2.8e7, "GA2": 1e7, "GA3": 1e7, "GJ": 1.4e4, "EI2": EI, "EI3": EI},
                 mass=RHO_A, inertia=np.diag([1.2e-3, 6e-4, 6e-4]))
N_ELEMENTS = 8
T_END = 20.0
HISTORY_DT = 0.01  # the angle history is sampled here; every dt used is a multiple of it
OMEGA_FLAP = 1.8751040687**2 * np.sqrt(EI / (RHO_A * L**4))  # 3.798 rad/s, non-rotating


def spin_angle(t, omega, t_spin):
    """Simo & Vu-Quoc's smooth spin-up to ``omega`` in ``t_spin``, then constant speed (rad)."""
    t = np.asarray(t, float)
    ramp = omega / t_spin * (t**2 / 2 + (t_spin / (2 * np.pi)) ** 2 * (np.cos(2 * np.pi * t / t_spin) - 1))
    return np.where(t < t_spin, ramp, omega * t - omega * t_spin / 2)


def spin_model(omega, t_spin, flap_force=0.0, pulse=(0.0, 1.0), tip_inertia=None):
    """The shared scene (module docstring). ``pulse = (start, duration)`` of the triangular tip
    force history; ``tip_inertia`` (3, 3) of the tip body in the global reference basis."""
    t = np.append(np.arange(0.0, 15.0 + HISTORY_DT / 2, HISTORY_DT), T_END + 1.0)
    angle = np.stack([t, spin_angle(t, omega, t_spin)], axis=1)
    t0, tau = pulse
    force_history = [[0.0, 0.0], [t0, 0.0], [t0 + tau / 2, 1.0], [t0 + tau, 0.0], [T_END + 1.0, 0.0]]
    X, triads = polyline_nodes([[0, 0, 0], [L, 0, 0]], N_ELEMENTS)
    return build_model(
        [BeamGeometry("beam", X, triads, SECTION)],
        loads=[Load("force", [0.0, 0.0, flap_force], at=("beam", -1), history=force_history)],
        joints=[JointSpec("hinge", b=("beam", 0), axis=[0, 0, 1], angle_history=angle)],
        point_masses=[PointMass(("beam", -1), 0.0, np.zeros((3, 3)) if tip_inertia is None else tip_inertia)],
    )


def run(model, dt, rho_inf=0.9, iteration_matrix="full", newton="modified"):
    settings = DynamicSettings(t_end=T_END, dt=jnp.asarray(dt), rho_inf=jnp.asarray(rho_inf), chunk=250,
                               iteration_matrix=iteration_matrix, newton=newton)
    return solve_dynamic(model, settings)


def tip_in_rotating_frame(model, sol, omega, t_spin):
    """(v, w): tip displacement transverse to the rotating undeformed axis (in-plane) and along Z."""
    x = np.asarray(model.X[-1])[None, :] + sol.q[:, -1, :3]
    phi = spin_angle(sol.time, omega, t_spin)
    return -x[:, 0] * np.sin(phi) + x[:, 1] * np.cos(phi), x[:, 2]


# ----------------------------------------------------------------------------------------------
# independent references (numpy / scipy)
# ----------------------------------------------------------------------------------------------


def cantilever_modes(n, x):
    """Exact clamped-free Euler–Bernoulli modes on [0, L]: φ, φ' (n, len(x)) with ∫φ² = L, and β
    (n,). Written with e^{±βx} so that the higher modes do not cancel catastrophically."""
    bl = np.array([brentq(lambda b: 1 + np.cos(b) * np.cosh(b), (k + 0.5) * np.pi - 1, (k + 0.5) * np.pi + 1,
                          xtol=1e-15) for k in range(n)])[:, None]
    b = bl / L
    s = (np.sinh(bl) - np.sin(bl)) / (np.cosh(bl) + np.cos(bl))
    one_minus_s = (np.exp(-bl) + np.cos(bl) + np.sin(bl)) / (np.cosh(bl) + np.cos(bl))
    y = b * np.asarray(x)[None, :]
    ch = 0.5 * np.exp(-y) * (1 + s) + 0.5 * np.exp(y) * one_minus_s  # cosh y − s sinh y
    sh = -0.5 * np.exp(-y) * (1 + s) + 0.5 * np.exp(y) * one_minus_s  # sinh y − s cosh y
    return ch - np.cos(y) + s * np.sin(y), b * (sh + np.sin(y) + s * np.cos(y)), b[:, 0]


def ritz_matrices(n=8):
    """(M, K0, G, f, φ(L)) of the rotating-beam Galerkin model (module docstring)."""
    xg, wg = np.polynomial.legendre.leggauss(200)
    x, w = 0.5 * L * (xg + 1), 0.5 * L * wg
    phi, dphi, b = cantilever_modes(n, x)
    M = RHO_A * (phi * w) @ phi.T
    K0 = EI * L * np.diag(b**4)
    G = (dphi * w * 0.5 * RHO_A * (L**2 - x**2)) @ dphi.T
    return M, K0, G, RHO_A * (phi * w) @ x, cantilever_modes(n, [L])[0][:, 0]


def ritz_flap_frequency(omega):
    M, K0, G, _, _ = ritz_matrices()
    return np.sqrt(np.min(np.linalg.eigvals(np.linalg.solve(M, K0 + omega**2 * G)).real))


def linear_spin_up(t_eval, omega, t_spin):
    """Tip in-plane deflection v(L, t) of the linear rotating beam under the spin-up (scipy DOP853)."""
    M, K0, G, f, phi_tip = ritz_matrices()
    n = len(f)
    Minv = np.linalg.inv(M)

    def rates(t, y):
        ramp = t < t_spin
        w = np.where(ramp, omega / t_spin * (t - t_spin / (2 * np.pi) * np.sin(2 * np.pi * t / t_spin)),
                     omega)
        alpha = np.where(ramp, omega / t_spin * (1 - np.cos(2 * np.pi * t / t_spin)), 0.0)
        q, qd = y[:n], y[n:]
        return np.concatenate([qd, Minv @ (-(K0 + w**2 * (G - M)) @ q - alpha * f)])

    sol = solve_ivp(rates, (0.0, t_eval[-1]), np.zeros(2 * n), t_eval=t_eval, rtol=1e-10, atol=1e-12,
                    method="DOP853")
    return phi_tip @ sol.y[:n]


def zero_crossing_frequency(t, z):
    """Angular frequency of an oscillation from the mean spacing of its zero crossings."""
    i = np.nonzero(np.sign(z[:-1]) != np.sign(z[1:]))[0]
    crossings = t[i] - z[i] * (t[i + 1] - t[i]) / (z[i + 1] - z[i])
    assert len(crossings) >= 8
    return np.pi / np.mean(np.diff(crossings))


def test_reference_southwell_coefficient():
    M, K0, G, _, _ = ritz_matrices()
    K = G[0, 0] / M[0, 0]
    assert abs(K - 1.1933) < 1e-4  # Wright et al. (1982): 1.193
    assert abs(ritz_flap_frequency(0.0) / OMEGA_FLAP - 1) < 1e-9


# ----------------------------------------------------------------------------------------------
# b. spin-up (Simo & Vu-Quoc 1986); its runs also carry the second stiffening point of (a)
# ----------------------------------------------------------------------------------------------

SPIN = (6.0, 15.0)  # Simo & Vu-Quoc: φ = (6/15)[t²/2 + (15/2π)²(cos(2πt/15) − 1)], then 6t − 45
FLAP_PULSE = (15.5, 0.4)  # after the spin-up: a 1 N, 0.4 s triangular Z tip force


@pytest.fixture(scope="module")
def spin_up():
    """The spin-up at dt = 0.02 and 0.01 (ρ∞ = 0.9), with a flap pulse once the speed is constant;
    and the linear reference at the stored times of the fine run."""
    model = spin_model(*SPIN, flap_force=1.0, pulse=FLAP_PULSE)
    out = {}
    for dt in (0.02, 0.01):
        sol = run(model, dt)
        assert sol.status == "success", sol.message
        out[dt] = (sol, *tip_in_rotating_frame(model, sol, *SPIN))
    return out, linear_spin_up(out[0.01][0].time, *SPIN)


def test_spin_up_matches_linear_rotating_beam(spin_up):
    """Tip deflection in the rotating frame against the linear rotating-beam modal superposition:
    the beam lags (v < 0), peaks near t = 6.8 s at 5.7 % of L and keeps a residual vibration of a few
    mm after the spin-up ends at 15 s. (Deflections of 6 % of L: the linear model is accurate to
    well below 1 % of the peak.)"""
    out, v_lin = spin_up
    sol, v, _ = out[0.01]
    t = sol.time
    i, j = np.argmin(v), np.argmin(v_lin)
    late = t > 15.5
    amp, amp_lin = np.max(np.abs(v[late])), np.max(np.abs(v_lin[late]))
    err = np.max(np.abs(v - v_lin))
    print(f"\nspin-up tip deflection: peak {v[i]:.4f} m at {t[i]:.2f} s "
          f"(linear {v_lin[j]:.4f} m at {t[j]:.2f} s), "
          f"max |v − v_lin| = {err:.2e} m; residual amplitude after 15.5 s {amp * 1e3:.3f} mm "
          f"(linear {amp_lin * 1e3:.3f} mm)")
    assert v[i] < -0.5 and np.all(v[t < 15] <= 0.01)
    assert abs(v[i] / v_lin[j] - 1) < 0.01 and abs(t[i] - t[j]) < 0.1
    assert err < 5e-3 * abs(v_lin[j])
    assert 1e-3 < amp_lin < 1e-2 and abs(amp / amp_lin - 1) < 0.15


def test_spin_up_matches_simo_vu_quoc(spin_up):
    """Against the published curve (65 digitized points, 0.5 s ≤ t ≤ 15 s): the peak lag
    −0.5723 m at t = 6.75 s is matched within 1 % in value and 0.1 s in time, and every point
    within 3.5 % of the peak. (The curve was read by hand from a figure: its times are off by up to
    ≈ 0.1 s on the flanks, where v changes by up to 0.15 m/s, hence the looser pointwise bound;
    the linear model above checks the shape to 0.5 %.)"""
    out, _ = spin_up
    sol, v, _ = out[0.01]
    ref = np.loadtxt(DATA / "simo_vu_quoc_spin_up_u2.csv", delimiter=",", comments="#")
    t_ref, v_ref = ref[:, 0], ref[:, 1]
    i, j = np.argmin(v), np.argmin(v_ref)
    diff = np.interp(t_ref, sol.time, v) - v_ref
    print(f"\nspin-up vs Simo & Vu-Quoc (1988): peak {v[i]:.4f} m at {sol.time[i]:.2f} s "
          f"(published {v_ref[j]:.4f} m at {t_ref[j]:.2f} s); max |v − v_pub| = {np.max(np.abs(diff)):.4f} m "
          f"at {t_ref[np.argmax(np.abs(diff))]:.2f} s, rms {np.sqrt(np.mean(diff**2)):.4f} m")
    assert ref.shape == (65, 2)
    assert abs(v[i] / v_ref[j] - 1) < 0.01 and abs(sol.time[i] - t_ref[j]) < 0.1
    assert np.max(np.abs(diff)) < 0.035 * abs(v_ref[j])


def test_spin_up_time_step_convergence(spin_up):
    out, v_lin = spin_up
    t = out[0.01][0].time
    coarse = np.interp(t, out[0.02][0].time, out[0.02][1])
    fine = out[0.01][1]
    err2, err1 = np.max(np.abs(coarse - v_lin)), np.max(np.abs(fine - v_lin))
    print(f"\nspin-up, max |v − v_lin|: dt = 0.02: {err2:.2e} m, dt = 0.01: {err1:.2e} m; "
          f"max |v(0.02) − v(0.01)| = {np.max(np.abs(coarse - fine)):.2e} m")
    assert np.max(np.abs(coarse - fine)) < 0.01 * np.max(np.abs(fine))
    assert err1 < 0.6 * err2


# ----------------------------------------------------------------------------------------------
# a. centrifugal stiffening
# ----------------------------------------------------------------------------------------------


def test_centrifugal_stiffening_of_first_flap_frequency(spin_up):
    """Flap frequency of the spinning beam from the tip Z history (zero crossings) after a short Z
    tip force pulse at constant speed: at Ω = ω0 (spin-up in 8 s, its own run, dt = 0.03, 37 steps
    per flap period) and at Ω = 6 rad/s = 1.58 ω0 (the spin-up runs, dt = 0.02). Reference: the
    Rayleigh–Ritz frequency of the rotating continuum (8 exact modes); the measured Southwell
    coefficient K = (ω² − ω0²) / Ω² uses the exact ω0 = 3.5160 √(EI/ρA L⁴)."""
    omega, t_spin, pulse = OMEGA_FLAP, 8.0, (8.2, 0.5)
    model = spin_model(omega, t_spin, flap_force=1.0, pulse=pulse)
    sol = run(model, 0.03)
    assert sol.status == "success", sol.message
    cases = {omega: (sol, tip_in_rotating_frame(model, sol, omega, t_spin)[1], sum(pulse) + 0.1)}
    sol6, _, z6 = spin_up[0][0.02]
    cases[SPIN[0]] = (sol6, z6, sum(FLAP_PULSE) + 0.1)
    print()
    for w, (s, z, t_measure) in cases.items():
        after = s.time > t_measure
        assert 1e-3 < np.max(np.abs(z[after])) < 5e-2  # a small flap vibration (L = 10)
        measured = zero_crossing_frequency(s.time[after], z[after])
        ritz = ritz_flap_frequency(w)
        K, K_ritz = ((x**2 - OMEGA_FLAP**2) / w**2 for x in (measured, ritz))
        print(f"Ω = {w:.4f} rad/s ({w / OMEGA_FLAP:.2f} ω0): flap {measured:.4f} rad/s (Ritz {ritz:.4f}, "
              f"+{(measured / OMEGA_FLAP - 1) * 100:.1f}% over ω0); Southwell K {K:.4f} (Ritz {K_ritz:.4f}; "
              "Ω → 0: 1.1933)")
        assert abs(measured / ritz - 1) < 0.01
        assert abs(K / K_ritz - 1) < 0.03
        if w == omega:
            assert abs(K / 1.1933 - 1) < 0.03  # the Southwell coefficient of a uniform cantilever
    assert 0.45 < ritz_flap_frequency(omega) / OMEGA_FLAP - 1 < 0.50  # the ~48 % rise of the reference


# ----------------------------------------------------------------------------------------------
# c. the paper's simplified iteration matrix
# ----------------------------------------------------------------------------------------------

UNBALANCED_TIP = 10.0 * np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.0], [0.5, 0.0, 1.0]])  # kg m², J_xz ≠ 0


def test_paper_iteration_matrix_costs():
    """Spin-up to 8 rad/s in 15 s at dt = 0.04 (0.32 rad per step at full speed), "full" against
    "paper" (iteration mass TᵀJT, no inertia tangents, K_λ = 0).

    * With a dynamically unbalanced tip body (a product of inertia J_xz; ρ∞ = 0.6) the motion is
      3-D and the gyroscopic tangent of the body matters: the paper's matrix needs far more
      iterations per step for the same converged answer.
    * Planar (ρ∞ = 0.9): the paper's matrix converges exactly like the full one. In the
      total-displacement formulation the translational inertia m ü is linear, and for a rotation
      about a fixed principal axis the dropped rotational tangents and K_λ act only out of the
      plane. Both fail at about the same time, once the rotation per step exceeds 0.2–0.3 rad: Newton
      converges in a few iterations up to a growing two-step oscillation, i.e. the
      generalized-α scheme itself goes unstable; with ρ∞ = 0.6, as in the first case, this dt runs
      to the end.

    Iteration counts are those of full Newton (a factorization per iteration), so that they
    measure the iteration matrix alone. The default modified Newton, on the unbalanced case at
    these large rotations per step, falls back to refactoring (and must still find the same
    answer without a step cut).
    """
    omega, t_spin, dt = 8.0, 15.0, 0.04
    rows = {}
    for name, tip, rho in (("unbalanced tip", UNBALANCED_TIP, 0.6), ("planar", None, 0.9)):
        model = spin_model(omega, t_spin, tip_inertia=tip)
        for kind in ("full", "paper"):
            rows[name, kind] = run(model, dt, rho, kind, newton="full")
        if tip is not None:
            rows[name, "modified"] = run(model, dt, rho)
    print(f"\nspin-up to {omega} rad/s, dt = {dt}:")
    for (name, kind), sol in rows.items():
        print(f"  {name:15s} {kind:5s}: {sol.status:7s} to t = {sol.time[-1]:5.2f} s, "
              f"{np.mean(sol.iterations[1:]):.2f} iterations per step (max {sol.iterations.max()}), "
              f"{np.mean(sol.factorizations[1:]):.2f} factorizations, "
              f"tip z max {np.max(np.abs(sol.q[:, -1, 2])):.4f} m, run {sol.run_seconds:.1f} s")
    it = {key: np.mean(sol.iterations[1:]) for key, sol in rows.items()}

    full, paper = rows["unbalanced tip", "full"], rows["unbalanced tip", "paper"]
    assert full.status == paper.status == "success", (full.message, paper.message)
    assert np.max(full.iterations) <= 20 and np.max(paper.iterations) <= 20  # no step cut
    assert np.max(np.abs(full.q[:, -1, 2])) > 0.1  # really 3-D
    np.testing.assert_allclose(paper.q[:, :, :3], full.q[:, :, :3], atol=1e-6 * L)
    assert it["unbalanced tip", "paper"] > 1.5 * it["unbalanced tip", "full"]
    modified = rows["unbalanced tip", "modified"]
    assert modified.status == "success" and np.max(modified.iterations) <= 20, modified.message  # no step cut
    np.testing.assert_allclose(modified.q[:, :, :3], full.q[:, :, :3], atol=1e-6 * L)
    np.testing.assert_array_equal(full.factorizations, full.iterations)  # full Newton
    # it falls back to full Newton
    assert np.sum(modified.factorizations) <= 1.01 * np.sum(full.factorizations)

    full, paper = rows["planar", "full"], rows["planar", "paper"]
    t_fail = min(full.time[-1], paper.time[-1])
    assert full.status == paper.status == "failed"
    rate = omega / t_spin * (t_fail - t_spin / (2 * np.pi) * np.sin(2 * np.pi * t_fail / t_spin))
    assert rate * dt > 0.2 and abs(full.time[-1] - paper.time[-1]) < 1.0  # rad per step at the failure
    n = int(np.sum(full.time < t_fail))
    gap = np.max(np.abs(paper.q[:n, :, :3] - full.q[:n, :, :3]), axis=(1, 2))
    early = full.time[:n] <= 8.0
    assert np.max(gap[early]) < 1e-8 * L  # the same answer ...
    assert abs(np.mean(paper.iterations[1:n][early[1:]])
               / np.mean(full.iterations[1:n][early[1:]]) - 1) < 0.05
    assert np.max(full.iterations[:n][full.time[:n] < t_fail - 0.5]) <= 8  # Newton converges fast ...
    # ... but two trajectories that differ by round-off drift apart macroscopically before the
    # failure: the discrete dynamics is unstable, not the Newton solve
    assert np.max(gap) > 1e-6 * L
