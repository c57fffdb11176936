"""Natural frequencies of a stocky cantilever: `beamjax.solvers.modal.modal_analysis`.

References, all computed here independently of beamjax:

* bending: the Timoshenko beam with EI, GA and the rotary inertia ρI taken from the section
  (𝔻 and J of the element). Its eigenfrequencies are found by shooting on the 4x4 system
  w' = ψ + V/GA, ψ' = M/EI, V' = −ρAω² w, M' = −V − ρIω² ψ from the clamped end (w = ψ = 0) to the
  free end, where M = V = 0 makes the 2x2 block of the transfer matrix singular. The coefficients
  are constant, so the transfer matrix is exactly expm(A(ω) L); brentq finds the roots of its
  determinant. The section is stocky (h/L = 0.05, b/L = 0.1) so that shear and rotary inertia move
  the fourth mode by 5 % from Euler–Bernoulli: the test tells the two theories apart.
* torsion: ω = (π / 2L) √(GJ / J11) (GJ = 𝔻_55, J11 the polar rotary inertia per length).
* pre-load: Rayleigh's quotient with the exact clamped-free Euler–Bernoulli mode φ gives
  ω² = ω0² (1 + c P L² / EI), c = ∫φ'² / (L² ∫φ''²) (computed here by quadrature, c = 0.37596).
"""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import expm
from scipy.optimize import brentq

from beamjax.materials import Isotropic
from beamjax.model import BeamGeometry, Load, Support, build_model, polyline_nodes
from beamjax.sections import rectangle
from beamjax.solvers.modal import modal_analysis
from beamjax.solvers.static import StaticSettings, solve_static

L = 1.0
N_ELEMENTS = 64
N_MODES = 14  # 4 + 4 bending, 2 torsion, 1 axial and a margin; one compilation for every call
# DOF groups of a mode: axial, bending in the X-Y plane (uy, rz), in the X-Z plane (uz, ry), torsion
GROUPS = {"axial": [0], "bend_y": [1, 5], "bend_z": [2, 4], "torsion": [3]}


def timoshenko_frequencies(n, L, EI, GA, rho_A, rho_I):
    """First ``n`` clamped-free Timoshenko frequencies (Hz) by shooting with the exact transfer
    matrix (module docstring)."""

    def system(w):
        return np.array([[0, 1, 1 / GA, 0], [0, 0, 0, 1 / EI],
                         [-rho_A * w**2, 0, 0, 0], [0, -rho_I * w**2, -1, 0]])

    def det(w):  # start vectors (V, M)(0) = (1, 0), (0, 1); need (V, M)(L) = 0
        return np.linalg.det(expm(system(w) * L)[2:, 2:])

    w_ref = np.sqrt(EI / (rho_A * L**4))
    grid = np.linspace(0.5, 130.0, 2600) * w_ref
    values = [det(w) for w in grid]
    roots = [brentq(det, a, b, xtol=1e-13 * w_ref)
             for a, b, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:])
             if np.sign(fa) != np.sign(fb)]
    assert len(roots) >= n
    return np.array(roots[:n]) / (2 * np.pi)


def euler_bernoulli_frequencies(n, L, EI, rho_A):
    beta_L = np.array([brentq(lambda b: 1 + np.cos(b) * np.cosh(b),
                              (k + 0.5) * np.pi - 1, (k + 0.5) * np.pi + 1)
                       for k in range(n)])
    return beta_L**2 * np.sqrt(EI / (rho_A * L**4)) / (2 * np.pi)


def rayleigh_tension_coefficient():
    """c = ∫φ'² / ∫φ''² of the first clamped-free Euler–Bernoulli mode on [0, 1]."""
    b = brentq(lambda x: 1 + np.cos(x) * np.cosh(x), 1.5, 2.5, xtol=1e-15)
    s = (np.sinh(b) - np.sin(b)) / (np.cosh(b) + np.cos(b))
    d1 = lambda x: b * (np.sinh(b * x) + np.sin(b * x) - s * (np.cosh(b * x) - np.cos(b * x)))  # noqa: E731
    d2 = lambda x: b**2 * (np.cosh(b * x) + np.cos(b * x) - s * (np.sinh(b * x) + np.sin(b * x)))  # noqa: E731
    return (quad(lambda x: d1(x) ** 2, 0, 1, epsrel=1e-12)[0]
            / quad(lambda x: d2(x) ** 2, 0, 1, epsrel=1e-12)[0])


