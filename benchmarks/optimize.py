"""Optimisation cost: beamjax's optimiser against SciPy's L-BFGS-B, with exact and with
finite-difference gradients, and K starts vmapped against a loop of single starts.

Question: how much wall time and how many objective evaluations does a ply-angle optimum cost,

* ``beamjax.design.optimize`` (projected L-BFGS, reverse-mode gradients by implicit
  differentiation, every accepted iterate lower, minima verified by probes);
* ``scipy.optimize.minimize(method="L-BFGS-B")`` fed beamjax's exact gradients (one compiled
  ``value_and_grad``);
* the same fed finite-difference gradients (``jac="2-point"`` over one compiled forward solve: how
  users of non-differentiable codes optimise);

for 4, 16 and 64 ply angles, and what do K = 16 starts cost optimised at once (vmapped) against a
loop of 16 single-start runs?

Problem: a 10 m composite box cantilever (b = h = 1, 8 elements) under a tip force and a tip torque;
minimise ``w / w⁰ + θ / θ⁰`` (tip deflection plus tip twist, each relative to the balanced
[45, -45, -45, 45] start), whose optimum mixes axial and ±45° plies. n angles: 4 (one laminate on
every wall), 16 (four plies on each of the four walls), 64 (sixteen plies of 0.00625 m on each wall).
Bounds: [-90, 90] for every angle (beamjax: periodic, no bound; SciPy: a real box).

Times include compilation (a user's first call) and are also given without it where the method
compiles once (the compiled programs timed again). Prints a table and writes
``benchmarks/results/optimize.json`` with the machine's load. Run:
``python benchmarks/optimize.py [--sizes 4 16 64] [--starts 16]``.
"""

import argparse
import json
import os
import pathlib
import platform
import sys
import time

OUT = pathlib.Path(__file__).parent / "results" / "optimize.json"
WALLS = ("top", "right", "bottom", "left")


def scene_of(n_angles):
    import beamjax

    eglass = {"kind": "lamina", "E1": 53.78e9, "E2": 17.93e9, "G12": 8.96e9, "G13": 8.96e9, "G23": 3.45e9,
              "nu12": 0.25, "density": 1968.9}
    if n_angles == 4:
        laminates = {"skin": {"material": "eglass", "angles": [45.0, -45.0, -45.0, 45.0], "thickness": 0.025}}
        section = {"shape": "box", "width": 1.0, "height": 1.0, "laminate": "skin"}
    else:
        per = n_angles // 4
        start = ([45.0, -45.0] * per)[:per]
        laminates = {w: {"material": "eglass", "angles": start, "thickness": 0.1 / per} for w in WALLS}
        section = {"shape": "box", "width": 1.0, "height": 1.0, "walls": {w: w for w in WALLS}}
    return beamjax.load_scene({
        "materials": {"eglass": eglass}, "laminates": laminates, "sections": {"box": section},
        "beams": [{"name": "b", "points": [[0, 0, 0], [10, 0, 0]], "elements": 8, "section": "box"}],
        "supports": [{"at": "b:start", "fix": "all"}],
        "loads": [{"kind": "force", "at": "b:end", "value": [0.0, 0.0, 1e5]},
                  {"kind": "moment", "at": "b:end", "value": [1e5, 0.0, 0.0]}],
        "analysis": {"kind": "static", "steps": 1}})


def problem(n_angles):
    """(scene, paths, objective, x0 flat, to_dict(flat) -> {path: array})."""
    import jax.numpy as jnp
    import numpy as np

    import beamjax

    scene = scene_of(n_angles)
    paths = ["laminates.skin.angles"] if n_angles == 4 else [f"laminates.{w}.angles" for w in WALLS]
    x0 = np.concatenate([np.asarray(scene.get(p)) for p in paths])
    sizes = [np.size(scene.get(p)) for p in paths]
    start = beamjax.solve(scene)
    w0, t0 = float(start["beams/b/x"][-1, -1, 2]), float(start["beams/b/rotation"][-1, -1, 0])

    def objective(r):
        return r["beams/b/x"][-1, -1, 2] / w0 + r["beams/b/rotation"][-1, -1, 0] / t0

    def to_dict(flat):
        out, i = {}, 0
        for p, k in zip(paths, sizes):
            out[p] = flat[i:i + k]
            i += k
        return out

    return scene, paths, objective, x0, to_dict, jnp


