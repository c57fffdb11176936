"""Beam models: nodes, elements, sections per element, supports and loads; assembly.

A `Model` is an equinox Module (a pytree). Its arrays are differentiable leaves: reference node
positions and triads, the stacked section matrices of all elements, support values and load
values. Its structure (connectivity, which loads act where, option strings) is static, so every
scene of the same structure compiles to the same program, whatever the values.

The state of a model is ``q`` of shape (n_nodes, 6): per node the total displacement ``u`` and the
total rotation vector ``θ`` (docs/formulation.md §0). Assembly is a ``vmap`` of the element kernel over all
elements followed by one scatter-add into block-banded storage (``beamjax.linalg``), one 6x6 block
per node; the tangent of a beam chain is block-tridiagonal.

Loads (docs/formulation.md §6):
* dead nodal force F:            f_u = F
* follower nodal force:          f_u = Λ F_mat                  (load stiffness from ``jacfwd``)
* dead (spatially fixed) moment: f_θ = T(θ) M                   (F31; work M·δw, δw = Tᵀδθ)
* follower moment:               f_θ = Tᵀ(θ) M_mat              (F31)
* distributed dead force n (per unit length), and gravity n = m g: ℓ/2 · n to each element node.
Each load is scaled by its own factor history, a piecewise-linear function of the load factor
(statics) or of time (dynamics).
"""

from __future__ import annotations

import copy

import hashlib
import math
from typing import Optional, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._util import is_concrete
from . import element as _element
from . import inertia as _inertia
from . import joints as _joints
from . import linalg as _linalg
from .rotation import exp_map, tangent
from .sections import AbstractSection

__all__ = [
    "FrozenArray",
    "triads_from_tangents",
    "element_turns",
    "TURN_WARNING",
    "bending_period",
    "STEPS_PER_PERIOD",
    "BeamGeometry",
    "Support",
    "Load",
    "JointSpec",
    "Model",
    "polyline_nodes",
    "arc_nodes",
    "build_model",
    "constrained_system",
    "model_length",
    "reference_norm",
]

DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")
LOAD_KINDS = ("force", "moment", "distributed_force")


class FrozenArray:
    """A read-only numpy array usable as a static (hashable) equinox field.

    The hash is computed once from the bytes, so static structure (connectivity, index maps) does not
    cost a re-hash of a tuple at every jit dispatch.
    """

    __slots__ = ("array", "_hash")

    def __init__(self, array):
        a = np.array(array)
        a.setflags(write=False)
        self.array = a
        self._hash = hash((a.shape, str(a.dtype), hashlib.sha1(a.tobytes()).hexdigest()))

    def __hash__(self):
        return self._hash

    def __eq__(self, other):
        return (
            isinstance(other, FrozenArray)
            and self._hash == other._hash
            and self.array.shape == other.array.shape
            and np.array_equal(self.array, other.array)
        )

    def __repr__(self):
        return f"FrozenArray(shape={self.array.shape}, dtype={self.array.dtype})"

    def __reduce__(self):
        # the array alone: the hash is rebuilt on unpickling (it depends on the process's string
        # hashing), so equal arrays pickle to equal bytes (the keys of exported programs)
        return FrozenArray, (self.array,)


# ----------------------------------------------------------------------------------------------
# Reference geometry
# ----------------------------------------------------------------------------------------------


def _unit(v, xp=np):
    return v / xp.linalg.norm(v)


def _initial_e2(E1, e2, xp=np):
    """E2 at the start: the given ``e2`` projected normal to E1, else Z × E1 (or Y for a beam along Z)."""
    if e2 is None:
        cand = xp.cross(xp.asarray([0.0, 0.0, 1.0]), E1)
        cand = xp.where(xp.linalg.norm(cand) < 1e-8, xp.asarray([0.0, 1.0, 0.0]), cand)
    else:
        cand = xp.asarray(e2, dtype=float)
        if xp is np and (cand.shape != (3,) or not np.all(np.isfinite(cand))):
            raise ValueError(f"e2 must be a finite 3-vector, got {e2!r}")
    cand = cand - xp.dot(cand, E1) * E1
    if xp is np and np.linalg.norm(cand) < 1e-8:
        raise ValueError(f"e2 = {list(np.asarray(e2, float))} is parallel to the beam axis {list(E1)}; "
                         "choose a direction normal to the beam")
    return _unit(cand, xp)


def _transport(E2, t_old, t_new, xp=np):
    """Parallel transport of E2 by the minimal rotation taking unit tangent t_old to t_new.

    Rodrigues' formula with ``a = t_old × t_new = sin(φ) k`` and ``c = cos φ``:
    ``R v = c v + a × v + a (a·v)/(1 + c)`` — no division by ``|a|``, so it is smooth (and
    differentiable) through parallel tangents (then R = I). Tangents turning by 180° are excluded.
    """
    a, c = xp.cross(t_old, t_new), xp.dot(t_old, t_new)
    E2 = c * E2 + xp.cross(a, E2) + a * xp.dot(a, E2) / (1.0 + c)
    return _unit(E2 - xp.dot(E2, t_new) * t_new, xp)


#: The turn per element (rad) below which the 2-node element's error, about α²/6 of the
#: response, stays under 1 % (`element_turns`; a warning of a solve above it).
TURN_WARNING = math.sqrt(0.06)


def element_turns(triads, theta):
    """The angle (rad) by which each element's current triad turns from its first node to its
    second: the rotation between ``Λ(θ_a) E_a`` and ``Λ(θ_b) E_b`` of consecutive nodes of a beam.

    The element interpolates its directors linearly between its nodes, so its error in the
    response grows like ``α²/6`` with this angle α (a roll-up into a full circle by 16 elements:
    α = 23°, tip error 2.73 % of the length, estimate 2.70 %; docs/validation.md), and beyond about
    60° per element the interpolation cannot follow the curvature at all.

    Args:
        triads: (n, 3, 3) reference triads ``[E1 E2 E3]`` (columns) of the beam's nodes.
        theta: (..., n, 3) total rotation vectors of the nodes.

    Returns:
        (..., n - 1) angles in [0, π].
    """
    R = jnp.vectorize(exp_map, signature="(3)->(3,3)")(jnp.asarray(theta)) @ jnp.asarray(triads)
    rel = jnp.einsum("...ji,...jk->...ik", R[..., :-1, :, :], R[..., 1:, :, :])
    cos = 0.5 * (jnp.trace(rel, axis1=-2, axis2=-1) - 1.0)
    sin = 0.5 * jnp.linalg.norm(jnp.stack([rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0],
                                           rel[..., 1, 0] - rel[..., 0, 1]], axis=-1), axis=-1)
    return jnp.arctan2(sin, cos)


