"""Cost of nonlinear statics against the number of elements (issue: statics benchmark).

Question: does a Newton iteration cost O(N), does compilation stay flat in N, what does the
jacfwd tangent cost against the analytic one, and what accuracy does float32 give?

Problem: the roll-up of a cantilever (h/L = 1e-2; 1e-3 for the precision study) into a full circle
by a tip moment M = 2πEI/L, 16 load steps. The tip error includes the Green–Lagrange material law's
own 0.3 k²h² (1.2e-3 at h/L = 1e-2). Prints a table and writes ``benchmarks/results/statics.json``.

Run: ``python benchmarks/statics.py [--max-n 2048] [--repeat 5]``.
"""

import argparse
import json
import pathlib
import platform
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import beamjax  # noqa: F401  (float64)
from beamjax import linalg
from beamjax.materials import Isotropic
from beamjax.model import BeamGeometry, Load, Support, build_model, polyline_nodes
from beamjax.sections import rectangle
from beamjax.solvers.static import StaticSettings, load_step, solve_static

OUT = pathlib.Path(__file__).parent / "results" / "statics.json"
# Slenderness of the cost-scaling runs. At h/L = 1e-3 the float64 residual floor of a 2048-element
# roll-up (axial round-off EA·eps·|u|/ℓ against a tip moment 2πEI/L) reaches ~1e-5 relative, the
# solver's limit for accepting a stall; h/L = 1e-2 keeps every N well inside it. The cost per
# iteration does not depend on h.
H_SCALING = 1e-2


def rollup_model(n, tangent="analytic", h=1e-3):
    L = 1.0
    sec = rectangle(width=h, height=h, material=Isotropic(E=1.0e7, nu=0.0, density=1.0))
    EI = float(sec.stiffness()[1, 1])
    X, triads = polyline_nodes([[0, 0, 0], [L, 0, 0]], n)
    beam = BeamGeometry("beam", X, triads, sec)
    load = Load("moment", [0, 2 * np.pi * EI / L, 0], at=("beam", -1))
    return build_model([beam], [Support(("beam", 0))], [load], tangent=tangent)


@eqx.filter_jit
def newton_iteration(model, q, t):
    """One Newton iteration: residual + tangent assembly, supports, O(N) factor + solve."""
    r, band = model.system(q, t)
    r, band = model.apply_supports(r, band, q, model.support_target(t))
    dq = linalg.band_solve(linalg.band_factor(band), r.reshape(-1))
    return q - dq.reshape(q.shape)


def timeit(f, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(f())
        best = min(best, time.perf_counter() - t0)
    return best


def tip_error(model, sol):
    x_tip = np.asarray(model.X[-1]) + np.asarray(sol.q[-1, -1, :3])
    return float(np.linalg.norm(x_tip))  # exact tip is back at the clamp (origin)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-n", type=int, default=2048)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    settings = StaticSettings(steps=16, max_iterations=30)
    rows = []
    ns = [n for n in (8, 32, 128, 256, 512, 1024, 2048) if n <= args.max_n]
    for n in ns:
        row = {"n_elements": n}
        for tangent in ("analytic", "jacfwd"):
            model = rollup_model(n, tangent, h=H_SCALING)
            q = jnp.zeros((model.n_nodes, 6)).at[:, 3:].set(1e-3)
            t0 = time.perf_counter()
            jax.block_until_ready(newton_iteration(model, q, 0.5))
            first = time.perf_counter() - t0
            per_it = timeit(lambda: newton_iteration(model, q, 0.5), args.repeat)
            row[f"iteration_s_{tangent}"] = per_it
            row[f"iteration_compile_s_{tangent}"] = first - per_it
        model = rollup_model(n, h=H_SCALING)
        # compile time of the load step (first call minus a second call of the same step)
        q0 = jnp.zeros((model.n_nodes, 6))
        t0 = time.perf_counter()
        one = jnp.asarray(1.0, model.X.dtype)
        jax.block_until_ready(load_step(model, q0, jnp.asarray(1 / 16, model.X.dtype), one, settings).q)
        first = time.perf_counter() - t0
        again = timeit(lambda: load_step(model, q0, jnp.asarray(1 / 16, model.X.dtype), one, settings).q, 2)
        row["load_step_compile_s"] = first - again
        t0 = time.perf_counter()
        sol = solve_static(model, settings)
        row["solve_s"] = time.perf_counter() - t0
        row["iterations"] = int(sol.iterations.sum())
        row["status"] = sol.status
        row["tip_error_over_L"] = tip_error(model, sol)
        rows.append(row)
        print(
            f"N={n:5d}  iter {row['iteration_s_analytic'] * 1e3:8.3f} ms"
            f" (jacfwd {row['iteration_s_jacfwd'] * 1e3:8.3f} ms)"
            f"  solve {row['solve_s']:7.3f} s ({row['iterations']} it)"
            f"  step compile {row['load_step_compile_s']:.2f} s"
            f"  tip err/L {row['tip_error_over_L']:.2e}",
            flush=True,
        )
    # float32 vs float64 on the roll-up (64 elements)
    # float32 vs float64 on the 64-element roll-up, for two slendernesses: the tangent's condition
    # number grows like (L/h)^2, so float32 (eps 6e-8) runs out of digits for slender beams
    precision = {}
    for h in (1e-2, 1e-3):
        for name, dtype in (("float64", jnp.float64), ("float32", jnp.float32)):
            model = rollup_model(64, h=h).astype(dtype)
            sol = solve_static(model, StaticSettings(steps=16, max_iterations=30,
                                                     tolerance=1e-10 if name == "float64" else 1e-5))
            key = f"{name}_h{h:g}"
            precision[key] = {"status": sol.status, "tip_error_over_L": tip_error(model, sol),
                              "iterations": int(sol.iterations.sum()), "message": sol.message}
            print(f"roll-up N=64 h/L={h:g} {name}: {sol.status}, tip error / L = "
                  f"{precision[key]['tip_error_over_L']:.3e}, {precision[key]['iterations']} iterations")
    summary = {}
    by_n = {r["n_elements"]: r for r in rows}
    if 2048 in by_n and 256 in by_n:
        summary["iteration_ratio_2048_over_256"] = (by_n[2048]["iteration_s_analytic"]
                                                    / by_n[256]["iteration_s_analytic"])
        print(f"t_iter(2048) / t_iter(256) = {summary['iteration_ratio_2048_over_256']:.2f} (target <= 9)")
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({
        "machine": f"{platform.machine()} {platform.processor()} cpus={jax.device_count()} "
                   f"{jax.devices()[0].platform}",
        "jax": jax.__version__,
        "rows": rows,
        "precision": precision,
        "summary": summary,
    }, indent=1))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