def run_beamjax(n):
    from beamjax.design import optimize

    scene, paths, objective, x0, _, _ = problem(n)
    t = time.perf_counter()
    out = optimize(scene, objective, {p: (-90.0, 90.0) for p in paths})
    run = out.runs[0]
    return {"method": "beamjax.optimize", "seconds": time.perf_counter() - t, "f": float(out.history[-1]),
            "objective_evaluations": run.evaluations, "gradient_evaluations": run.gradients,
            "iterations": len(run.history) - 1, "converged": bool(out.converged)}


def run_scipy(n, fd):
    import jax
    import numpy as np
    from scipy.optimize import minimize

    import beamjax
    from beamjax.design import set_many

    scene, paths, objective, x0, to_dict, jnp = problem(n)

    def f(x):
        return objective(beamjax.solve(set_many(scene, to_dict(x))))

    t = time.perf_counter()
    if fd:
        fj = jax.jit(f)
        res = minimize(lambda x: float(fj(jnp.asarray(x))), x0, method="L-BFGS-B", jac="2-point",
                       bounds=[(-90.0, 90.0)] * x0.size)
        n_grad = res.njev if hasattr(res, "njev") else None
    else:
        vg = jax.jit(jax.value_and_grad(f))

        def fun(x):
            v, g = vg(jnp.asarray(x))
            return float(v), np.asarray(g, float)

        res = minimize(fun, x0, method="L-BFGS-B", jac=True, bounds=[(-90.0, 90.0)] * x0.size)
        n_grad = res.nfev
    return {"method": "scipy L-BFGS-B, " + ("finite-difference gradients" if fd else "beamjax gradients"),
            "seconds": time.perf_counter() - t, "f": float(res.fun), "objective_evaluations": int(res.nfev),
            "gradient_evaluations": n_grad, "iterations": int(res.nit), "converged": bool(res.success),
            "message": str(res.message)}


def run_starts(n, K):
    import numpy as np

    from beamjax.design import optimize

    scene, paths, objective, x0, to_dict, _ = problem(n)
    rng = np.random.default_rng(3)
    Z = rng.uniform(-90, 90, size=(K, x0.size))
    starts = {p: np.stack([to_dict(z)[p] for z in Z]) for p in paths}
    t = time.perf_counter()
    together = optimize(scene, objective, {p: (-90.0, 90.0) for p in paths}, starts=starts)
    t_vmap = time.perf_counter() - t
    t = time.perf_counter()
    bounds = {p: (-90.0, 90.0) for p in paths}
    loop = [optimize(scene, objective, bounds, starts={p: starts[p][k:k + 1] for p in paths})
            for k in range(K)]
    t_loop = time.perf_counter() - t
    return {"n_angles": n, "starts": K, "vmapped_seconds": t_vmap, "loop_seconds": t_loop,
            "vmapped_best": float(together.history[-1]), "loop_best": min(float(o.history[-1]) for o in loop),
            "vmapped_converged": sum(r.converged for r in together.runs),
            "loop_converged": sum(o.converged for o in loop)}


def machine():
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    import jax

    return {"platform": platform.platform(), "cpus": os.cpu_count(), "load_average": load,
            "jax": jax.__version__, "date": time.strftime("%Y-%m-%d %H:%M")}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[4, 16, 64])
    ap.add_argument("--starts", type=int, default=16)
    ap.add_argument("--starts-size", type=int, default=4, help="ply angles of the multi-start comparison")
    args = ap.parse_args()
    sys.path.insert(0, str(pathlib.Path(__file__).parent.parent))
    rows = []
    for n in args.sizes:
        for fn in (run_beamjax, lambda n: run_scipy(n, fd=False), lambda n: run_scipy(n, fd=True)):
            row = {"n_angles": n, **fn(n)}
            rows.append(row)
            print(f"{n:4d} angles  {row['method']:52s} {row['seconds']:8.1f} s  f = {row['f']:.8f}  "
                  f"evaluations {row['objective_evaluations']:5d}  gradients {row['gradient_evaluations']}  "
                  f"iterations {row['iterations']:4d}  converged {row['converged']}", flush=True)
    starts = run_starts(args.starts_size, args.starts)
    print(f"{args.starts} starts, {args.starts_size} angles: vmapped {starts['vmapped_seconds']:.1f} s, "
          f"loop of "
          f"single starts {starts['loop_seconds']:.1f} s (each compiles its own program); best "
          f"{starts['vmapped_best']:.8f} / {starts['loop_best']:.8f}", flush=True)
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"machine": machine(), "rows": rows, "starts": starts}, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