#: Fewer time steps than this per period of a beam's first bending mode (`bending_period`)
#: resolve its flexible motion poorly (a warning of ``beamjax check`` and ``run``).
STEPS_PER_PERIOD = 10


def bending_period(section, length) -> float:
    """The period (s) of a beam's first bending mode estimated as that of a clamped-free
    Euler–Bernoulli cantilever, ``2π / (1.8751² √(EI_min / (m ℓ⁴)))``, with ``EI_min`` the smaller
    effective bending stiffness of the section (``effective("free")``) and ``m`` its mass per
    length: the longest first period of the usual supports (pinned-free 15.4, free-free 22.4
    instead of 3.52 in the square-root's factor), so that a time step judged against it is judged
    leniently. Concrete sections only (a float; inf for a massless or unbendable section)."""
    eff = section.effective()
    ei = min(float(eff["EI2"]), float(eff["EI3"]))
    m = float(section.mass()[0])
    if not (m > 0 and ei > 0 and math.isfinite(ei)):
        return math.inf
    return 2.0 * math.pi / (1.875104068711961**2 * math.sqrt(ei / (m * float(length) ** 4)))


def triads_from_tangents(tangents, e2, xp=np):
    """(n,3) unit tangents -> (n,3,3) triads [E1 E2 E3] (columns), E2 parallel-transported."""
    triads = []
    E2 = _initial_e2(tangents[0], e2, xp)
    for j in range(tangents.shape[0]):
        t = tangents[j]
        if j > 0:
            E2 = _transport(E2, tangents[j - 1], t, xp)
        triads.append(xp.stack([t, E2, xp.cross(t, E2)], axis=1))
    return xp.stack(triads)


def segment_elements(lengths, n_elements: int):
    """Elements per polyline segment: ``n_elements`` spread over segments of ``lengths`` (NumPy
    (S,)) by largest remainder, at least one per segment. Returns a tuple of S ints."""
    lengths = np.asarray(lengths, dtype=float)
    share = lengths / lengths.sum() * n_elements
    counts = np.maximum(np.floor(share).astype(int), 1)
    while counts.sum() < n_elements:
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > n_elements:
        i = np.argmax(np.where(counts > 1, counts - share, -np.inf))
        counts[i] -= 1
    return tuple(int(c) for c in counts)


def turn_back_point(points):
    """Index of the first vertex where a polyline (P, 3) of distinct consecutive points (NumPy)
    turns by 180° (no tangent there), or None."""
    seg = np.diff(np.asarray(points, dtype=float), axis=0)
    d = seg / np.linalg.norm(seg, axis=1)[:, None]
    back = np.nonzero(np.sum(d[1:] * d[:-1], axis=1) < -1 + 1e-12)[0]
    return int(back[0]) + 1 if back.size else None


def polyline_nodes(points, n_elements: int, e2=None, counts=None):
    """Nodes and reference triads along a polyline.

    Args:
        points: (P, 3) polyline vertices, P >= 2, consecutive points distinct (length). May be JAX
            tracers (the nodes and triads are then differentiable functions of the points).
        n_elements: total number of elements, spread over the segments by length (at least one per
            segment; vertices are always nodes).
        e2: optional (3,) direction of the section axis E2 at the start (projected normal to the axis).
        counts: optional tuple of elements per segment (summing to ``n_elements``); default
            :func:`segment_elements` of the segment lengths. Required for traced points with more
            than one segment (the split is discrete: it has no derivative).

    Returns:
        X (n, 3) node positions and triads (n, 3, 3) with columns E1 (tangent), E2, E3 = E1 × E2.
        E1 at an interior vertex is the bisector of the two segment directions; E2 is carried along by
        parallel transport (no spurious twist). NumPy arrays for concrete inputs, JAX arrays else.
    """
    xp = np if is_concrete(points, e2) else jnp
    P = xp.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
        raise ValueError(f"points must be a list of at least two 3-vectors, got shape {P.shape}")
    n_seg = P.shape[0] - 1
    if int(n_elements) != n_elements or n_elements < n_seg:
        raise ValueError(f"elements = {n_elements} must be an integer >= the number of polyline segments "
                         f"({n_seg})")
    seg = P[1:] - P[:-1]
    lengths = xp.linalg.norm(seg, axis=1)
    if xp is np:
        if not np.all(np.isfinite(P)):
            raise ValueError("points must be finite")
        if np.any(lengths <= 0.0):
            k = int(np.argmin(lengths))
            raise ValueError(f"points {k} and {k + 1} coincide: "
                             "every polyline segment needs a positive length")
        k = turn_back_point(P)
        if k is not None:
            raise ValueError(f"points: the polyline turns back on itself at point {k} (a 180° turn has "
                             f"no tangent); insert an intermediate point")
    if counts is None:
        if xp is not np and n_seg > 1:
            raise ValueError("counts: traced polyline points need the elements per segment (a "
                             "discrete choice, see segment_elements)")
        counts = (int(n_elements),) if n_seg == 1 else segment_elements(lengths, n_elements)
    counts = tuple(int(c) for c in counts)
    if len(counts) != n_seg or sum(counts) != n_elements or min(counts) < 1:
        raise ValueError(f"counts = {counts}: need one count >= 1 per segment ({n_seg}) summing to "
                         f"elements = {n_elements}")
    dirs = seg / lengths[:, None]
    X = [P[0][None]]
    tang = []
    for s in range(n_seg):
        f = xp.arange(1, counts[s] + 1, dtype=P.dtype)[:, None] / counts[s]
        X.append(P[s] + seg[s] * f)
        tang += [dirs[s]] * counts[s]
        if s < n_seg - 1:
            tang[-1] = _unit(dirs[s] + dirs[s + 1], xp)  # E1 at an interior vertex: the bisector
    return xp.concatenate(X), triads_from_tangents(xp.stack([dirs[0]] + tang), e2, xp)


