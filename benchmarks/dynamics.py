"""Cost of flexible multibody dynamics against the number of elements.

Question: what does a generalized-α time step of the paper's composite bi-pendulum cost, does it
grow linearly with the number of elements N, what does compilation cost, how many Newton
iterations and factorizations does a step take, and what changes with the paper's simplified
iteration matrix and with full instead of modified Newton?

Problem (docs/formulation.md §9, our defaults for its open choices): two 10 m links of the thin-walled
square box b = h = 1, e = 0.1, lay-up [45, −45, −45, 45] (plies of 0.025) in material candidate A,
along +X at rest; a ground hinge at the start of link 1 and a hinge between the links, both about
Y; gravity −Z; N elements per link; dt = 1e-3 s, ρ∞ = 0.9, default tolerances.

For each N, iteration matrix ("full", "paper") and Newton method ("modified", the default, which
keeps the factored iteration matrix across iterations and steps; "full", which factors it at
every iteration) the same solve runs twice: the first call
compiles (the initial state and the time-step chunk), the second reuses the compiled programs, so
compile = first − second and the step cost is second / steps (the fastest of three compiled runs,
with their median recorded too: on a shared host other load only adds time). Targets of the
issue: compile of the bi-pendulum <= 15 s; one time step of the 2 x 16-element pendulum <= 300 µs;
cost per step linear in N. Prints a table and writes ``benchmarks/results/dynamics.json``.

Run: ``python benchmarks/dynamics.py [--max-n 512] [--steps 200]``.
"""

import argparse
import json
import os
import pathlib
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import beamjax  # noqa: F401  (float64)
from beamjax.laminate import Laminate
from beamjax.materials import Lamina
from beamjax.model import BeamGeometry, JointSpec, build_model, polyline_nodes
from beamjax.sections import box
from beamjax.solvers.dynamic import DynamicSettings, solve_dynamic

OUT = pathlib.Path(__file__).parent / "results" / "dynamics.json"
LINK = 10.0
DT = 1e-3
SIZES = (4, 8, 16, 32, 64, 128, 256, 512)
MATRICES = ("full", "paper")
NEWTONS = ("modified", "full")
VARIANTS = [(kind, newton) for newton in NEWTONS for kind in MATRICES]


