"""Ply materials: an isotropic solid and an orthotropic lamina (docs/formulation.md §1, (F1)).

Equation labels (F#) and the paper's equation numbers [P#] refer to docs/formulation.md.

Both materials are :class:`equinox.Module` s whose fields are float64 JAX scalars, so they are
differentiable leaves: ``jax.grad`` and ``jax.vmap`` over material constants work (build the
material inside the transformed function).

Validation (positive, finite moduli and density; the admissible Poisson ratio) runs in
``__init__`` only when the values are concrete. It is skipped for tracers, so that building a
material inside ``jit``/``grad``/``vmap`` is allowed; a bad value raises :class:`ValueError` naming
the field and the valid range.

Index conventions (docs/formulation.md §0): the in-plane stiffness is in laminate order [1, 2, 6]
(fibre direction 1, transverse direction 2, in-plane shear 6); the transverse shear stiffness is
``[[Q44, Q45], [Q45, Q55]]`` with 4 = 2-3 (sn after rotation) and 5 = 1-3 (xn after rotation).
Units: any consistent set (SI in the examples: Pa and kg/m^3).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._util import concrete_value

__all__ = ["AbstractMaterial", "Isotropic", "Lamina", "Strength", "STRENGTH_KEYS"]

#: the strengths of a ply, in the order of :meth:`Strength.as_array`.
STRENGTH_KEYS = ("Xt", "Xc", "Yt", "Yc", "S")


def _as_float(x) -> jax.Array:
    """``x`` as a float (float64 under ``jax_enable_x64``) JAX array; tracers pass through."""
    return jnp.asarray(x, dtype=float)


def _fmt(v: np.ndarray) -> str:
    """The value of a (usually scalar) field for an error message."""
    if v.size == 1:
        return repr(float(v.reshape(())))
    return np.array2string(v, precision=6)


def _check_positive(cls: str, name: str, x) -> None:
    v = concrete_value(x)
    if v is None:
        return
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"{cls}.{name} = {_fmt(v)} is invalid: need a finite value > 0")


class Strength(eqx.Module):
    """Strengths of a ply (force/area, each > 0; the compressive ones as magnitudes).

    Args:
        Xt, Xc: tensile and compressive strength along the fibre (direction 1).
        Yt, Yc: tensile and compressive strength across the fibre (direction 2).
        S: in-plane shear strength (1-2).

    An isotropic material has ``Xt = Yt`` and ``Xc = Yc``. Used by the failure criteria of
    :mod:`beamjax.recovery`; differentiable leaves like the moduli.
    """

    Xt: jax.Array
    Xc: jax.Array
    Yt: jax.Array
    Yc: jax.Array
    S: jax.Array

    def __init__(self, Xt, Xc, Yt, Yc, S):
        for name, value in zip(STRENGTH_KEYS, (Xt, Xc, Yt, Yc, S)):
            setattr(self, name, _as_float(value))
            _check_positive("Strength", name, getattr(self, name))

    def as_array(self) -> jax.Array:
        """(5,) ``[Xt, Xc, Yt, Yc, S]``."""
        return jnp.stack([self.Xt, self.Xc, self.Yt, self.Yc, self.S])


def _check_strength(cls: str, strength):
    if strength is not None and not isinstance(strength, Strength):
        raise ValueError(f"{cls}.strength must be a beamjax.materials.Strength or None, got "
                         f"{type(strength).__name__}")
    return strength


class AbstractMaterial(eqx.Module):
    """Interface of a ply material: ``Q()`` (3,3), ``Q_shear()`` (2,2) and ``density``."""

    density: eqx.AbstractVar[jax.Array]

    def Q(self) -> jax.Array:  # pragma: no cover - interface
        """(3,3) plane-stress reduced stiffness in order [1, 2, 6] (F1)."""
        raise NotImplementedError

    def Q_shear(self) -> jax.Array:  # pragma: no cover - interface
        """(2,2) transverse shear stiffness ``[[Q44, Q45], [Q45, Q55]]`` at 0 deg (F1)."""
        raise NotImplementedError


class Isotropic(AbstractMaterial):
    """Isotropic linear elastic material.

    Args:
        E: Young's modulus (> 0), e.g. Pa.
        nu: Poisson ratio, ``-1 < nu < 0.5``.
        density: mass density (> 0), e.g. kg/m^3.
        strength: optional :class:`Strength` (for the failure criteria).

    The shear modulus is ``G = E / (2 (1 + nu))`` (:attr:`G`); all shear stiffnesses equal ``G``.
    """

    E: jax.Array
    nu: jax.Array
    density: jax.Array
    strength: Strength | None

    def __init__(self, E, nu, density, strength=None):
        self.E = _as_float(E)
        self.nu = _as_float(nu)
        self.density = _as_float(density)
        self.strength = _check_strength("Isotropic", strength)
        _check_positive("Isotropic", "E", self.E)
        _check_positive("Isotropic", "density", self.density)
        v = concrete_value(self.nu)
        if v is not None and (not np.all(np.isfinite(v)) or np.any(v <= -1.0) or np.any(v >= 0.5)):
            raise ValueError(
                f"Isotropic.nu = {_fmt(v)} is invalid: need -1 < nu < 0.5 for a positive-definite "
                "stiffness"
            )

    @property
    def G(self) -> jax.Array:
        """Shear modulus ``E / (2 (1 + nu))`` (scalar)."""
        return self.E / (2.0 * (1.0 + self.nu))

    def Q(self) -> jax.Array:
        """(3,3) plane-stress reduced stiffness [1, 2, 6] (F1 with E1 = E2 = E, G12 = G).

        ``Q11 = Q22 = E/(1-nu^2)``, ``Q12 = nu E/(1-nu^2)``, ``Q66 = G``, ``Q16 = Q26 = 0``.
        """
        d = 1.0 - self.nu**2
        q11 = self.E / d
        q12 = self.nu * self.E / d
        z = jnp.zeros_like(q11)
        return jnp.stack(
            [jnp.stack([q11, q12, z]), jnp.stack([q12, q11, z]), jnp.stack([z, z, self.G])]
        )

    def Q_shear(self) -> jax.Array:
        """(2,2) transverse shear stiffness ``[[G, 0], [0, G]]`` (Q44 = Q55 = G, Q45 = 0)."""
        g = self.G
        z = jnp.zeros_like(g)
        return jnp.stack([jnp.stack([g, z]), jnp.stack([z, g])])


class Lamina(AbstractMaterial):
    """Transversely orthotropic unidirectional ply (fibre direction 1).

    Args:
        E1: longitudinal modulus (> 0).
        E2: transverse modulus (> 0).
        G12: in-plane shear modulus (> 0).
        nu12: major Poisson ratio, ``|nu12| < sqrt(E1/E2)`` (positive-definite compliance).
        density: mass density (> 0).
        G13: transverse shear modulus in the 1-3 plane (> 0). **Defaults to G12** (transverse
            isotropy in the 2-3 plane: G13 = G12).
        G23: transverse shear modulus in the 2-3 plane (> 0). **Defaults to G13** (after the G13
            default is applied), a common simplification when G23 is not measured.
        strength: optional :class:`Strength` (for the failure criteria).

    (F1): ``nu21 = nu12 E2/E1``, ``Delta = 1 - nu12 nu21``, ``Q11 = E1/Delta``,
    ``Q22 = E2/Delta``, ``Q12 = nu12 E2/Delta``, ``Q66 = G12``, ``Q44 = G23``, ``Q55 = G13``.
    """

    E1: jax.Array
    E2: jax.Array
    G12: jax.Array
    nu12: jax.Array
    density: jax.Array
    G13: jax.Array
    G23: jax.Array
    strength: Strength | None

    def __init__(self, E1, E2, G12, nu12, density, G13=None, G23=None, strength=None):
        self.E1 = _as_float(E1)
        self.E2 = _as_float(E2)
        self.G12 = _as_float(G12)
        self.nu12 = _as_float(nu12)
        self.density = _as_float(density)
        self.G13 = self.G12 if G13 is None else _as_float(G13)
        self.G23 = self.G13 if G23 is None else _as_float(G23)
        self.strength = _check_strength("Lamina", strength)
        for name in ("E1", "E2", "G12", "G13", "G23", "density"):
            _check_positive("Lamina", name, getattr(self, name))
        e1, e2, nu = concrete_value(self.E1), concrete_value(self.E2), concrete_value(self.nu12)
        if nu is not None and not np.all(np.isfinite(nu)):
            raise ValueError(f"Lamina.nu12 = {_fmt(nu)} is invalid: need a finite value")
        if e1 is not None and e2 is not None and nu is not None:
            bound = np.sqrt(e1 / e2)
            if np.any(np.abs(nu) >= bound):
                b = f"{float(bound):.3g}" if bound.size == 1 else np.array2string(bound, precision=3)
                raise ValueError(
                    f"Lamina.nu12 = {_fmt(nu)} is invalid: need |nu12| < sqrt(E1/E2) = {b} "
                    "for a positive-definite compliance"
                )

    @property
    def nu21(self) -> jax.Array:
        """Minor Poisson ratio ``nu12 E2 / E1`` (scalar)."""
        return self.nu12 * self.E2 / self.E1

    def Q(self) -> jax.Array:
        """(3,3) plane-stress reduced stiffness in order [1, 2, 6] (F1); Q16 = Q26 = 0."""
        delta = 1.0 - self.nu12 * self.nu21
        q11 = self.E1 / delta
        q22 = self.E2 / delta
        q12 = self.nu12 * self.E2 / delta
        z = jnp.zeros_like(q11)
        return jnp.stack(
            [jnp.stack([q11, q12, z]), jnp.stack([q12, q22, z]), jnp.stack([z, z, self.G12 + z])]
        )

    def Q_shear(self) -> jax.Array:
        """(2,2) ``[[Q44, Q45], [Q45, Q55]]`` at 0 deg (F1): Q44 = G23, Q55 = G13, Q45 = 0."""
        q44 = self.G23
        q55 = self.G13 + jnp.zeros_like(q44)
        z = jnp.zeros_like(q44)
        return jnp.stack([jnp.stack([q44, z]), jnp.stack([z, q55])])