def arc_nodes(start, center, angle_deg, n_elements: int, axis=None, e2=None):
    """Nodes and triads on a circular arc.

    The arc starts at ``start`` and turns by ``angle_deg`` (right-handed) about ``axis`` (default
    [0, 0, 1]) through ``center``. Node triads are the start triad rotated with the arc, E1 tangent.
    Any of ``start``, ``center``, ``angle_deg``, ``axis``, ``e2`` may be JAX tracers
    (differentiable nodes and triads).

    Returns:
        X (n_elements + 1, 3), triads (n_elements + 1, 3, 3) (NumPy for concrete inputs, JAX else).
    """
    xp = np if is_concrete(start, center, angle_deg, axis, e2) else jnp
    start, center = xp.asarray(start, float), xp.asarray(center, float)
    axis = _unit(xp.asarray([0.0, 0.0, 1.0] if axis is None else axis, float), xp)
    r = start - center
    r = r - xp.dot(r, axis) * axis
    if int(n_elements) != n_elements or n_elements < 1:
        raise ValueError(f"elements = {n_elements} must be a positive integer")
    if xp is np:
        if np.linalg.norm(r) <= 0:
            raise ValueError("arc: start must not lie on the axis through center")
        if not (np.isfinite(angle_deg) and angle_deg != 0):
            raise ValueError(f"arc.angle = {angle_deg} must be a finite nonzero angle in degrees")
    phis = xp.deg2rad(angle_deg) * xp.arange(n_elements + 1) / n_elements
    t0 = _unit(xp.cross(axis, r), xp) * xp.sign(angle_deg)
    E2 = _initial_e2(t0, e2, xp)
    T0 = xp.stack([t0, E2, xp.cross(t0, E2)], axis=1)
    R = jax.vmap(exp_map)(jnp.asarray(axis)[None] * jnp.asarray(phis)[:, None])  # (n+1, 3, 3)
    R = np.asarray(R) if xp is np else R
    along = xp.dot(start - center, axis) * axis
    X = center + xp.einsum("nij,j->ni", R, r) + along
    return X, xp.einsum("nij,jk->nik", R, T0)


# ----------------------------------------------------------------------------------------------
# Scene-level pieces
# ----------------------------------------------------------------------------------------------


class BeamGeometry(eqx.Module):
    """One beam: nodes, reference triads and one section for all its elements.

    Attributes:
        name: beam name (static).
        X: (n, 3) reference node positions.
        triads: (n, 3, 3) reference triads, columns E1 (axis), E2, E3.
        section: the cross-section (an `AbstractSection`), the same for every element.
    """

    name: str = eqx.field(static=True)
    X: jax.Array
    triads: jax.Array
    section: AbstractSection

    def __init__(self, name, X, triads, section):
        X, triads = jnp.asarray(X, float), jnp.asarray(triads, float)
        if X.ndim != 2 or X.shape[1] != 3 or X.shape[0] < 2:
            raise ValueError(f"beam {name!r}: X must have shape (n >= 2, 3), got {X.shape}")
        if triads.shape != (X.shape[0], 3, 3):
            raise ValueError(f"beam {name!r}: triads must have shape {(X.shape[0], 3, 3)}, "
                             f"got {triads.shape}")
        if not isinstance(section, AbstractSection):
            raise ValueError(f"beam {name!r}: section must be a beamjax section, "
                             f"got {type(section).__name__}")
        self.name, self.X, self.triads, self.section = str(name), X, triads, section


class Support(eqx.Module):
    """Rigid support of some DOFs of one node: q[dofs] = load_factor · values (zero by default).

    ``at`` is (beam_name, local_node) with -1 for the beam's last node; ``dofs`` indices into
    (ux, uy, uz, rx, ry, rz).
    """

    at: tuple = eqx.field(static=True)
    dofs: tuple = eqx.field(static=True)
    values: jax.Array

    def __init__(self, at, dofs=tuple(range(6)), values=None):
        dofs = tuple(int(d) for d in dofs)
        if not dofs or any(d < 0 or d > 5 for d in dofs) or len(set(dofs)) != len(dofs):
            raise ValueError(f"support dofs {dofs} must be distinct indices in 0..5 ({', '.join(DOF_NAMES)})")
        self.at = (str(at[0]), int(at[1]))
        self.dofs = dofs
        self.values = (jnp.zeros(len(dofs)) if values is None
                       else jnp.asarray(values, float).reshape(len(dofs)))


class Load(eqx.Module):
    """One applied load (docs/formulation.md §6).

    Attributes:
        kind: "force" | "moment" (nodal, at ``at``) | "distributed_force" (per unit length on ``beam``).
        value: (3,) global components (dead) or material components (``follower=True``).
        at: (beam_name, local_node) for nodal loads.
        beam: beam name for distributed loads.
        follower: follower (rotates with the node) or dead.
        history: (H, 2) piecewise-linear factor [[t, factor], ...] or None (factor = t).
    """

    kind: str = eqx.field(static=True)
    value: jax.Array
    at: Optional[tuple] = eqx.field(static=True)
    beam: Optional[str] = eqx.field(static=True)
    follower: bool = eqx.field(static=True)
    history: Optional[jax.Array]

    def __init__(self, kind, value, at=None, beam=None, follower=False, history=None):
        if kind not in LOAD_KINDS:
            raise ValueError(f"load kind {kind!r} is not valid; choose one of {', '.join(LOAD_KINDS)}")
        if kind == "distributed_force":
            if beam is None:
                raise ValueError("a distributed_force needs beam=<name>")
            if follower:
                raise ValueError("a distributed_force is a dead load here: follower=True is not supported")
        elif at is None:
            raise ValueError(f"a {kind} load needs at=(beam, node)")
        self.kind = kind
        self.value = jnp.asarray(value, float).reshape(3)
        self.at = None if at is None else (str(at[0]), int(at[1]))
        self.beam = None if beam is None else str(beam)
        self.follower = bool(follower)
        if history is not None:
            history = jnp.asarray(history, float)
            if history.ndim != 2 or history.shape[1] != 2 or history.shape[0] < 1:
                raise ValueError(f"load history must have shape (H, 2), got {history.shape}")
        self.history = history


class JointSpec(eqx.Module):
    """A joint between two nodes, or between the ground and a node (docs/formulation.md §8).

    Attributes:
        kind: one of `beamjax.joints.JOINT_KINDS` ("hinge" with ``angle_history`` is driven).
        a: (beam_name, local_node) of node A, or None for the ground.
        b: (beam_name, local_node) of node B.
        axis, axis2: (3,) axes in the global frame at t = 0 (as the joint kind needs).
        angle_history: (H, 2) [[t, angle_rad], ...] of a driven hinge.
    """

    kind: str = eqx.field(static=True)
    a: Optional[tuple] = eqx.field(static=True)
    b: tuple = eqx.field(static=True)
    axis: Optional[jax.Array]
    axis2: Optional[jax.Array]
    angle_history: Optional[jax.Array]

    def __init__(self, kind, b, a=None, axis=None, axis2=None, angle_history=None):
        if kind not in _joints.JOINT_KINDS:
            raise ValueError(f"joint kind {kind!r} is not valid; "
                             f"choose one of {', '.join(_joints.JOINT_KINDS)}")
        self.kind = kind
        self.a = None if a is None else (str(a[0]), int(a[1]))
        self.b = (str(b[0]), int(b[1]))
        self.axis = None if axis is None else jnp.asarray(axis, float)
        self.axis2 = None if axis2 is None else jnp.asarray(axis2, float)
        self.angle_history = None if angle_history is None else jnp.asarray(angle_history, float)


