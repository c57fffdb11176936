"""beamjax against a C++ peer, Exudyn, on the flexible steel double pendulum.

Question: on one machine, in one run, how does beamjax's time per step of a single transient, its
throughput on a batch of transient designs (``beamjax.sweep``, and a Python loop of single
solves) and its first-call (compile) time compare with Exudyn's 2-D and 3-D geometrically exact
beam elements run one design after another — with both codes' answers checked to agree?

The problem (``benchmarks/exudyn_pendulum.py`` holds the Exudyn model and its description): two
1 m steel beams (E = 2.1e11 Pa, nu = 0.3, rho = 7850 kg/m^3, solid 10 mm wide, 4 mm high in the
plane of motion), a pin at the ground and a hinge between the beams, both about Y, released
horizontally under gravity; generalized-alpha rho_inf = 0.8, dt = 1e-3 s, 1 s, relative
tolerance 1e-6. beamjax uses its 3-D element in both cases (the motion stays in the X-Z plane).

* single: ``--n`` elements per beam; beamjax with ``newton = "modified"`` and ``"full"`` (compiled
  once, then timed), Exudyn 2-D and 3-D (each run builds its model; only the integration is
  timed). The four runs alternate, ``--repeats`` times; the fastest of each is kept. The tip of
  beam 2 is compared at every step.
* batch: ``--batch-n`` elements per beam, designs with E scaled by 0.5 ... 2 (evenly spaced), on
  the process's devices (run with ``XLA_FLAGS=--xla_force_host_platform_device_count=2`` for the
  batch sharded over two CPU devices, as ``beamjax sweep`` does on a 2-core machine;
  ``--skip single compile`` then adds those rows to the results file),
  ``beamjax.design.Sweeper`` (one compiled program per batch size, run twice, the second timed),
  a loop of single ``beamjax.solve`` calls (compiled on the first design), and Exudyn 2-D in a
  serial loop (3-D with ``--exudyn-3d-batch``: about 2 s per design). The tips at t_end of every
  design are compared with Exudyn 2-D's.
* statics: the roll-up of a steel cantilever (the pendulum's section, 1 m, clamped) into a full
  circle by a tip moment 2 pi EI / L in ``--rollup-steps`` load steps (``--rollup-n`` elements;
  ``benchmarks/exudyn_rollup.py`` holds the Exudyn model): beamjax's `solve` (the whole load path
  one compiled program) against Exudyn's static solver with its 2-D and 3-D elements, full Newton
  in both, alternating; the cost per Newton iteration (the solve's wall time over its
  iterations) and each code's tip distance from the exact tip (the clamp).
* compile: the README's quick-start scene ``examples/bipendulum.toml`` run by the CLI in a fresh
  process with an empty persistent compilation cache (cold), then again with that cache (warm);
  the compile time is the one the results file records.

Prints a table and writes ``benchmarks/results/peers.json`` with the machine's load. Needs the
``bench`` extra (``pip install -e .[bench]``: exudyn). Run:
``python benchmarks/peers.py [--n 16] [--batch-n 8] [--batches 1 16 64] [--t-end 1.0]``.
"""

import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = pathlib.Path(__file__).parent
ROOT = HERE.parent
OUT = HERE / "results" / "peers.json"
sys.path.insert(0, str(HERE))

E_STEEL = 2.1e11


def _steel_bar(E=E_STEEL):
    """The material and section tables of the peer problems: steel, solid 10 mm wide, 4 mm high."""
    return {"materials": {"steel": {"kind": "isotropic", "E": E, "nu": 0.3, "density": 7850.0}},
            "sections": {"bar": {"shape": "rectangle", "width": 0.010, "height": 0.004, "material": "steel"}}}


def scene_dict(n, E=E_STEEL, newton="modified", t_end=1.0, dt=1e-3, rho_inf=0.8, tolerance=1e-6):
    """The pendulum as a beamjax scene (SI units)."""
    beams = [{"name": f"link{k + 1}", "points": [[k, 0, 0], [k + 1, 0, 0]], "elements": n,
              "section": "bar", "e2": [0, 1, 0]} for k in range(2)]
    return {
        "title": "flexible steel double pendulum",
        **_steel_bar(E),
        "beams": beams,
        "joints": [{"kind": "hinge", "a": "ground", "b": "link1:start", "axis": [0, 1, 0]},
                   {"kind": "hinge", "a": "link1:end", "b": "link2:start", "axis": [0, 1, 0]}],
        "gravity": {"g": [0, 0, -9.81]},
        "analysis": {"kind": "dynamic", "t_end": t_end, "dt": dt, "rho_inf": rho_inf,
                     "tolerance": tolerance, "newton": newton},
    }


