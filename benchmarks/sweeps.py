"""Throughput of batched sweeps.

Question: how many designs per second does ``beamjax.sweep`` (jax.vmap, the batch sharded over the
devices) evaluate as the batch grows, for a static composite cantilever and a short transient, on
one device and sharded over 2 (CPU devices made with
``--xla_force_host_platform_device_count=2``), compared with a Python loop of single (jitted,
already compiled) solves?

* static: the CAS box cantilever of tests/validation/test_design.py, 8 elements, 2 load steps, the 4 ply
  angles of one laminate swept;
* transient: the bi-pendulum, 2 elements per link, 20 steps of 0.01 s.

Designs per second exclude compilation (each batch size is compiled once, then timed). Prints a
table and writes ``benchmarks/results/sweeps.json``. Run:
``python benchmarks/sweeps.py [--max-batch 4096] [--devices 2] [--only N]`` (each device count
runs in a subprocess with that many CPU devices; ``--only N`` runs one count and merges it into
the results file).
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

OUT = pathlib.Path(__file__).parent / "results" / "sweeps.json"


def run(max_batch, kind):
    import jax
    import jax.numpy as jnp
    import numpy as np

    sys.path.insert(0, str(pathlib.Path(__file__).parent.parent / "tests" / "validation"))
    sys.path.insert(0, str(pathlib.Path(__file__).parent.parent / "tests"))
    sys.path.insert(0, str(pathlib.Path(__file__).parent))
    import beamjax
    from beamjax.design import Sweeper

    if kind == "static":
        from test_design import box_scene

        scene, path = box_scene(), "laminates.plus.angles"
    else:
        from gradients import bipendulum

        scene, path = bipendulum(2, t_end=0.2, dt=0.01), "laminates.skin.angles"
    base = np.asarray(scene.get(path))
    rng = np.random.default_rng(0)
    single = jax.jit(lambda x: beamjax.solve(scene.set(path, x), throw=False).data)
    jax.block_until_ready(single(jnp.asarray(base)))
    t = time.perf_counter()
    for _ in range(8):
        jax.block_until_ready(single(jnp.asarray(base + rng.normal(size=base.shape))))
    loop_rate = 8 / (time.perf_counter() - t)
    rows = []
    b = 1
    while b <= max_batch:
        vals = base + rng.normal(scale=5.0, size=(b,) + base.shape)
        sweeper = Sweeper(scene, [path])
        first = sweeper({path: vals})  # compiles this batch size
        t = time.perf_counter()
        out = sweeper({path: vals})
        dt = time.perf_counter() - t
        rows.append({"batch": b, "seconds": dt, "designs_per_s": b / dt, "devices": out.devices,
                     "first_call_s": first.seconds,
                     "converged": int(np.all(out.data["solver/converged"], axis=-1).sum())})
        print(kind, rows[-1], flush=True)
        b *= 4
    return {"kind": kind, "python_loop_designs_per_s": loop_rate, "rows": rows, "devices": len(jax.devices())}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-batch", type=int, default=4096)
    ap.add_argument("--max-batch-transient", type=int, default=256)
    ap.add_argument("--devices", type=int, default=2)
    ap.add_argument("--only", type=int, default=None,
                    help="run only this device count and merge into the existing results file")
    ap.add_argument("--child", default=None)
    args = ap.parse_args()
    if args.child:
        kind, mb = args.child.split(":")
        print("RESULT " + json.dumps(run(int(mb), kind)))
        return
    results = []
    if args.only is not None and OUT.exists():  # keep the other device counts' rows
        results = [r for r in json.loads(OUT.read_text())["results"] if r["devices"] != args.only]
    for devices in ((1, args.devices) if args.only is None else (args.only,)):
        for kind, mb in (("static", args.max_batch), ("transient", args.max_batch_transient)):
            env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, __file__, "--child", f"{kind}:{mb}"], env=env,
                               capture_output=True, text=True)
            print(f"{kind} on {devices} device(s): {time.perf_counter() - t0:.0f} s", flush=True)
            line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
            if not line:
                print(p.stdout, p.stderr)
                continue
            results.append(json.loads(line[0][7:]))
            print(json.dumps(results[-1]))
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"question": __doc__.split("\n\n")[1], "results": results}, indent=1))


if __name__ == "__main__":
    main()