def load_factor_of(history, t, ramp=True):
    """Factor of a load at ``t`` (docs/formulation.md §6): piecewise linear in ``history`` (H, 2) if given;
    otherwise ``t`` when ``ramp`` (statics: the load factor) and 1 when not (dynamics: constant)."""
    if history is None:
        return t if ramp else jnp.ones_like(t)
    return jnp.interp(t, history[:, 0], history[:, 1])


def _add_blocks(band, blocks, ids, w):
    """band[ids[e, a], ids[e, c]] += blocks[e, a, c] (scatter-add into band storage).

    blocks (m, k, k, b, b); ids static numpy (m, k)."""
    ids = np.asarray(ids)
    n, s, b, _ = band.shape
    rows, cols = ids[:, :, None], ids[:, None, :]
    flat = (rows * s + (w + cols - rows)).reshape(-1)
    return band.reshape(n * s, b, b).at[flat].add(blocks.reshape(-1, b, b)).reshape(band.shape)


# ----------------------------------------------------------------------------------------------
# The model
# ----------------------------------------------------------------------------------------------


class Model(eqx.Module):
    """A discretised structure of 2-node beam elements with joints (docs/formulation.md §4–8).

    Arrays (leaves): ``X`` (n, 3), ``triads`` (n, 3, 3), ``D`` (n_el, 9, 9) section matrices about
    the mass centre, ``m`` (n_el,) mass per length, ``J`` (n_el, 3, 3) rotary inertia per length
    (material frame), ``fixed`` (n, 6) bool, ``support_values`` (n, 6), the loads, ``gravity`` (3,),
    the joints and point masses.

    Unknowns are stored per *block* of 6: one block per node ([u, θ]) and one per joint (its
    multipliers λ, padded to 6 with identity rows). Each joint block comes right after the last
    node it couples (`beamjax.linalg`'s ordering rule), so the tangent is block-banded with
    half-bandwidth ``w`` (1 for beams without joints, 2 with the usual joints). A state ``z`` has
    shape (n_blocks, 6); `split` / `merge` convert to (q (n, 6), λ (n_joints, 6)). A scene without
    joints has ``n_blocks = n`` and carries no multipliers.

    Static: connectivity, block layout, ``beam_ranges`` ((name, first_node, n_nodes), ...),
    ``quadrature``, ``tangent`` and ``lumped_mass`` options.
    """

    X: jax.Array
    triads: jax.Array
    D: jax.Array
    m: jax.Array
    J: jax.Array
    fixed: jax.Array
    support_values: jax.Array
    loads: tuple
    load_nodes: tuple = eqx.field(static=True)  # global node (nodal loads) or beam index (distributed)
    gravity: Optional[jax.Array]
    joints: tuple
    joint_nodes: tuple = eqx.field(static=True)  # ((A or -1, B), ...)
    point_masses: tuple
    point_mass_nodes: tuple = eqx.field(static=True)
    connectivity: FrozenArray = eqx.field(static=True)
    element_beam: FrozenArray = eqx.field(static=True)
    node_block: FrozenArray = eqx.field(static=True)
    joint_block: FrozenArray = eqx.field(static=True)
    w: int = eqx.field(static=True)
    beam_ranges: tuple = eqx.field(static=True)
    quadrature: str = eqx.field(static=True)
    tangent: str = eqx.field(static=True)
    lumped_mass: bool = eqx.field(static=True)

    # -- sizes and layout ------------------------------------------------------------------------

    @property
    def n_nodes(self) -> int:
        return self.X.shape[0]

    @property
    def n_elements(self) -> int:
        return self.connectivity.array.shape[0]

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def n_blocks(self) -> int:
        return self.n_nodes + self.n_joints

    def split(self, z):
        """z (..., n_blocks, 6) -> (q (..., n, 6), λ (..., n_joints, 6))."""
        return z[..., self.node_block.array, :], z[..., self.joint_block.array, :]

    def merge(self, q, lam=None):
        """(q (n, 6), λ (n_joints, 6)) -> z (n_blocks, 6)."""
        z = jnp.zeros((self.n_blocks, 6), q.dtype).at[self.node_block.array].set(q)
        if self.n_joints:
            z = z.at[self.joint_block.array].set(
                jnp.zeros((self.n_joints, 6), q.dtype) if lam is None else lam)
        return z

    @property
    def block_fixed(self):
        """(n_blocks, 6) bool: supported DOFs in block layout."""
        return self.merge(self.fixed.astype(jnp.float32)) > 0.5

    @property
    def block_is_joint(self):
        """(n_blocks,) numpy bool: which blocks hold multipliers."""
        out = np.zeros(self.n_blocks, bool)
        out[self.joint_block.array] = True
        return out

    def astype(self, dtype):
        """A copy with every floating-point array cast to ``dtype`` (e.g. ``jnp.float32``)."""
        def cast(x):
            if eqx.is_array(x) and jnp.issubdtype(x.dtype, jnp.floating):
                return x.astype(dtype)
            return x

        return jax.tree_util.tree_map(cast, self)

    def beam_range(self, name):
        """(first_node, n_nodes) of beam ``name``."""
        for b, first, n in self.beam_ranges:
            if b == name:
                return first, n
        raise KeyError(f"no beam named {name!r}; beams: {[b for b, _, _ in self.beam_ranges]}")

    # -- element data ------------------------------------------------------------------------

    def _element_data(self, q):
        c = self.connectivity.array
        return self.X[c], self.triads[c], q[c].reshape(-1, 12)

    def element_lengths(self):
        c = self.connectivity.array
        return jnp.linalg.norm(self.X[c[:, 1]] - self.X[c[:, 0]], axis=-1)

    def _scatter_elements(self, r_e):
        """Per-element node values (n_el, 2 k) or (n_el, 2, k), summed at the nodes: (n, k)."""
        c = self.connectivity.array
        r_e = r_e.reshape(r_e.shape[0], 2, -1)
        out = jnp.zeros((self.n_nodes, r_e.shape[-1]), r_e.dtype)
        return out.at[c[:, 0]].add(r_e[:, 0]).at[c[:, 1]].add(r_e[:, 1])

    def _element_block_ids(self):
        return self.node_block.array[self.connectivity.array]

    # -- energies ------------------------------------------------------------------------------

    def strain_energy(self, q):
        """Σ_e Π_e (F23), scalar. q: (n, 6)."""
        X_e, E_e, q_e = self._element_data(q)
        energy = jax.vmap(lambda x, e, qq, d: _element.element_energy(x, e, qq, d, self.quadrature))
        return jnp.sum(energy(X_e, E_e, q_e, self.D))

    def load_potential(self, q, t, ramp=True):
        """Potential of gravity and dead forces, −Σ f·u (scalar). Moments and follower loads are
        not included (they have no simple potential in the rotation-vector parametrisation)."""
        return -jnp.sum(self.dead_translational_forces(t, ramp) * q[:, :3])

    def kinetic_energy(self, q, v):
        """Kinetic energy (scalar) of the beams (docs/formulation.md §5 discretisation) and point masses."""
        X_e, E_e, q_e = self._element_data(q)
        v_e = v[self.connectivity.array].reshape(-1, 12)
        ke = jax.vmap(
            lambda x, e, qq, vv, m, J: _inertia.element_kinetic_energy(x, e, qq, vv, m, J, self.lumped_mass))
        total = jnp.sum(ke(X_e, E_e, q_e, v_e, self.m, self.J))
        for pm, node in zip(self.point_masses, self.point_mass_nodes):
            total = total + pm.kinetic_energy(q[node], v[node])
        return total

    # -- external forces -------------------------------------------------------------------------

    def nodal_masses(self):
        """(n,) translational mass lumped at the nodes (beams + point masses)."""
        me = 0.5 * self.m * self.element_lengths()
        mass = self._scatter_elements(jnp.stack([me, me], axis=1))[:, 0]
        for pm, node in zip(self.point_masses, self.point_mass_nodes):
            mass = mass.at[node].add(pm.mass)
        return mass

    def dead_translational_forces(self, t, ramp=True):
        """(n, 3) nodal forces of gravity, dead nodal and distributed forces at ``t``
        (docs/formulation.md §6).

        ``ramp``: statics (t is the load factor; loads without history scale with it) or dynamics
        (t is time; loads without history and gravity are constant)."""
        f = jnp.zeros((self.n_nodes, 3), self.X.dtype)
        ell = self.element_lengths()
        if self.gravity is not None:
            g = (t if ramp else 1.0) * self.gravity
            f = f + self.nodal_masses()[:, None] * g[None, :]
        eb = self.element_beam.array
        for load, where in zip(self.loads, self.load_nodes):
            val = load_factor_of(load.history, t, ramp) * load.value
            if load.kind == "distributed_force":
                fe = 0.5 * (jnp.asarray(eb == where, float) * ell)[:, None] * val[None, :]
                f = f + self._scatter_elements(jnp.stack([fe, fe], axis=1))
            elif load.kind == "force" and not load.follower:
                f = f.at[where].add(val)
        return f

    def _configuration_load(self, load, q_node, t, ramp):
        """(6,) generalized load of one moment or follower force on its node, q_node (6,) (F31)."""
        val = load_factor_of(load.history, t, ramp) * load.value
        theta = q_node[3:]
        zero = jnp.zeros(3, val.dtype)
        if load.kind == "force":  # follower force Λ F_mat
            return jnp.concatenate([exp_map(theta) @ val, zero])
        if load.follower:  # follower moment: Tᵀ M_mat
            return jnp.concatenate([zero, tangent(theta).T @ val])
        return jnp.concatenate([zero, tangent(theta) @ val])  # spatially fixed moment: T M

    def _configuration_loads(self):
        return [(ld, n) for ld, n in zip(self.loads, self.load_nodes)
                if ld.kind == "moment" or (ld.kind == "force" and ld.follower)]

    def external_forces(self, q, t, ramp=True):
        """(n, 6) generalized external forces at state q (n, 6) and ``t``."""
        f = jnp.zeros((self.n_nodes, 6), q.dtype).at[:, :3].set(self.dead_translational_forces(t, ramp))
        for load, node in self._configuration_loads():
            f = f.at[node].add(self._configuration_load(load, q[node], t, ramp))
        return f

    def internal_forces(self, q):
        """(n, 6) assembled internal force vector Σ r_e (F26)."""
        X_e, E_e, q_e = self._element_data(q)
        r = jax.vmap(lambda x, e, qq, d: _element.element_residual(x, e, qq, d, self.quadrature))(
            X_e, E_e, q_e, self.D)
        return self._scatter_elements(r)

    # -- the assembled system ---------------------------------------------------------------------

    def system(self, z, t, k=1.0, p=1.0, *, ramp=True, inertia=None, stiffness=True, full=True, matrix=True,
               parts=False):
        """Residual and block-banded iteration matrix of the whole model (F26–F29, F30, F35).

        Args:
            z: (n_blocks, 6) nodal states and joint multipliers (`merge`).
            t: load factor (``ramp=True``, statics) or time.
            k, p: augmented-Lagrangian scaling and penalty (docs/formulation.md §8).
            inertia: None (statics) or ``(v, a, beta_p, gamma_p)``: nodal velocities and
                accelerations (n, 6) and the generalized-α coefficients β', γ' of (F35).
            stiffness: include K_t (False: the mass matrix alone, for initial accelerations).
            full: full inertia tangents (closed form, of F30) and K_λ of the joints, or the paper's
                iteration matrix (iteration mass only, K_λ = 0).
            matrix: False: the residual alone (no tangent is computed; band is None), for the
                iterations of a modified Newton solve and its convergence checks.
            parts: also return the assembled external and inertia forces (n, 6) that enter r
                (the inertia forces None without ``inertia``), for convergence measures that
                would otherwise evaluate them again.

        Returns:
            r (n_blocks, 6): node rows f_ine + f_int − f_ext + Bᵀ(kλ + pΦ), joint rows kΦ (padded
            rows: λ itself); band (n_blocks, 2w+1, 6, 6) its iteration matrix (supports not yet
            applied, see `apply_supports`), or None; with ``parts``, then f_ext and f_ine.
        """
        q, lam = self.split(z)
        X_e, E_e, q_e = self._element_data(q)
        ids = self._element_block_ids()
        band = jnp.zeros((self.n_blocks, 2 * self.w + 1, 6, 6), q.dtype) if matrix else None
        if stiffness and matrix:
            r_e, k_e = jax.vmap(
                lambda x, e, qq, d: _element.element_residual_and_tangent(
                    x, e, qq, d, self.quadrature, self.tangent)
            )(X_e, E_e, q_e, self.D)
            band = _add_blocks(band, k_e.reshape(-1, 2, 6, 2, 6).transpose(0, 1, 3, 2, 4), ids, self.w)
        else:
            r_e = jax.vmap(lambda x, e, qq, d: _element.element_residual(x, e, qq, d, self.quadrature))(
                X_e, E_e, q_e, self.D)
        f_ext = self.external_forces(q, t, ramp)
        r = self._scatter_elements(r_e) - f_ext
        f_ine = None
        if stiffness and matrix:
            for load, node in self._configuration_loads():
                K = -jax.jacfwd(lambda qn: self._configuration_load(load, qn, t, ramp))(q[node])
                band = band.at[self.node_block.array[node], self.w].add(K)
        if inertia is not None:
            v, a, bp, gp = inertia
            c = self.connectivity.array
            v_e, a_e = v[c].reshape(-1, 12), a[c].reshape(-1, 12)
            lm = self.lumped_mass
            f_e = jax.vmap(
                lambda x, e, qq, vv, aa, m, J: _inertia.element_inertia_force(x, e, qq, vv, aa, m, J, lm)
            )(X_e, E_e, q_e, v_e, a_e, self.m, self.J)
            if matrix:
                if full:
                    Kq, Cv, Ma = jax.vmap(
                        lambda x, e, qq, vv, aa, m, J: _inertia.element_inertia_tangents(
                            x, e, qq, vv, aa, m, J, lm)
                    )(X_e, E_e, q_e, v_e, a_e, self.m, self.J)
                    S = bp * Ma + gp * Cv + (Kq if stiffness else 0.0)
                else:
                    S = bp * jax.vmap(
                        lambda x, e, qq, m, J: _inertia.element_iteration_mass(x, e, qq, m, J, lm)
                    )(X_e, E_e, q_e, self.m, self.J)
                band = _add_blocks(band, S.reshape(-1, 2, 6, 2, 6).transpose(0, 1, 3, 2, 4), ids, self.w)
            f_ine = self._scatter_elements(f_e)
            for pm, node in zip(self.point_masses, self.point_mass_nodes):
                f_ine = f_ine.at[node].add(pm.inertia_force(q[node], v[node], a[node]))
                if not matrix:
                    continue
                if full:
                    Kq, Cv, Ma = pm.inertia_tangents(q[node], v[node], a[node])
                    Sp = bp * Ma + gp * Cv + (Kq if stiffness else 0.0)
                else:
                    Sp = bp * pm.iteration_mass(q[node])
                band = band.at[self.node_block.array[node], self.w].add(Sp)
            r = r + f_ine
        r_lam = jnp.zeros((self.n_joints, 6), q.dtype)
        terms = self._joint_terms(q, lam, t, k, p, full and matrix)
        for j, (joint, (na, nb)) in enumerate(zip(self.joints, self.joint_nodes)):
            nc = joint.n_constraints
            force, Kj, eq, B = terms[j]
            if not stiffness:
                Kj = jnp.zeros_like(Kj)
            if na >= 0:
                r = r.at[na].add(force[:6])
            r = r.at[nb].add(force[6:])
            r_lam = r_lam.at[j].set(jnp.concatenate([eq, lam[j, nc:]]))
            if not matrix:
                continue
            kB = jnp.zeros((6, 12), q.dtype).at[:nc].set(k * B)
            pad = jnp.diag(jnp.concatenate([jnp.zeros(nc, q.dtype), jnp.ones(6 - nc, q.dtype)]))
            big = jnp.block([[Kj, kB.T], [kB, pad]])  # (18, 18): [A, B, λ]
            blocks = big.reshape(3, 6, 3, 6).transpose(0, 2, 1, 3)
            jb = self.joint_block.array[j]
            if na >= 0:
                blk_ids = np.array([[self.node_block.array[na], self.node_block.array[nb], jb]])
                band = _add_blocks(band, blocks[None], blk_ids, self.w)
            else:
                blk_ids = np.array([[self.node_block.array[nb], jb]])
                band = _add_blocks(band, blocks[1:, 1:][None], blk_ids, self.w)
        if parts:
            return self.merge(r, r_lam), band, f_ext, f_ine
        return self.merge(r, r_lam), band

    def _joint_terms(self, q, lam, t, k, p, full):
        """Per joint ``(force, K, equation, B)`` of `augmented_lagrangian_terms`, computed with one
        ``vmap`` per group of joints of the same type and data shapes (so a chain of N hinges
        costs one traced joint kernel, not N). A grounded joint joins its group as its
        ungrounded twin with node A at the joint point (XA = XB) and qA = 0, which has the same
        Φ and the same node-B rows of B, K and the force (its node-A parts are not assembled)."""
        groups = {}
        for j, joint in enumerate(self.joints):
            twin = joint
            if joint.grounded:
                twin = copy.copy(joint)
                object.__setattr__(twin, "grounded", False)
                object.__setattr__(twin, "XA", joint.XB)
            leaves, tree = jax.tree_util.tree_flatten(twin)
            key = (type(joint), tree, tuple(jnp.shape(x) for x in leaves))
            groups.setdefault(key, []).append((j, twin))
        out = [None] * self.n_joints
        for members in groups.values():
            idx = [j for j, _ in members]
            stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]),
                                             *[tw for _, tw in members])
            nc = members[0][1].n_constraints
            qA = jnp.stack([jnp.zeros(6, q.dtype) if self.joint_nodes[j][0] < 0 else q[self.joint_nodes[j][0]]
                            for j in idx])
            qB = jnp.stack([q[self.joint_nodes[j][1]] for j in idx])
            lam_g = jnp.stack([lam[j, :nc] for j in idx])
            res = jax.vmap(
                lambda jt, a, b, l: _joints.augmented_lagrangian_terms(jt, a, b, t, l, k, p, full=full)
            )(stacked, qA, qB, lam_g)
            for i, j in enumerate(idx):
                force, Kj, eq, B = (x[i] for x in res)
                if self.joints[j].grounded:  # the ground has no DOFs: zero the node-A parts
                    force = force.at[:6].set(0.0)
                    Kj = Kj.at[:6, :].set(0.0).at[:, :6].set(0.0)
                    B = B.at[:, :6].set(0.0)
                out[j] = (force, Kj, eq, B)
        return out

    def mass_band(self, q):
        """(n_blocks, 2w+1, 6, 6) iteration mass at state q (n, 6): consistent (or lumped)
        translational mass and the rotational TᵀJT at the nodes (docs/formulation.md §5), point masses;
        zero in the joint blocks and at supported DOFs."""
        X_e, E_e, q_e = self._element_data(q)
        lm = self.lumped_mass
        M_e = jax.vmap(lambda x, e, qq, m, J: _inertia.element_iteration_mass(x, e, qq, m, J, lm))(
            X_e, E_e, q_e, self.m, self.J)
        band = jnp.zeros((self.n_blocks, 2 * self.w + 1, 6, 6), q.dtype)
        band = _add_blocks(band, M_e.reshape(-1, 2, 6, 2, 6).transpose(0, 1, 3, 2, 4),
                           self._element_block_ids(), self.w)
        for pm, node in zip(self.point_masses, self.point_mass_nodes):
            band = band.at[self.node_block.array[node], self.w].add(pm.iteration_mass(q[node]))
        n, w = self.n_blocks, self.w
        free = (~self.block_fixed).astype(band.dtype)
        j_of = np.clip(np.arange(n)[:, None] + np.arange(-w, w + 1)[None, :], 0, n - 1)
        return band * free[:, None, :, None] * free[j_of][:, :, None, :]

    def apply_supports(self, r, band, z, target):
        """Eliminate supported DOFs: residual rows → z − target (so Newton sets them), tangent rows
        and columns → identity. r, z, target (n_blocks, 6); returns (r, band) (band None: None)."""
        fixed = self.block_fixed
        r = jnp.where(fixed, z - target, r)
        if band is None:
            return r, None
        n, w = self.n_blocks, self.w
        free = (~fixed).astype(band.dtype)
        j_of = np.clip(np.arange(n)[:, None] + np.arange(-w, w + 1)[None, :], 0, n - 1)
        band = band * free[:, None, :, None] * free[j_of][:, :, None, :]
        return r, band.at[:, w].add(jnp.eye(6, dtype=band.dtype)[None] * fixed[:, :, None])

    def support_target(self, factor):
        """(n_blocks, 6) prescribed values of the supported DOFs (``factor`` · values)."""
        return self.merge(factor * self.support_values)

    def residual(self, q, t):
        """(n, 6) out-of-balance force f_int − f_ext of a model without joints (statics)."""
        return self.internal_forces(q) - self.external_forces(q, t)

    def reactions(self, q, t):
        """(n, 6) reaction forces at supported DOFs (zero elsewhere), statics without joints."""
        return jnp.where(self.fixed, self.residual(q, t), 0.0)

    def joint_forces(self, lam, k):
        """Constraint forces kλ of every joint: tuple of (n_c,) arrays (scene order)."""
        return tuple(k * lam[j, : jt.n_constraints] for j, jt in enumerate(self.joints))

    def translational_stiffness_scale(self):
        """Mean |diag| of K_t over the translational DOFs (force/length): the scaling of §8.

        The diagonal of the assembled element stiffness at the reference state (there
        K_t = k_M; `beamjax.element.reference_translational_stiffness`), nodes summed over their
        elements; joints, loads and inertia do not enter (the scale is a property of the
        structure)."""
        c = self.connectivity.array
        diag = jax.vmap(lambda x, e, d: _element.reference_translational_stiffness(x, e, d, self.quadrature))(
            self.X[c], self.triads[c], self.D)  # (n_el, 2, 3)
        return jnp.mean(jnp.abs(self._scatter_elements(diag)))