def load_average():
    return list(os.getloadavg())


def beamjax_tip(results):
    """(T, 3) positions of the free end of beam 2."""
    return np.asarray(results.data["beams/link2/x"])[:, -1]


def single(args):
    import beamjax
    from beamjax.scene import load_scene
    from exudyn_pendulum import build_and_run

    rows, tips = {}, {}
    scenes = {m: load_scene(scene_dict(args.n, newton=m, t_end=args.t_end)) for m in ("modified", "full")}
    first = {}
    for m, sc in scenes.items():
        t = time.perf_counter()
        beamjax.solve(sc)
        first[m] = time.perf_counter() - t
    for _ in range(args.repeats):
        for variant in ("beamjax modified", "exudyn 2d", "beamjax full", "exudyn 3d"):
            if variant.startswith("beamjax"):
                m = variant.split()[1]
                res = beamjax.solve(scenes[m])
                wall, steps = res.run_seconds, len(res.data["time"]) - 1
                its = np.asarray(res.data["solver/iterations"])[1:]
                row = {"step_us": 1e6 * wall / steps, "iterations_per_step": float(its.mean()),
                       "factorizations_per_step": _factorizations(res), "first_call_s": first[m]}
                tip = beamjax_tip(res)
            else:
                out = build_and_run(variant.split()[1], n_elements=args.n, t_end=args.t_end)
                steps = out["steps"]
                row = {"step_us": 1e6 * out["wall_s"] / steps,
                       "iterations_per_step": out["newton_iterations"] / steps,
                       "factorizations_per_step": out["jacobians"] / steps}
                tip = out["tip"]
            if variant not in rows or row["step_us"] < rows[variant]["step_us"]:
                rows[variant] = row
            tips[variant] = tip
    ref = tips["exudyn 2d"]
    for variant, tip in tips.items():
        rows[variant]["tip_diff_to_exudyn_2d_m"] = float(np.max(np.abs(tip - ref)))
    rows["tip_at_t_end"] = {v: [float(x) for x in tip[-1]] for v, tip in tips.items()}
    return rows


def rollup_scene(n, steps):
    """The steel cantilever rolled up into a full circle (SI units; as `exudyn_rollup`)."""
    from exudyn_pendulum import section

    moment = 2.0 * np.pi * section()["EIy"]  # L = 1 m
    return {
        "title": "steel cantilever rolled up into a circle",
        **_steel_bar(),
        "beams": [{"name": "beam", "points": [[0, 0, 0], [1, 0, 0]], "elements": n, "section": "bar",
                   "e2": [0, 1, 0]}],
        "supports": [{"at": "beam:start", "fix": "all"}],
        "loads": [{"kind": "moment", "at": "beam:end", "value": [0.0, -moment, 0.0]}],
        "analysis": {"kind": "static", "steps": steps},
    }


def statics(args):
    import beamjax
    from beamjax.scene import load_scene
    from exudyn_rollup import build_and_solve

    scene = load_scene(rollup_scene(args.rollup_n, args.rollup_steps))
    t = time.perf_counter()
    beamjax.solve(scene)
    rows = {"beamjax": {"first_call_s": time.perf_counter() - t}}
    for _ in range(args.repeats):
        for variant in ("beamjax", "exudyn 2d", "exudyn 3d"):
            if variant == "beamjax":
                res = beamjax.solve(scene)
                its = int(np.sum(np.asarray(res.data["solver/iterations"])))
                wall, tip, ok = res.run_seconds, np.asarray(res.data["beams/beam/x"])[-1, -1], res.converged
            else:
                out = build_and_solve(variant.split()[1], n_elements=args.rollup_n,
                                      load_steps=args.rollup_steps)
                wall, its, tip, ok = out["wall_s"], out["newton_iterations"], out["tip"], out["converged"]
            row = {"solve_ms": 1e3 * wall, "newton_iterations": its, "iteration_us": 1e6 * wall / its,
                   "tip_error_m": float(np.linalg.norm(tip)), "converged": bool(ok)}
            best = rows.get(variant, {})
            if row["iteration_us"] < best.get("iteration_us", np.inf):
                rows[variant] = {**best, **row}
    return {"n": args.rollup_n, "load_steps": args.rollup_steps, "rows": rows}


