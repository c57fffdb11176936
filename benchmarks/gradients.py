"""Cost of gradients through the solvers.

Question: what does one reverse-mode gradient with respect to every ply angle cost, relative to one
forward solve, for statics and for a transient of the composite bi-pendulum; how does the reverse
pass's memory grow with the number of time steps (with and without the checkpointed scan); and
when is forward mode (jvp, one pass per design variable) cheaper than reverse mode?

* statics: the 10 m CAS box cantilever of tests/validation/test_design.py (8 ply angles), N elements, 2 load
  steps; forward = the traced static solve (jit), reverse = jax.grad of the tip twist.
* dynamics: the bi-pendulum (examples/bipendulum.toml, N elements per link), t_end = 1 s at
  dt = 0.01 (100 steps); reverse = jax.grad of the tip's lateral position w.r.t. the 4 ply angles.
* memory: XLA's compiled temp-buffer size (``compiled.memory_analysis()``) of the reverse pass for
  25 and 100 steps, checkpointed segments of ⌈√steps⌉ steps (the default beyond 200 stored steps)
  against one segment (no checkpointing: every step's residuals kept; the default up to 200).
* forward vs reverse: jacfwd against jacrev of the static tip (u_z, twist) for 1, 2, 4, 8 angles.

Times are wall-clock medians of 3 runs after compilation. Prints a table and writes
``benchmarks/results/gradients.json``. Run: ``python benchmarks/gradients.py [--n 8]``.
"""

import argparse
import json
import pathlib
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).parent.parent / "tests" / "validation"))
sys.path.insert(0, str(pathlib.Path(__file__).parent.parent / "tests"))
import beamjax  # noqa: E402
from beamjax.solvers.dynamic import dynamic_trajectory  # noqa: E402

OUT = pathlib.Path(__file__).parent / "results" / "gradients.json"
STEPS_MEMORY = (25, 100)


def timed(fn, *args, repeat=3):
    jax.block_until_ready(fn(*args))  # compile
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def compile_seconds(fn, *args):
    t = time.perf_counter()
    fn.lower(*args).compile()
    return time.perf_counter() - t


def statics(n):
    from test_design import box_scene

    scene = box_scene(elements=n)

    def twist(x):
        s = scene.set("laminates.plus.angles", x[:4]).set("laminates.minus.angles", x[4:])
        return beamjax.solve(s)["beams/b/rotation"][-1, -1, 0]

    x = jnp.array([30.0] * 4 + [-30.0] * 4)
    fwd, rev = jax.jit(twist), jax.jit(jax.grad(twist))
    row = {"n_elements": n, "forward_compile_s": compile_seconds(fwd, x),
           "reverse_compile_s": compile_seconds(rev, x)}
    row["forward_s"], row["reverse_s"] = timed(fwd, x), timed(rev, x)
    row["ratio"] = row["reverse_s"] / row["forward_s"]
    modes = []
    for m in (1, 2, 4, 8):
        def tip(y):
            s = scene.set("laminates.plus.angles", jnp.concatenate([y, x[m:4]])[:4]) if m <= 4 else scene
            if m > 4:
                s = scene.set("laminates.plus.angles", y[:4]).set(
                    "laminates.minus.angles", jnp.concatenate([y[4:], x[m:]]))
            r = beamjax.solve(s)
            return jnp.stack([r["beams/b/x"][-1, -1, 2], r["beams/b/rotation"][-1, -1, 0]])
        y = x[:m]
        modes.append({"n_variables": m, "jacfwd_s": timed(jax.jit(jax.jacfwd(tip)), y),
                      "jacrev_s": timed(jax.jit(jax.jacrev(tip)), y)})
    row["forward_vs_reverse"] = modes
    return row


def bipendulum(n, t_end=1.0, dt=0.01):
    import tomllib

    data = tomllib.loads((pathlib.Path(__file__).parent.parent / "examples" / "bipendulum.toml").read_text())
    for b in data["beams"]:
        b["elements"] = n
    data["analysis"].update({"t_end": t_end, "dt": dt})
    data.pop("output", None)
    return beamjax.load_scene(data)


def dynamics(n):
    scene = bipendulum(n)

    def lateral(x):
        return beamjax.solve(scene.set("laminates.skin.angles", x))["beams/link2/x"][-1, -1, 0]

    x = jnp.array([45.0, -45.0, -45.0, 45.0])
    fwd, rev = jax.jit(lateral), jax.jit(jax.grad(lateral))
    row = {"n_elements_per_link": n, "steps": 100, "forward_compile_s": compile_seconds(fwd, x),
           "reverse_compile_s": compile_seconds(rev, x)}
    row["forward_s"], row["reverse_s"] = timed(fwd, x, repeat=1), timed(rev, x, repeat=1)
    row["ratio"] = row["reverse_s"] / row["forward_s"]
    return row


def memory(n):
    rows = []
    for steps in STEPS_MEMORY:
        scene = bipendulum(n, t_end=steps * 0.01)
        for label, seg in (("checkpointed", int(np.ceil(np.sqrt(steps)))), ("one segment", steps)):
            def lateral(x, seg=seg):
                s = scene.set("laminates.skin.angles", x)
                model = s.build_model()
                tr = dynamic_trajectory(model, s.dynamic_settings(), checkpoint_every=seg)
                return model.split(tr.z[-1])[0][-1, 0]
            comp = jax.jit(jax.grad(lateral)).lower(jnp.array([45.0, -45.0, -45.0, 45.0])).compile()
            mem = comp.memory_analysis()
            rows.append({"steps": steps, "mode": label, "temp_bytes": int(mem.temp_size_in_bytes)})
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--skip-dynamics", action="store_true")
    args = ap.parse_args()
    out = {"question": __doc__.split("\n\n")[1],
           "machine": {"platform": platform.platform(), "cpu_count": __import__("os").cpu_count(),
                       "jax": jax.__version__, "backend": jax.default_backend()}}
    out["statics"] = statics(args.n)
    print(json.dumps(out["statics"], indent=1))
    if not args.skip_dynamics:
        out["dynamics"] = dynamics(4)
        print(json.dumps(out["dynamics"], indent=1))
        out["memory"] = memory(2)
        print(json.dumps(out["memory"], indent=1))
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