# ----------------------------------------------------------------------------------------------
# The constrained system: the Newton function of statics and of a time step
# ----------------------------------------------------------------------------------------------


def model_length(model):
    """A length scale of the model: its largest reference coordinate plus its longest element."""
    return jnp.max(jnp.abs(model.X)) + jnp.max(model.element_lengths())


def reference_norm(model, r, f_ext, f_ine=None):
    """‖f_ext‖ + ‖reactions‖ (+ ‖f_ine‖) over the nodes, with an absolute floor (eps · max|𝔻|).

    ``r`` (n_blocks, 6) is the unsupported residual, whose supported rows are the reactions;
    ``f_ext``, ``f_ine`` (n, 6) the external and inertia forces assembled in it."""
    fixed = model.fixed
    r_nodes, _ = model.split(r)
    ext = jnp.linalg.norm(jnp.where(fixed, 0.0, f_ext))
    reac = jnp.linalg.norm(jnp.where(fixed, r_nodes, 0.0))
    ine = 0.0 if f_ine is None else jnp.linalg.norm(f_ine)
    floor = jnp.finfo(r.dtype).eps * jnp.max(jnp.abs(model.D))
    return jnp.maximum(ext + reac + ine, floor)


def constrained_system(model, z, t, k, p, target, length, *, ramp=True, inertia=None, full=True, matrix=True):
    """The Newton function of statics and of one generalized-α step.

    Returns (r, band, ref, scale): the residual and its iteration matrix with the supports
    applied (band None when ``matrix`` is False: the residual alone), the reference norm ref, and
    the row weights of the *measured* residual, ``scale`` (n_blocks,): 1 on node rows, ref / (k ·
    length) on joint rows, so that one relative residual ‖r · scale‖ / ref measures both the
    force balance (‖R‖ / ref) and the constraint violation (‖Φ‖ / length). The weights are a
    measure only: the linear solves use r and band as they are (whose joint rows kΦ, kB are
    scaled like the node rows by k), so factors of an earlier iterate stay valid for a modified
    Newton step however ref changes."""
    r, band, f_ext, f_ine = model.system(z, t, k, p, ramp=ramp, inertia=inertia, full=full, matrix=matrix,
                                         parts=True)
    # a measure and a row weighting, not part of the equations (the root does not depend on them):
    # no derivative (the norm of a zero reaction vector would give 0/0 in implicit derivatives)
    ref = jax.lax.stop_gradient(reference_norm(model, r, f_ext, f_ine))
    r, band = model.apply_supports(r, band, z, target)
    if model.n_joints:
        scale = jnp.where(jnp.asarray(model.block_is_joint), ref / (k * length), 1.0)
    else:
        scale = jnp.ones(model.n_blocks, r.dtype)
    return r, band, ref, scale