def _factorizations(res):
    """Factorizations per step from the run's message (the results file does not store them)."""
    words = res.message.split()
    k = words.index("factorizations")
    return float(words[k + 5].strip("("))


def batch(args):
    import jax
    import beamjax
    from beamjax.design import Sweeper
    from beamjax.scene import load_scene
    from exudyn_pendulum import build_and_run

    out = {"n": args.batch_n, "devices": jax.device_count(), "t_end": args.t_end, "rows": []}
    n_max = max(args.batches)
    E_all = E_STEEL * np.linspace(0.5, 2.0, n_max)
    # Exudyn, serial
    t = time.perf_counter()
    exu_tips = np.stack([build_and_run("2d", n_elements=args.batch_n, t_end=args.t_end, E=E,
                                       record_every=10**9)["tip"][-1] for E in E_all[:64]])
    out["exudyn_2d_loop_designs_per_s"] = min(64, n_max) / (time.perf_counter() - t)
    if args.exudyn_3d_batch:
        t = time.perf_counter()
        for E in E_all[:16]:
            build_and_run("3d", n_elements=args.batch_n, t_end=args.t_end, E=E, record_every=10**9)
        out["exudyn_3d_loop_designs_per_s"] = min(16, n_max) / (time.perf_counter() - t)
    # beamjax, a loop of single solves (the eager solver, compiled once)
    for m in ("modified", "full"):
        sc = load_scene(scene_dict(args.batch_n, newton=m, t_end=args.t_end))
        beamjax.solve(sc.set("materials.steel.E", E_all[0]))
        t = time.perf_counter()
        for E in E_all[:16]:
            beamjax.solve(sc.set("materials.steel.E", E))
        out[f"beamjax_loop_{m}_designs_per_s"] = min(16, n_max) / (time.perf_counter() - t)
    # beamjax.sweep
    for m in ("modified", "full"):
        sc = load_scene(scene_dict(args.batch_n, newton=m, t_end=args.t_end))
        sweeper = Sweeper(sc, ["materials.steel.E"])
        for b in args.batches:
            values = {"materials.steel.E": E_all[:b]}
            t = time.perf_counter()
            sweeper(values)
            first = time.perf_counter() - t
            t = time.perf_counter()
            r = sweeper(values)
            wall = time.perf_counter() - t
            tips = np.asarray(r.data["beams/link2/x"])[:, -1, -1]
            k = min(b, 64)
            row = {"newton": m, "batch": b, "designs_per_s": b / wall, "first_call_s": first,
                   "converged": int(np.asarray(r.data["solver/converged"]).all(axis=1).sum()),
                   "iterations_per_step": float(np.asarray(r.data["solver/iterations"])[:, 1:].mean()),
                   "tip_diff_to_exudyn_2d_m": float(np.max(np.abs(tips[:k] - exu_tips[:k]))),
                   "load_average": load_average()}
            out["rows"].append(row)
            print(f"  sweep {m:8s} batch {b:5d}: {row['designs_per_s']:7.2f} designs/s "
                  f"(first call {first:5.1f} s), tips vs Exudyn {row['tip_diff_to_exudyn_2d_m']:.1e} m",
                  flush=True)
        jax.clear_caches()
    return out


