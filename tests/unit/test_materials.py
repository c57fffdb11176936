"""Tests of beamjax.materials: (F1), defaults, validation, and transforms over material constants."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import shared

from beamjax.materials import AbstractMaterial, Isotropic, Lamina

# docs/formulation.md §9, candidate A (glass-epoxy) and set B (Scotchply E-glass/epoxy).
MAT_A = shared.EGLASS
MAT_B = dict(E1=38.6e9, E2=8.27e9, G12=4.14e9, nu12=0.26, density=1800.0, G13=4.14e9, G23=3.0e9)


def test_fields_are_float64_arrays_and_leaves():
    lam = Lamina(**MAT_A)
    for name in ("E1", "E2", "G12", "nu12", "density", "G13", "G23"):
        v = getattr(lam, name)
        assert isinstance(v, jax.Array) and v.dtype == jnp.float64 and v.shape == ()
    assert len(jax.tree.leaves(lam)) == 7
    iso = Isotropic(1, 0.3, 2)  # ints are converted
    assert all(x.dtype == jnp.float64 for x in jax.tree.leaves(iso))
    assert len(jax.tree.leaves(iso)) == 3
    assert isinstance(lam, AbstractMaterial) and isinstance(iso, AbstractMaterial)


def test_shear_modulus_defaults():
    lam = Lamina(10.0, 2.0, 1.5, 0.3, 1.0)
    assert float(lam.G13) == 1.5 and float(lam.G23) == 1.5  # G13 <- G12, G23 <- G13
    lam = Lamina(10.0, 2.0, 1.5, 0.3, 1.0, G13=1.2)
    assert float(lam.G13) == 1.2 and float(lam.G23) == 1.2  # G23 <- G13
    lam = Lamina(10.0, 2.0, 1.5, 0.3, 1.0, G23=0.7)
    assert float(lam.G13) == 1.5 and float(lam.G23) == 0.7


def test_lamina_Q_F1_and_compliance_inverse():
    p = MAT_A
    lam = Lamina(**p)
    Q = np.asarray(lam.Q())
    nu21 = p["nu12"] * p["E2"] / p["E1"]
    d = 1 - p["nu12"] * nu21
    expect = np.array(
        [
            [p["E1"] / d, p["nu12"] * p["E2"] / d, 0],
            [p["nu12"] * p["E2"] / d, p["E2"] / d, 0],
            [0, 0, p["G12"]],
        ]
    )
    np.testing.assert_allclose(Q, expect, rtol=1e-14)
    # independent: the inverse of the plane-stress compliance
    S = np.array(
        [
            [1 / p["E1"], -p["nu12"] / p["E1"], 0],
            [-p["nu12"] / p["E1"], 1 / p["E2"], 0],
            [0, 0, 1 / p["G12"]],
        ]
    )
    np.testing.assert_allclose(Q, np.linalg.inv(S), rtol=1e-12)
    np.testing.assert_allclose(float(lam.nu21), nu21, rtol=1e-15)
    Qs = np.asarray(lam.Q_shear())
    np.testing.assert_array_equal(Qs, [[p["G23"], 0], [0, p["G13"]]])  # [[Q44, Q45], [Q45, Q55]]
    assert float(lam.density) == p["density"]


def test_isotropic_Q():
    E, nu = 2.0, 0.3
    iso = Isotropic(E, nu, 7.0)
    G = E / (2 * (1 + nu))
    np.testing.assert_allclose(float(iso.G), G, rtol=1e-15)
    c = E / (1 - nu**2)
    np.testing.assert_allclose(
        np.asarray(iso.Q()), [[c, nu * c, 0], [nu * c, c, 0], [0, 0, G]], rtol=1e-15
    )
    np.testing.assert_allclose(np.asarray(iso.Q_shear()), [[G, 0], [0, G]], rtol=1e-15)
    # same as a Lamina with E1 = E2 = E, G12 = G13 = G23 = G
    lam = Lamina(E, E, G, nu, 7.0)
    np.testing.assert_allclose(np.asarray(iso.Q()), np.asarray(lam.Q()), rtol=1e-15)
    assert float(iso.density) == 7.0


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------


def test_nu12_bound_message():
    p = dict(MAT_B, nu12=3.0)
    msg = "Lamina.nu12 = 3.0 is invalid: need |nu12| < sqrt(E1/E2) = 2.16 for a positive-definite compliance"
    with pytest.raises(ValueError, match=re.escape(msg)):
        Lamina(**p)
    with pytest.raises(ValueError, match=r"Lamina\.nu12 = -3\.0"):
        Lamina(**dict(MAT_B, nu12=-3.0))
    with pytest.raises(ValueError, match=r"Lamina\.nu12 = nan"):
        Lamina(**dict(MAT_B, nu12=float("nan")))
    # just inside the bound is accepted (|nu12| < sqrt(E1/E2); negative nu12 is legal)
    Lamina(**dict(MAT_B, nu12=2.15))
    Lamina(**dict(MAT_B, nu12=-0.2))


@pytest.mark.parametrize("field", ["E1", "E2", "G12", "G13", "G23", "density"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_lamina_positive_fields(field, bad):
    p = dict(MAT_A)
    p[field] = bad
    with pytest.raises(ValueError, match=rf"Lamina\.{field} = .* is invalid: need a finite value > 0"):
        Lamina(**p)


@pytest.mark.parametrize("field", ["E", "density"])
@pytest.mark.parametrize("bad", [0.0, -2.0, float("nan"), float("inf")])
def test_isotropic_positive_fields(field, bad):
    p = dict(E=1.0, nu=0.3, density=1.0)
    p[field] = bad
    with pytest.raises(ValueError, match=rf"Isotropic\.{field} = .* is invalid: need a finite value > 0"):
        Isotropic(**p)


@pytest.mark.parametrize("nu", [0.5, 0.7, -1.0, -1.5, float("nan")])
def test_isotropic_nu_range(nu):
    with pytest.raises(ValueError, match=r"Isotropic\.nu = .* is invalid: need -1 < nu < 0\.5"):
        Isotropic(1.0, nu, 1.0)


def test_isotropic_nu_edges_accepted():
    Isotropic(1.0, 0.499, 1.0)
    Isotropic(1.0, -0.999, 1.0)
    Isotropic(1.0, 0.0, 1.0)


# ---------------------------------------------------------------------------------------------
# Transforms: validation is skipped for tracers; jit, vmap and grad over material constants
# ---------------------------------------------------------------------------------------------


def test_grad_over_material_constants():
    p = dict(MAT_A)

    def q11(E1, nu12):
        return Lamina(E1, p["E2"], p["G12"], nu12, p["density"]).Q()[0, 0]

    g_E1, g_nu = jax.grad(q11, argnums=(0, 1))(p["E1"], p["nu12"])
    E1, E2, nu = p["E1"], p["E2"], p["nu12"]
    d = 1 - nu**2 * E2 / E1
    # Q11 = E1/d, d = 1 - nu^2 E2/E1
    np.testing.assert_allclose(float(g_E1), 1 / d - E1 / d**2 * (nu**2 * E2 / E1**2), rtol=1e-12)
    np.testing.assert_allclose(float(g_nu), E1 / d**2 * (2 * nu * E2 / E1), rtol=1e-12)

    g = jax.grad(lambda E, nu: Isotropic(E, nu, 1.0).Q_shear()[1, 1], argnums=(0, 1))(2.0, 0.25)
    np.testing.assert_allclose([float(g[0]), float(g[1])], [1 / 2.5, -2.0 / (2 * 1.25**2)], rtol=1e-14)


def test_vmap_and_jit_over_material_constants():
    nus = jnp.linspace(0.0, 0.4, 5)
    Qv = jax.vmap(lambda nu: Isotropic(1.0, nu, 1.0).Q())(nus)
    Ql = jnp.stack([Isotropic(1.0, float(nu), 1.0).Q() for nu in nus])
    np.testing.assert_allclose(np.asarray(Qv), np.asarray(Ql), rtol=1e-15)
    f = jax.jit(lambda E1: Lamina(E1, 17.93e9, 8.96e9, 0.25, 1968.9, G23=3.45e9).Q())
    np.testing.assert_allclose(np.asarray(f(53.78e9)), np.asarray(Lamina(**MAT_A).Q()), rtol=1e-15)
    # tracers skip validation (no error inside jit even for a value that would be rejected eagerly)
    jax.jit(lambda E: Isotropic(E, 0.3, 1.0).Q())(-1.0)


def test_module_through_jit_and_vmap_as_pytree():
    lam = Lamina(**MAT_A)
    Q = jax.jit(lambda m: m.Q())(lam)
    np.testing.assert_allclose(np.asarray(Q), np.asarray(lam.Q()), rtol=1e-15)
    stacked = jax.tree.map(lambda *x: jnp.stack(x), Lamina(**MAT_A), Lamina(**MAT_B))
    Qs = jax.vmap(lambda m: m.Q())(stacked)
    np.testing.assert_allclose(np.asarray(Qs[1]), np.asarray(Lamina(**MAT_B).Q()), rtol=1e-15)