# ----------------------------------------------------------------------------------------------
# Building
# ----------------------------------------------------------------------------------------------


def _resolve_node(at, ranges, what):
    beam, local = at
    for name, first, n in ranges:
        if name == beam:
            if not -n <= local < n:
                raise ValueError(f"{what}: node {local} of beam {beam!r} is out of range; "
                                 f"valid: 0..{n - 1} or -1")
            return first + (local % n)
    raise ValueError(f"{what}: unknown beam {beam!r}; beams: {[r[0] for r in ranges]}")


def _block_layout(n_nodes, joint_nodes):
    """Node and joint block positions: each joint block right after the last node it couples."""
    after = {}
    for j, (a, b) in enumerate(joint_nodes):
        after.setdefault(max(a, b), []).append(j)
    node_block, joint_block, pos = np.zeros(n_nodes, np.int32), np.zeros(len(joint_nodes), np.int32), 0
    for i in range(n_nodes):
        node_block[i] = pos
        pos += 1
        for j in after.get(i, []):
            joint_block[j] = pos
            pos += 1
    return node_block, joint_block


def build_model(
    beams: Sequence[BeamGeometry],
    supports: Sequence[Support] = (),
    loads: Sequence[Load] = (),
    gravity=None,
    joints: Sequence[JointSpec] = (),
    point_masses: Sequence = (),
    *,
    quadrature: str = "reduced",
    tangent: str = "analytic",
    lumped_mass: bool = False,
) -> Model:
    """Assemble beams, supports, loads, joints and point masses into a `Model`.

    Nodes are numbered beam after beam; joint multiplier blocks follow the last node they couple.
    Each beam's section gives 𝔻 (9,9), m and J for all its elements, computed here so that
    gradients flow from section inputs (ply angles, thicknesses, dimensions) into the model.

    Args:
        beams: the beams, each a `BeamGeometry` (names must be unique).
        supports: `Support`s; ``at=(beam, local_node)``.
        loads: `Load`s.
        gravity: optional (3,) acceleration of gravity.
        joints: `JointSpec`s.
        point_masses: `beamjax.inertia.PointMass`es.
        quadrature: "reduced" (one Gauss point, the paper's) or "full" (two points).
        tangent: "analytic" (k_M + k_G of F26–F29) or "jacfwd".
        lumped_mass: lumped (True) or consistent (False) translational mass.
    """
    if quadrature not in ("reduced", "full"):
        raise ValueError(f"quadrature {quadrature!r} is not valid; choose 'reduced' or 'full'")
    if tangent not in ("analytic", "jacfwd"):
        raise ValueError(f"tangent {tangent!r} is not valid; choose 'analytic' or 'jacfwd'")
    if not beams:
        raise ValueError("a model needs at least one beam")
    names = [b.name for b in beams]
    if len(set(names)) != len(names):
        raise ValueError(f"beam names must be unique, got {names}")
    ranges, first = [], 0
    X, triads, conn, D, m, J, eb = [], [], [], [], [], [], []
    for ib, b in enumerate(beams):
        n = b.X.shape[0]
        ranges.append((b.name, first, n))
        X.append(b.X)
        triads.append(b.triads)
        conn.append(np.stack([np.arange(first, first + n - 1), np.arange(first + 1, first + n)], axis=1))
        mass, inertia = b.section.mass()
        D.append(jnp.broadcast_to(b.section.stiffness(), (n - 1, 9, 9)))
        m.append(jnp.broadcast_to(mass, (n - 1,)))
        J.append(jnp.broadcast_to(inertia, (n - 1, 3, 3)))
        eb.append(np.full(n - 1, ib))
        first += n
    ranges = tuple(ranges)
    n_nodes = first
    X, triads = jnp.concatenate(X), jnp.concatenate(triads)
    fixed = np.zeros((n_nodes, 6), bool)
    values = jnp.zeros((n_nodes, 6))
    for s in supports:
        node = _resolve_node(s.at, ranges, "support")
        fixed[node, list(s.dofs)] = True
        values = values.at[node, jnp.asarray(s.dofs)].set(s.values)
    load_nodes = []
    for ld in loads:
        if ld.kind == "distributed_force":
            if ld.beam not in names:
                raise ValueError(f"distributed_force: unknown beam {ld.beam!r}; beams: {names}")
            load_nodes.append(names.index(ld.beam))
        else:
            load_nodes.append(_resolve_node(ld.at, ranges, f"{ld.kind} load"))
    joint_objs, joint_nodes = [], []
    for i, js in enumerate(joints):
        nb = _resolve_node(js.b, ranges, f"joint {i}: b")
        na = -1 if js.a is None else _resolve_node(js.a, ranges, f"joint {i}: a")
        if na == nb:
            raise ValueError(f"joint {i}: a and b are the same node")
        joint_objs.append(_joints.make_joint(
            js.kind, None if na < 0 else X[na], X[nb], None if na < 0 else triads[na], triads[nb],
            axis=js.axis, axis2=js.axis2, angle_history=js.angle_history, grounded=na < 0))
        joint_nodes.append((na, nb))
    pm_nodes = tuple(_resolve_node(pm.at, ranges, "point mass") for pm in point_masses)
    node_block, joint_block = _block_layout(n_nodes, joint_nodes)
    c = np.concatenate(conn).astype(np.int32)
    ids = [node_block[c]]
    for j, (na, nb) in enumerate(joint_nodes):
        ids.append(np.array([[node_block[nb], joint_block[j]] + ([node_block[na]] if na >= 0 else [])]))
    w = max(1, _linalg.bandwidth(node_block[c]), *[int(i.max() - i.min()) for i in ids[1:]])
    if gravity is not None:
        gravity = jnp.asarray(gravity, float).reshape(3)
    return Model(
        X=X, triads=triads, D=jnp.concatenate(D), m=jnp.concatenate(m), J=jnp.concatenate(J),
        fixed=jnp.asarray(fixed), support_values=values,
        loads=tuple(loads), load_nodes=tuple(load_nodes), gravity=gravity,
        joints=tuple(joint_objs), joint_nodes=tuple(joint_nodes),
        point_masses=tuple(point_masses), point_mass_nodes=pm_nodes,
        connectivity=FrozenArray(c), element_beam=FrozenArray(np.concatenate(eb).astype(np.int32)),
        node_block=FrozenArray(node_block), joint_block=FrozenArray(joint_block), w=int(w),
        beam_ranges=ranges, quadrature=quadrature, tangent=tangent, lumped_mass=bool(lumped_mass),
    )