def compile_times():
    """Compile seconds of the quick-start scene in fresh processes: empty cache, then warm."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "BEAMJAX_CACHE_DIR": os.path.join(tmp, "xla")}
        for label in ("cold", "cached"):
            h5 = os.path.join(tmp, f"{label}.h5")
            t = time.perf_counter()
            scene = str(ROOT / "examples" / "bipendulum.toml")
            subprocess.run([sys.executable, "-m", "beamjax.cli", "run", scene, "-o", h5], check=True, env=env,
                           capture_output=True)
            wall = time.perf_counter() - t
            from beamjax.io.hdf5 import read_results

            res = read_results(h5)
            out[label] = {"compile_s": res.compile_seconds, "run_s": res.run_seconds, "process_wall_s": wall}
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, default=16, help="elements per beam of the single runs")
    p.add_argument("--batch-n", type=int, default=8, help="elements per beam of the batch")
    p.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64])
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--exudyn-3d-batch", action="store_true")
    p.add_argument("--rollup-n", type=int, default=16, help="elements of the static roll-up")
    p.add_argument("--rollup-steps", type=int, default=40, help="load steps of the static roll-up")
    p.add_argument("--skip", nargs="*", default=[], choices=["single", "batch", "statics", "compile"])
    args = p.parse_args()
    import jax

    import beamjax  # noqa: F401  (float64)

    result = {"question": __doc__.split("\n\n")[1],
              "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(),
                          "load_average_start": load_average(), "jax": jax.__version__,
                          "exudyn": __import__("exudyn").__version__},
              "settings": vars(args)}
    # the 1 s runs are the comparison's; other lengths (the batch table) are kept beside them
    batch_key = f"batch_{jax.device_count()}_devices" + ("" if args.t_end == 1.0 else f"_{args.t_end:g}s")
    if OUT.exists():  # keep the parts not rerun, and the batches run on another number of devices
        old = json.loads(OUT.read_text())
        result.update({k: v for k, v in old.items() if k.startswith("batch_") and k != batch_key})
        result.update({k: old[k] for k in ("single", "statics", "compile") if k in old and k in args.skip})
        if "batch" in args.skip and batch_key in old:
            result[batch_key] = old[batch_key]
    if "single" not in args.skip:
        result["single"] = single(args)
        for v, row in result["single"].items():
            if v != "tip_at_t_end":
                print(f"{v:17s} {row['step_us']:8.0f} us/step, {row['iterations_per_step']:.2f} it./step, "
                      f"{row['factorizations_per_step']:.2f} fact./step, tip vs Exudyn 2-D "
                      f"{row['tip_diff_to_exudyn_2d_m']:.1e} m", flush=True)
    if "batch" not in args.skip:
        result[batch_key] = batch(args)
    if "statics" not in args.skip:
        result["statics"] = statics(args)
        for v, row in result["statics"]["rows"].items():
            print(f"roll-up {v:10s} {row['solve_ms']:8.2f} ms, {row['newton_iterations']} iterations, "
                  f"{row['iteration_us']:7.1f} us/iteration, tip error {row['tip_error_m']:.1e} m",
                  flush=True)
    if "compile" not in args.skip:
        result["compile"] = compile_times()
        print("compile:", result["compile"], flush=True)
    result["machine"]["load_average_end"] = load_average()
    result["ratios"] = ratios(result)
    print(json.dumps(result["ratios"], indent=1))
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(result, indent=1))
    print(f"wrote {OUT}")


def ratios(result):
    """The figures the comparison is judged by (> 1: beamjax ahead, except where named)."""
    r = {}
    s = result.get("single")
    if s:
        best = min(s["beamjax modified"]["step_us"], s["beamjax full"]["step_us"])
        r["single_exudyn_2d_step_over_beamjax_step"] = s["exudyn 2d"]["step_us"] / best
        r["single_exudyn_3d_step_over_beamjax_step"] = s["exudyn 3d"]["step_us"] / best
        r["single_modified_step_over_full_step"] = (s["beamjax modified"]["step_us"]
                                                    / s["beamjax full"]["step_us"])
    for name, b in result.items():
        if not name.startswith("batch_") or not b["rows"]:
            continue
        for m in ("modified", "full"):
            rows = [row for row in b["rows"] if row["newton"] == m]
            top = max(rows, key=lambda row: row["batch"])
            rate, key = top["designs_per_s"], f"batch{top['batch']}_{m}_{name[len('batch_'):]}"
            r[f"{key}_over_exudyn_2d_loop"] = rate / b["exudyn_2d_loop_designs_per_s"]
            r[f"{key}_over_beamjax_loop"] = rate / b[f"beamjax_loop_{m}_designs_per_s"]
    st = result.get("statics")
    if st:
        rows = st["rows"]
        for kind in ("2d", "3d"):
            r[f"rollup_exudyn_{kind}_iteration_over_beamjax_iteration"] = (
                rows[f"exudyn {kind}"]["iteration_us"] / rows["beamjax"]["iteration_us"])
    c = result.get("compile")
    if c:
        r["quick_start_compile_cold_s"] = c["cold"]["compile_s"]
        r["quick_start_compile_cached_s"] = c["cached"]["compile_s"]
    return r


if __name__ == "__main__":
    main()
