"""The Newton core (`beamjax.solvers.newton`): full and modified Newton on a banded test problem.

The problem: a chain of n_blocks blocks of 6 unknowns with a block-tridiagonal SPD matrix A and a
cubic stiffening, r(q) = A q + c q³ − f (its Jacobian A + 3c diag(q²) is block tridiagonal). Its
root is found by both methods to the tolerance; what differs is how often the Jacobian is
evaluated and factored.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from beamjax import linalg
from beamjax.solvers.newton import FLOOR_MARGIN, newton_solve
from beamjax.solvers.status import RESULTS

N_BLOCKS, B, W = 8, 6, 1


def _problem(c=0.5, load=1.0, seed=0):
    rng = np.random.default_rng(seed)
    n = N_BLOCKS * B
    A = np.zeros((n, n))
    for i in range(N_BLOCKS):
        for j in range(max(0, i - 1), min(N_BLOCKS, i + 2)):
            A[i * B:(i + 1) * B, j * B:(j + 1) * B] = rng.normal(size=(B, B)) * (0.3 if i != j else 1.0)
    A = (A + A.T) / 2 + n * np.eye(n)  # symmetric, diagonally dominant
    A = np.where(np.abs(np.arange(n)[:, None] // B - np.arange(n)[None, :] // B) <= 1, A, 0.0)
    f = load * rng.normal(size=(N_BLOCKS, B)) * n
    A, f = jnp.asarray(A), jnp.asarray(f)

    def r_of(q):
        return (A @ q.reshape(-1)).reshape(q.shape) + c * q**3 - f

    def fn(q, matrix):
        band = linalg.band_from_dense(A + 3 * c * jnp.diag(q.reshape(-1) ** 2), B, W) if matrix else None
        return r_of(q), band, jnp.linalg.norm(f), jnp.ones(N_BLOCKS)

    return fn, r_of, f


def _solve(fn, q0, tolerance=1e-12, **kw):
    return jax.jit(lambda q: newton_solve(fn, q, bandwidth=W, tolerance=tolerance, max_iterations=30,
                                          line_search=0, **kw))(q0)


def _noisy(fn, level):
    """``fn`` with a round-off-like floor: a deterministic pseudo-random function of the bits of q
    of relative size ``level`` added to the residual (no iterate can take it below that)."""

    def noisy(q, matrix):
        r, band, ref, scale = fn(q, matrix)
        bits = jax.lax.bitcast_convert_type(q, jnp.uint64)
        bits = (bits ^ (bits >> 29)) * jnp.uint64(0xBF58476D1CE4E5B9)  # a hash of the iterate's bits
        u = ((bits >> 11) & jnp.uint64(0xFFFFF)).astype(q.dtype) / 2.0**19 - 1.0  # in [-1, 1)
        return r + level * ref / np.sqrt(q.size) * u, band, ref, scale

    return noisy


def test_full_and_modified_find_the_same_root():
    fn, r_of, f = _problem()
    q0 = jnp.zeros((N_BLOCKS, B))
    full = _solve(fn, q0)
    mod = _solve(fn, q0, method="modified")
    for res in (full, mod):
        assert bool(res.converged)
        assert float(jnp.linalg.norm(r_of(res.q)) / jnp.linalg.norm(f)) <= 1e-12
    np.testing.assert_allclose(mod.q, full.q, rtol=0, atol=1e-12 * float(jnp.abs(full.q).max()))
    # full Newton: one factorization per iteration (the converged iterate needs none); quadratic
    assert int(full.factorizations) == int(full.iterations)
    hist = np.asarray(full.history)[: int(full.iterations) + 1]
    assert hist[-1] < 1e-3 * hist[-2] ** 1.5 or hist[-1] < 1e-14
    # modified: fewer factorizations, more (cheap) iterations
    assert int(mod.factorizations) < int(full.factorizations)
    assert int(mod.iterations) > int(full.iterations)
    print(f"\nfull: {int(full.iterations)} iterations / {int(full.factorizations)} factorizations; "
          f"modified: {int(mod.iterations)} / {int(mod.factorizations)}")


def test_modified_reuses_factors_of_an_earlier_solve():
    """The factors of the solve at one load, passed to the solve at a nearby load, need no new
    factorization ("time steps" of a slowly changing problem); full Newton ignores them."""
    fn, r_of, f = _problem(load=1.0)
    first = _solve(fn, jnp.zeros((N_BLOCKS, B)), method="modified")
    fn2, r_of2, f2 = _problem(load=1.01)
    again = _solve(fn2, first.q, method="modified", factors=first.factors, factored=True,
                   refactor_after=10)
    assert bool(again.converged) and int(again.factorizations) == 0 and int(again.iterations) >= 1
    assert float(jnp.linalg.norm(r_of2(again.q)) / jnp.linalg.norm(f2)) <= 1e-12
    full = _solve(fn2, first.q, factors=first.factors, factored=True)
    assert int(full.factorizations) == int(full.iterations) >= 1


def test_modified_refactors_when_kept_factors_are_bad():
    """Factors of a wrong matrix (−A: every direction raises the residual) are rejected at the
    first trial; the solve factors at the iterate and converges like full Newton from there."""
    fn, r_of, f = _problem()
    q0 = jnp.zeros((N_BLOCKS, B))
    bad = linalg.band_factor(-fn(q0, True)[1])
    res = _solve(fn, q0, method="modified", factors=bad, factored=True)
    assert bool(res.converged) and int(res.factorizations) >= 1
    assert float(jnp.linalg.norm(r_of(res.q)) / jnp.linalg.norm(f)) <= 1e-12
    # not factored: the kept factors are not used at all
    res2 = _solve(fn, q0, method="modified", factors=bad, factored=False)
    assert bool(res2.converged) and int(res2.factorizations) >= 1


def test_batched_modified_newton_factors_in_lockstep_only_when_asked():
    """Under vmap the factorization stays a conditional (it runs in the passes where some design
    asks for it, not in every pass as a select of both branches would) and the designs refactor
    together: a design that needed none alone takes the fresh factors when another design asks.
    Each design converges to the root of its own problem, equal to its single solve."""
    problems = [_problem(load=load) for load in (1.0, 1.01, 1.02)]
    first = _solve(problems[0][0], jnp.zeros((N_BLOCKS, B)), method="modified")
    bad = linalg.band_factor(-problems[0][0](first.q, True)[1])
    loads = jnp.asarray([1.0, 1.01, 1.02])

    def fn(q, matrix, load):  # the three problems as one function of the load
        r, band, ref, scale = problems[0][0](q, matrix)
        return r - (load - 1.0) * problems[0][2], band, ref * load, scale

    def one(load, factors):
        return newton_solve(lambda q, m: fn(q, m, load), first.q, bandwidth=W, tolerance=1e-12,
                            max_iterations=30, line_search=0, method="modified", refactor_after=10,
                            factors=factors, factored=True)

    good = first.factors
    factors = jax.tree_util.tree_map(lambda g, b_: jnp.stack([g, g, b_]), good, bad)
    batched = jax.jit(jax.vmap(one))
    jaxpr = str(jax.make_jaxpr(jax.vmap(one))(loads, factors))
    assert jaxpr.count("cond[") >= 2  # the factorization and the kept-factor direction
    out = batched(loads, factors)
    singles = [jax.jit(one)(loads[k], jax.tree_util.tree_map(lambda a: a[k], factors)) for k in range(3)]
    for k, single in enumerate(singles):
        assert bool(out.converged[k]) and bool(single.converged)
        r = fn(out.q[k], False, loads[k])[0]
        assert float(jnp.linalg.norm(r) / (loads[k] * jnp.linalg.norm(problems[0][2]))) <= 1e-12
        np.testing.assert_allclose(out.q[k], single.q, rtol=0, atol=1e-11 * float(jnp.abs(single.q).max()))
    # alone: the root needs no factorization, the good factors none, the bad ones one
    # alone: at the root no factorization, the good factors none, the bad ones are rejected and
    # the solve goes on as full Newton
    assert [int(s.factorizations) for s in singles] == [0, 0, 3]
    # together: the first and third as alone; the second, still iterating when the third asks,
    # refactors with it, and converges in fewer iterations than with its kept factors
    assert int(out.factorizations[0]) == 0 and int(out.factorizations[2]) == 3
    assert int(out.factorizations[1]) >= 1 and int(out.iterations[1]) < int(singles[1].iterations)


@pytest.mark.parametrize("method", ["full", "modified"])
def test_a_proven_round_off_floor_is_handed_on(method):
    """A residual with a floor above the tolerance: the first solve proves the floor (a stall at
    round-off) and reports it; a solve of a nearby problem that is handed that floor stops at it
    (status roundoff) with fewer iterations than one that must prove it again, and as close to the
    exact root."""
    level = 1e-13
    fn, r_of, f = _problem()
    first = _solve(_noisy(fn, level), jnp.zeros((N_BLOCKS, B)), tolerance=1e-16, method=method)
    measured_floor = level * float(jnp.linalg.norm(f))  # ‖noise‖ ≈ level ‖f‖ / √3 < this
    assert bool(first.status == RESULTS.roundoff)
    assert 0.05 * measured_floor <= float(first.floor) <= measured_floor
    fn2, r_of2, f2 = _problem(load=1.01)
    exact = _solve(fn2, first.q)  # noise-free root
    again = _solve(_noisy(fn2, level), first.q, tolerance=1e-16, method=method)
    handed = _solve(_noisy(fn2, level), first.q, tolerance=1e-16, method=method, floor=first.floor)
    assert bool(again.status == RESULTS.roundoff) and bool(handed.status == RESULTS.roundoff)
    assert int(handed.iterations) < int(again.iterations)
    assert float(handed.floor) == float(first.floor)  # not proven again
    assert float(handed.residual) * float(jnp.linalg.norm(f2)) <= FLOOR_MARGIN * float(first.floor)
    err = [float(jnp.abs(r.q - exact.q).max() / jnp.abs(exact.q).max()) for r in (again, handed)]
    assert err[1] <= 1e-12 and err[1] <= 10 * err[0] + 1e-14
    print(f"\n{method}: floor {float(first.floor):.2e} (noise {measured_floor:.2e}); iterations to the floor "
          f"{int(again.iterations)} proving it, {int(handed.iterations)} handed it; root errors {err}")


def test_failure_is_reported():
    fn, _, _ = _problem(c=5.0, load=50.0)
    res = jax.jit(lambda q: newton_solve(fn, q, bandwidth=W, tolerance=1e-12, max_iterations=2,
                                         line_search=0, method="modified"))(jnp.zeros((N_BLOCKS, B)))
    assert bool(res.status == RESULTS.max_iterations) and int(res.iterations) == 2
    assert not bool(res.converged) and res.message == "did not converge within max_iterations"
    assert RESULTS[RESULTS.successful] == "converged"


def test_invalid_options():
    fn, _, _ = _problem()
    q0 = jnp.zeros((N_BLOCKS, B))
    with pytest.raises(ValueError, match="newton = 'quasi'"):
        newton_solve(fn, q0, bandwidth=W, tolerance=1e-10, max_iterations=5, method="quasi")
    with pytest.raises(ValueError, match="refactor_after = 0"):
        newton_solve(fn, q0, bandwidth=W, tolerance=1e-10, max_iterations=5, method="modified",
                     refactor_after=0)


def test_dynamic_settings_name_the_newton_key():
    from beamjax.solvers.dynamic import DynamicSettings

    with pytest.raises(ValueError,
                       match="analysis.newton = 'quasi' is invalid; choose one of full, modified"):
        DynamicSettings(t_end=1.0, dt=1e-3, newton="quasi")
    with pytest.raises(ValueError, match="analysis.refactor_after = 0 is invalid"):
        DynamicSettings(t_end=1.0, dt=1e-3, refactor_after=0)


def test_status_vocabulary():
    """One enumeration with its messages; codes <-> items; the converged values come first."""
    from beamjax.solvers.status import ROUNDOFF, code, converged, from_code, message

    assert [int(code(getattr(RESULTS, n))) for n in ("successful", "roundoff")] == [0, ROUNDOFF]
    per_step = from_code(jnp.array([0, 1, 2, 4], jnp.int32))
    np.testing.assert_array_equal(np.asarray(converged(per_step)), [True, True, False, False])
    assert message(per_step) == "did not converge within max_iterations"  # the first failure
    assert message(from_code(jnp.array([0, 1], jnp.int32))) == "converged"
    assert jax.jit(lambda c: converged(from_code(c)))(jnp.int32(3)).dtype == bool
    batched = jax.vmap(lambda c: from_code(c))(jnp.array([0, 3], jnp.int32))
    assert bool((batched == from_code(jnp.array([0, 3], jnp.int32))).all())