def classify(shapes):
    """Group name of each mode (n_modes, n_nodes, 6): the DOF group that holds most of it."""
    names = list(GROUPS)
    weight = np.stack([np.sum(shapes[:, :, idx] ** 2, axis=(1, 2)) for idx in GROUPS.values()], axis=1)
    return [names[i] for i in np.argmax(weight, axis=1)]


@pytest.fixture(scope="module")
def cantilever():
    """Steel 0.1 (along E2 = Y) x 0.05 (along E3 = Z) rectangle, L = 1, 64 elements, an axial tip
    force P (a leaf: every P gives the same compiled programs), and its unloaded modes."""
    section = rectangle(width=0.1, height=0.05, material=Isotropic(E=2.0e11, nu=0.3, density=7800.0))
    X, triads = polyline_nodes([[0, 0, 0], [L, 0, 0]], N_ELEMENTS)
    beam = BeamGeometry("beam", X, triads, section)

    def model(P):
        return build_model([beam], [Support(("beam", 0))], [Load("force", [P, 0.0, 0.0], at=("beam", -1))])

    unloaded = model(0.0)
    sol = modal_analysis(unloaded, N_MODES, z=unloaded.merge(jnp.zeros((unloaded.n_nodes, 6))))
    assert bool(sol.converged)
    return section, model, np.asarray(sol.frequencies), np.asarray(sol.shapes)


def test_cantilever_frequencies_match_timoshenko_and_torsion(cantilever):
    section, _, freqs, shapes = cantilever
    D = np.asarray(section.stiffness())
    m, J = (np.asarray(x) for x in section.mass())
    kinds = classify(shapes)
    planes = {"bend_z": (D[1, 1], D[4, 4], J[1, 1]),  # deflection along E3: EI about E2, GA of γ3
              "bend_y": (D[2, 2], D[3, 3], J[2, 2])}
    print(f"\ncantilever {N_ELEMENTS} elements, h/L = 0.05 (Z), b/L = 0.1 (Y): frequencies (Hz)")
    print(f"  {'mode':10s} {'beamjax':>10s} {'Timoshenko':>11s} {'error':>8s} {'Euler-B.':>10s}")
    for plane, (EI, GA, rho_I) in planes.items():
        fe = freqs[[i for i, k in enumerate(kinds) if k == plane]][:4]
        ref = timoshenko_frequencies(4, L, EI, GA, m, rho_I)
        eb = euler_bernoulli_frequencies(4, L, EI, m)
        for i in range(4):
            print(f"  {plane}[{i + 1}] {fe[i]:10.3f} {ref[i]:11.3f} "
                  f"{(fe[i] / ref[i] - 1) * 100:7.3f}% {eb[i]:10.3f}")
        np.testing.assert_allclose(fe, ref, rtol=5e-3)
        # shear and rotary inertia matter here: Euler–Bernoulli would fail the same tolerance
        assert eb[3] / ref[3] - 1 > 0.04
    torsion = freqs[kinds.index("torsion")]
    ref_t = np.pi / (2 * L) * np.sqrt(D[5, 5] / J[0, 0]) / (2 * np.pi)
    print(f"  torsion[1] {torsion:10.3f} {ref_t:11.3f} {(torsion / ref_t - 1) * 100:7.3f}%  (π/2L √(GJ/J11))")
    assert abs(torsion / ref_t - 1) < 5e-3


def test_axial_preload_shifts_first_frequency(cantilever):
    section, model, freqs, shapes = cantilever
    EI = float(section.stiffness()[1, 1])
    f0 = freqs[classify(shapes).index("bend_z")]
    c = rayleigh_tension_coefficient()
    assert abs(c - 0.37596) < 1e-5
    print(f"\naxial tip force P, first bending frequency (f0 = {f0:.4f} Hz), Rayleigh c = {c:.5f}")
    changes = {}
    for p in (0.05, -0.05):  # P L² / EI: 2 % of the cantilever buckling load π²/4
        loaded = model(p * EI / L**2)
        static = solve_static(loaded, StaticSettings(steps=1))
        assert static.status == "success", static.message
        sol = modal_analysis(loaded, N_MODES, z=loaded.merge(jnp.asarray(static.q[-1])), t=1.0)
        assert bool(sol.converged)
        f = np.asarray(sol.frequencies)[classify(np.asarray(sol.shapes)).index("bend_z")]
        change, rayleigh = f / f0 - 1, np.sqrt(1 + c * p) - 1
        changes[p] = change
        print(f"  P L²/EI = {p:+.2f}: f = {f:.4f} Hz, change {change * 100:+.4f}% "
              f"(Rayleigh {rayleigh * 100:+.4f}%)")
        assert abs(change / rayleigh - 1) < 0.02
    assert changes[0.05] > 0 > changes[-0.05]
