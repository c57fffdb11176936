"""Question: how many section stiffnesses 𝔻 (and their ply-angle derivatives) per second?

Workload: a single-cell box (b = h = 1, docs/formulation.md §9 set B E-glass/epoxy, 4 walls x 4 plies of
0.025, default options: ``torsion="flow"``, (F14e)), one layup = the 16 ply angles. For batches of
1, 100 and 10,000 random layups (``jax.vmap`` over the batch, ``jax.jit``) it times

* ``value``: 𝔻 (9,9) per layup;
* ``jacobian``: 𝔻 and its full derivative d𝔻/d(angles), (9,9,16) per layup (``jax.jacfwd``);
* ``grad_GJ``: the reverse-mode gradient of one scalar, ``GJ = 1/(𝔻_6^{-1})_55``, w.r.t. the 16
  angles;
* ``tube``: 𝔻 of a curved section of the same walls, a circular tube (R = 0.5) of four quarter-arc
  walls, each integrated with ``sections.ARC_POINTS`` Gauss points instead of 3 (the cost of
  curved walls);
* ``two_cell``: 𝔻 of a two-cell box (2 x 1, a spar web at the middle: seven walls, the skins
  taking the four laminates, the web the first), the multi-cell flow theory.

It prints the compile time (wall and process-CPU seconds of ``jit(...).lower(...).compile()``) and
the time per layup after compilation (minimum over repeats of the wall and of the process-CPU time;
medians in the JSON), and writes ``benchmarks/results/section_throughput.json``. On a shared machine
the CPU time is the steadier figure (XLA's CPU backend may use several threads for large batches, so
CPU time can exceed wall time).

Usage: ``.venv/bin/python benchmarks/section_throughput.py [--batches 1 100 10000]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import beamjax
from beamjax import sections
from beamjax.laminate import Laminate
from beamjax.materials import Lamina

MAT_B = Lamina(38.6e9, 8.27e9, 4.14e9, 0.26, 1800.0, G13=4.14e9, G23=3.0e9)
WALLS = ("top", "right", "bottom", "left")


def box_stiffness(angles):
    """𝔻 (9,9) of the set-B box with ply angles (4 walls, 4 plies) in degrees."""
    lams = [Laminate.from_angles(MAT_B, angles[w], 0.025) for w in range(4)]
    return sections.box(1.0, 1.0, walls=dict(zip(WALLS, lams))).stiffness()


def tube_stiffness(angles):
    """𝔻 (9,9) of a tube of radius 0.5 whose four quarter-arc walls carry the same laminates."""
    lams = [Laminate.from_angles(MAT_B, angles[w], 0.025) for w in range(4)]
    pts = 0.5 * jnp.array([[0.0, 1.0], [1.0, 0.0], [0.0, -1.0], [-1.0, 0.0]])
    return sections.ThinWalledSection(pts, jnp.roll(pts, -1, axis=0), tuple(lams), closed=True,
                                      sweep=jnp.full(4, 0.5 * jnp.pi)).stiffness()


def two_cell_stiffness(angles):
    """𝔻 (9,9) of a two-cell box 2 x 1 with a middle web; skins from the four laminates."""
    top, right, bottom, left = (Laminate.from_angles(MAT_B, angles[w], 0.025) for w in range(4))
    walls = {"top_left": top, "top_right": top, "right": right, "bottom_right": bottom,
             "bottom_left": bottom, "left": left, "web": top}
    return sections.two_cell_box(2.0, 1.0, 0.0, walls=walls).stiffness()


def box_GJ(angles):
    D6 = box_stiffness(angles)[:6, :6]
    return 1.0 / jnp.linalg.inv(D6)[5, 5]


KERNELS = {
    "value": jax.vmap(box_stiffness),
    "jacobian": jax.vmap(lambda a: (box_stiffness(a), jax.jacfwd(box_stiffness)(a))),
    "grad_GJ": jax.vmap(jax.grad(box_GJ)),
    "tube": jax.vmap(tube_stiffness),
    "two_cell": jax.vmap(two_cell_stiffness),
}


def timed(fn, *args, min_time=0.5, min_repeats=3, max_repeats=50):
    """Seconds of the compiled ``fn(*args)``: min and median of the wall and process-CPU time."""
    jax.block_until_ready(fn(*args))
    cpu, wall = [], []
    start = time.perf_counter()
    while len(cpu) < min_repeats or (
        time.perf_counter() - start < min_time and len(cpu) < max_repeats
    ):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn(*args))
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
    return dict(cpu=min(cpu), cpu_median=statistics.median(cpu), wall=min(wall),
                wall_median=statistics.median(wall))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 100, 10_000])
    default_out = Path(__file__).parent / "results" / "section_throughput.json"
    parser.add_argument("--out", default=str(default_out))
    args = parser.parse_args()

    rng = np.random.default_rng(0)
    rows = []
    header = (f"{'kernel':>9} {'batch':>6} {'compile_s':>9} {'cpu_s':>6} "
              f"{'us/layup (wall)':>15} {'us/layup (cpu)':>14}")
    print(header)
    print("-" * len(header))
    for name, kernel in KERNELS.items():
        for n in args.batches:
            angles = jnp.asarray(rng.uniform(-90.0, 90.0, size=(n, 4, 4)))
            t0, c0 = time.perf_counter(), time.process_time()
            fn = jax.jit(kernel).lower(angles).compile()
            t_compile, c_compile = time.perf_counter() - t0, time.process_time() - c0
            t = timed(fn, angles)
            rows.append(dict(kernel=name, batch=n, compile_wall_s=t_compile,
                             compile_cpu_s=c_compile, run_s=t,
                             per_layup_wall_us=1e6 * t["wall"] / n,
                             per_layup_cpu_us=1e6 * t["cpu"] / n))
            print(f"{name:>9} {n:>6} {t_compile:9.2f} {c_compile:6.2f} "
                  f"{1e6 * t['wall'] / n:15.2f} {1e6 * t['cpu'] / n:14.2f}", flush=True)

    out = dict(
        question="section stiffness (flow theory, 4x4-ply box; a tube of four arcs; a two-cell box) and "
        "its ply-angle derivatives: compile time and time per layup, vmap + jit",
        machine=dict(platform=platform.platform(), processor=platform.processor(),
                     cpu_count=os.cpu_count(), jax=jax.__version__, backend=jax.default_backend(),
                     beamjax=beamjax.__version__),
        rows=rows,
    )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