def bi_pendulum(n_elements):
    """The composite bi-pendulum of docs/formulation.md §9 with ``n_elements`` per link."""
    candidate_a = Lamina(E1=53.78e9, E2=17.93e9, G12=8.96e9, nu12=0.25, density=1968.9,
                         G13=8.96e9, G23=3.45e9)
    section = box(1.0, 1.0, laminate=Laminate.from_angles(candidate_a, [45.0, -45.0, -45.0, 45.0], 0.025))
    beams = []
    for i in range(2):
        X, triads = polyline_nodes([[i * LINK, 0, 0], [(i + 1) * LINK, 0, 0]], n_elements)
        beams.append(BeamGeometry(f"link{i + 1}", X, triads, section))
    joints = [JointSpec("hinge", b=("link1", 0), axis=[0, 1, 0]),
              JointSpec("hinge", a=("link1", -1), b=("link2", 0), axis=[0, 1, 0])]
    return build_model(beams, gravity=[0.0, 0.0, -9.81], joints=joints)


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def measure(n, kind, newton, steps, repeats=3):
    model = bi_pendulum(n)
    settings = DynamicSettings(t_end=steps * DT, dt=jnp.asarray(DT), rho_inf=jnp.asarray(0.9), chunk=steps,
                               iteration_matrix=kind, newton=newton)
    first, w1, c1 = timed(lambda: solve_dynamic(model, settings))
    # the compiled solve, repeated: the fastest run (a shared host's other load only adds time)
    runs = [timed(lambda: solve_dynamic(model, settings)) for _ in range(repeats)]
    sol, w2, c2 = min(runs, key=lambda run: run[1])
    w_median = sorted(run[1] for run in runs)[len(runs) // 2]
    assert sol.status == "success", sol.message
    its = sol.iterations[1:]
    tip = np.asarray(model.X[-1]) + sol.q[-1, -1, :3]
    return {
        "n_elements_per_link": n, "iteration_matrix": kind, "newton": newton, "steps": steps, "dt": DT,
        "compile_wall_s": w1 - w2, "compile_cpu_s": c1 - c2,
        "step_wall_s": w2 / steps, "step_cpu_s": c2 / steps, "step_wall_s_median": w_median / steps,
        "repeats": repeats,
        "wall_per_simulated_second_s": w2 / (steps * DT),
        "iterations_per_step": float(np.mean(its)), "max_iterations": int(np.max(its)),
        "factorizations_per_step": float(np.mean(sol.factorizations[1:])),
        "iteration_wall_s": w2 / float(np.sum(its)),
        "tip_xz_end": [float(tip[0]), float(tip[2])], "status": first.status,
    }


def loglog_slope(rows, variant, key, n_min=64):
    """Slope of log(row[key]) against log(N) over N >= n_min (1 = linear)."""
    pts = [(r["n_elements_per_link"], r[key]) for r in rows if (r["iteration_matrix"], r["newton"]) == variant
           and r["n_elements_per_link"] >= n_min]
    if len(pts) < 2:
        return None
    return float(np.polyfit(np.log([p[0] for p in pts]), np.log([p[1] for p in pts]), 1)[0])


def summarize(rows):
    """Numbers against the issue's targets: compile and step of the 2 x 16 pendulum, scaling in N."""
    by = {(r["n_elements_per_link"], r["iteration_matrix"], r["newton"]): r for r in rows}
    n_max = max(r["n_elements_per_link"] for r in rows)
    summary = {"targets": {"compile_s": 15.0, "step_s_2x16": 300e-6, "step_cost": "linear in N"}}
    for kind, newton in VARIANTS:
        name = f"{kind}_{newton}"
        if (16, kind, newton) in by:
            summary.setdefault("compile_wall_s_2x16", {})[name] = by[16, kind, newton]["compile_wall_s"]
            summary.setdefault("step_wall_s_2x16", {})[name] = by[16, kind, newton]["step_wall_s"]
        # a step costs (iterations per step) x (cost of one iteration); both are reported
        summary[f"loglog_slope_N>=64_{name}"] = {key: loglog_slope(rows, (kind, newton), key)
                                                 for key in ("step_wall_s", "iteration_wall_s")}
        if (64, kind, newton) in by and (n_max, kind, newton) in by and n_max > 64:
            summary[f"ratio_{n_max}_over_64_{name}"] = {
                key: by[n_max, kind, newton][key] / by[64, kind, newton][key]
                for key in ("step_wall_s", "iteration_wall_s", "iterations_per_step")}
    return summary


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-n", type=int, default=512)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--resume", action="store_true",
                    help="keep the rows of the results file and measure only the missing ones")
    args = ap.parse_args()
    rows = json.loads(OUT.read_text())["rows"] if args.resume and OUT.exists() else []
    done = {(r["n_elements_per_link"], r["iteration_matrix"], r["newton"]) for r in rows}
    print(f"bi-pendulum, dt = {DT} s, {args.steps} steps; times per step are wall (cpu) of a compiled run")
    print(f"{'N/link':>6s} {'matrix':>6s} {'newton':>8s} {'compile s':>10s} {'step ms':>16s} "
          f"{'s / sim s':>10s} {'it/step':>8s} {'fact/step':>9s} {'ms / it':>8s}")
    for n in [n for n in SIZES if n <= args.max_n]:
        for kind, newton in VARIANTS:
            if (n, kind, newton) in done:
                continue
            r = measure(n, kind, newton, args.steps)
            rows.append(r)
            print(f"{n:6d} {kind:>6s} {newton:>8s} {r['compile_wall_s']:10.2f} {r['step_wall_s'] * 1e3:8.3f} "
                  f"({r['step_cpu_s'] * 1e3:6.3f}) {r['wall_per_simulated_second_s']:10.2f} "
                  f"{r['iterations_per_step']:8.2f} {r['factorizations_per_step']:9.3f} "
                  f"{r['iteration_wall_s'] * 1e3:8.3f}", flush=True)
            write(rows)  # after every row: a run that dies keeps what it measured
            jax.clear_caches()  # LLVM ran out of memory at N = 512 with all earlier programs alive
    print("summary:", json.dumps(summarize(rows), indent=1))
    print(f"wrote {OUT}")


def write(rows):
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({
        "question": __doc__.split("\n\n")[1],
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(),
                    "load_average": list(os.getloadavg()), "jax": jax.__version__,
                    "backend": jax.default_backend(), "xla_flags": os.environ.get("XLA_FLAGS", "")},
        "rows": rows, "summary": summarize(rows),
    }, indent=1))


if __name__ == "__main__":
    main()
