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
* free structures: a free-free slender bar has six rigid-body modes at 0 Hz, then the free-free
  Euler–Bernoulli frequencies (βL = 4.7300, 7.8532: cos βL cosh βL = 1); the hinged bi-pendulum
  of examples/bipendulum.toml has two swing modes at 0 Hz, each a rigid rotation of every link
  about its hinge.
"""

import tomllib

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import expm
from scipy.optimize import brentq

import shared

from beamjax.api import solve
from beamjax.materials import Isotropic
from beamjax.model import BeamGeometry, Load, Support, build_model, polyline_nodes
from beamjax.scene import load_scene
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


# ----------------------------------------------------------------------------------------------
# Free structures and mechanisms: rigid-body modes at 0 Hz (a spectral shift), never NaN
# ----------------------------------------------------------------------------------------------

#: roots of cos(βL) cosh(βL) = 1, the free-free Euler–Bernoulli beam
BETA_FREE = (4.730040744862704, 7.853204624095838)


def rigid_motion_misfit(shape, X):
    """Largest deviation of a mode shape (n, 6) [u, θ] from a rigid motion u = a + θ × X with θ the
    same at every node, relative to the largest entry of the shape; and the 6 fitted (a, θ)."""
    theta = shape[:, 3:].mean(axis=0)
    a = (shape[:, :3] - np.cross(theta, X)).mean(axis=0)
    fit = np.concatenate([a + np.cross(theta, X), np.broadcast_to(theta, X.shape)], axis=1)
    return np.max(np.abs(shape - fit)) / np.max(np.abs(shape)), np.concatenate([a, theta])


def test_free_free_beam_has_six_rigid_modes_then_euler_bernoulli(cantilever):
    """A free steel bar, 0.02 (E2) x 0.01 (E3) x 1 m, no supports: K is singular. The first six
    modes are the rigid motions at exactly 0 Hz, flagged; then bending about E2, about E3 and the
    second bending about E2 at the free-free Euler–Bernoulli frequencies (βL = 4.7300, 7.8532)."""
    section = rectangle(width=0.02, height=0.01, material=Isotropic(E=2.0e11, nu=0.3, density=7800.0))
    X, triads = polyline_nodes([[0, 0, 0], [L, 0, 0]], N_ELEMENTS)
    # a zero tip force keeps the cantilever's model structure: the same compiled modal program
    model = build_model([BeamGeometry("beam", X, triads, section)], [],
                        [Load("force", [0.0, 0.0, 0.0], at=("beam", -1))])
    sol = modal_analysis(model, N_MODES, z=model.merge(jnp.zeros((model.n_nodes, 6))))
    f, lam, rigid = (np.asarray(x) for x in (sol.frequencies, sol.eigenvalues, sol.rigid_body))
    shapes = np.asarray(sol.shapes)
    assert bool(sol.converged) and np.all(np.isfinite(f))
    np.testing.assert_array_equal(f[:6], 0.0)
    assert rigid[:6].all() and not rigid[6:].any()
    assert np.max(np.abs(lam[:6])) < 1e-9 * lam[6]
    motions = []
    for k in range(6):
        misfit, motion = rigid_motion_misfit(shapes[k], np.asarray(X))
        assert misfit < 1e-6, (k, misfit)
        motions.append(motion)
    assert np.linalg.matrix_rank(np.array(motions), tol=1e-6 * np.max(np.abs(motions))) == 6
    D = np.asarray(section.stiffness())
    m = float(section.mass()[0])
    kinds = classify(shapes)
    reference = {6: ("bend_z", BETA_FREE[0], D[1, 1]), 7: ("bend_y", BETA_FREE[0], D[2, 2]),
                 8: ("bend_z", BETA_FREE[1], D[1, 1])}
    print("\nfree-free bar, 64 elements: frequencies (Hz)")
    for k, (kind, beta, EI) in reference.items():
        exact = beta**2 * np.sqrt(EI / m) / (2 * np.pi * L**2)
        print(f"  mode {k + 1} ({kind}): {f[k]:.4f}, Euler–Bernoulli {exact:.4f}, {f[k] / exact - 1:+.2e}")
        assert kinds[k] == kind
        np.testing.assert_allclose(f[k], exact, rtol=2e-3)


def test_hinged_bipendulum_swing_modes_at_zero_through_a_scene():
    """examples/bipendulum.toml as a modal analysis: hinged to the ground and to each other about
    Y, the two links can swing freely (a mechanism of two degrees of freedom), so K is singular.
    The two swing modes come out at exactly 0 Hz, reported as rigid-body; each moves every link
    rigidly about Y (θ_y the same along the link, u_z = −θ_y (x − x_hinge) + c), node 0 stays put
    and the links stay joined. The other modes are elastic, finite and positive."""
    d = tomllib.loads((shared.EXAMPLES / "bipendulum.toml").read_text())
    d["analysis"] = {"kind": "modal", "modes": 6}
    scene = load_scene(d)
    results = solve(scene)
    f = np.asarray(results["modal/frequencies"])
    print(f"\nhinged bi-pendulum: {results.message}")
    assert results.status == "success" and np.all(np.isfinite(f))
    np.testing.assert_array_equal(f[:2], 0.0)
    assert np.all(f[2:] > 1.0)
    assert results.message.startswith("6 modes about the undeformed state: 0 (rigid-body), 0 (rigid-body), ")
    assert results.message.count("rigid-body") == 2
    n = scene.beam_nodes["link1"]
    shapes = np.asarray(results["modal/shapes"]).reshape(6, 2 * n, 6)
    x = np.concatenate([np.asarray(results["beams/link1/X"]), np.asarray(results["beams/link2/X"])])[:, 0]
    for k in range(2):
        s = shapes[k] / np.max(np.abs(shapes[k]))
        np.testing.assert_allclose(s[:, [0, 1, 3, 5]], 0.0, atol=1e-8)  # in the X-Z plane, about Y
        np.testing.assert_allclose(s[0, :3], 0.0, atol=1e-8)  # the ground hinge
        np.testing.assert_allclose(s[n - 1, :3], s[n, :3], atol=1e-8)  # the hinge between the links
        for link in (slice(0, n), slice(n, 2 * n)):
            theta = s[link, 4]
            np.testing.assert_allclose(theta, theta[0], atol=1e-8)
            np.testing.assert_allclose(s[link, 2] - s[link, 2][0], -theta[0] * (x[link] - x[link][0]),
                                       atol=1e-8)
    # the results hold what the size estimate counted, byte for byte
    assert sum(np.asarray(v).nbytes for v in results.data.values()) == scene.size().results
